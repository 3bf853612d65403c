"""The few exceptions hevstudy raises on purpose; the CLI turns them into messages and exit codes."""

from __future__ import annotations


class HevstudyError(Exception):
    """Base class. ``hint`` says how to fix the problem, when we know."""

    exit_code = 1

    def __init__(self, message: str, *, hint: str | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.hint = hint

    def __str__(self) -> str:
        return self.message if not self.hint else f"{self.message}\n  hint: {self.hint}"


class ConfigError(HevstudyError):
    """Bad input: a study file, a cycle file, an override. Names the file and the field path."""

    exit_code = 2

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        path: str | None = None,
        hint: str | None = None,
    ) -> None:
        where = ""
        if file:
            where += f"{file}"
        if path:
            where += f"{': ' if where else ''}{path}"
        full = f"{where}: {message}" if where else message
        super().__init__(full, hint=hint)
        self.file = file
        self.path = path
        self.detail = message

    def in_file(self, file: str | None) -> ConfigError:
        """This error naming ``file`` when it names no file yet (a check deep in a method's
        adapter that knows the field path, not the study file)."""
        if self.file is None and file is not None:
            return ConfigError(self.detail, file=file, path=self.path, hint=self.hint)
        return self


class InfeasibleDesign(HevstudyError):
    """The design cannot meet a requirement (a motor too small, an empty SOC window, ...).

    ``shortfall_kw`` is the power the design lacks [kW] when a pre-check measured it (the
    convex threshold search ranks infeasible schedules by it), else None.
    """

    exit_code = 3

    def __init__(
        self, message: str, *, hint: str | None = None, shortfall_kw: float | None = None
    ) -> None:
        super().__init__(message, hint=hint)
        self.shortfall_kw = shortfall_kw


class SolverFailure(HevstudyError):
    """A numerical solver failed or returned an unusable status."""

    exit_code = 4


class OutputBusy(HevstudyError):
    """Another run holds the output folder's lock; nothing was written."""

    exit_code = 5
