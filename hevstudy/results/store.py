"""The result store: one SQLite row per job, committed the moment the job finishes.

WAL journal and a commit per job mean a run killed with SIGKILL loses no finished job; the next
run reads the finished ids and solves only the rest. Trajectory files are written (atomically)
before the row, so a row always has its file.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import sqlite3
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hevstudy.errors import ConfigError, OutputBusy
from hevstudy.results.reader import record_trajectory_files
from hevstudy.results.solution import Solution, is_success, jsonable, record_ok
from hevstudy.results.writer import (
    cycle_file_part,
    split_cycle_trajectories,
    write_json_atomic,
    write_trajectories,
)

SCHEMA = """
CREATE TABLE IF NOT EXISTS jobs (
    id TEXT PRIMARY KEY,
    name TEXT NOT NULL,
    method TEXT NOT NULL,
    status TEXT NOT NULL,
    params_json TEXT NOT NULL,
    record_json TEXT NOT NULL,
    input_json TEXT NOT NULL,
    error TEXT,
    solve_time_s REAL,
    wall_time_s REAL,
    finished_at REAL NOT NULL,
    versions_json TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
"""
JOB_COLUMNS = (
    "id",
    "name",
    "method",
    "status",
    "params_json",
    "record_json",
    "input_json",
    "error",
    "solve_time_s",
    "wall_time_s",
    "finished_at",
    "versions_json",
)
SQLITE_MAGIC = b"SQLite format 3\x00"


class OutputUnusable(ConfigError):
    """The output folder cannot be created or written, or holds a store that is not one of
    ours (exit 2, docs/cli.md): the message names the path and the way out."""


def unwritable(path: Path | str, exc: BaseException) -> OutputUnusable:
    """OutputUnusable for an OSError or SQLite error met writing ``path``."""
    why = getattr(exc, "strerror", None) or str(exc)
    return OutputUnusable(
        f"cannot write the output folder: {why}",
        file=str(path),
        hint="choose another --out folder (writable, with free space)",
    )


#: statuses that are a success without the study's opt-in; ``optimal_inaccurate`` is one only
#: with ``solver.accept_inaccurate`` (``results.solution.is_success``, ``record_ok``)
OK_STATUSES = ("optimal",)
__all__ = [
    "OK_STATUSES",
    "OutputUnusable",
    "ResultStore",
    "is_success",
    "record_ok",
    "record_trajectory_files",
    "versions",
]


def versions() -> dict[str, str]:
    """Versions of hevstudy, Python and the numerical packages, stored with every job."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for pkg in ("hevstudy", "numpy", "scipy", "cvxpy", "clarabel", "ecos", "osqp", "numba"):
        with contextlib.suppress(metadata.PackageNotFoundError):
            out[pkg] = metadata.version(pkg)
    return out


class ResultStore:
    """``OUT/results.sqlite`` plus ``OUT/trajectories/<id>.csv``; ``results.json`` derived from it."""

    FILE = "results.sqlite"
    LOCK = ".hevstudy-run.lock"

    def __init__(self, out: str | Path, *, lock: bool = False, fresh: bool = False) -> None:
        """Open (or create) the store in folder ``out``.

        ``lock=True`` (``hevstudy run``) takes an exclusive lock on ``out/.hevstudy-run.lock``
        for as long as the store is open, so that a second run on the same folder stops with
        ``OutputBusy`` instead of solving the same jobs and racing on the files. The lock is
        the operating system's (``flock``): it goes away with the process, even on SIGKILL.
        Holding it, the store also removes what a killed run can leave: temporary files and
        trajectory files without their row.

        A ``results.sqlite`` that is not a store of ours (empty, truncated, random bytes,
        another program's database) raises OutputUnusable naming it; with ``fresh=True``
        (``run --force``) it is renamed to ``results.sqlite.unreadable-<time>`` and a new
        store started. A folder that cannot be created or written raises OutputUnusable.
        """
        self.out = Path(out)
        self.path = self.out / self.FILE
        self._lock = None
        try:
            self.out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputUnusable(
                f"cannot create the output folder: {exc.strerror}",
                file=str(self.out),
                hint="choose another --out folder",
            ) from None
        try:
            self._lock = self._take_lock() if lock else None
            self._db = self._open_db(fresh)
            (self.out / "trajectories").mkdir(exist_ok=True)
        except OSError as exc:
            self.close()
            raise unwritable(self.out, exc) from None
        except BaseException:
            self.close()
            raise
        self._versions = json.dumps(versions())
        if self._lock is not None:
            self._tidy()

    def _open_db(self, fresh: bool) -> sqlite3.Connection:
        why = self._unreadable_reason()
        if why is not None and fresh:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            for suffix in ("", "-wal", "-shm"):
                old = self.out / f"{self.FILE}{suffix}"
                if old.exists():
                    os.replace(old, self.out / f"{self.FILE}{suffix}.unreadable-{stamp}")
        elif why is not None:
            raise OutputUnusable(
                f"not a hevstudy result store ({why})",
                file=str(self.path),
                hint="run with --force to set it aside and start a new store (nothing is "
                "deleted), or choose another --out folder",
            )
        try:
            db = sqlite3.connect(self.path, timeout=30)
            db.execute("PRAGMA journal_mode=WAL")
            db.execute("PRAGMA synchronous=NORMAL")
            db.executescript(SCHEMA)
            db.commit()
        except sqlite3.Error as exc:
            raise unwritable(self.path, exc) from None
        return db

    def _unreadable_reason(self) -> str | None:
        """Why ``results.sqlite`` is not a store of ours, or None (absent or readable)."""
        if not self.path.exists():
            return None
        if not self.path.is_file():
            return "not a regular file"
        with self.path.open("rb") as fh:
            head = fh.read(len(SQLITE_MAGIC))
        if not head:
            return "an empty file"
        if head != SQLITE_MAGIC:
            return "not an SQLite database"
        try:
            with contextlib.closing(sqlite3.connect(f"file:{self.path}?mode=ro", uri=True)) as db:
                check = db.execute("PRAGMA quick_check").fetchone()
                if check is None or check[0] != "ok":
                    return f"damaged: {check[0] if check else 'no answer'}"
                tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master")}
                if not tables:
                    return None
                if "jobs" not in tables:
                    return f"another program's database (tables: {', '.join(sorted(tables))})"
                cols = tuple(r[1] for r in db.execute("PRAGMA table_info(jobs)"))
                if cols != JOB_COLUMNS:
                    return f"a table 'jobs' of other columns ({', '.join(cols)})"
                # every reader parses these columns: a row whose JSON does not parse would end a
                # run or a report as an internal error (one scan of the store, milliseconds)
                bad = db.execute(
                    "SELECT id FROM jobs WHERE NOT (json_valid(record_json) AND "
                    "json_valid(params_json) AND json_valid(input_json) AND "
                    "json_valid(versions_json)) LIMIT 1"
                ).fetchone()
                if bad is not None:
                    return f"damaged: the stored record of job {str(bad[0])[:40]!r} is not JSON"
        except sqlite3.Error as exc:
            return f"damaged or truncated: {exc}"
        return None

    def _tidy(self) -> None:
        """Remove temporary files and trajectories without their row (a killed run's leftovers);
        only while holding the run lock, so no other run is writing them.

        A file is kept when a stored record names it (``trajectory_file``, the values of
        ``trajectory_files``, a ``cycles`` entry's ``trajectory_file``): a study with
        ``cycles:`` writes ``<id>.<cycle>.csv``, whose stem is no id. A row whose record does
        not parse keeps every ``<id>.*`` file: what it names is unknown, and a tidy never
        removes a finished job's file."""
        named, unknown = self._trajectory_names()
        for tmp in (*self.out.glob("*.tmp"), *(self.out / "trajectories").glob("*.tmp")):
            with contextlib.suppress(OSError):
                tmp.unlink()
        for csv_file in (self.out / "trajectories").glob("*.csv"):
            if f"trajectories/{csv_file.name}" in named:
                continue
            if csv_file.name.split(".", 1)[0] in unknown:
                continue
            with contextlib.suppress(OSError):
                csv_file.unlink()

    def _trajectory_names(self) -> tuple[set[str], set[str]]:
        """(every trajectory file the stored records name, relative to the output folder; the
        ids of rows whose record is not a JSON object)."""
        names: set[str] = set()
        unknown: set[str] = set()
        for job_id, text in self._db.execute("SELECT id, record_json FROM jobs").fetchall():
            try:
                rec = json.loads(text)
            except (ValueError, TypeError):
                rec = None
            if isinstance(rec, dict):
                names.update(record_trajectory_files(rec))
            else:
                unknown.add(str(job_id))
        return names, unknown

    def _take_lock(self):
        import fcntl

        f = open(self.out / self.LOCK, "a+")  # noqa: SIM115 - held until close()
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            raise OutputBusy(
                f"another hevstudy run is writing to {self.out}",
                hint="wait for it to finish, or use another --out folder",
            ) from None
        return f

    def close(self) -> None:
        if getattr(self, "_db", None) is not None:
            self._db.close()
            self._db = None  # type: ignore[assignment]
        if self._lock is not None:
            self._lock.close()  # releases the flock
            self._lock = None

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def finished_ids(self, *, include_failed: bool = True) -> set[str]:
        """Ids of jobs with a stored result (failed ones too unless ``include_failed`` is False)."""
        q = "SELECT id, status FROM jobs"
        rows = self._db.execute(q).fetchall()
        return {i for i, s in rows if include_failed or s != "failed"}

    def put(
        self,
        *,
        job_id: str,
        name: str,
        params: dict[str, Any],
        solution: Solution,
        inputs: dict[str, Any],
        wall_time_s: float | None = None,
        scenario: str | None = None,
    ) -> dict[str, Any]:
        """Store one finished job (replacing an earlier result of the same id); returns its record."""
        rec = solution.record(job_id=job_id, name=name, params=params)
        if scenario is not None:
            rec["scenario"] = scenario
        traj = self.out / "trajectories" / f"{job_id}.csv"
        had_row = job_id in self.finished_ids()
        written: list[Path] = []
        try:
            per_cycle = split_cycle_trajectories(solution.trajectories)
            if per_cycle is not None:  # several cycles: one file each, named with the cycle
                self._put_cycle_trajectories(rec, job_id, per_cycle, written)
            elif solution.trajectories:
                written.append(traj)
                write_trajectories(traj, solution.trajectories)
                rec["trajectory_file"] = f"trajectories/{job_id}.csv"
            error = None if solution.ok else solution.message
            self._db.execute(
                "INSERT OR REPLACE INTO jobs VALUES (?,?,?,?,?,?,?,?,?,?,?,?)",
                (
                    job_id,
                    name,
                    solution.method,
                    solution.status,
                    json.dumps(jsonable(params)),
                    json.dumps(rec),
                    json.dumps(jsonable(inputs), default=str),
                    error,
                    solution.solve_time_s,
                    wall_time_s,
                    time.time(),
                    self._versions,
                ),
            )
            self._db.commit()
        except BaseException as exc:
            # a trajectory file is only ever left beside its row, also when SIGTERM or Ctrl-C
            # lands between the file and the row's commit; a signal landing just after the
            # commit leaves the row, so the store is asked, not assumed
            with contextlib.suppress(sqlite3.Error):
                self._db.rollback()
            try:
                stored = job_id in self.finished_ids()
            except sqlite3.Error:
                stored = False
            if not had_row and not stored:
                for path in written:
                    with contextlib.suppress(OSError):
                        path.unlink()
            if not isinstance(exc, (OSError, sqlite3.Error)):
                raise
            where = (written[-1] if written else traj) if isinstance(exc, OSError) else self.path
            raise unwritable(where, exc) from None
        return rec

    def _put_cycle_trajectories(
        self,
        rec: dict[str, Any],
        job_id: str,
        per_cycle: dict[str, dict[str, Any]],
        written: list[Path],
    ) -> None:
        """``trajectories/<id>.<cycle>.csv`` per cycle; ``trajectory_files`` (cycle -> file) in
        the record and ``trajectory_file`` in each ``cycles`` entry. Each file is added to
        ``written`` before it is written, so that a failed write can be cleaned up."""
        files = {}
        for cycle, traj in per_cycle.items():
            rel = f"trajectories/{job_id}.{cycle_file_part(cycle)}.csv"
            written.append(self.out / rel)
            write_trajectories(self.out / rel, traj)
            files[cycle] = rel
        rec["trajectory_files"] = files
        for entry in rec.get("cycles") or []:
            if isinstance(entry, dict) and entry.get("name") in files:
                entry["trajectory_file"] = files[entry["name"]]

    def records(self, ids: Iterable[str] | None = None) -> list[dict[str, Any]]:
        """Stored records, in the order of ``ids`` when given (missing ids skipped), else by time."""
        if ids is None:
            rows = self._db.execute("SELECT record_json FROM jobs ORDER BY finished_at").fetchall()
            return [json.loads(r[0]) for r in rows]
        by_id = {
            i: json.loads(r)
            for i, r in self._db.execute("SELECT id, record_json FROM jobs").fetchall()
        }
        return [by_id[i] for i in ids if i in by_id]

    def inputs(self, ids: Iterable[str]) -> dict[str, dict[str, Any]]:
        """The study each job was solved with (``input_json``: the resolved study as JSON), by
        id; ids without a row are left out."""
        ids = list(ids)
        if not ids:
            return {}
        q = f"SELECT id, input_json FROM jobs WHERE id IN ({','.join('?' * len(ids))})"
        return {i: json.loads(s) for i, s in self._db.execute(q, ids).fetchall()}

    def set_meta(self, key: str, value: Any) -> None:
        self._db.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, json.dumps(value)))
        self._db.commit()

    def get_meta(self, key: str, default: Any = None) -> Any:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return default if row is None else json.loads(row[0])

    def write_results_json(
        self,
        study: str,
        ids: Iterable[str] | None = None,
        labels: dict[str, dict[str, Any]] | None = None,
    ) -> Path:
        """``results.json`` = {"study": NAME, "jobs": [records]} from the store.

        ``labels`` (id -> {"name", "params", "scenario"}) come from the current plan: a job
        whose content is unchanged keeps its stored result, but a renamed scenario or sweep
        path shows under its current label.
        """
        records = self.records(ids)
        for rec in records:
            rec.update((labels or {}).get(rec["id"], {}))
        path = self.out / "results.json"
        try:
            write_json_atomic(path, {"study": study, "jobs": records})
        except OSError as exc:
            raise unwritable(path, exc) from None
        return path
