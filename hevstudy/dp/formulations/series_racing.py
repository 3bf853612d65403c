"""Series racing HEV (Asus et al. 2013, the Noao car at Magny-Cours) as a one-state DP.

State: SOC (4), (13). Control: the engine-generator (EGU) electrical power P_EG on a grid from 0
(off) to P_EG,max (9); the EGU runs on its optimal operating line, so its fuel power is a
function of P_EG alone (Sec. 2.1.2). Per 1 s stage k, with the wheel power P_w of the backward
model (1) (equivalent mass m_v + m_r, m_r from eq. (2)):

* the power request at the motor's electrical side (8): ``P_req = P_w / (eta_trans eta_EM)``
  when driving, ``max(P_w eta_trans eta_EM, -P_regen,max)`` when braking (the friction brake takes
  the rest; eq. (1) is written for driving only, the braking side is assumed);
* the battery's terminal power ``P_ESS = P_req - P_EG + P_aux`` (8), (10);
* the pack (3), (5)-(7): OCV of eq. (5) per cell times n_cell, one resistance, through the
  engine's :class:`BatteryTransition`. SOC counts charge (Q = C_t / V_nom); the paper's (4)
  counts terminal energy against C_t, which differs by the OCV's variation (+-5 % over the
  window) and by the internal losses (< 1 %);
* cost: fuel [g] per stage, ``P_fuel(P_EG) dt / LHV`` (the aim of (11): with the final SOC
  fixed, minimising fuel energy and minimising fuel + battery energy give the same optimum).

The results are also given as the paper's Table 2 (sums in MJ = MWs): see :func:`racing_table`.
A rule-based baseline (:mod:`hevstudy.powertrain.rules`) runs on the same request.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.dp.engine import (
    BatteryTransition,
    DPResult,
    Method,
    StageTables,
    StateGrid,
    TabulatedProblem,
    diagnostics,
    solve,
    with_notes,
)
from hevstudy.errors import InfeasibleDesign
from hevstudy.powertrain import rules
from hevstudy.results.solution import Solution

REASON_EGU_MIN_POWER = 8
REASON_NAMES = {REASON_EGU_MIN_POWER: "EGU power between 0 and its lowest operating power"}


@dataclass(frozen=True)
class RacingParams:
    """Parameters of the series racing HEV (SI units) and of its DP problem."""

    wheel_power_W: np.ndarray  # (N,)
    speed_mps: np.ndarray  # (N,)
    dt_s: float
    eta_trans: float
    eta_em: float
    em_max_power_W: float  # mechanical, driving
    em_max_regen_W: float  # electrical, braking
    egu_max_power_W: float
    egu_min_power_W: float
    egu_fuel_W: Callable[[np.ndarray], np.ndarray]
    egu_fuel_desc: str
    lhv_J_per_kg: float
    battery_soc: np.ndarray
    battery_voc_V: np.ndarray  # pack
    battery_r_ohm: float  # pack
    battery_capacity_Ah: float
    battery_i_max_dis_A: float
    battery_i_max_chg_A: float
    aux_power_W: float
    soc_min: float
    soc_max: float
    soc0: float
    soc_final: tuple[float, float]
    penalty_g: float = 1e6
    start_penalty_g: float = 0.0
    laps: int = 4
    target_laps: float | None = None
    endurance_soc_floor: float = 0.3
    endurance_soc_start: float = 0.9
    rule: dict = field(default_factory=dict)
    rule_kind: str = "power_follower"
    other_rules: dict = field(default_factory=dict)  # more baselines: {kind: settings}
    fuel_density_kg_per_l: float = 0.745
    final_soc_tolerance: float = 5e-4  # width of the window [t, t + tol] for a target t

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.speed_mps) * self.dt_s)

    def target_window(self, t: float) -> tuple[float, float]:
        """Final window for a target t: [t, t + tol] (a point window cannot be met exactly
        with a gridded control), clipped to the SOC bounds."""
        lo = min(max(t, self.soc_min), self.soc_max)
        return lo, min(lo + self.final_soc_tolerance, self.soc_max)

    @property
    def n(self) -> int:
        return int(self.wheel_power_W.size)

    def battery(self) -> rules.SeriesBattery:
        return rules.SeriesBattery(
            soc=self.battery_soc,
            voc_V=self.battery_voc_V,
            r_ohm=self.battery_r_ohm,
            capacity_As=self.battery_capacity_Ah * 3600.0,
            soc_min=self.soc_min,
            soc_max=self.soc_max,
            i_max_dis_A=self.battery_i_max_dis_A,
            i_max_chg_A=self.battery_i_max_chg_A,
        )


def power_request(p: RacingParams) -> np.ndarray:
    """Electrical power needed at the motor per stage [W] (eqs. (1), (8); braking assumed)."""
    eta = p.eta_trans * p.eta_em
    pw = p.wheel_power_W
    mech = pw / p.eta_trans
    if np.any(mech > p.em_max_power_W * (1 + 1e-9)):
        k = int(np.argmax(mech > p.em_max_power_W))
        raise InfeasibleDesign(
            f"stage {k}: the cycle needs {mech[k] / 1e3:.1f} kW at the motor shaft, above its "
            f"{p.em_max_power_W / 1e3:.0f} kW",
            hint="check the cycle or the motor's power",
        )
    return np.where(pw > 0, pw / eta, np.maximum(pw * eta, -p.em_max_regen_W))


def egu_grid(p: RacingParams, n_u: int) -> np.ndarray:
    """EGU powers 0 .. P_max, n_u points (0 = off) [W]."""
    if n_u < 2:
        raise ValueError("the EGU grid needs at least 2 points (off and full power)")
    return np.linspace(0.0, p.egu_max_power_W, n_u)


def transition(p: RacingParams) -> BatteryTransition:
    r = np.full(p.battery_soc.size, p.battery_r_ohm)
    return BatteryTransition(
        soc=p.battery_soc,
        voc_V=p.battery_voc_V,
        r_dis_ohm=r,
        r_chg_ohm=r,
        capacity_As=p.battery_capacity_Ah * 3600.0,
        i_max_dis_A=p.battery_i_max_dis_A,
        i_max_chg_A=p.battery_i_max_chg_A,
    )


def build_problem(
    p: RacingParams, n_soc: int = 401, n_u: int = 11, soc0: float | None = None
) -> tuple[TabulatedProblem, np.ndarray, np.ndarray]:
    """Tabulated problem (cost: fuel [g] per stage; drive: battery terminal power [W]),
    the EGU grid [W] and the power request [W]."""
    if p.start_penalty_g > 0:
        raise ValueError(
            "the series_racing formulation has no EGU start penalty (the paper "
            "neglects EG dynamics); set start_penalty_g to 0"
        )
    u = egu_grid(p, n_u)
    preq = power_request(p)
    n = p.n
    fuel_g = p.egu_fuel_W(u) * p.dt_s / p.lhv_J_per_kg * 1e3
    reason = np.zeros((n, 1, u.size), np.int8)
    reason[:, 0, (u > 0) & (u < p.egu_min_power_W)] = REASON_EGU_MIN_POWER
    tables = StageTables(
        drive=(preq[:, None] + p.aux_power_W - u[None, :])[:, None, :],
        cost=np.broadcast_to(fuel_g, (n, u.size))[:, None, :].copy(),
        reason=reason,
        dt_s=np.full(n, p.dt_s),
        u=u,
        reason_names=REASON_NAMES,
    )
    problem = TabulatedProblem(
        grid=StateGrid(p.soc_min, p.soc_max, n_soc),
        tables=tables,
        transition=transition(p),
        x0=p.soc0 if soc0 is None else soc0,
    )
    return problem, u, preq


def battery_flows(
    p: RacingParams, soc: np.ndarray, p_ess: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(current [A], internal power Voc*I [W]) per stage from the SOC at its start."""
    b = p.battery()
    i, voc = b.current(soc[:-1], p_ess)
    return i, voc * i


def racing_table(
    p: RacingParams, preq: np.ndarray, p_egu: np.ndarray, soc: np.ndarray
) -> dict[str, float | None]:
    """The paper's Table 2 for one run. Sums are in MJ (= MWs with 1 s steps), signed.

    sum_requested_power = sum P_req dt (8); sum_generator_power = sum P_EG dt;
    sum_fuel_power = sum P_fuel dt; mean_generator_efficiency = sum P_EG / sum P_fuel;
    fuel_kg = sum P_fuel / LHV; sum_buffer_power = sum P_ESS dt (battery terminal);
    sum_battery_power = sum Voc I dt (internal); mean_buffer_efficiency = P_ESS / P_bat sums
    (the paper's eta_ESS); system_efficiency = sum P_req / (sum P_fuel + sum P_bat).
    """
    dt = p.dt_s
    p_ess = preq + p.aux_power_W - p_egu
    _, p_bat = battery_flows(p, soc, p_ess)
    fuel_w = p.egu_fuel_W(p_egu)
    s_req = float(np.sum(preq) * dt / 1e6)
    s_eg = float(np.sum(p_egu) * dt / 1e6)
    s_fuel = float(np.sum(fuel_w) * dt / 1e6)
    s_ess = float(np.sum(p_ess) * dt / 1e6)
    s_bat = float(np.sum(p_bat) * dt / 1e6)
    return {
        "soc_initial": float(soc[0]),
        "soc_final": float(soc[-1]),
        "sum_requested_power_mj": s_req,
        "sum_generator_power_mj": s_eg,
        "sum_fuel_power_mj": s_fuel,
        "mean_generator_efficiency": s_eg / s_fuel if s_fuel > 0 else None,
        "fuel_kg": s_fuel * 1e6 / p.lhv_J_per_kg,
        "sum_buffer_power_mj": s_ess,
        "sum_battery_power_mj": s_bat,
        "mean_buffer_efficiency": s_ess / s_bat if s_bat != 0 else None,
        "system_efficiency": s_req / (s_fuel + s_bat) if (s_fuel + s_bat) > 0 else None,
        "egu_on_s": float(np.count_nonzero(p_egu > 0) * dt),
    }


def laps_reached(p: RacingParams, delta_soc: float) -> float | None:
    """Laps the car runs from endurance_soc_start to endurance_soc_floor at this cycle's SOC
    drop per ``p.laps`` laps, assuming a constant depletion (the paper's Sec. 3.3 rule)."""
    if delta_soc <= 0:
        return None  # charge-sustaining or charging: unlimited by the battery
    return (p.endurance_soc_start - p.endurance_soc_floor) / delta_soc * p.laps


def rule_based_run(
    p: RacingParams,
    preq: np.ndarray,
    grid_W: np.ndarray,
    soc0: float | np.ndarray | None = None,
    kind: str | None = None,
    settings: dict | None = None,
) -> rules.RuleRun:
    """A rule-based baseline (default ``p.rule_kind`` with ``p.rule``) on the request."""
    ctrl = rules.make_controller(kind or p.rule_kind, p.rule if settings is None else settings)
    return rules.simulate_series(
        preq,
        p.dt_s,
        p.soc0 if soc0 is None else soc0,
        p.battery(),
        ctrl,
        grid_W,
        aux_W=p.aux_power_W,
    )


def _dp(p: RacingParams, problem: TabulatedProblem, window, method, **kw) -> DPResult:
    kw.setdefault("penalty", p.penalty_g)
    return solve(problem, window, method=method, **kw)


def _table_of(p: RacingParams, res: DPResult, preq: np.ndarray) -> dict[str, Any]:
    return racing_table(p, preq, res.u, res.x)


def endurance(
    p: RacingParams, problem: TabulatedProblem, preq: np.ndarray, method: Method, reach_hi: float
) -> dict:
    """Which final SOC lets the car run ``p.target_laps`` laps (SOC window start -> floor,
    constant depletion), the DP run with that final SOC, and the laps it reaches. If that
    final SOC is above the highest reachable one, the DP runs to the highest reachable one."""
    if p.target_laps is None:
        raise ValueError("endurance() needs p.target_laps")
    target = float(p.target_laps)
    window = p.endurance_soc_start - p.endurance_soc_floor
    needed = p.soc0 - window * p.laps / target
    out: dict = {
        "target_laps": target,
        "final_soc_needed": needed,
        "soc_window_for_laps": [p.endurance_soc_start, p.endurance_soc_floor],
        "highest_reachable_final_soc": reach_hi,
    }
    final = needed
    if needed > reach_hi:
        final = reach_hi - p.final_soc_tolerance
        out["feasible"] = False
    else:
        out["feasible"] = True
    try:
        res = _dp(p, problem, p.target_window(final), method)
    except InfeasibleDesign as exc:
        out.update({"feasible": False, "message": str(exc)})
        return out
    tab = _table_of(p, res, preq)
    out.update(
        {
            "dp_status": res.status,
            "final_soc": float(res.x[-1]),
            "laps_reached": laps_reached(p, p.soc0 - float(res.x[-1])),
            "table": tab,
        }
    )
    return out


def _baseline(
    p: RacingParams,
    problem: TabulatedProblem,
    preq: np.ndarray,
    run: rules.RuleRun,
    kind: str,
    settings: dict,
    method: Method,
) -> dict:
    """The table of one rule-based run, and the DP at that run's own final SOC."""
    rb: dict[str, Any] = racing_table(p, preq, run.p_egu_W[0], run.soc[0])
    rb["controller"] = kind
    rb["settings"] = settings
    rb["feasible"] = bool(run.feasible[0])
    rb["laps_reached"] = laps_reached(p, p.soc0 - rb["soc_final"])
    rb["fuel_g"] = rb["fuel_kg"] * 1e3
    # DP at the baseline's own final SOC (or just above it): the like-for-like comparison
    try:
        same = _dp(p, problem, p.target_window(rb["soc_final"]), method)
        st = _table_of(p, same, preq)
        st["dp_status"] = same.status
        rb["dp_same_final_soc"] = st
        rb["dp_fuel_saving"] = 1.0 - st["fuel_kg"] / rb["fuel_kg"] if rb["fuel_kg"] else None
    except InfeasibleDesign as exc:
        rb["dp_same_final_soc"] = None
        rb["dp_same_final_soc_message"] = str(exc)
    return rb


def solve_series_racing(
    p: RacingParams,
    n_soc: int = 401,
    n_u: int = 11,
    method: Method = "line",
    rule_based: bool = False,
) -> Solution:
    """DP on the cycle to ``p.soc_final``; with ``rule_based`` the baseline and the DP at the
    baseline's final SOC; with ``p.target_laps`` the endurance question."""
    t0 = time.perf_counter()
    problem, grid_W, preq = build_problem(p, n_soc, n_u)
    res = _dp(p, problem, p.soc_final, method)
    t_dp = time.perf_counter() - t0
    table = _table_of(p, res, preq)
    n = p.n
    fuel_g = float(res.stage_cost.sum())
    p_ess = preq + p.aux_power_W - res.u
    cur, p_bat = battery_flows(p, res.x, p_ess)
    starts = int(np.count_nonzero((res.u[1:] > 0) & (res.u[:-1] == 0)) + int(res.u[0] > 0))
    traj = {
        "time_s": np.arange(n + 1) * p.dt_s,
        "speed_mps": np.append(p.speed_mps, 0.0),
        "soc_battery": res.x,
        "P_request_kw": np.append(preq, 0.0) / 1e3,
        "P_egu_kw": np.append(res.u, 0.0) / 1e3,
        "P_buffer_kw": np.append(p_ess, 0.0) / 1e3,
        "P_battery_internal_kw": np.append(p_bat, 0.0) / 1e3,
        "I_battery_a": np.append(cur, 0.0),
        "fuel_g_per_s": np.append(res.stage_cost / p.dt_s, 0.0),
    }
    extra: dict = {
        "fuel_g": fuel_g,
        "final_soc": float(res.x[-1]),
        "gear_shifts": 0,
        "engine_starts": starts,
        "table_units": "sums in MJ (= MWs at 1 s steps), signed (regeneration counts negative)",
        **table,
        "laps": p.laps,
        "laps_reached": laps_reached(p, p.soc0 - float(res.x[-1])),
        "egu_fuel_model": p.egu_fuel_desc,
        "dp_grid": [int(n_soc), int(grid_W.size)],
        "dp_solve_s": t_dp,
        **diagnostics(res),
        "highest_reachable_final_soc": float(res.reach[1][-1]),
        "lowest_reachable_final_soc": float(res.reach[0][-1]),
    }
    if rule_based:
        run = rule_based_run(p, preq, grid_W)
        rb = _baseline(p, problem, preq, run, p.rule_kind, p.rule, method)
        others = {}
        for kind, settings in p.other_rules.items():
            r2 = rule_based_run(p, preq, grid_W, kind=kind, settings=dict(settings))
            others[kind] = _baseline(p, problem, preq, r2, kind, dict(settings), method)
        if others:
            rb["others"] = others
        extra["rule_based"] = rb
        traj["P_egu_rule_kw"] = np.append(run.p_egu_W[0], 0.0) / 1e3
        traj["soc_rule"] = run.soc[0]
    if p.target_laps is not None:
        extra["endurance"] = endurance(p, problem, preq, method, float(res.reach[1][-1]))
    return Solution(
        method="dp",
        status=res.status,
        fuel_l_per_100km=fuel_g / 1000.0 / p.fuel_density_kg_per_l / (p.distance_m / 1e5),
        solve_time_s=time.perf_counter() - t0,
        trajectories=traj,
        extra=extra,
        message=with_notes("series racing HEV (SOC; EGU power), DP (" + res.method + ")", res),
    )


# --------------------------------------------------------------------------------------------
# the lap: a quasi-steady lap-time simulation (docs/references/series_racing.md section 3c)
# --------------------------------------------------------------------------------------------

# Magny-Cours Grand Prix circuit, 4.411 km, as straights (radius None) and constant-radius
# corners, in driving order from the start/finish line. Lengths and radii are assumed (read off
# the public circuit map at the scale of its 4.411 km length, not surveyed): Grande Courbe,
# Estoril, the Golf straight, Adelaide hairpin, Nurburgring, 180, Imola, Chateau d'Eau, Lycee.
MAGNY_COURS_SEGMENTS: tuple[tuple[str, float, float | None], ...] = (
    ("start/finish straight", 330.0, None),
    ("Grande Courbe", 260.0, 160.0),
    ("run to Estoril", 120.0, None),
    ("Estoril", 300.0, 80.0),
    ("Golf straight", 1000.0, None),
    ("Adelaide hairpin", 70.0, 17.0),
    ("run to Nurburgring", 420.0, None),
    ("Nurburgring", 130.0, 45.0),
    ("run to 180", 300.0, None),
    ("180", 75.0, 20.0),
    ("run to Imola", 340.0, None),
    ("Imola", 160.0, 50.0),
    ("run to Chateau d'Eau", 230.0, None),
    ("Chateau d'Eau", 110.0, 35.0),
    ("run to Lycee", 330.0, None),
    ("Lycee", 110.0, 22.0),
    ("to the line", 126.0, None),
)


@dataclass(frozen=True)
class LapSpec:
    """Vehicle and driving limits of the lap-time simulation (SI units)."""

    mass_eq_kg: float = 1385.0
    mass_kg: float = 1200.0
    cda_m2: float = 0.70
    rolling: float = 0.012
    air_density: float = 1.2
    wheel_power_W: float = 90e3
    a_lat_mps2: float = 10.8
    a_brake_mps2: float = 10.8
    a_traction_mps2: float = 9.0
    ds_m: float = 1.0
    g: float = 9.81


def lap_speed_profile(
    spec: LapSpec, segments=MAGNY_COURS_SEGMENTS
) -> tuple[np.ndarray, np.ndarray]:
    """(distance [m], speed [m/s]) of a flying lap: corner limit sqrt(a_lat R), forward pass
    with the wheel-power and traction limits, backward pass with the braking limit, repeated
    until the lap closes on its own end speed."""
    lengths = np.array([s[1] for s in segments])
    total = float(lengths.sum())
    n = int(round(total / spec.ds_m))
    s = np.linspace(0.0, total, n + 1)
    ends = np.cumsum(lengths)
    seg = np.minimum(np.searchsorted(ends, s, side="right"), len(segments) - 1)
    radius = np.array([np.inf if r is None else r for _, _, r in segments])[seg]
    vmax = np.sqrt(spec.a_lat_mps2 * radius)
    vmax = np.where(np.isfinite(vmax), vmax, 200.0)
    ds = total / n

    def resist(v):
        return 0.5 * spec.air_density * spec.cda_m2 * v * v + spec.rolling * spec.mass_kg * spec.g

    v_start = float(vmax.min())
    for _ in range(6):
        v = np.empty(n + 1)
        v[0] = min(v_start, vmax[0])
        for i in range(n):  # forward pass (a per-point recursion)
            vi = max(v[i], 1.0)
            a = min(spec.wheel_power_W / vi - resist(vi), spec.a_traction_mps2 * spec.mass_eq_kg)
            a /= spec.mass_eq_kg
            v[i + 1] = min(np.sqrt(max(v[i] ** 2 + 2 * a * ds, 0.0)), vmax[i + 1])
        v[-1] = min(v[-1], v[0]) if _ > 0 else v[-1]
        for i in range(n - 1, -1, -1):  # backward pass: braking
            v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * spec.a_brake_mps2 * ds))
        if abs(v[-1] - v_start) < 1e-9:
            break
        v_start = float(v[-1])
    return s, v


def lap_cycle(
    spec: LapSpec, dt_s: float = 0.5, segments=MAGNY_COURS_SEGMENTS, name: str = "Magny-Cours lap"
) -> Cycle:
    """The flying lap as a cycle sampled every ``dt_s`` (last sample at the lap time, rounded
    to dt_s: the speed profile is stretched by less than dt_s / 2 to fit)."""
    s, v = lap_speed_profile(spec, segments)
    dts = 2.0 * np.diff(s) / (v[1:] + v[:-1])
    t = np.concatenate([[0.0], np.cumsum(dts)])
    t_lap = max(round(t[-1] / dt_s) * dt_s, dt_s)
    t = t * (t_lap / t[-1])
    grid = np.arange(0.0, t_lap + dt_s / 2, dt_s)
    vg = np.interp(grid, t, v)
    vg[-1] = vg[0]  # closed lap: repeat() joins laps at the shared sample
    z = np.zeros(grid.size)
    return Cycle(
        name=name,
        time_s=grid,
        speed_mps=vg,
        grade=z,
        stop=z.astype(bool),
        charging=z.astype(bool),
        source="quasi-steady lap-time simulation",
    )


__all__ = [
    "RacingParams",
    "LapSpec",
    "MAGNY_COURS_SEGMENTS",
    "build_problem",
    "endurance",
    "lap_cycle",
    "lap_speed_profile",
    "power_request",
    "racing_table",
    "rule_based_run",
    "solve_series_racing",
]
