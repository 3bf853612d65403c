"""DPM's parallel-HEV example (hev.m on JN1015) as a DP formulation: one state (SOC), one
control (u, the motor's share of the total crank torque), gear given by the cycle.

Every equation follows ``model_equations`` of ``tests/data/dpm_parallel_hev_jn1015.json``
(Sundström & Guzzella, "A Generic Dynamic Programming Matlab Function", 2009; DPM v1.1.2).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hevstudy.dp.engine import (
    DPResult,
    Method,
    StageTables,
    StateGrid,
    TabulatedProblem,
    diagnostics,
    solve,
    with_notes,
)
from hevstudy.dp.formulations.common import bilinear, interp_extrap, tabulated_transition
from hevstudy.results.solution import Solution

FUEL_DENSITY_KG_PER_L = 0.745  # reference README: 3.87 L/100 km at 0.745 kg/L

REASON_ENGINE_TORQUE = 8
REASON_ENGINE_SPEED = 9
REASON_MOTOR_WHILE_BRAKING = 10
REASON_MOTOR_MAP = 11
REASON_MOTOR_TORQUE = 12
REASON_NAMES = {
    REASON_ENGINE_TORQUE: "engine torque above its maximum",
    REASON_ENGINE_SPEED: "engine fired below its minimum firing speed",
    REASON_MOTOR_WHILE_BRAKING: "motor driving while the wheels brake",
    REASON_MOTOR_MAP: "motor operating point outside its efficiency map",
    REASON_MOTOR_TORQUE: "motor torque above its maximum",
}


@dataclass(frozen=True)
class DpmParallelParams:
    """Parameters of DPM's parallel HEV, in SI units, and its cycle and DP problem."""

    mass_kg: float
    rolling_N: float
    aero_Ns2_per_m2: float
    wheel_radius_m: float
    gear_ratios: np.ndarray  # overall ratio crank/wheel per gear [-]
    gearbox_eff: float
    engine_speed_rad_s: np.ndarray
    engine_drag_Nm: np.ndarray
    engine_eff: np.ndarray  # indicated efficiency over engine_speed_rad_s [-]
    engine_max_torque_Nm: np.ndarray
    engine_inertia_kgm2: float
    lhv_J_per_kg: float
    min_fire_speed_rad_s: float
    motor_inertia_kgm2: float
    motor_speed_rad_s: np.ndarray
    motor_torque_abs_Nm: np.ndarray
    motor_eff_map: np.ndarray  # [speed, |torque|] [-]
    motor_max_torque_Nm: np.ndarray  # over motor_speed_rad_s
    battery_soc: np.ndarray
    battery_r_dis_ohm: np.ndarray
    battery_r_chg_ohm: np.ndarray
    battery_voc_V: np.ndarray
    battery_capacity_Ah: float
    battery_eta_chg: float
    battery_i_max_dis_A: float
    battery_i_max_chg_A: float
    speed_mps: np.ndarray  # interval-mean speed per step [m/s]
    accel_mps2: np.ndarray  # constant acceleration per step [m/s^2]
    gear: np.ndarray  # 1-based gear per step [-]
    dt_s: float
    soc_min: float
    soc_max: float
    soc0: float
    soc_final: tuple[float, float]
    penalty: float  # DPM's MyInf [kg]
    aux_power_W: float = 0.0  # electrical auxiliary load on the battery [W] (hev.m has none)

    @classmethod
    def from_reference_json(cls, path: str | Path) -> DpmParallelParams:
        d = json.loads(Path(path).read_text())
        v, e, m, b, c, p = (
            d[k] for k in ("vehicle", "engine", "motor", "battery", "cycle", "problem")
        )
        a = np.asarray
        return cls(
            mass_kg=v["mass_kg"],
            rolling_N=v["rolling_N"],
            aero_Ns2_per_m2=v["aero_Ns2_per_m2"],
            wheel_radius_m=v["wheel_radius_m"],
            gear_ratios=a(v["gear_ratios_overall"], float),
            gearbox_eff=v["gearbox_eff"],
            engine_speed_rad_s=a(e["speed_rad_s"], float),
            engine_drag_Nm=a(e["drag_torque_Nm"], float),
            engine_eff=a(e["indicated_eff"], float),
            engine_max_torque_Nm=a(e["max_torque_Nm"], float),
            engine_inertia_kgm2=e["inertia_kgm2"],
            lhv_J_per_kg=e["LHV_J_per_kg"],
            min_fire_speed_rad_s=e["min_fire_speed_rad_s"],
            motor_inertia_kgm2=m["inertia_kgm2"],
            motor_speed_rad_s=a(m["speed_rad_s"], float),
            motor_torque_abs_Nm=a(m["torque_abs_Nm"], float),
            motor_eff_map=a(m["eff_map"], float),
            motor_max_torque_Nm=a(m["max_torque_Nm"], float),
            battery_soc=a(b["soc"], float),
            battery_r_dis_ohm=a(b["R_dis_ohm"], float),
            battery_r_chg_ohm=a(b["R_chg_ohm"], float),
            battery_voc_V=a(b["Voc_V"], float),
            battery_capacity_Ah=b["capacity_Ah"],
            battery_eta_chg=b["coulombic_eff_charge"],
            battery_i_max_dis_A=b["I_max_dis_A"],
            battery_i_max_chg_A=b["I_max_chg_A"],
            speed_mps=a(c["speed_mps_interval_mean"], float),
            accel_mps2=a(c["accel_mps2_interval_const"], float),
            gear=a(c["gear"], int),
            dt_s=float(p["Ts"]),
            soc_min=p["soc_grid"][0],
            soc_max=p["soc_grid"][1],
            soc0=p["soc0"],
            soc_final=(p["soc_final"][0], p["soc_final"][1]),
            penalty=float(p["MyInf"]),
        )

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.speed_mps) * self.dt_s)


def stage_signals(p: DpmParallelParams, u: np.ndarray) -> dict[str, np.ndarray]:
    """Every per-stage, per-control quantity of hev.m, arrays of shape (N, n_u).

    Returns wg [rad/s], Ttot, Tm, Te, Tbrake [Nm], fuel_kg (per step), Pm (motor electrical
    power) [W], Pb (battery terminal power: Pm + the auxiliary load, which the battery carries
    also at standstill) [W], reason (int8 codes of REASON_NAMES, 0 = feasible).
    """
    v = p.speed_mps[:, None]
    a = p.accel_mps2[:, None]
    uu = u[None, :]
    rg = p.gear_ratios[p.gear - 1][:, None]
    wg = rg * v / p.wheel_radius_m
    dwg = rg * a / p.wheel_radius_m
    Tv = (p.rolling_N + p.aero_Ns2_per_m2 * v**2 + p.mass_kg * a) * p.wheel_radius_m
    Tg = np.where(Tv > 0, Tv / rg / p.gearbox_eff, Tv / rg * p.gearbox_eff)
    Tm0 = p.motor_inertia_kgm2 * dwg
    w_clamped = np.clip(wg, p.engine_speed_rad_s[0], p.engine_speed_rad_s[-1])
    Te0 = p.engine_inertia_kgm2 * dwg + np.interp(w_clamped, p.engine_speed_rad_s, p.engine_drag_Nm)
    Ttot = Tg + Tm0 + Te0 * (uu != 1.0)
    Tm = uu * Ttot
    Te = np.where(Ttot > 0, (1 - uu) * Ttot, 0.0)
    Tb = np.where(Ttot > 0, 0.0, (1 - uu) * Ttot)
    eta_e = interp_extrap(wg, p.engine_speed_rad_s, p.engine_eff)
    fuel = Te * wg / (eta_e * p.lhv_J_per_kg) * p.dt_s
    Te_max = interp_extrap(wg, p.engine_speed_rad_s, p.engine_max_torque_Nm)
    Tm_abs = np.abs(Tm)
    out_of_map = (Tm_abs > p.motor_torque_abs_Nm[-1]) | (wg > p.motor_speed_rad_s[-1])
    eff_m = bilinear(wg, Tm_abs, p.motor_speed_rad_s, p.motor_torque_abs_Nm, p.motor_eff_map)
    stopped = wg == 0
    eff_m = np.where(stopped, 1.0, eff_m)
    Tm_max = np.interp(wg, p.motor_speed_rad_s, p.motor_max_torque_Nm)
    Pm = np.where(Tm >= 0, wg * Tm / eff_m, wg * Tm * eff_m)

    reason = np.zeros(Ttot.shape, dtype=np.int8)
    # later assignments win: the list runs from the least to the most basic reason
    reason[Tm_abs > Tm_max] = REASON_MOTOR_TORQUE
    reason[out_of_map] = REASON_MOTOR_MAP
    reason[(Ttot < 0) & (Tm > 0)] = REASON_MOTOR_WHILE_BRAKING
    reason[(Te > 0) & (wg < p.min_fire_speed_rad_s)] = REASON_ENGINE_SPEED
    reason[Te > Te_max] = REASON_ENGINE_TORQUE
    # standing still: every u feasible, nothing moves, nothing is spent
    zero = np.broadcast_to(stopped, Ttot.shape)
    reason[zero] = 0
    Tm, Te, Tb, fuel, Pm = (np.where(zero, 0.0, q) for q in (Tm, Te, Tb, fuel, Pm))
    wg = np.broadcast_to(wg, Ttot.shape)
    return {
        "wg": wg,
        "Ttot": Ttot,
        "Tm": Tm,
        "Te": Te,
        "Tbrake": Tb,
        "fuel_kg": fuel,
        "Pm": Pm,
        "Pb": Pm + p.aux_power_W,
        "reason": reason,
    }


def build_problem(
    p: DpmParallelParams, n_soc: int = 61, n_u: int = 21
) -> tuple[TabulatedProblem, dict[str, np.ndarray]]:
    """The tabulated DP problem (fuel [kg] per step as cost) and the per-control signals."""
    if n_u % 2 == 0:
        raise ValueError("n_u must be odd so that u = 1 (engine off) is on the grid")
    u = np.linspace(-1.0, 1.0, n_u)
    u[(n_u - 1) // 2] = 0.0
    u[-1] = 1.0
    sig = stage_signals(p, u)
    n = p.speed_mps.size
    tables = StageTables(
        drive=sig["Pb"][:, None, :],
        cost=sig["fuel_kg"][:, None, :],
        reason=sig["reason"][:, None, :],
        dt_s=np.full(n, p.dt_s),
        u=u,
        reason_names=REASON_NAMES,
    )
    transition = tabulated_transition(p)
    problem = TabulatedProblem(
        grid=StateGrid(p.soc_min, p.soc_max, n_soc),
        tables=tables,
        transition=transition,
        x0=p.soc0,
    )
    return problem, sig


def to_solution(
    p: DpmParallelParams, res: DPResult, sig: dict[str, np.ndarray], solve_time_s: float
) -> Solution:
    """The shared result type; per-stage signals at row k apply to [t_k, t_k+1] (last row 0)."""
    n = res.u_index.size
    k = np.arange(n)
    j = res.u_index

    def per_stage(a: np.ndarray) -> np.ndarray:
        return np.append(a[k, j], 0.0)

    fuel_kg = float(res.stage_cost.sum())
    Te = sig["Te"][k, j]
    on = Te > 0
    starts = int(np.count_nonzero(on[1:] & ~on[:-1]) + int(on[0]))
    dist_km = p.distance_m / 1000.0
    traj = {
        "time_s": np.arange(n + 1) * p.dt_s,
        "speed_mps": np.append(p.speed_mps, 0.0),
        "soc_battery": res.x,
        "u": np.append(res.u, 0.0),
        "gear": np.append(p.gear, 0).astype(float),
        "w_crank_rad_s": per_stage(sig["wg"]),
        "fuel_g_per_s": per_stage(sig["fuel_kg"]) * 1000.0 / p.dt_s,
        "T_engine_Nm": per_stage(sig["Te"]),
        "T_motor_Nm": per_stage(sig["Tm"]),
        "T_brake_Nm": per_stage(sig["Tbrake"]),
        "P_battery_kw": per_stage(sig["Pb"]) / 1000.0,
    }
    return Solution(
        method="dp",
        status=res.status,
        fuel_l_per_100km=fuel_kg / FUEL_DENSITY_KG_PER_L / dist_km * 100.0,
        solve_time_s=solve_time_s,
        trajectories=traj,
        extra={
            "fuel_g": fuel_kg * 1000.0,
            "final_soc": float(res.x[-1]),
            "gear_shifts": 0,
            "engine_starts": starts,
            "dp_grid": [int(sig["grid_n_soc"]), int(res.u.size and sig["Pm"].shape[1])],
            "aux_power_w": p.aux_power_W,
            **diagnostics(res),
        },
        message=with_notes(f"DPM parallel HEV, DP ({res.method})", res),
    )


def solve_dpm_parallel(
    p: DpmParallelParams, n_soc: int = 61, n_u: int = 21, method: Method = "line", **kwargs
) -> Solution:
    """Build and solve DPM's example; ``kwargs`` go to :func:`hevstudy.dp.engine.solve`."""
    t0 = time.perf_counter()
    problem, sig = build_problem(p, n_soc, n_u)
    kwargs.setdefault("penalty", p.penalty)
    res = solve(problem, p.soc_final, method=method, **kwargs)
    return to_solution(p, res, {**sig, "grid_n_soc": np.asarray(n_soc)}, time.perf_counter() - t0)
