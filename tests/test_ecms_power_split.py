"""ECMS for the power-split topology (issue 24, item 4): engine on/off, speed and torque per
step over the power-split DP's own columns, the factor by bisection on the final SOC, the
record's replay by the planetary model, validate's acceptance and its refusal of the convex
co-state (no power-split convex yet)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.ecms import from_study as ecms
from hevstudy.physics.buffers import replay_constant_power
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.planetary import power_split_model, sun_speed
from hevstudy.schemas.load import load_study

ROOT = Path(__file__).resolve().parents[1]
PRIUS = ROOT / "configs" / "prius_power_split.yaml"


def _study_file(tmp_path: Path, *, seconds: int | None = 300, **ecms_opts) -> Path:
    """configs/prius_power_split.yaml on one cycle (UDDS's first ``seconds``, or the whole of
    it), method ecms with ``solver.ecms`` = ``ecms_opts``, the DP's coarse grid of
    tests/test_power_split.py's short run (51 SOC x 6 speeds x 5 torques)."""
    data = yaml.safe_load(PRIUS.read_text())
    del data["cycles"]
    data.pop("sweep", None)  # the shipped study's sweep.methods would replace method:
    if seconds is None:
        data["cycle"] = {"name": "udds"}
    else:
        rows = np.loadtxt(ROOT / "cycles" / "udds.csv", delimiter=",", skiprows=4)[: seconds + 1]
        cyc = tmp_path / "udds_part.csv"
        np.savetxt(cyc, rows, delimiter=",", header="time_s,speed_mps,grade", comments="")
        data["cycle"] = {"file": str(cyc)}
    data["method"] = "ecms"
    data["solver"] = {
        "soc_points": 51,
        "options": {"engine_speed_points": 6, "engine_torque_points": 5},
        "ecms": ecms_opts,
    }
    p = tmp_path / "prius_ecms.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def test_validate_accepts_ecms_on_power_split(cli, tmp_path):
    p = _study_file(tmp_path, equivalence="bisection")
    code, out, err = cli("validate", p)
    assert code == 0, err
    assert "power_split powertrain, method ecms, valid" in out


def test_validate_refuses_the_convex_costate_on_power_split(cli, tmp_path):
    # the default source is the convex co-state; the power split's convex relaxation records
    # none (its program is a relaxation: docs/convex.md)
    p = _study_file(tmp_path)
    code, _, err = cli("validate", p)
    assert code == 2
    assert "solver.ecms.equivalence" in err and "equivalence: bisection" in err
    assert "Traceback" not in err


def test_short_run_ends_at_its_initial_soc_and_its_record_replays(cli, tmp_path):
    # 300 s of UDDS, the factor by bisection on that stretch: the run ends at the initial SOC
    # 0.6, at or above it as the DP must (the DP beside it on the same grid). The final SOC
    # jumps across 0.6 between two factors 5e-12 apart here (a start more or less: -0.0014 at
    # 5.19858, measured): the bisection takes the side at or above
    p = _study_file(tmp_path, equivalence="bisection", soc_feedback=50, compare_dp=True)
    out_dir = tmp_path / "out"
    code, out, err = cli("run", p, "--out", out_dir)
    assert code == 0, out + err
    job = json.loads((out_dir / "results.json").read_text())["jobs"][0]
    assert job["method"] == "ecms" and job["status"] == "optimal"
    assert job["equivalence_source"] == "bisection on the design cycle"
    assert 0.6 - ecms.BISECTION_TOL <= job["final_soc_battery"] < 0.6 + 0.005
    assert job["replay"]["ok"], job["replay"]
    row = job["ecms_check"]["rows"][0]
    assert row["dp"]["status"] == "optimal"
    # the DP is the optimum of the same columns (its SOC grid's error aside): ECMS, ending
    # where the DP must end at least, costs more; measured +5.7 % on this stretch (ending
    # +0.0012 above the start, on the coarse 6 x 5 engine grid)
    assert 0 < row["fuel_gap_to_dp"] < 0.10

    # the record replayed here from its stored trajectories by the planetary model alone
    traj = next(out_dir.glob("trajectories/*.csv"))
    tr = np.genfromtxt(traj, delimiter=",", names=True)
    st = load_study(p)
    m = power_split_model(st, mission_cycle(st, p.parent))
    rpm = 2 * np.pi / 60
    on = tr["engine_on"] > 0
    w_e = np.where(on, tr["engine_speed_rpm"] * rpm, 0.0)
    t_e = np.where(on, tr["engine_torque_nm"], 0.0)
    # fuel: the engine's map at its recorded speed and power
    fuel = np.where(on, m.fuel_w(np.where(on, w_e, m.engine_idle_rad_s), t_e * w_e), 0.0)
    assert np.allclose(fuel / 1e3, tr["P_fuel_kw"], rtol=1e-9, atol=1e-9)
    # MG1 holds the sun: -T_E S / (S + R) at the Willis speed
    w_s = sun_speed(w_e, m.ring_rad_s, m.sun_teeth, m.ring_teeth)
    p_mg1 = -t_e * m.sun_teeth / (m.sun_teeth + m.ring_teeth) * w_s
    assert np.allclose(p_mg1 / 1e3, tr["P_mg1_mech_kw"], atol=1e-9)
    # the battery: its recorded terminal power through the exact cell
    b = m.buffer
    rp = replay_constant_power(
        0.6 * b.cell_charge_max_c,
        tr["P_battery_kw"] * 1e3 / b.n_cells,
        m.demand.dt_s,
        u0_v=b.cell_u0_v,
        capacitance_f=b.cell_capacitance_f,
        resistance_ohm=b.cell_resistance_ohm,
    )
    soc = rp["charge_c"] / b.cell_charge_max_c
    assert np.allclose(soc[:-1], tr["soc_battery"], atol=1e-3)
    assert soc[-1] == pytest.approx(job["final_soc_battery"], abs=1e-3)


def test_each_step_is_the_argmin_of_h_over_the_dp_columns(tmp_path):
    # 120 s of UDDS (its first hill), a given factor, no feedback, holds or start penalty: at
    # every step the controller's column is the least of H = fuel + s0 P_s over the DP's own
    # columns (stage_points) that keep the cell within its limits, P_s from the terminal
    # power by the exact cell at the step's SOC (eq. 12-18), written here from the cell's
    # equations rather than the controller's helpers
    from hevstudy.ecms.controller import Settings
    from hevstudy.ecms.power_split import simulate_power_split

    p = _study_file(tmp_path, seconds=120, equivalence=2.5)
    st = load_study(p)
    inp = ecms.prepare(st, mission_cycle(st, p.parent))
    assert isinstance(inp, ecms.SplitInput)
    s0 = 2.5
    r = simulate_power_split(inp.problem, Settings(s0=s0), soc_initial=0.6, points=inp.points)
    pts = inp.points
    b = inp.problem.model.buffer
    n_cells = b.n_cells
    n_on = 0
    for k in range(r.soc.size - 1):
        soc = r.soc[k]
        q = soc * b.cell_charge_max_c
        u = b.cell_u0_v + (q / b.cell_capacitance_f if np.isfinite(b.cell_capacitance_f) else 0)
        voc, rr = n_cells * u, n_cells * b.cell_resistance_ohm
        pt = pts["P_battery_w"][k].ravel()
        fuel = pts["P_fuel_w"][k].ravel()
        disc = voc * voc - 4 * rr * pt
        i = (voc - np.sqrt(np.maximum(disc, 0))) / (2 * rr)  # the cell's current at P_t
        ok = (pts["reason"][k].ravel() == 0) & (disc >= 0) & (np.abs(i) <= 100 + 1e-6)
        p_s = voc * i  # the power drawn from the stored energy
        h = np.where(ok, fuel + s0 * p_s, np.inf)
        j = int(np.argmin(h))
        md = j // pts["reason"].shape[2]  # 0 engine off, 1 on
        # the run's H (its fuel and its cell current) is that least one (a tie: the same H);
        # the pack is 168 NiMH cells at 100 A either way (configs/prius_power_split.yaml)
        h_run = r.fuel_w[k] + s0 * voc * r.cell_current_a[k]
        assert h_run == pytest.approx(h[j], rel=1e-6, abs=1e-3), k
        n_on += md
    assert 0 < n_on < r.soc.size - 1  # the engine both on and off: the choice is exercised
