"""A series HEV on WLTC class 3 as a one-state DP formulation (SOC; control: genset power share).

Parameters: ``tests/data/shev_wltc3.json`` (fmiretti/ddp-shev, MIT, the 'base' experiment).
Model, per 1 s stage k = 0..N-1 with the cycle's speed v_k and acceleration a_k at sample k:

* road load ``F = f0 + f1 v + f2 v^2 + m a`` [N]; motor speed ``w = v fd / r_w`` [rad/s] and
  torque ``T = F r_w / fd`` [Nm]; when braking (T < 0) the motor takes ``brake_factor * T``
  and the friction brake the rest (our reading of ``brake_factor``);
* motor efficiency ``eta(w, T)`` bilinear with linear extrapolation over the map; electrical
  power ``P_m = T w / eta`` (T >= 0) or ``T w eta`` (T < 0) [W];
* genset: ``P_g = u P_g,max``, fuel ``c0 u^2 + c1 u + c2`` [g/s], burnt even at u = 0;
* battery power ``P_b = P_m + P_aux - P_g`` (``aux_power_W``, 0 in the reference);
  one resistance for charge and discharge, no current limit.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hevstudy.dp.engine import (
    BatteryTransition,
    Method,
    StageTables,
    StateGrid,
    TabulatedProblem,
    diagnostics,
    solve,
    with_notes,
)
from hevstudy.dp.formulations.common import bilinear
from hevstudy.dp.formulations.dpm_parallel import FUEL_DENSITY_KG_PER_L
from hevstudy.results.solution import Solution


@dataclass(frozen=True)
class ShevParams:
    """Series HEV parameters (SI units, fuel in grams) and its DP problem."""

    mass_kg: float
    f0_N: float
    f1_N_per_mps: float
    f2_N_per_mps2: float
    wheel_radius_m: float
    final_drive: float
    brake_factor: float
    motor_speed_rad_s: np.ndarray
    motor_torque_Nm: np.ndarray
    motor_eff: np.ndarray  # [speed, torque] [-]
    genset_max_power_W: float
    fuel_poly_g_per_s: np.ndarray  # c0, c1, c2 (descending powers of u)
    battery_capacity_Ah: float
    battery_r_ohm: float
    battery_ocv_soc: np.ndarray
    battery_ocv_V: np.ndarray
    speed_mps: np.ndarray  # per stage [m/s]
    accel_mps2: np.ndarray  # per stage [m/s^2]
    dt_s: float
    soc_min: float
    soc_max: float
    soc0: float
    soc_final: tuple[float, float]
    penalty: float  # [g]
    aux_power_W: float = 0.0  # electrical auxiliary load on the battery [W]

    @classmethod
    def from_reference_json(cls, path: str | Path) -> ShevParams:
        d = json.loads(Path(path).read_text())
        v, m, g, b, c, p = (
            d[k] for k in ("vehicle", "motor", "genset", "battery", "cycle", "problem")
        )
        a = np.asarray
        n = int(p["stages"])
        return cls(
            mass_kg=v["mass_kg"],
            f0_N=v["f0_N"],
            f1_N_per_mps=v["f1_N_per_mps"],
            f2_N_per_mps2=v["f2_N_per_mps2"],
            wheel_radius_m=v["wheel_radius_m"],
            final_drive=v["final_drive"],
            brake_factor=m["brake_factor"],
            motor_speed_rad_s=a(m["eff_speed_rad_s"], float),
            motor_torque_Nm=a(m["eff_torque_Nm"], float),
            motor_eff=a(m["eff_values"], float),
            genset_max_power_W=g["max_elec_power_W"],
            fuel_poly_g_per_s=a(g["fuel_poly_g_per_s_desc"], float),
            battery_capacity_Ah=b["capacity_Ah"],
            battery_r_ohm=b["R_ohm_at_20C"],
            battery_ocv_soc=a(b["ocv_soc"], float),
            battery_ocv_V=a(b["ocv_V"], float),
            speed_mps=a(c["speed_mps"], float)[:n],
            accel_mps2=a(c["accel_mps2"], float)[:n],
            dt_s=float(p["dt_s"]),
            soc_min=0.4,
            soc_max=0.8,
            soc0=p["soc0"],
            soc_final=(p["soc_final"][0], p["soc_final"][1]),
            penalty=1e6,
        )


def motor_power(p: ShevParams) -> np.ndarray:
    """Electrical power of the traction motor per stage [W] (module docstring)."""
    v, a = p.speed_mps, p.accel_mps2
    F = p.f0_N + p.f1_N_per_mps * v + p.f2_N_per_mps2 * v**2 + p.mass_kg * a
    w = v * p.final_drive / p.wheel_radius_m
    T = F * p.wheel_radius_m / p.final_drive
    T = np.where(T < 0, p.brake_factor * T, T)
    eta = bilinear(w, T, p.motor_speed_rad_s, p.motor_torque_Nm, p.motor_eff, extrapolate=True)
    return np.where(T >= 0, T * w / eta, T * w * eta)


def build_problem(p: ShevParams, n_soc: int = 801, n_u: int = 81) -> TabulatedProblem:
    """Tabulated problem: cost = fuel [g] per stage, drive = battery power [W]."""
    u = np.linspace(0.0, 1.0, n_u)
    n = p.speed_mps.size
    Pm = motor_power(p)
    Pb = Pm[:, None] + p.aux_power_W - u[None, :] * p.genset_max_power_W
    fuel = np.polyval(p.fuel_poly_g_per_s, u) * p.dt_s
    tables = StageTables(
        drive=Pb[:, None, :],
        cost=np.broadcast_to(fuel, (n, n_u))[:, None, :].copy(),
        reason=np.zeros((n, 1, n_u), np.int8),
        dt_s=np.full(n, p.dt_s),
        u=u,
    )
    r = np.full(p.battery_ocv_soc.size, p.battery_r_ohm)
    tr = BatteryTransition(
        soc=p.battery_ocv_soc,
        voc_V=p.battery_ocv_V,
        r_dis_ohm=r,
        r_chg_ohm=r,
        capacity_As=p.battery_capacity_Ah * 3600.0,
    )
    return TabulatedProblem(
        grid=StateGrid(p.soc_min, p.soc_max, n_soc), tables=tables, transition=tr, x0=p.soc0
    )


def solve_shev(
    p: ShevParams, n_soc: int = 801, n_u: int = 81, method: Method = "line", **kwargs
) -> Solution:
    """Build and solve; ``kwargs`` go to :func:`hevstudy.dp.engine.solve`."""
    t0 = time.perf_counter()
    problem = build_problem(p, n_soc, n_u)
    kwargs.setdefault("penalty", p.penalty)
    res = solve(problem, p.soc_final, method=method, **kwargs)
    n = res.u.size
    fuel_g = float(res.stage_cost.sum())
    dist_km = float(np.sum(p.speed_mps) * p.dt_s) / 1000.0
    Pb = problem.tables.drive[np.arange(n), 0, res.u_index]
    traj = {
        "time_s": np.arange(n + 1) * p.dt_s,
        "speed_mps": np.append(p.speed_mps, 0.0),
        "soc_battery": res.x,
        "u": np.append(res.u, 0.0),
        "fuel_g_per_s": np.append(res.stage_cost / p.dt_s, 0.0),
        "P_genset_kw": np.append(res.u * p.genset_max_power_W / 1000.0, 0.0),
        "P_battery_kw": np.append(Pb / 1000.0, 0.0),
    }
    return Solution(
        method="dp",
        status=res.status,
        fuel_l_per_100km=fuel_g / 1000.0 / FUEL_DENSITY_KG_PER_L / dist_km * 100.0,
        solve_time_s=time.perf_counter() - t0,
        trajectories=traj,
        extra={
            "fuel_g": fuel_g,
            "final_soc": float(res.x[-1]),
            "gear_shifts": 0,
            "engine_starts": 0,
            "dp_grid": [n_soc, n_u],
            **diagnostics(res),
        },
        message=with_notes("series HEV on WLTC3, DP (genset always on)", res),
    )


__all__ = ["ShevParams", "build_problem", "motor_power", "solve_shev"]
