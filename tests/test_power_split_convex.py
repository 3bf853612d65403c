"""The power split's convex program (issue 24, item 1, convex part; convex/power_split.py): the
relaxation's loss by hand, a lower bound of the DP on the DP's own schedule, the program's
losses tight at its optimum, validate's acceptance of convex, convex+dp and alternate, the
``dp_check`` gap of ``convex+dp``, and the record's battery replayed in the exact cell.

The car is configs/prius_power_split.yaml (the 2004 Prius); the short cycles are UDDS's first
seconds (cycles/udds.csv)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.convex import power_split as CP
from hevstudy.cycles.core import Cycle
from hevstudy.dp.formulations import power_split as PS
from hevstudy.physics.buffers import replay_constant_power
from hevstudy.powertrain import planetary as PL
from hevstudy.schemas.load import build_study, load_study
from tests.conftest import PRIUS_VALIDATE
from tests.test_hostile_inputs import run_cli

ROOT = Path(__file__).resolve().parents[1]
PRIUS = ROOT / "configs" / "prius_power_split.yaml"
RPM = 2 * np.pi / 60


def _cycle(speed_kmh, name: str = "short") -> Cycle:
    v = np.asarray(speed_kmh, float) / 3.6
    n = v.size
    return Cycle(
        name=name,
        time_s=np.arange(n, dtype=float),
        speed_mps=v,
        grade=np.zeros(n),
        stop=np.zeros(n, bool),
        charging=np.zeros(n, bool),
    )


def _udds(seconds: int) -> Cycle:
    rows = np.loadtxt(ROOT / "cycles" / "udds.csv", delimiter=",", skiprows=4)[: seconds + 1]
    return _cycle(rows[:, 1] * 3.6, name=f"udds{seconds}")


# --------------------------------------------------------------------------------------------
# the relaxation's MG1 loss, one step by hand
# --------------------------------------------------------------------------------------------


def test_mg1_loss_bound_of_one_step_by_hand():
    # one interval at 20 km/h: w_r = 5.556 / 0.30 x 4.113 = 76.17 rad/s, the mechanical point
    # k w_r = 76.17 x 78 / 108 = 55.01 rad/s is below idle (104.72 rad/s = 1000 rpm), so the
    # engine runs from idle up to min(5000 rpm, k w_r + w1_max S / (S + R)) =
    # 55.01 + 1047.2 x 30 / 108 = 345.9 rad/s; MG1 at idle turns at
    # (104.72 x 108 - 76.17 x 78) / 30 = 178.95 rad/s, its least |speed| in the range
    d = CP.split_data(load_study(PRIUS), _cycle([20, 20]))
    w_r = 20 / 3.6 / 0.30 * 4.113
    assert d.w_lo[0] == pytest.approx(1000 * RPM)
    assert d.w_hi[0] == pytest.approx(w_r * 78 / 108 + 10000 * RPM * 30 / 108)
    w_s = (1000 * RPM * 108 - w_r * 78) / 30
    assert w_s == pytest.approx(178.95, abs=0.01)
    # MG1's no-load loss is 0 -> 0.2 kW over 0 -> 10000 rpm (the config): 200 x 178.95 /
    # 1047.2 = 34.18 W at that speed, the least over the range
    b = d.mg1_on
    a0 = 200.0 * w_s / (10000 * RPM)
    assert b["a0_min"][0] == pytest.approx(a0)
    assert a0 == pytest.approx(34.18, abs=0.01)
    # the bound at P_1 = -10 kW (MG1 generating): the generating piece a0 + 0.05 |P| +
    # 0.002 / kW P^2 = 34.18 + 500 + 200 = 734.2 W (c1_abs 0.05, c2 0.002 per kW: the config)
    p1 = -10e3
    pieces = [
        b["a0_min"][0] + max(b["a1_min"][0] * p1, b["a1_max"][0] * p1) + b["a2_min"][0] * p1**2,
        b["a0_min"][0] + max(b["a1g_min"][0] * p1, b["a1g_max"][0] * p1) + b["a2g_min"][0] * p1**2,
    ]
    assert max(pieces) == pytest.approx(34.18 + 500 + 200, abs=0.01)
    # ... which is MG1's own loss map at its least speed, and below it at every other speed
    m = d.model
    assert m.mg1.loss.loss_w(np.array([p1]), np.array([w_s]))[0] == pytest.approx(max(pieces))
    for w in np.linspace(w_s, 10000 * RPM, 7):
        assert m.mg1.loss.loss_w(np.array([p1]), np.array([w]))[0] >= max(pieces) - 1e-9


def test_fuel_lines_lie_below_the_engine_map_at_every_speed():
    # the relaxation's fuel: the lines of the lower convex hull of the least fuel over speed;
    # at every (speed, power) the engine can give, its own map burns at least their maximum
    d = CP.split_data(load_study(PRIUS), _cycle([20, 20]))
    m = d.model
    for w in np.linspace(m.engine_idle_rad_s, m.engine_max_rad_s, 9):
        p = np.linspace(0.0, PL.torque_limit_nm(m.engine, np.array([w]))[0] * w, 11)
        fuel = m.fuel_w(np.full(p.size, w), p)
        lines = np.max(d.fuel_alpha_w[None, :] + d.fuel_beta[None, :] * p[:, None], axis=1)
        assert np.all(lines <= fuel + 1e-6)


# --------------------------------------------------------------------------------------------
# the program against the DP, on the same short horizon
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def short_runs():
    """The first 300 s of UDDS: the DP (101 SOC x 12 speeds x 10 torques), the convex on the
    DP's engine schedule, and the convex with its own threshold search."""
    study = load_study(PRIUS)
    cyc = _udds(300)
    m = PL.power_split_model(study, cyc)
    b = PS.build(m, n_soc=101, n_w=12, n_t=10, start_penalty_g=0.2)
    _, fig = PS.solve_built(b)
    on = np.asarray(fig["mode"], bool)
    on_dp = CP.solve_power_split_convex(study, cyc, engine_on=on)
    own = CP.solve_power_split_convex(study, cyc)
    return fig, on_dp, own


@pytest.mark.slow
def test_convex_is_a_lower_bound_of_the_dp_on_the_dp_schedule(short_runs):
    # every DP operating point maps to a feasible point of the relaxation that costs no
    # more (convex/power_split.py's docstring), and the DP's grid only adds to its cost: on
    # the DP's own engine schedule the convex fuel is at most the DP's. Measured on this
    # horizon: 3.57 against 3.66 L/100 km, 2.5 % below; "close" is asserted as within 5 %
    fig, on_dp, _ = short_runs
    dp = fig["fuel_l_per_100km"]
    assert on_dp.status == "optimal"
    assert on_dp.fuel_l_per_100km <= dp * (1 + 1e-4)
    assert on_dp.fuel_l_per_100km >= 0.95 * dp
    # the relaxation's direction, a posteriori: the solved powers at the engine speed the
    # split implies burn at least what the program counted (its best line is a lower bound)
    assert on_dp.extra["exact_replay"]["fuel_l_per_100km"] >= on_dp.fuel_l_per_100km - 1e-9


@pytest.mark.slow
def test_convex_on_a_short_cycle_is_optimal_and_its_losses_are_tight(short_runs):
    _, _, own = short_runs
    assert own.status == "optimal"
    assert own.extra["final_soc"] >= own.extra["initial_soc"] - 1e-6
    # a hybrid's fuel on 300 s of urban driving, not zero (charge-sustaining) nor a
    # conventional car's
    assert 1.0 < own.fuel_l_per_100km < 6.0
    tr = own.trajectories
    on = tr["engine_on"] > 0.5
    assert on.any() and (~on & (tr["speed_mps"] > 1)).any()  # electric driving too
    # MG1 carries what the engine does not put on the ring: P_1 = P_mr - P_e
    assert np.allclose(tr["P_mg1_mech_kw"], tr["P_ring_engine_kw"] - tr["P_engine_kw"])
    # with the engine off MG1 spins backwards at -w_r R / S
    moving_off = ~on & (tr["speed_mps"] > 1)
    assert (tr["mg1_speed_rpm"][moving_off] < 0).all()
    # the fuel epigraph is tight: the program's fuel is the hull's maximum at its power
    d = CP.split_data(load_study(PRIUS), _udds(300))
    p = tr["P_engine_kw"][on] * 1e3
    hull = np.max(d.fuel_alpha_w[None, :] + d.fuel_beta[None, :] * p[:, None], axis=1)
    assert np.allclose(tr["P_fuel_kw"][on] * 1e3, hull, rtol=1e-5, atol=1.0)
    # the relaxation's exact replay reports its own check of the battery power (W to W)
    assert own.extra["exact_replay"]["max_relative_slack"] < 0.1


# --------------------------------------------------------------------------------------------
# sizes: the battery, MG2 and the engine free, priced and weighed as every component
# --------------------------------------------------------------------------------------------


def _sized_study():
    d = yaml.safe_load(PRIUS.read_text())
    d.pop("sweep")
    d["method"] = "convex"
    d["solver"].pop("options")
    comps = d["components"]
    comps["battery"].update(scale={"min": 0.5, "max": 3.0}, cost_eur_per_kwh=400)
    comps["mg2"].update(scale={"min": 0.5, "max": 1.5}, cost_eur_per_kw=20, mass_kg_per_kw=0.5)
    comps["engine"].update(scale={"min": 0.7, "max": 1.3}, cost_eur_per_kw=30)
    return build_study(d, file="prius_sized.yaml")


@pytest.mark.slow
def test_free_sizes_are_solved_with_their_cost_and_mass():
    study = _sized_study()
    sol = CP.solve_power_split_convex(study, _udds(300))
    assert sol.status == "optimal"
    sc = {n: sol.sizes[n]["scale"] for n in ("engine", "mg2", "battery")}
    assert 0.7 - 1e-6 <= sc["engine"] <= 1.3 + 1e-6
    assert 0.5 - 1e-6 <= sc["mg2"] <= 1.5 + 1e-6
    assert 0.5 - 1e-6 <= sc["battery"] <= 3.0 + 1e-6
    # the battery's cost per 100 km by hand (eq. 31): 400 EUR/kWh x 1.3104 kWh (168 x 1.2 V x
    # 6.5 Ah) x its scale, times (1 + i (n + 1) / 2) / (n x yearly distance) x 1e5
    pr = study.prices
    n = pr.lifetime_years
    factor = (1 + pr.interest_rate * (n + 1) / 2) / (n * pr.yearly_distance_km * 1e3) * 1e5
    cost = sol.extra["component_costs_eur_per_100km"]["battery"]
    assert cost == pytest.approx(factor * 400 * 168 * 1.2 * 6.5 / 1e3 * sc["battery"], rel=1e-6)
    # the mass in the road load by hand: the body's 1400 kg and each component's per-kW or
    # per-cell mass times its rating and scale (MG2 0.5 kg/kW x 50 kW x s, the battery
    # 0.23 kg x 168 cells x its packaging factor x s, the engine's and MG1's defaults)
    c = study.components
    mass = 1400.0 + 0.5 * 50 * sc["mg2"]
    mass += c["engine"].mass_kg_per_kw * 57 * sc["engine"] + c["mg1"].mass_kg_per_kw * 30
    mass += 0.23 * 168 * c["battery"].packaging_mass_factor * sc["battery"]
    mass += sum(getattr(x, "mass_fixed_kg", 0.0) for x in c.values())
    assert sol.extra["vehicle_mass_kg"] == pytest.approx(mass, abs=1e-6)
    assert sol.costs_eur_per_100km["total"] == pytest.approx(
        sol.costs_eur_per_100km["operational"] + sol.costs_eur_per_100km["component"]
    )


# --------------------------------------------------------------------------------------------
# validate and the CLI: convex, convex+dp, alternate accepted; ECMS still refused
# --------------------------------------------------------------------------------------------


def _short_study(tmp_path: Path, seconds: int, methods: list[str]) -> Path:
    rows = np.loadtxt(ROOT / "cycles" / "udds.csv", delimiter=",", skiprows=4)[: seconds + 1]
    cyc = tmp_path / f"udds{seconds}.csv"
    np.savetxt(cyc, rows, delimiter=",", header="time_s,speed_mps,grade", comments="")
    d = yaml.safe_load(PRIUS.read_text())
    d.pop("cycles")
    d.pop("sweep", None)
    d["cycle"] = {"file": str(cyc)}
    d["method"] = methods[0]
    d["solver"] = {
        "soc_points": 51,
        "options": {"engine_speed_points": 6, "engine_torque_points": 5},
    }
    if len(methods) > 1:
        d["sweep"] = {"methods": methods}
    elif methods[0] == "convex":
        del d["solver"]["options"]  # the DP's options are not the convex's
    p = tmp_path / "prius_short.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


@pytest.mark.parametrize("method", ["convex", "convex+dp", "alternate"])
def test_validate_accepts_the_convex_methods_on_power_split(cli, tmp_path, method):
    code, out, err = cli("validate", _short_study(tmp_path, 60, [method]))
    assert code == 0, out + err
    assert "power_split" in out


@PRIUS_VALIDATE
def test_shipped_prius_runs_dp_ecms_convex_and_convex_dp(prius_validate):
    # configs/prius_power_split.yaml's sweep.methods: one job per method (issue 24's done-when)
    code, out, err = prius_validate
    assert code == 0, out + err
    assert "4 job(s)" in out
    study = load_study(PRIUS)
    assert list(study.sweep.methods) == ["dp", "ecms", "convex", "convex+dp"]


@pytest.mark.slow
def test_convex_dp_reports_its_gap_and_the_record_replays(tmp_path):
    # convex+dp and alternate on UDDS's first 150 s through the real CLI and store
    p = _short_study(tmp_path, 150, ["convex+dp", "alternate"])
    out_dir = tmp_path / "out"
    code, out, err = run_cli("run", p, "--out", out_dir)
    assert code == 0, out + err
    jobs = json.loads((out_dir / "results.json").read_text())["jobs"]
    assert {j["method"] for j in jobs} == {"convex+dp", "alternate"}
    for job in jobs:
        assert job["status"] == "optimal"
        chk = job["dp_check"]
        assert chk["status"] == "optimal"
        # relative_gap = (convex - DP) / convex of the operating cost (crosscheck.dp_check):
        # the relaxation is a lower bound on its schedule, the DP free in its schedule but on
        # a grid; on this horizon the two are within a few per cent of each other
        gap = chk["relative_gap"]
        c_op = job["costs_eur_per_100km"]["operational"]
        assert gap == pytest.approx((c_op - chk["costs_eur_per_100km"]["operational"]) / c_op)
        assert abs(gap) < 0.10
    # the record replays: its battery power, step by step in the exact cell
    # (physics.buffers.replay_constant_power), gives its SOC trajectory and final SOC
    job = next(j for j in jobs if j["method"] == "convex+dp")
    with (out_dir / job["trajectory_file"]).open() as fh:
        rows = list(csv.reader(fh))
    cols = {c: np.array([float(r[i]) for r in rows[1:]]) for i, c in enumerate(rows[0])}
    assert "dp_P_battery_kw" in cols  # the DP's signals beside the convex's
    t = np.append(cols["time_s"], 150.0)
    bat = load_study(p).components["battery"]
    cells = job["sizes"]["battery"]["cells"]
    q_max = 6.5 * 3600.0  # the cell's 6.5 Ah (the config)
    rp = replay_constant_power(
        cols["soc_battery"][0] * q_max,
        cols["P_battery_kw"] * 1e3 / cells,
        np.diff(t),
        u0_v=bat.cell.u0_v,
        capacitance_f=float("inf"),
        resistance_ohm=bat.cell.resistance_ohm,
    )
    soc = rp["charge_c"] / q_max
    assert np.max(np.abs(soc[:-1] - cols["soc_battery"])) < 1e-5
    assert soc[-1] == pytest.approx(job["final_soc_battery"], abs=1e-5)
    # and the SOC window (0.4-0.8, the config) holds all along
    assert np.all(soc >= 0.4 - 1e-6) and np.all(soc <= 0.8 + 1e-6)


@pytest.mark.slow
def test_cycles_with_a_free_battery_share_one_design(tmp_path):
    # two 200 s pieces of UDDS as cycles: (each cycle's threshold search at the rated sizes,
    # then one joint program over the shared battery scale) through the real CLI and store
    rows = np.loadtxt(ROOT / "cycles" / "udds.csv", delimiter=",", skiprows=4)
    files = []
    for i, (a, b) in enumerate(((0, 201), (200, 401))):
        part = rows[a:b].copy()
        part[:, 0] -= part[0, 0]
        f = tmp_path / f"part{i}.csv"
        np.savetxt(f, part, delimiter=",", header="time_s,speed_mps,grade", comments="")
        files.append(str(f))
    d = yaml.safe_load(PRIUS.read_text())
    d.pop("sweep")
    d["method"] = "convex"
    d["solver"].pop("options")
    d["components"]["battery"].update(scale={"min": 0.5, "max": 3.0}, cost_eur_per_kwh=400)
    d["cycles"] = [{"file": files[0], "weight": 0.5}, {"file": files[1], "weight": 0.5}]
    p = tmp_path / "joint.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    out_dir = tmp_path / "out"
    code, out, err = run_cli("run", p, "--out", out_dir)
    assert code == 0, out + err
    job = json.loads((out_dir / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal"
    assert 0.5 - 1e-6 <= job["sizes"]["battery"]["scale"] <= 3.0 + 1e-6
    assert "joint program" in job["schedule"]
    # each cycle's own figures in its entry; the weighted fuel is their weighted sum
    fuels = [c["fuel_l_per_100km"] for c in job["cycles"]]
    assert job["fuel_l_per_100km"] == pytest.approx(0.5 * fuels[0] + 0.5 * fuels[1])
    assert all("exact_replay" in c for c in job["cycles"])
    assert "exact_replay" not in job


def test_dp_check_flag_says_the_convex_is_a_relaxation():
    # crosscheck.dp_check on the shipped Prius's UDDS figures (the convex 2.485, the DP 2.559
    # L/100 km: operating costs in that ratio): a DP 3 % above a relaxation is what the
    # relaxation allows, and the flag says so instead of blaming the grid or the model
    from hevstudy.planner.crosscheck import dp_check
    from hevstudy.results.solution import Solution

    relaxed = "lower bound on the engine schedule"
    convex = Solution(
        method="convex",
        status="optimal",
        costs_eur_per_100km={"operational": 2.485 * 1.6},
        fuel_l_per_100km=2.485,
        extra={"relaxation": relaxed},
    )
    dp = Solution(
        method="dp",
        status="optimal",
        costs_eur_per_100km={"operational": 2.559 * 1.6},
        fuel_l_per_100km=2.559,
    )
    chk = dp_check(convex, dp, ["battery"])
    assert chk["relative_gap"] == pytest.approx((2.485 - 2.559) / 2.485)
    assert chk["flagged"] and "the convex program is a relaxation" in chk["flag"]
    assert relaxed in chk["flag"] and "can only improve" not in chk["flag"]
    # without the relaxation the same gap is blamed on the grid or the model, as before
    plain = Solution(**{**convex.__dict__, "extra": {}})
    assert "can only improve" in dp_check(plain, dp, ["battery"])["flag"]


def test_a_convex_record_on_merged_standstills_is_back_on_the_cycles_steps(cli, tmp_path):
    # UDDS's first 150 s stand still for 20 s: the convex solves them merged and writes its
    # trajectories on the cycle's own steps, with standstill_merge in the record
    # (docs/results.md), as every convex record does. Before 2026-12-25 the power split kept
    # the merged rows (1,144 of UDDS's 1,369; found by an independent replay)
    out_dir = tmp_path / "out"
    code, out, err = cli("run", _short_study(tmp_path, 150, ["convex"]), "--out", out_dir, "-q")
    assert code == 0, out + err
    job = json.loads((out_dir / "results.json").read_text())["jobs"][0]
    merge = job["standstill_merge"]
    assert merge["steps"] == 150 and merge["steps_solved"] < 150
    with (out_dir / job["trajectory_file"]).open() as fh:
        rows = list(csv.reader(fh))
    cols = {c: np.array([float(r[i]) for r in rows[1:]]) for i, c in enumerate(rows[0])}
    assert np.array_equal(cols["time_s"], np.arange(150.0))
    # the battery power held over each merged step replays the SOC column (constant OCV)
    q_max, u, r = 6.5 * 3600.0, 168 * 1.2, 168 * 0.0018
    p = cols["P_battery_kw"] * 1e3
    i_a = 2 * p / (u + np.sqrt(u * u - 4 * r * p))
    nxt = cols["soc_battery"] - i_a / q_max
    assert np.max(np.abs(nxt[:-1] - cols["soc_battery"][1:])) < 1e-7
    assert nxt[-1] == pytest.approx(job["final_soc_battery"], abs=1e-7)
