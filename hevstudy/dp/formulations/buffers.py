"""The series topology with two buffers (battery + supercapacitor) as a two-state DP.

Built from the method-neutral model (``Problem``) like ``series.py``, on the n-state engine
(``engine_nd``, its separable numba path): the states are the two buffers' SOCs, the controls
the tensor product of

* the *source* axis: on driving stages the EGU's electrical power (column 0 off, the others
  on, spread over the powers the two buffers can balance, within ``[P_min s, P_max s]``); on
  charging stages the power the charger delivers to the electric bus (engine off); on braking
  stages ``brake_points`` further columns with the engine off and the motor regenerating a
  share ``r = i / brake_points`` of the full braking power (the friction brake takes the rest);
  on charging stages those further columns give the narrower buffer's power crowded between
  its charge limits, the split axis the other buffer's, and the charger takes the rest;
* the *split* axis: the net power from storage ``P_s - L`` [W] of the buffer whose power range
  is the narrower (the battery beside a supercapacitor, usually), per stage and source column
  on a grid over the powers both buffers can take there (each within what it accepts somewhere
  in its window and, on long stages, the window's energy over the stage); the other buffer
  takes the rest of the bus balance exactly, ``P_other = P_need - P_source - P_split``.

Each buffer moves with its own power (``electric.pack_transition``: the affine cell of
``physics.buffers`` as a pack, the current limits), so the stage is separable and the kernel
combines the two moves for every grid point. Stage cost: fuel + electricity at the plug [EUR].
The charger feeds the bus (the convex's ``grid_on_bus``: no buffer limits its own grid power).

Initial SOCs: each buffer's ``soc_initial`` (``convex+dp`` sets the convex's), else the middle of
its window; final windows: each buffer at or above its initial SOC (the convex's
E(end) >= E(start)); an initial SOC within one grid step of the top of the window ends in the
top grid step with the shortfall bought back at the electricity price through the charger (as
``electric.electric_side``). The motor, the auxiliary load, the stages (long standstill steps
split), the charging, parked and braking stages are ``electric.py``'s, shared with ``series``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hevstudy.dp import kernels as K
from hevstudy.dp.engine import Modes, StateGrid, held_modes, hold_stages
from hevstudy.dp.engine_nd import (
    DPResultND,
    SeparableProblemND,
    SeparableStage,
    memory_estimate_nd,
    solve_nd,
)
from hevstudy.dp.formulations import electric as el
from hevstudy.dp.formulations.common import (
    egu_refuel_price_eur_per_j,
    motor_need,
    with_stage_time,
)
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.powertrain.checks import loss_record, with_model_fit
from hevstudy.powertrain.problem import Buffer, Problem
from hevstudy.results.solution import Solution

REASON_EGU_MAX_POWER = el.FIRST_FORMULATION_REASON + 1
REASON_CHARGER = el.FIRST_FORMULATION_REASON + 2
REASON_NAMES = {
    **el.REASON_NAMES,
    REASON_EGU_MAX_POWER: "EGU above its highest power",
    REASON_CHARGER: "charger power outside its limits (the rest of the two buffers' powers)",
}

#: the options ``solve_buffers_study`` reads from ``solver.options``, with their defaults
STUDY_OPTIONS: dict[str, Any] = {
    "buffer_soc_points": (101, 51),  # SOC points of the first and the second buffer
    "source_points": 21,  # EGU (or charger) power points
    "split_points": 21,  # net power points of the second buffer
    "brake_points": 10,  # friction-brake columns on braking stages
    "max_stage_s": el.MAX_STAGE_S,
    "penalty_eur": 1e4,
}


@dataclass(frozen=True)
class BufferState:
    """One buffer as a state of the DP: its pack transition, SOC grid, start and window."""

    buffer: Buffer
    scale: float
    transition: Any  # engine.BatteryTransition
    grid: StateGrid
    x0: float
    window: tuple[float, float]
    shortfall_eur_per_soc: float
    note: str


@dataclass(frozen=True)
class BuffersDP:
    """The tabulated two-buffer problem and what its solution needs."""

    prob: Problem  # the whole model, both buffers: the record's sizes and component costs
    side: el.ElectricSide  # the shared electric side (stages, motor, charging) of buffer 1
    states: tuple[BufferState, BufferState]
    problem: SeparableProblemND
    split: int  # the buffer whose net power is the split axis (0 or 1)
    p_split_w: np.ndarray  # (S, n_u) its net power per column [W]
    p_rest_w: np.ndarray  # (S, n_u) the other buffer's net power per column [W]
    source_w: np.ndarray  # (S, n_u) EGU or charger power [W]
    fuel_w: np.ndarray  # (S, n_u) [W]
    grid_w: np.ndarray  # (S, n_u) charger power into the bus [W]
    engine_on: np.ndarray  # (S, n_u) bool
    motor_mech_w: np.ndarray  # (S, n_src)
    motor_elec_w: np.ndarray  # (S, n_src)
    wheel_w: np.ndarray  # (S, n_src)
    cost: np.ndarray  # (S, n_u) [EUR]
    reason: np.ndarray  # (S, n_u) int8
    n_src: int
    n_split: int
    start_penalty_eur: float = 0.0
    min_on_s: float = 0.0
    min_off_s: float = 0.0


def _grid_on_bus(prob: Problem) -> bool:
    """The convex's ``grid_on_bus``: no buffer limits its own grid power."""
    ch = prob.charger
    if ch is None:
        return True
    hi, lo = ch.scale.upper * ch.power_max_w, ch.scale.upper * ch.power_min_w
    return all(b.grid_power_max_w >= hi and b.grid_power_min_w <= lo for b in prob.buffers)


def _buffer_state(
    b: Buffer, scale: float, n: int, price_eur_per_j: float | None, prob: Problem
) -> BufferState:
    """The buffer's transition, grid, x0 and window, as ``electric.electric_side`` does."""
    lo, hi = el.soc_window(b)
    grid = StateGrid(lo, hi, int(n))
    if b.initial_cell_energy_j is not None:
        x0 = float(np.clip(el.soc_of_cell_energy(b, b.initial_cell_energy_j), lo, hi))
        note = f"the {b.name} starts at its initial SOC {x0:.4g} and ends at or above it"
    else:
        x0 = 0.5 * (lo + hi)
        note = f"the {b.name} starts at the middle of its window, SOC {x0:.4g}, ends at or above"
    j = int(round((hi - x0) / grid.step))
    if j >= 1:
        # x0 on a grid point, the top of the window on another: the interpolated level of a
        # state in a cell whose lower point lies below the final window is positive, so with
        # x0 inside a cell the DP had to end up to a cell above it (bought with fuel where no
        # charger follows: +2.9 % on the one-long-charge bus at 61 x 31). The grid keeps its
        # step as near as it can and loses less than a step at the bottom of the window.
        h = (hi - x0) / j
        n_al = int(np.floor((hi - lo) / h + 1e-9)) + 1  # at most 2n: h >= step / 2
        grid = StateGrid(hi - (n_al - 1) * h, hi, n_al)
        x0 = float(min(max(x0, grid.lo), grid.hi))
        if grid.lo > lo + 1e-12:
            note += f" (SOC grid from {grid.lo:.4g}, not {lo:.4g}: x0 on a grid point)"
    window = (x0, hi)
    shortfall = 0.0
    if hi - x0 < grid.step:
        window = (hi - grid.step, hi)
        if price_eur_per_j is None:
            raise ConfigError(
                f"the {b.name} starts at the top of its window: a final shortfall needs a "
                "price (no charger)",
                path=f"components.{b.name}.soc_initial",
            )
        inv_c = 0.0 if math.isinf(b.cell_capacitance_f) else 1.0 / b.cell_capacitance_f
        u_top = b.cell_u0_v + x0 * b.cell_charge_max_c * inv_c
        shortfall = float(price_eur_per_j) * scale * b.n_cells * b.cell_charge_max_c * u_top
        note += (
            f"; it ends in the top grid step [{window[0]:.4g}, {hi:.4g}], a final SOC below "
            f"the initial bought back at {shortfall:.4g} EUR per unit SOC"
        )
    return BufferState(
        buffer=b,
        scale=scale,
        transition=el.pack_transition(b, scale),
        grid=grid,
        x0=x0,
        window=window,
        shortfall_eur_per_soc=shortfall,
        note=note,
    )


def _move(bs: BufferState, soc: np.ndarray, p_w: np.ndarray, dt_s: float):
    """Next SOC and reason code of the buffer from SOCs ``soc`` (n,) at net powers ``p_w``
    (any shape) over ``dt_s``: the kernel's battery equation and limits (engine.as_callback)
    with the stage's own OCV change (``electric.pack_current_a``: the stage's energy balance is
    exact, where the kernel's start-of-stage form gave a supercapacitor at 400 A 7 % of a 1 s
    stage's energy for free), shape (n,) + p_w.shape."""
    tr = bs.transition
    x = np.asarray(soc, float).reshape((-1,) + (1,) * np.ndim(p_w))
    p = np.asarray(p_w, float)[None]
    i = el.pack_current_a(tr, x + 0 * p, p + 0 * x, dt_s)
    reason = np.zeros(i.shape, np.int8)
    bad = ~np.isfinite(i)
    reason[bad] = K.REASON_BATTERY_POWER
    ia = np.where(bad, 0.0, i)
    # a power put exactly on a limit (the split grid's bands) must pass it: 1e-12 of slack
    reason[~bad & (p + 0 * x > 0) & (np.abs(ia) > tr.i_max_dis_A * (1.0 + 1e-12))] = (
        K.REASON_BATTERY_DISCHARGE_CURRENT
    )
    reason[~bad & (p + 0 * x <= 0) & (np.abs(ia) > tr.i_max_chg_A * (1.0 + 1e-12))] = (
        K.REASON_BATTERY_CHARGE_CURRENT
    )
    nxt = x - ia * (dt_s / tr.capacity_As)
    return nxt, reason


def _stage_limits_w(bs: BufferState, dt_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The buffer's current-limit powers at the bottom and the top of its window per stage of
    ``dt_s`` (S,) [W], each shape (S, 2): ``electric.terminal_power_limits_w`` with the
    stage's OCV change, as ``_move`` takes it."""
    ends = np.array([[bs.grid.lo, bs.grid.hi]])
    lo, hi = el.terminal_power_limits_w(bs.transition, ends, np.asarray(dt_s, float)[:, None])
    shape = (np.size(dt_s), 2)
    return np.broadcast_to(lo, shape).copy(), np.broadcast_to(hi, shape).copy()


def _split_grid(
    lo: np.ndarray, hi: np.ndarray, bs: BufferState, n: int, dt_s: np.ndarray
) -> np.ndarray:
    """The split buffer's net powers per (stage, source column) [W], shape lo.shape + (n,):
    a quarter of the points each in the bands where its discharge and its charge current
    limits lie over its window (between the bottom and the top of the window, per stage of
    ``dt_s``), the rest uniform over [lo, hi]. The optimum rides those limits: with a uniform
    9-point grid the battery of the reduced one-long-charge bus gave 26.7 kW where its limit is
    34.3 kW, the supercapacitor drained and the EGU ran."""
    lim_lo, lim_hi = _stage_limits_w(bs, dt_s)
    nb = n // 4 if n >= 8 else 0
    n_uni = n - 2 * nb
    t = np.linspace(0.0, 1.0, n_uni)
    parts = [lo[..., None] + (hi - lo)[..., None] * t]
    if nb:
        tb = np.linspace(0.0, 1.0, nb)
        for lim in (lim_hi, lim_lo):
            a, b = lim.min(axis=1)[:, None, None], lim.max(axis=1)[:, None, None]
            band = a + (b - a) * tb
            parts.append(np.clip(band, lo[..., None], hi[..., None]))
    return np.sort(np.concatenate(parts, axis=-1), axis=-1)


def from_problem(
    prob: Problem,
    *,
    names: Mapping[str, str] | None = None,
    buffer_soc_points: tuple[int, int] = (101, 51),
    source_points: int = 21,
    split_points: int = 21,
    brake_points: int = 10,
    max_stage_s: float = el.MAX_STAGE_S,
    start_penalty_eur: float = 0.0,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
) -> BuffersDP:
    """Tabulate the two-buffer series model for the n-state engine (module docstring).

    With a start penalty [EUR] or least on/off times [s] the engine state is a mode (off, on:
    each mode keeps only its columns; with the times, the counter modes of
    ``dp.engine.held_modes``); the columns already say whether the engine runs, so the
    solution reads the engine state from them."""
    if prob.topology != "series":
        raise ConfigError("the two-buffer DP takes a series powertrain", path="topology")
    if len(prob.buffers) != 2:
        raise ConfigError(
            f"the two-buffer DP takes two buffers, the study has {len(prob.buffers)}",
            path="components",
        )
    if not _grid_on_bus(prob):
        raise ConfigError(
            "the two-buffer DP feeds the charger to the electric bus; a buffer with its own "
            "grid power limit is not in it",
            path="components",
            hint="remove the buffers' own grid limits, or use method: convex",
        )
    n1, n2 = (int(v) for v in buffer_soc_points)
    if min(n1, n2) < 3 or source_points < 2 or split_points < 2 or brake_points < 1:
        raise ConfigError(
            f"two-buffer DP grid too small: {n1} x {n2} SOC points, {source_points} source, "
            f"{split_points} split points, {brake_points} brake columns",
            path="solver.options.buffer_soc_points",
        )
    prob.check()
    scales = el.fixed_scales(prob, names)
    b1, b2 = prob.buffers
    for b in (b1, b2):
        if not b.cell_resistance_ohm > 0:
            raise ConfigError(
                "the DP's buffer model needs a cell resistance > 0",
                path=f"components.{b.name}.cell.resistance_ohm",
            )
    # the shared electric side: the model with the first buffer, the second's mass kept
    d = prob.demand
    m2 = b2.mass_kg_fixed + b2.mass_kg_per_scale * scales[b2.name]
    one = replace(prob, buffers=(b1,), demand=replace(d, mass_fixed_kg=d.mass_fixed_kg + m2))
    side = el.electric_side(
        one,
        names=names,
        n_soc=n1,
        n_u=source_points,
        n_brake=brake_points,
        max_stage_s=max_stage_s,
        energy_price_eur_per_j=None,
    )
    price = None
    if prob.charger is not None:
        price = prob.economy.electricity_price_eur_per_kwh / el.J_PER_KWH / prob.charger.efficiency
    elif prob.engine is not None:
        price = egu_refuel_price_eur_per_j(prob)
    st1 = _buffer_state(b1, scales[b1.name], n1, price, prob)
    st2 = _buffer_state(b2, scales[b2.name], n2, price, prob)
    S = side.n
    n_g = int(source_points)
    n_src = n_g + int(brake_points)

    # the motor and the bus need with the engine off (series.py)
    moving = side.moving
    p_mm, motor_ok, p_me, p_need, wheel = motor_need(side)

    # what the two buffers accept together somewhere in their windows, per stage [W] (the
    # stage's OCV change makes a long stage's charge limit dearer, _move)
    dt = side.stages.dt_s
    hulls = []
    for bs in (st1, st2):
        lo, hi = _stage_limits_w(bs, dt)
        hulls.append((lo.min(axis=1), hi.max(axis=1)))
    d_lo = hulls[0][0] + hulls[1][0]
    d_hi = hulls[0][1] + hulls[1][1]

    src = np.zeros((S, n_src))
    fuel = np.zeros((S, n_src))
    grid_w = np.zeros((S, n_src))
    on = np.zeros((S, n_src), bool)
    mech = np.repeat(p_mm[:, None], n_src, axis=1)
    elec = np.repeat(p_me[:, None], n_src, axis=1)
    whl = np.repeat(wheel[:, None], n_src, axis=1)
    need = np.repeat(p_need[:, None], n_src, axis=1)  # bus draw before the source [W]
    rsn = np.zeros((S, n_src), np.int8)
    eng = prob.engine
    driving = ~side.charging
    given = eng is not None and eng.on is not None
    on_given = side.stages.expand(np.asarray(eng.on, bool)) if given else None  # type: ignore[union-attr]
    may_run = driving & ~side.parked if eng is not None else np.zeros(S, bool)
    if on_given is not None:
        must_run, may_run = on_given & driving, on_given & driving
    else:
        must_run = side.performance & may_run
    if eng is not None:
        s_g = scales["engine"]
        g_lo = np.maximum(eng.power_min_w * s_g, p_need - d_hi)
        g_hi = np.minimum(eng.power_max_w * s_g, p_need - d_lo)
        g_hi = np.maximum(g_hi, g_lo)
        t = np.where(
            (g_lo > 0)[:, None],
            np.linspace(0.0, 1.0, n_g - 1)[None, :],
            np.linspace(0.0, 1.0, n_g)[None, 1:],
        )
        g = np.concatenate([np.zeros((S, 1)), g_lo[:, None] + (g_hi - g_lo)[:, None] * t], axis=1)
        f_on = g + eng.loss_a0_w * s_g + eng.loss_a1 * g + eng.loss_a2_per_w * g * g / s_g
        src[:, :n_g] = g
        on[:, 1:n_g] = True
        on[:, 0] = must_run
        fuel[:, :n_g] = np.where(on[:, :n_g], f_on, 0.0)
        rsn[:, :n_g][~may_run[:, None] & on[:, :n_g]] = el.REASON_ENGINE_OFF
        rsn[:, :n_g][must_run[:, None] & ~on[:, :n_g] & (rsn[:, :n_g] == 0)] = el.REASON_ENGINE_ON
        over = on[:, :n_g] & (g > eng.power_max_w * s_g * (1 + 1e-12)) & (rsn[:, :n_g] == 0)
        rsn[:, :n_g][over] = REASON_EGU_MAX_POWER
    else:
        rsn[:, 1:n_g] = el.REASON_UNUSED
    rsn[:, :n_g][~motor_ok[:, None] & (rsn[:, :n_g] == 0)] = el.REASON_MOTOR
    # charging stages: the charger power into the bus, engine off
    chg = np.flatnonzero(side.charging)
    if chg.size:
        u = el.charger_grid_w(side)
        src[chg, :n_g] = u[None, :]
        grid_w[chg, :n_g] = u[None, :]
        fuel[chg, :n_g] = 0.0
        on[chg, :n_g] = False
        rsn[chg, :n_g] = np.where(motor_ok[chg, None], 0, el.REASON_MOTOR)
    # braking stages: friction-brake columns, engine off (on at its lowest power where it must)
    p_full = np.where(moving & (p_mm < 0), p_mm, 0.0)
    brk = (p_full < 0) & ~side.charging
    rsn[:, n_g:] = el.REASON_UNUSED
    bi = np.flatnonzero(brk)
    if bi.size:
        r = np.arange(brake_points) / brake_points
        pm = p_full[bi, None] * r[None, :]
        pe = el.motor_electric_w(side, pm, moving[bi], bi)
        mech[bi, n_g:] = pm
        elec[bi, n_g:] = pe
        whl[bi, n_g:] = el.wheel_power_w(side, pm)
        need[bi, n_g:] = pe + side.aux_w[bi, None]
        rsn[bi, n_g:] = 0
        if eng is not None and np.any(must_run[bi]):
            s_g = scales["engine"]
            gm = eng.power_min_w * s_g
            mr = bi[must_run[bi]]
            src[mr, n_g:] = gm
            on[mr, n_g:] = True
            fuel[mr, n_g:] = (
                gm + eng.loss_a0_w * s_g + eng.loss_a1 * gm + eng.loss_a2_per_w * gm**2 / s_g
            )

    # the split: the net power of the buffer with the narrower power range, per stage and
    # source column on a grid over what both buffers can take there; the other buffer takes
    # the rest of the bus balance exactly (with a tiny battery beside a large supercapacitor, a
    # gridded supercapacitor power would leave the battery a rest it cannot take). On a long
    # stage a buffer's average power is also bounded by its window's energy over the stage:
    # without that bound a 60 s charging stage had two usable split points of 11
    # the split buffer: the narrower power range at the kernel's form (dt = 0), as before the
    # stage-length limits (a supercapacitor's charge limit grows with the stage's length)
    widths = []
    for bs in (st1, st2):
        lo0, hi0 = _stage_limits_w(bs, np.zeros(1))
        widths.append(float(np.max(hi0)) - float(np.min(lo0)))
    split = int(np.argmin(widths))
    other = 1 - split

    def bounds(i: int) -> tuple[np.ndarray, np.ndarray]:
        bs = (st1, st2)[i]
        e_lo, e_hi = el.pack_energy_j(bs.buffer, bs.scale, np.array([bs.grid.lo, bs.grid.hi]))
        usable = float(e_hi - e_lo)
        return np.maximum(hulls[i][0], -usable / dt), np.minimum(hulls[i][1], usable / dt)

    s_lo, s_hi = bounds(split)
    o_lo, o_hi = bounds(other)
    bus = need - src  # (S, n_src): what the two buffers supply together [W]
    lo = np.maximum(s_lo[:, None], bus - o_hi[:, None])
    hi = np.minimum(s_hi[:, None], bus - o_lo[:, None])
    hi = np.maximum(hi, lo)  # empty: the points collapse (and fail the limits)
    t_s = np.linspace(0.0, 1.0, int(split_points))
    p_split = _split_grid(lo, hi, (st1, st2)[split], int(split_points), dt)  # (S, n_src, n_split)
    # the point where the narrower buffer takes the whole bus power (the other idles) in place
    # of the nearest: without it the other buffer took every gridding rest, and the
    # supercapacitor drifted empty before a peak on the one-long-charge bus (the EGU had to run)
    inside = (bus >= lo) & (bus <= hi)
    near = np.argmin(np.abs(p_split - bus[:, :, None]), axis=2)
    si, ci = np.nonzero(inside)
    p_split[si, ci, near[si, ci]] = bus[si, ci]
    n_sp = int(split_points)
    n_u = n_src * n_sp
    p_rest = bus[:, :, None] - p_split

    def per_u(a: np.ndarray) -> np.ndarray:
        return np.repeat(a[:, :, None], n_sp, axis=2)

    grid3, fuel3, src3, on3, rsn3 = (per_u(a) for a in (grid_w, fuel, src, on, rsn))
    if chg.size:
        # charging stages, the friction-brake slots: the narrower buffer's power crowded
        # between its charge limits at the two ends of its window (the optimum charges at
        # that limit; a gridded charger power beside it loses up to a step of charge), the
        # other buffer's power on its grid (0 included), the charger takes the rest
        bs = (st1, st2)[split]
        lim = _stage_limits_w(bs, dt[chg])[0]  # (n_chg, 2): the charge limit per stage
        tv = np.linspace(0.0, 1.0, n_src - n_g)
        lv = lim.min(axis=1)[:, None] + (lim.max(axis=1) - lim.min(axis=1))[:, None] * tv
        pb = np.maximum(lv, s_lo[chg, None])  # (n_chg, n_brake)
        po = o_lo[chg, None] + (o_hi - o_lo)[chg, None] * t_s[None, :]  # (n_chg, n_split)
        po[np.arange(chg.size), np.argmin(np.abs(po), axis=1)] = np.where(
            (o_lo[chg] < 0) & (o_hi[chg] > 0), 0.0, po[np.arange(chg.size), 0]
        )
        p_split[chg, n_g:, :] = pb[:, :, None]
        p_rest[chg, n_g:, :] = po[:, None, :]
        ch_w = need[chg, n_g:, None] - pb[:, :, None] - po[:, None, :]
        tol = 1e-9 * max(abs(side.p_grid_hi_w), 1.0)
        ok = (ch_w >= side.p_grid_lo_w - tol) & (ch_w <= side.p_grid_hi_w + tol)
        grid3[chg, n_g:, :] = ch_w
        src3[chg, n_g:, :] = ch_w
        fuel3[chg, n_g:, :] = 0.0
        on3[chg, n_g:, :] = False
        rsn3[chg, n_g:, :] = np.where(
            ok & motor_ok[chg, None, None], 0, np.where(ok, el.REASON_MOTOR, REASON_CHARGER)
        )
    p_split_u = p_split.reshape(S, n_u)
    p_rest = p_rest.reshape(S, n_u)
    grid_u, fuel_u, src_u, on_u = (a.reshape(S, n_u) for a in (grid3, fuel3, src3, on3))
    cost = (
        fuel_u * el.fuel_eur_per_j(side)
        + el.plug_power_w(side, grid_u) * el.electricity_eur_per_j(side)
    ) * dt[:, None]
    reason = rsn3.reshape(S, n_u).astype(np.int8)
    states = (st1, st2)

    def power(k: int, i: int) -> np.ndarray:
        """Net power of buffer i per column at stage k [W]."""
        return p_split_u[k] if i == split else p_rest[k]

    # the engine state as a mode: mode off keeps the columns with the engine off, mode on those
    # with it running; each augmented mode of the counter uses its base mode's columns
    held_times = min_on_s > 0 or min_off_s > 0
    if held_times and given:
        raise ConfigError(
            "least on/off times apply to a free engine schedule; this study gives the "
            "schedule (engine.on)",
            path="engine.min_on_s",
            hint="set min_on_s and min_off_s to 0 or leave the schedule to the DP",
        )
    two_modes = eng is not None and not given and (start_penalty_eur > 0 or held_times)
    modes, mode0, base = Modes(), 0, np.zeros(1, np.int64)
    reason_m = reason[None]  # (base modes, S, n_u)
    if two_modes:
        modes = Modes.free(("off", "on"), np.array([[0.0, start_penalty_eur], [0.0, 0.0]]))
        base = np.arange(2)
        unused = np.int8(el.REASON_UNUSED)
        reason_m = np.stack(
            [
                np.where(on_u & (reason == 0), unused, reason),
                np.where(~on_u & (reason == 0), unused, reason),
            ]
        ).astype(np.int8)
        if held_times:
            held = held_modes(
                modes, (False, True), hold_stages(min_on_s, dt), hold_stages(min_off_s, dt)
            )
            modes, base, mode0 = held.modes, held.base, held.initial(0)
    n_m = modes.n
    reason_k = np.ascontiguousarray(reason_m[base].transpose(1, 0, 2))  # (S, n_m, n_u)

    def stage(k: int) -> SeparableStage:
        moves = [
            _move(bs, bs.grid.points, power(k, i), float(dt[k])) for i, bs in enumerate(states)
        ]
        return SeparableStage(
            next_states=tuple(
                np.repeat(m[0][:, None, :], n_m, axis=1) if n_m > 1 else m[0][:, None, :]
                for m in moves
            ),
            reasons=tuple(
                np.repeat(m[1][:, None, :], n_m, axis=1) if n_m > 1 else m[1][:, None, :]
                for m in moves
            ),
            cost=np.repeat(cost[k][None, :], n_m, axis=0),
            reason=reason_k[k],
        )

    def next_point(k: int, i: int, x: float):
        nx, r = _move(states[i], np.array([x]), power(k, i), float(dt[k]))
        return nx[0][None, :], r[0][None, :], 0.0

    terminal = None
    if st1.shortfall_eur_per_soc > 0 or st2.shortfall_eur_per_soc > 0:

        def terminal(xs: tuple[np.ndarray, ...], mode: int) -> np.ndarray:
            return st1.shortfall_eur_per_soc * np.maximum(
                st1.x0 - np.asarray(xs[0], float), 0.0
            ) + st2.shortfall_eur_per_soc * np.maximum(st2.x0 - np.asarray(xs[1], float), 0.0)

    problem = SeparableProblemND(
        grids=(st1.grid, st2.grid),
        n_stages=S,
        controls=(np.arange(n_src, dtype=float), t_s),
        stage=stage,
        next_point=next_point,
        x0=(st1.x0, st2.x0),
        windows=(st1.window, st2.window),
        reason_names=REASON_NAMES,
        terminal_cost=terminal,
        stage_costs=lambda k: (np.repeat(cost[k][None, :], n_m, axis=0), reason_k[k]),
        modes=modes,
        mode0=mode0,
    )
    return BuffersDP(
        prob=prob,
        side=side,
        states=(st1, st2),
        problem=problem,
        split=split,
        p_split_w=p_split_u,
        p_rest_w=p_rest,
        source_w=src_u,
        fuel_w=fuel_u,
        grid_w=grid_u,
        engine_on=on_u,
        motor_mech_w=mech,
        motor_elec_w=elec,
        wheel_w=whl,
        cost=cost,
        reason=reason,
        n_src=n_src,
        n_split=int(split_points),
        start_penalty_eur=float(start_penalty_eur) if two_modes else 0.0,
        min_on_s=float(min_on_s) if two_modes else 0.0,
        min_off_s=float(min_off_s) if two_modes else 0.0,
    )


def solve_buffers(
    prob: Problem,
    *,
    names: Mapping[str, str] | None = None,
    buffer_soc_points: tuple[int, int] = (101, 51),
    source_points: int = 21,
    split_points: int = 21,
    brake_points: int = 10,
    max_stage_s: float = el.MAX_STAGE_S,
    penalty_eur: float = 1e4,
    memory_limit_bytes: int | None = None,
    start_penalty_eur: float = 0.0,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
) -> Solution:
    """Energy management of a fixed two-buffer series design by DP (module docstring)."""
    t0 = time.perf_counter()
    dp = from_problem(
        prob,
        names=names,
        buffer_soc_points=buffer_soc_points,
        source_points=source_points,
        split_points=split_points,
        brake_points=brake_points,
        max_stage_s=max_stage_s,
        start_penalty_eur=start_penalty_eur,
        min_on_s=min_on_s,
        min_off_s=min_off_s,
    )
    try:
        res = solve_nd(dp.problem, memory_limit_bytes=memory_limit_bytes, penalty=penalty_eur)
    except InfeasibleDesign as exc:
        raise InfeasibleDesign(with_stage_time(exc.message, dp.side), hint=exc.hint) from None
    return solution(dp, res, solve_time_s=time.perf_counter() - t0)


def solution(dp: BuffersDP, res: DPResultND, *, solve_time_s: float) -> Solution:
    """The ``Solution`` of a two-buffer solve, with the convex record's columns per buffer."""
    side, st = dp.side, dp.side.stages
    prob = side.prob
    d = prob.demand
    S = st.n
    s_idx = np.arange(S)
    src_i = res.u_index[:, 0].astype(np.int64)
    spl_i = res.u_index[:, 1].astype(np.int64)
    col = src_i * dp.n_split + spl_i

    def pick(a: np.ndarray) -> np.ndarray:
        return a[s_idx, src_i]

    def pick_u(a: np.ndarray) -> np.ndarray:
        return a[s_idx, col]

    fuel = pick_u(dp.fuel_w)
    grid = pick_u(dp.grid_w)
    plug = el.plug_power_w(side, grid)
    on = pick_u(dp.engine_on)
    p_sp, p_re = dp.p_split_w[s_idx, col], dp.p_rest_w[s_idx, col]
    dt = st.dt_s
    p_net = (p_sp, p_re) if dp.split == 0 else (p_re, p_sp)
    short = [max(bs.x0 - float(res.x[-1, i]), 0.0) for i, bs in enumerate(dp.states)]
    short_eur = sum(bs.shortfall_eur_per_soc * s for bs, s in zip(dp.states, short))
    acc = el.operating(prob, dt, fuel, plug, short_eur)
    # the sizes and component costs of the whole design: ``side.prob`` is the one-buffer copy
    # (the second buffer only as mass), which left the supercapacitor's cost out of the city
    # bus's total (16.71 EUR/100 km read where the design costs 17.39)
    full = dp.prob
    scales = {**side.scales}
    for bs in dp.states:
        scales[bs.buffer.name] = bs.scale
    comp = el.component_costs(full, scales)
    comp_total = float(sum(comp.values()))

    def iv(a: np.ndarray) -> np.ndarray:
        return st.per_interval(np.asarray(a, float))

    wheel = pick(dp.wheel_w)
    traj: dict[str, np.ndarray] = {
        **el.drivetrain_columns(side, wheel, pick(dp.motor_mech_w), pick(dp.motor_elec_w)),
        "engine_on": iv(on.astype(float)),
        "P_engine_elec_kw": iv(np.where(side.charging, 0.0, pick_u(dp.source_w))) / el.KW,
        "P_fuel_kw": iv(fuel) / el.KW,
    }
    if prob.charger is not None:
        traj["P_charger_plug_kw"] = iv(plug) / el.KW
        traj["P_charger_bus_kw"] = iv(grid) / el.KW
    extra: dict[str, Any] = {}
    x_iv_idx = np.append(st.start, S)
    max_err = 0.0
    for i, bs in enumerate(dp.states):
        b, nm = bs.buffer, bs.buffer.name
        soc = res.x[:-1, i]
        fl = el.buffer_flows_w(b, bs.scale, soc, p_net[i], dt)
        x_iv = res.x[x_iv_idx, i]
        traj[f"E_{nm}_kwh"] = el.pack_energy_j(b, bs.scale, x_iv)[:-1] / el.J_PER_KWH
        traj[f"soc_{nm}"] = x_iv[:-1]
        traj[f"P_{nm}_internal_kw"] = iv(fl["internal_w"]) / el.KW
        traj[f"P_{nm}_loss_kw"] = iv(fl["loss_w"]) / el.KW
        traj[f"P_{nm}_grid_kw"] = np.zeros(d.n)
        traj[f"P_{nm}_terminal_kw"] = iv(p_net[i]) / el.KW
        traj[f"I_{nm}_cell_a"] = iv(fl["current_a"])
        extra[f"final_soc_{nm}"] = float(res.x[-1, i])
        extra[f"initial_soc_{nm}"] = float(res.x[0, i])
        extra[f"soc_range_used_{nm}"] = [float(np.min(res.x[:, i])), float(np.max(res.x[:, i]))]
        extra[f"charged_energy_kwh_{nm}"] = (
            float(dt @ (side.charging * np.maximum(-fl["internal_w"], 0.0))) / el.J_PER_KWH
        )
        extra[f"final_shortfall_soc_{nm}"] = short[i]
        max_err = max(
            max_err,
            float(
                np.nanmax(
                    np.abs(fl["loss_w"] - fl["loss_convex_w"])
                    / np.maximum(np.abs(fl["internal_w"]), 1.0)
                )
            ),
        )
    g1, g2 = dp.problem.grids
    extra.update(
        {
            **el.energy_record(side, acc, comp, dt, wheel),
            **el.engine_record(on, dt),
            "terminal": "; ".join(bs.note for bs in dp.states),
            "final_shortfall_eur": el.shortfall_eur(prob, short_eur),
            "dp_grid": [g1.n, g2.n, dp.n_src, dp.n_split],
            "dp_brake_columns": dp.n_src - side.n_u,
            "dp_stages": int(S),
            "dp_max_loss_form_error": max_err,
            "dp_method": res.method,
            "dp_evals": res.evals,
            "dp_backward_s": res.backward_s,
            "dp_forward_s": res.forward_s,
            "dp_setup_s": res.setup_s,
            "dp_memory_bytes": res.memory_bytes,
            "dp_threads": res.threads,
            "dp_status": res.status,
            "final_window": [list(bs.window) for bs in dp.states],
            "engine_schedule": "given"
            if prob.engine is not None and prob.engine.on is not None
            else "free",
            "start_penalty_eur": dp.start_penalty_eur,
            "min_on_s": dp.min_on_s,
            "min_off_s": dp.min_off_s,
        }
    )
    if res.notes:
        extra["dp_notes"] = list(res.notes)
    # the model's loss check, as the convex record has it
    extra["loss_check"], extra["warnings"] = loss_record(full, traj)
    msg = "; ".join(
        [
            "series DP with two buffers (SOC x SOC; EGU or charger power x the "
            f"{dp.states[dp.split].buffer.name}'s power; engine on/off free)",
            *(bs.note for bs in dp.states),
            *res.notes,
        ]
    )
    return Solution(
        method="dp",
        status=res.status,
        sizes=el.sizes(full, scales),
        **acc.solution_fields(comp_total),
        solve_time_s=solve_time_s,
        trajectories=traj,
        extra=extra,
        message=msg,
    )


# --------------------------------------------------------------------------------------------
# the study adapter
# --------------------------------------------------------------------------------------------


def study_arguments(
    study: Any, cycle: Any, file: str | None = None
) -> tuple[Problem, dict[str, str], dict[str, Any]]:
    """The model of a two-buffer series study and the keyword arguments of
    :func:`solve_buffers` from ``STUDY_OPTIONS`` in ``solver.options``."""
    from hevstudy.powertrain.model import study_problem

    if study.topology != "series":
        raise ConfigError("the two-buffer DP takes a series powertrain", file=file, path="topology")
    prob, names = study_problem(study, cycle)
    egu = study.components.get(names.get("engine", ""))
    pen_eur, min_on, min_off = 0.0, 0.0, 0.0
    if egu is not None:
        # the start penalty as that many grams of fuel in the objective, as the series DP
        per_g = prob.economy.fuel_price_per_g(study.prices.fuel_density_kg_per_l)
        pen_eur = float(egu.start_penalty_g) * per_g
        min_on, min_off = float(egu.min_on_s), float(egu.min_off_s)
    opts = {
        **STUDY_OPTIONS,
        **{k: v for k, v in dict(study.solver.options or {}).items() if k in STUDY_OPTIONS},
    }
    pts = opts["buffer_soc_points"]
    kwargs = {
        "names": names,
        "buffer_soc_points": (int(pts[0]), int(pts[1])),
        "source_points": int(opts["source_points"]),
        "split_points": int(opts["split_points"]),
        "brake_points": int(opts["brake_points"]),
        "max_stage_s": float(opts["max_stage_s"]),
        "penalty_eur": float(opts["penalty_eur"]),
        "start_penalty_eur": pen_eur,
        "min_on_s": min_on,
        "min_off_s": min_off,
    }
    return prob, names, kwargs


def prepare_buffers_study(study: Any, cycle: Any, file: str | None = None) -> BuffersDP:
    """The tabulated problem of a two-buffer study, not solved (for ``validate``), with the
    engine's memory estimate checked against the memory available."""
    from hevstudy.dp.engine_nd import _check_memory

    prob, _, kw = study_arguments(study, cycle, file)
    kw.pop("penalty_eur")
    try:
        dp = from_problem(prob, **kw)
        _check_memory(dp.problem, None)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    return dp


def solve_buffers_study(study: Any, cycle: Any, file: str | None = None) -> Solution:
    """Solve a two-buffer series study by DP; the record as the convex adapter's."""
    from hevstudy.powertrain.record import study_record

    prob, names, kw = study_arguments(study, cycle, file)
    try:
        sol = solve_buffers(prob, **kw)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    extra = dict(sol.extra)
    extra["start_penalty_eur_total"] = extra["start_penalty_eur"] * extra["engine_starts"]
    return with_model_fit(study_record(replace(sol, extra=extra), prob, dict(names), cycle), study)


def memory_bytes(dp: BuffersDP) -> int:
    """What the solve of ``dp`` will need [bytes] (``engine_nd.memory_estimate_nd``)."""
    return memory_estimate_nd(dp.problem)


__all__ = [
    "STUDY_OPTIONS",
    "BuffersDP",
    "from_problem",
    "prepare_buffers_study",
    "solve_buffers",
    "solve_buffers_study",
    "study_arguments",
]
