"""P2 parallel HEV (Marroquin 2016, "the P2 report") as a DP formulation with three states.

States: SOC (continuous, the engine's grid) and the discrete mode (gear g, engine e), built as
``Modes.product(gears, engine)`` (mode index ``2 g + e``, g 0-based). Controls: the gear shift
u_g in {-1, 0, +1} and the engine command u_e in {0, 1} are the mode transitions (eqs. (15c),
(15d), (15g), (15h)); the continuous control is the torque-split factor u (motor share of the
crank torque, DPM's convention), whose bounds [u_min, 1] do not depend on the state.

Per 1 s stage k (interval-mean speed, constant acceleration, from the backward wheel model):

* crank speed ``w = v / r * gamma(g)`` (4); crank torque from the wheel torque
  ``T_crs = T_w / gamma / eta_g`` if ``T_w >= 0`` else ``T_w / gamma * eta_g`` (6a), plus the
  motor's inertia, and the engine's when it is on (clutch closed);
* ``T_crs > 0``: ``T_em = u T_crs``, ``T_ice = (1 - u) T_crs`` with the engine on; with the
  engine off only ``u = 1`` is feasible (the motor takes everything, (3a));
* ``T_crs <= 0``: ``T_ice = 0``, the motor regenerates ``T_em = u T_crs`` for u in [0, 1] and the
  friction brake takes the rest (the P_BRAKE of (3b)); u < 0 is infeasible;
* engine on (e = 1): infeasible below the idle speed (89 rad/s in the report) or above the map,
  or above the full-load torque; fuel ``(T_ice + T_drag(w)) w / (eta_ind(w) LHV)`` (Willans form,
  burnt also at zero torque: a running engine idles), nothing when off;
* motor: bilinear efficiency map over speed x |torque|, ``P_em = T w / eta`` (motoring) or
  ``T w eta`` (generating), |T| below the torque curve;
* battery: terminal power ``P_b = P_em + P_aux`` (9) through the engine's
  :class:`BatteryTransition` (OCV and charge/discharge resistances over SOC, (10)-(13) with the
  current of (12) corrected to 2R, see docs/references/p2_report.md);
* cost (14): fuel [g] per stage; the gear-shift penalty beta_g per shift and the engine-start
  penalty beta_e per off -> on switch are the modes' switching costs (14) with the start penalty
  on e(t) - e(t-1) rather than on e (the report's typo).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hevstudy.dp.engine import (
    DPResult,
    Method,
    Modes,
    StageTables,
    StateGrid,
    TabulatedProblem,
    diagnostics,
    solve,
    solve_family,
    with_notes,
)
from hevstudy.dp.formulations.common import bilinear, interp_extrap, tabulated_transition
from hevstudy.errors import InfeasibleDesign
from hevstudy.results.solution import Solution

REASON_ENGINE_SPEED_LOW = 8
REASON_ENGINE_SPEED_HIGH = 9
REASON_ENGINE_TORQUE = 10
REASON_ENGINE_OFF_SPLIT = 11
REASON_MOTOR_WHILE_BRAKING = 12
REASON_MOTOR_SPEED = 13
REASON_MOTOR_TORQUE = 14
REASON_NAMES = {
    REASON_ENGINE_SPEED_LOW: "engine on below its idle speed",
    REASON_ENGINE_SPEED_HIGH: "engine on above its highest speed",
    REASON_ENGINE_TORQUE: "engine torque above its full-load curve",
    REASON_ENGINE_OFF_SPLIT: "engine off: only u = 1 (motor alone) while driving",
    REASON_MOTOR_WHILE_BRAKING: "motor driving while the wheels brake (u < 0)",
    REASON_MOTOR_SPEED: "motor speed above its map",
    REASON_MOTOR_TORQUE: "motor torque above its limit",
}


@dataclass(frozen=True)
class P2Params:
    """Parameters of the P2 HEV in SI units (fuel in grams) and of its DP problem.

    The cycle enters as the wheel demand of the backward model per stage.
    """

    wheel_torque_Nm: np.ndarray  # (N,)
    wheel_speed_rad_s: np.ndarray  # (N,), interval mean
    wheel_accel_rad_s2: np.ndarray  # (N,)
    speed_mps: np.ndarray  # (N,)
    dt_s: float
    gear_ratios: np.ndarray  # overall crank/wheel ratio per gear [-]
    gearbox_eff: float
    engine_speed_rad_s: np.ndarray
    engine_max_torque_Nm: np.ndarray
    engine_drag_Nm: np.ndarray
    engine_eff: np.ndarray  # indicated efficiency [-]
    engine_inertia_kgm2: float
    engine_idle_rad_s: float
    engine_max_rad_s: float
    lhv_J_per_kg: float
    motor_speed_rad_s: np.ndarray
    motor_torque_abs_Nm: np.ndarray
    motor_eff_map: np.ndarray  # [speed, |torque|]
    motor_max_torque_Nm: np.ndarray  # over motor_speed_rad_s
    motor_inertia_kgm2: float
    battery_soc: np.ndarray
    battery_voc_V: np.ndarray
    battery_r_dis_ohm: np.ndarray
    battery_r_chg_ohm: np.ndarray
    battery_capacity_Ah: float
    battery_eta_chg: float
    battery_i_max_dis_A: float
    battery_i_max_chg_A: float
    aux_power_W: float
    soc_min: float
    soc_max: float
    soc0: float
    soc_final: tuple[float, float]
    shift_penalty_g: float = 0.0
    start_penalty_g: float = 0.0
    u_min: float = -1.0
    penalty_g: float = 1e5
    final_soc_targets: tuple[float, ...] = field(default=())
    final_soc_tolerance: float = 5e-4  # a target t means the window [t, t + tol]: gridded
    # controls cannot hit a point
    fuel_density_kg_per_l: float = 0.745

    @property
    def n_gears(self) -> int:
        return int(self.gear_ratios.size)

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.speed_mps) * self.dt_s)


def split_grid(n_u: int, u_min: float = -1.0) -> np.ndarray:
    """Split-factor grid from u_min to 1 with 0 and 1 exactly on it (n_u points, n_u >= 3)."""
    if n_u < 3:
        raise ValueError("the split grid needs at least 3 points")
    u = np.linspace(u_min, 1.0, n_u)
    if u_min < 0:
        u[np.argmin(np.abs(u))] = 0.0
    u[-1] = 1.0
    return np.unique(u)


def modes(p: P2Params) -> Modes:
    """Gear x engine modes: adjacent shifts only (15g), costs beta_g per shift, beta_e per start."""
    g = np.arange(p.n_gears)
    dist = np.abs(g[:, None] - g[None, :])
    gears = Modes(tuple(f"g{i + 1}" for i in g), dist <= 1, p.shift_penalty_g * dist)
    engine = Modes(
        ("off", "on"), np.ones((2, 2), bool), np.array([[0.0, p.start_penalty_g], [0.0, 0.0]])
    )
    return Modes.product(gears, engine)


def stage_signals(p: P2Params, u: np.ndarray) -> dict[str, np.ndarray]:
    """Per stage, mode and control, arrays of shape (N, n_modes, n_u) (mode = 2 g + e).

    Returns w [rad/s], Tcrs, Tice, Tem, Tbrake [Nm], fuel_g (per stage), Pb (battery terminal
    power, aux included) [W], reason (int8; 0 = feasible).
    """
    n = p.wheel_torque_Nm.size
    ng = p.n_gears
    gam = p.gear_ratios[None, :, None, None]  # (1, g, 1, 1)
    e = np.array([0.0, 1.0])[None, None, :, None]  # (1, 1, e, 1)
    uu = u[None, None, None, :]
    Tw = p.wheel_torque_Nm[:, None, None, None]
    w = p.wheel_speed_rad_s[:, None, None, None] * gam  # (N, g, 1, 1)
    dw = p.wheel_accel_rad_s2[:, None, None, None] * gam
    Tg = np.where(Tw >= 0, Tw / gam / p.gearbox_eff, Tw / gam * p.gearbox_eff)
    Tcrs = Tg + p.motor_inertia_kgm2 * dw + e * p.engine_inertia_kgm2 * dw  # (N, g, e, 1)
    drive = Tcrs > 0
    Tem = uu * Tcrs
    Tice = np.where(drive, (1.0 - uu) * Tcrs, 0.0) * e
    Tbrake = np.where(drive, 0.0, (1.0 - uu) * Tcrs)
    shape = (n, ng, 2, u.size)
    Tem, Tice, Tbrake = (np.broadcast_to(a, shape).copy() for a in (Tem, Tice, Tbrake))
    wb = np.broadcast_to(w, shape)
    we = np.clip(wb, p.engine_speed_rad_s[0], p.engine_speed_rad_s[-1])
    eta_e = np.interp(we, p.engine_speed_rad_s, p.engine_eff)
    drag = np.interp(we, p.engine_speed_rad_s, p.engine_drag_Nm)
    Tmax_e = np.interp(we, p.engine_speed_rad_s, p.engine_max_torque_Nm)
    on = np.broadcast_to(e > 0, shape)
    fuel_g = np.where(on, (Tice + drag) * wb / (eta_e * p.lhv_J_per_kg) * p.dt_s * 1e3, 0.0)
    Tabs = np.abs(Tem)
    eff = bilinear(wb, Tabs, p.motor_speed_rad_s, p.motor_torque_abs_Nm, p.motor_eff_map)
    eff = np.where(wb == 0, 1.0, eff)
    Pem = np.where(Tem >= 0, Tem * wb / eff, Tem * wb * eff)
    Tmax_m = interp_extrap(wb, p.motor_speed_rad_s, p.motor_max_torque_Nm)

    reason = np.zeros(shape, np.int8)
    # later assignments win: from the least to the most basic reason
    reason[Tabs > np.minimum(Tmax_m, p.motor_torque_abs_Nm[-1]) + 1e-9] = REASON_MOTOR_TORQUE
    reason[wb > p.motor_speed_rad_s[-1]] = REASON_MOTOR_SPEED
    reason[np.broadcast_to(~drive, shape) & (np.broadcast_to(uu, shape) < 0)] = (
        REASON_MOTOR_WHILE_BRAKING
    )
    reason[np.broadcast_to(drive & (e == 0), shape) & (np.broadcast_to(uu, shape) != 1.0)] = (
        REASON_ENGINE_OFF_SPLIT
    )
    reason[on & (Tice > Tmax_e)] = REASON_ENGINE_TORQUE
    reason[on & (wb > p.engine_max_rad_s)] = REASON_ENGINE_SPEED_HIGH
    reason[on & (wb < p.engine_idle_rad_s)] = REASON_ENGINE_SPEED_LOW
    Pb = Pem + p.aux_power_W

    def r(a: np.ndarray) -> np.ndarray:  # (N, g, e, u) -> (N, mode = 2 g + e, u)
        return a.reshape(n, 2 * ng, u.size)

    return {
        "w": r(wb.copy()),
        "Tcrs": r(np.broadcast_to(Tcrs, shape).copy()),
        "Tice": r(Tice),
        "Tem": r(Tem),
        "Tbrake": r(Tbrake),
        "fuel_g": r(fuel_g),
        "Pb": r(Pb),
        "reason": r(reason),
    }


def build_problem(
    p: P2Params, n_soc: int = 201, n_u: int = 21
) -> tuple[TabulatedProblem, dict[str, np.ndarray]]:
    """The tabulated problem (cost: fuel [g] per stage) and the per-control signals."""
    u = split_grid(n_u, p.u_min)
    sig = stage_signals(p, u)
    n = p.wheel_torque_Nm.size
    tables = StageTables(
        drive=sig["Pb"],
        cost=sig["fuel_g"],
        reason=sig["reason"],
        dt_s=np.full(n, p.dt_s),
        u=u,
        reason_names=REASON_NAMES,
    )
    tr = tabulated_transition(p)
    problem = TabulatedProblem(
        grid=StateGrid(p.soc_min, p.soc_max, n_soc),
        tables=tables,
        transition=tr,
        x0=p.soc0,
        modes=modes(p),
        mode0=0,
    )
    return problem, sig


def count_switches(mode_seq: np.ndarray) -> tuple[int, int]:
    """(gear shifts, engine starts) of a mode sequence (initial mode first), mode = 2 g + e."""
    g, e = np.divmod(np.asarray(mode_seq, int), 2)
    return int(np.abs(np.diff(g)).sum()), int(np.count_nonzero((e[1:] == 1) & (e[:-1] == 0)))


def to_solution(
    p: P2Params,
    res: DPResult,
    sig: dict[str, np.ndarray],
    n_soc: int,
    solve_time_s: float,
    family: list[dict] | None = None,
) -> Solution:
    """The shared result type; row k of a per-stage signal applies to [t_k, t_k+1]; the last
    row repeats the last stage's gear and engine state and holds 0 for the flows."""
    n = res.u_index.size
    k = np.arange(n)
    m = res.mode[1:]
    j = res.u_index

    def per_stage(a: np.ndarray) -> np.ndarray:
        return np.append(a[k, m, j], 0.0)

    fuel = sig["fuel_g"][k, m, j]
    fuel_g = float(fuel.sum())
    shifts, starts = count_switches(res.mode)
    gear = np.append(m // 2 + 1, m[-1] // 2 + 1).astype(float)
    eng = np.append(m % 2, m[-1] % 2).astype(float)
    dist_km = p.distance_m / 1000.0
    traj = {
        "time_s": np.arange(n + 1) * p.dt_s,
        "speed_mps": np.append(p.speed_mps, 0.0),
        "soc_battery": res.x,
        "gear": gear,
        "engine_on": eng,
        "u": np.append(res.u, 0.0),
        "w_crank_rad_s": per_stage(sig["w"]),
        "T_crank_Nm": per_stage(sig["Tcrs"]),
        "T_engine_Nm": per_stage(sig["Tice"]),
        "T_motor_Nm": per_stage(sig["Tem"]),
        "T_brake_Nm": per_stage(sig["Tbrake"]),
        "fuel_g_per_s": np.append(fuel / p.dt_s, 0.0),
        "P_battery_kw": per_stage(sig["Pb"]) / 1000.0,
    }
    extra = {
        "fuel_g": fuel_g,
        "objective_g": float(res.total_cost),
        "final_soc": float(res.x[-1]),
        "gear_shifts": shifts,
        "engine_starts": starts,
        "initial_gear": int(res.mode[0] // 2 + 1),
        "initial_engine_on": bool(res.mode[0] % 2),
        "dp_grid": [int(n_soc), int(sig["Pb"].shape[2]), int(sig["Pb"].shape[1])],
        **diagnostics(res),
    }
    if family is not None:
        extra["family"] = family
    return Solution(
        method="dp",
        status=res.status,
        fuel_l_per_100km=fuel_g / 1000.0 / p.fuel_density_kg_per_l / dist_km * 100.0,
        solve_time_s=solve_time_s,
        trajectories=traj,
        extra=extra,
        message=with_notes(f"P2 parallel HEV (SOC x gear x engine), DP ({res.method})", res),
    )


def solve_family_fuel(
    p: P2Params, problem: TabulatedProblem, sig: dict[str, np.ndarray], method: Method, **kwargs
) -> list[dict]:
    """Fuel per final-SOC target (the report's "all final SOC targets at once"), one solve per
    target sharing the stage tables (``engine.solve_family``); an unreachable target gets
    ``fuel_g = None`` and the reason."""
    tol = p.final_soc_tolerance
    out: list[dict] = []
    feasible_t, windows = [], []
    for t in p.final_soc_targets:
        if not (p.soc_min <= t <= p.soc_max):
            out.append({"final_soc": t, "fuel_g": None, "status": "outside the SOC window"})
            continue
        feasible_t.append(t)
        windows.append((t, min(t + tol, p.soc_max)))
    results: list[DPResult | str] = []
    try:
        results = list(solve_family(problem, windows, method=method, **kwargs))
    except InfeasibleDesign:
        # one unreachable target: solve them one by one to keep the others
        for w in windows:
            try:
                results.append(solve(problem, w, method=method, **kwargs))
            except InfeasibleDesign as exc:
                results.append(str(exc))
    n = p.wheel_torque_Nm.size
    for t, r in zip(feasible_t, results):
        if isinstance(r, str):
            out.append({"final_soc": t, "fuel_g": None, "status": "infeasible", "message": r})
            continue
        fuel = float(sig["fuel_g"][np.arange(n), r.mode[1:], r.u_index].sum())
        shifts, starts = count_switches(r.mode)
        entry = {
            "final_soc": t,
            "fuel_g": fuel,
            "status": r.status,
            "reached_soc": float(r.x[-1]),
            "gear_shifts": shifts,
            "engine_starts": starts,
        }
        if r.notes:
            entry["message"] = "; ".join(r.notes)
        out.append(entry)
    return sorted(out, key=lambda d: d["final_soc"])


def solve_p2(
    p: P2Params, n_soc: int = 201, n_u: int = 21, method: Method = "line", **kwargs
) -> Solution:
    """Build and solve; with ``p.final_soc_targets`` also the family of final SOC targets.
    ``kwargs`` go to :func:`hevstudy.dp.engine.solve`."""
    t0 = time.perf_counter()
    problem, sig = build_problem(p, n_soc, n_u)
    kwargs.setdefault("penalty", p.penalty_g)
    res = solve(problem, p.soc_final, method=method, **kwargs)
    family = solve_family_fuel(p, problem, sig, method, **kwargs) if p.final_soc_targets else None
    return to_solution(p, res, sig, n_soc, time.perf_counter() - t0, family)
