"""Shadow prices (``sensitivities_eur_per_100km``) against central finite differences of re-solves.

The case: configs/series_phev.yaml (free motor, EGU and battery) on JN1015 at 3 s steps (221
intervals), no parking, the battery's end SOC free (``soc_initial`` unset: the day's charging is
gone, so the engine must balance the battery), one engine-on threshold (3 kW: the schedule is
the same for every re-solve, as the envelope theorem needs), and the motor's lower size bound
raised to 0.8 so that it binds (the free optimum is 0.53, measured). Each solve takes about
0.5 s once the solver is loaded.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hevstudy.planner.execute import solve_job
from hevstudy.planner.jobs import expand
from hevstudy.schemas.load import load_study_data

SERIES = Path(__file__).resolve().parent.parent / "configs" / "series_phev.yaml"
CASE = [
    "solver.engine_on_thresholds_kw=[3]",
    "cycle.name=JN1015",
    "cycle.dt_s=3",
    "cycle.repeat=1",
    "cycle.parking=[]",
    "components.battery.soc_initial=null",
    "components.motor.scale={min: 0.8, max: 4.0}",
]


def _solve(*overrides: str):
    data = load_study_data(SERIES, [*CASE, *overrides])
    (job,) = expand(data, file=str(SERIES), base_dir=SERIES.parent)
    sol = solve_job(job)
    assert sol.status == "optimal", sol.message
    return sol


def _total(sol) -> float:
    return float(sol.costs_eur_per_100km["total"])


@pytest.fixture(scope="module")
def base():
    return _solve()


def test_every_price_field_and_free_bound_is_keyed_by_its_path(base):
    sens = base.extra["sensitivities_eur_per_100km"]
    for key in (
        "prices.fuel_eur_per_l",
        "prices.electricity_eur_per_kwh",
        "prices.interest_rate",
        "prices.yearly_distance_km",
        "components.battery.cost_eur_per_kwh",
        "components.motor.cost_eur_per_kw",
        "components.egu.cost_eur_per_kw",
        "components.charger.cost_eur_per_kw",
        "components.motor.scale.min",
        "components.battery.scale.max",
    ):
        assert key in sens, key
    assert "problem_sensitivities" not in base.extra  # renamed to the study's paths
    # the fuel price's multiplicand is the fuel per 100 km itself [L/100 km]
    assert sens["prices.fuel_eur_per_l"] == pytest.approx(base.fuel_l_per_100km, rel=1e-6)
    # no grid energy without parking: the electricity price does not matter
    assert sens["prices.electricity_eur_per_kwh"] == 0.0
    # the motor's per-kW price moves its cost by scale x 35 kW x the per-100-km factor
    # (1 + 0.05 x 13 / 2) / (12 years x 15,000 km) x 100 km (eq. 31), at the bound scale 0.8
    f = (1 + 0.05 * 13 / 2) / (12 * 15_000) * 100
    assert sens["components.motor.cost_eur_per_kw"] == pytest.approx(0.8 * 35 * f, rel=1e-6)
    # the battery is inside its bounds, the motor at its lower one (a binding bound costs)
    assert sens["components.battery.scale.min"] == 0.0
    assert sens["components.battery.scale.max"] == 0.0
    assert sens["components.motor.scale.min"] > 0.0


@pytest.mark.parametrize(
    ("key", "value", "step"),
    [
        ("components.battery.cost_eur_per_kwh", 500.0, 50.0),  # a price
        ("prices.interest_rate", 0.05, 0.01),  # a finance field
        ("components.motor.scale.min", 0.8, 0.02),  # a binding size bound
    ],
)
def test_sensitivity_agrees_with_central_finite_difference(base, key, value, step):
    def at(v: float) -> float:
        if key == "components.motor.scale.min":
            return _total(_solve(f"components.motor.scale={{min: {v}, max: 4.0}}"))
        return _total(_solve(f"{key}={v}"))

    fd = (at(value + step) - at(value - step)) / (2 * step)
    dual = base.extra["sensitivities_eur_per_100km"][key]
    assert dual == pytest.approx(fd, rel=0.03), (dual, fd)


def test_report_shows_a_sensitivity_table(base):
    from hevstudy.report.tables import render, report_tables

    rec = base.record(job_id="x", name="jn1015", params={})
    (table,) = [t for t in report_tables([rec]) if t.key == "sensitivities"]
    rows = {row[0]: row for row in table.rows}
    assert rows["prices.fuel_eur_per_l"][1] == "EUR/L"
    assert rows["prices.fuel_eur_per_l"][2] == pytest.approx(base.fuel_l_per_100km, rel=1e-9)
    assert rows["components.motor.scale.min"][1] == "scale [-]"
    # a field at 0 (no grid energy: the electricity price) is left out
    assert "prices.electricity_eur_per_kwh" not in rows
    assert "components.battery.cost_eur_per_kwh" in render([table], "md")


def test_the_fuel_price_sensitivity_is_the_fuel_also_when_fuel_is_free():
    """With a zero fuel price the fuel cones' epigraph (``build.fuel_quadratic_kwh``) has no
    cost and lies anywhere above its bound; the sensitivity reads the fuel expression with
    each epigraph at its bound (``sensitivity.tighten_fuel_epigraphs``). Before: 3.81 for
    3.67 L/100 km on configs/phev_parallel.yaml on WLTC 1 at 8 kW (measured)."""
    from hevstudy.convex.from_study import solve_convex_study
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study

    root = Path(__file__).resolve().parent.parent
    for price in ("1.6", "0"):
        study = load_study(
            root / "configs" / "phev_parallel.yaml",
            [
                "cycle.name=wltc_class1",
                "cycle.repeat=1",
                "cycle.parking=[]",
                f"prices.fuel_eur_per_l={price}",
                "solver.engine_on_thresholds_kw=[8]",
            ],
        )
        sol = solve_convex_study(study, mission_cycle(study, root / "configs"))
        assert sol.status == "optimal"
        got = sol.extra["sensitivities_eur_per_100km"]["prices.fuel_eur_per_l"]
        assert got == pytest.approx(sol.fuel_l_per_100km, rel=1e-9), price
