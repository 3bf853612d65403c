"""What ``run`` does to a job before it solves, without solving: ``validate`` runs it on every
job, so a study it accepts does not end in bad input (exit 2) at run time.

For each job: the mission cycle (every cycle operation bounded by ``limits.cycle_samples``),
then the method's ``prepare`` (``planner.execute.METHODS``), the adapter ``run`` calls: the
convex ``Problem`` with the solver's own checks before solving (``convex.from_study``), or the
DP formulation's parameters after the grid is checked against ``limits.dp_grid_points`` and
``limits.dp_memory_mb`` (``dp.from_study``).
"""

from __future__ import annotations

import json

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.planner.jobs import Job
from hevstudy.powertrain.mission import mission_cycle, standstill_merge_dt
from hevstudy.schemas.study import Study


def build_solver_input(study: Study, cycle: Cycle, method: str, *, file: str | None) -> object:
    """The solver's input as ``run`` builds it, not solved (the method's ``prepare``)."""
    from hevstudy.planner.execute import method_entry

    return method_entry(method, file=file).prepare(study, cycle, file)


def _cycle_key(study: Study) -> str:
    """What ``mission_cycle`` reads of a study: jobs with equal keys share one cycle."""
    return json.dumps(
        {
            "name": study.name,
            "cycle": study.cycle.model_dump(mode="json") if study.cycle else None,
            "cycles": [c.model_dump(mode="json") for c in study.cycles or []],
            "charging": study.charging.model_dump(mode="json"),
            "performance": study.performance.model_dump(mode="json"),
            "merge": standstill_merge_dt(study),
            "limits": study.limits.model_dump(mode="json"),
        },
        sort_keys=True,
    )


def preflight(jobs: list[Job], *, file: str | None) -> list[Cycle]:
    """Run every job's pre-solve steps (mission cycle, limits, adapter); the mission cycle of
    each job. A ConfigError names the study file, the job and the field."""
    cycles: dict[str, Cycle] = {}
    out: list[Cycle] = []
    for job in jobs:
        try:
            if job.study.cycles is not None:  # several cycles: each, then the method's check
                cycle = _preflight_cycles(job, file)
            else:
                key = _cycle_key(job.study)
                if key not in cycles:
                    cycles[key] = mission_cycle(job.study, job.base_dir, file=file)
                cycle = cycles[key]
                build_solver_input(job.study, cycle, job.method, file=file)
        except ConfigError as exc:
            which = f" [job {job.name}, method {job.method}]" if len(jobs) > 1 else ""
            raise ConfigError(
                exc.detail + which, file=exc.file or file, path=exc.path, hint=exc.hint
            ) from None
        out.append(cycle)
    return out


def _preflight_cycles(job: Job, file: str | None) -> Cycle:
    """A study with ``cycles:``: each cycle's mission cycle and the method's ``prepare`` on each
    (``planner.execute.cycles_entry``); the first cycle (what ``validate`` shows)."""
    from hevstudy.planner.execute import cycles_entry, method_entry
    from hevstudy.powertrain.multicycle import mission_cases

    prepare, _ = cycles_entry(method_entry(job.method, file=file), job.method, file)
    cases = mission_cases(job.study, job.base_dir, file=file)
    prepare(job.study, cases, file)
    return cases[0][1]
