"""Solve a series or parallel ``Problem``: pre-checks, engine-threshold search, solver, Solution."""

from __future__ import annotations

import dataclasses
import hashlib
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Literal, Protocol, TypeVar

import cvxpy as cp
import numpy as np

from hevstudy.convex.build import Model, build, set_prices
from hevstudy.convex.checks import check_losses, check_problem
from hevstudy.convex.costate import buffer_costates
from hevstudy.convex.limits import limit_rows, verify_and_restore
from hevstudy.convex.post import (
    Postprocessed,
    forward_message,
    forward_simulation,
    motor_loss_exact_kw,
    postprocess,
)
from hevstudy.convex.sensitivity import problem_sensitivities
from hevstudy.errors import ConfigError, HevstudyError, InfeasibleDesign, SolverFailure
from hevstudy.powertrain.problem import Problem, SizedComponent
from hevstudy.powertrain.schedule import engine_on_by_threshold
from hevstudy.results.solution import Solution
from hevstudy.schemas.limits import OSQP_INTERVALS
from hevstudy.schemas.solver_options import check_solver_settings

SolverName = Literal["clarabel", "ecos", "osqp"]
_CVXPY_NAMES = {"clarabel": cp.CLARABEL, "ecos": cp.ECOS, "osqp": cp.OSQP}
#: cvxpy's canonicalisation backend: "SCIPY" took 1.3 s where the default "CPP" took 1.5-1.9 s
#: on the 83k-step long haul, 0.7 s against 1.5 s on the merged one (measured)
CANON_BACKEND = cp.SCIPY_CANON_BACKEND


def check_osqp_fits(
    problem: Problem,
    limit: int | None,
    *,
    raise_with: str,
    file: str | None = None,
    path: str = "solver",
    hint: str = "use solver='clarabel' or 'ecos' (SOCP)",
) -> None:
    """ConfigError unless backend osqp can take ``problem``: the QP sub-case
    (``is_qp_subcase``; ``hint`` names the other solvers) with at most ``limit`` intervals
    (None: no bound; ``raise_with`` names how to raise it). The cut loop (``_solve_cuts``) is
    a cross-check for small problems (docs/benchmarks.md, "OSQP's cut loop by size")."""
    why = is_qp_subcase(problem)
    if why:
        raise ConfigError(
            "solver 'osqp' handles only the QP sub-case (all sizes fixed, constant OCV), "
            "but " + "; ".join(why),
            file=file,
            path=path,
            hint=hint,
        )
    n = problem.demand.n
    if limit is None or n <= limit:
        return
    raise ConfigError(
        f"backend osqp would solve {n:,} intervals, more than {raise_with} = {limit:,}: its "
        "loop of OSQP solves with tangent cuts is a cross-check for small problems (measured: "
        "100 intervals still 0.75 % above Clarabel after 60 rounds and 220 s; docs/convex.md)",
        file=file,
        path=path,
        hint=f"use clarabel or ecos, or set {raise_with} higher to try",
    )


def is_qp_subcase(problem: Problem) -> list[str]:
    """Reasons the problem is *not* the QP sub-case (empty list = it is).

    The QP sub-case (OSQP): every size fixed and every buffer with constant OCV, so that all
    loss denominators are constants.
    """
    why = []
    comps: list[tuple[str, SizedComponent | None]] = [
        ("motor", problem.motor),
        ("engine", problem.engine),
        ("charger", problem.charger),
        ("combustion", problem.combustion),
    ]
    comps += [(b.name, b) for b in problem.buffers]
    for name, c in comps:
        if c is not None and not c.scale.fixed:
            why.append(f"{name} size is free ({c.scale.lower}..{c.scale.upper})")
    for b in problem.buffers:
        if not np.isinf(b.cell_capacitance_f):
            why.append(f"{b.name} OCV varies with charge (C = {b.cell_capacitance_f:g} F)")
    if problem.cvt is not None:
        why.append("the CVT's fuel model is a cone per interval (components.gearbox.type: cvt)")
    return why


#: the solvers' own defaults of every setting the tool or its retries change
BASE_SETTINGS: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_feas": 1e-8, "static_regularization_constant": 1e-8, "max_iter": 200},
    "ecos": {"abstol": 1e-8, "reltol": 1e-8, "feastol": 1e-8},
}


#: solves of a model whose current-limit rows fail their check (convex/limits.py) before every
#: interval gets its cone back
MAX_LIMIT_ROUNDS = 3


@dataclasses.dataclass
class SolveMemory:
    """What the solves of one threshold search learn about its programs, which differ only in
    the engine schedule (one per ``solve_convex`` or joint search; never shared between jobs,
    so a record does not depend on what a process solved before).

    ``plain_first``: try Clarabel without iterative refinement first. The first schedule
    whose plain solve stops short of optimal where the refined one reaches it turns it off
    for the rest of the search: on the parallel PHEV of configs/phev_parallel_sweep.yaml each
    of the 11 schedules of a job needed the refined solve after the plain one (0.6-1.4 s
    each, 40 % of the job's CPU; measured, docs/benchmarks.md "Sweeps") until the engine's
    fuel quadratic got a cone per interval (``build.fuel_quadratic_kwh``); since then no
    feasible schedule of the shipped or test studies tried needs it, but a program with one
    large cone still does (tests/test_convex_param_reuse.py)."""

    plain_first: bool = True
    #: solver calls so far (each schedule's share goes into its threshold-curve row)
    runs: int = 0


def solve_model(
    m: Model,
    solver: SolverName,
    verbose: bool = False,
    options: dict[str, Any] | None = None,
    memory: SolveMemory | None = None,
    *,
    warm_start: bool = False,
) -> str:
    """Solve a built model with ``solver`` and the tool's settings; returns the cvxpy status.

    ``options`` are passed to the solver and override the defaults; ``memory`` (one search's
    ``SolveMemory``) says whether to start without iterative refinement; ``warm_start``
    starts from the previous solve of the same compiled problem (the OSQP cut loop's rounds).
    A buffer's cone-free current-limit rows (``convex.limits``) are checked at the answer: where the check fails
    those intervals get their hypograph cone back and the model is solved again (``m.cvx`` is
    then a new problem), so the answer is always that of the program with every cone.
    ``m.expr["limit_solves"]`` counts the solves.
    """
    assert m.cvx is not None
    solves = 1
    try:
        status = _solve_settings(m, solver, verbose, options, memory, warm_start)
    except SolverFailure:
        if not limit_rows(m.cvx):
            raise
        status = "solver_error"
    while True:
        # a restricted row can make the program infeasible where the full one is not, and a
        # limit met through the loss row can leave Clarabel short of "optimal" where the cone
        # does not (the parallel PHEV of tests/test_dp_parallel_model.py with a fixed pack:
        # "optimal_inaccurate", 3.6e-7 above the full program's "optimal"; measured): anything
        # short of optimal is solved again with every cone
        everywhere = status != "optimal" or solves > MAX_LIMIT_ROUNDS
        new = verify_and_restore(m.cvx, everywhere=everywhere)
        if new is None:
            break
        m.cvx = new
        solves += 1
        status = _solve_settings(m, solver, verbose, options, memory, warm_start)
    if isinstance(getattr(m, "expr", None), dict):  # duck-typed holders have none
        m.expr["limit_solves"] = solves
    return status


def _solve_settings(
    m: Model,
    solver: SolverName,
    verbose: bool,
    options: dict[str, Any] | None,
    memory: SolveMemory | None = None,
    warm_start: bool = False,
) -> str:
    """``solve_model`` without the current-limit check: the tool's settings and retries."""
    assert m.cvx is not None
    # every setting the tool ever changes is sent on every solve: cvxpy reuses a cached
    # Clarabel solver and changes only the keys it is given, so a retry's regularisation or
    # a tighter re-solve's tolerances would otherwise stay on a compiled model and change the
    # jobs that solve after it (found in review; the defaults are the solvers' own)
    kwargs: dict[str, Any] = dict(BASE_SETTINGS.get(solver, {}))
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

    def run(settings: dict[str, Any]) -> str:
        if memory is not None:
            memory.runs += 1
        return _run(m, solver, verbose, settings, warm_start)

    # Clarabel without iterative refinement first (each iteration 30-45 % cheaper, measured in
    # docs/benchmarks.md); the convergence test uses the true residuals, so "optimal" means
    # the same tolerances either way. Anything short of optimal is solved again with it.
    # A solver error (Clarabel's NumericalError, InsufficientProgress) counts as short of
    # optimal too. The option is always set explicitly: cvxpy keeps a previous solve's settings.
    fast = solver == "clarabel" and "iterative_refinement_enable" not in user
    if not fast:
        return run(kwargs)
    off = {**kwargs, "iterative_refinement_enable": False}
    first = "skipped"  # the search's earlier plain solves fell short: start refined
    if memory is None or memory.plain_first:
        try:
            first = run(off)
        except SolverFailure:
            first = "solver_error"
        if first == "optimal":
            return first
    try:
        second = run({**kwargs, "iterative_refinement_enable": True})
        if second == "optimal" and memory is not None:
            # refinement reached what the plain solve did not (an infeasible schedule, which
            # both report, says nothing about the refinement)
            memory.plain_first = False
    except SolverFailure:
        if first == "skipped":
            return run(off)  # the plain solve as the fallback
        if first != "optimal_inaccurate":
            raise
        return run(off)  # the first, usable answer back
    if second != "optimal_inaccurate" or user.get("static_regularization_constant") is not None:
        return second
    # a stronger static regularisation (Clarabel's default is 1e-8): the parallel PHEV with
    # a 6.7 kWh battery stopped at "optimal_inaccurate" after 44 iterations with refinement
    # and reached "optimal" in 58 with 1e-7, the objective equal to 2e-8 (measured)
    try:
        third = run(
            {**kwargs, "iterative_refinement_enable": True, "static_regularization_constant": 1e-7}
        )
    except SolverFailure:
        third = "solver_error"
    if third == "optimal":
        return third
    return run({**kwargs, "iterative_refinement_enable": True})


def _run(
    m: Model, solver: SolverName, verbose: bool, kwargs: dict[str, Any], warm_start: bool = False
) -> str:
    assert m.cvx is not None
    try:
        with warnings.catch_warnings():
            # cvxpy warns on inaccurate solutions; the status is checked and reported instead
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            # a fresh solver each time: cvxpy's warm start hands a cached Clarabel solver the
            # new data (Clarabel has no warm start of its iterates), and that solve ended
            # 6.8e-9 (relative) away from a fresh one's on a price-swept job reusing another's
            # compiled program: the record then depended on the job solved before, beyond
            # store.MERGE_REL_TOL (tests/test_convex_param_reuse.py); fresh, the two agree to
            # the last digit. Only the OSQP cut loop's rounds warm-start, each from the round
            # before it in the same loop, so its record does not depend on other jobs either
            m.cvx.solve(
                solver=_CVXPY_NAMES[solver],
                verbose=verbose,
                canon_backend=CANON_BACKEND,
                warm_start=warm_start,
                **kwargs,
            )
    except cp.error.SolverError as exc:
        raise SolverFailure(
            f"{solver} failed: {exc}", hint="try solver='clarabel' or 'ecos'"
        ) from exc
    return str(m.cvx.status)


#: tangent-cut slots per relaxed loss in the OSQP cut loop's program (``_solve_cuts``), compiled
#: once: the 7 starting tangents and the latest iterates. The program grew with the rounds
#: before (16, 32, 64, 128 slots); at 128 on WLTC cvxpy's coefficient extraction asked for
#: 31.8 GiB (MemoryError, measured 2026-12-25), so its size is now fixed before the first round
CUT_SLOTS = 16
#: the starting tangents of each relaxed loss, as fractions of its reference power
_START_TANGENTS = (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0)
assert CUT_SLOTS > len(_START_TANGENTS)  # room for the latest iterates


@dataclasses.dataclass
class _CutProgram:
    """The cut loop's program, compiled once: each relaxed loss's ``slots`` cuts
    ``T >= slope P - intercept`` and the proximal centre are Parameters, so a round changes
    values only (cvxpy's DPP path skips the canonicalisation). A slot without a cut yet holds
    ``T >= -idle``, never binding."""

    problem: cp.Problem
    cuts: list[list[tuple[cp.Parameter, cp.Parameter]]]  # per loss: (slope, intercept) per slot
    centre: list[cp.Parameter]
    idle: list[float]  # per loss: the free slots' bound, far below any loss [kW]

    @classmethod
    def build(cls, m: Model, objective, base: list, variables: list, slots: int, mu: float):
        cons = list(base)
        cuts: list[list[tuple[cp.Parameter, cp.Parameter]]] = []
        idle = []
        for q in m.quads:
            n = q["T"].shape[0]
            pars = [(cp.Parameter(n), cp.Parameter(n)) for _ in range(slots)]
            cons += [q["T"] >= cp.multiply(a, q["P"]) - b for a, b in pars]
            cuts.append(pars)
            idle.append(1e3 * max(1.0, float(np.max(q["coef"] * q["p_ref"] ** 2, initial=0.0))))
        centre = [cp.Parameter(v.shape) for v in variables]
        prox = sum(cp.sum_squares(v - c0) for v, c0 in zip(variables, centre))
        problem = cp.Problem(cp.Minimize(objective + 0.5 * mu * prox), cons)
        return cls(problem, cuts, centre, idle)

    def set(self, m: Model, points: list[list[np.ndarray]], centre: list[np.ndarray]) -> None:
        """Point the program at the tangent ``points`` of each loss and the proximal ``centre``."""
        for q, pars, pts, idle in zip(m.quads, self.cuts, points, self.idle):
            c = q["coef"]
            for k, (a, b) in enumerate(pars):
                if k < len(pts):
                    a.value = 2 * c * pts[k]
                    b.value = c * pts[k] ** 2
                else:
                    a.value = np.zeros(c.shape)
                    b.value = np.full(c.shape, idle)
        for par, value in zip(self.centre, centre):
            par.value = value


def _solve_cuts(
    m: Model,
    verbose: bool,
    tol: float = 1e-7,
    max_rounds: int = 60,
    options: dict[str, Any] | None = None,
) -> str:
    """OSQP on the QP sub-case: relaxed quadratic inequalities ``T >= c P^2`` by tangent cuts.

    OSQP takes only linear constraints, and the relaxed losses sit in constraints. Each round
    solves a QP whose constraint set holds the tangent planes ``T >= c (2 p P - p^2)`` at
    the starting points and the latest ``CUT_SLOTS - 7`` solutions ``p`` (an outer
    approximation), plus a proximal term ``mu/2 ||x - x_prev||^2`` on every variable (a
    proximal bundle method: ADMM on the bare cutting-plane LP oscillated without converging,
    measured). It stops when the relative cut violation ``(c P^2 - T) / (c p_ref^2)`` and the
    step are below ``tol``, or after ``max_rounds``. The rounds share one compiled program of
    fixed size (``_CutProgram``: the base rows and ``CUT_SLOTS`` cuts per loss;
    ``m.expr["cut_rounds"]`` counts the rounds), and each round after the first starts OSQP
    from the previous round's iterate (the sequence of rounds is the same on every run).
    """
    assert m.cvx is not None
    variables = m.cvx.variables()
    start: list[list[np.ndarray]] = []
    latest: list[list[np.ndarray]] = []
    for q in m.quads:
        # start from tangents spread over the reference power range
        start.append([f * q["p_ref"] for f in _START_TANGENTS])
        latest.append([])
    keep = CUT_SLOTS - len(_START_TANGENTS)
    status = "unknown"
    base = list(m.constraints)
    objective = m.cvx.objective.expr
    centre = [np.zeros(v.shape) for v in variables]
    mu = 1e-2
    converged = False
    program = _CutProgram.build(m, objective, base, variables, CUT_SLOTS, mu)
    rounds = 0
    for _ in range(max_rounds):
        program.set(m, [s + t for s, t in zip(start, latest)], centre)
        m.cvx = program.problem
        rounds += 1
        status = solve_model(m, "osqp", verbose, options, warm_start=rounds > 1)
        usable = status in ("optimal", "optimal_inaccurate", "user_limit")
        if not usable or variables[0].value is None:
            m.expr.update(cut_rounds=rounds)
            return status
        worst = 0.0
        for q, pts in zip(m.quads, latest):
            P = np.asarray(q["P"].value, float)
            T = np.asarray(q["T"].value, float)
            ref = np.maximum(q["coef"] * q["p_ref"] ** 2, 1e-9)
            worst = max(worst, float(np.max((q["coef"] * P * P - T) / ref)))
            pts.append(P.copy())
            del pts[:-keep]
        step = max(
            float(np.max(np.abs(np.asarray(v.value, float) - c0)))
            for v, c0 in zip(variables, centre)
        )
        centre = [np.asarray(v.value, float).copy() for v in variables]
        if verbose:
            print(f"cuts round: violation {worst:.2e}, step {step:.2e}")
        if worst <= tol and step <= 1e3 * tol:
            converged = True
            break
    m.expr.update(cut_rounds=rounds)
    m.cvx = cp.Problem(cp.Minimize(objective), program.problem.constraints)  # true objective
    # the value of the last iterate (cvxpy has no setter; its stub types the cache as None)
    m.cvx._value = float(objective.value)  # type: ignore[assignment]
    if not converged and status == "optimal":
        # the last QP is optimal, the outer approximation is not: cuts still violated
        return "optimal_inaccurate"
    return status


#: price fields that enter the compiled problem only through Parameters (build.price_values)
_PRICE_FIELDS = {
    "fuel_price_eur_per_l",
    "fuel_energy_j_per_l",
    "electricity_price_eur_per_kwh",
    "interest_rate",
    "yearly_distance_m",
    "component_cost_weight",
    # the records' prices under a non-cost objective: post-processing only
    "real_fuel_eur_per_l",
    "real_electricity_eur_per_kwh",
    "cost_eur_fixed",
    "cost_eur_per_scale",
    "lifetime_years",
}
_COMPILED: OrderedDict[str, Model] = OrderedDict()
#: compiled problems kept per process: the default threshold scan's 12 schedules
COMPILED_CACHE_SIZE = 12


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
    keep: bool = True,
    memory: SolveMemory | None = None,
    osqp_max_intervals: int | None = OSQP_INTERVALS,
) -> tuple[Model, str, float]:
    """Build and solve for one engine on/off sequence. Returns (model, status, wall time [s]).

    With ``reuse`` (the default) a problem of the same structure as one solved before in this
    process (``structure_key``) is not built again: its compiled cvxpy problem gets the new
    prices as Parameter values. A sweep over prices or the component-cost weight then pays
    the model build and canonicalisation once per engine schedule (docs/benchmarks.md).
    ``keep=False`` uses a compiled problem already there but does not store a new one (the
    threshold refinement's schedules differ from job to job; the scan's are shared).
    ``memory``: the search's ``SolveMemory`` (``solve_model``). ``osqp_max_intervals``: as
    ``solve_convex``'s, with ``solver="osqp"`` (which also needs the QP sub-case).
    """
    check_problem(problem, engine_on)
    t0 = time.perf_counter()
    if solver == "osqp":
        check_osqp_fits(problem, osqp_max_intervals, raise_with="osqp_max_intervals")
        m = build(
            problem, engine_on, quad_mode="cuts", loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh
        )
        # the study's solver.options.osqp reach OSQP on every round (they were dropped here)
        status = _solve_cuts(m, verbose, options=solver_options)
        return m, status, time.perf_counter() - t0
    key = structure_key(problem, engine_on, solver, loss_penalty_eur_per_kwh) if reuse else None
    if key is not None and key in _COMPILED:
        m = _COMPILED[key]
        _COMPILED.move_to_end(key)
        set_prices(m, problem)
    else:
        m = build(
            problem, engine_on, quad_mode="cone", loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh
        )
        if key is not None and keep:
            _COMPILED[key] = m
            while len(_COMPILED) > COMPILED_CACHE_SIZE:
                _COMPILED.popitem(last=False)
    m, status = solve_or_single_fuel_cone(
        m,
        lambda: build(  # never cached
            problem,
            engine_on,
            quad_mode="cone",
            loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh,
            fuel_cones="single",
        ),
        solver,
        verbose,
        solver_options,
        memory,
    )
    return m, status, time.perf_counter() - t0


def solve_or_single_fuel_cone(
    m: Model,
    single: Callable[[], Model],
    solver: SolverName,
    verbose: bool,
    options: dict[str, Any] | None,
    memory: SolveMemory | None,
) -> tuple[Model, str]:
    """``solve_model(m)``, and after a solver failure of a program with a sized engine's fuel
    cones per interval (``m.expr["fuel_epigraphs"]``, ``build.fuel_quadratic_kwh``) the same
    program with one cone over them, ``single()``, solved instead; returns the model solved
    last and its status. On a schedule just short of feasible the cones per interval left
    Clarabel with a solver error where the one cone reports "infeasible", so the user gets the
    diagnosis (configs/phev_parallel.yaml on WLTC 1 without current limits at 8 kW, found in
    review). One cycle's program (``solve_fixed_schedule``) and a joint one
    (``convex.multicycle``) alike."""
    try:
        return m, solve_model(m, solver, verbose, options, memory)
    except SolverFailure:
        if not m.expr.get("fuel_epigraphs"):
            raise
    m = single()
    return m, solve_model(m, solver, verbose, options, memory)


#: solver settings of the one tighter re-solve when the forward simulation disagrees
TIGHT_TOLERANCES: dict[str, dict[str, Any]] = {
    "clarabel": {"tol_gap_rel": 1e-9, "tol_gap_abs": 1e-9, "tol_feas": 1e-10},
    "ecos": {"abstol": 1e-10, "reltol": 1e-10, "feastol": 1e-10},
}


#: The engine-on threshold search (eq. 47, the convex method's outer loop). A coarse scan (the
#: user's thresholds, or ``DEFAULT_SCAN_POINTS`` from 0 to the peak baseline power plus "never
#: on"), then a refinement around the cheapest threshold: the largest gap between it and its
#: nearest tried neighbour is split at the golden-section point, again and again, until on each
#: side the neighbour's cost is within ``THRESHOLD_REL_TOL`` of the best (the curve is flat to
#: 0.1 % there), no other engine schedule lies between them (a schedule only changes where the
#: threshold crosses a baseline power of the cycle), or ``MAX_THRESHOLD_SOLVES`` convex programs
#: were solved. The curve is not monotone (on configs/phev_parallel.yaml it has a local
#: minimum, measured in docs/convex.md), so the refinement always centres on the best point found.
THRESHOLD_REL_TOL = 1e-3
#: cap on the convex solves of one threshold search, coarse scan included (the convex paper
#: uses about 30 thresholds)
MAX_THRESHOLD_SOLVES = 30
#: coarse scan when the study names no thresholds: this many from 0 to the peak baseline power,
#: plus "never on"
DEFAULT_SCAN_POINTS = 11
#: a gap between tried thresholds narrower than this share of the largest baseline power is
#: not split further (near a jump of the curve, or an infeasible neighbour, the cost criterion
#: never holds): the threshold is known to 0.5 % of the power range
THRESHOLD_RESOLUTION = 5e-3
#: golden-section fraction: a new threshold lies this far into the larger gap next to the best
GOLDEN = (3.0 - 5.0**0.5) / 2.0


def solve_tighter(
    m: Model,
    solver: SolverName,
    verbose: bool,
    options: dict[str, Any] | None,
    memory: SolveMemory | None = None,
) -> str:
    """Solve a solved model ``m`` (one cycle's or a joint holder) once more with the solver's
    ``TIGHT_TOLERANCES`` over ``options``; returns the status the model then holds. A usable
    tighter solve is the answer (its values, its objective), whatever its forward simulation
    says; else the first solve is put back into the model (solved again with ``options``)."""
    tight = {**(options or {}), **TIGHT_TOLERANCES[solver]}
    try:
        status = solve_model(m, solver, verbose, tight, memory)
    except SolverFailure:
        status = "failed"
    if status in ("optimal", "optimal_inaccurate"):
        return status
    return solve_model(m, solver, verbose, options, memory)


@dataclasses.dataclass
class _Try:
    """One engine schedule of the threshold search and what its solve gave."""

    threshold_w: float | None  # None: the schedule is fixed by the problem
    on: np.ndarray
    stage: str  # "scan", "refine" or "fixed"
    status: str = ""
    cost: float | None = None  # total EUR/100 km (operational + weight x component)
    message: str = ""
    error: HevstudyError | None = None  # what a pre-check or the solver raised
    solve_s: float = 0.0
    same_as: _Try | None = None  # an earlier try with the same schedule (not solved again)
    runs: int = 0  # solver calls for this schedule (plain, refined, limit rounds, tighter)
    # (model, what postprocess read back, forward simulation) while this try is the best
    result: tuple[Model, Postprocessed, dict[str, Any]] | None = None


def _success(status: str, accept_inaccurate: bool) -> bool:
    return status == "optimal" or (accept_inaccurate and status == "optimal_inaccurate")


def _diagnose(problem: Problem, engine_on: np.ndarray) -> dict[str, Any] | None:
    """Re-solve an infeasible schedule with its requirements priced instead of imposed.

    The diagnosis model (``build(..., diagnose=True)``) allows unserved power on the electric
    bus at 1000 EUR/kWh and, where ``soc_initial`` is set, a final energy below the initial one
    at 100 EUR/kWh (both far above every real price, the second cheaper, so that a shortfall
    the end condition alone causes shows as that). Returns the unserved energy [kWh], where it
    starts, the final-SOC shortfall per buffer and a message naming the requirement; None
    when the diagnosis does not solve or shows no shortfall.
    """
    from hevstudy.convex.build import build as build_model
    from hevstudy.physics.buffers import charge_from_cell_energy

    try:
        m = build_model(problem, engine_on, diagnose=True)
        assert m.cvx is not None  # build() compiles the problem last
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            m.cvx.solve(solver=cp.CLARABEL, canon_backend=CANON_BACKEND)
    except Exception:  # the diagnosis is best effort
        return None
    U = m.vars["bus-unserved"].value
    if U is None:
        return None
    d = problem.demand
    short = np.flatnonzero(U > 1e-3)  # > 1 W
    unserved_kwh = float(d.dt_s @ np.maximum(U, 0.0)) / 3600.0 if short.size else 0.0
    final: dict[str, tuple[float, float, float]] = {}
    for b in problem.buffers:
        v = m.vars.get(f"{b.name}-final_shortfall")
        if v is None or v.value is None:
            continue
        unit = m.expr[f"{b.name}-e_unit_j"]
        kwh = float(v.value) * unit / 3.6e6
        if kwh <= 1e-6:
            continue
        sB = float(
            np.asarray(
                m.expr["scales"][b.name].value
                if hasattr(m.expr["scales"][b.name], "value")
                else m.expr["scales"][b.name]
            )
        )
        E = np.asarray(m.vars[f"{b.name}-E"].value, float) * unit / (sB * b.n_cells)
        q = charge_from_cell_energy(E[[0, -1]], b.cell_u0_v, b.cell_capacitance_f)
        final[b.name] = (float(q[0] / b.cell_charge_max_c), float(q[1] / b.cell_charge_max_c), kwh)
    excess_var = m.vars.get("co2-excess")
    excess = float(excess_var.value) if excess_var is not None and excess_var.value else 0.0
    if short.size == 0 and not final and excess <= 1e-6:
        return None
    parts = []
    if short.size:
        k = int(short[0])
        parts.append(
            f"electric supply: from t = {d.time_s[k]:.0f} s the engine "
            f"({'on' if engine_on[k] else 'off'}), buffers and charger cannot deliver what the "
            f"motor needs ({U[k]:.1f} kW short there, {unserved_kwh:.2f} kWh over "
            f"{short.size} intervals): the buffers' energy window or charging cannot balance "
            f"the cycle"
        )
    for nm, (s0, s1, kwh) in final.items():
        parts.append(
            f"{nm}: soc_initial is set, so the final SOC must be >= the initial {s0:.3f}, but "
            f"the best energy management ends at {s1:.3f} ({kwh:.3g} kWh short): the cycle "
            f"takes more energy from the {nm} than engine and charging can return"
        )
    if excess > 1e-6 and problem.co2_cap is not None:
        cap = problem.co2_cap.cap_g_per_km
        parts.append(
            f"CO2: this design emits about {cap + excess:.4g} g/km at best on this engine "
            f"schedule, over the cap of {cap:.4g} g/km (emissions.co2_cap_g_per_km)"
        )
    hint = (
        "charge more (longer or more charging, a larger charger), run the engine more (a lower "
        "engine-on threshold), or leave soc_initial unset (final SOC = initial at a free level)"
        if final and not short.size
        else "raise emissions.co2_cap_g_per_km, or allow larger buffers, more charging or a "
        "cleaner grid (charging.grid_co2_g_per_kwh)"
        if excess > 1e-6 and not short.size
        else "allow larger buffers or more charging"
    )
    return {
        "unserved_kwh": unserved_kwh,
        "final_shortfall_kwh": sum(v[2] for v in final.values()),
        "co2_excess_g_per_km": excess,
        "message": "; ".join(parts),
        "hint": hint,
    }


def _fallback_message(problem: Problem, engine_on: np.ndarray) -> str:
    parts = []
    if problem.engine is not None or problem.combustion is not None:
        parts.append(f"engine on {int(np.sum(engine_on))} of {engine_on.size} intervals")
    for b in problem.buffers:
        parts.append(
            f"{b.name} scale {b.scale.lower:g}..{b.scale.upper:g}, window "
            f"{b.cell_energy_min_j / 3600:.3g}..{b.cell_energy_max_j / 3600:.3g} Wh per cell"
            + (
                ", final SOC >= initial (soc_initial)"
                if b.initial_cell_energy_j is not None
                else ""
            )
        )
    return (
        "no energy management meets every limit over the cycle (the power pre-checks passed, so "
        "the buffers' energy window, the end condition or charging cannot balance the cycle): "
        + "; ".join(parts)
    )


def _thr_text(t: _Try) -> str:
    if t.threshold_w is None:
        return "the given schedule"
    return "never on" if not np.isfinite(t.threshold_w) else f"{t.threshold_w / 1e3:.4g} kW"


def _infeasible_error(problem: Problem, tries: list[_Try]) -> InfeasibleDesign:
    """The error of a search where no schedule is feasible: the closest one's requirement.

    Each infeasible schedule is diagnosed (``_diagnose``); the closest to feasible is the one
    with the least unserved energy, then the least final-SOC shortfall; schedules refused by
    the power pre-checks come after them, by their power shortfall.
    """
    ranked = []
    for t in tries:
        if t.same_as is not None or t.status != "infeasible":
            continue
        if t.error is not None:  # a pre-check: its message names the requirement
            shortfall = getattr(t.error, "shortfall_kw", None)  # InfeasibleDesign's, if measured
            short_kw = np.inf if shortfall is None else shortfall
            ranked.append(((1, short_kw, 0.0, 0.0), t, t.message, t.error.hint))
            continue
        diag = _diagnose(problem, t.on)
        if diag is None:
            ranked.append(
                (
                    (2, 0.0, 0.0, 0.0),
                    t,
                    _fallback_message(problem, t.on),
                    "allow larger buffers or more charging",
                )
            )
        else:
            ranked.append(
                (
                    (
                        0,
                        diag["unserved_kwh"],
                        diag["final_shortfall_kwh"],
                        diag["co2_excess_g_per_km"],
                    ),
                    t,
                    diag["message"],
                    diag["hint"],
                )
            )
    if not ranked:
        return InfeasibleDesign("no engine schedule gives a feasible design")
    ranked.sort(key=lambda r: r[0])
    _key, best, msg, hint = ranked[0]
    if len(ranked) == 1:  # one schedule tried: its requirement as it is
        return InfeasibleDesign(msg, hint=hint)

    def short(r) -> str:
        k = r[0]
        if k[0] == 0:
            co2 = f", {k[3]:.3g} g/km over the CO2 cap" if k[3] > 0 else ""
            return (
                f"{_thr_text(r[1])}: {k[1]:.3g} kWh unserved, {k[2]:.3g} kWh final-SOC "
                f"shortfall{co2}"
            )
        if k[0] == 1:
            return f"{_thr_text(r[1])}: power pre-check ({k[1]:.3g} kW short)"
        return f"{_thr_text(r[1])}: undiagnosed"

    listing = "; ".join(short(r) for r in sorted(ranked, key=lambda r: r[1].threshold_w or 0.0))
    return InfeasibleDesign(
        f"no engine-on threshold of the {len(ranked)} tried gives a feasible design; the closest, "
        f"{_thr_text(best)}: {msg} (per threshold: {listing})",
        hint=hint,
    )


def _gap_threshold(
    x_lo: float, x_hi: float, best_x: float, values: np.ndarray, resolution_w: float = 0.0
) -> float | None:
    """A threshold strictly between two tried ones whose engine schedule differs from both.

    ``values`` are the sorted distinct baseline powers where the threshold rule can switch;
    the schedule of threshold t is ``baseline > t``, so t differs from x_lo and x_hi iff some
    value lies in (x_lo, t] and some in (t, x_hi]. The golden-section point of the gap, measured
    from the best end, rounded to 0.1 kW when that keeps it a new schedule; else the nearest
    switching value. None when the gap holds no other schedule or is narrower than
    ``resolution_w`` [W].
    """
    inside = values[(values > x_lo) & (values <= x_hi)]
    if inside.size < 2 or x_hi - x_lo < resolution_w:
        return None
    g = best_x + GOLDEN * ((x_hi if best_x == x_lo else x_lo) - best_x)
    for cand in (round(g / 100.0) * 100.0, g):
        if inside[0] <= cand < inside[-1]:
            return float(cand)
    j = int(np.clip(np.searchsorted(inside, g, side="right") - 1, 0, inside.size - 2))
    return float(inside[j])


_T = TypeVar("_T")


def refinement_probe(
    tries: Sequence[_T],
    best: _T,
    pos: Callable[[_T], float],
    eligible_cost: Callable[[_T], float],
    values: np.ndarray,
    resolution: float,
    rel_tol: float,
) -> tuple[float | None, str]:
    """The threshold refinement's next probe [W] around the cheapest try ``best`` (whose
    ``cost`` is set): a point in the larger of the gaps to its neighbouring tries, on the sides
    that are not flat to ``rel_tol``; or ``(None, why)`` when the search stops: "resolution"
    (no other engine schedule in a gap, or the gap is narrower than ``resolution``) or
    "converged" (flat on both sides). ``pos`` places a try on the threshold axis,
    ``eligible_cost`` is its cost or inf; shared by one cycle and several (convex.multicycle)."""
    cost = getattr(best, "cost", None)
    assert cost is not None  # a successful try has its cost
    xb, cb = pos(best), float(cost)
    pts = sorted({pos(t): t for t in tries if pos(t) != xb}.items())
    sides = [
        s for s in ([p for p in pts if p[0] < xb][-1:], [p for p in pts if p[0] > xb][:1]) if s
    ]
    gaps, resolved = [], False
    for ((x, t),) in sides:
        if eligible_cost(t) - cb <= rel_tol * abs(cb):
            continue  # flat to the tolerance on this side
        lo, hi = (x, xb) if x < xb else (xb, x)
        probe = _gap_threshold(lo, hi, xb, values, resolution)
        if probe is None:
            resolved = True  # no other engine schedule between the two, or a narrow gap
        else:
            gaps.append((hi - lo, probe))
    if not gaps:
        return None, "resolution" if resolved else "converged"
    return max(gaps)[1], ""


class _SearchTry(Protocol):
    """What the threshold search reads of a try (``_Try``, ``convex.multicycle._JointTry``)."""

    @property
    def threshold_w(self) -> float | None: ...
    @property
    def status(self) -> str: ...
    @property
    def cost(self) -> float | None: ...
    @property
    def same_as(self) -> _SearchTry | None: ...
    @property
    def stage(self) -> str: ...
    @property
    def message(self) -> str: ...
    @property
    def solve_s(self) -> float: ...

    result: Any


_S = TypeVar("_S", bound=_SearchTry)


def switching_values(
    baselines: Sequence[np.ndarray], forced: Sequence[np.ndarray | None]
) -> np.ndarray:
    """The sorted distinct baseline powers [W] where the threshold rule can switch the engine:
    those of every cycle's intervals not forced on (``forced`` None: none is); ``[0]`` when
    every interval is forced."""
    frees = [
        ~np.asarray(f, bool) if f is not None else np.ones(np.shape(b), bool)
        for b, f in zip(baselines, forced)
    ]
    parts = [np.asarray(b)[f] for b, f in zip(baselines, frees) if np.any(f)]
    return np.unique(np.concatenate(parts)) if parts else np.zeros(1)


def keep_if_best(best: list[_S], t: _S, result: Any, accept_inaccurate: bool) -> None:
    """Make the solved try ``t`` (its ``cost`` set) the best, holding ``result``, when it is a
    success and the best is not, or both are alike and ``t`` is cheaper; the try it displaces
    drops its result (one solved model kept in memory). ``best`` holds 0 or 1 try."""
    b = best[0] if best else None
    mine = _success(t.status, accept_inaccurate)
    theirs = b is not None and _success(b.status, accept_inaccurate)
    assert t.cost is not None  # a solved try has its cost
    if (
        b is None
        or (mine and not theirs)
        or (mine == theirs and (b.cost is None or t.cost < b.cost))
    ):
        if b is not None:
            b.result = None
        t.result = result
        best[:] = [t]


@dataclasses.dataclass(frozen=True)
class SearchSettings:
    """The threshold search's settings (``solve_convex``'s arguments of the same names)."""

    accept_inaccurate: bool  # optimal_inaccurate counts as a success
    refine: bool  # refine around the cheapest scanned threshold
    rel_tol: float  # the refinement's stopping tolerance on the cost [-]
    max_solves: int  # cap on convex solves, coarse scan included


def threshold_search(
    run: Callable[[float, str], _S],
    tries: list[_S],
    best: list[_S],
    values: np.ndarray,
    thresholds_w: Iterable[float] | None,
    settings: SearchSettings,
) -> str:
    """The outer search over the engine-on threshold P_on [W] (eq. 47): the coarse scan
    ``thresholds_w`` (None: ``DEFAULT_SCAN_POINTS`` from 0 to the largest switching value, plus
    "never on"), then with ``settings.refine`` the refinement around the cheapest try
    (``refinement_probe``), at most ``settings.max_solves`` solves in all. ``run(threshold, stage)``
    solves one threshold's schedule (one cycle's or several cycles') and appends its try to
    ``tries``, a repeated schedule as a try whose ``same_as`` is set; ``best`` is the list its
    tries are kept in (``keep_if_best``). ``values`` are the switching values
    (``switching_values``). Returns why the search stopped: "scan only", "resolution",
    "converged" or "max_solves"."""
    accept_inaccurate, refine = settings.accept_inaccurate, settings.refine
    rel_tol, max_solves = settings.rel_tol, settings.max_solves
    top = float(values[-1])
    if thresholds_w is None:
        thresholds_w = list(np.linspace(0.0, max(top, 0.0), DEFAULT_SCAN_POINTS)) + [np.inf]
    scan = [float(x) for x in thresholds_w]
    if not scan:
        raise ConfigError(
            "the engine-on threshold list is empty", path="solver.engine_on_thresholds_kw"
        )

    def eligible_cost(t: _S) -> float:
        ok = t.cost is not None and _success(t.status, accept_inaccurate)
        return t.cost if ok and t.cost is not None else np.inf

    def pos(t: _S) -> float:  # thresholds above every switching value are all "never on"
        assert t.threshold_w is not None  # every try of the search has a threshold
        return min(float(t.threshold_w), top)

    n_solves = lambda: sum(1 for t in tries if t.same_as is None)  # noqa: E731
    for thr in scan:
        if n_solves() >= max_solves:
            break
        run(thr, "scan")
    resolution = THRESHOLD_RESOLUTION * max(abs(top), 1.0)
    stop = "scan only"
    while refine and len(scan) >= 2 and best and _success(best[0].status, accept_inaccurate):
        probe, ends = refinement_probe(
            tries, best[0], pos, eligible_cost, values, resolution, rel_tol
        )
        if probe is None:
            return ends
        if n_solves() >= max_solves:
            return "max_solves"
        run(probe, "refine")
    return stop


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
    accept_inaccurate: bool = False,
    refine: bool = True,
    threshold_rel_tol: float = THRESHOLD_REL_TOL,
    max_threshold_solves: int = MAX_THRESHOLD_SOLVES,
    osqp_max_intervals: int | None = OSQP_INTERVALS,
) -> Solution:
    """Size the components and optimise the energy management of a series or parallel powertrain.

    Parameters
    ----------
    problem : the solver-ready problem (``hevstudy.powertrain.problem``).
    solver : ``"clarabel"`` (default), ``"ecos"``, or ``"osqp"`` (QP sub-case only: fixed sizes
        and constant OCV; anything else raises ``ConfigError``).
    thresholds_w : the coarse scan of engine-on thresholds P_on [W] (eq. 47, outer search);
        None: ``DEFAULT_SCAN_POINTS`` thresholds from 0 to the largest baseline power, plus
        "never on" (``inf``). With ``refine`` the search then refines around the cheapest
        threshold within the scanned range (the module's ``THRESHOLD_REL_TOL`` comment).
        Ignored when ``problem.engine.on`` is set.
    force_engine_on : mask of intervals where the engine must be on whatever the threshold.
    performance_engine : on the performance part of the cycle (``demand.performance``),
        ``"on"`` (default) keeps the engine on throughout, so that meeting the acceleration
        requirement does not rely on what the buffers happen to hold; ``"rule"`` applies the
        threshold rule there too.
    loss_penalty_eur_per_kwh : tiny price on the relaxed losses so that wasted energy goes to
        the friction brake (see ``convex.build``); not included in reported costs.
    accept_inaccurate : count the solver's ``optimal_inaccurate`` as a usable answer (the
        study's ``solver.accept_inaccurate``); the status stays ``optimal_inaccurate``.
    refine, threshold_rel_tol, max_threshold_solves : the threshold refinement, its stopping
        tolerance on the cost [-] and its cap on convex solves (coarse scan included).
    osqp_max_intervals : with ``solver="osqp"``, the most intervals accepted (a study's
        ``limits.osqp_intervals``; None: no bound): more raise ``ConfigError`` before any solve.

    Returns
    -------
    Solution (method "convex"); see docs/convex.md for ``extra``. Its status is that of the
    convex program at the best threshold found: ``optimal`` only when the solver says so and
    the forward simulation (``post.forward_simulation``) agrees (else ``inexact``).

    Raises
    ------
    InfeasibleDesign : a requirement cannot be met (the message names it and the time, for the
        threshold closest to feasible).
    SolverFailure : the solver failed or returned an unusable status.
    ConfigError : bad problem data or a solver that cannot handle the problem.
    """
    problem.check()
    if solver not in _CVXPY_NAMES:
        raise ConfigError(f"unknown solver {solver!r}; use clarabel, ecos or osqp", path="solver")
    if solver_options:
        # the settings checked as a study's are (schemas/solver_options.py), before any solve
        check_solver_settings(solver, solver_options, file=None, at="solver_options")
    if solver == "osqp":
        check_osqp_fits(problem, osqp_max_intervals, raise_with="osqp_max_intervals")
    n = problem.demand.n
    eng = problem.engine if problem.engine is not None else problem.combustion
    perf = problem.demand.performance
    if perf is not None and performance_engine == "on":
        force_engine_on = perf if force_engine_on is None else (np.asarray(force_engine_on) | perf)
    baseline = np.asarray(problem.demand.baseline_power_w, float)
    weight = problem.economy.component_cost_weight
    tries: list[_Try] = []
    seen: dict[bytes, _Try] = {}
    best: list[_Try] = []  # the best eligible try so far (0 or 1 element)
    memory = SolveMemory()  # this search's only: the record never depends on earlier jobs

    def run(thr: float | None, on: np.ndarray, stage: str) -> _Try:
        key = np.packbits(on).tobytes()
        if key in seen:
            first = seen[key]
            t = _Try(
                thr,
                on,
                stage,
                status=first.status,
                cost=first.cost,
                same_as=first,
                message=first.message,
                error=first.error,
            )
            tries.append(t)
            return t
        t = _Try(thr, on, stage)
        seen[key] = t
        tries.append(t)
        runs0 = memory.runs
        try:
            m, status, dt = solve_fixed_schedule(
                problem,
                on,
                solver=solver,
                verbose=verbose,
                loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh,
                reuse=reuse,
                solver_options=solver_options,
                keep=stage != "refine",
                memory=memory,
                osqp_max_intervals=osqp_max_intervals,
            )
        except InfeasibleDesign as exc:  # a pre-check: this schedule cannot drive the cycle
            t.status, t.message, t.error = "infeasible", exc.message, exc
            return t
        except SolverFailure as exc:
            # a schedule so nearly infeasible that the solver gives up is one failed try of
            # the outer search, not the end of the study
            t.status, t.message, t.error = "failed", exc.message, exc
            return t
        t.solve_s = dt
        t.runs = memory.runs - runs0
        if status in ("infeasible", "infeasible_inaccurate"):
            t.status = "infeasible"
            return t
        if status not in ("optimal", "optimal_inaccurate"):
            t.status, t.message = "failed", f"{solver} returned status {status!r}"
            return t
        res = postprocess(m)
        fw = forward_simulation(m, res)
        if not fw["ok"] and solver in TIGHT_TOLERANCES:
            # the solver's gap tolerance is loose against the tiny loss penalty where a current
            # limit binds during regeneration: the waste then spreads over the relaxed losses
            # instead of the friction brake (the PHEV on NEDC: slack 1.1e-3 at tol_gap 1e-7,
            # 6e-6 and "optimal" at 1e-9, cost 1.6e-5 lower; measured). One tighter solve.
            t0 = time.perf_counter()
            status = solve_tighter(m, solver, verbose, solver_options, memory)
            t.solve_s = (t.solve_s or 0.0) + time.perf_counter() - t0
            t.runs = memory.runs - runs0
            res = postprocess(m)
            fw = forward_simulation(m, res)
        op = problem.economy.objective_operational(
            res.costs.operational, res.fuel_l_per_100km, res.electricity_kwh_per_100km
        )
        t.cost = op + weight * res.costs.component  # the objective's, EUR under cost
        t.status = status
        if not fw["ok"]:
            t.status, t.message = "inexact", forward_message(fw)
        elif status == "optimal_inaccurate":
            t.message = "solver status optimal_inaccurate" + (
                " (accepted: solver.accept_inaccurate)" if accept_inaccurate else ""
            )
        keep_if_best(best, t, (m, res, fw), accept_inaccurate)
        return t

    if eng is None or eng.on is not None:
        on = np.zeros(n, dtype=bool) if eng is None else np.asarray(eng.on, dtype=bool)
        t = run(None, on, "fixed")
        if not best:
            if t.status == "infeasible":
                raise _infeasible_error(problem, tries)
            raise (
                t.error
                if t.error is not None
                else SolverFailure(t.message, hint="try another solver (clarabel, ecos)")
            )
        return _solution(problem, best[0], tries, solver, accept_inaccurate, "fixed")

    values = switching_values([baseline], [force_engine_on])
    stop = threshold_search(
        lambda thr, stage: run(
            thr, engine_on_by_threshold(baseline, thr, force_on=force_engine_on), stage
        ),
        tries,
        best,
        values,
        thresholds_w,
        SearchSettings(accept_inaccurate, refine, threshold_rel_tol, max_threshold_solves),
    )
    if not best:
        if any(t.status == "infeasible" for t in tries):
            raise _infeasible_error(problem, tries)
        last = [t for t in tries if t.same_as is None][-1]
        raise (
            last.error
            if last.error is not None
            else SolverFailure(
                last.message or "no threshold solved", hint="try another solver (clarabel, ecos)"
            )
        )
    return _solution(
        problem, best[0], tries, solver, accept_inaccurate, stop, rel_tol=threshold_rel_tol
    )


def threshold_curve(
    tries: Sequence[_S], on_fraction: Callable[[_S], float]
) -> list[dict[str, Any]]:
    """The threshold curve for the record, one row a try (``on_fraction``: its engine-on share
    of the time [-]), sorted by threshold (never on last)."""
    rows = []
    for t in tries:
        row: dict[str, Any] = {
            "threshold_kw": None if t.threshold_w is None else t.threshold_w / 1e3,
            "cost_eur_per_100km": t.cost,
            "status": t.status,
            "stage": t.stage,
            "engine_on_fraction": on_fraction(t),
            "solve_time_s": t.solve_s,
        }
        runs = getattr(t, "runs", 0)
        if runs:
            # solver calls for the schedule: 2 where a plain Clarabel solve fell short and the
            # refined one followed, 1 once the search starts refined (``SolveMemory``)
            row["solver_runs"] = runs
        if t.same_as is not None:
            row["same_schedule_as_kw"] = (
                None if t.same_as.threshold_w is None else t.same_as.threshold_w / 1e3
            )
        if t.message and t.status != "optimal":
            row["message"] = t.message
        rows.append(row)
    key = lambda r: np.inf if r["threshold_kw"] is None else r["threshold_kw"]  # noqa: E731
    return sorted(rows, key=key)


def _solution(
    problem,
    best: _Try,
    tries: list[_Try],
    solver: str,
    accept_inaccurate: bool,
    stop: str,
    rel_tol: float = THRESHOLD_REL_TOL,
) -> Solution:
    assert best.result is not None  # the best try keeps its results
    m, res, fw = best.result
    assert m.cvx is not None  # build() compiles the problem last
    status = best.status
    thr = best.threshold_w
    solved = [t for t in tries if t.same_as is None]
    times = [t.solve_s for t in solved]
    total_time = float(sum(times))
    tried = [(t.threshold_w / 1e3, t.cost) for t in tries if t.threshold_w is not None]
    p = problem
    sc = res.scales
    sizes = p.size_record(sc)  # the same record as every method writes
    extra: dict[str, Any] = {
        "solver": solver,
        "slack": res.slack,
        "energy_balance_rel_error": res.energy_balance_rel_error,
        "energy_balance": res.energy_balance.as_dict(),
        "brake_energy_kwh": res.brake_energy_kwh,
        "component_costs_eur_per_100km": res.component_costs,
        "fuel_cost_eur_per_100km": res.costs.fuel,
        "electricity_cost_eur_per_100km": res.costs.electricity,
        "fuel_kwh": res.fuel_kwh,
        "plug_kwh": res.plug_kwh,
        "distance_m": p.demand.distance_m,
        "vehicle_mass_kg": res.mass_kg,
        "threshold_search": [list(t) for t in tried],
        "threshold_kw": None if thr is None else thr / 1e3,
        "solve_times_s": times,
        "forward_simulation": fw,
        "accept_inaccurate": bool(accept_inaccurate),
        "solver_objective": float(m.cvx.value),
        # the buffers' energy-balance co-states (docs/ecms.md: the ECMS equivalence factor)
        "costate": buffer_costates(m),
        # shadow prices at this schedule (convex.sensitivity; the adapter names them by field)
        "problem_sensitivities": problem_sensitivities(m.cvx.objective.expr, [m]),
    }
    for nm, b in res.buffers.items():
        extra[f"final_soc_{nm}"] = b.final_soc
        extra[f"initial_soc_{nm}"] = b.initial_soc
        extra[f"soc_range_used_{nm}"] = [b.soc_min_used, b.soc_max_used]
        # energy stored while connected: the grid split between buffer ports is not unique
        # (the ports share the electric bus), what each buffer absorbs is
        chg = p.charger.available if p.charger is not None else np.zeros(p.demand.n, bool)
        extra[f"charged_energy_kwh_{nm}"] = float(m.dt_h @ (chg * np.maximum(-b.P_s_kw, 0.0)))
    if p.engine is not None or p.combustion is not None:
        on = m.engine_on.astype(int)
        extra["engine_starts"] = int(np.sum(np.diff(on) > 0) + on[0])
        # share of the cycle's time (not of its intervals: merged standstill steps and
        # inserted parking are longer than the driving steps)
        extra["engine_on_fraction"] = float(p.demand.dt_s @ on / np.sum(p.demand.dt_s))
    loss_check, warns = check_losses(p)
    tr = res.trajectories
    pm, lm = tr["P_motor_mech_kw"], motor_loss_exact_kw(m, tr["P_motor_mech_kw"], sc["motor"])
    dt = p.demand.dt_s
    mot_in = float(dt @ np.where(pm > 0, pm + lm, 0.0))
    gen_in = float(dt @ np.where(pm < 0, -pm, 0.0))
    loss_check["motor"]["cycle_efficiency"] = {
        "motoring": float(dt @ np.maximum(pm, 0.0)) / mot_in if mot_in > 0 else None,
        "generating": float(dt @ np.where(pm < 0, -pm - lm, 0.0)) / gen_in if gen_in > 0 else None,
    }
    extra["loss_check"] = loss_check
    extra["warnings"] = warns
    if thr is not None or stop != "fixed":
        total_s = float(np.sum(p.demand.dt_s))
        extra["threshold_curve"] = threshold_curve(
            tries, lambda t: float(p.demand.dt_s @ t.on) / total_s
        )
        # the rule switches the engine on nowhere (only where forced, e.g. a performance part)
        base = np.asarray(p.demand.baseline_power_w, float)
        perf = p.demand.performance
        free = (
            base if perf is None or not np.any(~perf) else base[~perf]
        )  # the performance run is forced on
        extra["threshold_never_on"] = bool(thr is not None and thr >= float(np.max(free)))
        extra["threshold_solves"] = len(solved)
        extra["threshold_search_stop"] = stop
        extra["threshold_rel_tol"] = rel_tol
    if status == "optimal":
        msg = ""
    else:
        msg = best.message or f"solver status {status}"
    if thr is not None:
        note = (
            f"best of {len(solved)} engine-on threshold{'s' if len(solved) != 1 else ''} ({_thr_text(best)}; search "
            f"stopped: {stop}); {status} for that schedule"
        )
        msg = note if not msg else f"{msg}; {note}"
    return Solution(
        method="convex",
        status=status,
        sizes=sizes,
        costs_eur_per_100km={
            "operational": res.costs.operational,
            "component": res.costs.component,
            "total": res.costs.total,
        },
        fuel_l_per_100km=res.fuel_l_per_100km,
        electricity_kwh_per_100km=res.electricity_kwh_per_100km,
        max_relative_slack=res.max_relative_slack,
        solve_time_s=total_time,
        trajectories=res.trajectories,
        extra=extra,
        message=msg,
    )
