"""Run one job: the mission cycle, then the solver its method names. Executors call this."""

from __future__ import annotations

import time
import traceback

from hevstudy.errors import ConfigError, InfeasibleDesign, SolverFailure
from hevstudy.planner.jobs import Job
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.results.solution import Solution


def solve_job(job: Job, *, file: str | None = None) -> Solution:
    """Solve one job; raises HevstudyError subclasses for bad designs and bad input."""
    cycle = mission_cycle(job.study, job.base_dir, file=file)
    if job.method == "convex":
        from hevstudy.powertrain.build import solve_convex_study

        return solve_convex_study(job.study, cycle)
    from hevstudy.planner.preflight import check_dp_work
    from hevstudy.powertrain.dp_build import solve_dp_study

    check_dp_work(job.study, cycle, file=file)  # limits.dp_grid_points, dp_memory_mb
    return solve_dp_study(job.study, cycle)


BAD_INPUT = "bad_input"


def run_job(job: Job, *, file: str | None = None) -> Solution:
    """Solve one job and never raise: a failure becomes the Solution.

    Status ``bad_input`` marks input that only this job's values make wrong (found while
    building its problem, e.g. a swept shift speed that breaks the hysteresis band): the caller
    does not store it, goes on with the other jobs and exits with the bad-input code.
    """
    t0 = time.perf_counter()
    try:
        return solve_job(job, file=file)
    except ConfigError as exc:
        return Solution(method=job.method, status=BAD_INPUT, message=str(exc),
                        solve_time_s=time.perf_counter() - t0)
    except InfeasibleDesign as exc:
        return Solution(method=job.method, status="infeasible", message=str(exc),
                        solve_time_s=time.perf_counter() - t0)
    except SolverFailure as exc:
        return Solution(method=job.method, status="failed", message=str(exc),
                        solve_time_s=time.perf_counter() - t0)
    except Exception as exc:  # a bug in one job must not stop the study
        tb = traceback.format_exc(limit=3)
        return Solution(
            method=job.method, status="failed", solve_time_s=time.perf_counter() - t0,
            message=f"internal error ({type(exc).__name__}): {exc}", extra={"error_trace": tb},
        )
