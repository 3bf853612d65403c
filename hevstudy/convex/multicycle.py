"""One design over several weighted cycles (``cycles:``): the convex program of each cycle
(``convex.build``) joined by shared size variables, with the weighted operating cost.

The joint objective is the design's component cost (once) plus, for each cycle c with weight
w_c (its share of the yearly distance), w_c times that cycle's operating cost per 100 km on
its own distance (fuel, electricity, the loss penalty): the yearly cost per 100 km of a
vehicle that drives each cycle for its share of the year. Each cycle keeps its own energy
management, buffer trajectories and end conditions; the size variables of the first cycle's
program are the design, the others are tied to them by equalities.

The engine on/off rule (eq. 47) takes one threshold, shared by every cycle: the rule is one
controller of the vehicle, and one scalar keeps the outer search as cheap as for one cycle
(docs/convex.md, "Several cycles"). A threshold's schedule on each cycle is the rule applied
to that cycle's baseline power; the search (``convex.solve``'s scan and golden-section
refinement) runs over the union of the cycles' switching powers.
"""

from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import cvxpy as cp
import numpy as np

from hevstudy.convex.build import FuelCones, Model, build, co2_g_per_km
from hevstudy.convex.checks import check_problem
from hevstudy.convex.from_study import buffer_sizing, electric_range, prepare, with_replay_warning
from hevstudy.convex.post import Postprocessed, forward_message, forward_simulation, postprocess
from hevstudy.convex.sensitivity import study_sensitivities
from hevstudy.convex.solve import (
    MAX_THRESHOLD_SOLVES,
    THRESHOLD_REL_TOL,
    TIGHT_TOLERANCES,
    SearchSettings,
    SolveMemory,
    SolverName,
    _diagnose,
    _solution,
    _Try,
    keep_if_best,
    solve_or_single_fuel_cone,
    solve_tighter,
    switching_values,
    threshold_curve,
    threshold_search,
)
from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError, HevstudyError, InfeasibleDesign, SolverFailure
from hevstudy.powertrain import problem as P
from hevstudy.powertrain.mission import merge_is_exact
from hevstudy.powertrain.model import study_problem
from hevstudy.powertrain.multicycle import CycleCase, call_on_case, weighted_solution
from hevstudy.powertrain.record import study_record
from hevstudy.powertrain.schedule import engine_on_by_threshold
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study

#: the least weight of a cycle's fuel and electricity in the joint program [-]: a cycle of
#: weight 0 still constrains the design, and with its fuel free its energy management would be
#: any feasible one; at 1e-4 it is that cycle's optimum (resolved by the solver's 1e-7 gap) and
#: moves the design by about 1e-4 of that cycle's operating cost. Reported costs use the
#: weights as given.
MIN_PROGRAM_WEIGHT = 1e-4
#: the least weight of a cycle's loss penalty [-]: with the weight's own share (1e-4 for a
#: cycle of weight 0) that cycle's relaxation was not tight (HWFET at weight 0 beside JN1015:
#: the forward simulation's SOC drift 0.006, power balance 0.004 of the peak; measured);
#: 0.01 keeps it tight. One cycle listed twice at 0.5 and 0.5 keeps the penalty of one cycle.
MIN_PENALTY_WEIGHT = 1e-2


@dataclass
class Joint:
    """The joint program: each cycle's model, the weights, and a holder ``Model`` whose ``cvx``
    is the joint cvxpy problem (what ``solve.solve_model`` solves)."""

    models: list[Model]
    weights: list[float]
    holder: Model


def build_joint(
    problems: Sequence[P.Problem],
    weights: Sequence[float],
    schedules: Sequence[np.ndarray],
    *,
    loss_penalty_eur_per_kwh: float = 1e-3,
    fuel_cones: FuelCones = "interval",
) -> Joint:
    """Build each cycle's program and join them: shared sizes, weighted operating cost, and a
    CO2 cap on the weighted CO2 (not on each cycle's). ``fuel_cones`` as ``build``'s."""
    cap = problems[0].co2_cap
    models = [
        build(
            replace(p, co2_cap=None),
            on,
            loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh,
            fuel_cones=fuel_cones,
        )
        for p, on in zip(problems, schedules)
    ]
    m0 = models[0]
    objective: Any = m0.cost_terms["component_weighted"]
    constraints: list = []
    for m, w in zip(models, weights):
        constraints += m.constraints
        # the cycle's operating cost per 100 km (fuel, electricity, loss penalty): its
        # objective without the design's component cost, counted once above
        w_p = max(float(w), MIN_PROGRAM_WEIGHT)
        objective = objective + w_p * (m.expr["objective"] - m.cost_terms["component_weighted"])
        # the loss penalty keeps each relaxation tight: a numerical device, not a cost
        # (convex.build), so a light cycle keeps at least MIN_PENALTY_WEIGHT of it
        if w_p < MIN_PENALTY_WEIGHT and loss_penalty_eur_per_kwh > 0:
            top_up = (MIN_PENALTY_WEIGHT - w_p) * loss_penalty_eur_per_kwh * m.per_100km
            for L in m.penalty_terms:
                objective = objective + top_up * (m.dt_h @ L)
    for m in models[1:]:
        for name, v in m0.vars.items():
            if name.endswith("-scale"):
                constraints.append(m.vars[name] == v)
    if cap is not None:
        parts = [(w, co2_g_per_km(m, cap)) for m, w in zip(models, weights)]
        if any(g is not None for _w, g in parts):
            constraints.append(
                sum(float(w) * g for w, g in parts if g is not None) <= cap.cap_g_per_km
            )
    holder = Model(problem=problems[0], engine_on=np.asarray(schedules[0], bool), quad_mode="cone")
    holder.cvx = cp.Problem(cp.Minimize(objective), constraints)
    # the cycles' fuel cones per interval, for solve.solve_or_single_fuel_cone
    holder.expr["fuel_epigraphs"] = [e for m in models for e in m.expr.get("fuel_epigraphs", [])]
    for m in models:
        m.cvx = holder.cvx  # each cycle's record reads the joint objective
    return Joint(models, [float(w) for w in weights], holder)


@dataclass
class _JointTry:
    """One shared threshold of the search: each cycle's schedule and what the joint solve gave."""

    threshold_w: float | None
    ons: list[np.ndarray]
    stage: str
    status: str = ""
    cost: float | None = None
    message: str = ""
    error: HevstudyError | None = None
    solve_s: float = 0.0
    same_as: _JointTry | None = None
    runs: int = 0  # solver calls for this threshold (solve.SolveMemory)
    result: tuple[Joint, list[Postprocessed], list[dict[str, Any]]] | None = None
    cycle_status: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class CyclesResult:
    """The solved joint program at the best shared threshold: each cycle's Solution (the design,
    that cycle's costs and trajectories), the search's record keys, the joint status."""

    per_cycle: list[Solution]
    search: dict[str, Any]
    status: str
    message: str
    problem_sensitivities: dict[str, float]


def _key(ons: list[np.ndarray]) -> bytes:
    return b"|".join(np.packbits(on).tobytes() + str(on.size).encode() for on in ons)


def solve_cycles(
    problems: Sequence[P.Problem],
    weights: Sequence[float],
    names: Sequence[str],
    *,
    solver: SolverName = "clarabel",
    thresholds_w: Iterable[float] | None = None,
    performance_engine: Literal["on", "rule"] = "on",
    verbose: bool = False,
    loss_penalty_eur_per_kwh: float = 1e-3,
    solver_options: dict[str, Any] | None = None,
    accept_inaccurate: bool = False,
    refine: bool = True,
    threshold_rel_tol: float = THRESHOLD_REL_TOL,
    max_threshold_solves: int = MAX_THRESHOLD_SOLVES,
) -> CyclesResult:
    """Size one design over several cycles (``weights`` [-], sum 1) with one shared engine-on
    threshold searched as ``convex.solve.solve_convex`` does for one cycle (scan, then
    golden-section refinement around the cheapest). Raises ``InfeasibleDesign`` naming the
    cycle when no threshold gives a design that drives every cycle."""
    for p in problems:
        p.check()
    if solver == "osqp":
        raise ConfigError(
            "solver 'osqp' solves one cycle's QP sub-case; several cycles need an SOCP solver",
            path="solver.backend",
            hint="use backend: clarabel or ecos",
        )
    weights = [float(w) for w in weights]
    forced: list[np.ndarray | None] = []
    for p in problems:
        perf = p.demand.performance
        forced.append(perf if perf is not None and performance_engine == "on" else None)
    baselines = [np.asarray(p.demand.baseline_power_w, float) for p in problems]
    cc_weight = problems[0].economy.component_cost_weight
    tries: list[_JointTry] = []
    seen: dict[bytes, _JointTry] = {}
    best: list[_JointTry] = []
    memory = SolveMemory()  # as solve.solve_convex: this search's only

    def run(thr: float | None, ons: list[np.ndarray], stage: str) -> _JointTry:
        key = _key(ons)
        if key in seen:
            first = seen[key]
            t = _JointTry(thr, ons, stage, first.status, first.cost, first.message, same_as=first)
            tries.append(t)
            return t
        t = _JointTry(thr, ons, stage)
        seen[key] = t
        tries.append(t)
        runs0 = memory.runs
        try:
            for p, on, nm in zip(problems, ons, names):
                try:
                    check_problem(p, on)
                except InfeasibleDesign as exc:
                    raise InfeasibleDesign(f"cycle {nm!r}: {exc.message}", hint=exc.hint) from None
            t0 = time.perf_counter()
            joint = build_joint(
                problems, weights, ons, loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh
            )

            def single() -> Model:
                nonlocal joint
                joint = build_joint(
                    problems,
                    weights,
                    ons,
                    loss_penalty_eur_per_kwh=loss_penalty_eur_per_kwh,
                    fuel_cones="single",
                )
                return joint.holder

            _, status = solve_or_single_fuel_cone(
                joint.holder, single, solver, verbose, solver_options, memory
            )
        except InfeasibleDesign as exc:
            t.status, t.message, t.error = "infeasible", exc.message, exc
            return t
        except SolverFailure as exc:
            t.status, t.message, t.error = "failed", exc.message, exc
            return t
        if status in ("infeasible", "infeasible_inaccurate"):
            t.status, t.solve_s = "infeasible", time.perf_counter() - t0
            return t
        if status not in ("optimal", "optimal_inaccurate"):
            t.status, t.message = "failed", f"{solver} returned status {status!r}"
            return t

        def read() -> tuple[list[Postprocessed], list[dict[str, Any]]]:
            res = [postprocess(m) for m in joint.models]
            return res, [forward_simulation(m, r) for m, r in zip(joint.models, res)]

        ress, fws = read()
        if not all(f["ok"] for f in fws) and solver in TIGHT_TOLERANCES:
            # as for one cycle (solve.solve_convex): one tighter solve, kept when usable
            status = solve_tighter(joint.holder, solver, verbose, solver_options, memory)
            ress, fws = read()
        t.solve_s = time.perf_counter() - t0
        t.runs = memory.runs - runs0
        eco = problems[0].economy  # the objective's operational part (EUR under cost)
        op = sum(
            w
            * eco.objective_operational(
                r.costs.operational, r.fuel_l_per_100km, r.electricity_kwh_per_100km
            )
            for w, r in zip(weights, ress)
        )
        t.cost = op + cc_weight * ress[0].costs.component
        t.status = status
        t.cycle_status = [status if f["ok"] else "inexact" for f in fws]
        bad = [(nm, f) for nm, f in zip(names, fws) if not f["ok"]]
        if bad:
            t.status = "inexact"
            t.message = "; ".join(f"cycle {nm!r}: {forward_message(f)}" for nm, f in bad)
        elif status == "optimal_inaccurate":
            t.message = "solver status optimal_inaccurate"
        keep_if_best(best, t, (joint, ress, fws), accept_inaccurate)
        return t

    eng = problems[0].engine if problems[0].engine is not None else problems[0].combustion
    stop = "fixed"
    top = np.inf
    if eng is None or eng.on is not None:
        ons = []
        for p in problems:
            e = p.engine if p.engine is not None else p.combustion
            ons.append(
                np.zeros(p.demand.n, bool) if e is None or e.on is None else np.asarray(e.on, bool)
            )
        run(None, ons, "fixed")
    else:
        values = switching_values(baselines, forced)
        top = float(values[-1])

        def solve_threshold(thr: float, stage: str) -> _JointTry:
            ons = [engine_on_by_threshold(b, thr, force_on=f) for b, f in zip(baselines, forced)]
            return run(thr, ons, stage)

        settings = SearchSettings(
            accept_inaccurate, refine, threshold_rel_tol, max_threshold_solves
        )
        stop = threshold_search(solve_threshold, tries, best, values, thresholds_w, settings)
    if not best:
        raise _infeasible(problems, names, tries)
    res = _result(
        problems, weights, names, best[0], tries, solver, accept_inaccurate, stop, threshold_rel_tol
    )
    if best[0].threshold_w is not None:  # above every switching power: the engine never runs
        res.search["threshold_never_on"] = bool(best[0].threshold_w >= top)
    return res


def _infeasible(
    problems: Sequence[P.Problem], names: Sequence[str], tries: list[_JointTry]
) -> HevstudyError:
    """Why no shared threshold works: a pre-check's message (it names the cycle), else each
    cycle of the first infeasible schedule diagnosed alone (``solve._diagnose``); a design
    infeasible only together (every cycle feasible alone) says so."""
    solved = [t for t in tries if t.same_as is None]
    for t in solved:
        if t.status == "infeasible" and t.error is None:
            for p, on, nm in zip(problems, t.ons, names):
                diag = _diagnose(p, on)
                if diag is not None:
                    return InfeasibleDesign(
                        f"cycle {nm!r} ({_thr(t)}): {diag['message']}", hint=diag["hint"]
                    )
            return InfeasibleDesign(
                f"at {_thr(t)} every cycle is feasible alone, but no one design drives all of "
                "them: the size bounds leave no size that suits every cycle",
                hint="widen the size bounds (scale.min/max), or solve each cycle alone",
            )
    errs = [t for t in solved if t.error is not None]
    if errs:
        e = errs[0].error
        assert e is not None
        return e
    last = solved[-1]
    return SolverFailure(last.message or "no threshold solved", hint="try another solver")


def _thr(t: _JointTry) -> str:
    if t.threshold_w is None:
        return "the given schedule"
    return "never on" if not np.isfinite(t.threshold_w) else f"{t.threshold_w / 1e3:.4g} kW"


def _result(
    problems: Sequence[P.Problem],
    weights: list[float],
    names: Sequence[str],
    best: _JointTry,
    tries: list[_JointTry],
    solver: str,
    accept_inaccurate: bool,
    stop: str,
    rel_tol: float,
) -> CyclesResult:
    assert best.result is not None
    joint, ress, fws = best.result
    per_cycle = []
    sens: dict[str, float] = {}
    for p, m, r, f, on, st in zip(problems, joint.models, ress, fws, best.ons, best.cycle_status):
        one = _Try(best.threshold_w, on, best.stage, status=st, result=(m, r, f))
        if st == "inexact":
            one.message = forward_message(f)
        sol = _solution(p, one, [one], solver, accept_inaccurate, "fixed", rel_tol=rel_tol)
        # each cycle's program holds its own Parameters and bound copies: the joint
        # derivative is the sum (convex.sensitivity.problem_sensitivities)
        for k, v in sol.extra.get("problem_sensitivities", {}).items():
            sens[k] = sens.get(k, 0.0) + v
        per_cycle.append(sol)
    solved = [t for t in tries if t.same_as is None]

    def on_fraction(t: _JointTry) -> float:  # weighted over the cycles [-]
        return sum(
            w * float(p.demand.dt_s @ on) / float(np.sum(p.demand.dt_s))
            for w, p, on in zip(weights, problems, t.ons)
        )

    rows = threshold_curve(tries, on_fraction)
    thr = best.threshold_w
    search: dict[str, Any] = {
        "threshold_kw": None if thr is None else thr / 1e3,
        "threshold_shared_by_cycles": True,
        "solve_times_s": [t.solve_s for t in solved],
        "solver_objective": float(np.asarray(joint.holder.cvx.value)) if joint.holder.cvx else None,
    }
    if thr is not None:
        search.update(
            threshold_curve=rows,
            threshold_search=[
                [t.threshold_w / 1e3, t.cost] for t in tries if t.threshold_w is not None
            ],
            threshold_solves=len(solved),
            threshold_search_stop=stop,
            threshold_rel_tol=rel_tol,
        )
    msg = "" if best.status == "optimal" else (best.message or f"solver status {best.status}")
    if thr is not None:
        note = (
            f"best of {len(solved)} engine-on threshold{'s' if len(solved) != 1 else ''} "
            f"shared by {len(problems)} cycles ({_thr(best)}; search stopped: {stop}); "
            f"{best.status} for that schedule"
        )
        msg = note if not msg else f"{msg}; {note}"
    return CyclesResult(per_cycle, search, best.status, msg, sens)


def _merge_sizing(per: list[dict[str, dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    """One ``buffer_sizing`` over the cycles: the highest peaks, the widest SOC range used, every
    limit that binds on some cycle."""
    out: dict[str, dict[str, Any]] = {}
    for bs in per:
        for nm, rec in bs.items():
            if nm not in out:
                out[nm] = {**rec, "sized_by": list(rec.get("sized_by", []))}
                continue
            o = out[nm]
            for k in ("peak_discharge_current_a", "peak_charge_current_a"):
                o[k] = max(o[k], rec[k])
            o["soc_used"] = [
                min(o["soc_used"][0], rec["soc_used"][0]),
                max(o["soc_used"][1], rec["soc_used"][1]),
            ]
            o["sized_by"] += [s for s in rec.get("sized_by", []) if s not in o["sized_by"]]
    return out


def prepare_cycles(study: Study, cases: list[tuple[CycleCase, Cycle]], file: str | None) -> object:
    """``convex.from_study.prepare`` on each cycle (``validate``), the field paths the cycle's."""
    if study.topology == "power_split":  # its own program (convex/power_split.py)
        return [call_on_case(case, prepare, case.study, cycle, file) for case, cycle in cases]
    if study.solver.backend == "osqp":
        raise ConfigError(
            "solver 'osqp' solves one cycle's QP sub-case; several cycles need an SOCP solver",
            path="solver.backend",
            hint="use backend: clarabel or ecos",
        )
    prepared = [call_on_case(case, prepare, case.study, cycle, file) for case, cycle in cases]
    _affine_sizing(prepared)
    return prepared


def _affine_sizing(problems: list[Any]) -> None:
    """ConfigError when a size model is not affine: relinearisation (convex.relinearise) is
    built for one cycle."""
    for prob in problems:
        for name, comp in prob.sized_components():
            if not comp.sizing.affine:
                raise ConfigError(
                    "a mass or cost exponent other than 1 is solved by relinearisation, which "
                    "takes one cycle, not cycles:",
                    path=f"components.{name}",
                    hint="set mass_scale_exponent and cost_scale_exponent to 1, or give one cycle",
                )


def solve_convex_cycles_study(
    study: Study, cases: list[tuple[CycleCase, Cycle]], file: str | None = None
) -> Solution:
    """The convex record of a study with ``cycles:``: one design, a record per cycle under
    ``cycles``, the weighted totals (docs/results.md)."""
    if study.topology == "power_split":  # its own program (convex/power_split.py)
        from hevstudy.convex.power_split import solve_power_split_cycles

        return solve_power_split_cycles(study, cases, file)
    built = [call_on_case(case, study_problem, case.study, cycle) for case, cycle in cases]
    problems = [b[0] for b in built]
    _affine_sizing(problems)
    names_map = built[0][1]
    thresholds = study.solver.engine_on_thresholds_kw
    res = solve_cycles(
        problems,
        [c.weight for c, _ in cases],
        [c.name for c, _ in cases],
        solver=study.solver.backend,
        thresholds_w=None if thresholds is None else [t * 1e3 for t in thresholds],
        solver_options=dict(study.solver.options.get(study.solver.backend, {}) or {}),
        accept_inaccurate=study.solver.accept_inaccurate,
    )
    sols = []
    sizing = []
    for (case, cycle), prob, sol in zip(cases, problems, res.per_cycle):
        sol = study_record(sol, prob, names_map, cycle, merge_exact=merge_is_exact(case.study))
        sol = with_replay_warning(sol)
        extra = dict(sol.extra)
        extra.pop("problem_sensitivities", None)
        if sol.trajectories:
            extra["buffer_sizing"] = buffer_sizing(prob, sol)
            sizing.append(extra["buffer_sizing"])
            if prob.topology == "parallel":
                extra.update(electric_range(prob, sol, names_map))
        sols.append(replace(sol, extra=extra))
    warnings = sorted({w for s in sols for w in s.extra.get("warnings", [])})
    top: dict[str, Any] = dict(res.search)
    top.update(
        sensitivities_eur_per_100km=study_sensitivities(
            study, problems[0], names_map, res.problem_sensitivities
        ),
        buffer_sizing=_merge_sizing(sizing),
        warnings=warnings,
        energy_balance_rel_error=max(
            (float(s.extra.get("energy_balance_rel_error", 0.0)) for s in sols), default=0.0
        ),
    )
    out = weighted_solution(
        [c.name for c, _ in cases],
        [c.weight for c, _ in cases],
        sols,
        method="convex",
        extra=top,
    )
    return replace(
        out,
        status=res.status,
        message=res.message,
        solve_time_s=float(sum(res.search["solve_times_s"])),
    )
