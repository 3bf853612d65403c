"""``method: convex+dp``: size by convex, then run the DP on that design (issue 11).

The DP sees the same method-neutral model (``powertrain.model``) with every size fixed at the
convex optimum and each buffer starting where the convex solution starts; the engine on/off
and the gears, which the convex method decides by heuristics (a threshold on the baseline
power, a shift schedule), are free for the DP. On the same model the DP can only improve on the
convex's schedule, within its grid error, so ``relative_gap = (convex operational - DP
operational) / convex operational`` is >= 0 up to that error; a DP dearer by more than
``DEAREST_DP`` is flagged in the record and the report (docs/results.md, ``dp_check``).

A study with ``cycles:`` (``solve_convex_then_dp_cycles``, issue 26): the convex sizes the one
design over every cycle, the DP runs on each cycle at it, and ``dp_check`` gives the weighted
figures and gap beside each cycle's own check.

This module reaches both methods only through the planner's method table.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError, InfeasibleDesign, SolverFailure
from hevstudy.powertrain.multicycle import (
    call_on_case,
    prefixed_trajectories,
    start_penalty_rate,
    weighted_solution,
)
from hevstudy.results.solution import Solution
from hevstudy.results.writer import split_cycle_trajectories
from hevstudy.schemas.study import Study

#: a DP dearer than the convex design by more than this share is flagged [-]
DEAREST_DP = 5e-3


def fixed_design(study: Study, sol: Solution) -> Study:
    """The study with every sized component fixed at the convex solution's scale, each buffer's
    initial SOC at the solution's, and method ``dp`` [-]."""
    data = study.model_dump()
    for name, size in sol.sizes.items():
        comp = data["components"].get(name)
        if comp is not None and "scale" in comp and "scale" in size:
            comp["scale"] = float(size["scale"])
    for name, comp in data["components"].items():
        if comp.get("type") in ("battery", "supercapacitor"):
            soc0 = sol.extra.get(f"initial_soc_{name}")
            if soc0 is not None:
                comp["soc_initial"] = min(max(float(soc0), comp["soc_min"]), comp["soc_max"])
    data["method"] = "dp"
    data["sweep"] = {}
    return Study.model_validate(data)


def fixed_sizes_at_lower_bound(study: Study) -> Study:
    """The study with every free size at its lower bound (for ``validate``: the DP's checks of
    a design before the convex method has chosen it)."""
    data = study.model_dump()
    for comp in data["components"].values():
        scale = comp.get("scale")
        if isinstance(scale, dict):
            comp["scale"] = float(scale["min"]) if scale["min"] > 0 else float(scale["max"])
    data["method"] = "dp"
    data["sweep"] = {}
    return Study.model_validate(data)


#: figures of one DP run a ``dp_check`` copies from its record
_PER_RUN = (
    "dp_grid",
    "gear_shifts",
    "engine_starts",
    "dp_memory_bytes",
    "dp_backward_s",
    "dp_forward_s",
    "dp_losses",
    "dp_losses_components",
    "engine_on_time_s",
)


def dp_check(convex: Solution, dp: Solution, buffers: list[str]) -> dict[str, Any]:
    """The ``dp_check`` record of a convex design verified by the DP."""
    c_op = (convex.costs_eur_per_100km or {}).get("operational")
    d_op = (dp.costs_eur_per_100km or {}).get("operational") if dp.ok else None
    out: dict[str, Any] = {
        "status": dp.status,
        "fuel_l_per_100km": dp.fuel_l_per_100km,
        "electricity_kwh_per_100km": dp.electricity_kwh_per_100km,
        "costs_eur_per_100km": {"operational": d_op},
        "relative_gap": None,
        "flagged": False,
        "solve_time_s": dp.solve_time_s,
        "message": dp.message,
    }
    for name in buffers:
        for key in (f"initial_soc_{name}", f"final_soc_{name}"):
            if key in dp.extra:
                out[key] = dp.extra[key]
    for key in _PER_RUN:
        if key in dp.extra:
            out[key] = dp.extra[key]
    penalty = dp_penalty_eur_per_100km(dp) if dp.ok else None
    if penalty is not None:
        out["penalty_eur_per_100km"] = penalty
    # the gap compares operational costs (fuel + electricity), which leave the DP's switching
    # penalties out: the convex prices no start, so the penalty itself is no part of a fair
    # comparison; the fuel the DP spends to avoid starts is, and the flag says so
    if c_op is not None and d_op is not None and abs(c_op) > 1e-12:
        gap = (c_op - d_op) / c_op
        out["relative_gap"] = gap
        if gap < -DEAREST_DP:
            out["flagged"] = True
            relaxed = convex.extra.get("relaxation")
            if relaxed:  # a convex program that is a stated relaxation (the power split's)
                why = (
                    f"the convex program is a relaxation ({relaxed}), so a DP above it is "
                    "expected: the gap measures the relaxation, the grid's share included"
                )
            elif dp.extra.get("dp_losses") == "map":
                why = (
                    "the DP solved on the raw efficiency maps (dp_losses: map), not on the "
                    "convex's fitted model: the difference is what the fit costs, or the grid's"
                )
            elif penalty is not None and penalty > 0:
                starts = dp.extra.get("engine_starts")
                over = "" if starts is None else f" over {int(starts)} start(s)"
                why = (
                    f"the DP pays start (and shift) penalties the convex does not price "
                    f"({penalty:.3g} EUR/100 km{over}, left out of both operational costs): "
                    "it burns more fuel to start less, so a DP above the convex is expected; "
                    "the gap holds that trade and the grid's error"
                )
            else:
                why = (
                    "on the same model it can only improve on the convex's schedule, so the "
                    "grid or a model difference is to blame"
                )
            out["flag"] = (
                f"the DP on the convex design costs {-gap:.2%} more than the convex "
                f"solution (more than {DEAREST_DP:.1%}): {why}"
            ) + _fuel_note(convex, dp)
    elif not dp.ok:
        out["flagged"] = True
        out["flag"] = f"the DP on the convex design did not solve: {dp.status}"
    return out


def dp_penalty_eur_per_100km(dp: Solution) -> float | None:
    """The switching penalties [EUR/100 km] a DP record paid in its objective but not in its
    operational cost (starts, and shifts in the parallel DP), None where the record has none:
    the parallel DP's ``penalty_cost_eur_per_100km``, the power-split and conventional DPs'
    ``penalty_eur_per_100km``, the series DPs' ``start_penalty_eur_total`` over the cycle's
    ``distance_m``."""
    e = dp.extra
    for key in ("penalty_cost_eur_per_100km", "penalty_eur_per_100km"):
        if e.get(key) is not None:
            return float(e[key])
    return start_penalty_rate(e)


def _fuel_note(convex: Solution, dp: Solution) -> str:
    """ "" or, where the DP burns more fuel than the convex, a sentence with both figures: a
    design without slack at a limit (the one-long-charge bus's 600 s charge, docs/validation.md)
    leaves a gridded DP short, and the engine makes up the difference."""
    c, d = convex.fuel_l_per_100km, dp.fuel_l_per_100km
    if c is None or d is None or d <= c + 1e-9:
        return ""
    starts = dp.extra.get("engine_starts")
    runs = "" if starts is None else f", {int(starts)} engine start(s)"
    return (
        f"; the DP burns {d:.3g} l/100 km against the convex's {c:.3g}{runs}: where the "
        "convex design leaves no slack at a limit (a charge at its current limit for the whole "
        "window), the DP's gridded controls fall short and the engine makes up the difference "
        "(docs/validation.md)"
    )


SolveFn = Callable[[Study, Cycle, "str | None"], Solution]


def flagged_message(message: str, check: dict[str, Any]) -> str:
    """A record's message with the ``dp_check`` flag appended when the check is flagged."""
    if not check["flagged"]:
        return message
    return (message + "; " if message else "") + "dp_check: " + check["flag"]


def dp_on_design(design: Study, cycle: Cycle, file: str | None, dp_solve: SolveFn) -> Solution:
    """The DP on a fixed design; a design it cannot take or solve becomes a record with that
    status (``bad_input``, ``infeasible``, ``failed``) instead of ending the job."""
    try:
        return dp_solve(design, cycle, file)
    except ConfigError as exc:  # the design is fine; the DP cannot take it
        return Solution(method="dp", status="bad_input", message=str(exc))
    except InfeasibleDesign as exc:
        return Solution(method="dp", status="infeasible", message=str(exc))
    except SolverFailure as exc:
        return Solution(method="dp", status="failed", message=str(exc))


def solve_convex_then_dp(
    study: Study, cycle: Cycle, file: str | None, convex_solve: SolveFn, dp_solve: SolveFn
) -> Solution:
    """Solve by convex, then by DP on the convex design; the convex record with ``dp_check``."""
    t0 = time.perf_counter()
    convex = convex_solve(study, cycle, file)
    if not convex.ok:
        return replace(convex, method="convex+dp")
    fixed = fixed_design(study, convex)
    buffers = list(fixed.of_type("battery", "supercapacitor"))
    dp = dp_on_design(fixed, cycle, file, dp_solve)
    check = dp_check(convex, dp, buffers)
    traj, check["trajectory_columns"] = with_dp_columns(convex.trajectories, dp.trajectories)
    msg = flagged_message(convex.message, check)
    return replace(
        convex,
        method="convex+dp",
        solve_time_s=time.perf_counter() - t0,
        trajectories=traj,
        extra=dict(convex.extra, dp_check=check),
        message=msg,
    )


CyclesSolveFn = Callable[[Study, list, "str | None"], Solution]


def cycle_design(study: Study, sizes: dict[str, dict[str, float]], entry: dict[str, Any]) -> Study:
    """``fixed_design`` of one cycle of a ``cycles:`` convex record: the record's one design
    (``sizes``) and the cycle's own initial SOCs (its ``cycles`` ``entry``)."""
    soc = {k: v for k, v in entry.items() if k.startswith("initial_soc_")}
    return fixed_design(study, Solution(method="convex", status="optimal", sizes=sizes, extra=soc))


def _cycle_convex(entry: dict[str, Any]) -> Solution:
    """One cycle's convex figures (its ``cycles`` entry) as the Solution ``dp_check`` reads."""
    op = entry.get("operational_cost_eur_per_100km")
    return Solution(
        method="convex",
        status=str(entry.get("status")),
        costs_eur_per_100km=None if op is None else {"operational": float(op)},
        fuel_l_per_100km=entry.get("fuel_l_per_100km"),
        electricity_kwh_per_100km=entry.get("electricity_kwh_per_100km"),
    )


def solve_convex_then_dp_cycles(
    study: Study,
    cases: list,
    file: str | None,
    convex_solve: CyclesSolveFn,
    dp_solve: SolveFn,
) -> Solution:
    """``convex+dp`` on a study with ``cycles:``: the convex sizes one design over every cycle,
    then the DP runs on each cycle at that design (from that cycle's initial SOC).

    ``dp_check`` holds the weighted DP figures beside the convex's weighted ones, the same
    fields as for one cycle: ``relative_gap = (convex operational - DP operational) / convex
    operational`` of the yearly costs per 100 km (sum of w_i times each cycle's), and
    ``cycles``, each cycle's own check (``dp_check`` of that cycle). It is flagged when the
    weighted gap or any cycle's is. Each cycle's trajectory file gets the DP's ``dp_`` columns.
    """
    t0 = time.perf_counter()
    convex = convex_solve(study, cases, file)
    if not convex.ok:
        return replace(convex, method="convex+dp")
    entries = {e["name"]: e for e in convex.extra.get("cycles", [])}
    per_traj = split_cycle_trajectories(convex.trajectories) or {}
    names, weights, dps, checks, trajs = [], [], [], [], []
    columns: list[str] = []
    for case, cycle in cases:
        entry = entries.get(case.name, {})
        design = call_on_case(case, cycle_design, case.study, convex.sizes, entry)
        buffers = list(design.of_type("battery", "supercapacitor"))
        dp = dp_on_design(design, cycle, file, dp_solve)
        check = dp_check(_cycle_convex(entry), dp, buffers)
        traj, added = with_dp_columns(per_traj.get(case.name, {}), dp.trajectories)
        columns += [c for c in added if c not in columns]
        names.append(case.name)
        weights.append(case.weight)
        dps.append(dp)
        checks.append({"name": case.name, "weight": case.weight, **check})
        trajs.append((case.name, traj))
    check = dp_check(convex, weighted_solution(names, weights, dps, method="dp"), [])
    for key in _PER_RUN:  # one DP run's figures: each cycle's check has its own
        check.pop(key, None)
    check["solve_time_s"] = float(sum(d.solve_time_s for d in dps))
    check["message"] = "; ".join(f"{n}: {d.message}" for n, d in zip(names, dps) if d.message)
    flags = [f"cycle {c['name']!r}: {c['flag']}" for c in checks if c["flagged"]]
    if flags:
        head = [check["flag"]] if check["flagged"] else []
        check["flagged"], check["flag"] = True, "; ".join(head + flags)
    check["cycles"] = checks
    check["trajectory_columns"] = columns
    return replace(
        convex,
        method="convex+dp",
        solve_time_s=time.perf_counter() - t0,
        trajectories=prefixed_trajectories(trajs),
        extra=dict(convex.extra, dp_check=check),
        message=flagged_message(convex.message, check),
    )


#: the DP's signals beside the convex's in a ``convex+dp`` record's trajectory file
DP_COLUMN_PREFIX = "dp_"


def with_dp_columns(
    convex: dict[str, np.ndarray], dp: dict[str, np.ndarray]
) -> tuple[dict[str, np.ndarray], list[str]]:
    """The convex trajectories with the DP's on the same rows as ``dp_<column>`` columns, and
    the names added (docs/results.md): the check can be replayed and plotted from the one file.

    ``time_s`` and ``speed_mps``, the same cycle's in both, are not repeated; a DP whose
    columns do not have the convex's number of rows (a DP that did not solve has none) adds
    nothing rather than rows a reader would misalign."""
    if not convex or not dp:
        return convex, []
    rows = {np.size(v) for v in convex.values()}
    out = dict(convex)
    added: list[str] = []
    for key, arr in dp.items():
        a = np.asarray(arr)
        same = key in convex and np.shape(convex[key]) == a.shape
        if key in ("time_s", "speed_mps") and same and np.allclose(convex[key], a):
            continue
        if {a.size} != rows:
            return convex, []
        out[DP_COLUMN_PREFIX + key] = a
        added.append(DP_COLUMN_PREFIX + key)
    return out, added
