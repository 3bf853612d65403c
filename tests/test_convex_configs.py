"""The shipped convex study configs run end to end and reproduce the convex paper's trends.

configs/city_bus_buffers.yaml is case study 1 (Table II). The paper's figures: seven chargers
(10 s each) -> supercapacitor 0.8 kWh, available battery energy 2.4 kWh, 31.7 EUR/100 km,
16.4 L/100 km, 200 kW; one charger (10 min) -> 0.4 kWh, 15.6 kWh, 16.3 EUR/100 km, 0 L/100 km,
121 kW. With assumed maps and route, the trends are what must hold (issue: "with one long charge
the battery is several times larger, the bus runs on electricity alone, and the total cost per
100 km is about half; with seven short charges the supercapacitor is larger and takes most of
the charging energy").
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
BUS = ROOT / "configs" / "city_bus_buffers.yaml"
PHEV = ROOT / "configs" / "phev_parallel.yaml"
PHEV_SWEEP = ROOT / "configs" / "phev_parallel_sweep.yaml"


@pytest.fixture(scope="module")
def bus(tmp_path_factory):
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("bus")
    # one threshold per scenario instead of the shipped search keeps the test short (no
    # refinement with one threshold): 40 kW, near the best of the shipped search for
    # seven-short-charges (35.8 kW), "never on" (1000 kW) for one-long-charge
    data = yaml.safe_load(BUS.read_text())
    data["sweep"]["scenarios"]["seven-short-charges"]["solver.engine_on_thresholds_kw"] = [40]
    data["sweep"]["scenarios"]["one-long-charge"]["solver.engine_on_thresholds_kw"] = [1000]
    study = out / "bus.yaml"
    study.write_text(yaml.safe_dump(data))
    code = guarded(app, ["run", str(study), "--out", str(out / "o"), "-q", "-j", "1"])
    assert code == 0
    recs = json.loads((out / "o" / "results.json").read_text())["jobs"]
    return {r["name"]: r for r in recs}


def test_both_scenarios_solve(bus):
    assert set(bus) == {"seven-short-charges", "one-long-charge"}
    assert all(r["status"] == "optimal" for r in bus.values())


def test_relaxation_tight_and_reevaluation_exact(bus):
    for r in bus.values():
        assert r["max_relative_slack"] < 1e-4
        assert r["energy_balance_rel_error"] < 1e-6


def test_table_ii_trends(bus):
    short, long_ = bus["seven-short-charges"], bus["one-long-charge"]
    # one long charge: battery several times larger, electricity alone, cost about half
    assert (
        long_["sizes"]["battery"]["usable_energy_kwh"]
        > 3 * short["sizes"]["battery"]["usable_energy_kwh"]
    )
    assert long_["fuel_l_per_100km"] < 0.05
    assert short["fuel_l_per_100km"] > 5  # the paper: 16.4 L/100 km; the engine must run
    ratio = long_["costs_eur_per_100km"]["total"] / short["costs_eur_per_100km"]["total"]
    assert ratio < 0.7  # paper: 16.3 / 31.7 = 0.51
    # seven short charges: the larger supercapacitor, and it takes most of the charging energy
    assert (
        short["sizes"]["supercapacitor"]["energy_kwh"]
        > long_["sizes"]["supercapacitor"]["energy_kwh"]
    )
    sc, bat = short["charged_energy_kwh_supercapacitor"], short["charged_energy_kwh_battery"]
    assert sc > 0.5 * (sc + bat)
    # the charger is sized (below its 200 kW bound) only where the study lets it
    assert short["sizes"]["charger"]["power_kw"] == pytest.approx(200)
    assert long_["sizes"]["charger"]["power_kw"] < 200


def test_phev_sweep_small(cli, tmp_path):
    """A two-size slice of the PHEV study: cost against battery size and the design's AER."""
    data = yaml.safe_load(PHEV.read_text())
    data["sweep"] = {"grid": {"components.battery.scale": [1.0, 2.0]}}
    data["solver"]["engine_on_thresholds_kw"] = [10]  # one threshold: no refinement, a short test
    study = tmp_path / "phev.yaml"
    study.write_text(yaml.safe_dump(data))
    code, out, err = cli("run", study, "--out", tmp_path / "o", "-q", "-j", "1")
    assert code == 0, err
    recs = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]
    assert [r["status"] for r in recs] == ["optimal", "optimal"]
    # a larger battery: more electric range, less fuel, more component cost. The motor sized
    # for a 10-15 kW threshold cannot follow WLTC 3b alone, so the AER proper is not defined
    # (None, with the reason) and the paper's "equivalent" range is reported instead
    small, big = recs
    for r in recs:
        assert r["aer_km"] is None and "cannot follow" in r["aer_note"]
    assert big["equivalent_aer_km"] > small["equivalent_aer_km"] > 0
    assert big["fuel_l_per_100km"] < small["fuel_l_per_100km"]
    assert big["costs_eur_per_100km"]["component"] > small["costs_eur_per_100km"]["component"]
    for r in recs:
        assert r["max_relative_slack"] < 1e-4
    code, out, err = cli("report", tmp_path / "o", "--format", "md")
    assert code == 0 and "against equivalent_aer_km" in out


def test_phev_sweep_plan(cli):
    """The Figures 13-15 study expands to 3 price scenarios x 7 battery sizes + 3 alpha_p x 5 weights."""
    code, out, err = cli("plan", PHEV_SWEEP, "--json")
    assert code == 0, err
    jobs = json.loads(out)["jobs"]
    assert len(jobs) == 3 * 7 + 3 * 5
    assert {j["scenario"] for j in jobs[:21]} == {
        "present-prices",
        "batteries-30pc-cheaper",
        "fuel-30pc-dearer",
    }
