"""The Noao series racing HEV (Asus et al. 2013) as an ordinary series study on the series DP
built from the model: config through the CLI, the paper's table arithmetic (the record's energy
balance), DP vs the rule-based controllers, endurance, eq. (2) and the built lap, and the
figures of the removed ``series_racing`` formulation kept within 0.1 %."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hevstudy.cycles import load_cycle, repeat, resample
from hevstudy.cycles.laps import LapSpec, lap_cycle
from hevstudy.schemas.vehicle import Inertias, Vehicle
from tests.test_hostile_inputs import assert_bad_input

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "series_racing_dp.yaml"

# The paper's Table 2 (regular cycle, 4 laps, SOC 0.54 -> 0.37), docs/references/
# series_racing.md section 4: RB 1.914 kg, DP 1.729 kg (-9.7 %); sum P_req 32.448 MWs;
# DP endurance (final SOC 0.42, "20 turns") 1.913 kg. Aggressive cycle (Table 3): -8.4 %.
PAPER_RB_KG, PAPER_DP_KG, PAPER_REQ_MJ = 1.914, 1.729, 32.448
PAPER_SAVING = 1 - PAPER_DP_KG / PAPER_RB_KG  # 0.0967

# measured on main 7bf88cf by the series_racing formulation (configs/series_racing_dp.yaml as
# shipped there, 401 x 11): record path -> value
TODAY = {
    "fuel_g": 1792.2900050681817,
    "sum_requested_power_mj": 32.47884051602608,
    "sum_generator_power_mj": 21.665,
    "sum_fuel_power_mj": 78.860760223,
    "sum_buffer_power_mj": 10.813840516026076,
    "sum_battery_power_mj": 11.563447634544563,
    "mean_generator_efficiency": 0.274724716560383,
    "mean_buffer_efficiency": 0.935174427021305,
    "system_efficiency": 0.3591830250500359,
    "laps_reached": 14.11831431747323,
    "rule_based.soc_final": 0.36842610977689166,
    "rule_based.fuel_kg": 1.8850690608409089,
    "rule_based.sum_generator_power_mj": 21.815,
    "rule_based.sum_battery_power_mj": 11.670553576497998,
    "rule_based.system_efficiency": 0.34327880109451503,
    "rule_based.laps_reached": 13.988142350092597,
    "rule_based.dp_same_final_soc.fuel_kg": 1.7836593950909092,
    "rule_based.dp_same_final_soc.system_efficiency": 0.36028532224587173,
    "rule_based.dp_fuel_saving": 0.05379626023078532,
    "rule_based.others.thermostat.soc_final": 0.37625574321446004,
    "rule_based.others.thermostat.fuel_kg": 1.9404488085454539,
    "rule_based.others.thermostat.dp_same_final_soc.fuel_kg": 1.8278912712272728,
    "endurance.final_soc": 0.42004997860042254,
    "endurance.laps_reached": 20.008333237433284,
    "endurance.highest_reachable_final_soc": 0.49411941899408385,
    "endurance.table.fuel_kg": 2.078358764909091,
    "endurance.table.sum_generator_power_mj": 25.125,
    "endurance.table.sum_battery_power_mj": 8.176003061646337,
    "endurance.table.system_efficiency": 0.3260149100339637,
}
# the same on the aggressive lap from SOC 0.38 to [0.14, 0.1405], 10 laps' endurance, no
# baseline (measured on main 7bf88cf by the series_racing formulation)
TODAY_AGGRESSIVE = {
    "fuel_g": 1982.5230332954545,
    "sum_requested_power_mj": 38.349344032841756,
    "endurance.highest_reachable_final_soc": 0.2100779107217344,
    "endurance.laps_reached": 10.002270802531209,
    "endurance.table.fuel_kg": 1.9825230332954547,
}


def _run(tmp_path: Path, *sets: str) -> dict:
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    args = ["run", str(CONFIG), "--out", str(tmp_path), "-q"]
    for s in sets:
        args += ["--set", s]
    assert guarded(app, args) == 0
    job = json.loads((tmp_path / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal", job.get("message")
    return job


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    out = tmp_path_factory.mktemp("racing")
    job = _run(out)
    with open(out / job["trajectory_file"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    return job, {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.fixture(scope="module")
def aggressive(tmp_path_factory):
    # Sec. 3.4 / 4, Table 3: 4 aggressive laps in 580 s; from SOC 0.38 to the paper's 0.14
    return _run(
        tmp_path_factory.mktemp("racing_aggr"),
        "cycle.file=../cycles/magny_cours_lap_aggressive.csv",
        "components.battery.soc_initial=0.38",
        "solver.final_soc_min=0.14",
        "solver.final_soc_max=0.1405",
        "solver.rule_based=false",
        "solver.options={dp_losses: map, target_laps: 10, endurance_soc_start: 0.9, "
        "endurance_soc_floor: 0.3}",
    )


def _at(rec: dict, path: str):
    for key in path.split("."):
        rec = rec[key]
    return rec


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


def test_the_study_is_an_ordinary_series_study():
    import yaml

    data = yaml.safe_load(CONFIG.read_text())
    assert data["topology"] == "series" and "formulation" not in data["solver"]


def test_shipped_config_gives_sane_results(shipped):
    job, traj = shipped
    assert job["fuel_g"] > 0 and job["fuel_kg"] == pytest.approx(job["fuel_g"] / 1e3)
    lo, hi = job["final_window"]
    assert lo == pytest.approx(0.37) and lo - 1e-9 <= job["final_soc"] <= hi + 1e-9
    assert job["initial_soc_battery"] == pytest.approx(0.54)
    assert np.all((traj["soc_battery"] >= 0.09 - 1e-9) & (traj["soc_battery"] <= 0.9 + 1e-9))
    # EGU powers on the 5 kW operating-line grid, 0..50 kW
    p = traj["P_engine_elec_kw"]
    assert np.allclose(p / 5.0, np.round(p / 5.0)) and p.min() >= 0 and p.max() <= 50 + 1e-9
    dt = np.diff(np.append(traj["time_s"], 610.0))
    assert np.all(dt == 1.0)  # 4 laps of 152.5 s at 1 s steps
    # fuel power [kW] over 1 s steps at 44 MJ/kg
    assert float(traj["P_fuel_kw"] @ dt) / 44.0 == pytest.approx(job["fuel_g"], rel=1e-9)
    on = p > 0
    assert job["engine_starts"] == int(np.count_nonzero(on[1:] & ~on[:-1]) + on[0])
    assert job["energy_balance_units"].startswith("sums in MJ")
    _check_table(job)


def test_requested_energy_matches_the_paper(shipped):
    job, _ = shipped
    # the lap was calibrated to the paper's sum P_req (with m_eq = 1385 kg; eq. (2) gives 1387.1)
    assert job["sum_requested_power_mj"] == pytest.approx(PAPER_REQ_MJ, rel=0.003)
    assert job["rule_based"]["sum_requested_power_mj"] == job["sum_requested_power_mj"]


def test_dp_beats_rule_based_at_the_same_final_soc(shipped):
    job, traj = shipped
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
    # its trajectory beside the DP's: on the EGU grid, from the same start
    assert traj["soc_rule"][0] == pytest.approx(0.54)
    assert np.allclose(traj["P_egu_rule_kw"] / 5.0, np.round(traj["P_egu_rule_kw"] / 5.0))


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


def test_figures_equal_the_removed_formulations_within_0_1_percent(shipped, aggressive):
    job, _ = shipped
    for path, today in TODAY.items():
        assert _at(job, path) == pytest.approx(today, rel=1e-3), path
    for path, today in TODAY_AGGRESSIVE.items():
        assert _at(aggressive, path) == pytest.approx(today, rel=1e-3), path


def test_unreachable_endurance_target_reports_the_laps_reached(tmp_path):
    job = _run(tmp_path, "solver.rule_based=false", "solver.options.target_laps=200")
    end = job["endurance"]
    assert not end["feasible"]
    assert end["final_soc_needed"] > end["highest_reachable_final_soc"]
    # today's 51.78 laps (the EGU at 50 kW throughout), docs/dp_formulations.md
    assert 20 < end["laps_reached"] < 200
    assert end["laps_reached"] == pytest.approx(51.78333368956221, rel=1e-3)
    assert "rule_based" not in job


def test_grid_sizes_can_be_changed(tmp_path):
    job = _run(
        tmp_path,
        "solver.soc_points=201",
        "solver.control_points=21",
        "solver.rule_based=false",
        "solver.options={dp_losses: map}",
    )
    assert job["dp_grid"] == [201, 21]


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
    built = lap_cycle(LapSpec(wheel_power_W=power, a_lat_mps2=a, a_brake_mps2=a))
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


def test_aggressive_lap_final_soc_026_is_unattainable(aggressive):
    # Sec. 3.4 / 4, Table 3: 4 aggressive laps in 580 s need 38.342 MWs; from SOC 0.38 a final
    # SOC of 0.26 "turns out to be unattainable" (the paper reaches 0.14, "only 10 turns").
    lap = load_cycle(str(ROOT / "cycles" / "magny_cours_lap_aggressive.csv"))
    assert lap.duration_s == 145.0 and lap.distance_m == pytest.approx(4411, abs=2)
    job = aggressive
    assert job["sum_requested_power_mj"] == pytest.approx(38.342, rel=0.003)
    assert job["reachable_final_state"][1] < 0.26
    assert job["highest_reachable_final_soc"] == job["reachable_final_state"][1]
    end = job["endurance"]
    assert end["final_soc_needed"] == pytest.approx(0.14) and end["feasible"]
    assert end["laps_reached"] == pytest.approx(10, abs=0.05)


def test_the_removed_formulation_is_refused_with_what_to_use(cli):
    code, out, err = cli("validate", CONFIG, "--set", "solver.formulation=series_racing")
    assert_bad_input(code, out, err, CONFIG, "solver.formulation", "removed", "omit")


@pytest.mark.parametrize(
    ("sets", "path", "fragment"),
    [
        # the two-buffer DP has no baselines: a supercapacitor beside the battery
        (
            [
                "components.sc={type: supercapacitor, cells_series: 10, soc_min: 0.5, "
                "cell: {kind: affine, u0_v: 0, capacitance_f: 3000, capacity_ah: 2.25, "
                "resistance_ohm: 0.0003}}",
                "solver.options={}",
            ],
            "solver.rule_based",
            "two-buffer",
        ),
        (["method=convex", "solver.options={}"], "solver.rule_based", "method convex"),
    ],
)
def test_baselines_and_endurance_where_nothing_runs_them_are_refused(cli, sets, path, fragment):
    args = [a for s in sets for a in ("--set", s)]
    code, out, err = cli("validate", CONFIG, *args)
    assert_bad_input(code, out, err, CONFIG, path, fragment)


@pytest.mark.parametrize(
    ("sets", "path", "fragment"),
    [
        (["solver.options.rule.p_idel_kw=20"], "solver.options", "p_idel_kw"),
        (["solver.options.other_rules={bang_bang: {}}"], "solver.options", "bang_bang"),
        (["solver.options.target_laps=-1"], "solver.options.target_laps", "greater than 0"),
        (
            ["solver.options.endurance_soc_floor=0.95"],
            "solver.options",
            "below endurance_soc_start",
        ),
    ],
)
def test_bad_baseline_and_endurance_options_name_the_field(cli, sets, path, fragment):
    args = [a for s in sets for a in ("--set", s)]
    code, out, err = cli("validate", CONFIG, *args)
    assert_bad_input(code, out, err, CONFIG, path, fragment)


def test_several_cycles_have_their_balance_per_cycle_and_no_baseline(cli, tmp_path):
    # tests/data/studies/series_cycles_min.yaml: JN10-15 and a highway cycle, one design; the
    # sums of two different cycles would not add up to a year's, so each cycle has its own
    study = ROOT / "tests" / "data" / "studies" / "series_cycles_min.yaml"
    grid = [
        "--set",
        "method=dp",
        "--set",
        "solver.soc_points=51",
        "--set",
        "solver.control_points=11",
    ]
    code, _, err = cli("run", study, *grid, "--out", tmp_path, "-q")
    assert code == 0, err
    job = json.loads((tmp_path / "results.json").read_text())["jobs"][0]
    assert "sum_requested_power_mj" not in job
    for entry in job["cycles"]:
        assert entry["sum_generator_power_mj"] + entry["sum_buffer_power_mj"] == pytest.approx(
            entry["sum_requested_power_mj"], abs=1e-9
        )
    code, out, err = cli("validate", study, *grid, "--set", "solver.rule_based=true")
    assert_bad_input(code, out, err, study, "solver.rule_based", "several cycles")
