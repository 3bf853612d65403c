"""Regression tests for findings of a code review of the adapters, planner and reports."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.planner.jobs import expand
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import hold_gear_through_neutral, study_problem
from hevstudy.powertrain.select import RPM
from hevstudy.report.tables import cost_versus
from hevstudy.schemas.load import load_study, load_study_data

ROOT = Path(__file__).resolve().parent.parent
PHEV = ROOT / "configs" / "phev_parallel.yaml"
DATA = Path(__file__).parent / "data" / "studies"


def small_phev(tmp_path: Path, **extra) -> Path:
    """The PHEV car on NEDC without charging or performance run, one engine threshold."""
    data = yaml.safe_load(PHEV.read_text())
    data.update({"cycle": {"name": "nedc"}, "charging": {"mode": "none"}, "performance": {}})
    data["solver"]["engine_on_thresholds_kw"] = [10]
    data.update(extra)
    p = tmp_path / "phev_small.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_fixed_component_mass_counted_once():
    # 1400 kg body + 50 kg battery + 20 kg motor fixed + the per-scale masses at scale 1:
    # engine 1.5 x 65, motor 1.0 x 35, battery 20 cells x 1.07 kg x 1.15 (configs/phev_parallel.yaml)
    study = load_study(
        PHEV, ["components.battery.mass_fixed_kg=50", "components.motor.mass_fixed_kg=20"]
    )
    prob, _ = study_problem(study, mission_cycle(study, PHEV.parent))
    expected = 1400 + 50 + 20 + 1.5 * 65 + 1.0 * 35 + 20 * 1.07 * 1.15
    from hevstudy.convex.build import mass_expression

    scales = {"motor": 1.0, "combustion": 1.0, "battery": 1.0, "charger": 1.0}

    class M:  # the mass expression needs only the problem
        problem = prob

    assert mass_expression(M, scales) == pytest.approx(expected)
    # the threshold rule's baseline vehicle has the same mass
    d = prob.demand
    assert np.allclose(d.baseline_power_w, d.wheel_power_w(expected))


def test_neutral_in_a_gear_column_holds_the_gear():
    assert hold_gear_through_neutral(np.array([0, 0, 2, 3, 0, 0, 4, 0])).tolist() == [
        2,
        2,
        2,
        3,
        3,
        3,
        4,
        4,
    ]


def test_clutch_slip_limits_power_below_idle():
    study = load_study(PHEV)
    prob, _ = study_problem(study, mission_cycle(study, PHEV.parent))
    eng, mot = prob.combustion, prob.motor
    slow = (mot.speed_rad_s > 0) & (mot.speed_rad_s < 811.7 * RPM)  # below idle, moving
    assert slow.any()
    # 150 N m at the gearbox input speed, not at idle (configs/phev_parallel.yaml limits)
    assert np.allclose(eng.power_max_w[slow], 150.0 * mot.speed_rad_s[slow])
    assert np.all(eng.power_max_w[mot.speed_rad_s == 0] == 0)


def test_renamed_scenario_shows_under_its_new_name(cli, tmp_path):
    data = yaml.safe_load((DATA / "series_min.yaml").read_text())
    data["solver"] = {"engine_on_thresholds_kw": [10]}
    data["sweep"] = {"scenarios": {"cheap": {"prices.fuel_eur_per_l": 1.0}}}
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(data))
    assert cli("run", study, "--out", tmp_path / "o", "-q", "-j", "1")[0] == 0
    data["sweep"] = {"scenarios": {"low-fuel-price": {"prices.fuel_eur_per_l": 1.0}}}
    study.write_text(yaml.safe_dump(data))
    assert cli("run", study, "--out", tmp_path / "o", "-q", "-j", "1")[0] == 0
    rec = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"][0]
    assert rec["name"] == "low-fuel-price" and rec["scenario"] == "low-fuel-price"


def test_close_values_are_not_merged_in_report_columns():
    def rec(i, rate, scale, total):
        return {
            "id": str(i),
            "name": str(i),
            "method": "convex",
            "status": "optimal",
            "params": {"prices.interest_rate": rate, "components.battery.scale": scale},
            "costs_eur_per_100km": {"component": 1.0, "operational": total - 1.0, "total": total},
        }

    recs = [
        rec(0, 0.051, 1.0, 5.0),
        rec(1, 0.051, 2.0, 4.0),
        rec(2, 0.054, 1.0, 3.0),
        rec(3, 0.054, 2.0, 6.0),
    ]
    t = cost_versus(recs, "components.battery.scale")
    assert t.columns[1:] == ["interest_rate=0.051", "interest_rate=0.054"]
    assert t.rows == [[1.0, 5.0, 3.0], [2.0, 4.0, 6.0]]
    assert t.marks == [(0, 2), (1, 1)]  # each column's minimum


def test_a_job_with_bad_input_does_not_stop_the_study(cli, tmp_path):
    # downshift 2000 rpm x 2.1 > upshift 2500 rpm x 1.4: the second job's gear band is empty
    data = yaml.safe_load(small_phev(tmp_path).read_text())
    data["sweep"] = {"grid": {"components.gearbox.downshift_speed_rpm": [1200, 2000]}}
    study = tmp_path / "bad.yaml"
    study.write_text(yaml.safe_dump(data))
    code, _out, err = cli("run", study, "--out", tmp_path / "o", "-q", "-j", "1")
    assert code == 2 and "Traceback" not in err
    assert "downshift_speed_rpm=2000" in err and "downshift" in err
    recs = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]
    assert [r["status"] for r in recs] == ["optimal"]  # the good job is kept


def test_extends_resolves_the_parent_cycle_file_and_csv_edits_change_ids(tmp_path):
    (tmp_path / "base").mkdir()
    (tmp_path / "child").mkdir()
    base = yaml.safe_load((DATA / "series_min.yaml").read_text())
    csv = tmp_path / "base" / "trip.csv"
    csv.write_text("time_s,speed_kmh\n0,0\n1,10\n2,20\n3,10\n4,0\n")
    base["cycle"] = {"file": "trip.csv"}
    (tmp_path / "base" / "base.yaml").write_text(yaml.safe_dump(base))
    child = tmp_path / "child" / "child.yaml"
    child.write_text(yaml.safe_dump({"extends": "../base/base.yaml", "name": "child"}))
    data = load_study_data(child)
    assert Path(data["cycle"]["file"]) == csv.resolve()
    a = expand(data, base_dir=child.parent)[0].id
    csv.write_text("time_s,speed_kmh\n0,0\n1,12\n2,20\n3,10\n4,0\n")
    assert expand(data, base_dir=child.parent)[0].id != a
