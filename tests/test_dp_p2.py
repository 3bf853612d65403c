"""The P2 parallel HEV (Marroquin 2016) on the NEDC: an ordinary parallel study, solved by the
parallel DP built from the model (SOC x gear x engine, hevstudy/dp/formulations/parallel.py):
config through the CLI, mode rules, penalties, and the family of final SOC targets; the last
tests read the DP's stage tables by hand (they checked the former formulation of its own,
dp/formulations/p2.py, before it was removed)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from hevstudy.powertrain.select import RPM

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "p2_hev_nedc_dp.yaml"
IDLE_RAD_S = 850 * 2 * np.pi / 60  # the report's omega_ICE,MIN: 89 rad/s "or 850 RPM"
RATIOS = np.array([17.0, 9.6, 6.3, 4.6, 3.7])  # the config's overall ratios (DPM's)
COARSE = ("--set", "solver.soc_points=121", "--set", "solver.control_points=11")
#: the study's figures before it moved onto the model: the former formulation of its own
#: (dp/formulations/p2.py, removed) on the shipped grid, measured at 58c10b3
#: (docs/dp_formulations.md): charge-sustaining fuel and the family at 0.4 .. 0.8 [g]. The
#: report's own figures are not comparable (docs/references/p2_report.md section 4), so these
#: are what the study keeps (issue 25: unchanged within 0.1 %)
FORMER_CS_G = 345.99
FORMER_FAMILY_G = [264.5, 304.4, 346.0, 390.0, 436.4]


def _run(cli, out: Path, *args: str) -> tuple[dict, dict[str, np.ndarray]]:
    code, _, err = cli("run", CONFIG, "--out", out, "-q", *args)
    assert code == 0, err
    jobs = json.loads((out / "results.json").read_text())["jobs"]
    assert len(jobs) == 1
    job = jobs[0]
    assert job["status"] == "optimal", job.get("message")
    with open(out / job["trajectory_file"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    traj = {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}
    return job, traj


@pytest.fixture(scope="module")
def shipped(tmp_path_factory):
    """The config as shipped (201 x 21 x 10 modes, five final-SOC targets)."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("p2")
    assert guarded(app, ["run", str(CONFIG), "--out", str(out), "-q"]) == 0
    job = json.loads((out / "results.json").read_text())["jobs"][0]
    with open(out / job["trajectory_file"], newline="") as fh:
        rows = list(csv.DictReader(fh))
    return job, {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_shipped_config_gives_the_former_figure(shipped):
    job, traj = shipped
    assert job["status"] == "optimal" and job["method"] == "dp"
    assert job["dp_losses"] == "map" and job["dp_modes"] == 10
    # charge-sustaining fuel within 0.1 % of the former formulation's (measured 345.74 g: its
    # own 401 x 41 and 801 x 81 gave 345.81 and 345.73 g, docs/dp_formulations.md)
    assert job["fuel_g"] == pytest.approx(FORMER_CS_G, rel=1e-3)
    # a 1500 kg car on the NEDC, charge-sustaining: a few tenths of a litre (docs/references/
    # p2_report.md section 4: ~0.4-0.45 L), nothing like the report's suspect 10 L
    assert 2.5 < job["fuel_l_per_100km"] < 6.0
    lo, hi = job["final_window"]
    assert lo == pytest.approx(0.6) and lo - 1e-9 <= job["final_soc_battery"] <= hi + 1e-9
    assert job["initial_soc_battery"] == pytest.approx(0.6)
    assert np.all((traj["soc_battery"] >= 0.3 - 1e-9) & (traj["soc_battery"] <= 0.9 + 1e-9))
    # 21 motor powers + 2 x 10 battery-limit columns per stage, 1179 one-second stages
    assert job["dp_grid"] == [201, 41] and job["dp_stages"] == 1179
    # the fuel power integrates to the fuel (1 s steps; 42.5 MJ/kg)
    assert traj["P_fuel_kw"].sum() * 1e3 / 42.5e6 * 1e3 == pytest.approx(job["fuel_g"], rel=1e-6)


def test_shifts_and_starts_match_the_trajectories(shipped):
    job, traj = shipped
    g = np.concatenate([[job["initial_gear"]], traj["gear"]])
    e = np.concatenate([[0.0], traj["engine_on"]])  # the engine is off before the first stage
    assert job["gear_shifts"] == int(np.count_nonzero(np.diff(g)))
    assert job["engine_starts"] == int(np.count_nonzero((e[1:] == 1) & (e[:-1] == 0)))
    # with no penalties (the report's results) the optimum switches a lot (Fig. 6 caption)
    assert job["gear_shifts"] > 20 and job["engine_starts"] > 5


def test_gear_moves_by_at_most_one_per_step(shipped):
    _, traj = shipped
    assert np.all(np.abs(np.diff(traj["gear"])) <= 1)
    assert set(np.unique(traj["gear"])) <= {1.0, 2.0, 3.0, 4.0, 5.0}


def test_engine_never_on_below_idle_speed(shipped):
    _, traj = shipped
    on = traj["engine_on"] == 1
    assert on.any()
    # (4): crank speed = interval-mean speed x overall ratio / r (0.3 m)
    w = traj["speed_mps"] * RATIOS[traj["gear"].astype(int) - 1] / 0.3
    assert np.all(w[on] >= IDLE_RAD_S - 1e-9)
    # off means no engine power and no fuel
    assert np.all(traj["P_engine_mech_kw"][~on] == 0)
    assert np.all(traj["P_fuel_kw"][~on] == 0)


def test_power_balance_at_the_gearbox(shipped):
    _, traj = shipped
    # engine + motor = wheels + drivetrain loss (the trajectory file rounds to 1e-8 kW)
    total = traj["P_engine_mech_kw"] + traj["P_motor_mech_kw"] - traj["P_final_drive_loss_kw"]
    assert np.allclose(total, traj["P_wheel_kw"], atol=1e-7)


def test_the_pack_columns_replay_in_the_tables_of_the_config(shipped):
    # an independent replay of the record's battery columns from the config's own tables
    # (DPM's hev.m pack: OCV, R_dis and R_chg over SOC, 0.9 charge efficiency), at the
    # stage's start SOC: the terminal current is the root of P = Voc I - R I^2 with the
    # charge resistance while charging; the loss is R I^2, plus (1 - e) Voc |I| while
    # charging; internal - loss + grid = terminal. Before 2026-12-25 the charging rows took
    # the discharge resistance (p2 row 1141: -76.66 A for -66.74 A) and every loss R_dis(0)
    # = 1.75 ohm (found by an independent replay of the shipped records)
    _, traj = shipped
    soc_bp = [0, 0.2, 0.4, 0.6, 0.8, 1]
    voc = np.interp(traj["soc_battery"], soc_bp, [230, 240, 245, 250, 255, 257])
    r_dis = np.interp(traj["soc_battery"], soc_bp, [1.75, 0.6, 0.4, 0.3, 0.3, 0.3])
    r_chg = np.interp(traj["soc_battery"], soc_bp, [0.35, 0.5, 0.85, 1, 2, 5])
    p_w = (traj["P_battery_terminal_kw"] - traj["P_battery_grid_kw"]) * 1e3
    chg = p_w <= 0
    r = np.where(chg, r_chg, r_dis)
    i_a = 2 * p_w / (voc + np.sqrt(voc**2 - 4 * r * p_w))
    assert np.count_nonzero(chg & (p_w < -1.0)) > 100  # the check reaches charging rows
    assert np.allclose(traj["I_battery_cell_a"], i_a, rtol=1e-7, atol=1e-6)
    loss_w = r * i_a**2 + np.where(chg, -(1 - 0.9) * voc * i_a, 0.0)
    assert np.allclose(traj["P_battery_loss_kw"] * 1e3, loss_w, rtol=1e-6, atol=1e-4)
    balance = (
        traj["P_battery_internal_kw"]
        - traj["P_battery_loss_kw"]
        + traj["P_battery_grid_kw"]
        - traj["P_battery_terminal_kw"]
    )
    assert np.max(np.abs(balance)) < 1e-6  # kW: the file's rounding


def test_family_fuel_falls_with_lower_final_soc(shipped):
    job, _ = shipped
    fam = job["family"]
    assert [f["final_soc"] for f in fam] == [0.4, 0.5, 0.6, 0.7, 0.8]
    assert all(f["status"] == "optimal" for f in fam)
    fuel = np.array([f["fuel_g"] for f in fam])
    assert np.all(np.diff(fuel) > 0)  # report: "lower SOC trajectories require less fuel"
    for f in fam:
        assert f["final_soc"] - 1e-9 <= f["reached_soc"] <= f["final_soc"] + 5e-4 + 1e-9
    # the family's 0.6 member is the main solve
    assert fam[2]["fuel_g"] == pytest.approx(job["fuel_g"], rel=1e-9)
    # the former formulation's family within 0.5 % (measured -0.3 .. +0.2 %: the grids differ,
    # docs/dp_formulations.md)
    assert fuel == pytest.approx(np.array(FORMER_FAMILY_G), rel=5e-3)


def test_penalties_reduce_shifts_and_starts(cli, tmp_path):
    base, _ = _run(cli, tmp_path / "a", *COARSE, "--set", "solver.final_soc_targets=[]")
    pen, traj = _run(
        cli,
        tmp_path / "b",
        *COARSE,
        "--set",
        "solver.final_soc_targets=[]",
        "--set",
        "components.gearbox.shift_penalty_g=0.1",
        "--set",
        "components.engine.start_penalty_g=0.3",
    )
    assert pen["gear_shifts"] < base["gear_shifts"]
    assert pen["engine_starts"] < base["engine_starts"]
    # the penalties are in the objective, not in the fuel: priced at the fuel's EUR per gram
    eur_g = pen["penalties"]["eur_per_g"]
    grams = 0.1 * pen["gear_shifts"] + 0.3 * pen["engine_starts"]
    per100 = 1e5 / pen["distance_m"]
    assert pen["penalty_cost_eur_per_100km"] == pytest.approx(grams * eur_g * per100, rel=1e-6)
    assert pen["fuel_g"] >= base["fuel_g"] - 1e-6
    assert "family" not in pen
    assert np.all(np.abs(np.diff(traj["gear"])) <= 1)


def test_grid_sizes_can_be_changed(cli, tmp_path):
    job, _traj = _run(cli, tmp_path, *COARSE, "--set", "solver.final_soc_targets=[0.5, 0.7]")
    assert job["dp_grid"] == [121, 31]
    assert [f["final_soc"] for f in job["family"]] == [0.5, 0.7]
    assert job["family"][0]["fuel_g"] < job["family"][1]["fuel_g"]


@pytest.fixture(scope="module")
def built():
    """The P2 study's DP tables as the parallel model DP builds them (``dp.from_study.prepare``)
    on the coarse grid, and the study."""
    from hevstudy.api import load_study
    from hevstudy.dp.from_study import prepare
    from hevstudy.powertrain.mission import mission_cycle

    grid = ["solver.soc_points=121", "solver.control_points=11", "solver.final_soc_targets=[]"]
    loaded = load_study(CONFIG, grid)
    cycle = mission_cycle(loaded.study, loaded.base_dir)
    return prepare(loaded.study, cycle), loaded.study, cycle


def test_tables_forbid_the_engine_below_idle_and_burn_nothing_when_off(built):
    b, study, cycle = built
    sig, iv = b.sig, cycle.intervals()
    assert b.problem.modes.n == 10 and sig.reason.shape[0] == iv.n  # 1 s steps: a stage each
    # (4): crank speed = interval-mean speed x overall ratio / r; below idle every engine-on
    # column of that gear is infeasible (below_idle: off)
    w = iv.speed_mps[:, None] * RATIOS[None, :] / 0.3
    for g in range(RATIOS.size):
        assert np.all(sig.reason[w[:, g] < IDLE_RAD_S, 2 * g + 1, :] != 0)
    # engine off (even modes): no engine power, no fuel
    assert np.all(sig.fuel_w[:, 0::2, :] == 0) and np.all(sig.engine_w[:, 0::2, :] == 0)
    # the battery sees the auxiliary load (300 W, the config's eq. (9) P_AUX) at standstill
    stand = (iv.v_start_mps == 0) & (iv.v_end_mps == 0)
    ok = sig.reason[stand][:, 0::2, :] == 0
    assert ok.any()
    assert np.allclose(sig.drive_w[stand][:, 0::2, :][ok], study.vehicle.auxiliary_power_w)


def test_modes_allow_adjacent_shifts_only_and_price_switches():
    from hevstudy.api import load_study
    from hevstudy.dp.formulations import parallel
    from hevstudy.powertrain.mission import mission_cycle

    pens = ["components.gearbox.shift_penalty_g=0.2", "components.engine.start_penalty_g=0.5"]
    loaded = load_study(CONFIG, pens)
    parts, _ = parallel.study_parts(loaded.study, mission_cycle(loaded.study, loaded.base_dir))
    m = parallel.modes(parts)
    eur_g = parallel.penalty_eur_per_g(parts)  # the fuel's price per gram
    assert m.n == 10
    for a in range(10):
        for b in range(10):
            ga, ea = divmod(a, 2)
            gb, eb = divmod(b, 2)
            assert m.allowed[a, b] == (abs(ga - gb) <= 1)
            if m.allowed[a, b]:
                cost = 0.2 * abs(ga - gb) + 0.5 * (ea == 0 and eb == 1)
                assert m.switch_cost[a, b] == pytest.approx(cost * eur_g)
    assert parallel.count_switches(np.array([0, 1, 3, 2, 0, 1])) == (2, 2)


def test_one_stage_by_hand(built):
    b, study, cycle = built
    sig, iv = b.sig, cycle.intervals()
    # NEDC's first 32 km/h cruise (8.89 m/s, no acceleration: the crank's inertia is idle)
    k = int(np.flatnonzero((np.abs(iv.accel_mps2) < 1e-12) & (iv.speed_mps > 5))[0])
    assert iv.speed_mps[k] == pytest.approx(32 / 3.6)
    g = 2
    on, ok = 2 * g + 1, sig.reason[k, 2 * g + 1] == 0
    assert ok.sum() > 3
    w = iv.speed_mps[k] * 6.3 / 0.3  # (4): 186.7 rad/s in third gear
    # engine + motor give the wheels' power through the gearbox's 0.95 (6a), driving
    shaft = sig.engine_w[k, on, ok] + sig.motor_mech_w[k, on, ok]
    assert np.allclose(shaft, sig.wheel_w[k, on, ok] / 0.95)
    # fuel: the Willans line P_f = (P + T_drag w) / e, as a0 + (1 + a1) P with a0 = T_drag w / e
    # and a1 = 1 / e - 1 at the map's speeds, linear in between (physics.losses)
    loss = study.components["engine"].loss
    wg = np.asarray(loss.speed_rpm) * RPM
    e, drag = np.asarray(loss.efficiency), np.asarray(loss.drag_torque_nm)
    a0, a1 = np.interp(w, wg, drag * wg / e), np.interp(w, wg, 1 / e - 1)
    p = sig.engine_w[k, on, ok]
    np.testing.assert_allclose(sig.fuel_w[k, on, ok], p + a0 + a1 * p, rtol=1e-12)
