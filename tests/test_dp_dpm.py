"""DPM's parallel-HEV example (hev.m on JN1015) as an ordinary parallel study: the parallel DP
built from the model (hevstudy/dp/formulations/parallel.py) against the reference results of
tests/data/dpm_parallel_hev_jn1015.json (DPM v1.1.2 under GNU Octave, ``reference_results``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"
DATA = ROOT / "tests" / "data" / "dpm_parallel_hev_jn1015.json"
REF = json.loads(DATA.read_text())["reference_results"]
COARSE = ("--set", "solver.soc_points=61", "--set", "solver.control_points=21")


def _run(cli, out: Path, *args: str) -> tuple[int, dict, dict[str, np.ndarray]]:
    code, _, _ = cli("run", CONFIG, "--out", out, "-q", *args)
    job = json.loads((out / "results.json").read_text())["jobs"][0]
    traj: dict[str, np.ndarray] = {}
    if job.get("trajectory_file"):
        with open(out / job["trajectory_file"], newline="") as fh:
            rows = list(csv.DictReader(fh))
        traj = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return code, job, traj


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("dpm")
    assert guarded(app, ["run", str(CONFIG), "--out", str(out), "-q"]) == 0
    job = json.loads((out / "results.json").read_text())["jobs"][0]
    with open(out / job["trajectory_file"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    return job, {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_shipped_grid_gives_dpm_optimum(shipped):
    job, traj = shipped
    assert job["status"] == "optimal" and job["method"] == "dp"
    # the parallel DP of every parallel study, not a formulation of its own
    assert job["dp_options"]["gears"] == "schedule" and job["dp_losses"] == "map"
    fuel = job["fuel_g"]
    # DPM's converged optimum, 120.1 g (reference README; Line 601x201), to 0.1 % (measured
    # 120.08 g; the former formulation of its own gave 120.108 g, docs/dp_formulations.md)
    assert fuel == pytest.approx(REF["Line"]["601x201"], rel=1e-3)
    assert 0.55 - 1e-9 <= job["final_soc_battery"] <= 0.56 + 1e-9
    # JN1015 is 4.164 km (reference README); the litres follow from the grams at 0.745 kg/L
    assert job["distance_m"] == pytest.approx(4164, abs=1)
    assert job["fuel_l_per_100km"] == pytest.approx(
        fuel / 1000 / 0.745 / (job["distance_m"] / 1e5), rel=1e-9
    )
    # fuel_g is the record's fuel energy at DPM's 42.5 MJ/kg
    assert fuel == pytest.approx(job["fuel_kwh"] * 3.6e6 / 42.5e6 * 1e3, rel=1e-12)
    # the cycle prescribes the gears: the record counts the cycle's shifts, the DP's starts
    assert job["gear_shifts"] > 0 and job["engine_starts"] > 0
    assert traj["time_s"].size == 661


def test_coarse_grid(cli, tmp_path):
    # DPM's own 61 x 21 boundary line gives 120.31 g (0.17 % above 120.1). The model's control
    # columns span the motor's power between the engine's and the motor's limits, not DPM's
    # split factor over [-1, 1]: 120.50 g measured (0.33 % above), within 0.5 %
    code, job, _ = _run(cli, tmp_path, *COARSE)
    assert code == 0 and job["status"] == "optimal"
    assert job["fuel_g"] == pytest.approx(REF["Line"]["601x201"], rel=5e-3)
    assert job["fuel_g"] > REF["Line"]["601x201"] - 0.05  # a coarse grid is not below


def test_engine_cannot_fire_below_idle(cli, tmp_path):
    # hev.m: the engine cannot fire below 100 rad/s. At step 46 the crank turns at 67 rad/s in
    # gear 1 (17 x 1.19 m/s / 0.3 m), so the motor alone must drive; 5 A carry at most
    # Voc I - R I^2 = 248.75 x 5 - 0.325 x 25 = 1.236 kW near SOC 0.55 (hev.m's tables), less
    # than the stage needs: infeasible there, and the diagnosis names the engine's speed range
    code, job, _ = _run(
        cli, tmp_path, *COARSE, "--set", "components.battery.max_discharge_current_a=5"
    )
    assert code != 0 and job["status"] == "infeasible"
    assert job["message"].startswith("stage 46:")
    assert "below idle with below_idle: off" in job["message"]
    assert "battery discharge current" in job["message"]


def test_crank_inertia_and_firing_speed_cost_fuel(cli, tmp_path):
    # the crank's 0.14 kg m^2 while the engine runs, and no firing below idle, are constraints
    # DPM's hev.m has: dropping either lets the DP burn less (measured on 61 x 21)
    _, base, _ = _run(cli, tmp_path / "a", *COARSE)
    _, free, _ = _run(
        cli,
        tmp_path / "b",
        *COARSE,
        "--set",
        "components.engine.inertia_kgm2=0",
        "--set",
        "components.engine.below_idle=slip",
    )
    assert free["status"] == "optimal"
    assert free["fuel_g"] < base["fuel_g"] - 0.5


def test_pack_and_crank_are_hev_m_s():
    # the tabulated pack reaches the DP's battery equation as hev.m's tables (one pack: OCV,
    # R_dis, R_chg over SOC, 90 % coulombic efficiency on charge, 100 / 125 A), and the crank's
    # inertia J_e = 0.14 kg m^2 is hev.m's J_e dw/dt x w of shaft power (gear 1, w = 17 v / r)
    from hevstudy.api import load_study
    from hevstudy.dp.formulations import electric, parallel
    from hevstudy.powertrain.mission import mission_cycle

    loaded = load_study(CONFIG)
    study = loaded.study
    cycle = mission_cycle(study, loaded.base_dir)
    parts, _ = parallel.study_parts(study, cycle)
    tr = electric.pack_transition(parts.problem.buffers[0], 1.0)
    bat = json.loads(DATA.read_text())["battery"]
    np.testing.assert_allclose(tr.soc, bat["soc"])
    np.testing.assert_allclose(tr.voc_V, bat["Voc_V"])
    np.testing.assert_allclose(tr.r_dis_ohm, bat["R_dis_ohm"])
    np.testing.assert_allclose(tr.r_chg_ohm, bat["R_chg_ohm"])
    assert tr.eta_chg == 0.9 and (tr.i_max_dis_A, tr.i_max_chg_A) == (100.0, 125.0)
    assert tr.capacity_As == pytest.approx(6 * 3600)
    iv = cycle.intervals()
    k = 46  # 45 -> 90 rad/s in gear 1: the engine cannot fire there, its crank turns all the same
    w0, w1 = 17 * iv.v_start_mps[k] / 0.3, 17 * iv.v_end_mps[k] / 0.3
    assert w1 > w0 and 0.5 * (w0 + w1) < 100
    eng = parts.engines[0]
    assert eng.inertia_kgm2_per_scale == 0.14
    assert eng.inertia_kgm2_per_scale * np.asarray(eng.kinetic_rate_rad2_s3)[k] == pytest.approx(
        0.14 * 0.5 * (w1 + w0) * (w1 - w0) / iv.dt_s[k], rel=1e-12
    )
