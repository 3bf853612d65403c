"""The result store: one SQLite row per job, committed the moment the job finishes.

WAL journal and a commit per job mean a run killed with SIGKILL loses no finished job; the next
run reads the finished ids and solves only the rest. Trajectory files are written (atomically)
before the row, so a row always has its file.
"""

from __future__ import annotations

import contextlib
import json
import platform
import sqlite3
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from hevstudy.errors import OutputBusy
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

#: statuses that are a success without the study's opt-in; ``optimal_inaccurate`` is one only
#: with ``solver.accept_inaccurate`` (``results.solution.is_success``, ``record_ok``)
OK_STATUSES = ("optimal",)
__all__ = ["OK_STATUSES", "ResultStore", "is_success", "record_ok", "versions"]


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

    def __init__(self, out: str | Path, *, lock: bool = False) -> None:
        """Open (or create) the store in folder ``out``.

        ``lock=True`` (``hevstudy run``) takes an exclusive lock on ``out/.hevstudy-run.lock``
        for as long as the store is open, so that a second run on the same folder stops with
        ``OutputBusy`` instead of solving the same jobs and racing on the files. The lock is
        the operating system's (``flock``): it goes away with the process, even on SIGKILL.
        """
        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self._lock = self._take_lock() if lock else None
        (self.out / "trajectories").mkdir(exist_ok=True)
        self.path = self.out / self.FILE
        self._db = sqlite3.connect(self.path, timeout=30)
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute("PRAGMA synchronous=NORMAL")
        self._db.executescript(SCHEMA)
        self._db.commit()
        self._versions = json.dumps(versions())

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
        self._db.close()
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
        per_cycle = split_cycle_trajectories(solution.trajectories)
        if per_cycle is not None:  # several cycles: one file each, named with the cycle
            self._put_cycle_trajectories(rec, job_id, per_cycle)
        elif solution.trajectories:
            write_trajectories(self.out / "trajectories" / f"{job_id}.csv", solution.trajectories)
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
        return rec

    def _put_cycle_trajectories(
        self, rec: dict[str, Any], job_id: str, per_cycle: dict[str, dict[str, Any]]
    ) -> None:
        """``trajectories/<id>.<cycle>.csv`` per cycle; ``trajectory_files`` (cycle -> file) in
        the record and ``trajectory_file`` in each ``cycles`` entry."""
        files = {}
        for cycle, traj in per_cycle.items():
            rel = f"trajectories/{job_id}.{cycle_file_part(cycle)}.csv"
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
        write_json_atomic(path, {"study": study, "jobs": records})
        return path
