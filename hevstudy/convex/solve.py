"""Solve a series or parallel ``Problem``: pre-checks, engine-threshold search, solver, Solution."""

from __future__ import annotations

import dataclasses
import hashlib
import time
import warnings
from collections import OrderedDict
from typing import Any, Iterable, Literal

import cvxpy as cp
import numpy as np

from hevstudy.convex.build import Model, build, set_prices
from hevstudy.convex.checks import check_problem
from hevstudy.convex.post import postprocess
from hevstudy.errors import ConfigError, InfeasibleDesign, SolverFailure
from hevstudy.powertrain.problem import Problem
from hevstudy.powertrain.schedule import engine_on_by_threshold
from hevstudy.results.solution import Solution

SolverName = Literal["clarabel", "ecos", "osqp"]
_CVXPY_NAMES = {"clarabel": cp.CLARABEL, "ecos": cp.ECOS, "osqp": cp.OSQP}
#: cvxpy's canonicalisation backend: "SCIPY" took 1.3 s where the default "CPP" took 1.5-1.9 s
#: on the 83k-step long haul, 0.7 s against 1.5 s on the merged one (measured)
CANON_BACKEND = cp.SCIPY_CANON_BACKEND


def is_qp_subcase(problem: Problem) -> list[str]:
    """Reasons the problem is *not* the QP sub-case (empty list = it is).

    The QP sub-case (OSQP): every size fixed and every buffer with constant OCV, so that all
    loss denominators are constants.
    """
    why = []
    comps = [("motor", problem.motor), ("engine", problem.engine), ("charger", problem.charger),
             ("combustion", problem.combustion)]
    comps += [(b.name, b) for b in problem.buffers]
    for name, c in comps:
        if c is not None and not c.scale.fixed:
            why.append(f"{name} size is free ({c.scale.lower}..{c.scale.upper})")
    for b in problem.buffers:
        if not np.isinf(b.cell_capacitance_f):
            why.append(f"{b.name} OCV varies with charge (C = {b.cell_capacitance_f:g} F)")
    return why


def solve_model(m: Model, solver: SolverName, verbose: bool = False,
                options: dict[str, Any] | None = None) -> str:
    """Solve a built model with ``solver`` and the tool's settings; returns the cvxpy status.

    ``options`` are passed to the solver and override the defaults.
    """
    assert m.cvx is not None
    kwargs: dict[str, Any] = {}
    if solver == "osqp":
        kwargs.update(eps_abs=1e-8, eps_rel=1e-8, max_iter=100_000, polishing=True)
    elif solver == "ecos":
        kwargs.update(max_iters=500)
    elif solver == "clarabel":
        # a 1e-8 gap stalled at 1.7e-8 on the all-electric bus (measured); 1e-7 of a
        # ~15 EUR/100 km objective is far below any figure reported
        kwargs.update(tol_gap_rel=1e-7, tol_gap_abs=1e-7)
    user = dict(options or {})
    kwargs.update(user)
    # Clarabel without iterative refinement first (each iteration 30-45 % cheaper, measured in
    # docs/benchmarks.md); the convergence test uses the true residuals, so "optimal" means
    # the same tolerances either way. Anything short of optimal is solved again with it.
    # A solver error (Clarabel's NumericalError, InsufficientProgress) counts as short of
    # optimal too. The option is always set explicitly: cvxpy keeps a previous solve's settings.
    fast = solver == "clarabel" and "iterative_refinement_enable" not in user
    if not fast:
        return _run(m, solver, verbose, kwargs)
    off = {**kwargs, "iterative_refinement_enable": False}
    try:
        first = _run(m, solver, verbose, off)
    except SolverFailure:
        first = "solver_error"
    if first == "optimal":
        return first
    try:
        second = _run(m, solver, verbose, {**kwargs, "iterative_refinement_enable": True})
    except SolverFailure:
        if first != "optimal_inaccurate":
            raise
        return _run(m, solver, verbose, off)  # the first, usable answer back
    if second != "optimal_inaccurate" or "static_regularization_constant" in user:
        return second
    # a stronger static regularisation (Clarabel's default is 1e-8): the parallel PHEV with
    # a 6.7 kWh battery stopped at "optimal_inaccurate" after 44 iterations with refinement
    # and reached "optimal" in 58 with 1e-7, the objective equal to 2e-8 (measured)
    try:
        third = _run(m, solver, verbose, {**kwargs, "iterative_refinement_enable": True,
                                          "static_regularization_constant": 1e-7})
    except SolverFailure:
        third = "solver_error"
    if third == "optimal":
        return third
    return _run(m, solver, verbose, {**kwargs, "iterative_refinement_enable": True})


def _run(m: Model, solver: SolverName, verbose: bool, kwargs: dict[str, Any]) -> str:
    assert m.cvx is not None
    try:
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate solutions; the status is checked and reported instead
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            m.cvx.solve(solver=_CVXPY_NAMES[solver], verbose=verbose,
                        canon_backend=CANON_BACKEND, **kwargs)
    except cp.error.SolverError as exc:
        raise SolverFailure(f"{solver} failed: {exc}",
                            hint="try solver='clarabel' or 'ecos'") from exc
    return str(m.cvx.status)


def _solve_cuts(m: Model, verbose: bool, tol: float = 1e-7, max_rounds: int = 60) -> str:
    """OSQP on the QP sub-case: relaxed quadratic inequalities ``T >= c P^2`` by tangent cuts.

    OSQP takes only linear constraints, and the relaxed losses sit in constraints. Each round
    solves a QP whose constraint set holds the tangent planes ``T >= c (2 p P - p^2)`` at
    previous solutions ``p`` (an outer approximation), plus a proximal term
    ``mu/2 ||x - x_prev||^2`` on every variable (a proximal bundle method: ADMM on the bare
    cutting-plane LP oscillated without converging, measured). It stops when the relative
    cut violation ``(c P^2 - T) / (c p_ref^2)`` and the step are below ``tol``.
    """
    assert m.cvx is not None
    variables = m.cvx.variables()
    cuts: list[list[np.ndarray]] = []
    for q in m.quads:
        # start from tangents spread over the reference power range
        cuts.append([f * q["p_ref"] for f in (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0)])
    status = "unknown"
    base = list(m.constraints)
    objective = m.cvx.objective.expr
    centre = [np.zeros(v.shape) for v in variables]
    mu = 1e-2
    converged = False
    for _ in range(max_rounds):
        cons = list(base)
        for q, pts in zip(m.quads, cuts):
            c = q["coef"]
            for pbar in pts:
                cons.append(q["T"] >= cp.multiply(2 * c * pbar, q["P"]) - c * pbar**2)
        prox = sum(cp.sum_squares(v - c0) for v, c0 in zip(variables, centre))
        m.cvx = cp.Problem(cp.Minimize(objective + 0.5 * mu * prox), cons)
        status = solve_model(m, "osqp", verbose)
        usable = status in ("optimal", "optimal_inaccurate", "user_limit")
        if not usable or variables[0].value is None:
            return status
        worst = 0.0
        for q, pts in zip(m.quads, cuts):
            P = np.asarray(q["P"].value, float)
            T = np.asarray(q["T"].value, float)
            ref = np.maximum(q["coef"] * q["p_ref"] ** 2, 1e-9)
            worst = max(worst, float(np.max((q["coef"] * P * P - T) / ref)))
            pts.append(P.copy())
        step = max(float(np.max(np.abs(v.value - c0))) for v, c0 in zip(variables, centre))
        centre = [np.asarray(v.value, float).copy() for v in variables]
        if verbose:
            print(f"cuts round: violation {worst:.2e}, step {step:.2e}")
        if worst <= tol and step <= 1e3 * tol:
            converged = True
            break
    m.cvx = cp.Problem(cp.Minimize(objective), cons)  # report the true objective value
    m.cvx._value = float(objective.value)  # noqa: SLF001 (value of the last iterate)
    if not converged and status == "optimal":
        # the last QP is optimal, the outer approximation is not: cuts still violated
        return "optimal_inaccurate"
    return status


#: price fields that enter the compiled problem only through Parameters (build.price_values)
_PRICE_FIELDS = {
    "fuel_price_eur_per_l", "fuel_energy_j_per_l", "electricity_price_eur_per_kwh",
    "interest_rate", "yearly_distance_m", "component_cost_weight",
    "cost_eur_fixed", "cost_eur_per_scale", "lifetime_years",
}
_COMPILED: OrderedDict[str, Model] = OrderedDict()
COMPILED_CACHE_SIZE = 8


def structure_key(problem: Problem, engine_on: np.ndarray, solver: str, penalty: float) -> str:
    """Hash of everything that shapes the compiled problem: all of ``problem`` but its prices.

    Two jobs with equal keys differ only in Parameter values, so the second reuses the first's
    compiled problem (cvxpy's DPP path skips the canonicalisation).
    """
    h = hashlib.sha256()

    def feed(obj: Any, name: str = "") -> None:
        if name in _PRICE_FIELDS:
            return
        if dataclasses.is_dataclass(obj):
            h.update(type(obj).__name__.encode())
            for f in dataclasses.fields(obj):
                h.update(f.name.encode())
                feed(getattr(obj, f.name), f.name)
        elif isinstance(obj, np.ndarray):
            h.update(str(obj.dtype).encode() + str(obj.shape).encode())
            h.update(np.ascontiguousarray(obj).tobytes())
        elif isinstance(obj, (tuple, list)):
            for x in obj:
                feed(x)
        else:
            h.update(repr(obj).encode())

    feed(problem)
    feed(np.asarray(engine_on, dtype=bool))
    h.update(f"{solver}|{penalty!r}".encode())
    return h.hexdigest()


def clear_compiled_cache() -> None:
    """Forget every compiled problem (benchmarks compare reuse on and off)."""
    _COMPILED.clear()


def solve_fixed_schedule(
    problem: Problem,
    engine_on: np.ndarray,
    *,
    solver: SolverName = "clarabel",
    verbose: bool = False,
    loss_penalty_eur_per_kwh: float = 1e-3,
    reuse: bool = True,
    solver_options: dict[str, Any] | None = None,
) -> tuple[Model, str, float]:
    """Build and solve for one engine on/off sequence. Returns (model, status, wall time [s]).

    With ``reuse`` (the default) a problem of the same structure as one solved before in this
    process (``structure_key``) is not built again: its compiled cvxpy problem gets the new
    prices as Parameter values. A sweep over prices or the component-cost weight then pays
    the model build and canonicalisation once per engine schedule (docs/benchmarks.md).
    """
    check_problem(problem, engine_on)
    t0 = time.perf_counter()
    if solver == "osqp":
        m = build(problem, engine_on, quad_mode="cuts",
                  loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh)
        status = _solve_cuts(m, verbose)
        return m, status, time.perf_counter() - t0
    key = structure_key(problem, engine_on, solver, loss_penalty_eur_per_kwh) if reuse else None
    if key is not None and key in _COMPILED:
        m = _COMPILED[key]
        _COMPILED.move_to_end(key)
        set_prices(m, problem)
    else:
        m = build(problem, engine_on, quad_mode="cone",
                  loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh)
        if key is not None:
            _COMPILED[key] = m
            while len(_COMPILED) > COMPILED_CACHE_SIZE:
                _COMPILED.popitem(last=False)
    status = solve_model(m, solver, verbose, solver_options)
    return m, status, time.perf_counter() - t0


def _diagnose(problem: Problem, engine_on: np.ndarray) -> str | None:
    """Re-solve with unserved power allowed on the bus; describe the first shortfall."""
    from hevstudy.convex.build import build as build_model

    try:
        m = build_model(problem, engine_on, diagnose=True)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            m.cvx.solve(solver=cp.CLARABEL)
    except Exception:  # noqa: BLE001 - the diagnosis is best effort
        return None
    U = m.vars["bus-unserved"].value
    if U is None:
        return None
    short = np.flatnonzero(U > 1e-3)  # > 1 W
    if short.size == 0:
        return None
    k = int(short[0])
    d = problem.demand
    total_kwh = float(d.dt_s @ np.maximum(U, 0.0)) / 3600.0
    return (
        f"electric supply: from t = {d.time_s[k]:.0f} s the engine "
        f"({'on' if engine_on[k] else 'off'}), buffers and charger cannot deliver what the "
        f"motor needs ({U[k]:.1f} kW short there, {total_kwh:.2f} kWh over "
        f"{short.size} intervals): the buffers' energy window or charging cannot balance the cycle"
    )


def _infeasible_message(problem: Problem, engine_on: np.ndarray) -> str:
    diag = _diagnose(problem, engine_on)
    if diag is not None:
        return diag
    parts = []
    if problem.engine is not None or problem.combustion is not None:
        parts.append(f"engine on {int(np.sum(engine_on))} of {engine_on.size} intervals")
    for b in problem.buffers:
        parts.append(
            f"{b.name} scale {b.scale.lower:g}..{b.scale.upper:g}, window "
            f"{b.cell_energy_min_j / 3600:.3g}..{b.cell_energy_max_j / 3600:.3g} Wh per cell"
        )
    return (
        "no energy management meets every limit over the cycle (the power pre-checks passed, so "
        "the buffers' energy window or charging cannot balance the cycle): " + "; ".join(parts)
    )


def solve_convex(
    problem: Problem,
    *,
    solver: SolverName = "clarabel",
    thresholds_w: Iterable[float] | None = None,
    force_engine_on: np.ndarray | None = None,
    performance_engine: Literal["on", "rule"] = "on",
    verbose: bool = False,
    loss_penalty_eur_per_kwh: float = 1e-3,
    reuse: bool = True,
    solver_options: dict[str, Any] | None = None,
) -> Solution:
    """Size the components and optimise the energy management of a series or parallel powertrain.

    Parameters
    ----------
    problem : the solver-ready problem (``hevstudy.powertrain.problem``).
    solver : ``"clarabel"`` (default), ``"ecos"``, or ``"osqp"`` (QP sub-case only: fixed sizes
        and constant OCV; anything else raises ``ConfigError``).
    thresholds_w : engine-on thresholds P_on to try [W] (eq. 47, outer search). When None and
        ``problem.engine.on`` is None, a default grid of 11 thresholds from 0 to the largest
        baseline power, plus "never on", is tried. Ignored when ``problem.engine.on`` is set.
    force_engine_on : mask of intervals where the engine must be on whatever the threshold.
    performance_engine : on the performance part of the cycle (``demand.performance``),
        ``"on"`` (default) keeps the engine on throughout, so that meeting the acceleration
        requirement does not rely on what the buffers happen to hold; ``"rule"`` applies the
        threshold rule there too.
    loss_penalty_eur_per_kwh : tiny price on the relaxed losses so that wasted energy goes to
        the friction brake (see ``convex.build``); not included in reported costs.

    Returns
    -------
    Solution (method "convex"); see docs/convex.md for ``extra``.

    Raises
    ------
    InfeasibleDesign : a requirement cannot be met (the message names it and the time).
    SolverFailure : the solver failed or returned an unusable status.
    ConfigError : bad problem data or a solver that cannot handle the problem.
    """
    problem.check()
    if solver not in _CVXPY_NAMES:
        raise ConfigError(f"unknown solver {solver!r}; use clarabel, ecos or osqp", path="solver")
    if solver == "osqp":
        why = is_qp_subcase(problem)
        if why:
            raise ConfigError(
                "solver 'osqp' handles only the QP sub-case (all sizes fixed, constant OCV), "
                "but " + "; ".join(why),
                path="solver",
                hint="use solver='clarabel' or 'ecos' (SOCP)",
            )
    n = problem.demand.n
    eng = problem.engine if problem.engine is not None else problem.combustion
    perf = problem.demand.performance
    if perf is not None and performance_engine == "on":
        force_engine_on = perf if force_engine_on is None else (np.asarray(force_engine_on) | perf)
    if eng is None:
        schedules = [(None, np.zeros(n, dtype=bool))]
    elif eng.on is not None:
        schedules = [(None, np.asarray(eng.on, dtype=bool))]
    else:
        if thresholds_w is None:
            peak = float(np.max(problem.demand.baseline_power_w))
            thresholds_w = list(np.linspace(0.0, max(peak, 0.0), 11)) + [np.inf]
        schedules = [
            (float(t), engine_on_by_threshold(problem.demand.baseline_power_w, t,
                                              force_on=force_engine_on))
            for t in thresholds_w
        ]
    tried: list[tuple[float | None, float | None]] = []
    best: tuple[float, Model, str, float | None] | None = None
    total_time = 0.0
    times = []
    last_error: Exception | None = None
    for thr, on in schedules:
        try:
            m, status, dt = solve_fixed_schedule(
                problem, on, solver=solver, verbose=verbose,
                loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh, reuse=reuse,
                solver_options=solver_options,
            )
        except (InfeasibleDesign, SolverFailure) as exc:
            # a threshold whose schedule is infeasible, or so nearly so that the solver gives
            # up, is one failed try of the outer search, not the end of the study
            tried.append((None if thr is None else thr / 1e3, None))
            last_error = exc
            if len(schedules) == 1:
                raise
            continue
        total_time += dt
        times.append(dt)
        if status in ("infeasible", "infeasible_inaccurate"):
            tried.append((None if thr is None else thr / 1e3, None))
            last_error = InfeasibleDesign(_infeasible_message(problem, on),
                                          hint="allow larger buffers or more charging")
            continue
        if status not in ("optimal", "optimal_inaccurate"):
            tried.append((None if thr is None else thr / 1e3, None))
            last_error = SolverFailure(f"{solver} returned status {status!r}",
                                       hint="try another solver (clarabel, ecos)")
            if len(schedules) == 1:
                raise last_error
            continue
        res = postprocess(m)
        weight = problem.economy.component_cost_weight
        total = res["costs"]["operational"] + weight * res["costs"]["component"]
        tried.append((None if thr is None else thr / 1e3, total))
        if best is None or total < best[0]:
            best = (total, m, status, thr)
    if best is None:
        assert last_error is not None
        if len(schedules) > 1 and isinstance(last_error, InfeasibleDesign):
            raise InfeasibleDesign(
                f"no engine-on threshold gives a feasible design; last: {last_error.message}",
                hint=last_error.hint,
            )
        raise last_error
    _, m, status, thr = best
    return _solution(problem, m, status, thr, tried, total_time, times, solver)


def _solution(problem, m, status, thr, tried, total_time, times, solver) -> Solution:
    res = postprocess(m)
    p = problem
    sizes: dict[str, dict[str, float]] = {}
    sc = res["scales"]
    sizes["motor"] = {"scale": sc["motor"], "power_kw": p.motor.rated_power_w / 1e3 * sc["motor"]}
    if p.engine is not None:
        sizes["engine"] = {"scale": sc["engine"],
                           "power_kw": p.engine.power_max_w / 1e3 * sc["engine"]}
    if p.combustion is not None:
        sizes["combustion"] = {"scale": sc["combustion"],
                               "power_kw": p.combustion.rated_power_w / 1e3 * sc["combustion"]}
    if p.charger is not None:
        sizes["charger"] = {"scale": sc["charger"],
                            "power_kw": p.charger.power_max_w / 1e3 * sc["charger"]}
    for b in p.buffers:
        s = sc[b.name]
        cells = s * b.n_cells
        sizes[b.name] = {
            "scale": s,
            "cells": cells,
            "energy_kwh": cells * b.cell_energy_nominal_j / 3.6e6,
            "usable_energy_kwh": cells * (b.cell_energy_max_j - b.cell_energy_min_j) / 3.6e6,
        }
    extra: dict[str, Any] = {
        "solver": solver,
        "slack": res["slack"],
        "energy_balance_rel_error": res["energy_balance_rel_error"],
        "energy_balance": res["energy_balance"],
        "brake_energy_kwh": res["brake_energy_kwh"],
        "component_costs_eur_per_100km": res["component_costs"],
        "fuel_cost_eur_per_100km": res["costs"]["fuel"],
        "electricity_cost_eur_per_100km": res["costs"]["electricity"],
        "fuel_kwh": res["fuel_kwh"],
        "plug_kwh": res["plug_kwh"],
        "distance_m": p.demand.distance_m,
        "vehicle_mass_kg": res["mass_kg"],
        "threshold_search": [list(t) for t in tried],
        "threshold_kw": None if thr is None else thr / 1e3,
        "solve_times_s": times,
        "objective": float(m.cvx.value),
    }
    for nm, b in res["buffers"].items():
        extra[f"final_soc_{nm}"] = b["final_soc"]
        extra[f"initial_soc_{nm}"] = b["initial_soc"]
        extra[f"soc_range_used_{nm}"] = [b["soc_min_used"], b["soc_max_used"]]
        # energy stored while connected: the grid split between buffer ports is not unique
        # (the ports share the electric bus), what each buffer absorbs is
        chg = p.charger.available if p.charger is not None else np.zeros(p.demand.n, bool)
        extra[f"charged_energy_kwh_{nm}"] = float(m.dt_h @ (chg * np.maximum(-b["P_s_kw"], 0.0)))
    if p.engine is not None or p.combustion is not None:
        on = m.engine_on.astype(int)
        extra["engine_starts"] = int(np.sum(np.diff(on) > 0) + on[0])
        # share of the cycle's time (not of its intervals: merged standstill steps and
        # inserted parking are longer than the driving steps)
        extra["engine_on_fraction"] = float(p.demand.dt_s @ on / np.sum(p.demand.dt_s))
    msg = "" if status == "optimal" else f"solver status {status}"
    return Solution(
        method="convex",
        status=status,
        sizes=sizes,
        costs_eur_per_100km={k: res["costs"][k] for k in ("operational", "component", "total")},
        fuel_l_per_100km=res["fuel_l_per_100km"],
        electricity_kwh_per_100km=res["electricity_kwh_per_100km"],
        max_relative_slack=res["max_relative_slack"],
        solve_time_s=total_time,
        trajectories=res["trajectories"],
        extra=extra,
        message=msg,
    )
