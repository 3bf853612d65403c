"""The Noao series racing HEV (Asus et al. 2013): config through the CLI, the paper's table
arithmetic, DP vs the rule-based controller, endurance, eq. (2) and the built lap."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hevstudy.cycles import load_cycle, repeat, resample
from hevstudy.dp.formulations import series_racing as sr
from hevstudy.schemas.vehicle import Inertias, Vehicle

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "series_racing_dp.yaml"

# The paper's Table 2 (regular cycle, 4 laps, SOC 0.54 -> 0.37), docs/references/
# series_racing.md section 4: RB 1.914 kg, DP 1.729 kg (-9.7 %); sum P_req 32.448 MWs;
# DP endurance (final SOC 0.42, "20 turns") 1.913 kg. Aggressive cycle (Table 3): -8.4 %.
PAPER_RB_KG, PAPER_DP_KG, PAPER_REQ_MJ = 1.914, 1.729, 32.448
PAPER_SAVING = 1 - PAPER_DP_KG / PAPER_RB_KG  # 0.0967


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("racing")
    assert guarded(app, ["run", str(CONFIG), "--out", str(out), "-q"]) == 0
    job = json.loads((out / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal", job.get("message")
    with open(out / job["trajectory_file"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    return job, {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def _check_table(t: dict, lhv_mj_per_kg: float = 44.0) -> None:
    # (8): P_EG + P_ESS = P_req, summed
    assert t["sum_generator_power_mj"] + t["sum_buffer_power_mj"] == pytest.approx(
        t["sum_requested_power_mj"], abs=1e-9
    )
    assert t["mean_generator_efficiency"] == pytest.approx(
        t["sum_generator_power_mj"] / t["sum_fuel_power_mj"], rel=1e-12
    )
    assert t["fuel_kg"] == pytest.approx(t["sum_fuel_power_mj"] / lhv_mj_per_kg, rel=1e-12)
    assert t["mean_buffer_efficiency"] == pytest.approx(
        t["sum_buffer_power_mj"] / t["sum_battery_power_mj"], rel=1e-12
    )
    assert t["system_efficiency"] == pytest.approx(
        t["sum_requested_power_mj"] / (t["sum_fuel_power_mj"] + t["sum_battery_power_mj"]),
        rel=1e-12,
    )
    assert 0.1 < t["mean_generator_efficiency"] < 0.3
    assert 0.2 < t["system_efficiency"] < 0.6


def test_shipped_config_gives_sane_results(shipped):
    job, traj = shipped
    assert job["fuel_g"] > 0 and job["fuel_kg"] == pytest.approx(job["fuel_g"] / 1e3)
    lo, hi = job["final_window"]
    assert lo == pytest.approx(0.37) and lo - 1e-9 <= job["final_soc"] <= hi + 1e-9
    assert job["soc_initial"] == pytest.approx(0.54)
    assert np.all((traj["soc_battery"] >= 0.09 - 1e-9) & (traj["soc_battery"] <= 0.9 + 1e-9))
    # EGU powers on the 5 kW operating-line grid, 0..50 kW
    p = traj["P_egu_kw"]
    assert np.allclose(p / 5.0, np.round(p / 5.0)) and p.min() >= 0 and p.max() <= 50 + 1e-9
    assert traj["fuel_g_per_s"].sum() == pytest.approx(job["fuel_g"], rel=1e-9)
    assert job["engine_starts"] == int(np.count_nonzero((p[1:-1] > 0) & (p[:-2] == 0)) + (p[0] > 0))
    _check_table(job)


def test_requested_energy_matches_the_paper(shipped):
    job, _ = shipped
    # the lap was calibrated to the paper's sum P_req (with m_eq = 1385 kg; eq. (2) gives 1387.1)
    assert job["sum_requested_power_mj"] == pytest.approx(PAPER_REQ_MJ, rel=0.003)
    assert job["rule_based"]["sum_requested_power_mj"] == job["sum_requested_power_mj"]


def test_dp_beats_rule_based_at_the_same_final_soc(shipped):
    job, _ = shipped
    rb = job["rule_based"]
    assert rb["feasible"] and rb["controller"] == "power_follower"
    _check_table(rb)
    same = rb["dp_same_final_soc"]
    _check_table(same)
    assert same["soc_final"] >= rb["soc_final"] - 1e-9  # DP ends at or above RB's SOC
    assert same["fuel_kg"] <= rb["fuel_kg"]
    saving = rb["dp_fuel_saving"]
    assert saving == pytest.approx(1 - same["fuel_kg"] / rb["fuel_kg"])
    # paper: -9.7 % (regular), -8.4 % (aggressive). Ours is smaller (about 5 %): the assumed
    # Willans EGU line is flatter at part load than the paper's Fig. 5 map (RB's mean
    # eta_EG here about 0.263 vs the paper's 0.248). The trend: DP saves, and lifts eta_EG and
    # the system efficiency, as in the paper.
    assert 0.03 < saving < 0.15
    assert same["mean_generator_efficiency"] > rb["mean_generator_efficiency"]
    assert same["system_efficiency"] > rb["system_efficiency"]
    # the rule-based run itself is close to the paper's RB column (calibrated SOC swing)
    assert rb["soc_final"] == pytest.approx(0.37, abs=0.01)
    assert rb["fuel_kg"] == pytest.approx(PAPER_RB_KG, rel=0.05)


def test_endurance_answer(shipped):
    job, _ = shipped
    end = job["endurance"]
    # Sec. 3.3: 20 turns over SOC 0.9 -> 0.3 means 0.6 * 4 / 20 = 0.12 per 4-lap cycle
    assert end["target_laps"] == 20
    assert end["final_soc_needed"] == pytest.approx(0.54 - 0.12)
    assert end["feasible"]
    assert end["laps_reached"] == pytest.approx(20, abs=0.05)
    _check_table(end["table"])
    # more EGU energy than the charge-depleting DP run, and more fuel (paper: 1.913 vs 1.729 kg)
    assert end["table"]["fuel_kg"] > job["fuel_kg"]
    assert end["table"]["sum_generator_power_mj"] > job["sum_generator_power_mj"]
    # RB: the paper's "14 turns" extrapolation from 0.54 -> 0.37
    assert job["rule_based"]["laps_reached"] == pytest.approx(14, abs=0.5)


def test_unreachable_endurance_target_reports_the_laps_reached(cli, tmp_path):
    code, _, err = cli(
        "run",
        CONFIG,
        "--out",
        tmp_path,
        "-q",
        "--set",
        "solver.rule_based=false",
        "--set",
        "solver.options.target_laps=200",
    )
    assert code == 0, err
    job = json.loads((tmp_path / "results.json").read_text())["jobs"][0]
    end = job["endurance"]
    assert not end["feasible"]
    assert end["final_soc_needed"] > end["highest_reachable_final_soc"]
    assert end["laps_reached"] < 200 and end["laps_reached"] > 20
    assert "rule_based" not in job


def test_grid_sizes_can_be_changed(cli, tmp_path):
    code, _, err = cli(
        "run",
        CONFIG,
        "--out",
        tmp_path,
        "-q",
        "--set",
        "solver.soc_points=201",
        "--set",
        "solver.control_points=21",
    )
    assert code == 0, err
    job = json.loads((tmp_path / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal" and job["dp_grid"] == [201, 21]


def test_rotating_mass_from_eq_2():
    # eq. (2) by hand: (I_w + I_p eta_f i_f^2 + I_EM eta_f (i_f i_g)^2) / r_w^2
    # = (3.2 + 0.05 * 0.95 * 8.41 + 1.8 * 0.95 * 8.41) / 0.31^2
    # = (3.2 + 0.399475 + 14.38110) / 0.0961 = 17.980575 / 0.0961 = 187.10 kg
    by_hand = (3.2 + 0.399475 + 14.38110) / 0.0961
    assert by_hand == pytest.approx(187.1, abs=0.01)
    veh = Vehicle(
        mass_kg=1200,
        aero={"kind": "drag_area", "drag_coefficient": 0.35, "frontal_area_m2": 2.0},
        wheel_radius_m=0.31,
        rotating_inertia=Inertias(
            kind="inertias",
            wheels_kgm2=3.2,
            shaft_kgm2=0.05,
            motor_kgm2=1.8,
            final_ratio=2.9,
            gear_ratio=1.0,
            efficiency=0.95,
        ),
    )
    assert veh.rotating_mass_kg() == pytest.approx(by_hand, rel=1e-6)
    # the paper rounds to 185 kg (Sec. 2.1); we keep eq. (2)'s value, 1.1 % more
    assert veh.rotating_mass_kg() / 185 - 1 == pytest.approx(0.0114, abs=0.001)


@pytest.mark.parametrize(
    "name, power, a, seconds",
    [
        ("magny_cours_lap.csv", 90e3, 10.233, 152.5),  # paper Sec. 3.2: 4 laps in 610 s
        ("magny_cours_lap_aggressive.csv", 117.7e3, 10.698, 145.0),  # Sec. 3.4: 4 laps in 580 s
    ],
)
def test_lap_file_is_the_built_lap(name, power, a, seconds):
    lap = load_cycle(str(ROOT / "cycles" / name))
    assert lap.duration_s == seconds
    assert lap.distance_m == pytest.approx(4411, abs=2)  # GP circuit, 4.411 km
    assert lap.speed_mps[0] == pytest.approx(lap.speed_mps[-1])  # a flying lap
    built = sr.lap_cycle(sr.LapSpec(wheel_power_W=power, a_lat_mps2=a, a_brake_mps2=a))
    assert np.allclose(built.time_s, lap.time_s)
    assert np.allclose(built.speed_mps * 3.6, lap.speed_mps * 3.6, atol=6e-4)
    four = resample(repeat(lap, 4), 1.0)
    assert four.duration_s == 4 * seconds and np.all(np.diff(four.time_s) == 1.0)


def test_thermostat_baseline_is_reported_and_beaten(shipped):
    job, _ = shipped
    th = job["rule_based"]["others"]["thermostat"]
    assert th["controller"] == "thermostat" and th["feasible"]
    _check_table(th)
    assert th["dp_same_final_soc"]["fuel_kg"] <= th["fuel_kg"]
    assert th["dp_same_final_soc"]["soc_final"] >= th["soc_final"] - 1e-9


def test_aggressive_lap_final_soc_026_is_unattainable(cli, tmp_path):
    # Sec. 3.4 / 4, Table 3: 4 aggressive laps in 580 s need 38.342 MWs; from SOC 0.38 a final
    # SOC of 0.26 "turns out to be unattainable" (the paper reaches 0.14, "only 10 turns").
    lap = load_cycle(str(ROOT / "cycles" / "magny_cours_lap_aggressive.csv"))
    assert lap.duration_s == 145.0 and lap.distance_m == pytest.approx(4411, abs=2)
    code, _, err = cli(
        "run",
        CONFIG,
        "--out",
        tmp_path,
        "-q",
        "--set",
        "cycle.file=../cycles/magny_cours_lap_aggressive.csv",
        "--set",
        "components.battery.soc_initial=0.38",
        "--set",
        "solver.final_soc_min=0.14",
        "--set",
        "solver.final_soc_max=0.1405",
        "--set",
        "solver.rule_based=false",
        "--set",
        "solver.options.target_laps=10",
    )
    assert code == 0, err
    job = json.loads((tmp_path / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal", job.get("message")
    assert job["sum_requested_power_mj"] == pytest.approx(38.342, rel=0.003)
    assert job["highest_reachable_final_soc"] < 0.26
    end = job["endurance"]
    assert end["final_soc_needed"] == pytest.approx(0.14) and end["feasible"]
    assert end["laps_reached"] == pytest.approx(10, abs=0.05)
