"""Run one job: the mission cycle, then the solver its method names. Executors call this."""

from __future__ import annotations

import contextlib
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError, InfeasibleDesign, SolverFailure
from hevstudy.planner.alternate import solve_alternating
from hevstudy.planner.crosscheck import (
    fixed_sizes_at_lower_bound,
    solve_convex_then_dp,
    solve_convex_then_dp_cycles,
)
from hevstudy.planner.jobs import Job
from hevstudy.powertrain.checks import with_model_fit
from hevstudy.powertrain.co2 import with_co2
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.multicycle import call_on_case, mission_cases, weighted_solution
from hevstudy.powertrain.objective import with_objective
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study


@dataclass(frozen=True)
class MethodEntry:
    """What the planner needs of a method: build its input without solving (``validate``), and
    solve a job (``run``). Each method's adapter lives in its own package."""

    prepare: Callable[[Study, Cycle, str | None], object]
    solve: Callable[[Study, Cycle, str | None], Solution]
    # a study with ``cycles:``: each cycle with its mission cycle (powertrain.multicycle);
    # None: the method refuses several cycles (``cycles_refused`` says why)
    prepare_cycles: Callable[[Study, list, str | None], object] | None = None
    solve_cycles: Callable[[Study, list, str | None], Solution] | None = None
    cycles_refused: str = ""


def _convex() -> MethodEntry:
    from hevstudy.convex import from_study, multicycle

    def solve_cycles(study: Study, cases: list, file: str | None) -> Solution:
        sol = multicycle.solve_convex_cycles_study(study, cases, file)
        # a conventional car's record names no motor (one cycle: solve_convex_study does it)
        return from_study.without_motor(sol) if study.topology == "conventional" else sol

    return MethodEntry(
        from_study.prepare,
        from_study.solve_convex_study,
        multicycle.prepare_cycles,
        solve_cycles,
    )


def _no_co2_cap(method: str, fn: Callable) -> Callable:
    """``fn`` (a prepare or solve of ``method``) refusing a study with a CO2 cap: the cap is a
    constraint of the convex sizing program; a DP or a controller of a fixed design minimises
    the cost, and a cap on it would be a Lagrangian search the tool does not do."""

    def wrapped(study: Study, cases: object, file: str | None) -> object:
        if study.emissions.co2_cap_g_per_km is not None:
            raise ConfigError(
                f"method {method} does not take a CO2 cap (a constraint of the convex sizing)",
                file=file,
                path="emissions.co2_cap_g_per_km",
                hint="use method convex or convex+dp, or price CO2 with prices.co2_eur_per_t "
                "or weigh it with objective (co2, or {cost_per_eur, co2_per_kg})",
            )
        return fn(study, cases, file)

    return wrapped


def _dp() -> MethodEntry:
    from hevstudy.dp import from_study

    return MethodEntry(
        _no_co2_cap("dp", from_study.prepare),
        _no_co2_cap("dp", from_study.solve_dp_study),
        _no_co2_cap("dp", from_study.prepare_cycles),
        _no_co2_cap("dp", from_study.solve_dp_cycles_study),
    )


def _dp_check() -> MethodEntry:
    """The DP as the check of a convex design: the design meets the cap; the check minimises
    the cost of that design (its CO2 is reported beside)."""
    from hevstudy.dp import from_study

    return MethodEntry(
        from_study.prepare,
        from_study.solve_dp_study,
        from_study.prepare_cycles,
        from_study.solve_dp_cycles_study,
    )


def _convex_dp() -> MethodEntry:
    convex, dp = _convex(), _dp_check()

    def prepare(study: Study, cycle: Cycle, file: str | None) -> object:
        prob = convex.prepare(study, cycle, file)
        # the DP's own checks (one buffer, its options, the grid limits) on a design standing in
        # for the convex's: every size at its lower bound. That design may be unable to follow
        # the cycle where the convex's will: infeasibility is not bad input, so it is let pass
        with contextlib.suppress(InfeasibleDesign):
            dp.prepare(fixed_sizes_at_lower_bound(study), cycle, file)
        return prob

    def solve(study: Study, cycle: Cycle, file: str | None) -> Solution:
        return solve_convex_then_dp(study, cycle, file, convex.solve, dp.solve)

    def prepare_cycles(study: Study, cases: list, file: str | None) -> object:
        assert convex.prepare_cycles is not None and dp.prepare_cycles is not None
        prob = convex.prepare_cycles(study, cases, file)
        # as for one cycle: the DP's checks on each cycle at the sizes' lower bounds
        low = [(replace(c, study=fixed_sizes_at_lower_bound(c.study)), cyc) for c, cyc in cases]
        with contextlib.suppress(InfeasibleDesign):
            dp.prepare_cycles(fixed_sizes_at_lower_bound(study), low, file)
        return prob

    def solve_cycles(study: Study, cases: list, file: str | None) -> Solution:
        assert convex.solve_cycles is not None
        return solve_convex_then_dp_cycles(study, cases, file, convex.solve_cycles, dp.solve)

    return MethodEntry(prepare, solve, prepare_cycles, solve_cycles)


def _alternate() -> MethodEntry:
    from hevstudy.convex import from_study as convex_from_study

    convex, dp = _convex(), _dp_check()
    both = _convex_dp()

    def on_schedule(study: Study, cycle: Cycle, file: str | None, on: np.ndarray) -> Solution:
        return convex_from_study.solve_convex_study(study, cycle, file, engine_on=on)

    def solve(study: Study, cycle: Cycle, file: str | None) -> Solution:
        return solve_alternating(study, cycle, file, convex.solve, on_schedule, dp.solve)

    return MethodEntry(both.prepare, solve)


def _ecms() -> MethodEntry:
    from hevstudy.planner import ecms_chain

    convex, dp = _convex(), _dp()

    def prepare(study: Study, cycle: Cycle, file: str | None) -> object:
        return ecms_chain.prepare(study, cycle, file, convex.prepare, dp.prepare)

    def solve(study: Study, cycle: Cycle, file: str | None) -> Solution:
        return ecms_chain.solve_ecms_chain(study, cycle, file, convex.solve, dp.solve)

    # ``cycles:``: the controller on each cycle of the one design, each with its own factor
    # (the convex's co-state or bisection on that cycle), weighted as the DP's cycles are
    def prepare_cycles(study: Study, cases: list, file: str | None) -> object:
        return [call_on_case(case, prepare, case.study, cyc, file) for case, cyc in cases]

    def solve_cycles(study: Study, cases: list, file: str | None) -> Solution:
        sols = [call_on_case(case, solve, case.study, cyc, file) for case, cyc in cases]
        names = [c.name for c, _ in cases]
        return weighted_solution(names, [c.weight for c, _ in cases], sols, method="ecms")

    return MethodEntry(
        _no_co2_cap("ecms", prepare),
        _no_co2_cap("ecms", solve),
        _no_co2_cap("ecms", prepare_cycles),
        _no_co2_cap("ecms", solve_cycles),
    )


#: method name -> its entry, imported when first used (``import hevstudy`` stays light). The
#: only place that knows every method: ``convex`` and ``dp`` never import each other.
METHODS: dict[str, Callable[[], MethodEntry]] = {
    "convex": _convex,
    "dp": _dp,
    "convex+dp": _convex_dp,
    "alternate": _alternate,
    "ecms": _ecms,
}


def method_entry(method: str, *, file: str | None = None) -> MethodEntry:
    """The prepare/solve pair of ``method``; ConfigError naming ``method`` when unknown."""
    if method not in METHODS:
        raise ConfigError(
            f"unknown method {method!r}; expected one of {', '.join(METHODS)}",
            file=file,
            path="method",
        )
    return METHODS[method]()


def solve_job(job: Job, *, file: str | None = None) -> Solution:
    """Solve one job; raises HevstudyError subclasses for bad designs and bad input."""
    entry = method_entry(job.method, file=file)
    if job.study.cycles is not None:
        cases = mission_cases(job.study, job.base_dir, file=file)
        sol = cycles_entry(entry, job.method, file)[1](job.study, cases, file)
    else:
        cycle = mission_cycle(job.study, job.base_dir, file=file)
        sol = entry.solve(job.study, cycle, file)
    # the fit of every fitted loss model, and the CO2 of every fuel figure, in every method's
    # record (cycles: and ECMS included)
    sol = with_objective(with_co2(with_model_fit(sol, job.study), job.study), job.study)
    return with_baseline(sol, job, file=file)


#: the figures ``saved_vs_baseline`` compares: record key -> where it is in a record
SAVED_FIGURES = {
    "fuel_l_per_100km": ("fuel_l_per_100km",),
    "cost_eur_per_100km": ("costs_eur_per_100km", "total"),
    "operational_cost_eur_per_100km": ("costs_eur_per_100km", "operational"),
    "co2_ttw_g_per_km": ("co2_ttw_g_per_km",),
    "co2_wtw_g_per_km": ("co2_wtw_g_per_km",),
}


def _figure(rec: dict, where: tuple[str, ...]) -> float | None:
    """The finite number at the path ``where`` of record ``rec``, else None."""
    node: object = rec
    for key in where:
        node = node.get(key) if isinstance(node, dict) else None
    if isinstance(node, bool) or not isinstance(node, (int, float)):
        return None
    return float(node) if np.isfinite(node) else None


def saved_vs_baseline(hybrid: dict, baseline: dict) -> dict[str, dict[str, float | None]]:
    """What the hybrid's record saves against the baseline's, per figure of ``SAVED_FIGURES``:
    ``absolute`` = baseline - hybrid (positive: saved) [the figure's unit], ``relative`` =
    that over the baseline's [-] (None where the baseline's is 0)."""
    out: dict[str, dict[str, float | None]] = {}
    for name, where in SAVED_FIGURES.items():
        b, h = _figure(baseline, where), _figure(hybrid, where)
        if b is None or h is None:
            continue
        out[name] = {"absolute": b - h, "relative": (b - h) / b if b else None}
    return out


def with_baseline(sol: Solution, job: Job, *, file: str | None = None) -> Solution:
    """``sol`` with its study's conventional baseline (``study.baseline``) solved on the same
    cycle(s), performance run and prices (``jobs.baseline_study``): ``baseline`` (its method,
    status, fuel, costs, CO2 and, from the DP, the gear rule's fuel) and ``saved_vs_baseline``
    (``saved_vs_baseline``, only when the baseline solved) in ``extra``; unchanged without a
    baseline or for a failed job."""
    from hevstudy.planner.jobs import baseline_study

    if job.study.baseline is None or not sol.ok:
        return sol
    study = baseline_study(job.study, job.base_dir, file)
    assert study is not None
    # never raises: a baseline that fails on this job's cycle (an engine too weak for its
    # performance run, bad input only the job's values make) leaves the job's own result
    # standing, with the baseline's status and message beside it
    base = run_job(replace(job, study=study, method=study.method), file=file)
    rec: dict = {
        "file": job.study.baseline,
        "method": study.method,
        "status": base.status,
        "fuel_l_per_100km": base.fuel_l_per_100km,
        "costs_eur_per_100km": base.costs_eur_per_100km,
    }
    for key in ("co2_ttw_g_per_km", "co2_wtw_g_per_km", "rule_based", "dp_check"):
        if key in base.extra:
            rec[key] = base.extra[key]
    rec["sizes"] = base.sizes
    if base.message:
        rec["message"] = base.message
    extra = dict(sol.extra, baseline=rec)
    if base.ok:
        hybrid = {
            "fuel_l_per_100km": sol.fuel_l_per_100km,
            "costs_eur_per_100km": sol.costs_eur_per_100km,
            **sol.extra,
        }
        extra["saved_vs_baseline"] = saved_vs_baseline(hybrid, rec)
    return replace(sol, extra=extra)


def cycles_entry(entry: MethodEntry, method: str, file: str | None) -> tuple[Callable, Callable]:
    """(prepare, solve) of ``method`` for a study with ``cycles:``; ConfigError when the method
    refuses several cycles."""
    if entry.prepare_cycles is None or entry.solve_cycles is None:
        raise ConfigError(
            entry.cycles_refused or f"method {method} takes one cycle, not cycles:",
            file=file,
            path="method",
            hint="use method convex or dp with cycles:",
        )
    return entry.prepare_cycles, entry.solve_cycles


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
        return Solution(
            method=job.method,
            status=BAD_INPUT,
            message=str(exc),
            solve_time_s=time.perf_counter() - t0,
        )
    except InfeasibleDesign as exc:
        return Solution(
            method=job.method,
            status="infeasible",
            message=str(exc),
            solve_time_s=time.perf_counter() - t0,
        )
    except SolverFailure as exc:
        return Solution(
            method=job.method,
            status="failed",
            message=str(exc),
            solve_time_s=time.perf_counter() - t0,
        )
    except Exception as exc:  # a bug in one job must not stop the study
        tb = traceback.format_exc(limit=3)
        return Solution(
            method=job.method,
            status="failed",
            solve_time_s=time.perf_counter() - t0,
            message=f"internal error ({type(exc).__name__}): {exc}",
            extra={"error_trace": tb},
        )
