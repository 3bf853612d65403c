"""DynaProg's series HEV on WLTC 3 (tests/data/shev_wltc3.json, fmiretti/ddp-shev 'base'
experiment) as an ordinary series study, configs/shev_wltc3_dp.yaml, on the series DP built from
the model, against the independent numpy DP of the same problem (the yardstick
../shared/reference/yardsticks/shev_dp_reference.py, ``--motor-convention physical``)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data" / "shev_wltc3.json"
CONFIG = ROOT / "configs" / "shev_wltc3_dp.yaml"
COARSE = ("--set", "solver.soc_points=201", "--set", "solver.control_points=21")
#: fuel of the yardstick shev_dp_reference.py (--motor-convention physical) on tests/data/
#: shev_wltc3.json, measured 2026-12-25: 801 x 81 and 1001 x 101 [g] (the former formulation
#: of its own, dp/formulations/shev.py, gave 745.77 and 745.72 g)
YARDSTICK_801_G = 745.778
YARDSTICK_1001_G = 745.729


def _job(cli, out: Path, *args: str) -> tuple[int, dict, str]:
    code, _, err = cli("run", CONFIG, "--out", out, "-q", *args)
    return code, json.loads((out / "results.json").read_text())["jobs"][0], err


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("shev")
    assert guarded(app, ["run", str(CONFIG), "--out", str(out), "-q"]) == 0
    return json.loads((out / "results.json").read_text())["jobs"][0]


def test_study_on_the_reference_grid(shipped):
    job = shipped
    assert job["status"] == "optimal" and job["method"] == "dp"
    assert job["dp_grid"][0] == 801 and job["dp_losses"] == "map"
    assert 0.6 - 1e-9 <= job["final_soc_battery"] <= 0.601 + 1e-9
    # the genset never stops: on for all 1800 s, at least c2 = 0.18 g/s (the data file's note)
    c2 = json.loads(DATA.read_text())["genset"]["fuel_poly_g_per_s_desc"][2]
    assert job["engine_on_time_s"] == pytest.approx(1800.0)
    assert job["fuel_g"] >= c2 * 1800
    # the yardstick on the same grid: 745.78 g; the study 746.96 g (+0.16 %). The difference is
    # the cycle's discretisation: the reference takes each stage at its first sample's speed
    # with the central-difference acceleration, the model at the interval's mean speed with
    # its end-to-end acceleration (the former formulation given the model's intervals gave the
    # study's fuel to 0.01 %: 746.94 g; docs/validation.md)
    assert job["fuel_g"] == pytest.approx(YARDSTICK_801_G, rel=2e-3)


def test_coarse_grid_within_one_percent(cli, tmp_path):
    # within 1 % of the yardstick's 1001 x 101 (745.73 g): 748.23 g measured at 201 x 21
    code, job, err = _job(cli, tmp_path, *COARSE)
    assert code == 0, err
    assert job["fuel_g"] == pytest.approx(YARDSTICK_1001_G, rel=0.01)


def test_regen_share_blends_the_brakes(cli, tmp_path):
    # brake_factor 0.7: 30 % of every braking stage's power goes to the friction brake; with
    # the motor taking all of it (share 1) the friction brake takes none and fuel falls
    _, blended, _ = _job(cli, tmp_path / "a", *COARSE)
    _, full, _ = _job(cli, tmp_path / "b", *COARSE, "--set", "vehicle.regen_share=1")
    assert blended["brake_energy_kwh"] > 0.1
    assert full["brake_energy_kwh"] < 1e-6
    assert full["fuel_g"] < blended["fuel_g"] - 5.0


def test_regen_share_is_the_series_dp_alone(cli):
    # the convex method would regenerate all of it: refused, naming the field
    code, _out, err = cli(
        "validate", CONFIG, "--set", "method=convex", "--set", "solver.options={}"
    )
    assert code == 2
    assert "vehicle.regen_share" in err and "series DP's alone" in err


def test_motor_power_by_hand(cli, tmp_path):
    # with a flat 0.9 efficiency map the motor's electrical power is its shaft power / 0.9
    # motoring and x 0.9 generating (the yardstick's 'physical' convention); its shaft takes
    # the whole traction power (final drive 1.0 efficient) and brake_factor 0.7 of the braking
    # power, the friction brake the other 0.3 (regen_share; shev_data.mat's brake_factor)
    shape = np.shape(json.loads(DATA.read_text())["motor"]["eff_values"])
    flat = [[0.9] * shape[1]] * shape[0]
    code, job, err = _job(
        cli,
        tmp_path,
        "--set",
        "solver.soc_points=101",
        "--set",
        "solver.control_points=11",
        "--set",
        f"components.motor.loss.efficiency={flat}",
    )
    assert code == 0, err
    with open(tmp_path / job["trajectory_file"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    t = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    mech, elec, wheel = t["P_motor_mech_kw"], t["P_motor_elec_kw"], t["P_wheel_demand_kw"]
    assert t["time_s"].size == 1800  # WLTC class 3: 1800 one-second stages
    np.testing.assert_allclose(elec, np.where(mech > 0, mech / 0.9, mech * 0.9), atol=1e-7)
    np.testing.assert_allclose(mech, np.where(wheel > 0, wheel, 0.7 * wheel), atol=1e-7)
    assert (mech < 0).any() and (mech > 0).any()
