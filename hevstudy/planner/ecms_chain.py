"""``method: ecms``: the causal controller tuned from the offline optimum (issue 15; the
parallel topology's controller, gear and split per step, issue 24: ``ecms.parallel``).

The equivalence factor comes from the convex solution of the same fixed-size study
(``solver.ecms.equivalence: convex``, the default: the co-state of the buffer energy balance,
``convex.costate``), from a charge-sustaining bisection on the design cycle (``bisection``) or
is given as a number. The controller then runs on the design cycle and, with the same factor,
on each of ``solver.ecms.test_cycles``; with ``compare_dp`` the DP optimum (and the convex
solution) of the same study on each of those cycles is solved beside it and the gaps recorded
(``ecms_check``). This module reaches the other methods only through the planner's method
table (the solve functions are passed in), as ``crosscheck.py`` does.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from hevstudy.cycles.core import Cycle
from hevstudy.cycles.library import list_cycles
from hevstudy.ecms import from_study as ecms
from hevstudy.errors import ConfigError, HevstudyError
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study

SolveFn = Callable[[Study, Cycle, "str | None"], Solution]


def as_method(study: Study, method: str, cycle_name: str | None = None) -> Study:
    """The study for ``method`` (no sweep), on the shipped cycle ``cycle_name`` (once, no
    parking) if given. On another cycle the convex's engine-on thresholds are its default scan:
    thresholds chosen for the design cycle can leave none feasible on a gentler one (UDDS
    with configs/series_phev_ecms.yaml's 10-20 kW: the engine would hardly run)."""
    data = study.model_dump()
    data["method"] = method
    data["sweep"] = {}
    if cycle_name is not None:
        data["cycle"] = {"name": cycle_name}
        data["solver"]["engine_on_thresholds_kw"] = None
    return Study.model_validate(data)


def check_test_cycles(study: Study, file: str | None) -> None:
    """ConfigError naming ``solver.ecms.test_cycles`` for a cycle the library does not ship."""
    known = set(list_cycles())
    for i, name in enumerate(study.solver.ecms.test_cycles):
        if name not in known:
            raise ConfigError(
                f"unknown cycle {name!r}; shipped: {', '.join(sorted(known))}",
                file=file,
                path=f"solver.ecms.test_cycles[{i}]",
            )


def prepare(
    study: Study,
    cycle: Cycle,
    file: str | None,
    convex_prepare: Callable[[Study, Cycle, str | None], object],
    dp_prepare: Callable[[Study, Cycle, str | None], object],
) -> object:
    """The controller's checks (fixed sizes first: bad input naming the free ones), the test
    cycles, and the convex / DP inputs the solve will build."""
    inp = ecms.prepare(study, cycle, file)
    check_test_cycles(study, file)
    opts = study.solver.ecms
    if opts.equivalence == "convex" or opts.compare_dp:
        # compare_dp solves the convex beside the DP too (``solve``): its bad input (backend
        # osqp above limits.osqp_intervals, found in review) is refused here, not left to a
        # bad_input comparison row at run time
        convex_prepare(as_method(study, "convex"), cycle, file)
    if opts.compare_dp:
        dp_prepare(as_method(study, "dp"), cycle, file)
    return inp


def _summary(sol: Solution, battery: str) -> dict[str, Any]:
    """The figures a comparison row needs from any method's record."""
    out: dict[str, Any] = {
        "method": sol.method,
        "status": sol.status,
        "fuel_l_per_100km": sol.fuel_l_per_100km,
        "operational_eur_per_100km": (sol.costs_eur_per_100km or {}).get("operational"),
        "initial_soc": sol.extra.get(f"initial_soc_{battery}"),
        "final_soc": sol.extra.get(f"final_soc_{battery}"),
        "engine_starts": sol.extra.get("engine_starts"),
        "solve_time_s": sol.solve_time_s,
    }
    for key in ("fuel_l_per_100km_soc_corrected", "equivalence_factor", "dp_grid"):
        if key in sol.extra:
            out[key] = sol.extra[key]
    if not sol.ok:
        out["message"] = sol.message
    return out


def _safe(fn: SolveFn, study: Study, cycle: Cycle, file: str | None, method: str) -> Solution:
    try:
        return fn(study, cycle, file)
    except HevstudyError as exc:
        status = "bad_input" if isinstance(exc, ConfigError) else "failed"
        if type(exc).__name__ == "InfeasibleDesign":
            status = "infeasible"
        return Solution(method=method, status=status, message=str(exc))


def _gap(a: float | None, ref: float | None) -> float | None:
    """(a - ref) / ref [-], None when either is missing."""
    if a is None or ref is None or abs(ref) < 1e-12:
        return None
    return (a - ref) / ref


def compare_row(
    name: str, e: Solution, dp: Solution | None, cx: Solution | None, battery: str
) -> dict[str, Any]:
    """One cycle's comparison: the ECMS figures, the DP's and the convex's, and the gaps of the
    fuel (raw and SOC-corrected) to the DP's [-]."""
    row: dict[str, Any] = {"cycle": name, "ecms": _summary(e, battery)}
    if dp is not None:
        row["dp"] = _summary(dp, battery)
        if dp.ok:
            row["fuel_gap_to_dp"] = _gap(e.fuel_l_per_100km, dp.fuel_l_per_100km)
            row["fuel_gap_to_dp_soc_corrected"] = _gap(
                e.extra.get("fuel_l_per_100km_soc_corrected"), dp.fuel_l_per_100km
            )
            row["operational_gap_to_dp"] = _gap(
                (e.costs_eur_per_100km or {}).get("operational"),
                (dp.costs_eur_per_100km or {}).get("operational"),
            )
    if cx is not None:
        row["convex"] = _summary(cx, battery)
    return row


def solve_ecms_chain(
    study: Study, cycle: Cycle, file: str | None, convex_solve: SolveFn, dp_solve: SolveFn
) -> Solution:
    """Factor, controller on the design cycle, test cycles, comparisons (module docstring); the
    ECMS record of the design cycle with ``ecms_check`` (one row per cycle) in ``extra``."""
    t0 = time.perf_counter()
    opts = study.solver.ecms
    inp = ecms.prepare(study, cycle, file)
    battery = inp.problem.buffers[0].name
    extra: dict[str, Any] = {}
    convex: Solution | None = None
    eq = opts.equivalence
    if eq == "convex":
        convex = convex_solve(as_method(study, "convex"), cycle, file)
        costate = (convex.extra.get("costate") or {}).get(battery) if convex.ok else None
        if costate is None or costate.get("equivalence") is None:
            return Solution(
                method="ecms",
                status=convex.status if not convex.ok else "failed",
                message="the convex solve for the equivalence factor gave no co-state: "
                + (convex.message or convex.status),
                solve_time_s=time.perf_counter() - t0,
            )
        s0, source = float(costate["equivalence"]), "convex co-state"
        extra["convex_costate"] = costate
    elif eq == "bisection":
        s0, extra["bisection"] = ecms.bisection_factor(inp)
        source = "bisection on the design cycle"
    else:
        s0, source = float(eq), "solver.ecms.equivalence"
    t1 = time.perf_counter()
    r = ecms.run(inp, s0)
    sol = ecms.solution(
        inp, r, s0, source, cycle, solve_time_s=time.perf_counter() - t1, extra=extra
    )
    rows = []
    dp = _safe(dp_solve, as_method(study, "dp"), cycle, file, "dp") if opts.compare_dp else None
    if opts.compare_dp and convex is None:  # the convex solution beside it on the design cycle
        convex = _safe(convex_solve, as_method(study, "convex"), cycle, file, "convex")
    cx_row = convex if opts.compare_dp else None
    rows.append(compare_row(study.cycle_spec.name or "design cycle", sol, dp, cx_row, battery))
    for name in opts.test_cycles:
        ts = as_method(study, "ecms", name)
        tc = mission_cycle(ts, Path("."), file=file)
        try:
            e = ecms.solve_ecms_study(ts, tc, file, s0=s0, source=source)
        except HevstudyError as exc:
            e = Solution(method="ecms", status="infeasible", message=str(exc))
        dp_t = cx_t = None
        if opts.compare_dp:
            dp_t = _safe(dp_solve, as_method(ts, "dp"), tc, file, "dp")
            cx_t = _safe(convex_solve, as_method(ts, "convex"), tc, file, "convex")
        rows.append(compare_row(name, e, dp_t, cx_t, battery))
    check: dict[str, Any] = {"rows": rows}
    if dp is not None and dp.ok:
        check["fuel_gap_to_dp"] = rows[0].get("fuel_gap_to_dp")
        check["fuel_gap_to_dp_soc_corrected"] = rows[0].get("fuel_gap_to_dp_soc_corrected")
        check["dp_fuel_l_per_100km"] = dp.fuel_l_per_100km
    msg = sol.message
    if check.get("fuel_gap_to_dp") is not None:
        msg += f"; fuel {check['fuel_gap_to_dp']:+.2%} against the DP optimum"
    return replace(
        sol,
        solve_time_s=time.perf_counter() - t0,
        extra=dict(sol.extra, ecms_check=check),
        message=msg,
    )
