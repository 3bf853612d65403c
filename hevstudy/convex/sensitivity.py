"""Shadow prices of a solved convex program: the derivative of the optimal cost per 100 km with
respect to each price and each size bound, from the solution and its duals (envelope theorem).

At an optimum of a convex program whose data depend on a parameter, the derivative of the
optimal value is the partial derivative of the Lagrangian at the optimum (primal and dual held
fixed). Two kinds of data are read here:

- prices, which enter only the objective, through the ``cp.Parameter`` values of
  ``build.price_values`` (each affine in the objective): the derivative with respect to a
  Parameter is the optimal value of its multiplicand (the fuel energy for the fuel price, the
  size for a price per unit of size), found by changing the Parameter and reading the
  objective at the same solution; a problem field (a fuel price, an interest rate, a
  component's cost per scale) moves the Parameters as ``build.price_values`` says;
- size bounds ``lower <= s <= upper`` (``build.scale_var``): the bound constraint's dual, times
  the variable's units; zero where the solution is not at the bound.

Keys are the ``Problem``'s (``economy.fuel_price_eur_per_l``, ``motor.cost_eur_per_scale``,
``battery.scale.lower``); ``convex.from_study`` turns them into the study's field paths. The
derivatives hold at the solved engine schedule: a price change large enough to move the best
threshold, or a bound that starts or stops binding, is a kink they do not see (docs/convex.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import cvxpy as cp
import numpy as np

from hevstudy.convex.build import J_PER_KWH, SCALE_VARIABLE_UNITS, Model, price_values
from hevstudy.powertrain.objective import energy_price_factor
from hevstudy.powertrain.problem import Buffer, Economy, Problem, replace_sized
from hevstudy.schemas.components import Charger
from hevstudy.schemas.study import Study

#: economy fields whose derivative is reported (each moves ``build.price_values``)
ECONOMY_FIELDS = (
    "fuel_price_eur_per_l",
    "electricity_price_eur_per_kwh",
    "interest_rate",
    "yearly_distance_m",
)
#: sizing fields of each costed component whose derivative is reported
SIZING_FIELDS = ("cost_eur_fixed", "cost_eur_per_scale", "lifetime_years")
#: a size within this share of its bound range (or of the bound, for a fixed range) counts as
#: at the bound [-]; an interior-point solution at a bound lies within ~1e-8 of it
AT_BOUND = 1e-5


def _components(p: Problem) -> dict[str, Any]:
    comps: dict[str, Any] = {
        "motor": p.motor,
        "engine": p.engine,
        "charger": p.charger,
        "combustion": p.combustion,
    }
    comps.update({b.name: b for b in p.buffers})
    return {k: v for k, v in comps.items() if v is not None}


def _with_component(p: Problem, name: str, **change: Any) -> Problem:
    if name in ("motor", "engine", "charger", "combustion"):
        return dataclasses.replace(p, **{name: replace_sized(getattr(p, name), **change)})
    bufs = tuple(replace_sized(b, **change) if b.name == name else b for b in p.buffers)
    return dataclasses.replace(p, buffers=bufs)


def _d_prices(p: Problem, move: Callable[[float], Problem], x0: float) -> dict[str, float]:
    """d price_values / d x at x0 by a central difference (exact for the fields that enter
    affinely, which all but the yearly distance do; relative step 1e-6 there)."""
    h = 1e-6 * max(abs(x0), 1.0)
    hi, lo = price_values(move(x0 + h)), price_values(move(x0 - h))
    return {k: (hi[k] - lo[k]) / (2.0 * h) for k in hi}


def _terms(expr: cp.Expression) -> list[cp.Expression]:
    """The summands of ``expr`` (nested sums flattened; anything else is one term)."""
    if isinstance(expr, cp.atoms.affine.add_expr.AddExpression):
        return [t for a in expr.args for t in _terms(a)]
    return [expr]


def _multiplicands(objective: cp.Expression, models: Sequence[Model]) -> list[dict[str, float]]:
    """Per model, d objective / d Parameter at the solution [EUR/100 km per Parameter unit]:
    the objective is affine in each Parameter, so one forward difference is exact. Only the
    summands that hold the Parameter are evaluated (the loss-penalty sums over the cycle hold
    none: on 18,000 steps 0.003 s instead of 0.07 s, measured)."""
    in_constraints = {id(q) for m in models for c in m.constraints for q in c.parameters()}
    terms = [(t, {id(q) for q in t.parameters()}) for t in _terms(objective)]
    out = []
    for m in models:
        d: dict[str, float] = {}
        for name, prm in m.params.items():
            if id(prm) in in_constraints:
                continue  # not an objective price: its derivative needs the constraint duals
            holding = [t for t, ids in terms if id(prm) in ids]
            if not holding:
                continue
            base = sum(float(np.asarray(t.value)) for t in holding)
            v0 = float(np.asarray(prm.value))
            h = max(abs(v0), 1.0)
            prm.value = v0 + h
            try:
                d[name] = (sum(float(np.asarray(t.value)) for t in holding) - base) / h
            finally:
                prm.value = v0
        out.append(d)
    return out


def tighten_fuel_epigraphs(m: Model) -> None:
    """Set each fuel epigraph ``Q >= c2 P^2 / s`` of ``m`` (``build.fuel_quadratic_kwh``) to
    its bound at the solved point, so that the fuel expression is the exact fuel. With a
    positive fuel price the solver leaves Q there to its tolerance; with a zero price Q has no
    cost and may lie anywhere above: the fuel price's sensitivity then read 3.81 for 3.67
    L/100 km (configs/phev_parallel.yaml on WLTC 1 at 8 kW, measured)."""
    for Q, P, c2, s in m.expr.get("fuel_epigraphs", []):
        s_val = s.value if isinstance(s, cp.Expression) else s
        if Q.value is None or P.value is None or s_val is None:
            continue
        Q.value = c2 * np.asarray(P.value) ** 2 / float(np.asarray(s_val))


def _chain(mult: dict[str, float], dprice: dict[str, float]) -> float:
    return float(sum(mult.get(k, 0.0) * v for k, v in dprice.items()))


def bound_duals(m: Model) -> dict[str, float]:
    """``{name}.scale.lower`` / ``.upper`` -> d objective / d bound of each free size
    [EUR/100 km per unit of scale]; 0 where the solved size is off the bound."""
    out: dict[str, float] = {}
    p = m.problem
    for name, comp in _components(p).items():
        v = m.vars.get(f"{name}-scale")
        if v is None or v.value is None:
            continue
        units = SCALE_VARIABLE_UNITS if name in {b.name for b in p.buffers} else 1.0
        lo, hi = comp.scale.lower, comp.scale.upper
        s = float(v.value) / units
        tol = AT_BOUND * max(hi - lo, abs(hi), 1e-12)
        d_lo = d_hi = 0.0
        for c in m.constraints:
            if not isinstance(c, cp.constraints.Inequality) or c.dual_value is None:
                continue
            lam = float(np.asarray(c.dual_value).sum())
            if c.args[1] is v and c.args[0].is_constant():  # v >= lower * units
                d_lo += lam * units if abs(s - lo) <= tol else 0.0
            elif c.args[0] is v and c.args[1].is_constant():  # v <= upper * units
                d_hi -= lam * units if abs(s - hi) <= tol else 0.0
        out[f"{name}.scale.lower"] = d_lo
        out[f"{name}.scale.upper"] = d_hi
    return out


def problem_sensitivities(objective: cp.Expression, models: Sequence[Model]) -> dict[str, float]:
    """d (optimal objective) / d each price and size-bound field of the ``Problem``
    [EUR/100 km per unit of the field], summed over ``models`` (one per cycle of a joint
    program whose ``objective`` holds all of them; one model for a single cycle).

    Keys: ``economy.<field>`` (``ECONOMY_FIELDS``), ``<component>.<field>``
    (``SIZING_FIELDS``, per unit of the Problem's field: EUR, EUR per unit of scale, years),
    ``<component>.scale.lower`` / ``.upper``. The objective is the program's: operational +
    component_cost_weight x component cost (+ the loss penalty's share, ~1e-5 of it).
    """
    for m in models:
        tighten_fuel_epigraphs(m)
    mults = _multiplicands(objective, models)
    out: dict[str, float] = {}

    def add(key: str, value: float) -> None:
        out[key] = out.get(key, 0.0) + value

    for m, mult in zip(models, mults):
        p = m.problem
        eco = p.economy
        for f in ECONOMY_FIELDS:

            def move(x: float, f: str = f, p: Problem = p, eco: Economy = eco) -> Problem:
                return dataclasses.replace(p, economy=dataclasses.replace(eco, **{f: x}))

            add(f"economy.{f}", _chain(mult, _d_prices(p, move, float(getattr(eco, f)))))
        for name, comp in _components(p).items():
            for f in SIZING_FIELDS:

                def move_c(x: float, f: str = f, name: str = name, p: Problem = p) -> Problem:
                    return _with_component(p, name, **{f: x})

                add(f"{name}.{f}", _chain(mult, _d_prices(p, move_c, float(getattr(comp, f)))))
        for key, value in bound_duals(m).items():
            add(key, value)
    return out


def study_sensitivities(
    study: Study, prob: Problem, names: dict[str, str], ps: dict[str, float]
) -> dict[str, float]:
    """The ``Problem``-keyed sensitivities ``ps`` (``problem_sensitivities``) by the study's field
    paths [EUR/100 km per unit of the field]: ``prices.*`` (the yearly distance per km), and per
    component (``names``: model name -> study name) ``cost_fixed_eur``, its price per unit of
    size (``cost_eur_per_kw`` times the nominal power, ``cost_eur_per_kwh`` times the nominal
    energy, ``cost_eur_per_cell`` times the cells: how ``powertrain.model`` prices a scale),
    ``lifetime_years`` (where the component gives one, else summed into
    ``prices.lifetime_years``) and ``scale.min`` / ``scale.max`` of a free size."""
    # the Economy's energy prices are the objective's (powertrain/objective.py): the study's
    # price fields enter them times this factor (1 for cost, 0 for fuel and co2)
    f_price = energy_price_factor(study)
    out: dict[str, float] = {
        "prices.fuel_eur_per_l": f_price * ps.get("economy.fuel_price_eur_per_l", 0.0),
        "prices.electricity_eur_per_kwh": f_price
        * ps.get("economy.electricity_price_eur_per_kwh", 0.0),
        "prices.interest_rate": ps.get("economy.interest_rate", 0.0),
        "prices.yearly_distance_km": ps.get("economy.yearly_distance_m", 0.0) * 1e3,
    }
    default_life: float | None = None
    for mname, comp in _components(prob).items():
        sname = names.get(mname, mname)
        sc = study.components.get(sname)
        if sc is None:
            continue
        at = f"components.{sname}"
        out[f"{at}.cost_fixed_eur"] = ps.get(f"{mname}.cost_eur_fixed", 0.0)
        per_scale = ps.get(f"{mname}.cost_eur_per_scale", 0.0)
        if isinstance(comp, Buffer):
            if getattr(sc, "cost_eur_per_cell", None) is not None:
                out[f"{at}.cost_eur_per_cell"] = per_scale * comp.n_cells
            else:
                nominal_kwh = comp.n_cells * comp.cell_energy_nominal_j / J_PER_KWH
                out[f"{at}.cost_eur_per_kwh"] = per_scale * nominal_kwh
        else:  # a price per kW of the nominal power (a charger's power_kw, else max_power_kw)
            kw = sc.power_kw if isinstance(sc, Charger) else getattr(sc, "max_power_kw", 0.0)
            out[f"{at}.cost_eur_per_kw"] = per_scale * float(kw)
        life = ps.get(f"{mname}.lifetime_years", 0.0)
        if getattr(sc, "lifetime_years", None) is None:
            default_life = (default_life or 0.0) + life
        else:
            out[f"{at}.lifetime_years"] = life
        if not comp.scale.fixed:
            out[f"{at}.scale.min"] = ps.get(f"{mname}.scale.lower", 0.0)
            out[f"{at}.scale.max"] = ps.get(f"{mname}.scale.upper", 0.0)
    if default_life is not None:
        out["prices.lifetime_years"] = default_life
    return out
