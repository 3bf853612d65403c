"""Reading a results folder someone else may have written: results.json checked for the shape
``ResultStore.write_results_json`` gives it, and every file it names kept inside the folder.

``report``, ``plot``, ``compare`` and ``hevstudy.open_results`` read folders copied from a
colleague or a CI artifact: a record of the wrong shape is bad input (ConfigError, exit 2), and
a ``trajectory_file`` of ``../../etc/passwd`` is refused, never opened. Messages name the file
and the field, never quote a file's contents.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from hevstudy.errors import ConfigError

#: results.json: {"study": NAME, "jobs": [RECORD, ...]} (docs/results.md)
EXPECTED = 'an object {"study": NAME, "jobs": [RECORD, ...]} as `hevstudy run` writes it'
#: record fields every reader needs, each a non-empty text
REQUIRED_TEXT = ("id", "name", "method", "status")
#: record fields that, when present, hold an object / numbers / text
OBJECT_FIELDS = ("params", "sizes", "costs_eur_per_100km", "component_costs_eur_per_100km")
NUMBER_FIELDS = ("fuel_l_per_100km", "electricity_kwh_per_100km", "solve_time_s")
TEXT_FIELDS = ("scenario", "message", "trajectory_file")
#: a results.json larger than this is not one of ours to read whole [bytes]: it bounds what a
#: reader loads into memory. A record of tests/data/studies/series_cycles_min.yaml is 12.4 kB
#: (24,801 bytes for its 2 jobs), so this is room for some 170,000 such jobs
MAX_RESULTS_BYTES = 512 * 1024**2  # 10,000 jobs of 50 kB each; a larger one is not ours


def _short(value: Any, limit: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def record_trajectory_files(rec: dict[str, Any]) -> list[str]:
    """The trajectory files a record names, relative to the output folder: its
    ``trajectory_file``, the values of ``trajectory_files`` (a study with ``cycles:``) and each
    ``cycles`` entry's ``trajectory_file``; entries that are not text are left out."""
    out: list[str] = []
    if isinstance(rec.get("trajectory_file"), str):
        out.append(rec["trajectory_file"])
    files = rec.get("trajectory_files")
    if isinstance(files, dict):
        out += [f for f in files.values() if isinstance(f, str)]
    for entry in rec.get("cycles") or []:
        if isinstance(entry, dict) and isinstance(entry.get("trajectory_file"), str):
            out.append(entry["trajectory_file"])
    return list(dict.fromkeys(out))


def read_results_json(path: Path) -> tuple[str, list[dict[str, Any]]]:
    """(study name, records) of the results.json at ``path``; ConfigError naming the file and
    the entry when it is not valid UTF-8 JSON of the shape ``EXPECTED`` (``check_records``)."""
    if not path.is_file():  # a FIFO would block the read; a folder has no text
        raise ConfigError(f"not a regular file; expected {EXPECTED}", file=str(path))
    try:
        if path.stat().st_size > MAX_RESULTS_BYTES:
            raise ConfigError(
                f"larger than {MAX_RESULTS_BYTES} bytes; expected {EXPECTED}", file=str(path)
            )
        data = json.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(
            f"not UTF-8 text (binary?); expected {EXPECTED}", file=str(path)
        ) from None
    except json.JSONDecodeError as exc:
        raise ConfigError(
            f"not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg}); expected "
            f"{EXPECTED}",
            file=str(path),
        ) from None
    except RecursionError:
        raise ConfigError(f"nested too deeply; expected {EXPECTED}", file=str(path)) from None
    except ValueError as exc:  # e.g. a whole number of more than 4300 digits
        raise ConfigError(
            f"a value JSON cannot read ({str(exc)[:80]}); expected {EXPECTED}", file=str(path)
        ) from None
    except OSError as exc:
        raise ConfigError(f"cannot read it: {exc.strerror}", file=str(path)) from None
    if not isinstance(data, dict):
        raise ConfigError(
            f"the top level is {type(data).__name__}; expected {EXPECTED}", file=str(path)
        )
    study = data.get("study", "")
    if not isinstance(study, str):
        raise ConfigError("expected the study's name (text)", file=str(path), path="study")
    if "jobs" not in data:
        raise ConfigError(f"no 'jobs' list; expected {EXPECTED}", file=str(path), path="jobs")
    check_records(data["jobs"], file=str(path))
    return study, list(data["jobs"])


def check_records(jobs: Any, *, file: str) -> None:
    """ConfigError naming ``file`` and ``jobs[i].<field>`` unless ``jobs`` is a list of records
    with the fields the readers rely on: ``id``, ``name``, ``method``, ``status`` (text); when
    present, ``params``, ``sizes`` and the costs objects, the main figures numbers, the
    trajectory files text (``trajectory_files``: cycle -> file) and ``cycles`` a list of objects."""
    if not isinstance(jobs, list):
        raise ConfigError(
            f"expected a list of job records, got {type(jobs).__name__}", file=file, path="jobs"
        )
    for i, rec in enumerate(jobs):
        where = f"jobs[{i}]"
        if not isinstance(rec, dict):
            raise ConfigError(
                f"expected a job record (an object), got {type(rec).__name__}",
                file=file,
                path=where,
            )
        for key in REQUIRED_TEXT:
            if not isinstance(rec.get(key), str) or not rec[key]:
                what = "missing" if key not in rec else f"{_short(rec[key])} is not text"
                raise ConfigError(
                    f"{what}; every record has {', '.join(REQUIRED_TEXT)} (text)",
                    file=file,
                    path=f"{where}.{key}",
                )
        for keys, kind, what in ((OBJECT_FIELDS, dict, "an object"), (TEXT_FIELDS, str, "text")):
            for key in keys:
                if rec.get(key) is not None and not isinstance(rec[key], kind):
                    raise ConfigError(
                        f"expected {what}, got {type(rec[key]).__name__}",
                        file=file,
                        path=f"{where}.{key}",
                    )
        for key in NUMBER_FIELDS:
            _check_number(rec.get(key), file, f"{where}.{key}")
        for key, value in (rec.get("costs_eur_per_100km") or {}).items():
            _check_number(value, file, f"{where}.costs_eur_per_100km.{key}")
        sizes = rec.get("sizes") or {}
        for key, value in sizes.items():
            if not isinstance(value, dict):
                raise ConfigError(
                    f"expected an object of the component's sizes, got {type(value).__name__}",
                    file=file,
                    path=f"{where}.sizes.{key}",
                )
        warnings = rec.get("warnings")
        if warnings is not None and not (
            isinstance(warnings, list) and all(isinstance(w, str) for w in warnings)
        ):
            raise ConfigError("expected a list of texts", file=file, path=f"{where}.warnings")
        files = rec.get("trajectory_files")
        if files is not None and not (
            isinstance(files, dict)
            and all(isinstance(k, str) and isinstance(v, str) for k, v in files.items())
        ):
            raise ConfigError(
                "expected an object of cycle name -> file (text)",
                file=file,
                path=f"{where}.trajectory_files",
            )
        cycles = rec.get("cycles")
        if cycles is not None and not (
            isinstance(cycles, list) and all(isinstance(c, dict) for c in cycles)
        ):
            raise ConfigError(
                "expected a list of per-cycle objects", file=file, path=f"{where}.cycles"
            )


def _check_number(value: Any, file: str, where: str) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"expected a number, got {type(value).__name__}", file=file, path=where)


def inside(
    out_dir: Path, rel: object, *, file: str | None = None, what: str = "trajectory file"
) -> Path:
    """``out_dir/rel`` when it is a file inside ``out_dir``; ConfigError otherwise.

    Refused: an absolute path, a ``..`` part, a NUL, and a path whose real location (symbolic
    links followed) is outside ``out_dir``'s. The message names ``rel`` (cut short), never what
    the file holds."""
    shown = _short(rel, 120)
    hint = "a results folder names its files relative to itself (trajectories/<id>.csv)"
    if not isinstance(rel, str) or not rel or "\x00" in rel:
        raise ConfigError(f"{what} {shown} is not a file name", file=file, hint=hint)
    parts = Path(rel).parts
    if Path(rel).is_absolute() or rel.startswith("\\") or ".." in parts:
        raise ConfigError(
            f"{what} {shown} is outside the results folder; refused", file=file, hint=hint
        )
    base = out_dir.resolve()
    try:
        real = (out_dir / rel).resolve(strict=True)
    except FileNotFoundError:
        raise ConfigError(
            f"{what} {shown} is missing from {out_dir}",
            file=file,
            hint="solve that job again: hevstudy run STUDY --out DIR --force --only JOB",
        ) from None
    except (OSError, RuntimeError) as exc:  # a symlink loop, a name too long
        raise ConfigError(
            f"{what} {shown} cannot be opened ({exc.__class__.__name__})", file=file
        ) from None
    if not real.is_relative_to(base):
        raise ConfigError(
            f"{what} {shown} leads outside the results folder (a symbolic link); refused",
            file=file,
            hint=hint,
        )
    if not real.is_file():
        raise ConfigError(f"{what} {shown} is not a regular file", file=file, hint=hint)
    return real


def check_trajectory_files(
    out_dir: Path, records: list[dict[str, Any]], *, file: str | None = None
) -> None:
    """``inside`` for every trajectory file ``records`` name: a reader that draws them fails
    before it opens any of them."""
    for rec in records:
        for rel in record_trajectory_files(rec):
            inside(out_dir, rel, file=file)
