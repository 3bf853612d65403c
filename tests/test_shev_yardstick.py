"""Why the SHEV study's DP and the yardstick differ by 0.15 %, like with like.

The study configs/shev_wltc3_dp.yaml (DynaProg's series HEV, tests/data/shev_wltc3.json) gives
746.933 g at 801 x 81 with the plain penalty; the yardstick
../shared/reference/yardsticks/shev_dp_reference.py (``--nx 801 --nu 81 --motor-convention
physical``, a plain numpy DP of the same data file) gives 745.778 g. Every stage table of the
study is the reference's but the motor's electrical power per stage: the reference evaluates
stage k at the cycle's sample k (speed v_k, the data file's central-difference acceleration
(v_k+1 - v_k-1) / 2), the model, as every study, at interval k (mean speed (v_k + v_k+1) / 2,
end-to-end acceleration v_k+1 - v_k). These tests pin each side:

* the study's stage power is the reference's equations (evaluated here from the data file) on
  the intervals, and its EGU grid and fuel per control are the reference's;
* the study's DP on its own tables gives the yardstick's fuel on the intervals, and the same DP
  with the stage power put back on the reference's samples gives the yardstick's own fuel.

The yardstick's figures were measured 2026-12-25 (h/shevfuel) by running it as shipped on
tests/data/shev_wltc3.json (a copy of ../shared/reference/shev_wltc3.json), and on that file
with ``cycle.speed_mps[k]`` replaced by (v_k + v_k+1) / 2 and ``cycle.accel_mps2[k]`` by
v_k+1 - v_k (k < 1800; the last sample, outside the 1800 stages, set to 0).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data" / "shev_wltc3.json"
CONFIG = ROOT / "configs" / "shev_wltc3_dp.yaml"
N_U = 81  # the study's EGU powers (solver.control_points); the brake columns follow

#: the yardstick's fuel [g] at 801 x 81 on the reference's stages (as shipped: the same
#: 745.778 g as tests/test_dp_shev.py's YARDSTICK_801_G) and on the model's intervals
YARDSTICK_SAMPLES_G = 745.778313290192
YARDSTICK_INTERVALS_G = 746.9328682291471


def _reference_motor_power_w(ref: dict, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The motor's electrical power [W] at speeds ``v`` [m/s] and accelerations ``a`` [m/s2] by
    the equations of tests/data/shev_wltc3.json (fmiretti/ddp-shev shevProblemSetup.m): road
    load f0 + f1 v + f2 v^2 + m a where v != 0, the motor's torque the wheel's over the final
    drive (times brake_factor when braking), its map read bilinearly, w T / eff motoring and
    w T eff generating (the 'physical' convention of the yardstick)."""
    veh, mot = ref["vehicle"], ref["motor"]
    force = (v != 0) * (
        veh["f0_N"] + veh["f1_N_per_mps"] * v + veh["f2_N_per_mps2"] * v**2 + veh["mass_kg"] * a
    )
    t_wheel = force * veh["wheel_radius_m"]
    fd = veh["final_drive"]
    torque = np.where(t_wheel < 0, mot["brake_factor"] * t_wheel, t_wheel) / fd
    speed = v / veh["wheel_radius_m"] * fd
    w_b = np.asarray(mot["eff_speed_rad_s"], float)
    t_b = np.asarray(mot["eff_torque_Nm"], float)
    eff_tab = np.asarray(mot["eff_values"], float)
    # the cycle stays inside the map (no extrapolation needed)
    assert speed.max() <= w_b[-1] and t_b[0] <= torque.min() and torque.max() <= t_b[-1]
    i = np.clip(np.searchsorted(w_b, speed, side="right") - 1, 0, len(w_b) - 2)
    j = np.clip(np.searchsorted(t_b, torque, side="right") - 1, 0, len(t_b) - 2)
    fw = (speed - w_b[i]) / (w_b[i + 1] - w_b[i])
    ft = (torque - t_b[j]) / (t_b[j + 1] - t_b[j])
    eff = (
        eff_tab[i, j] * (1 - fw) * (1 - ft)
        + eff_tab[i + 1, j] * fw * (1 - ft)
        + eff_tab[i, j + 1] * (1 - fw) * ft
        + eff_tab[i + 1, j + 1] * fw * ft
    )
    p_mech = speed * torque
    return np.where(p_mech > 0, p_mech / eff, p_mech * eff)


@pytest.fixture(scope="module")
def ref() -> dict:
    return json.loads(DATA.read_text())


@pytest.fixture(scope="module")
def study_dp():
    """The study's DP problem as benchmarks/dp_speed.py's shev801_vs_numpy builds it: its
    tables, the final window, the cost of an infeasible step [EUR], grams per EUR."""
    from hevstudy.api import load_study
    from hevstudy.dp.from_study import prepare
    from hevstudy.powertrain.mission import mission_cycle

    loaded = load_study(CONFIG, [])
    study = loaded.study
    built = prepare(study, mission_cycle(study, loaded.base_dir))
    sol = study.solver
    window = (float(sol.final_soc_min), float(sol.final_soc_max))
    penalty = float(dict(sol.options or {}).get("penalty_eur", 1e4))
    g_per_eur = study.prices.fuel_density_kg_per_l * 1e3 / study.prices.fuel_eur_per_l
    assert built.problem.grid.n == 801 and built.problem.tables.drive.shape[1:] == (1, N_U + 20)
    return built.problem, window, penalty, g_per_eur


def _stages(ref: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Speed and acceleration of the 1800 stages: the reference's samples (v_k and the data
    file's acceleration) and the model's intervals (mean speed, end-to-end acceleration)."""
    n = int(ref["problem"]["stages"])
    v = np.asarray(ref["cycle"]["speed_mps"], float)
    a = np.asarray(ref["cycle"]["accel_mps2"], float)
    dt = float(ref["problem"]["dt_s"])
    return v[:n], a[:n], 0.5 * (v[:n] + v[1 : n + 1]), (v[1 : n + 1] - v[:n]) / dt


def test_stage_power_is_the_reference_on_intervals(ref, study_dp):
    problem, _, _, g_per_eur = study_dp
    tab = problem.tables
    v_s, a_s, v_i, a_i = _stages(ref)
    # the data file's acceleration is the central difference of its speeds
    v = np.asarray(ref["cycle"]["speed_mps"], float)
    assert a_s[1:] == pytest.approx(0.5 * (v[2 : len(a_s) + 1] - v[: len(a_s) - 1]), abs=1e-12)
    need = tab.drive[:, 0, 0]  # column 0: the EGU at 0, the battery gives the motor's power
    on_intervals = _reference_motor_power_w(ref, v_i, a_i)
    on_samples = _reference_motor_power_w(ref, v_s, a_s)
    # the study's stage power is the reference's on the intervals, to the map's rpm digits
    # (configs/shev_wltc3_dp.yaml gives the speeds in rpm to 10 digits): 4e-7 W measured
    assert np.abs(need - on_intervals).max() < 1e-5
    # and not the reference's own: the first stage apart is k = 11 (v_11 = 0, v_12 = 0.056 m/s:
    # 0 W at the sample, 6.5 W over the interval); the drive's energy over the cycle
    first = int(np.flatnonzero(np.abs(need - on_samples) > 1e-6)[0])
    assert first == 11 and on_samples[11] == 0.0 and need[11] == pytest.approx(6.52, abs=0.01)
    pos_i, pos_s = (float(np.maximum(p, 0).sum()) / 3.6e6 for p in (need, on_samples))
    assert pos_i == pytest.approx(3.3852, abs=1e-4) and pos_s == pytest.approx(3.3713, abs=1e-4)
    # the rest of every stage is the reference's: the EGU's 81 powers linspace(0, 1) x P_max
    # and the fuel c0 u^2 + c1 u + c2 [g/s] on each, feasible everywhere
    gen = ref["genset"]
    u = np.linspace(0.0, 1.0, N_U)
    egu_w = need[:, None] - tab.drive[:, 0, :N_U]
    assert egu_w == pytest.approx(np.broadcast_to(u * gen["max_elec_power_W"], egu_w.shape))
    c0, c1, c2 = gen["fuel_poly_g_per_s_desc"]
    fuel_g = tab.cost[:, 0, :N_U] * g_per_eur / tab.dt_s[:, None]
    assert fuel_g == pytest.approx(np.broadcast_to(c0 * u**2 + c1 * u + c2, fuel_g.shape))
    assert not tab.reason[:, 0, :N_U].any()


def test_dp_is_the_yardstick_on_intervals(study_dp):
    from hevstudy.dp import solve

    problem, window, penalty, g_per_eur = study_dp
    res = solve(problem, window, method="penalty", penalty=penalty, threads=1)
    # 746.932868 g measured 2026-12-25: the yardstick's to 4e-16
    assert res.total_cost * g_per_eur == pytest.approx(YARDSTICK_INTERVALS_G, rel=1e-8)
    assert window[0] <= res.x[-1] <= window[1]


def test_dp_on_the_reference_stages_is_the_yardstick(ref, study_dp):
    from hevstudy.dp import solve
    from hevstudy.dp.formulations.electric import REASON_UNUSED

    problem, window, penalty, g_per_eur = study_dp
    tab = problem.tables
    v_s, a_s, _, _ = _stages(ref)
    # the study's tables with the stage power on the reference's samples; the study's 20
    # friction-brake columns (which the reference has not) left out
    need = _reference_motor_power_w(ref, v_s, a_s)
    drive = tab.drive - tab.drive[:, :, :1] + need[:, None, None]
    reason = tab.reason.copy()
    reason[:, 0, N_U:] = np.where(reason[:, 0, N_U:] == 0, REASON_UNUSED, reason[:, 0, N_U:])
    on_samples = dataclasses.replace(
        problem, tables=dataclasses.replace(tab, drive=drive, reason=reason)
    )
    res = solve(on_samples, window, method="penalty", penalty=penalty, threads=1)
    # 745.778313 g measured 2026-12-25: the yardstick's to the last digit
    assert res.total_cost * g_per_eur == pytest.approx(YARDSTICK_SAMPLES_G, rel=1e-8)
