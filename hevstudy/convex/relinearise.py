"""Relinearisation of the size models (the convex paper, "Modeling" and "Extensions").

The convex program takes mass and cost affine in each component's scale s (eq. 1-2). A study
may give a more accurate model, ``a s^k`` for the size-dependent mass or cost
(``mass_scale_exponent``, ``cost_scale_exponent``; k < 1 for economies of scale). The paper's
answer: replace it by its tangent at a size, solve the convex problem, re-centre the tangent at
the optimum and solve again, until the sizes change by less than ``REL_TOL`` (0.1 %).

At a fixed point s* the tangent model and the true one agree in value and slope at s*, so s*
satisfies the true problem's first-order conditions. For k < 1 (a concave cost) the tangent
lies above the true cost everywhere: each solve minimises an upper bound that touches the true
cost at the previous sizes, so the true total cannot rise from one iteration to the next (a
majorise-minimise iteration), up to the engine threshold search, which is a heuristic. For
k > 1 the tangent lies below, and the plain iteration can jump between two designs (measured:
a battery cost exponent of 1.3 on configs/series_phev.yaml swung the battery between 1.37 and
1.64 for 20 solves): the next tangent point is then moved only part of the way, halving the
step whenever the true total rose, and the search gives up when the step falls below
``MIN_STEP``. There the two designs belong to two engine schedules of the threshold search
(a discrete choice), so no fixed point exists: the answer is then the design of the lowest
true total found, marked not converged. An affine model is its own tangent: one solve,
converged (tests/test_relinearise.py).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

from hevstudy.powertrain.problem import Problem
from hevstudy.results.solution import Solution

#: stop when no free scale moves by more than this share between two solves [-]
REL_TOL = 1e-3
#: most convex solves of one relinearisation
MAX_ITERATIONS = 20
#: the damped step below which the iteration is given up [-]
MIN_STEP = 1.0 / 16.0


def _scales(prob: Problem, sol: Solution) -> dict[str, float]:
    return {
        n: float(sol.sizes[n]["scale"])
        for n, _ in prob.sized_components()
        if n in sol.sizes and "scale" in sol.sizes[n]
    }


def _start(prob: Problem) -> dict[str, float]:
    """The first tangent point: the nominal size (scale 1) within each component's bounds."""
    return {n: min(max(1.0, c.scale.lower), c.scale.upper) for n, c in prob.sized_components()}


def true_totals(prob: Problem, sol: Solution) -> tuple[float, float]:
    """(component, total) cost per 100 km of a solution under the true size models, at its
    sizes [EUR/100 km]: the operational cost as solved, the component cost re-evaluated."""
    costs = sol.costs_eur_per_100km or {}
    comp = float(sum(prob.component_costs_eur_per_100km(_scales(prob, sol)).values()))
    return comp, float(costs.get("operational", 0.0)) + comp


def _minimised(prob: Problem, sol: Solution, comp: float, total: float) -> float:
    """What the iterations compare: the true total cost, or under another ``objective`` than
    cost its value (the objective's prices, ``Economy``) at the true component cost."""
    eco = prob.economy
    if eco.real_fuel_eur_per_l is None and eco.real_electricity_eur_per_kwh is None:
        return total
    op = float((sol.costs_eur_per_100km or {}).get("operational", 0.0))
    fuel, elec = sol.fuel_l_per_100km or 0.0, sol.electricity_kwh_per_100km or 0.0
    return eco.objective_operational(op, fuel, elec) + eco.component_cost_weight * comp


def tangent_problem(prob: Problem, at: dict[str, float]) -> Problem:
    """The convex program's problem: each size model replaced by its tangent at ``at``, except
    the cost's intercept, which keeps the component's own fixed cost. The intercept is a
    constant of the objective, so the optimum does not depend on it, and a convex cost (k > 1)
    would make it negative, which the program's nonnegative price parameters do not take; the
    solution's component costs are re-evaluated on the true model instead (``with_true_costs``).
    The mass keeps its whole tangent: its intercept moves the wheel demand."""
    tan = prob.with_tangent_sizing(at)
    own = dict(prob.sized_components())
    return tan.with_sizing_of(
        {n: {"cost_eur_fixed": own[n].cost_eur_fixed} for n, _ in tan.sized_components()}
    )


def with_true_costs(prob: Problem, sol: Solution) -> Solution:
    """``sol`` with its component costs and total on the true size models [EUR/100 km]."""
    costs = dict(sol.costs_eur_per_100km or {})
    per = prob.component_costs_eur_per_100km(_scales(prob, sol))
    costs["component"] = float(sum(per.values()))
    costs["total"] = float(costs.get("operational", 0.0)) + costs["component"]
    extra = dict(sol.extra)
    if "component_costs_eur_per_100km" in extra:
        extra["component_costs_eur_per_100km"] = per
    return replace(sol, costs_eur_per_100km=costs, extra=extra)


def solve_relinearised(
    prob: Problem,
    solve: Callable[[Problem], Solution],
    *,
    rel_tol: float = REL_TOL,
    max_iterations: int = MAX_ITERATIONS,
) -> Solution:
    """``solve(prob)`` when every size model is affine; otherwise the relinearisation loop
    (module docstring), its last solution with ``relinearisation`` in ``extra``."""
    if prob.affine_sizing:
        return solve(prob)
    at = _start(prob)
    rows: list[dict[str, Any]] = []
    converged = False
    sol = with_true_costs(prob, solve(tangent_problem(prob, at)))
    first: Solution | None = None
    best: tuple[float, Solution] | None = None
    step, last_total = 1.0, float("inf")
    for it in range(1, max_iterations + 1):
        if it > 1:
            sol = with_true_costs(prob, solve(tangent_problem(prob, at)))
        if not sol.ok:
            rows.append({"iteration": it, "tangent_at": at, "status": sol.status})
            break
        first = first or sol
        new = _scales(prob, sol)
        comp, total = true_totals(prob, sol)
        rank = _minimised(prob, sol, comp, total)
        change = max(
            (abs(new[n] - at[n]) / max(abs(at[n]), 1e-9) for n in new if n in at), default=0.0
        )
        rows.append(
            {
                "iteration": it,
                "tangent_at": at,
                "scales": new,
                "status": sol.status,
                "total_eur_per_100km": total,
                "component_eur_per_100km": comp,
                "max_scale_change": change,
                "step": step,
            }
        )
        if best is None or rank < best[0]:
            best = (rank, sol)
        if change <= rel_tol:
            converged = True
            break
        if rank > last_total * (1 + 1e-9):
            step *= 0.5
            if step < MIN_STEP:
                break
        last_total = min(last_total, rank)
        at = {n: at[n] + step * (new[n] - at[n]) if n in new else at[n] for n in at}
    if not converged and best is not None:
        sol = best[1]
    record: dict[str, Any] = {
        "iterations": rows,
        "converged": converged,
        "rel_tol": rel_tol,
    }
    if first is not None and sol.ok:
        s_first, s_last = _scales(prob, first), _scales(prob, sol)
        t_first, t_last = true_totals(prob, first)[1], true_totals(prob, sol)[1]
        record["first_solve_vs_converged"] = {
            "true_total_relative": (t_first - t_last) / t_last if t_last else None,
            "scale_relative": {
                n: (s_first[n] - s_last[n]) / s_last[n]
                for n in s_last
                if s_last[n] and n in s_first
            },
        }
    msg = sol.message
    if not converged:
        note = (
            f"the relinearisation did not converge in {len(rows)} solves (the design of the "
            "lowest true total is given)"
        )
        msg = f"{msg}; {note}" if msg else note
    return replace(sol, extra=dict(sol.extra, relinearisation=record), message=msg)
