"""Scale of the convex sizing problem: build, cvxpy canonicalisation, Clarabel solve, memory.

A series plug-in car that sizes its battery (benchmarks/studies/series_plugin_scale.yaml: battery
scale free in [0.1, 4] with its price and mass, Saft cells with an SOC-dependent OCV and current
limits, charging while parked for 10 min or more, engine on above 10 kW of baseline power) on
WLTC class 3b (1,800 steps), on WLTC 3b repeated 10 times (18,000 steps) and on the 83,042-step
long-haul cycle. Each case runs in its own process so that ``peak_mb``
(the process's peak resident memory) belongs to it. One JSON line per case:
  {"case", "refinement", "n_steps", "cycle_samples", "build_s", "compile_s", "solve_s",
   "wall_s", "peak_mb", "status", "iterations", "n_soc", "objective", "load_avg_1min"}
(``n_soc``: second-order cones written as ``cp.SOC``; the straightforward model's ``square``
and ``geo_mean`` add about two per interval in cvxpy's canonicalisation.) Two further cases
take the issue's reference problem class, a constant-OCV battery with a symmetric current
limit, on the long haul.
Clarabel's iterative refinement: "auto" (the tool's default: off, and a second solve with it
when the first is short of optimal) and "on" from the start.

The yardstick (issue 13): ``straightforward_long_haul`` is the same problem written plainly in
cvxpy and solved by Clarabel with cvxpy's defaults (``straightforward_model``). ``--pair R``
(default 2) runs it and the tool's ``long_haul`` alternately, R times each (A B A B, so that
the load of a shared machine hits both alike), each in its own process, then prints a line
  {"case": "ratio", "tool", "reference", "process_ratio", "clarabel_ratio", "wall_ratio", ...}
of the medians (tool / reference). Figures per case also: ``process_s`` (CPU time of the
process over ``wall_s``: robust on a busy machine), ``clarabel_s`` (the solver's own time of its
last solve), ``per_iteration_s`` and ``limit_solves`` (solves of the tool's model: 2 or more
when the current-limit check of ``hevstudy.convex.limits`` gave intervals their cone back).
``--reference`` takes several cases: each round runs ``long_haul`` and then each of them, and one
ratio line per reference follows. ``straightforward_long_haul_refinement_off`` and
``straightforward_long_haul_simple_refinement_off`` are the two yardsticks with Clarabel's
iterative refinement off (cheaper iterations, both end "optimal_inaccurate"): the most generous
yardsticks. ``--reference long_haul_engine_on_cones`` pairs the tool's long haul with its
formulation before 2026-12-21 (third session: the current-limit cone where the engine is on,
every energy-window row), ``long_haul_every_window_row`` with only the window rows back
(docs/benchmarks.md).
``--cases long_haul_banded`` (or ``wltc10_banded``) solves the tool's conic data by Clarabel
and by the experimental banded interior-point solver in one process (``run_banded_case``).
Usage: python benchmarks/convex_scale.py [--cases wltc wltc10 long_haul ...] [--refinement auto]
       [--pair 2] [--reference CASE ...]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "benchmarks" / "studies" / "series_plugin_scale.yaml"
CONSTANT_OCV = [
    "components.battery.cell.capacitance_f=null",
    "components.battery.max_charge_current_a=150",
]
CASES = {
    "wltc": ["cycle.name=wltc_class3b"],
    "wltc10": ["cycle.name=wltc_class3b", "cycle.repeat=10"],
    "long_haul": ["cycle.name=long_haul"],
    # the same study with every standstill merged into steps of at most 60 s
    # (cycle.standstill_max_dt_s): 34,328 steps instead of 83,042
    "long_haul_merged": ["cycle.name=long_haul", "cycle.standstill_max_dt_s=60"],
    # the problem class of the reference figures: a constant-OCV battery with a
    # symmetric current limit (one cone per interval for the battery instead of two)
    # (standstill_max_dt_s=0: every 1 s step, no merge)
    "long_haul_constant_ocv": [
        "cycle.name=long_haul",
        *CONSTANT_OCV,
        "cycle.standstill_max_dt_s=0",
    ],
    # ... as the tool runs it: standstills merged into steps of at most 120 s without being
    # asked, because with a constant OCV the merge is exact (docs/cycles.md)
    "long_haul_constant_ocv_auto": ["cycle.name=long_haul", *CONSTANT_OCV],
    # the same problem as long_haul written straightforwardly in cvxpy (straightforward_model)
    "straightforward_long_haul": ["cycle.name=long_haul"],
    # the yardstick ("on a simpler model", about 19 s): the reference problem class
    # (constant OCV, symmetric current limit) written straightforwardly, every 1 s step
    "straightforward_long_haul_simple": [
        "cycle.name=long_haul",
        *CONSTANT_OCV,
        "cycle.standstill_max_dt_s=0",
    ],
}
#: the tool's long haul as before 2026-12-21 (third session), for A/B runs against
#: ``long_haul`` (``--pair 1 --reference long_haul_engine_on_cones``): the current limit's
#: hypograph cone kept where the engine is on (``limits.RELAXED_ROW_WHERE_ENGINE_ON`` False)
#: and every energy-window row (``limits.PRUNE_IMPLIED_WINDOW`` False); the second case has
#: only the window rows back
CASES["long_haul_engine_on_cones"] = ["cycle.name=long_haul"]
CASES["long_haul_every_window_row"] = ["cycle.name=long_haul"]
ENGINE_ON_CONES = {"long_haul_engine_on_cones"}
EVERY_WINDOW_ROW = {"long_haul_every_window_row"}
AB_CASES = ENGINE_ON_CONES | EVERY_WINDOW_ROW
#: the two yardsticks with Clarabel's iterative refinement off, the one setting a user who read
#: Clarabel's documentation might change (the most generous yardsticks: each iteration is
#: cheaper, but both end "optimal_inaccurate", measured 2026-12-21, fourth session)
CASES["straightforward_long_haul_refinement_off"] = CASES["straightforward_long_haul"]
CASES["straightforward_long_haul_simple_refinement_off"] = CASES["straightforward_long_haul_simple"]
#: the tool's conic data solved by Clarabel and by the experimental banded interior-point
#: solver (hevstudy.convex.ipm_banded) one after the other in one process (run_banded_case;
#: docs/benchmarks.md "Convex: a banded interior-point path"); not in the default run
CASES["long_haul_banded"] = CASES["long_haul"]
CASES["wltc10_banded"] = CASES["wltc10"]
BANDED = {"long_haul_banded", "wltc10_banded"}
#: cases run by straightforward_model instead of the tool
STRAIGHTFORWARD = {
    "straightforward_long_haul",
    "straightforward_long_haul_simple",
    "straightforward_long_haul_refinement_off",
    "straightforward_long_haul_simple_refinement_off",
}
PAIR = ("long_haul", "straightforward_long_haul")


def straightforward_model(problem, engine_on):
    """The long-haul sizing problem written the way an engineer would in plain cvxpy.

    Variables per step in kW and kWh (a scaling any engineer applies): engine output, motor
    mechanical power, motor loss, battery internal power, battery loss, grid power, energy,
    current-limit hypograph; one scalar battery scale. The physics are those of the tool's model
    (``hevstudy.convex.build``), read from the same ``Problem``:

    - wheel demand affine in the mass, final drive ``P_mot >= demand / eta`` and
      ``P_mot >= eta * demand`` (relaxed wheel balance, friction brake free), motor limits per
      speed on every step, motor loss ``L_M >= a0 + a1 P + a2 P^2`` by ``cp.square`` (the motor
      size is fixed in this study);
    - EGU fuel ``sum dt (P + a0 on + a1 P + a2 P^2)``, output pinned to 0 where off by
      ``cp.multiply(on, x)``;
    - battery: ``E[k+1] = E[k] - dt P_s``, window ``n0 e_min s <= E <= n0 e_max s``,
      ``E[N] = E[0]``, loss ``L_B >= R P_s^2 / (n0 u0^2 s + 2 E / C)`` as a rotated cone
      (``cp.quad_over_lin`` takes only a scalar denominator, cvxpy issue 1197; a loop of
      scalar ones takes minutes to compile, convex.md), current limits
      ``i_min sqrt(n0 s D) <= P_s <= i_max sqrt(n0 s D)`` by ``cp.geo_mean(..., axis=1)``
      (``axis=0`` is wrong in cvxpy 1.9, convex.md);
    - grid power ``0 <= P_grid <= 11 kW`` where connected (``cp.multiply(available, x)``),
      electricity at the plug ``P_grid / eta``; bus ``P_eng + P_s - L_B + P_grid = P_mot + L_M
      + aux`` as an equality;
    - objective: the same EUR per 100 km (``build.price_values``) with the tool's 1e-3 EUR/kWh
      tie-break price on the two loss epigraphs, so that both optima are the same number.

    Differences from the tool's model: variables on every step (the tool has none for the
    motor at standstill, the engine where off or the grid where unplugged), motor limits and
    both final-drive rows on every step, the motor loss through cvxpy's ``square`` (one cone
    and auxiliary rows per step), energies in kWh and the size in plain scale units, cvxpy's
    default ("CPP") canonicalisation backend and Clarabel's defaults (iterative refinement on).
    Only for a series car with one battery, fixed engine, motor and charger sizes and no
    thermal model (this study); raises ValueError otherwise.
    """
    import cvxpy as cp
    import numpy as np

    from hevstudy.convex.build import price_values

    p = problem
    d, mot, eng, ch = p.demand, p.motor, p.engine, p.charger
    if p.topology != "series" or len(p.buffers) != 1 or eng is None or ch is None:
        raise ValueError("the straightforward model covers a series car with one battery")
    b = p.buffers[0]
    if not (mot.scale.fixed and eng.scale.fixed and ch.scale.fixed) or b.thermal is not None:
        raise ValueError("the straightforward model sizes the battery only")
    n = d.n
    dt_h = d.dt_s / 3600.0
    on = np.asarray(engine_on, float)
    plug = np.asarray(ch.available, float)
    prices = price_values(p)

    s = cp.Variable(name="s")  # battery scale [-]
    x_eng = cp.Variable(n)  # engine output where on [kW]
    P_mot = cp.Variable(n)  # motor mechanical power [kW]
    L_mot = cp.Variable(n)  # motor loss [kW]
    P_s = cp.Variable(n)  # battery internal power [kW]
    L_b = cp.Variable(n)  # battery loss [kW]
    x_grid = cp.Variable(n)  # grid power where plugged in [kW]
    E = cp.Variable(n + 1)  # battery energy [kWh]
    P_eng = cp.multiply(on, x_eng)
    P_grid = cp.multiply(plug, x_grid)

    mass = d.mass_fixed_kg + sum(
        c.mass_kg_fixed + c.mass_kg_per_scale * c.scale.lower for c in (mot, eng)
    )
    mass = mass + b.mass_kg_fixed + b.mass_kg_per_scale * s
    demand = d.wheel_power_fixed_w / 1e3 + d.wheel_power_per_kg_w / 1e3 * mass
    eta = p.final_drive_efficiency
    s_m = mot.scale.lower
    cons = [
        s >= b.scale.lower,
        s <= b.scale.upper,
        P_mot >= demand / eta,
        P_mot >= eta * demand,
        P_mot <= mot.power_max_w / 1e3 * s_m,
        P_mot >= mot.power_min_w / 1e3 * s_m,
        L_mot
        >= mot.loss_a0_w / 1e3 * s_m
        + cp.multiply(mot.loss_a1, P_mot)
        + cp.multiply(mot.loss_a2_per_w * 1e3 / s_m, cp.square(P_mot)),
        x_eng >= 0,
        x_eng <= eng.power_max_w / 1e3 * eng.scale.lower,
        x_grid >= 0,
        x_grid <= min(b.grid_power_max_w, ch.power_max_w * ch.scale.lower) / 1e3,
        P_eng + P_s - L_b + P_grid == P_mot + L_mot + p.auxiliary_power_w / 1e3 + np.zeros(n),
        E[1:] == E[:-1] - cp.multiply(dt_h, P_s),
        E >= b.n_cells * b.cell_energy_min_j / 3.6e6 * s,
        E <= b.n_cells * b.cell_energy_max_j / 3.6e6 * s,
        E[n] == E[0],
    ]
    # L_b D >= R P_s^2 with D = n0 u0^2 s + 2 E / C [V^2]: ||(2 sqrt(R') P_s, D - L_b)|| <= D + L_b
    D = b.n_cells * b.cell_u0_v**2 * s + (2.0 * 3.6e6 / b.cell_capacitance_f) * E[:-1]
    k = b.cell_resistance_ohm * 1e3  # loss [kW] = k P_s[kW]^2 / D[V^2]
    cons.append(cp.SOC(D + L_b, cp.vstack([2.0 * np.sqrt(k) * P_s, D - L_b]), axis=0))
    # current i = P_s / (s n0 u): i_min sqrt(n0 s D) <= P_s <= i_max sqrt(n0 s D) [kW]
    if not np.isfinite(b.cell_capacitance_f):
        # constant OCV (the simpler model): sqrt(n0 s D) = n0 u0 s, the limits are linear
        G = b.n_cells * b.cell_u0_v * s
    else:
        G = _geo_mean_limit(cp, b, s, D, n)
    cons += [P_s <= b.cell_i_max_a / 1e3 * G, P_s >= b.cell_i_min_a / 1e3 * G]

    fuel_kwh = dt_h @ (
        (1.0 + eng.loss_a1) * P_eng + eng.loss_a0_w / 1e3 * eng.scale.lower * on
    ) + cp.sum_squares(
        cp.multiply(np.sqrt(dt_h * eng.loss_a2_per_w * 1e3 / eng.scale.lower), P_eng)
    )
    plug_kwh = dt_h @ P_grid / ch.efficiency
    component = 0.0
    for name, c in (("motor", mot), ("engine", eng), ("charger", ch)):
        component += prices[f"{name}-cost_fixed_weighted"]
        component += prices[f"{name}-cost_per_scale_weighted"] * c.scale.lower
    component = (
        component
        + prices[f"{b.name}-cost_fixed_weighted"]
        + prices[f"{b.name}-cost_per_scale_weighted"] * s
    )
    tie_break = 1e-3 * 1e5 / d.distance_m * (dt_h @ (L_b + L_mot))
    objective = (
        prices["fuel_eur_per_100km_per_kwh"] * fuel_kwh
        + prices["electricity_eur_per_100km_per_kwh"] * plug_kwh
        + component
        + tie_break
    )
    return cp.Problem(cp.Minimize(objective), cons), s


def _geo_mean_limit(cp, b, s, D, n):
    """sqrt(n0 s D) [V] per step by ``cp.geo_mean`` (``straightforward_model``)."""
    return cp.geo_mean(
        cp.hstack(
            [
                cp.reshape(b.n_cells * s * np.ones(n), (n, 1), order="C"),
                cp.reshape(D, (n, 1), order="C"),
            ]
        ),
        axis=1,
    )


def run_banded_case(case: str) -> dict:
    """The tool's model of ``case`` as cvxpy's Clarabel-form data, solved by Clarabel (the
    tool's settings, refinement off as in its first solve) and then by the banded solver, in
    this process: CPU seconds, iterations, statuses and the objectives' relative difference."""
    import clarabel
    import cvxpy as cp
    import scipy.sparse as sp

    from hevstudy.convex.build import build
    from hevstudy.convex.ipm_banded import solve_conic
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.powertrain.schedule import engine_on_by_threshold
    from hevstudy.schemas.load import load_study

    study = load_study(STUDY, CASES[case])
    cycle = mission_cycle(study, STUDY.parent)
    problem, _ = study_problem(study, cycle)
    on = engine_on_by_threshold(problem.demand.baseline_power_w, 10e3)
    m = build(problem, on)
    t0 = time.process_time()
    data, _, _ = m.cvx.get_problem_data(cp.CLARABEL, canon_backend=cp.SCIPY_CANON_BACKEND)
    canon_s = time.process_time() - t0
    d = data["dims"]
    cones = [clarabel.ZeroConeT(d.zero), clarabel.NonnegativeConeT(d.nonneg)]
    cones += [clarabel.SecondOrderConeT(k) for k in d.soc]
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_feas, st.static_regularization_constant, st.max_iter = 1e-8, 1e-8, 200
    st.tol_gap_abs = st.tol_gap_rel = 1e-7
    st.iterative_refinement_enable = False
    t0 = time.process_time()
    solver = clarabel.DefaultSolver(
        sp.triu(data["P"]).tocsc(), data["c"], data["A"].tocsc(), data["b"], cones, st
    )
    t1 = time.process_time()
    ref = solver.solve()
    t2 = time.process_time()
    r = solve_conic(data["P"], data["c"], data["A"], data["b"], d.zero, d.nonneg, d.soc)
    its = max(r.iterations, 1)
    return {
        "case": case,
        "n_steps": int(problem.demand.n),
        "canon_s": round(canon_s, 3),
        "clarabel_status": str(ref.status),
        "clarabel_iterations": int(ref.iterations),
        "clarabel_setup_s": round(t1 - t0, 3),
        "clarabel_solve_s": round(t2 - t1, 3),
        "clarabel_per_iteration_s": round((t2 - t1) / max(ref.iterations, 1), 4),
        "banded_status": r.status,
        "banded_iterations": r.iterations,
        "banded_setup_s": round(r.setup_s, 3),
        "banded_solve_s": round(r.solve_s, 3),
        "banded_per_iteration_s": round(r.solve_s / its, 4),
        "banded_factor_per_iteration_s": round(r.factor_s / (its + 1), 4),
        "banded_assemble_per_iteration_s": round(r.assemble_s / (its + 1), 4),
        "objective_rel_diff": float((r.objective - ref.obj_val) / abs(ref.obj_val)),
        "banded_gap": r.gap,
        "peak_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def run_case(case: str, refinement: str = "auto") -> dict:
    """One case in this process. ``refinement``: "auto" is the tool's default (Clarabel without
    iterative refinement, solved again with it when the status is short of optimal); "on"
    keeps it on from the start."""
    import cvxpy as cp
    import numpy as np

    from hevstudy.convex.build import build
    from hevstudy.convex.solve import solve_model
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.powertrain.schedule import engine_on_by_threshold
    from hevstudy.schemas.load import load_study

    if case in BANDED:
        return run_banded_case(case)
    t_wall = time.perf_counter()
    t_cpu = time.process_time()
    study = load_study(STUDY, CASES[case])
    cycle = mission_cycle(study, STUDY.parent)
    problem, _ = study_problem(study, cycle)
    on = engine_on_by_threshold(problem.demand.baseline_power_w, 10e3)
    t0 = time.perf_counter()
    limit_solves = 1
    if case in STRAIGHTFORWARD:
        off = case.endswith("_refinement_off")
        refinement = "off" if off else "cvxpy default"
        cvx, _s = straightforward_model(problem, on)
        build_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            if off:
                cvx.solve(solver=cp.CLARABEL, iterative_refinement_enable=False)
            else:
                cvx.solve(solver=cp.CLARABEL)
        status = str(cvx.status)
    else:
        if case in AB_CASES:
            from hevstudy.convex import limits

            limits.PRUNE_IMPLIED_WINDOW = False
            limits.RELAXED_ROW_WHERE_ENGINE_ON = case not in ENGINE_ON_CONES
        m = build(problem, on)
        build_s = time.perf_counter() - t0
        options = {} if refinement == "auto" else {"iterative_refinement_enable": True}
        t0 = time.perf_counter()
        status = solve_model(m, "clarabel", options=options)
        assert m.cvx is not None
        cvx = m.cvx
        limit_solves = int(m.expr.get("limit_solves", 1))
    total = time.perf_counter() - t0
    compile_s = float(cvx.compilation_time or 0.0)  # cvxpy's canonicalisation (last solve)
    solve_s = total - compile_s  # Clarabel (setup, iterations, a second solve if any), unpacking
    wall_s = time.perf_counter() - t_wall
    process_s = time.process_time() - t_cpu
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    stats = cvx.solver_stats
    iters = None if stats is None else stats.num_iters
    clarabel_s = None if stats is None or stats.solve_time is None else float(stats.solve_time)
    return {
        "case": case,
        "refinement": refinement,
        "process_s": round(process_s, 3),
        "clarabel_s": None if clarabel_s is None else round(clarabel_s, 3),
        "per_iteration_s": None
        if not iters or clarabel_s is None
        else round(clarabel_s / iters, 4),
        "limit_solves": limit_solves,
        "n_steps": int(problem.demand.n),
        "cycle_samples": int(cycle.n_samples),
        "build_s": round(build_s, 3),
        "compile_s": round(compile_s, 3),
        "solve_s": round(solve_s, 3),
        "wall_s": round(wall_s, 3),
        "peak_mb": round(peak_mb, 1),
        "status": status,
        "iterations": iters,
        "n_soc": int(sum(c.num_cones() for c in cvx.constraints if isinstance(c, cp.SOC))),
        "objective": None if cvx.value is None else float(np.round(cvx.value, 8)),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument(
        "--cases",
        nargs="*",
        default=[c for c in CASES if c not in STRAIGHTFORWARD | AB_CASES | BANDED],
    )
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument(
        "--refinement",
        choices=["auto", "on", "both"],
        default="both",
        help="Clarabel's iterative refinement: the tool's default, on, or both runs",
    )
    ap.add_argument(
        "--pair",
        type=int,
        default=2,
        help="rounds of long_haul against the reference, alternated (0: none)",
    )
    ap.add_argument(
        "--reference",
        nargs="+",
        choices=sorted(STRAIGHTFORWARD | AB_CASES),
        default=["straightforward_long_haul"],
        help="the runs paired with long_haul (each round: long_haul, then each of them): the "
        "same physics written straightforwardly, the issue's simpler model (constant OCV, "
        "symmetric limit), either with Clarabel's refinement off, or an older formulation",
    )
    args = ap.parse_args()
    if args.one:
        refinement = "auto" if args.refinement == "both" else args.refinement
        print(json.dumps(run_case(args.one, refinement=refinement)), flush=True)
        return
    for case in args.cases:
        if case in STRAIGHTFORWARD | BANDED:
            _child(case, "auto")
            continue
        for refinement in ("auto", "on") if args.refinement == "both" else (args.refinement,):
            _child(case, refinement)
    tool = PAIR[0]
    runs: dict[str, list[dict]] = {c: [] for c in (tool, *args.reference)}
    for _ in range(args.pair):
        for case in (tool, *args.reference):
            row = _child(case, "auto")
            if "error" not in row:
                runs[case].append(row)
    for ref in args.reference:
        if runs[tool] and runs[ref]:
            _ratio_line(runs, tool, ref)


def _ratio_line(runs: dict[str, list[dict]], tool: str, ref: str) -> None:
    """Print the ratio line of ``tool`` against ``ref``: medians of their alternated runs."""

    def ratio(key: str) -> float | None:
        a = [r[key] for r in runs[tool] if r.get(key) is not None]
        b = [r[key] for r in runs[ref] if r.get(key) is not None]
        if not a or not b:
            return None
        return round(float(np.median(a)) / float(np.median(b)), 3)

    line = {
        "case": "ratio",
        "tool": tool,
        "reference": ref,
        "rounds": len(runs[tool]),
        "process_ratio": ratio("process_s"),
        "clarabel_ratio": ratio("clarabel_s"),
        "wall_ratio": ratio("wall_s"),
        # the same optimum only where the reference is the same problem
        "objective_rel_diff": (
            float(
                abs(runs[tool][-1]["objective"] - runs[ref][-1]["objective"])
                / abs(runs[ref][-1]["objective"])
            )
            if CASES[ref] == CASES[tool]
            else None
        ),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    print(json.dumps(line), flush=True)


def _child(case: str, refinement: str) -> dict:
    """Run one case in its own process (its own peak memory); print and return its line."""
    cmd = [sys.executable, __file__, "--one", case, "--refinement", refinement]
    done = subprocess.run(cmd, capture_output=True, text=True)
    line = (
        done.stdout.strip().splitlines()[-1]
        if done.stdout.strip()
        else json.dumps({"case": case, "error": done.stderr.strip().splitlines()[-1:]})
    )
    print(line, flush=True)
    return json.loads(line)


if __name__ == "__main__":
    main()
