"""``method: alternate``: convex sizing and DP scheduling in turn (issue 15, the convex paper's
"engine on/off beyond the threshold heuristic").

The convex method cannot decide integers: it takes the engine on/off (eq. 47, a threshold on
the baseline power searched in an outer loop) and the gears (a shift schedule) from outside.
The DP decides them, but only for a fixed design. This method alternates the two on the same
method-neutral model:

0. the convex method with its threshold search (sizes s0, total cost C0), as ``method: convex``;
1. the DP on design s_k (``crosscheck.fixed_design``: sizes and initial SOCs fixed, engine and
   gears free) gives an engine schedule (and, for a parallel car, a gear sequence);
2. the convex method on that schedule, sizes free, gives s_{k+1} and C_{k+1};

and stops when a round lowers the total cost (under another ``objective``, its value) by less
than ``alternate_rel_tol`` (share of the cost), when the DP or the convex solve fails, or
after ``alternate_max_rounds`` rounds. The answer is the cheapest convex design found, its
record with ``alternation`` (every round) and the ``dp_check`` of the DP run on that design.

Each round can only lower the cost up to the DP's grid error: the convex solve of round k+1 may
keep the sizes of round k, and at those sizes the DP's schedule costs (on the DP's grid) no
more than the convex's. On the performance part of a mission the engine stays on, as in the
threshold search (``solve_convex``'s ``performance_engine="on"``), so that the acceleration
requirement does not rest on what the buffers happen to hold.

This module reaches both methods only through the functions the planner's method table passes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError, InfeasibleDesign, SolverFailure
from hevstudy.planner.crosscheck import (
    SolveFn,
    dp_check,
    dp_on_design,
    fixed_design,
    flagged_message,
)
from hevstudy.powertrain.objective import objective_value
from hevstudy.powertrain.problem import performance_mask
from hevstudy.powertrain.schedule import schedule_on_intervals
from hevstudy.results.solution import Solution
from hevstudy.schemas.solver_options import AlternateOptions
from hevstudy.schemas.study import Study

ScheduledSolveFn = Callable[[Study, Cycle, "str | None", np.ndarray], Solution]


def _total(sol: Solution) -> float:
    costs = sol.costs_eur_per_100km or {}
    total = costs.get("total")
    return float(total) if total is not None else float("inf")


def _minimised(sol: Solution, study: Study) -> float:
    """What the rounds compare: the total cost, or under another ``objective`` its value."""
    if study.objective == "cost" or sol.fuel_l_per_100km is None:
        return _total(sol)
    v = objective_value(
        study, sol.fuel_l_per_100km, sol.electricity_kwh_per_100km, sol.costs_eur_per_100km
    )
    return float("inf") if v is None else v


def dp_schedule(dp: Solution, cycle: Cycle) -> tuple[np.ndarray, Cycle]:
    """The engine state per interval of ``cycle`` [-] from a DP record, and ``cycle`` with the
    DP's gears as its gear column when the DP chose gears (a parallel car)."""
    starts = cycle.time_s[:-1]
    on = schedule_on_intervals(dp.trajectories, starts, "engine_on") > 0.5
    perf = performance_mask(cycle)
    if perf is not None:
        on = on | perf
    if "gear" in dp.trajectories:
        gear = np.rint(schedule_on_intervals(dp.trajectories, starts, "gear")).astype(int)
        cycle = replace(cycle, gear=np.append(gear, gear[-1]))
    return on, cycle


def _round(k: int, source: str, convex: Solution) -> dict[str, Any]:
    """One round's convex figures in the ``alternation`` record."""
    costs = convex.costs_eur_per_100km or {}
    return {
        "round": k,
        "schedule": source,
        "status": convex.status,
        "total_eur_per_100km": costs.get("total"),
        "operational_eur_per_100km": costs.get("operational"),
        "component_eur_per_100km": costs.get("component"),
        "fuel_l_per_100km": convex.fuel_l_per_100km,
        "scales": {n: s.get("scale") for n, s in convex.sizes.items() if "scale" in s},
    }


def _dp_fields(dp: Solution) -> dict[str, Any]:
    """What the DP on a round's design found, in that round's ``alternation`` record."""
    out: dict[str, Any] = {
        "dp_status": dp.status,
        "dp_operational_eur_per_100km": (dp.costs_eur_per_100km or {}).get("operational"),
        "dp_engine_on_fraction": dp.extra.get("engine_on_fraction"),
    }
    if "gear_shifts" in dp.extra:
        out["dp_gear_shifts"] = dp.extra["gear_shifts"]
    return out


def solve_alternating(
    study: Study,
    cycle: Cycle,
    file: str | None,
    convex_solve: SolveFn,
    convex_on_schedule: ScheduledSolveFn,
    dp_solve: SolveFn,
) -> Solution:
    """Alternate convex sizing and DP scheduling (module docstring); the cheapest convex
    record with ``alternation`` and ``dp_check`` in ``extra``."""
    t0 = time.perf_counter()
    fields = AlternateOptions.model_fields
    opts = AlternateOptions.model_validate(
        {k: v for k, v in study.solver.options.items() if k in fields}
    )
    max_rounds, rel_tol = opts.alternate_max_rounds, opts.alternate_rel_tol
    best = convex_solve(study, cycle, file)
    if not best.ok:
        return replace(best, method="alternate")
    buffers = list(study.of_type("battery", "supercapacitor"))
    rounds = [_round(0, "threshold search", best)]
    best_dp: Solution | None = None
    stop = f"{max_rounds} rounds"
    for k in range(1, max_rounds + 1):
        dp = dp_on_design(fixed_design(study, best), cycle, file, dp_solve)
        rounds[-1].update(_dp_fields(dp))
        best_dp = dp
        if not dp.ok:
            stop = f"the DP on the design of round {k - 1} did not solve ({dp.status})"
            break
        on, cyc = dp_schedule(dp, cycle)
        try:
            nxt = convex_on_schedule(study, cyc, file, on)
        except (ConfigError, InfeasibleDesign, SolverFailure) as exc:
            stop = f"the convex solve on the DP's schedule failed: {exc}"
            rounds.append({"round": k, "schedule": "dp", "status": "failed", "message": str(exc)})
            break
        rounds.append(_round(k, "dp", nxt))
        if not nxt.ok:
            stop = f"the convex solve on the DP's schedule ended {nxt.status}"
            break
        was, now = _minimised(best, study), _minimised(nxt, study)
        gain = (was - now) / max(abs(was), 1e-12)
        rounds[-1]["gain"] = gain
        if gain > 0:
            best, best_dp = nxt, None
        if gain <= rel_tol:
            stop = f"round {k} lowered the total cost by {gain:.2e} (<= {rel_tol:g})"
            break
    if best_dp is None:  # the DP on the final design, for its dp_check
        best_dp = dp_on_design(fixed_design(study, best), cycle, file, dp_solve)
    check = dp_check(best, best_dp, buffers)
    first = rounds[0]["total_eur_per_100km"]
    alternation = {
        "rounds": rounds,
        "stop": stop,
        "threshold_search_total_eur_per_100km": first,
        "total_eur_per_100km": _total(best),
        "relative_gain": (first - _total(best)) / first if first else None,
    }
    msg = flagged_message(best.message, check)
    return replace(
        best,
        method="alternate",
        solve_time_s=time.perf_counter() - t0,
        extra=dict(best.extra, alternation=alternation, dp_check=check),
        message=msg,
    )
