"""The study's ``objective`` (issue 25 item 2): cost, fuel, co2 or a weighted sum, minimised by
every method through the one ``Economy``, while the records keep reporting the real costs.

The plug-in car is tests/data/studies/series_plugin_min.yaml; ``FIXED`` fixes its battery at
13.8 kWh (scale 1) and makes grid electricity dear (1 EUR/kWh), so the cost objective burns
fuel (the EGU's electricity costs about 0.5 EUR/kWh at 1.6 EUR/L) while fuel and CO2 objectives
drive on the plug's (measured below: about 3 L/100 km against 0). Hand factors: diesel
0.832 kg/L, 42.8 MJ/kg, 94 g CO2/MJ well-to-wheel (3347 g/L), 250 g/kWh grid
(docs/study-format.md).
"""

from __future__ import annotations

import json

import pytest

from tests.conftest import DATA

SERIES = DATA / "studies" / "series_min.yaml"
PLUGIN = DATA / "studies" / "series_plugin_min.yaml"
FIXED = ["--set", "components.battery.scale=1", "--set", "prices.electricity_eur_per_kwh=1.0"]
RHO_KG_PER_L = 0.832
WTW_G_PER_L = 0.832 * 42.8 * 94.0  # 3347.3 g/L
GRID_G_PER_KWH = 250.0


def _run(cli, tmp_path, study, *sets: str) -> dict:
    out = tmp_path / f"o{len(list(tmp_path.iterdir()))}"
    code, _o, err = cli("run", study, "--out", out, "-q", *sets)
    assert code == 0, err
    return json.loads((out / "results.json").read_text())["jobs"][0]


def _co2_kg_per_100km(rec: dict) -> float:
    """Well-to-wheel CO2 by hand from the record's fuel and plug energy [kg/100 km]."""
    el = rec["electricity_kwh_per_100km"] or 0.0
    return (rec["fuel_l_per_100km"] * WTW_G_PER_L + el * GRID_G_PER_KWH) / 1e3


def _real_operational(rec: dict, electricity_eur_per_kwh: float) -> float:
    """The record's operational cost by hand at the real prices, 1.6 EUR/L [EUR/100 km]."""
    return rec["fuel_l_per_100km"] * 1.6 + rec["electricity_kwh_per_100km"] * (
        electricity_eur_per_kwh
    )


@pytest.mark.parametrize(
    ("value", "says"),
    [
        ('"fule"', "objective: Input should be 'cost', 'fuel' or 'co2'"),
        ("{cost_per_eur: 0}", "objective: expected at least one weight above 0"),
        ("{co2_per_kg: -1}", "objective.co2_per_kg: expected a value in [0, 1e+06] 1/kg"),
        ("{fuel_kg: 1}", "objective.fuel_kg: unknown field"),
    ],
)
def test_validate_names_the_field_of_a_bad_objective(cli, tmp_path, value, says):
    study = tmp_path / "s.yaml"
    study.write_text(f"extends: {SERIES}\nobjective: {value}\n")
    code, out, err = cli("validate", study)
    assert code == 2
    assert says in out + err


def test_validate_refuses_fuel_alone_for_a_battery_electric_car(cli, tmp_path):
    study = tmp_path / "s.yaml"
    bev = DATA / "studies" / "bev_min.yaml"
    for value in ("fuel", "{fuel_per_kg: 1}", "co2\nemissions: {basis: ttw}"):
        study.write_text(f"extends: {bev}\nobjective: {value}\n")
        code, _out, err = cli("validate", study)
        assert code == 2
        assert "alone) on a battery-electric car minimises nothing" in err
        assert "objective:" in err
    # well-to-wheel CO2 counts the grid's: that one is minimised
    study.write_text(f"extends: {bev}\nobjective: co2\n")
    code, out, err = cli("validate", study)
    assert code == 0, out + err


def test_validate_takes_each_objective(cli, tmp_path):
    for value in ("cost", "fuel", "co2", "{cost_per_eur: 1, fuel_per_kg: 2, co2_per_kg: 0.5}"):
        study = tmp_path / "s.yaml"
        study.write_text(f"extends: {SERIES}\nobjective: {value}\n")
        code, out, err = cli("validate", study)
        assert code == 0, out + err


def test_cost_and_a_cost_only_weighted_sum_give_the_default_record(cli, tmp_path):
    # the convex sizing of the plug-in car: the same floats with or without the field
    plain = _run(cli, tmp_path, PLUGIN)
    for value in ("cost", "{cost_per_eur: 1}"):
        rec = _run(cli, tmp_path, PLUGIN, "--set", f"objective={value}")
        for key in ("costs_eur_per_100km", "fuel_l_per_100km", "electricity_kwh_per_100km"):
            assert rec[key] == plain[key], key
        assert rec["sizes"] == plain["sizes"]
    assert plain["objective"] == "cost"
    assert plain["objective_unit"] == "EUR/100km"
    # component_cost_weight 1: the objective is the total cost
    assert plain["objective_value"] == plain["costs_eur_per_100km"]["total"]


@pytest.mark.slow  # six solves, about 25 s of CPU time
@pytest.mark.parametrize("method", ["convex", "dp"])
def test_fuel_and_co2_objectives_on_a_fixed_design(cli, tmp_path, method):
    m = ["--set", f"method={method}"]
    cost = _run(cli, tmp_path, PLUGIN, *FIXED, *m)
    fuel = _run(cli, tmp_path, PLUGIN, *FIXED, *m, "--set", "objective=fuel")
    co2 = _run(cli, tmp_path, PLUGIN, *FIXED, *m, "--set", "objective=co2")
    # measured: the cost objective burns about 3.0 L/100 km (convex 3.02, DP 3.05), the fuel
    # objective none; CO2 102 g/km against 32 (convex) and 35 (DP, its SOC grid)
    assert cost["fuel_l_per_100km"] > 2.5
    assert fuel["fuel_l_per_100km"] <= cost["fuel_l_per_100km"] - 2.5
    assert co2["co2_wtw_g_per_km"] <= cost["co2_wtw_g_per_km"] / 2
    # the records keep the real prices: the operational cost is fuel and plug at 1.6 EUR/L and
    # 1 EUR/kWh whatever was minimised
    for rec in (cost, fuel, co2):
        assert rec["costs_eur_per_100km"]["operational"] == pytest.approx(
            _real_operational(rec, 1.0), rel=1e-9
        )
    # objective_value: the minimised quantity by hand from the record's own figures
    assert fuel["objective"] == "fuel" and fuel["objective_unit"] == "kg/100km"
    assert fuel["objective_value"] == pytest.approx(fuel["fuel_l_per_100km"] * RHO_KG_PER_L)
    assert co2["objective"] == "co2" and co2["objective_unit"] == "kg/100km"
    assert co2["objective_value"] == pytest.approx(_co2_kg_per_100km(co2), rel=1e-9)
    assert co2["objective_value"] == pytest.approx(co2["co2_wtw_g_per_km"] / 10, rel=1e-9)


@pytest.mark.slow  # three convex sizings, about 15 s of CPU time
def test_a_large_co2_weight_approaches_the_co2_objective(cli, tmp_path):
    # the convex sizing of the plug-in car (battery free, 0.1 to 2 x 13.8 kWh)
    cost = _run(cli, tmp_path, PLUGIN)
    co2 = _run(cli, tmp_path, PLUGIN, "--set", "objective=co2")
    w = _run(cli, tmp_path, PLUGIN, "--set", "objective={cost_per_eur: 1, co2_per_kg: 1000}")
    # measured: cost 39.6 g/km, co2 31.94 g/km; at 1000 per kg of CO2 a cent of cost weighs
    # as much as 0.01 g of CO2 per 100 km, so the weighted optimum sits within 1e-4 of it
    assert co2["co2_wtw_g_per_km"] < cost["co2_wtw_g_per_km"] - 5
    assert w["co2_wtw_g_per_km"] == pytest.approx(co2["co2_wtw_g_per_km"], rel=1e-4)
    assert w["objective"] == {"cost_per_eur": 1.0, "fuel_per_kg": 0.0, "co2_per_kg": 1000.0}
    assert w["objective_unit"] == "1/100km"
    by_hand = w["costs_eur_per_100km"]["total"] + 1000 * _co2_kg_per_100km(w)
    assert w["objective_value"] == pytest.approx(by_hand, rel=1e-9)


def test_ecms_takes_every_objective(cli, tmp_path):
    # ECMS's Hamiltonian is in fuel energy: every objective prices fuel, so a car without a
    # plug gets the same schedule; the record says what was asked and its value
    m = ["--set", "method=ecms"]
    cost = _run(cli, tmp_path, SERIES, *m)
    for value in ("co2", "{fuel_per_kg: 1, co2_per_kg: 2}"):
        rec = _run(cli, tmp_path, SERIES, *m, "--set", f"objective={value}")
        assert rec["fuel_l_per_100km"] == cost["fuel_l_per_100km"]
        assert rec["costs_eur_per_100km"] == cost["costs_eur_per_100km"]
    kg = rec["fuel_l_per_100km"] * RHO_KG_PER_L
    assert rec["objective_value"] == pytest.approx(kg + 2 * _co2_kg_per_100km(rec), rel=1e-9)


def test_the_start_penalty_is_priced_as_grams_of_fuel_in_the_objective(cli, tmp_path):
    # 1 g per start at a CO2 price of 100 EUR/t (well-to-wheel): a gram of fuel costs
    # (1.6 + 100e-6 x 3347.3) EUR/L over 832 g/L = 2.3254e-3 EUR, the CO2 price included
    # (the series DP priced it at the pump price alone, 1.923e-3)
    sets = ["--set", "method=dp", "--set", "components.egu.start_penalty_g=1"]
    sets += ["--set", "prices.co2_eur_per_t=100"]
    rec = _run(cli, tmp_path, SERIES, *sets)
    per_g = (1.6 + 100e-6 * WTW_G_PER_L) / (RHO_KG_PER_L * 1e3)
    assert rec["start_penalty_eur"] == pytest.approx(per_g, rel=1e-12)
    # under the fuel objective (EUR-equivalent: a litre at its price) the same gram
    fuel = _run(cli, tmp_path, SERIES, *sets, "--set", "objective=fuel")
    assert fuel["start_penalty_eur"] == pytest.approx(per_g, rel=1e-12)


def test_price_rows_of_the_shadow_prices_follow_the_objective(cli, tmp_path):
    # the shadow prices are derivatives of the objective the program minimised with respect to
    # the study's fields: under co2 the study's fuel and electricity prices are in no price of
    # the objective (0); under cost they are the litres and kWh used per 100 km (d cost /
    # d price, the envelope theorem: docs/convex.md, "Shadow prices")
    cost = _run(cli, tmp_path, PLUGIN, *FIXED, "--set", "method=convex")
    co2 = _run(cli, tmp_path, PLUGIN, *FIXED, "--set", "method=convex", "--set", "objective=co2")
    s_cost, s_co2 = cost["sensitivities_eur_per_100km"], co2["sensitivities_eur_per_100km"]
    assert s_cost["prices.fuel_eur_per_l"] == pytest.approx(cost["fuel_l_per_100km"], rel=1e-4)
    assert s_cost["prices.electricity_eur_per_kwh"] == pytest.approx(
        cost["electricity_kwh_per_100km"], rel=1e-4, abs=1e-9
    )
    assert s_co2["prices.fuel_eur_per_l"] == 0.0
    assert s_co2["prices.electricity_eur_per_kwh"] == 0.0
