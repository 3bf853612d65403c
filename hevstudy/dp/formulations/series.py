"""The series topology as a one-state DP generated from the method-neutral model (``Problem``).

The same model the convex method relaxes (``hevstudy.convex.build``), with every relaxed
equality an equality and the engine's on/off decided by the DP:

* state: the buffer's SOC (``electric.py``: affine cell, pack OCV linear in SOC, R, current
  limits); terminal condition as the convex (``ElectricSide.terminal_note``);
* per stage, the motor's mechanical power is the final-drive input the wheels ask for
  (``demand / eta`` driving, ``eta demand`` braking, down to the motor's generating limit
  ``P_min s``; the friction brake takes the rest), its electrical power
  ``P + a0 s + a1 P + a2 P^2 / s + J(s) x kinetic rate`` (eq. 7, 39, 42, 45), ``a0 s`` where it
  stands still; the bus adds the auxiliary load;
* control: the EGU's electrical power, 0 ("off", no fuel) and ``n_u - 1`` points "on" (fuel
  ``P + a0 s + a1 P + a2 P^2 / s``, eq. 46) spread per stage over the powers the buffer can
  balance somewhere in its window, within ``[P_min s, P_max s]`` (per-stage feasible bounds:
  where the discharge-current limit binds, the points crowd where the optimum rides it;
  uniform over ``[0, P_max s]`` this cost 0.48 % instead of 0.23 % on configs/series_phev.yaml);
  on charging stages the charger power instead (engine off); on braking stages the
  friction-brake columns (``electric.py``, "Braking");
* cost: fuel + electricity at the plug [EUR] per stage; an optional start penalty [EUR] per
  off -> on switch makes the engine state a mode (off, on);
* a given engine schedule (``prob.engine.on``) is followed: on where it says on (fuel
  ``a0 s`` even at 0 output, as the convex), off elsewhere; the convex's schedule gives the
  cross-check of the two methods on one model. Without one, the engine is free on driving
  stages, off on parked and charging stages, on over a performance part (as the convex's
  default ``performance_engine="on"``). On a braking stage where the engine must run, the
  friction-brake columns run it at its lowest power.

Beside the optimum the record carries the energy balance of the run (:func:`energy_balance`:
sums of the bus's request, the EGU's output and fuel, the buffer's terminal and internal power,
mean efficiencies; the racing paper's Table 2, docs/dp.md "Energy balance"), and on request
(:class:`SeriesExtras`) rule-based baselines (``powertrain.rules``) on the same request, each
with the DP at the baseline's own final SOC, and an endurance run: the final SOC that lets the
cycle be repeated ``target_laps`` times over an SOC window at constant depletion, solved.

Entry points: :func:`from_problem` (the tabulated problem, for inspection), :func:`solve_series`
(a ``Problem``), :func:`solve_series_study` (a study and its mission cycle).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hevstudy.dp.engine import (
    DPResult,
    HeldModes,
    Method,
    Modes,
    TabulatedProblem,
    held_terminal,
    hold_problem,
    solve,
    unhold,
    with_notes,
)
from hevstudy.dp.formulations import electric as el
from hevstudy.dp.formulations.common import (
    egu_refuel_price_eur_per_j,
    motor_need,
    own_up_shortfall,
    with_stage_time,
)
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.physics.losses import InterpolatedEfficiencyMap
from hevstudy.powertrain import rules
from hevstudy.powertrain.checks import with_model_fit
from hevstudy.powertrain.problem import Problem
from hevstudy.results.solution import Solution

REASON_EGU_MIN_POWER = el.FIRST_FORMULATION_REASON
REASON_EGU_MAX_POWER = el.FIRST_FORMULATION_REASON + 1
REASON_EGU_OFF_MAP = el.FIRST_FORMULATION_REASON + 2
REASON_NAMES = {
    REASON_EGU_MIN_POWER: "EGU on below its lowest power",
    REASON_EGU_MAX_POWER: "EGU above its highest power (the buffer cannot make up the rest)",
    REASON_EGU_OFF_MAP: "EGU torque outside its efficiency map (dp_losses: map)",
}

#: the options ``solve_series_study`` reads from ``solver.options``, with their defaults
STUDY_OPTIONS: dict[str, Any] = {
    "brake_points": 20,  # friction-brake columns on braking stages
    "max_stage_s": el.MAX_STAGE_S,  # longer standstill steps are split
    "penalty_eur": 1e4,  # cost of an infeasible step, cap of the cost-to-go [EUR]
    "soc_initial": None,  # initial SOC when the buffer has none
    "temperature_points": 21,  # pack temperature grid with a thermal battery (series_thermal.py)
    "catalyst_temperature_points": 41,  # catalyst temperature grid (catalyst.py)
    "dp_losses": "model",  # "model": the fitted loss models; "map": the raw efficiency maps
    "final_soc_tolerance": 5e-4,  # width of the window [t, t + tol] of a baseline's or endurance SOC
    "rule_kind": "power_follower",  # the baseline of solver.rule_based (powertrain.rules)
    "rule": {},  # its settings [kW, -]
    "other_rules": {},  # more baselines: {rule kind: settings}
    "laps": None,  # repeats of the lap in the cycle; None: cycle.repeat
    "target_laps": None,  # endurance target [laps]; None: no endurance run
    "endurance_soc_start": None,  # endurance window start; None: the buffer's soc_max
    "endurance_soc_floor": None,  # endurance window floor; None: the buffer's soc_min
}


@dataclass(frozen=True)
class SeriesDP:
    """A tabulated series problem and what its solution needs."""

    side: el.ElectricSide
    signals: el.StageSignals
    problem: TabulatedProblem
    egu_grid_w: np.ndarray
    schedule: str  # "given" or "free"
    start_penalty_eur: float
    min_on_s: float = 0.0
    min_off_s: float = 0.0
    held: HeldModes | None = None  # the counter modes of the least on/off times


def _fuel_w(
    prob: Problem, s_g: float, p_w: np.ndarray, egu_map: InterpolatedEfficiencyMap | None = None
) -> np.ndarray:
    """Fuel power of the running EGU at electrical output ``p_w`` [W] (eq. 46).

    With ``egu_map`` (``dp_losses: map``) the loss is the map's at its one speed (the unit
    runs on its optimal line), bilinear in torque, NaN off the map; at zero output the
    fitted model's ``c0`` (the idle fuel no efficiency map holds)."""
    e = prob.engine
    assert e is not None
    p_w = np.asarray(p_w, float)
    if egu_map is not None:
        w = float(egu_map.speed_grid_rad_s[0])
        burn = p_w + egu_map.loss_w(w, p_w, s_g)
        return np.where(p_w > 0, burn, e.loss_a0_w * s_g)
    return p_w + e.loss_a0_w * s_g + e.loss_a1 * p_w + e.loss_a2_per_w * p_w * p_w / s_g


def from_problem(
    prob: Problem,
    *,
    names: Mapping[str, str] | None = None,
    n_soc: int = 401,
    n_u: int = 101,
    n_brake: int = 20,
    soc_initial: float | None = None,
    start_penalty_eur: float = 0.0,
    max_stage_s: float = el.MAX_STAGE_S,
    motor_map: InterpolatedEfficiencyMap | None = None,
    egu_map: InterpolatedEfficiencyMap | None = None,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
) -> SeriesDP:
    """Tabulate the series model for the DP engine (module docstring). ``motor_map``,
    ``egu_map``: the efficiency maps read instead of the fitted loss models
    (``solver.options.dp_losses: map``; docs/dp.md, "Losses from the raw map")."""
    if prob.topology != "series":
        raise ConfigError("the series DP takes a series powertrain", path="topology")
    price = None
    if prob.charger is None and prob.engine is not None:
        price = egu_refuel_price_eur_per_j(prob)  # a final shortfall bought back by the EGU
    side = el.electric_side(
        prob,
        names=names,
        n_soc=n_soc,
        n_u=n_u,
        n_brake=n_brake,
        soc_initial=soc_initial,
        max_stage_s=max_stage_s,
        energy_price_eur_per_j=price,
        motor_map=motor_map,
    )
    st = side.stages
    eng = prob.engine
    given = eng is not None and eng.on is not None
    on_given = st.expand(np.asarray(eng.on, bool)) if given else None  # type: ignore[union-attr]
    if on_given is not None and np.any(on_given & side.charging):
        k = int(st.interval[np.flatnonzero(on_given & side.charging)[0]])
        raise ConfigError(
            f"the schedule runs the engine at t = {prob.demand.time_s[k]:.0f} s, "
            "where the charger is connected; this DP keeps the engine off while "
            "charging",
            path="engine.on",
        )
    held_times = min_on_s > 0 or min_off_s > 0
    if held_times and given:
        raise ConfigError(
            "least on/off times apply to a free engine schedule; this study gives the "
            "schedule (engine.on)",
            path="engine.min_on_s",
            hint="set min_on_s and min_off_s to 0 or leave the schedule to the DP",
        )
    two_modes = (start_penalty_eur > 0 or held_times) and eng is not None and not given
    n_m = 2 if two_modes else 1
    sig = el.new_signals(side, n_m)

    # the motor: its mechanical power at full regeneration, its electrical power
    moving = side.moving
    p_mm, motor_ok, p_me, p_need, wheel = motor_need(side)
    # dp_losses: map: where the drive's torque lies off the motor's map (motor_need takes
    # it as the motor unable), the reason says so
    motor_off_map = np.zeros(side.n, bool)
    if motor_map is not None:
        motor_off_map = np.isnan(el.motor_electric_w(side, p_mm, moving))

    # the EGU's control grid per stage: 0, then n_u - 1 points over the powers the buffer can
    # take somewhere in its window (per-stage feasible bounds, state-independent: where the
    # discharge-current limit binds the grid is finest where the optimum rides it)
    if eng is not None:
        s_g = side.scales["engine"]
        d_lo, d_hi = side.drive_hull_w()
        g_lo = np.maximum(eng.power_min_w * s_g, p_need - d_hi)
        g_hi = np.minimum(eng.power_max_w * s_g, p_need - d_lo)
        g_hi = np.maximum(g_hi, g_lo)  # empty: the points collapse (and fail the limits)
        # from g_lo, or just above it when it is 0 (column 0 is already the engine at 0)
        t = np.where(
            (g_lo > 0)[:, None],
            np.linspace(0.0, 1.0, n_u - 1)[None, :],
            np.linspace(0.0, 1.0, n_u)[None, 1:],
        )
        g = np.concatenate(
            [np.zeros((side.n, 1)), g_lo[:, None] + (g_hi - g_lo)[:, None] * t], axis=1
        )
        fuel_on = _fuel_w(prob, s_g, g, egu_map)
    else:
        g = np.zeros((side.n, n_u))
        fuel_on = np.zeros((side.n, n_u))
    egu_off_map = np.isnan(fuel_on)  # dp_losses: map, a torque the EGU's map does not cover
    fuel_on = np.where(egu_off_map, 0.0, fuel_on)
    driving = ~side.charging
    may_run = driving & ~side.parked if eng is not None else np.zeros(side.n, bool)
    if on_given is not None:
        must_run, may_run = on_given, on_given
    else:
        must_run = side.performance & may_run

    cols = slice(0, n_u)

    def fill_drive(m: int, on_cols: np.ndarray, off_col0: bool) -> None:
        """Mode m's columns 0..n_u-1 on every stage (charging stages are overwritten later):
        column 0 off (or on at P = 0 where the engine must run), columns >= 1 on."""
        sig.drive_w[:, m, cols] = p_need[:, None] - g
        sig.engine_w[:, m, cols] = g
        on = np.broadcast_to(on_cols[None, :], (side.n, n_u)).copy()
        fuel = fuel_on.copy()
        if off_col0:
            # column 0 off where the engine may stop, on at zero output (idling) where it must run
            on[:, 0] = must_run
            fuel[:, 0] = np.where(must_run, fuel_on[:, 0], 0.0)
        sig.engine_on[:, m, cols] = on
        sig.fuel_w[:, m, cols] = np.where(on, fuel, 0.0)
        sig.motor_mech_w[:, m, cols] = p_mm[:, None]
        sig.motor_elec_w[:, m, cols] = p_me[:, None]
        sig.wheel_w[:, m, cols] = wheel[:, None]
        r = np.zeros((side.n, n_u), np.int8)
        r[~may_run[:, None] & on] = el.REASON_ENGINE_OFF
        r[(must_run[:, None] & ~on) & (r == 0)] = el.REASON_ENGINE_ON
        if eng is not None and eng.power_min_w > 0:
            # idling at zero output is below the lowest power of a running EGU
            r[
                on
                & (sig.engine_w[:, m, cols] < eng.power_min_w * side.scales["engine"] * (1 - 1e-12))
                & (r == 0)
            ] = REASON_EGU_MIN_POWER
        if eng is not None:
            r[on & (g > eng.power_max_w * side.scales["engine"] * (1 + 1e-12)) & (r == 0)] = (
                REASON_EGU_MAX_POWER
            )
        r[on & egu_off_map & (r == 0)] = REASON_EGU_OFF_MAP
        r[motor_off_map[:, None] & (r == 0)] = el.REASON_OFF_MAP
        r[~motor_ok[:, None] & (r == 0)] = el.REASON_MOTOR
        sig.reason[:, m, cols] = r

    on_cols = np.arange(n_u) > 0
    if eng is None:
        on_cols[:] = False
    if two_modes:
        fill_drive(0, np.zeros(n_u, bool), off_col0=False)
        sig.reason[:, 0, 1:n_u] = np.maximum(sig.reason[:, 0, 1:n_u], el.REASON_UNUSED)
        fill_drive(1, on_cols, off_col0=False)
        sig.reason[:, 1, 0] = np.where(
            sig.reason[:, 1, 0] == 0, el.REASON_UNUSED, sig.reason[:, 1, 0]
        )
        sig.reason[:, 1, 1:n_u][~may_run] = el.REASON_ENGINE_OFF
        sig.reason[:, 0, 0][must_run] = el.REASON_ENGINE_ON
    else:
        fill_drive(0, on_cols, off_col0=True)

    # charging stages: the charger power, engine off (mode 0 only)
    el.fill_charging(sig, side, p_need, p_mm, mode=0)
    if two_modes:
        sig.reason[side.charging, 1, :] = el.REASON_ENGINE_OFF

    # braking: friction-brake columns (engine off in mode 0; where it must run, or in mode 1,
    # with the EGU at its lowest power)
    p_full = np.where(moving & (p_mm < 0), p_mm, 0.0)
    brk = el.fill_braking(sig, side, p_full, moving, mode=0)
    fcols = slice(n_u, side.n_cols)
    if eng is not None and np.any(brk):
        s_g = side.scales["engine"]
        g_min = eng.power_min_w * s_g
        f_min = float(_fuel_w(prob, s_g, np.array(g_min), egu_map))

        def run_at_min(m: int, where: np.ndarray) -> None:
            idx = np.flatnonzero(where)
            sig.drive_w[idx, m, fcols] = sig.drive_w[idx, 0, fcols] - g_min
            for a in (sig.motor_mech_w, sig.motor_elec_w, sig.wheel_w):
                a[idx, m, fcols] = a[idx, 0, fcols]
            sig.engine_w[idx, m, fcols] = g_min
            sig.fuel_w[idx, m, fcols] = 0.0 if np.isnan(f_min) else f_min
            sig.engine_on[idx, m, fcols] = True
            sig.reason[idx, m, fcols] = REASON_EGU_OFF_MAP if np.isnan(f_min) else 0

        if two_modes:
            run_at_min(1, brk & may_run)
            sig.reason[brk & must_run, 0, fcols] = el.REASON_ENGINE_ON
        else:
            run_at_min(0, brk & must_run)

    tab = el.stage_tables(sig, side, REASON_NAMES)
    if two_modes:
        modes = Modes.free(("off", "on"), np.array([[0.0, start_penalty_eur], [0.0, 0.0]]))
    else:
        modes = Modes()
    tab, tr = el.kernel_form(tab, side.transition)  # additive for a constant OCV
    tp = TabulatedProblem(
        grid=side.grid, tables=tab, transition=tr, x0=side.x0, modes=modes, mode0=0
    )
    held = None
    if two_modes and held_times:
        tp, held = hold_problem(tp, (False, True), min_on_s, min_off_s)
    return SeriesDP(
        side=side,
        signals=sig,
        problem=tp,
        egu_grid_w=g,
        schedule="given" if given else "free",
        start_penalty_eur=float(start_penalty_eur),
        min_on_s=float(min_on_s) if two_modes else 0.0,
        min_off_s=float(min_off_s) if two_modes else 0.0,
        held=held,
    )


def solve_series(
    prob: Problem,
    *,
    names: Mapping[str, str] | None = None,
    n_soc: int = 401,
    n_u: int = 101,
    n_brake: int = 20,
    soc_initial: float | None = None,
    start_penalty_eur: float = 0.0,
    method: Method = "line",
    penalty_eur: float = 1e4,
    max_stage_s: float = el.MAX_STAGE_S,
    window: tuple[float, float] | None = None,
    motor_map: InterpolatedEfficiencyMap | None = None,
    egu_map: InterpolatedEfficiencyMap | None = None,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
    extras: SeriesExtras | None = None,
) -> Solution:
    """Energy management of a fixed series design by DP; the ``Solution`` of ``electric``.

    ``window`` overrides the final SOC window (default: at or above the initial SOC).
    ``extras``: the energy balance, baselines and endurance run of :func:`series_extras` in the
    record (the baseline's EGU power and SOC as the columns ``P_egu_rule_kw``, ``soc_rule``).
    Raises ConfigError (free sizes, several buffers, ...) and InfeasibleDesign (from the
    engine: the first stage without a feasible control and why).
    """
    t0 = time.perf_counter()
    dp = from_problem(
        prob,
        names=names,
        n_soc=n_soc,
        n_u=n_u,
        n_brake=n_brake,
        soc_initial=soc_initial,
        start_penalty_eur=start_penalty_eur,
        max_stage_s=max_stage_s,
        motor_map=motor_map,
        egu_map=egu_map,
        min_on_s=min_on_s,
        min_off_s=min_off_s,
    )
    side = dp.side
    win = side.window if window is None else (float(window[0]), float(window[1]))
    try:
        res = _solve_to(dp, win, method, penalty_eur)
        more, cols = (
            series_extras(dp, res, extras, method, penalty_eur, egu_map)
            if extras is not None
            else ({}, {})
        )
    except InfeasibleDesign as exc:
        raise InfeasibleDesign(with_stage_time(exc.message, side), hint=exc.hint) from None
    what = (
        "the given engine schedule"
        if dp.schedule == "given"
        else "engine on/off free"
        + (f", start penalty {dp.start_penalty_eur:.3g} EUR" if dp.start_penalty_eur > 0 else "")
        + (
            f", on at least {dp.min_on_s:g} s and off at least {dp.min_off_s:g} s"
            if dp.held is not None
            else ""
        )
    )
    note = (
        side.terminal_note
        if window is None
        else (f"final SOC window [{win[0]:.4g}, {win[1]:.4g}] as given; starts at {side.x0:.4g}")
    )
    msg = with_notes(f"series DP on the model (SOC; EGU or charger power; {what}); {note}", res)
    sol = el.solution(
        side,
        dp.signals,
        res,
        engine_column="P_engine_elec_kw",
        message=msg,
        solve_time_s=time.perf_counter() - t0,
        extra={
            "engine_schedule": dp.schedule,
            "start_penalty_eur": dp.start_penalty_eur,
            "min_on_s": dp.min_on_s,
            "min_off_s": dp.min_off_s,
            "dp_setup_s": res.setup_s,
            **losses_record(side.names, motor_map, egu_map, prob.engine is not None),
            **more,
        },
    )
    if cols:
        st = side.stages
        traj = dict(sol.trajectories)
        traj["P_egu_rule_kw"] = st.per_interval(cols["P_egu_rule_kw"])
        traj["soc_rule"] = cols["soc_rule"][st.start]
        sol = replace(sol, trajectories=traj)
    return own_up_shortfall(sol, side) if window is None else sol


# --------------------------------------------------------------------------------------------
# the energy balance, rule-based baselines and the endurance run
# --------------------------------------------------------------------------------------------

#: what the sums of ``energy_balance`` are in
ENERGY_BALANCE_UNITS = (
    "sums in MJ over the cycle, signed (regeneration and charging count negative)"
)
#: the record keys of the energy balance (flat, as the racing formulation wrote them)
BALANCE_KEYS = (
    "sum_requested_power_mj",
    "sum_generator_power_mj",
    "sum_fuel_power_mj",
    "mean_generator_efficiency",
    "fuel_kg",
    "sum_buffer_power_mj",
    "sum_battery_power_mj",
    "mean_buffer_efficiency",
    "system_efficiency",
    "energy_balance_units",
)


@dataclass(frozen=True)
class SeriesExtras:
    """What a series study asks of its DP beyond the optimum (module docstring), SI units.

    fuel_lhv_j_per_kg : the fuel's heating value [J/kg]; rule_based : run the baselines;
    rule_kind, rule : the baseline and its settings (``rules.make_controller``, kW and SOC);
    other_rules : more baselines {kind: settings}; laps : repeats of the lap in the cycle [-];
    target_laps : endurance target [laps] or None; endurance_soc_start, endurance_soc_floor :
    the SOC window the laps are counted over [-]; final_soc_tolerance : width of the final
    window ``[t, t + tol]`` of a DP run to a target SOC t (a gridded control meets no point).
    """

    fuel_lhv_j_per_kg: float
    rule_based: bool = False
    rule_kind: str = "power_follower"
    rule: Mapping[str, Any] = field(default_factory=dict)
    other_rules: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    laps: int = 1
    target_laps: float | None = None
    endurance_soc_start: float = 1.0
    endurance_soc_floor: float = 0.0
    final_soc_tolerance: float = 5e-4


def energy_balance(
    dt_s: np.ndarray,
    p_req_w: np.ndarray,
    p_egu_w: np.ndarray,
    fuel_w: np.ndarray,
    p_ess_w: np.ndarray,
    p_bat_w: np.ndarray,
    soc: tuple[float, float],
    lhv_j_per_kg: float,
) -> dict[str, float | None]:
    """Sums of a run over stages of ``dt_s`` [s] in MJ (the racing paper's Table 2; signed):
    ``p_req_w`` the bus's load (motor electrical power and auxiliaries, eq. 8's P_req),
    ``p_egu_w`` the EGU's electrical output, ``fuel_w`` its fuel power, ``p_ess_w`` the buffer's
    net power to the bus (terminal power; a charger's, where connected, not in it), ``p_bat_w``
    its internal power Voc I [W]; ``soc`` (initial, final) [-].

    mean_generator_efficiency = sum P_EG / sum P_fuel; fuel_kg = sum P_fuel / LHV;
    mean_buffer_efficiency = sum P_ESS / sum P_bat (the paper's eta_ESS); system_efficiency =
    sum P_req / (sum P_fuel + sum P_bat); egu_on_s the time the EGU delivers power [s].
    """
    dt = np.asarray(dt_s, float)

    def mj(a: np.ndarray) -> float:
        return float(np.sum(np.asarray(a, float) * dt) / 1e6)

    s_req, s_eg, s_fuel, s_ess, s_bat = (
        mj(a) for a in (p_req_w, p_egu_w, fuel_w, p_ess_w, p_bat_w)
    )
    return {
        "soc_initial": float(soc[0]),
        "soc_final": float(soc[1]),
        "sum_requested_power_mj": s_req,
        "sum_generator_power_mj": s_eg,
        "sum_fuel_power_mj": s_fuel,
        "mean_generator_efficiency": s_eg / s_fuel if s_fuel > 0 else None,
        "fuel_kg": s_fuel * 1e6 / lhv_j_per_kg,
        "sum_buffer_power_mj": s_ess,
        "sum_battery_power_mj": s_bat,
        "mean_buffer_efficiency": s_ess / s_bat if s_bat != 0 else None,
        "system_efficiency": s_req / (s_fuel + s_bat) if (s_fuel + s_bat) > 0 else None,
        "egu_on_s": float(dt @ (np.asarray(p_egu_w) > 0)),
    }


def _dp_balance(dp: SeriesDP, res: DPResult, lhv: float) -> dict[str, float | None]:
    """``energy_balance`` of a DP run (the columns it chose per stage)."""
    side, sig = dp.side, dp.signals
    s_idx = np.arange(side.n)
    m_idx, j_idx = res.mode[1:].astype(np.int64), res.u_index.astype(np.int64)

    def pick(a: np.ndarray) -> np.ndarray:
        return a[s_idx, m_idx, j_idx]

    drive = pick(sig.drive_w)  # the buffer's net power to the bus (the charger's not in it)
    b = side.buffer
    flows = el.buffer_flows_w(b, side.scales[b.name], res.x[:-1], drive)
    return energy_balance(
        side.stages.dt_s,
        pick(sig.motor_elec_w) + side.aux_w,
        pick(sig.engine_w) * pick(sig.engine_on),
        pick(sig.fuel_w),
        drive,
        flows["internal_w"],
        (float(res.x[0]), float(res.x[-1])),
        lhv,
    )


def _solve_to(dp: SeriesDP, window: tuple[float, float], method: Method, penalty: float):
    """The DP of ``dp`` to ``window`` as :func:`solve_series` solves it."""
    side = dp.side
    res = solve(
        dp.problem,
        window,
        method=method,
        penalty=penalty,
        terminal_cost=held_terminal(side.terminal_cost, dp.held)
        if side.shortfall_eur_per_soc > 0
        else None,
    )
    return unhold(res, dp.held)


def _target_window(side: el.ElectricSide, t: float, tol: float) -> tuple[float, float]:
    """[t, t + tol] clipped to the SOC grid: a point window no gridded control meets."""
    lo = min(max(t, side.grid.lo), side.grid.hi)
    return lo, min(lo + tol, side.grid.hi)


def _laps_reached(ex: SeriesExtras, x0: float, final: float) -> float | None:
    """Laps over ``endurance_soc_start -> endurance_soc_floor`` at this cycle's SOC drop per
    ``ex.laps`` laps, depleting at a constant rate (the racing paper's Sec. 3.3); None when the
    cycle ends at or above its start (the buffer does not limit the laps)."""
    drop = x0 - final
    if drop <= 0:
        return None
    return (ex.endurance_soc_start - ex.endurance_soc_floor) / drop * ex.laps


def _same_soc(
    dp: SeriesDP, ex: SeriesExtras, final: float, method: Method, penalty: float
) -> dict[str, Any]:
    """The DP to a run's final SOC (or just above it): its table and the fuel it saves."""
    try:
        res = _solve_to(dp, _target_window(dp.side, final, ex.final_soc_tolerance), method, penalty)
    except InfeasibleDesign as exc:
        return {"dp_same_final_soc": None, "dp_same_final_soc_message": str(exc)}
    return {
        "dp_same_final_soc": {**_dp_balance(dp, res, ex.fuel_lhv_j_per_kg), "dp_status": res.status}
    }


def _baseline(
    dp: SeriesDP,
    ex: SeriesExtras,
    kind: str,
    settings: Mapping[str, Any],
    method: Method,
    penalty: float,
    egu_map: InterpolatedEfficiencyMap | None,
) -> tuple[dict[str, Any], rules.RuleRun]:
    """A rule-based run on the bus's request at full regeneration (the EGU on its grid of the
    DP, 0 and ``n_u - 1`` points from its lowest to its highest power), its table and the DP
    at its own final SOC."""
    side = dp.side
    prob = side.prob
    eng = prob.engine
    assert eng is not None
    s_g = side.scales["engine"]
    lo, hi = eng.power_min_w * s_g, eng.power_max_w * s_g
    grid = (
        np.concatenate([[0.0], np.linspace(lo, hi, side.n_u - 1)])
        if lo > 0
        else np.linspace(0.0, hi, side.n_u)
    )
    p_need = motor_need(side).need_w
    battery = rules.series_battery(side.transition, side.grid.lo, side.grid.hi)
    run = rules.simulate_series(
        p_need,
        side.stages.dt_s,
        side.x0,
        battery,
        rules.make_controller(kind, dict(settings)),
        grid,
    )
    p_egu = run.p_egu_W[0]
    fuel = np.where(p_egu > 0, _fuel_w(prob, s_g, p_egu, egu_map), 0.0)
    soc = run.soc[0]
    out: dict[str, Any] = energy_balance(
        side.stages.dt_s,
        p_need,
        p_egu,
        fuel,
        run.p_ess_W[0],
        run.voc_V[0] * run.current_A[0],
        (float(soc[0]), float(soc[-1])),
        ex.fuel_lhv_j_per_kg,
    )
    out.update(
        controller=kind,
        settings=dict(settings),
        feasible=bool(run.feasible[0]),
        fuel_g=out["fuel_kg"] * 1e3,
    )
    if ex.target_laps is not None:
        out["laps_reached"] = _laps_reached(ex, side.x0, float(soc[-1]))
    out.update(_same_soc(dp, ex, float(soc[-1]), method, penalty))
    same = out["dp_same_final_soc"]
    if same is not None:
        out["dp_fuel_saving"] = 1.0 - same["fuel_kg"] / out["fuel_kg"] if out["fuel_kg"] else None
    return out, run


def _endurance(
    dp: SeriesDP, ex: SeriesExtras, res: DPResult, method: Method, penalty: float
) -> dict[str, Any]:
    """The final SOC that lets the cycle run ``target_laps`` times over the endurance window
    at constant depletion, the DP to it, and the laps that run reaches. Above the highest
    final SOC the DP can reach, the DP runs to just below that one instead (``feasible``
    false)."""
    assert ex.target_laps is not None
    side = dp.side
    target = float(ex.target_laps)
    needed = side.x0 - (ex.endurance_soc_start - ex.endurance_soc_floor) * ex.laps / target
    reach_hi = float(res.reach[1][-1])
    out: dict[str, Any] = {
        "target_laps": target,
        "final_soc_needed": needed,
        "soc_window_for_laps": [ex.endurance_soc_start, ex.endurance_soc_floor],
        "highest_reachable_final_soc": reach_hi,
        "feasible": needed <= reach_hi,
    }
    final = needed if needed <= reach_hi else reach_hi - ex.final_soc_tolerance
    try:
        run = _solve_to(dp, _target_window(side, final, ex.final_soc_tolerance), method, penalty)
    except InfeasibleDesign as exc:
        out.update(feasible=False, message=str(exc))
        return out
    out.update(
        dp_status=run.status,
        final_soc=float(run.x[-1]),
        laps_reached=_laps_reached(ex, side.x0, float(run.x[-1])),
        table=_dp_balance(dp, run, ex.fuel_lhv_j_per_kg),
    )
    return out


def series_extras(
    dp: SeriesDP,
    res: DPResult,
    ex: SeriesExtras,
    method: Method,
    penalty: float,
    egu_map: InterpolatedEfficiencyMap | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The record keys of ``ex`` for the DP run ``res`` (module docstring) and the baseline's
    trajectory columns per stage (EGU power [kW], SOC at the stage's start [-])."""
    bal = _dp_balance(dp, res, ex.fuel_lhv_j_per_kg)
    # the initial and final SOC, the EGU's on-time are in the record already
    out: dict[str, Any] = {
        k: v for k, v in bal.items() if k not in ("soc_initial", "soc_final", "egu_on_s")
    }
    out["energy_balance_units"] = ENERGY_BALANCE_UNITS
    cols: dict[str, np.ndarray] = {}
    if ex.target_laps is not None:
        out["laps"] = ex.laps
        out["laps_reached"] = _laps_reached(ex, dp.side.x0, float(res.x[-1]))
        # the range of final SOCs the endurance run chooses within (reachable_final_state)
        out["lowest_reachable_final_soc"] = float(res.reach[0][-1])
        out["highest_reachable_final_soc"] = float(res.reach[1][-1])
    if ex.rule_based:
        rb, run = _baseline(dp, ex, ex.rule_kind, ex.rule, method, penalty, egu_map)
        others = {
            kind: _baseline(dp, ex, kind, settings, method, penalty, egu_map)[0]
            for kind, settings in ex.other_rules.items()
        }
        if others:
            rb["others"] = others
        out["rule_based"] = rb
        cols = {"P_egu_rule_kw": run.p_egu_W[0] / 1e3, "soc_rule": run.soc[0][:-1]}
    if ex.target_laps is not None:
        out["endurance"] = _endurance(dp, ex, res, method, penalty)
    return out, cols


def losses_record(
    names: Mapping[str, str],
    motor_map: InterpolatedEfficiencyMap | None,
    egu_map: InterpolatedEfficiencyMap | None,
    has_egu: bool,
) -> dict[str, Any]:
    """The record's ``dp_losses`` ("map" when the DP read a map, else "model") and
    ``dp_losses_components`` (per component: "map" or "model", its fitted loss model)."""
    used = {names.get("motor", "motor"): "map" if motor_map is not None else "model"}
    if has_egu:
        used[names.get("engine", "egu")] = "map" if egu_map is not None else "model"
    return {
        "dp_losses": "map" if "map" in used.values() else "model",
        "dp_losses_components": used,
    }


def _study_record(sol: Solution, prob: Problem, names: Mapping[str, str], cycle: Any) -> Solution:
    """As the convex adapter (``powertrain.record.study_record``: the study's component names,
    the charger on both sides, the cycle's own steps), and the start penalties paid."""
    from hevstudy.powertrain.record import study_record

    extra = dict(sol.extra)
    extra["start_penalty_eur_total"] = extra["start_penalty_eur"] * extra["engine_starts"]
    return study_record(replace(sol, extra=extra), prob, dict(names), cycle)


def study_arguments(
    study: Any, cycle: Any, file: str | None = None
) -> tuple[Problem, dict[str, str], dict[str, Any]]:
    """The model of a series study (``powertrain.model.study_problem``), its component names
    and the keyword arguments of :func:`solve_series` the study sets: the grid from
    ``solver.soc_points`` / ``control_points``, the terminal method from ``solver.terminal``,
    the final window from ``solver.final_soc_min`` / ``_max`` if given, the EGU's
    ``start_penalty_g`` priced as that many grams of fuel in the objective, and
    ``STUDY_OPTIONS`` from ``solver.options``."""
    from hevstudy.powertrain.model import study_problem

    if study.topology != "series":
        raise ConfigError("the series DP takes a series powertrain", file=file, path="topology")
    prob, names = study_problem(study, cycle)
    sol = study.solver
    opts = {
        **STUDY_OPTIONS,
        **{k: v for k, v in dict(sol.options or {}).items() if k in STUDY_OPTIONS},
    }
    pen_eur = 0.0
    egu = study.components.get(names.get("engine", ""))
    if egu is not None and getattr(egu, "start_penalty_g", 0.0) > 0:
        # as that many grams of fuel in the objective (the CO2 price included under cost)
        per_g = prob.economy.fuel_price_per_g(study.prices.fuel_density_kg_per_l)
        pen_eur = egu.start_penalty_g * per_g
    min_on = float(getattr(egu, "min_on_s", 0.0)) if egu is not None else 0.0
    min_off = float(getattr(egu, "min_off_s", 0.0)) if egu is not None else 0.0
    window = None
    if sol.final_soc_min is not None and sol.final_soc_max is not None:
        window = (float(sol.final_soc_min), float(sol.final_soc_max))
    kwargs = {
        "names": names,
        "n_soc": sol.soc_points,
        "n_u": sol.control_points,
        "n_brake": int(opts["brake_points"]),
        "soc_initial": None if opts["soc_initial"] is None else float(opts["soc_initial"]),
        "start_penalty_eur": pen_eur,
        "min_on_s": min_on,
        "min_off_s": min_off,
        "max_stage_s": float(opts["max_stage_s"]),
        "method": "line" if sol.terminal == "boundary_line" else "penalty",
        "penalty_eur": float(opts["penalty_eur"]),
        "window": window,
    }
    if opts["dp_losses"] == "map":
        from hevstudy.dp.formulations.common import loss_maps

        maps = loss_maps(study, ("electric_machine", "egu"), file)
        kwargs["motor_map"] = maps.get(names.get("motor", ""))
        kwargs["egu_map"] = maps.get(names.get("engine", ""))
    return prob, names, kwargs


def study_extras(study: Any) -> SeriesExtras:
    """The ``SeriesExtras`` of a series study: ``solver.rule_based`` and the options of
    ``STUDY_OPTIONS``; the laps default to ``cycle.repeat``, the endurance window to the
    buffer's SOC window."""
    opts = {
        **STUDY_OPTIONS,
        **{k: v for k, v in dict(study.solver.options or {}).items() if k in STUDY_OPTIONS},
    }
    buffers = list(study.of_type("battery", "supercapacitor").values())
    b = buffers[0] if buffers else None
    start, floor = opts["endurance_soc_start"], opts["endurance_soc_floor"]
    laps = opts["laps"]
    if laps is None:
        laps = study.cycle.repeat if study.cycle is not None else 1
    return SeriesExtras(
        fuel_lhv_j_per_kg=study.prices.fuel_lhv_mj_per_kg * 1e6,
        rule_based=bool(study.solver.rule_based),
        rule_kind=str(opts["rule_kind"]),
        rule=dict(opts["rule"]),
        other_rules={str(k): dict(v) for k, v in dict(opts["other_rules"]).items()},
        laps=int(laps),
        target_laps=None if opts["target_laps"] is None else float(opts["target_laps"]),
        endurance_soc_start=float(start if start is not None else getattr(b, "soc_max", 1.0)),
        endurance_soc_floor=float(floor if floor is not None else getattr(b, "soc_min", 0.0)),
        final_soc_tolerance=float(opts["final_soc_tolerance"]),
    )


def prepare_series_study(study: Any, cycle: Any, file: str | None = None) -> SeriesDP:
    """The tabulated problem of a series study, not solved (for ``validate``): every check
    of :func:`solve_series_study` that needs no solve (sizes fixed, one buffer, grids)."""
    prob, _, kw = study_arguments(study, cycle, file)
    for key in ("method", "penalty_eur", "window"):
        kw.pop(key)
    try:
        return from_problem(prob, **kw)
    except ConfigError as exc:
        raise exc.in_file(file) from None


def solve_series_study(study: Any, cycle: Any, file: str | None = None) -> Solution:
    """Solve a series study by DP with the arguments of :func:`study_arguments` and the
    energy balance, baselines and endurance run of :func:`study_extras`; the record as the
    convex adapter's (study component names, plug-side charger size)."""
    prob, names, kw = study_arguments(study, cycle, file)
    try:
        sol_dp = solve_series(prob, **kw, extras=study_extras(study))
    except ConfigError as exc:
        raise exc.in_file(file) from None
    return with_model_fit(_study_record(sol_dp, prob, names, cycle), study)


__all__ = [
    "STUDY_OPTIONS",
    "SeriesDP",
    "SeriesExtras",
    "energy_balance",
    "from_problem",
    "prepare_series_study",
    "solve_series",
    "series_extras",
    "solve_series_study",
    "study_arguments",
    "study_extras",
]
