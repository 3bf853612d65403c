"""``hevstudy run`` and ``hevstudy plan``: expand the study, solve what is not stored yet, report."""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Annotated, Optional

import typer

from hevstudy.cli.cmd_validate import SetOption
from hevstudy.cli.output import EXIT_FAILED_JOBS, console, err_console, print_json
from hevstudy.planner.execute import BAD_INPUT
from hevstudy.planner.executors import default_workers, execute
from hevstudy.planner.jobs import Job, expand
from hevstudy.results.store import OK_STATUSES, ResultStore, record_ok
from hevstudy.schemas.load import load_study_data

#: results.json is rewritten from the store at most this often during a run [s], and always at
#: the end: rewriting it after every job made a study of n jobs cost O(n^2) in writing. The
#: store (SQLite, committed per job) holds every finished job whatever happens to the run.
RESULTS_JSON_EVERY_S = 2.0


def _slug(name: str) -> str:
    """A folder name for ``name``: never '.', '..', empty or with a separator (the schema
    refuses such names; this keeps out/<slug> inside out/ whatever reaches it)."""
    slug = re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_")[:120]
    return "study" if slug.strip(".") == "" else slug


def plan_jobs(study_file: Path, overrides: list[str] | None) -> list[Job]:
    data = load_study_data(study_file, overrides or [])
    jobs = expand(data, file=str(study_file), base_dir=study_file.resolve().parent)
    if not jobs:
        from hevstudy.errors import ConfigError

        raise ConfigError("the study expands to no job", file=str(study_file), path="sweep")
    return jobs


def plan(
    study_file: Annotated[Path, typer.Argument(help="The study YAML file.")],
    set_: SetOption = None,
    as_json: Annotated[bool, typer.Option("--json", help='Print {"jobs": [{"id", "name", "params"}]}.')] = False,
) -> None:
    """Print the jobs a study expands to, without solving."""
    jobs = plan_jobs(study_file, set_)
    if as_json:
        print_json({"study": jobs[0].study.name,
                    "jobs": [{"id": j.id, "name": j.name, "method": j.method, "scenario": j.scenario,
                              "params": j.params} for j in jobs]})
        return
    from rich.table import Table

    t = Table("id", "name", "method", "varying values", title=f"{jobs[0].study.name}: {len(jobs)} job(s)")
    for j in jobs:
        t.add_row(j.id, j.name, j.method, ", ".join(f"{k}={v}" for k, v in j.params.items()))
    console.print(t)


class _Progress:
    """A rich progress bar on a terminal; plain log lines otherwise (CI logs)."""

    def __init__(self, total: int, quiet: bool) -> None:
        self.total, self.quiet = total, quiet
        self.done = self.failed = self.running = 0
        self.t0 = time.perf_counter()
        self.bar = None
        if not quiet and err_console.is_terminal:
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self.bar = Progress(
                TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                TextColumn("failed {task.fields[failed]} running {task.fields[running]}"),
                TimeElapsedColumn(), TimeRemainingColumn(), console=err_console,
            )
            self.task = self.bar.add_task("jobs", total=total, failed=0, running=0)
            self.bar.start()

    def start(self, job: Job) -> None:
        self.running += 1
        if self.bar is not None:
            self.bar.update(self.task, running=self.running)

    def finish(self, job: Job, status: str, solve_s: float, message: str, ok: bool | None = None) -> None:
        self.running = max(self.running - 1, 0)
        self.done += 1
        ok = status in OK_STATUSES if ok is None else ok
        self.failed += 0 if ok else 1
        if self.bar is not None:
            self.bar.update(self.task, advance=1, failed=self.failed, running=self.running)
            if not ok:
                self.bar.console.print(f"{job.name}: {status}: {message}", markup=False, soft_wrap=True)
        elif not self.quiet:
            elapsed = time.perf_counter() - self.t0
            left = elapsed / self.done * (self.total - self.done)
            line = (f"[{self.done}/{self.total}] {job.name} ({job.method}) {status} in {solve_s:.2f} s; "
                    f"failed {self.failed}, elapsed {elapsed:.0f} s, remaining ~{left:.0f} s")
            err_console.print(line, markup=False, soft_wrap=True, highlight=False)
            if not ok:
                err_console.print(f"  {message}", markup=False, soft_wrap=True)

    def stop(self) -> None:
        if self.bar is not None:
            self.bar.stop()


def run(
    study_file: Annotated[Path, typer.Argument(help="The study YAML file.")],
    out: Annotated[
        Optional[Path], typer.Option("--out", "-o", help="Output folder (default: out/<study name>).")
    ] = None,
    set_: SetOption = None,
    jobs_n: Annotated[Optional[int], typer.Option("-j", "--jobs", help="Parallel workers (default: cores).")] = None,
    executor: Annotated[str, typer.Option("--executor", help="process, serial or dask.")] = "process",
    address: Annotated[
        Optional[str], typer.Option("--address", help="Dask scheduler, e.g. tcp://HOST:8786.")
    ] = None,
    force: Annotated[bool, typer.Option("--force", help="Solve again jobs already in the store.")] = False,
    retry_failed: Annotated[bool, typer.Option("--retry-failed", help="Solve again failed jobs.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Print only the summary.")] = False,
) -> None:
    """Solve every job of a study not yet in DIR's store; write DIR/results.json and trajectories."""
    jobs = plan_jobs(study_file, set_)
    study_name = jobs[0].study.name
    out_dir = out or Path("out") / _slug(study_name)
    if jobs_n is not None and jobs_n < 1:
        from hevstudy.errors import ConfigError

        raise ConfigError(f"-j must be >= 1 (got {jobs_n})", path="-j")
    with ResultStore(out_dir, lock=True) as store:
        done_ids = set() if force else store.finished_ids(include_failed=not retry_failed)
        todo = [j for j in jobs if j.id not in done_ids]
        skipped = len(jobs) - len(todo)
        if not quiet and skipped:
            err_console.print(f"{skipped} of {len(jobs)} job(s) already in {store.path}; solving {len(todo)}",
                              markup=False)
        store.set_meta("study", study_name)
        ids = [j.id for j in jobs]
        labels = {j.id: {"name": j.name, "params": j.params, "scenario": j.scenario} for j in jobs}
        progress = _Progress(len(todo), quiet)
        bad_input: list[str] = []
        last_json = time.monotonic()
        try:
            for job, sol, wall in execute(
                todo, executor=executor, workers=jobs_n or default_workers(), address=address,
                file=str(study_file), on_start=progress.start,
            ):
                if sol.status == BAD_INPUT:  # not a result: nothing stored, reported at the end
                    bad_input.append(f"{job.name}: {sol.message}")
                    progress.finish(job, sol.status, sol.solve_time_s, sol.message)
                    continue
                store.put(job_id=job.id, name=job.name, params=job.params, solution=sol,
                          inputs=job.study.model_dump(mode="json"), wall_time_s=wall, scenario=job.scenario)
                if time.monotonic() - last_json >= RESULTS_JSON_EVERY_S:
                    store.write_results_json(study_name, ids, labels)
                    last_json = time.monotonic()
                progress.finish(job, sol.status, sol.solve_time_s, sol.message, ok=sol.ok)
        finally:
            progress.stop()
            store.write_results_json(study_name, ids, labels)
        records = [dict(r, **labels[r["id"]]) for r in store.records(ids)]
    from hevstudy.report.tables import summary_table

    console.print(summary_table(records))
    console.print(f"results: {out_dir / 'results.json'}")
    if bad_input:
        from hevstudy.errors import ConfigError

        shown = "\n  ".join(bad_input[:10]) + (f"\n  ... and {len(bad_input) - 10} more" if len(bad_input) > 10 else "")
        raise ConfigError(f"{len(bad_input)} job(s) not solved, bad input:\n  {shown}", file=str(study_file))
    if any(not record_ok(r) for r in records):
        raise typer.Exit(EXIT_FAILED_JOBS)
