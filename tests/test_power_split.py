"""The power-split topology (issue 24, item 1, first part): the planetary's relations, electric
driving, the DP against a brute-force search, validate's refusals, the shipped Prius study."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.cycles.core import Cycle
from hevstudy.dp import engine as dpe
from hevstudy.dp.formulations import power_split as PS
from hevstudy.powertrain import planetary as PL
from hevstudy.schemas.load import load_study
from tests.conftest import PRIUS_VALIDATE

ROOT = Path(__file__).resolve().parents[1]
PRIUS = ROOT / "configs" / "prius_power_split.yaml"


# --------------------------------------------------------------------------------------------
# the gear set, by hand (S = 30, R = 78: THS II)
# --------------------------------------------------------------------------------------------


def test_willis_relation_by_hand():
    # w_s = (w_c (S + R) - w_r R) / S = (200 x 108 - 300 x 78) / 30 = (21600 - 23400) / 30 = -60
    assert PL.sun_speed(200.0, 300.0, 30, 78) == pytest.approx(-60.0)
    # and back: w_c = (w_s S + w_r R) / (S + R) = (-1800 + 23400) / 108 = 200
    assert PL.carrier_speed(-60.0, 300.0, 30, 78) == pytest.approx(200.0)


def test_reaction_torques_by_hand_and_power_balance():
    # T_s = -100 x 30 / 108 = -27.778, T_r = -100 x 78 / 108 = -72.222 [N m]
    t_s, t_r = PL.reaction_torques(100.0, 30, 78)
    assert t_s == pytest.approx(-100 * 30 / 108)
    assert t_r == pytest.approx(-100 * 78 / 108)
    assert t_s + t_r == pytest.approx(-100.0)
    # an ideal gear set neither stores nor loses power: sum of T w over its shafts is 0
    w_c, w_r = 200.0, 300.0
    w_s = PL.sun_speed(w_c, w_r, 30, 78)
    assert 100.0 * w_c + t_s * w_s + t_r * w_r == pytest.approx(0.0, abs=1e-9)


def test_electric_driving_spins_mg1_backwards():
    # engine stopped: w_s = -w_r R / S; at 50 km/h with r = 0.30 m and the final drive 4.113:
    # w_r = 13.889 / 0.30 x 4.113 = 190.4 rad/s, w_s = -190.4 x 78 / 30 = -495.1 rad/s
    w_r = PL.ring_speed(50 / 3.6, 0.30, 4.113)
    assert w_r == pytest.approx(50 / 3.6 / 0.30 * 4.113)
    assert PL.electric_mg1_speed(w_r, 30, 78) == pytest.approx(-w_r * 78 / 30)
    assert PL.carrier_speed(PL.electric_mg1_speed(w_r, 30, 78), w_r, 30, 78) == pytest.approx(
        0.0, abs=1e-9
    )


# --------------------------------------------------------------------------------------------
# the DP against a brute-force search
# --------------------------------------------------------------------------------------------


def _short_model(speeds_kmh):
    """The shipped Prius on a hand-made cycle of 1 s steps (speeds at the samples [km/h])."""
    study = load_study(PRIUS)
    v = np.asarray(speeds_kmh, float) / 3.6
    n = v.size
    cycle = Cycle(
        name="short",
        time_s=np.arange(n, dtype=float),
        speed_mps=v,
        grade=np.zeros(n),
        stop=np.zeros(n, bool),
        charging=np.zeros(n, bool),
    )
    return PL.power_split_model(study, cycle)


def test_stage_points_obey_the_planetary():
    m = _short_model([30, 35, 40])
    w_e, t_e = PS.engine_grid(m, 4, 3)
    pts = PS.stage_points(m, w_e, t_e)
    on = pts["reason"][:, 1, :] == 0
    # engine on: P_engine + P_mg1 + P_mg2 = P_ring (ideal planetary, efficiency 1)
    total = pts["P_engine_w"][:, 1, :] + pts["P_mg1_mech_w"][:, 1, :] + pts["P_mg2_mech_w"][:, 1, :]
    ring = np.broadcast_to(m.ring_power_w[:, None], total.shape)
    assert np.allclose(total[on], ring[on], rtol=1e-9, atol=1e-6)
    # engine off: MG1 at -w_r R / S, the ring's power all MG2's
    assert np.allclose(pts["mg1_speed_rad_s"][:, 0, 0], -m.ring_rad_s * 78 / 30)
    assert np.allclose(pts["P_mg2_mech_w"][:, 0, 0], m.ring_power_w)


def test_planetary_efficiency_takes_its_share_of_the_engine_power():
    # efficiency 0.9: the ring gets T_e R / (S + R) w_r - 0.1 P_e, MG2 the rest of the demand
    from dataclasses import replace

    m = replace(_short_model([30, 35, 40]), planetary_efficiency=0.9)
    w_e, t_e = PS.engine_grid(m, 4, 3)
    pts = PS.stage_points(m, w_e, t_e)
    on = pts["reason"][:, 1, :] == 0
    p_e = pts["P_engine_w"][:, 1, :]
    total = p_e + pts["P_mg1_mech_w"][:, 1, :] + pts["P_mg2_mech_w"][:, 1, :] - 0.1 * p_e
    ring = np.broadcast_to(m.ring_power_w[:, None], total.shape)
    assert on.any()
    assert np.allclose(total[on], ring[on], rtol=1e-9, atol=1e-6)


def test_dp_matches_brute_force_on_a_short_horizon():
    # an acceleration 20 -> 45 km/h in 5 s: the battery must end at or above its start, so the
    # engine has to run; 3 engine speeds x 2 torques (0 and the limit) = 6 columns per mode:
    # 12^5 = 248832 sequences for the brute force, the battery simulated exactly
    m = _short_model([20, 26, 32, 38, 42, 45])
    b = PS.build(m, n_soc=2001, n_w=3, n_t=2)
    best, seq = PS.brute_force(b)
    assert np.isfinite(best) and any(md == 1 for md, _ in seq)
    res = dpe.solve(b.problem, b.window, method="line", penalty=1e4)
    # the DP interpolates the cost-to-go on its SOC grid (2001 points, 0.0002 apart): within
    # 0.5 % of the exact optimum, and the sequence it picks, replayed exactly, no better
    assert res.total_cost == pytest.approx(best, rel=5e-3)
    chosen = list(zip(res.mode[1:].tolist(), res.u_index.tolist()))
    soc = np.array([b.problem.x0])
    cost = 0.0
    prev = 0
    for k, (md, j) in enumerate(chosen):
        cost += b.problem.tables.cost[k, md, j] + b.problem.modes.switch_cost[prev, md]
        soc, ok = PS._battery_step(b.problem.transition, soc, b.problem.tables.drive[k, md, j], 1.0)
        assert ok.all()
        prev = md
    assert cost >= best - 1e-12


# --------------------------------------------------------------------------------------------
# the study: validate and a short run through the CLI
# --------------------------------------------------------------------------------------------


@PRIUS_VALIDATE
def test_shipped_prius_validates(prius_validate):
    # every method of the sweep (dp, ecms, convex, convex+dp) on each of the three cycles
    code, out, err = prius_validate
    assert code == 0, err
    assert "power_split powertrain, method dp, valid" in out


def _study_file(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(PRIUS.read_text())
    edit(data)
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


@pytest.mark.parametrize("method", ["dp", "ecms", "convex", "convex+dp", "alternate"])
def test_every_method_validates_on_the_power_split(cli, tmp_path, method):
    # the topology x method table of docs/study-format.md: power_split takes every method.
    # On UDDS alone: the alternation takes one cycle, and the shipped study's three cycles
    # under dp, ecms, convex and convex+dp are test_shipped_prius_validates' (its sweep)
    def one_method(d):
        d.pop("sweep", None)  # the shipped study's sweep.methods would replace method:
        d["method"] = method
        if method == "convex":  # the DP's grid options are not the convex's (exit 2 at them)
            del d["solver"]["options"]
        del d["cycles"]
        d["cycle"] = {"name": "udds"}

    code, out, err = cli("validate", _study_file(tmp_path, one_method))
    assert code == 0, out + err
    assert f"power_split powertrain, method {method}, valid" in out


def test_ecms_on_the_power_split_refuses_the_convex_costate(cli, tmp_path):
    def convex_factor(d):
        d.pop("sweep", None)
        d["method"] = "ecms"
        d["solver"]["ecms"]["equivalence"] = "convex"

    code, out, err = cli("validate", _study_file(tmp_path, convex_factor))
    assert code == 2, out + err
    assert "solver.ecms.equivalence" in err and "Traceback" not in err


def test_missing_parts_are_refused(cli, tmp_path):
    def no_planetary(d):
        del d["components"]["planetary"]

    code, _, err = cli("validate", _study_file(tmp_path, no_planetary))
    assert code == 2 and "needs a component of type planetary" in err

    def no_role(d):
        del d["components"]["mg1"]["role"]

    code, _, err = cli("validate", _study_file(tmp_path, no_role))
    assert code == 2 and "exactly one electric machine with role: mg1" in err

    def two_mg2(d):
        d["components"]["mg1"]["role"] = "mg2"

    code, _, err = cli("validate", _study_file(tmp_path, two_mg2))
    assert code == 2 and "role: mg1" in err

    def with_gearbox(d):
        d["components"]["gearbox"] = {"type": "gearbox", "ratios": [1.0], "efficiency": 0.97}

    code, _, err = cli("validate", _study_file(tmp_path, with_gearbox))
    assert code == 2 and "a power-split powertrain has no gearbox" in err

    def other_formulation(d):
        d["solver"]["formulation"] = "parallel"

    code, _, err = cli("validate", _study_file(tmp_path, other_formulation))
    assert code == 2 and "solved by the power_split formulation, not parallel" in err


def test_planetary_outside_power_split_is_refused(cli, tmp_path):
    cfg = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
    data = yaml.safe_load(cfg.read_text())
    data["components"]["pg"] = {"type": "planetary", "sun_teeth": 30, "ring_teeth": 78}
    p = tmp_path / "series.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    code, _, err = cli("validate", p)
    assert code == 2 and "belongs to topology power_split only" in err


def test_planetary_ring_must_exceed_sun(cli, tmp_path):
    p = _study_file(tmp_path, lambda d: d["components"]["planetary"].update(ring_teeth=20))
    code, _, err = cli("validate", p)
    assert code == 2 and "ring_teeth must exceed sun_teeth" in err


def test_short_dp_run(cli, tmp_path):
    # the first 300 s of UDDS, coarse grids (51 SOC x 6 speeds x 5 torques): charge-sustaining,
    # the engine on part of the time, MG1 spinning backwards while it is off and the car moves
    rows = np.loadtxt(ROOT / "cycles" / "udds.csv", delimiter=",", skiprows=4)[:301]
    cyc = tmp_path / "udds300.csv"
    np.savetxt(cyc, rows, delimiter=",", header="time_s,speed_mps,grade", comments="")

    def short(d):
        d.pop("sweep", None)  # the DP alone
        del d["cycles"]
        d["cycle"] = {"file": str(cyc)}
        d["solver"] = {
            "soc_points": 51,
            "options": {"engine_speed_points": 6, "engine_torque_points": 5},
        }

    p = _study_file(tmp_path, short)
    out_dir = tmp_path / "out"
    code, out, err = cli("run", p, "--out", out_dir)
    assert code == 0, out + err
    import json

    job = json.loads((out_dir / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal"
    # 168 cells x 1.2 V x 6.5 Ah = 1.31 kWh (the NHW20's pack, configs/prius_power_split.yaml)
    assert job["sizes"]["battery"]["energy_kwh"] == pytest.approx(168 * 1.2 * 6.5 / 1e3)
    assert job["final_soc"] >= job["initial_soc"] - 1e-9
    # 300 s of urban driving at 1-4 L/100 km: a hybrid's range, not zero (the engine must
    # make up what the battery gives) and not a conventional car's
    assert 0.5 < job["fuel_l_per_100km"] < 6.0
    traj = next(out_dir.glob("trajectories/*.csv"))
    data = np.genfromtxt(traj, delimiter=",", names=True)
    off_moving = (data["engine_on"] == 0) & (data["speed_mps"] > 1)
    assert off_moving.any()
    assert (data["mg1_speed_rpm"][off_moving] < 0).all()
    # states at the start of each interval (docs/results.md): row 0 is the initial SOC, and the
    # column replays from the battery power in the exact cell (168 cells of 1.2 V, 1.8 mOhm,
    # 6.5 Ah, constant OCV: the config). Before 2026-12-25 the power-split DP wrote each
    # interval's end state (found by an independent replay of the shipped records)
    soc = data["soc_battery"]
    assert soc[0] == pytest.approx(job["initial_soc"], abs=1e-12)
    u, r, q = 168 * 1.2, 168 * 0.0018, 6.5 * 3600.0
    p = data["P_battery_kw"] * 1e3
    i_a = 2 * p / (u + np.sqrt(u * u - 4 * r * p))
    nxt = soc - i_a * np.diff(np.append(data["time_s"], 300.0)) / q
    assert np.max(np.abs(nxt[:-1] - soc[1:])) < 1e-9
    assert nxt[-1] == pytest.approx(job["final_soc"], abs=1e-9)


def test_a_cycles_record_keeps_each_cycles_soc_and_weighs_the_penalty(cli, tmp_path):
    # two cycles (UDDS's first 150 s and 300 s) by the power-split DP with its 0.2 g start
    # penalty: the record's penalty per 100 km is the weighted sum of the cycles', each cycle's
    # initial and final SOC are in its entry, and none stands at the top of the record. Before
    # 2026-12-25 the top carried the first cycle's (found by an independent replay)
    rows = np.loadtxt(ROOT / "cycles" / "udds.csv", delimiter=",", skiprows=4)
    files = []
    for n in (150, 300):
        f = tmp_path / f"udds{n}.csv"
        np.savetxt(f, rows[: n + 1], delimiter=",", header="time_s,speed_mps,grade", comments="")
        files.append(f)

    def two_cycles(d):
        d.pop("sweep", None)
        d["cycles"] = [
            {"file": str(files[0]), "weight": 0.3},
            {"file": str(files[1]), "weight": 0.7},
        ]
        d["solver"] = {
            "soc_points": 51,
            "options": {"engine_speed_points": 6, "engine_torque_points": 5},
        }

    out_dir = tmp_path / "out"
    code, out, err = cli("run", _study_file(tmp_path, two_cycles), "--out", out_dir, "-q")
    assert code == 0, out + err
    import json

    job = json.loads((out_dir / "results.json").read_text())["jobs"][0]
    entries = job["cycles"]
    assert len(entries) == 2
    assert all(e["penalty_eur_per_100km"] > 0 for e in entries)  # each cycle starts the engine
    weighted = 0.3 * entries[0]["penalty_eur_per_100km"] + 0.7 * entries[1]["penalty_eur_per_100km"]
    assert job["penalty_eur_per_100km"] == pytest.approx(weighted, rel=1e-12)
    for e in entries:
        assert 0.4 <= e["initial_soc"] <= 0.8 and e["final_soc"] >= e["initial_soc"] - 1e-9
        # and by the buffer's name, as every record has them
        assert e["final_soc_battery"] == e["final_soc"]
        assert e["initial_soc_battery"] == e["initial_soc"]
    assert "final_soc" not in job and "initial_soc" not in job
