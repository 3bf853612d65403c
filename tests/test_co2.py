"""CO2 in every record: tank-to-wheel from the fuel's carbon, well-to-wheel with the grid's.

Every expected figure is a hand calculation from the record's own fuel and plug electricity
and the factors documented in docs/study-format.md (3.17 kg CO2/kg fuel, 94 g/MJ, 250 g/kWh).
"""

from __future__ import annotations

import json

import pytest

from hevstudy.powertrain.co2 import co2_g_per_km
from hevstudy.schemas.load import load_study
from tests.conftest import DATA

SERIES = DATA / "studies" / "series_min.yaml"
CYCLES = DATA / "studies" / "series_cycles_min.yaml"


def _hand(fuel_l_per_100km, elec_kwh_per_100km, *, density=0.832, lhv=42.8, grid=250.0):
    fuel_g_per_km = fuel_l_per_100km / 100 * density * 1000
    ttw = fuel_g_per_km * 3.17
    wtw = fuel_g_per_km / 1000 * lhv * 94.0 + elec_kwh_per_100km / 100 * grid
    return ttw, wtw


def test_the_formula_by_hand():
    study = load_study(SERIES)
    # 5 L/100 km of diesel (0.832 kg/L): 41.6 g/km of fuel, 131.9 g/km CO2 at 3.17 kg/kg;
    # 20 kWh/100 km at 250 g/kWh: 50 g/km more well-to-wheel
    ttw, wtw = co2_g_per_km(study, 5.0, 20.0)
    assert ttw == pytest.approx(41.6 * 3.17)
    assert wtw == pytest.approx(41.6 * 42.8 / 1000 * 94.0 + 50.0)
    # no plug electricity (None): well-to-wheel is the fuel's alone
    assert co2_g_per_km(study, 5.0, None)[1] == pytest.approx(41.6 * 42.8 / 1000 * 94.0)


def _record(out):
    return json.loads((out / "results.json").read_text())["jobs"][0]


def test_a_convex_dp_record_and_its_dp_check_carry_their_own(series_min_convex_dp_solved):
    # ``hevstudy run SERIES -q --set method=convex+dp``: the session's run (tests/conftest.py)
    rec = _record(series_min_convex_dp_solved)
    for part in (rec, rec["dp_check"]):
        ttw, wtw = _hand(part["fuel_l_per_100km"], part["electricity_kwh_per_100km"] or 0.0)
        assert part["co2_ttw_g_per_km"] == pytest.approx(ttw, rel=1e-12)
        assert part["co2_wtw_g_per_km"] == pytest.approx(wtw, rel=1e-12)
    # the DP check's fuel differs from the convex's, and so does its CO2
    assert rec["dp_check"]["co2_ttw_g_per_km"] != rec["co2_ttw_g_per_km"]


PLUG_IN = [
    # series_min.yaml made a plug-in: one hour at a 7 kW charger before the route, the
    # battery starting at 0.3 (the convex then drives the cycle on grid energy)
    "--set", "charging.mode=before_route", "--set", "charging.duration_s=3600",
    "--set", "components.charger={type: charger, power_kw: 7, efficiency: 0.9}",
    "--set", "components.battery.soc_initial=0.3",
]  # fmt: skip


def test_the_grid_intensity_and_the_fuel_factor_are_the_studys(cli, tmp_path):
    sets = ["--set", "charging.grid_co2_g_per_kwh=400", "--set", "emissions.fuel_co2_kg_per_kg=3"]
    code, _o, err = cli("run", SERIES, "--out", tmp_path / "a", "-q", *PLUG_IN, *sets)
    assert code == 0, err
    rec = _record(tmp_path / "a")
    assert rec["electricity_kwh_per_100km"] > 1.0  # the plug is used
    fuel_g_per_km = rec["fuel_l_per_100km"] / 100 * 0.832 * 1000
    grid_g_per_km = rec["electricity_kwh_per_100km"] / 100 * 400.0
    assert rec["co2_ttw_g_per_km"] == pytest.approx(fuel_g_per_km * 3.0, rel=1e-12, abs=1e-12)
    assert rec["co2_wtw_g_per_km"] == pytest.approx(
        fuel_g_per_km / 1000 * 42.8 * 94.0 + grid_g_per_km, rel=1e-12
    )


def test_every_cycle_of_a_cycles_study(cli, tmp_path):
    code, _o, err = cli("run", CYCLES, "--out", tmp_path / "c", "-q")
    assert code == 0, err
    rec = _record(tmp_path / "c")
    assert len(rec["cycles"]) == 2
    for case in rec["cycles"]:
        ttw, wtw = _hand(case["fuel_l_per_100km"], case["electricity_kwh_per_100km"] or 0.0)
        assert case["co2_ttw_g_per_km"] == pytest.approx(ttw, rel=1e-12)
        assert case["co2_wtw_g_per_km"] == pytest.approx(wtw, rel=1e-12)
    ttw, _ = _hand(rec["fuel_l_per_100km"], 0.0)
    assert rec["co2_ttw_g_per_km"] == pytest.approx(ttw, rel=1e-12)


def test_well_to_wheel_below_burning_alone_is_refused(cli, tmp_path):
    # 10 g/MJ x 42.8 MJ/kg = 0.43 kg/kg well-to-wheel, below the 3.17 kg/kg of burning it
    code, _o, err = cli("validate", SERIES, "--set", "emissions.fuel_wtw_co2_g_per_mj=10")
    assert code == 2, err
    assert "emissions.fuel_wtw_co2_g_per_mj" in err and "fuel_co2_kg_per_kg" in err
    assert str(SERIES.name) in err
    assert "Traceback" not in err


# -------------------------------------------------------------------------------------------
# a CO2 price (weighting, every method) and a CO2 cap (epsilon-constraint, convex)
# -------------------------------------------------------------------------------------------

PLUGIN = DATA / "studies" / "series_plugin_min.yaml"


SWEEP = DATA / "studies" / "series_plugin_co2_sweep.yaml"


@pytest.fixture(scope="module")
def front(tmp_path_factory):
    """The plug-in study swept over CO2 prices 0, 300, 1000 EUR/t and caps 37.5, 37 g/km, by
    convex at one engine-on threshold (series_plugin_co2_sweep.yaml): the results folder and
    its records."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("front") / "o"
    assert guarded(app, ["run", str(SWEEP), "--out", str(out), "-q"]) == 0
    return out, json.loads((out / "results.json").read_text())["jobs"]


@pytest.fixture(scope="module")
def priced(front):
    """The plug-in study at CO2 prices 0 and 1000 EUR/t, and capped at 37.5 g/km: the front's
    own jobs (one solve each at its one threshold, where the free optimum is 37.9 g/km)."""
    _out, jobs = front
    by = {r["name"]: r for r in jobs}
    return {
        "free": by["co2_eur_per_t=0"],
        "price": by["co2_eur_per_t=1000"],
        "cap": by["co2_cap_g_per_km=37.5"],
    }


def test_a_co2_price_is_paid_with_the_energy_bought(priced):
    rec = priced["price"]
    # well-to-wheel basis: 0.832 kg/L x 42.8 MJ/kg x 94 g/MJ = 3347 g/L at 1e-3 EUR/g on fuel,
    # 250 g/kWh at 1e-3 EUR/g on the plug
    fuel_eur_per_l = 1.6 + 1e-3 * 0.832 * 42.8 * 94.0
    plug_eur_per_kwh = 0.15 + 1e-3 * 250.0
    assert rec["fuel_cost_eur_per_100km"] == pytest.approx(
        rec["fuel_l_per_100km"] * fuel_eur_per_l, rel=1e-9, abs=1e-12
    )
    assert rec["electricity_cost_eur_per_100km"] == pytest.approx(
        rec["electricity_kwh_per_100km"] * plug_eur_per_kwh, rel=1e-9
    )
    assert rec["co2_cost_eur_per_100km"] == pytest.approx(
        1e-3 * rec["co2_wtw_g_per_km"] * 100.0, rel=1e-12
    )
    assert priced["free"]["co2_cost_eur_per_100km"] == 0.0


def test_a_co2_price_trades_cost_for_co2(priced):
    free, price = priced["free"], priced["price"]
    # a weight on CO2 cannot raise the optimum's CO2 (each is optimal for its own weights);
    # here it buys a larger battery (measured: 3.06 -> 3.89 kWh, 37.9 -> 35.8 g/km)
    assert price["co2_wtw_g_per_km"] < free["co2_wtw_g_per_km"] - 1.0
    assert price["sizes"]["battery"]["energy_kwh"] > free["sizes"]["battery"]["energy_kwh"]
    # and its cost without the CO2 price is above the free optimum's
    own = price["costs_eur_per_100km"]["total"] - price["co2_cost_eur_per_100km"]
    assert own > free["costs_eur_per_100km"]["total"]


def test_a_co2_cap_holds_and_costs(priced):
    free, cap = priced["free"], priced["cap"]
    assert free["co2_wtw_g_per_km"] > 37.5  # the cap binds (measured 37.9 g/km free)
    assert cap["co2_wtw_g_per_km"] == pytest.approx(37.5, rel=1e-6)
    assert cap["costs_eur_per_100km"]["total"] > free["costs_eur_per_100km"]["total"]


def test_a_cap_no_design_meets_says_so(cli, tmp_path):
    # the grid alone gives about 37 g/km (14.8 kWh/100 km at 250 g/kWh): 20 is out of reach
    code, _o, err = cli(
        "run",
        PLUGIN,
        "--out",
        tmp_path / "o",
        "-q",
        "--set",
        "emissions.co2_cap_g_per_km=20",
        "--set",
        "solver.engine_on_thresholds_kw=[30]",  # one schedule: one diagnosis
    )
    assert code == 1, err
    rec = _record(tmp_path / "o")
    assert rec["status"] == "infeasible"
    assert "emissions.co2_cap_g_per_km" in rec["message"] and "over the cap" in rec["message"]


def test_the_dp_refuses_a_cap(cli):
    code, _o, err = cli(
        "validate",
        SERIES,
        "--set",
        "method=dp",
        "--set",
        "emissions.co2_cap_g_per_km=50",
    )
    assert code == 2, err
    assert "emissions.co2_cap_g_per_km" in err and "method dp" in err


def test_the_dp_pays_the_co2_price_too(cli, tmp_path):
    # one Economy for every method: the DP's fuel costs 1.6 + 0.1 x 3.347 EUR/L at 100 EUR/t
    code, _o, err = cli(
        "run",
        SERIES,
        "--out",
        tmp_path / "d",
        "-q",
        "--set",
        "method=dp",
        "--set",
        "prices.co2_eur_per_t=100",
        "--set",
        "solver.soc_points=101",
    )
    assert code == 0, err
    rec = _record(tmp_path / "d")
    assert rec["fuel_cost_eur_per_100km"] == pytest.approx(
        rec["fuel_l_per_100km"] * (1.6 + 1e-4 * 0.832 * 42.8 * 94.0), rel=1e-9
    )
    assert rec["co2_cost_eur_per_100km"] == pytest.approx(1e-4 * rec["co2_wtw_g_per_km"] * 100)


# -------------------------------------------------------------------------------------------
# the cost-vs-CO2 front of a sweep: table, figure, and the two methods of tracing it agree
# -------------------------------------------------------------------------------------------


def _own(rec):
    return rec["costs_eur_per_100km"]["total"] - rec["co2_cost_eur_per_100km"]


def test_the_price_and_the_cap_trace_one_front(front):
    _out, jobs = front
    priced = [r for r in jobs if "prices.co2_eur_per_t" in r["params"]]
    capped = [r for r in jobs if "emissions.co2_cap_g_per_km" in r["params"]]
    assert len(priced) == 3 and len(capped) == 2
    for r in capped:  # each cap binds
        assert r["co2_wtw_g_per_km"] == pytest.approx(r["params"]["emissions.co2_cap_g_per_km"])
    # weighting optimality: the job at price p minimises own cost + p x CO2 over every design,
    # the capped designs included (1e-6 EUR/100 km: the solver's tolerance on a 3 EUR cost)
    for p in priced:
        w = p["params"]["prices.co2_eur_per_t"] * 1e-6 * 100  # EUR/100 km per g/km
        best = _own(p) + w * p["co2_wtw_g_per_km"]
        for r in capped + priced:
            assert _own(r) + w * r["co2_wtw_g_per_km"] >= best - 1e-6, (p["name"], r["name"])
    # and along the front, less CO2 costs more
    pts = sorted((r["co2_wtw_g_per_km"], _own(r)) for r in priced + capped)
    assert all(b[1] <= a[1] + 1e-6 for a, b in zip(pts, pts[1:]))


def test_the_report_prints_each_front_from_the_records(front, cli):
    out, jobs = front
    code, text, err = cli("report", out, "--format", "json")
    assert code == 0, err
    tables = {t["key"]: t for t in json.loads(text)}
    by_name = {r["name"]: r for r in jobs}
    for key in ("co2_front_co2_eur_per_t", "co2_front_co2_cap_g_per_km"):
        t = tables[key]
        assert "CO2 wtw [g/km]" in t["columns"]
        co2 = t["columns"].index("CO2 wtw [g/km]")
        cost = t["columns"].index("cost without CO2 price [EUR/100km]")
        for row in t["rows"]:
            rec = by_name[row[1]]
            assert row[co2] == pytest.approx(rec["co2_wtw_g_per_km"])
            assert row[cost] == pytest.approx(_own(rec))
            assert row[-1] is False  # every point of a front is non-dominated
        assert [row[co2] for row in t["rows"]] == sorted(row[co2] for row in t["rows"])


def test_the_front_figure_is_drawn(front, cli):
    out, _jobs = front
    code, _text, err = cli("plot", out, "--format", "png")
    assert code == 0, err
    for key in ("co2_eur_per_t", "co2_cap_g_per_km"):
        assert (out / "plots" / f"co2_front_{key}.png").stat().st_size > 5000
