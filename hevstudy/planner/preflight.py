"""What ``run`` does to a job before it solves, without solving: ``validate`` runs it on every
job, so a study it accepts does not end in bad input (exit 2) at run time.

For each job: the mission cycle (every cycle operation bounded by ``limits.cycle_samples``),
then the adapter that turns the study into the solver's problem, the one ``run`` calls: the
convex ``Problem`` (``powertrain.build.study_problem``) with the solver's own checks before
solving, or the DP formulation's parameters (``powertrain.dp_build`` / ``dp_hev``) after the
grid is checked against ``limits.dp_grid_points`` and ``limits.dp_memory_mb``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.planner.jobs import Job
from hevstudy.powertrain.mission import mission_cycle, standstill_merge_dt
from hevstudy.schemas.limits import check_dp_grid
from hevstudy.schemas.solver_options import default_formulation
from hevstudy.schemas.study import Study


@dataclass(frozen=True)
class DpGrid:
    """Size of one DP solve: stages, modes (gear x engine state), SOC points, control points."""

    n_stages: int
    n_modes: int
    n_soc: int
    n_u: int


def formulation(study: Study) -> str:
    """The DP formulation a study's DP jobs use."""
    return study.solver.formulation or default_formulation(study.topology)


def dp_grid(study: Study, cycle: Cycle) -> DpGrid:
    """The grid the DP formulation solves on, as the adapters set it up: ``dpm_parallel`` and
    ``p2`` make the control count odd (u = 0 and 1 on the grid; p2 at least 3) and ``p2`` has
    a mode per gear and engine state (``dp.formulations.p2.modes``)."""
    sol = study.solver
    form = formulation(study)
    n_u = sol.control_points
    n_modes = 1
    if form in ("dpm_parallel", "p2"):
        n_u = n_u if n_u % 2 else n_u + 1
    if form == "p2":
        n_u = max(n_u, 3)
        gears = [c for c in study.components.values() if c.type == "gearbox"]
        n_modes = 2 * (len(gears[0].ratios) if gears else 1)
    return DpGrid(cycle.n_samples - 1, n_modes, sol.soc_points, n_u)


def check_dp_work(study: Study, cycle: Cycle, *, file: str | None) -> DpGrid:
    """ConfigError when one DP solve of this study needs more than its ``limits`` allow."""
    g = dp_grid(study, cycle)
    check_dp_grid(g.n_stages, g.n_modes, g.n_soc, g.n_u, study.limits, file=file)
    return g


def build_solver_input(study: Study, cycle: Cycle, method: str, *, file: str | None) -> object:
    """The solver's input as ``run`` builds it, not solved: a convex ``Problem`` (checked as
    ``convex.solve.solve_convex`` checks it first) or a DP formulation's parameters."""
    if method == "convex":
        from hevstudy.powertrain.build import study_problem

        prob, _ = study_problem(study, cycle)
        prob.check()
        if study.solver.backend == "osqp":
            from hevstudy.convex.solve import is_qp_subcase  # imports cvxpy: only when needed

            why = is_qp_subcase(prob)
            if why:
                raise ConfigError("solver 'osqp' handles only the QP sub-case (all sizes fixed, "
                                  "constant OCV), but " + "; ".join(why), path="solver.backend",
                                  hint="use backend: clarabel or ecos (SOCP)")
        return prob
    check_dp_work(study, cycle, file=file)
    form = formulation(study)
    if form == "dpm_parallel":
        from hevstudy.powertrain.dp_build import dpm_parallel_params

        return dpm_parallel_params(study, cycle)
    if form == "p2":
        from hevstudy.powertrain.dp_hev import p2_params

        return p2_params(study, cycle)
    from hevstudy.powertrain.dp_hev import series_racing_params

    return series_racing_params(study, cycle)


def _cycle_key(study: Study) -> str:
    """What ``mission_cycle`` reads of a study: jobs with equal keys share one cycle."""
    return json.dumps({
        "name": study.name, "cycle": study.cycle.model_dump(mode="json"),
        "charging": study.charging.model_dump(mode="json"),
        "performance": study.performance.model_dump(mode="json"),
        "merge": standstill_merge_dt(study), "limits": study.limits.model_dump(mode="json"),
    }, sort_keys=True)


def preflight(jobs: list[Job], *, file: str | None) -> list[Cycle]:
    """Run every job's pre-solve steps (mission cycle, limits, adapter); the mission cycle of
    each job. A ConfigError names the study file, the job and the field."""
    cycles: dict[str, Cycle] = {}
    out: list[Cycle] = []
    for job in jobs:
        try:
            key = _cycle_key(job.study)
            if key not in cycles:
                cycles[key] = mission_cycle(job.study, job.base_dir, file=file)
            cycle = cycles[key]
            build_solver_input(job.study, cycle, job.method, file=file)
        except ConfigError as exc:
            which = f" [job {job.name}, method {job.method}]" if len(jobs) > 1 else ""
            raise ConfigError(exc.detail + which, file=exc.file or file, path=exc.path,
                              hint=exc.hint) from None
        out.append(cycle)
    return out
