"""What every method minimises (the study's ``objective``), as prices: what a litre of fuel, a
kWh at the plug and the component cost weigh in the objective; and the records' objective.

Every objective is linear in the fuel burned, the plug energy and the component cost, so one
set of three prices in the ``Economy`` states it for every method (convex, DP, ECMS): ``cost``
the prices (the CO2 price included) and ``prices.component_cost_weight``; ``fuel`` the fuel's
density (kg per litre) and nothing else; ``co2`` the CO2 per litre and per plug kWh on
``emissions.basis`` [kg]; a weighted sum the weighted sum of these; each but ``cost`` then
scaled to EUR-equivalent (``objective_prices``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

from hevstudy.powertrain.co2 import co2_factors, co2_price_adders
from hevstudy.results.solution import Solution
from hevstudy.schemas.economy import ObjectiveWeights
from hevstudy.schemas.study import Study


class ObjectivePrices(NamedTuple):
    """What the objective charges per litre of fuel, per kWh at the plug and per EUR of
    component cost [objective unit/L, objective unit/kWh, objective unit/EUR]."""

    fuel_per_l: float
    electricity_per_kwh: float
    component_weight: float


def cost_prices(study: Study) -> ObjectivePrices:
    """The ``cost`` objective's: the prices with the CO2 price on ``emissions.basis`` added
    (a carbon tax, paid with the energy bought) [EUR/L, EUR/kWh, -]."""
    pr = study.prices
    co2_fuel_eur_per_l, co2_grid_eur_per_kwh = co2_price_adders(study)
    return ObjectivePrices(
        pr.fuel_eur_per_l + co2_fuel_eur_per_l,
        pr.electricity_eur_per_kwh + co2_grid_eur_per_kwh,
        pr.component_cost_weight,
    )


def co2_kg_per_unit(study: Study) -> tuple[float, float]:
    """CO2 on ``emissions.basis`` per litre of fuel and per kWh at the plug [kg/L, kg/kWh]
    (tank-to-wheel: the plug's is 0)."""
    f = co2_factors(study)
    if study.emissions.basis == "ttw":
        return f.ttw_g_per_l / 1e3, 0.0
    return f.wtw_g_per_l / 1e3, f.grid_g_per_kwh / 1e3


def _weights(study: Study) -> tuple[float, float, float]:
    """(cost [1/EUR], fuel [1/kg], CO2 [1/kg]) weights of the study's objective."""
    o = study.objective
    if isinstance(o, ObjectiveWeights):
        return o.cost_per_eur, o.fuel_per_kg, o.co2_per_kg
    return {"cost": (1.0, 0.0, 0.0), "fuel": (0.0, 1.0, 0.0), "co2": (0.0, 0.0, 1.0)}[o]


def _fuel_weight(study: Study) -> float:
    """What a litre of fuel weighs in the (unscaled) objective [objective unit/L]."""
    wc, wf, wco2 = _weights(study)
    co2_l, _ = co2_kg_per_unit(study)
    return (
        wc * cost_prices(study).fuel_per_l + wf * study.prices.fuel_density_kg_per_l + wco2 * co2_l
    )


def _scale(study: Study) -> float:
    """The one positive constant of ``objective_prices``: EUR-equivalent per objective unit."""
    fuel, price = _fuel_weight(study), cost_prices(study).fuel_per_l
    return price / fuel if fuel > 0 and price > 0 else 1.0


def energy_price_factor(study: Study) -> float:
    """How the study's fuel and electricity prices enter ``objective_prices``: d (objective's
    price) / d (study's price) at the objective's scale [-]; 1 for ``cost``, 0 for ``fuel`` and
    ``co2`` (no price in them), k x the cost weight for a weighted sum."""
    if study.objective == "cost":
        return 1.0
    return _scale(study) * _weights(study)[0]


def objective_prices(study: Study) -> ObjectivePrices:
    """The prices every method minimises with (module docstring), in EUR-equivalent: the
    objective times the one positive constant that makes a litre of fuel cost its price (CO2
    price included). The optimum is the objective's; what is in EUR stays comparable (the
    DPs' infeasibility penalty and cost-to-go cap ``penalty_eur``, the convex solver's
    tolerances), so a ``co2`` objective of a car without a plug gives the ``cost`` one's
    schedule."""
    cost = cost_prices(study)
    if study.objective == "cost":
        return cost  # the very floats of before the field existed
    wc, _wf, wco2 = _weights(study)
    _co2_l, co2_kwh = co2_kg_per_unit(study)
    fuel = _fuel_weight(study)
    k = _scale(study)
    return ObjectivePrices(
        k * fuel,
        k * (wc * cost.electricity_per_kwh + wco2 * co2_kwh),
        k * wc * cost.component_weight,
    )


def objective_label(study: Study) -> str | dict[str, float]:
    """The record's ``objective``: the name, or the weights by field."""
    o = study.objective
    return o.model_dump() if isinstance(o, ObjectiveWeights) else o


def objective_unit(study: Study) -> str:
    """The unit of the record's ``objective_value``."""
    o = study.objective
    if isinstance(o, ObjectiveWeights):
        return "1/100km"  # weights x (EUR, kg, kg): a number per 100 km
    return {"cost": "EUR/100km", "fuel": "kg/100km", "co2": "kg/100km"}[o]


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def objective_value(
    study: Study,
    fuel_l_per_100km: float,
    electricity_kwh_per_100km: float | None,
    costs_eur_per_100km: dict[str, float] | None,
) -> float | None:
    """The objective per 100 km of a record's figures: cost = operational + component cost
    weight x component [EUR/100 km], fuel [kg/100 km], CO2 on ``emissions.basis``
    [kg/100 km], weighted as the study says; None when a needed figure is missing."""
    wc, wf, wco2 = _weights(study)
    value = 0.0
    if wc > 0:
        c = costs_eur_per_100km or {}
        op: Any = c.get("operational")
        comp: Any = c.get("component", 0.0)
        if not (_finite(op) and _finite(comp)):
            return None
        value += wc * (float(op) + study.prices.component_cost_weight * float(comp))
    if wf > 0:
        value += wf * fuel_l_per_100km * study.prices.fuel_density_kg_per_l
    if wco2 > 0:
        co2_l, co2_kwh = co2_kg_per_unit(study)
        value += wco2 * (fuel_l_per_100km * co2_l + (electricity_kwh_per_100km or 0.0) * co2_kwh)
    return value


def with_objective(sol: Solution, study: Study) -> Solution:
    """``sol`` with ``objective`` (name or weights), ``objective_value`` and
    ``objective_unit`` in its record (``objective_value`` None when the record has no
    fuel figure: a failed job)."""
    extra = dict(sol.extra)
    fuel: Any = sol.fuel_l_per_100km
    value = None
    if _finite(fuel):
        value = objective_value(
            study, float(fuel), sol.electricity_kwh_per_100km, sol.costs_eur_per_100km
        )
    extra["objective"] = objective_label(study)
    extra["objective_value"] = value
    extra["objective_unit"] = objective_unit(study)
    return dataclasses.replace(sol, extra=extra)
