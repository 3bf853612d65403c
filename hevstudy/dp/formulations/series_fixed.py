"""DP on the convex series model with fixed sizes and a fixed engine schedule (the cross-check).

The same physics as ``hevstudy.convex`` with every relaxed equality taken as an equality:
wheel power -> final drive (constant efficiency) -> motor (quadratic loss per speed, eq. 45, plus
rotor inertia) -> electric bus, fed by the engine-generator unit (quadratic loss, eq. 46) and
one constant-OCV battery (loss R P_s^2 / (n0 u0^2), eq. 16 with C infinite). State: the battery
energy [kWh]; control: the EGU output as a fraction of its rating (only 0 while the schedule
has the engine off). Regeneration is taken up to the motor's generating limit, the rest goes to
the friction brake, as the relaxation does when the battery window is not active.
"""

from __future__ import annotations

import time

import numpy as np

from hevstudy.dp.engine import AdditiveTransition, StageTables, StateGrid, TabulatedProblem, solve
from hevstudy.errors import ConfigError
from hevstudy.powertrain.problem import Buffer, EngineGenerator, Machine, Problem
from hevstudy.results.solution import Solution

KW = 1e3
REASON_ENGINE_OFF = 8
REASON_BATTERY = 9
REASON_MOTOR = 10
REASON_NAMES = {
    REASON_ENGINE_OFF: "engine-generator unit off by the schedule",
    REASON_BATTERY: "battery cannot deliver the terminal power (P_t > n u0^2 / (4 R))",
    REASON_MOTOR: "motor power above its limit",
}


def _check(p: Problem) -> EngineGenerator:
    """The problem's EGU, after checking the problem is one the cross-check takes."""
    if p.engine is None or p.engine.on is None:
        raise ConfigError(
            "the cross-check needs an EGU with a fixed schedule (engine.on)", path="engine.on"
        )
    if len(p.buffers) != 1 or np.isfinite(p.buffers[0].cell_capacitance_f):
        raise ConfigError("the cross-check takes one constant-OCV battery", path="buffers")
    sized: list[tuple[str, Machine | EngineGenerator | Buffer]] = [
        ("motor", p.motor),
        ("engine", p.engine),
        (p.buffers[0].name, p.buffers[0]),
    ]
    for name, c in sized:
        if not c.scale.fixed:
            raise ConfigError("sizes must be fixed", path=f"{name}.scale")
    if p.charger is not None and np.any(p.charger.available):
        raise ConfigError("no grid charging in the cross-check", path="charger")
    return p.engine


def motor_electric_power_w(p: Problem) -> np.ndarray:
    """Electrical power the motor draws on each interval [W], brake taking what it cannot absorb."""
    d, mot = p.demand, p.motor
    s_m = mot.scale.lower
    mass = d.mass_fixed_kg + sum(
        c.mass_kg_fixed + c.mass_kg_per_scale * c.scale.lower
        for c in (p.motor, p.engine, *p.buffers)
        if c is not None
    )
    p_wheel = d.wheel_power_w(mass)
    eta = p.final_drive_efficiency
    p_mm = np.where(p_wheel > 0, p_wheel / eta, p_wheel * eta)
    p_mm = np.maximum(p_mm, mot.power_min_w * s_m)
    if np.any(p_mm > mot.power_max_w * s_m * (1 + 1e-9)):
        raise ConfigError("the motor cannot drive the cycle", path="motor.power_max_w")
    loss = mot.loss_a0_w * s_m + mot.loss_a1 * p_mm + mot.loss_a2_per_w * p_mm**2 / s_m
    if mot.two_branch:
        loss = mot.loss_w(p_mm, s_m)
    inertia = (mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * s_m) * mot.kinetic_rate_rad2_s3
    return p_mm + loss + inertia


def build_problem(p: Problem, n_x: int, n_u: int) -> tuple[TabulatedProblem, dict[str, np.ndarray]]:
    """The tabulated DP problem: cost = fuel energy per stage [kWh], state = battery energy [kWh]."""
    eg, b = _check(p), p.buffers[0]
    s_g, s_b = eg.scale.lower, b.scale.lower
    n_cells = b.n_cells * s_b
    k = b.cell_resistance_ohm / (n_cells * b.cell_u0_v**2)  # L = k P_s^2 [1/W]
    dt = p.demand.dt_s
    p_me = motor_electric_power_w(p) + p.auxiliary_power_w  # what the bus must supply [W]
    u = np.linspace(0.0, 1.0, n_u)
    p_ge = u[None, :] * eg.power_max_w * s_g
    p_ge = np.where(u[None, :] > 0, np.maximum(p_ge, eg.power_min_w * s_g), 0.0)
    on = np.asarray(eg.on, bool)[:, None]
    p_t = p_me[:, None] - p_ge  # battery terminal power [W]
    disc = 1.0 - 4.0 * k * p_t
    p_s = (1.0 - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * k)  # P_t = P_s - k P_s^2
    fuel_w = np.where(
        p_ge > 0,
        p_ge + eg.loss_a0_w * s_g + eg.loss_a1 * p_ge + eg.loss_a2_per_w * p_ge**2 / s_g,
        0.0,
    )
    fuel_w = np.where(on, np.where(u[None, :] == 0, eg.loss_a0_w * s_g, fuel_w), 0.0)
    reason = np.zeros(p_t.shape, np.int8)
    reason[np.broadcast_to(~on & (u[None, :] > 0), p_t.shape)] = REASON_ENGINE_OFF
    reason[(disc < 0) & (reason == 0)] = REASON_BATTERY
    drive = -p_s * dt[:, None] / 3.6e6  # energy change [kWh]
    cost = fuel_w * dt[:, None] / 3.6e6  # fuel energy [kWh]
    tables = StageTables(
        drive=drive[:, None, :],
        cost=cost[:, None, :],
        reason=reason[:, None, :],
        dt_s=dt.copy(),
        u=u,
        reason_names=REASON_NAMES,
    )
    e_lo = n_cells * b.cell_energy_min_j / 3.6e6
    e_hi = n_cells * b.cell_energy_max_j / 3.6e6
    x0 = 0.5 * (e_lo + e_hi)
    problem = TabulatedProblem(
        grid=StateGrid(e_lo, e_hi, n_x), tables=tables, transition=AdditiveTransition(), x0=x0
    )
    shape = p_t.shape
    return problem, {
        "p_ge_w": np.broadcast_to(p_ge, shape),
        "p_s_w": p_s,
        "fuel_w": fuel_w,
        "p_me_w": p_me,
    }


def solve_series_fixed(p: Problem, n_x: int = 401, n_u: int = 101) -> Solution:
    """Fuel-optimal energy management of the fixed design; costs per 100 km as the convex side."""
    t0 = time.perf_counter()
    problem, sig = build_problem(p, n_x, n_u)
    x0 = problem.x0
    step = problem.grid.step
    # final energy in [E0, E0 + one grid step]: charge-sustaining, never below the start; a
    # window, not a point, because gridded controls cannot hit a point
    res = solve(problem, (x0, x0 + step), method="line", grid_mode="fixed")
    fuel_kwh = float(res.stage_cost.sum())
    eco = p.economy
    km100 = p.demand.distance_m / 1e5
    fuel_l = fuel_kwh * 3.6e6 / eco.fuel_energy_j_per_l
    op = fuel_l * eco.fuel_eur_per_l / km100
    n = res.u_index.size
    kk = np.arange(n)
    traj = {
        "time_s": np.append(p.demand.time_s, p.demand.time_s[-1] + p.demand.dt_s[-1]),
        "E_battery_kwh": res.x,
        "P_egu_kw": np.append(sig["p_ge_w"][kk, res.u_index] / KW, 0.0),
        "P_fuel_kw": np.append(sig["fuel_w"][kk, res.u_index] / KW, 0.0),
    }
    return Solution(
        method="dp",
        status=res.status,
        message="; ".join(res.notes),
        costs_eur_per_100km={"operational": op, "component": 0.0, "total": op},
        fuel_l_per_100km=fuel_l / km100,
        solve_time_s=time.perf_counter() - t0,
        trajectories=traj,
        extra={
            "fuel_kwh": fuel_kwh,
            "final_energy_kwh": float(res.x[-1]),
            "dp_grid": [n_x, n_u],
            "dp_evals": res.evals,
        },
    )
