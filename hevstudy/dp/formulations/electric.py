"""The electric side of every topology DP built from the method-neutral model (``Problem``).

A topology formulation (``series.py``; the parallel one) tabulates its own drive-side controls;
this module supplies what the topologies share, accounted exactly as the convex method
(``hevstudy.convex.build`` / ``post``) does, so that both methods solve the same model:

* the one buffer as the engine's :class:`BatteryTransition` over SOC, its state grid, the
  terminal condition (:func:`electric_side` -> :class:`ElectricSide`);
* fixed sizes (:func:`fixed_scales`), the vehicle mass, the motor's electrical power
  (:func:`motor_electric_w`), stage splitting of long standstill steps;
* the charging stages, the friction-brake columns, the stage cost in EUR
  (:func:`fill_charging`, :func:`fill_braking`, :func:`stage_tables`);
* the :class:`hevstudy.results.solution.Solution` of a solve (:func:`solution`).

API, in the order a formulation uses it
---------------------------------------
``side = electric_side(prob, names=..., n_soc=..., n_u=..., soc_initial=None)``
    Checks (one buffer, every scale fixed) and builds the transition, grid, stages
    (``side.stages``: DP stage -> model interval) and the per-stage signals the formulation
    needs: ``side.aux_w``, ``side.charging``, ``side.parked``, ``side.moving``,
    ``side.performance``, ``side.demand_w``, ``side.p_in_w`` (the final-drive input the
    wheels ask for), ``side.kinetic_w``, ``side.motor_bounds_w()``, ``side.drive_hull_w()``
    (the buffer's power range over its window, for per-stage control bounds);
    ``motor_electric_w(side, p_mm, active)`` the motor's electrical power.
``sig = new_signals(side, n_modes)``
    :class:`StageSignals`, arrays of shape (S, n_modes, side.n_cols), every column
    "unused" (reason ``REASON_UNUSED``) until filled. Columns ``0 .. n_u-1`` are the
    formulation's controls (on charging stages: the charger power); columns
    ``n_u .. n_u + n_brake - 1`` are the friction-brake columns (braking stages only).
``fill_charging(sig, side, p_need_w, motor_mech_w, mode)``
    Charging stages: the charger power grid, engine off. ``p_need_w`` (S,) is the bus
    power the rest of the powertrain draws there with the engine off [W], ``motor_mech_w``
    (S,) the motor's mechanical power there (0 at standstill) [W].
``fill_braking(sig, side, p_mm_full_w, active, mode)``
    Friction-brake columns on braking stages (see "Braking" below).
The formulation fills its own columns (``sig.drive_w`` = the buffer's net power from storage
``P_s - L`` [W], ``fuel_w``, ``engine_w``, ``engine_on``, ``motor_mech_w``, ``motor_elec_w``,
``wheel_w``, ``reason``), then
``tab = stage_tables(sig, side)`` (cost in EUR per stage), ``res = engine.solve(...)`` on
``TabulatedProblem(side.grid, tab, side.transition, side.x0, modes)`` with ``side.window``, and
``solution(side, sig, res, ...)`` (pass ``terminal_cost=side.terminal_cost`` to the
engine when ``side.shortfall_eur_per_soc > 0``, see ``electric_side``).

Reason codes 8..15 belong to this module; formulations use 16 and up.

The buffer
----------
The convex cell (eq. 12-18): OCV ``u = u0 + q / C``, series R, ``s n0`` identical cells. The
pack is written for the engine as ``s n0`` cells in series: pack OCV ``s n0 u`` (linear in SOC,
so a two-point table is exact), pack resistance ``s n0 R``, capacity ``q_max`` (one cell's
charge, SOC = q / q_max as in the convex record), current limits those of one cell (the
pack current is the cell current; ``"symmetric"`` uses max(i_max, -i_min) both ways, as eq.
19). The kernel's loss ``r Ib^2`` is then ``R P_s^2 / (s n0 u^2) = R P_s^2 / (s n0 u0^2 + 2E/C)``,
the convex's (``buffer_flows_w`` computes both, tests compare them). Any series/parallel
arrangement gives the same loss; this one keeps the kernel's numbers O(100 V).

The kernel integrates the charge with the current at the start of the stage and takes the
stage's power at the OCV of its start; the convex integrates the energy with ``P_s`` (and takes
the loss at the step's mid-point energy where the OCV moves within a step,
``build.loss_energy_weight``). The kernel's form is off by ``s n0 (i dt)^2 / (2C)`` per stage,
``dU / (2u)`` of the stage's energy with dU the OCV change over the stage, in its favour both
ways. For a battery's 1 s driving steps that is below 1e-4; a supercapacitor's reaches 7 %,
and the one-buffer record warns (``start_of_stage_warning``). ``pack_current_a`` with the
stage length takes the change exactly (an OCV moving by ``k I dt`` acts as a resistance
``k dt / 2``): the two-buffer DP's moves use it. On a 600 s charging step the start form
reaches ~1 %, so stages longer than ``max_stage_s`` (default 60 s) are split into equal sub-stages
(same powers: the convex assumes constant power over its interval, the DP may choose one per
sub-stage; on configs/series_phev.yaml, whose charger delivers at most 1.5 kW, splitting
its 600 s steps moved the operational cost by 1.4e-4). The trajectories are reported per
model interval (time-weighted means).

Braking
-------
The convex relaxation lets the friction brake take any share of the braking power
(``P_in >= eta * demand``, eq. 38, 44). The DP offers it through ``n_brake`` friction-brake
columns on braking stages (the motor could regenerate, ``P_Mm,full < 0``): engine off, motor
at ``r P_Mm,full`` for shares ``0 <= r < 1`` (r = 0: all on the friction brake; r = 1 is the
formulation's own engine-off column): ``r = i / n_brake``, or, where the charge-current limit
can bind, half of them crowded between the shares where it binds at the bottom and the top
of the window (``brake_fractions``: the optimum rides that limit; on configs/series_phev.yaml
the uniform shares braked 13 % more than the convex, these 2 %). Elsewhere the columns are
unused and the kernel skips them (table-masked), so they cost nothing off braking stages. A
full battery then brakes by friction instead of being infeasible.

Stages
------
Charging stages (``charger.available``): the control is the power the charger delivers to
the buffer, ``n_u`` points over [max(P_B,min, P_C,min s_C), min(P_B,max, P_C,max s_C)] (0
included), the engine off; cost = electricity price x plug power x dt, plug power =
delivered / efficiency (x efficiency when delivering to the grid, eq. 48). Parked stages
(``demand.parked``): no driving, the engine off, the auxiliary load as the model gives it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hevstudy.dp import kernels as K
from hevstudy.dp.engine import (
    AdditiveTransition,
    BatteryTransition,
    DPResult,
    StageTables,
    StateGrid,
    diagnostics,
)
from hevstudy.errors import ConfigError
from hevstudy.physics.buffers import (
    OCV_STEP_SHARE,
    cell_energy_from_charge,
    charge_from_cell_energy,
    dissipation_w,
    loss_denominator_v2,
    open_circuit_voltage,
)
from hevstudy.physics.losses import InterpolatedEfficiencyMap, quadratic_loss
from hevstudy.powertrain.checks import loss_record
from hevstudy.powertrain.problem import Buffer, Problem
from hevstudy.results.solution import Solution

KW = 1e3  # W per kW
J_PER_KWH = 3.6e6

REASON_UNUSED = 8
REASON_ENGINE_OFF = 9
REASON_ENGINE_ON = 10
REASON_MOTOR = 11
REASON_OFF_MAP = 12
REASON_NAMES = {
    REASON_UNUSED: "control column not used on this stage",
    REASON_ENGINE_OFF: "engine off here (parked, charging or the given schedule)",
    REASON_ENGINE_ON: "engine on here (the given schedule or the performance part)",
    REASON_MOTOR: "motor power outside its limits",
    REASON_OFF_MAP: "torque outside the efficiency map (dp_losses: map)",
}
FIRST_FORMULATION_REASON = 16

#: longest DP stage [s]: longer standstill steps are split (module docstring, "The buffer")
MAX_STAGE_S = 60.0


# --------------------------------------------------------------------------------------------
# checks and sizes
# --------------------------------------------------------------------------------------------


def fixed_scales(prob: Problem, names: Mapping[str, str] | None = None) -> dict[str, float]:
    """Every component's scale [-] by model name; ConfigError naming every free one.

    The DP optimises the energy management of one design: sizes are the convex method's job.
    """
    return prob.fixed_scales("the DP optimises", names)


def single_buffer(prob: Problem) -> Buffer:
    """The one buffer; ConfigError naming ``components`` otherwise."""
    if len(prob.buffers) != 1:
        what = (
            "no buffer"
            if not prob.buffers
            else f"{len(prob.buffers)} buffers ({', '.join(b.name for b in prob.buffers)}): "
            "two buffers need a two-state DP"
        )
        raise ConfigError(
            f"the DP formulations take exactly one buffer, the study has {what}",
            path="components",
            hint="use method: convex for several buffers",
        )
    b = prob.buffers[0]
    if not b.cell_resistance_ohm > 0:
        raise ConfigError(
            "the DP's battery model needs a cell resistance > 0",
            path=f"components.{b.name}.cell.resistance_ohm",
        )
    return b


def vehicle_mass_kg(prob: Problem, scales: Mapping[str, float]) -> float:
    """Vehicle mass at the given scales, as the convex's ``mass_expression`` [kg]."""
    return prob.vehicle_mass_kg(scales)


def component_costs(prob: Problem, scales: Mapping[str, float]) -> dict[str, float]:
    """Component cost per 100 km of the design (eq. 31, unweighted) by model name [EUR]."""
    return prob.component_costs_eur_per_100km(scales)


def sizes(prob: Problem, scales: Mapping[str, float]) -> dict[str, dict[str, float]]:
    """The ``Solution.sizes`` of the design, as the convex record writes them
    (``Problem.size_record``)."""
    return prob.size_record(scales)


def kernel_form(
    tables: StageTables, tr: BatteryTransition
) -> tuple[StageTables, AdditiveTransition | BatteryTransition]:
    """The tables and transition the kernel solves: for a constant-OCV buffer (pack OCV and
    resistance the same at every SOC) the SOC step of a terminal power does not depend on the
    SOC, so it is computed here once per (stage, mode, control) and the kernel adds it
    (``AdditiveTransition``: 4.5x faster backward passes than evaluating the battery equation
    per state on tests/test_dp_vs_convex.py's problem); the same equation, limits and reason
    codes as the kernel's battery (``kernels.transition``). Any other buffer is returned as is.
    """
    flat = (
        np.ptp(tr.voc_V) == 0
        and np.ptp(tr.r_dis_ohm) == 0
        and np.ptp(tr.r_chg_ohm) == 0
        and tr.eta_chg == 1.0
        and np.all(tr.r_dis_ohm == tr.r_chg_ohm)
    )
    if not flat:
        return tables, tr
    voc, r = float(tr.voc_V[0]), float(tr.r_dis_ohm[0])
    p = np.asarray(tables.drive, float)
    disc = voc * voc - 4.0 * r * p
    with np.errstate(invalid="ignore", divide="ignore"):
        ib = np.where(disc >= 0, 2.0 * p / (voc + np.sqrt(np.maximum(disc, 0.0))), 0.0)
    reason = tables.reason.copy()
    free = reason == 0
    reason[free & (disc < 0)] = K.REASON_BATTERY_POWER
    reason[free & (disc >= 0) & (p > 0) & (np.abs(ib) > tr.i_max_dis_A)] = (
        K.REASON_BATTERY_DISCHARGE_CURRENT
    )
    reason[free & (disc >= 0) & (p <= 0) & (np.abs(ib) > tr.i_max_chg_A)] = (
        K.REASON_BATTERY_CHARGE_CURRENT
    )
    dsoc = -ib * (np.asarray(tables.dt_s, float)[:, None, None] / tr.capacity_As)
    out = replace(tables, drive=np.where(reason == 0, dsoc, 0.0), reason=reason)
    return out, AdditiveTransition()


# --------------------------------------------------------------------------------------------
# the buffer
# --------------------------------------------------------------------------------------------


def soc_of_cell_energy(b: Buffer, e_cell_j: np.ndarray | float) -> np.ndarray:
    """SOC = q / q_max [-] at cell energy ``e_cell_j`` [J]."""
    q = charge_from_cell_energy(np.asarray(e_cell_j, float), b.cell_u0_v, b.cell_capacitance_f)
    return np.asarray(q / b.cell_charge_max_c)


def pack_energy_j(b: Buffer, scale: float, soc: np.ndarray | float) -> np.ndarray:
    """Pack energy E = s n0 (u0 q + q^2 / 2C) at SOC ``soc`` [J] (eq. 14)."""
    q = np.asarray(soc, float) * b.cell_charge_max_c
    return scale * b.n_cells * cell_energy_from_charge(q, b.cell_u0_v, b.cell_capacitance_f)


def soc_window(b: Buffer) -> tuple[float, float]:
    """SOC bounds of the buffer's energy window (eq. 20) [-]."""
    lo, hi = soc_of_cell_energy(b, np.array([b.cell_energy_min_j, b.cell_energy_max_j]))
    return float(lo), float(hi)


def pack_transition(b: Buffer, scale: float) -> BatteryTransition:
    """The buffer as the engine's battery over SOC (module docstring, "The buffer")."""
    cells = scale * b.n_cells
    inv_c = 0.0 if math.isinf(b.cell_capacitance_f) else 1.0 / b.cell_capacitance_f
    soc = np.array([0.0, 1.0])
    voc = cells * (b.cell_u0_v + soc * b.cell_charge_max_c * inv_c)
    r = np.full(2, cells * b.cell_resistance_ohm)
    r_chg, eta_chg = r, 1.0
    if b.cell_table is not None:  # a tabulated cell (the papers' packs): the table itself
        t = b.cell_table
        soc, voc = t.soc, cells * t.ocv_v
        r, r_chg = cells * t.r_discharge_ohm, cells * t.r_charge_ohm
        eta_chg = t.coulombic_efficiency_charge
    if b.current_limit == "none":
        i_dis = i_chg = np.inf
    elif b.current_limit == "symmetric":
        i_dis = i_chg = max(b.cell_i_max_a, -b.cell_i_min_a)
    else:
        i_dis, i_chg = b.cell_i_max_a, -b.cell_i_min_a
    return BatteryTransition(
        soc=soc,
        voc_V=voc,
        r_dis_ohm=r,
        r_chg_ohm=r_chg,
        capacity_As=b.cell_charge_max_c,
        eta_chg=eta_chg,
        i_max_dis_A=float(i_dis),
        i_max_chg_A=float(i_chg),
    )


def ocv_slope_v_per_as(tr: BatteryTransition, soc: np.ndarray | float) -> np.ndarray:
    """The pack OCV's rise per unit of charge at SOC ``soc`` [V/(A s)]: the slope of the
    ``voc_V`` table over SOC divided by the capacity (constant for the affine cell)."""
    bp = np.asarray(tr.soc, float)
    seg = np.diff(np.asarray(tr.voc_V, float)) / np.diff(bp) / tr.capacity_As
    k = np.clip(np.searchsorted(bp, np.asarray(soc, float), side="right") - 1, 0, seg.size - 1)
    return seg[k]


def start_of_stage_warning(
    b: Buffer, dt_s: np.ndarray, current_a: np.ndarray, soc: np.ndarray
) -> str:
    """The warning of a one-buffer DP solution whose kernel update (the OCV at the stage's
    start) was off by more than ``OCV_STEP_SHARE`` / 2 of a stage's energy, else "".

    Over a stage at constant current the OCV moves by ``k I dt``, so the start-of-stage form
    gains ``k I^2 dt^2 / 2`` per stage: half the OCV's relative move ``|I| dt / (C u)``, of the
    stage's energy. Taken at the solution's own currents ``current_a`` and SOCs ``soc`` per
    stage of ``dt_s`` (a charger-limited 60 s charge is not a current-limited one).
    ``pack_current_a`` with the stage length has it exact (the two-buffer DP uses it); the
    one-state kernel takes the start. A battery's 1 s stages are far below the threshold."""
    if np.isinf(b.cell_capacitance_f):
        return ""
    u = open_circuit_voltage(
        np.asarray(soc, float) * b.cell_charge_max_c, b.cell_u0_v, b.cell_capacitance_f
    )
    i = np.abs(np.asarray(current_a, float))
    ok = (u > 0) & np.isfinite(i)
    share = np.where(
        ok, i * np.asarray(dt_s, float) / (b.cell_capacitance_f * np.where(ok, u, 1.0)), 0.0
    )
    worst = float(np.max(share)) if share.size else 0.0
    if worst <= OCV_STEP_SHARE:
        return ""
    return (
        f"{b.name}: the one-buffer DP takes the OCV at each stage's start; at the solution's "
        f"currents the OCV moves by up to {worst:.2%} over a stage, so the DP's energy balance "
        f"gains up to {worst / 2:.2%} of a stage's energy in charge and discharge alike "
        "(docs/dp_model.md). The convex method takes such steps at their mid-point energy"
    )


def stage_resistance_ohm(
    tr: BatteryTransition,
    soc: np.ndarray | float,
    dt_s: np.ndarray | float = 0.0,
    charging: np.ndarray | bool = False,
) -> np.ndarray:
    """The pack resistance of a stage of ``dt_s`` at constant current [ohm]: ``r + k dt / 2``,
    the OCV's change over the stage counted as a resistance (``pack_current_a``); ``r`` the
    discharge table's at ``soc``, the charge table's where ``charging`` (the kernel's
    ``transition``: the two differ for a tabulated cell)."""
    r = np.where(
        charging, np.interp(soc, tr.soc, tr.r_chg_ohm), np.interp(soc, tr.soc, tr.r_dis_ohm)
    )
    return r + 0.5 * np.asarray(dt_s, float) * ocv_slope_v_per_as(tr, soc)


def pack_current_a(
    tr: BatteryTransition,
    soc: np.ndarray,
    p_net_w: np.ndarray,
    dt_s: np.ndarray | float = 0.0,
) -> np.ndarray:
    """The charge current of a stage of ``dt_s`` at net power ``p_net_w`` from SOC ``soc`` [A]
    (NaN where infeasible), the current that moves the SOC (``SOC' = SOC - I dt / Q``) and
    meets the limits, as the kernel's ``transition`` (DPM's hev.m): ``e (Voc - sqrt(Voc^2 -
    4 r' P)) / (2 r')``, ``r' = r + k dt / 2`` with ``r = R_dis, e = 1`` for P > 0 and
    ``r = R_chg, e = eta_chg`` for P <= 0 (``stage_resistance_ohm``).

    Over a stage at constant current ``I`` the OCV moves by ``k I dt`` (``k`` from
    ``ocv_slope_v_per_as``), so the terminal power is ``(Voc - k I dt / 2) I - r I^2``: the
    OCV's change acts as a resistance ``k dt / 2``, and the stage's energy balance is exact
    for the affine cell (module docstring, "The buffer"). ``dt_s = 0`` is the kernel's
    start-of-stage form; ``dt_s`` may be an array broadcast against ``soc`` and ``p_net_w``.
    Until 2026-12-25 the charge side took the discharge resistance and no charge efficiency:
    a tabulated cell's charging rows (configs/p2_hev_nedc_dp.yaml) reported currents up to
    15 % off (found by an independent replay; the SOC, from the kernel, was right)."""
    voc = np.interp(soc, tr.soc, tr.voc_V)
    p = np.asarray(p_net_w, float)
    charging = p <= 0
    r = stage_resistance_ohm(tr, soc, dt_s, charging)
    e = np.where(charging, tr.eta_chg, 1.0)
    disc = voc * voc - 4.0 * r * p
    with np.errstate(invalid="ignore"):
        return np.where(disc >= 0, e * 2.0 * p / (voc + np.sqrt(disc)), np.nan)


def buffer_flows_w(
    b: Buffer,
    scale: float,
    soc: np.ndarray,
    p_net_w: np.ndarray,
    dt_s: np.ndarray | float = 0.0,
) -> dict[str, np.ndarray]:
    """Per stage: the cell's terminal current ``I = Ib / e`` [A] (``Ib`` the charge current of
    ``pack_current_a``, which moves the SOC; ``e`` the charge efficiency while charging, else
    1), and [W] the internal power (the stage's mean ``Voc Ib``, the energy's rate of change:
    ``Voc Ib - k dt Ib^2 / 2`` over a stage of ``dt_s``), the loss (the internal power less the
    net terminal power: ``r I^2`` discharging, ``r I^2 - (1 - e) Voc I`` charging, ``r`` the
    resistance table's at the stage's SOC) and the convex form ``R P_s^2 / (s n0 u0^2 + 2E/C)``
    of the loss at the stage's start state, with ``P_s = Voc Ib`` there.

    ``dt_s`` (a scalar or one per stage) as the formulation's moves take it: 0 for the kernel's
    start-of-stage form."""
    tr = pack_transition(b, scale)
    dt = np.asarray(dt_s, float)
    p = np.asarray(p_net_w, float)
    i = pack_current_a(tr, soc, p, dt)
    voc = np.interp(soc, tr.soc, tr.voc_V)
    charging = p <= 0
    e = np.where(charging, tr.eta_chg, 1.0)
    r = stage_resistance_ohm(tr, soc, 0.0, charging)
    i_t = i / e  # the terminal current
    p_s = voc * i
    e_j = pack_energy_j(b, scale, soc)
    convex = dissipation_w(
        p_s,
        e_j,
        scale=scale,
        n_cells=b.n_cells,
        u0_v=b.cell_u0_v,
        capacitance_f=b.cell_capacitance_f,
        resistance_ohm=b.cell_resistance_ohm,
    )
    return {
        "current_a": i_t,
        "internal_w": p_s - 0.5 * dt * ocv_slope_v_per_as(tr, soc) * i * i,
        "loss_w": r * i_t * i_t - (1.0 - e) * voc * i_t,
        "loss_convex_w": convex,
        "denominator_v2": loss_denominator_v2(
            e_j, scale, b.n_cells, b.cell_u0_v, b.cell_capacitance_f
        ),
    }


def terminal_power_limits_w(
    tr: BatteryTransition, soc: np.ndarray | float, dt_s: np.ndarray | float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Lowest (charging, < 0) and highest net power from storage accepted at SOC ``soc`` [W]:
    ``-(Voc I_chg + r_chg I_chg^2)`` and ``min(Voc I_dis - r I_dis^2, Voc^2 / 4r)``, with ``r``
    and ``r_chg`` the discharge and charge tables' ``r + k dt / 2`` over a stage of ``dt_s``
    (``pack_current_a``; 0: the kernel's) and ``I_chg`` the charge limit's terminal current
    (the limit over the charge efficiency: the kernel limits the charge current ``e I``),
    shape that of ``soc`` and ``dt_s`` broadcast."""
    r = stage_resistance_ohm(tr, soc, dt_s)
    r_c = np.broadcast_to(stage_resistance_ohm(tr, soc, dt_s, True), np.shape(r))
    voc = np.broadcast_to(np.interp(soc, tr.soc, tr.voc_V), np.shape(r))
    top = voc * voc / (4.0 * r)
    i_d, i_c = tr.i_max_dis_A, tr.i_max_chg_A / tr.eta_chg  # the charge limit's terminal current
    hi = np.minimum(voc * i_d - r * i_d * i_d, top) if np.isfinite(i_d) else top
    lo = -(voc * i_c + r_c * i_c * i_c) if np.isfinite(i_c) else np.full(np.shape(r), -np.inf)
    hi = np.where(np.isfinite(i_d) & (i_d > voc / (2.0 * r)), top, hi)
    return np.asarray(lo), np.asarray(hi)


# --------------------------------------------------------------------------------------------
# stages
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Stages:
    """DP stages over the model's intervals: stage s lies in interval ``interval[s]`` and lasts
    ``dt_s[s]``; ``start[k]`` is interval k's first stage (intervals longer than the longest
    stage are split into equal sub-stages)."""

    interval: np.ndarray
    dt_s: np.ndarray
    start: np.ndarray

    @property
    def n(self) -> int:
        return int(self.dt_s.size)

    def expand(self, per_interval: np.ndarray | float) -> np.ndarray:
        """A per-interval signal (or a constant) per stage."""
        a = np.asarray(per_interval)
        return np.full(self.n, float(a)) if a.ndim == 0 else a[self.interval]

    def per_interval(self, per_stage: np.ndarray) -> np.ndarray:
        """Time-weighted mean of a per-stage signal over each interval."""
        w = np.add.reduceat(per_stage * self.dt_s, self.start)
        return w / np.add.reduceat(self.dt_s, self.start)


def split_stages(dt_s: np.ndarray, max_stage_s: float = MAX_STAGE_S) -> Stages:
    """Stages no longer than ``max_stage_s`` (an interval's length divided equally) [s]."""
    dt = np.asarray(dt_s, float)
    m = np.maximum(np.ceil(dt / max_stage_s - 1e-9), 1).astype(np.int64)
    interval = np.repeat(np.arange(dt.size), m)
    start = np.concatenate([[0], np.cumsum(m)[:-1]]).astype(np.int64)
    return Stages(interval=interval, dt_s=(dt / m)[interval], start=start)


# --------------------------------------------------------------------------------------------
# the side
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ElectricSide:
    """What every topology formulation shares, per DP stage (S stages; see module docstring).

    Attributes
    ----------
    prob, names : the model and the map to the study's component names.
    scales : every component's (fixed) scale [-]; mass_kg : vehicle mass [kg].
    buffer, transition, grid : the buffer, its kernel transition, the SOC grid [-].
    x0, window, terminal_note : initial SOC, final SOC window [-], how they were chosen.
    shortfall_eur_per_soc : price of a final SOC below ``x0`` [EUR per unit SOC], 0 unless the
        window had to be widened below x0 (``terminal_cost``).
    stages : DP stage -> model interval.
    n_u, n_brake, n_cols : formulation columns, friction-brake columns, their sum.
    aux_w : auxiliary load [W]; charging, parked, moving, performance : masks [-];
    demand_w : wheel demand at ``mass_kg`` [W]; p_in_w : the final-drive input the wheels ask
    for (demand / eta, or eta x demand when braking) [W]; kinetic_w : the motor rotor's
    inertial power J(s) x kinetic rate [W]; p_grid_lo_w, p_grid_hi_w : limits on the power
    the charger delivers into the buffer [W] (0 where not connected).
    """

    prob: Problem
    names: Mapping[str, str]
    scales: dict[str, float]
    mass_kg: float
    buffer: Buffer
    transition: BatteryTransition
    grid: StateGrid
    x0: float
    window: tuple[float, float]
    terminal_note: str
    shortfall_eur_per_soc: float
    stages: Stages
    n_u: int
    n_brake: int
    aux_w: np.ndarray
    charging: np.ndarray
    parked: np.ndarray
    moving: np.ndarray
    performance: np.ndarray
    demand_w: np.ndarray
    p_in_w: np.ndarray
    kinetic_w: np.ndarray
    p_grid_lo_w: float
    p_grid_hi_w: float
    motor_map: InterpolatedEfficiencyMap | None = None

    @property
    def n_cols(self) -> int:
        return self.n_u + self.n_brake

    def drive_hull_w(self) -> tuple[float, float]:
        """The net power from storage the buffer accepts somewhere in its window [W]: the
        bounds of the least restrictive state (the top of the window: the OCV is highest
        there). Control grids placed within it lose no point to the current limits."""
        lo, hi = terminal_power_limits_w(self.transition, np.array([self.grid.lo, self.grid.hi]))
        return float(np.min(lo)), float(np.max(hi))

    def drive_tight_w(self) -> tuple[float, float]:
        """The same bounds at the most restrictive state (the bottom of the window) [W]."""
        lo, hi = terminal_power_limits_w(self.transition, np.array([self.grid.lo, self.grid.hi]))
        return float(np.max(lo)), float(np.min(hi))

    def terminal_cost(self, x: np.ndarray, mode: int = 0) -> np.ndarray:
        """The final SOC's shortfall below x0 at ``shortfall_eur_per_soc`` [EUR]."""
        return self.shortfall_eur_per_soc * np.maximum(self.x0 - np.asarray(x, float), 0.0)

    @property
    def n(self) -> int:
        return self.stages.n

    def motor_bounds_w(self) -> tuple[np.ndarray, np.ndarray]:
        """Motor mechanical power limits per stage at its scale [W] (eq. 9)."""
        mot, s = self.prob.motor, self.scales["motor"]
        st = self.stages
        return st.expand(mot.power_min_w) * s, st.expand(mot.power_max_w) * s


def electric_side(
    prob: Problem,
    *,
    names: Mapping[str, str] | None = None,
    n_soc: int = 401,
    n_u: int = 101,
    n_brake: int = 20,
    soc_initial: float | None = None,
    max_stage_s: float = MAX_STAGE_S,
    energy_price_eur_per_j: float | None = None,
    motor_map: InterpolatedEfficiencyMap | None = None,
) -> ElectricSide:
    """Check the model for a one-buffer DP and build the shared electric side.

    ``motor_map``: the motor's efficiency map, read instead of its fitted loss model
    (``solver.options.dp_losses: map``; ``motor_electric_w``).

    Terminal condition like the convex: if the buffer has an initial energy, the DP starts
    there and ends at or above it; if not (the convex's free level with E(end) = E(start)),
    the DP starts at ``soc_initial`` or the middle of the SOC window and ends at or above it.
    ``soc_initial`` with a buffer that has its own initial energy is a ConfigError.

    An initial SOC within one grid step of the top of the window (a plug-in car that leaves
    full) leaves a final window no gridded control can hit: the states that reach it form a
    set of isolated points, and the boundary lines find none. The final window is then the
    top grid step ``[hi - step, hi]`` and a final SOC below x0 is bought back at the end at
    ``energy_price_eur_per_j`` per joule of stored energy (default: electricity at the plug
    through the charger; the formulation gives its engine's best price without a charger);
    the cost is in the operational cost and ``extra["final_shortfall_eur"]``.
    """
    prob.check()
    b = single_buffer(prob)
    scales = fixed_scales(prob, names)
    if n_soc < 3 or n_u < 2 or n_brake < 1:
        raise ConfigError(
            f"DP grid too small: {n_soc} SOC points, {n_u} control points, {n_brake} brake columns",
            path="solver.soc_points",
        )
    s_b = scales[b.name]
    lo, hi = soc_window(b)
    grid = StateGrid(lo, hi, int(n_soc))
    if b.initial_cell_energy_j is not None:
        if soc_initial is not None:
            raise ConfigError(
                "the buffer has its own initial SOC; give none to the DP", path="soc_initial"
            )
        x0 = float(np.clip(soc_of_cell_energy(b, b.initial_cell_energy_j), lo, hi))
        note = (
            f"starts at the {b.name}'s initial SOC {x0:.4g} and ends at or above it (as the convex)"
        )
    elif soc_initial is not None:
        if not lo <= soc_initial <= hi:
            raise ConfigError(
                f"initial SOC {soc_initial} outside the window [{lo:.4g}, {hi:.4g}]",
                path="soc_initial",
            )
        x0 = float(soc_initial)
        note = (
            f"the {b.name} has no initial SOC (the convex's free level); starts at the given "
            f"SOC {x0:.4g} and ends at or above it"
        )
    else:
        x0 = 0.5 * (lo + hi)
        note = (
            f"the {b.name} has no initial SOC (the convex's free level); starts at the middle "
            f"of the window, SOC {x0:.4g}, and ends at or above it"
        )
    window = (x0, hi)
    shortfall = 0.0
    if hi - x0 < grid.step:
        window = (hi - grid.step, hi)
        if energy_price_eur_per_j is None:
            if prob.charger is None:
                raise ConfigError(
                    "an initial SOC at the top of the window needs a price for a "
                    "final shortfall (no charger)",
                    path="soc_initial",
                )
            energy_price_eur_per_j = (
                prob.economy.electricity_price_eur_per_kwh / J_PER_KWH / prob.charger.efficiency
            )
        u_top = b.cell_u0_v + x0 * b.cell_charge_max_c * (
            0.0 if math.isinf(b.cell_capacitance_f) else 1.0 / b.cell_capacitance_f
        )
        shortfall = float(energy_price_eur_per_j) * s_b * b.n_cells * b.cell_charge_max_c * u_top
        note += (
            f"; the final window is the top grid step [{window[0]:.4g}, {hi:.4g}] (a gridded "
            "control cannot end exactly on the grid's edge), a final SOC below the initial "
            f"bought back at {shortfall:.4g} EUR per unit SOC (in the operational cost)"
        )
    d = prob.demand
    st = split_stages(d.dt_s, max_stage_s)
    mass = vehicle_mass_kg(prob, scales)
    demand = st.expand(d.wheel_power_w(mass))
    eta = prob.final_drive_efficiency
    moving = st.expand(
        (np.asarray(d.wheel_power_fixed_w) != 0) | (np.asarray(d.wheel_power_per_kg_w) != 0)
    )  # convex: moving_mask
    p_in = np.where(moving, np.where(demand >= 0, demand / eta, demand * eta), 0.0)
    mot = prob.motor
    inertia = mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * scales["motor"]
    kinetic = st.expand(mot.kinetic_rate_rad2_s3) * inertia
    charging = (
        st.expand(np.asarray(prob.charger.available, bool))
        if prob.charger is not None
        else np.zeros(st.n, bool)
    )
    parked = st.expand(d.parked) if d.parked is not None else np.zeros(st.n, bool)
    perf = st.expand(d.performance) if d.performance is not None else np.zeros(st.n, bool)
    g_lo = g_hi = 0.0
    if prob.charger is not None:
        ch, s_c = prob.charger, scales["charger"]
        g_hi = min(b.grid_power_max_w, ch.power_max_w * s_c)
        g_lo = max(b.grid_power_min_w, ch.power_min_w * s_c)
        g_hi, g_lo = (g_hi if np.isfinite(g_hi) else 0.0), (g_lo if np.isfinite(g_lo) else 0.0)
    return ElectricSide(
        prob=prob,
        names=dict(names or {}),
        scales=scales,
        mass_kg=mass,
        buffer=b,
        transition=pack_transition(b, s_b),
        grid=grid,
        x0=x0,
        window=window,
        terminal_note=note,
        shortfall_eur_per_soc=shortfall,
        stages=st,
        n_u=int(n_u),
        n_brake=int(n_brake),
        aux_w=st.expand(np.asarray(prob.auxiliary_power_w, float)),
        charging=charging,
        parked=parked.astype(bool),
        moving=moving.astype(bool),
        performance=perf.astype(bool),
        demand_w=demand,
        p_in_w=p_in,
        kinetic_w=kinetic,
        p_grid_lo_w=float(g_lo),
        p_grid_hi_w=float(g_hi),
        motor_map=motor_map,
    )


def motor_electric_w(
    side: ElectricSide,
    p_mm_w: np.ndarray,
    active: np.ndarray,
    idx: np.ndarray | None = None,
    *,
    model: bool = False,
) -> np.ndarray:
    """Electrical power of the motor at mechanical power ``p_mm_w`` [W], as the convex bus:
    ``P_Mm + s f(P_Mm / s) + J(s) x kinetic rate`` where the machine can carry power
    (``active``), ``a0 s`` (+ inertia) where it cannot (``post.motor_loss_exact_kw``).

    ``p_mm_w`` has the stages first (all stages, or those of ``idx``), any shape after;
    ``active`` has one value per stage (all, or those of ``idx``). With ``side.motor_map``
    (``dp_losses: map``) the loss is the map's, bilinear at the motor's speed
    (``physics.losses.InterpolatedEfficiencyMap``), 0 where the machine carries no power,
    NaN off the map (the caller marks those points infeasible); ``model=True`` takes the
    fitted model all the same (where only a column's place is wanted).
    """
    mot, s = side.prob.motor, side.scales["motor"]
    k = side.stages.interval if idx is None else side.stages.interval[idx]
    p = np.asarray(p_mm_w, float)
    shape = (-1,) + (1,) * (p.ndim - 1)

    def per(a: Any) -> np.ndarray:
        a = np.asarray(a, float)
        return (np.full(k.size, float(a)) if a.ndim == 0 else a[k]).reshape(shape)

    a0, a1, a2 = per(mot.loss_a0_w), per(mot.loss_a1), per(mot.loss_a2_per_w)
    gen = {key: per(v) for key, v in mot.generating_kw().items()}
    act = np.asarray(active, bool).reshape(shape)
    if side.motor_map is not None and not model:
        w = per(mot.speed_rad_s)
        loss = np.where(act, side.motor_map.loss_w(w, p, s), 0.0)
    else:
        loss = np.where(act, quadratic_loss(p, a0, a1, a2, scale=s, **gen), a0 * s)
    kin = side.kinetic_w if idx is None else side.kinetic_w[idx]
    return p + loss + kin.reshape(shape)


def wheel_power_w(side: ElectricSide, p_in_w: np.ndarray) -> np.ndarray:
    """Wheel power from the final-drive input, exactly (``post``: P_T2) [W]."""
    eta = side.prob.final_drive_efficiency
    return np.where(p_in_w >= 0, eta * p_in_w, p_in_w / eta)


# --------------------------------------------------------------------------------------------
# stage signals and tables
# --------------------------------------------------------------------------------------------


def drivetrain_columns(
    side: ElectricSide, wheel_w: np.ndarray, motor_mech_w: np.ndarray, motor_elec_w: np.ndarray
) -> dict[str, np.ndarray]:
    """The record's trajectory columns from the wheels to the motor's electric side, per model
    interval (the convex record's names): time [s], speed [m/s], wheel demand, wheel, friction
    brake, final-drive loss, motor mechanical, loss and electric power [kW], from the chosen
    stage signals [W]."""
    d, st = side.prob.demand, side.stages

    def iv(a: np.ndarray) -> np.ndarray:
        return st.per_interval(np.asarray(a, float))

    demand = side.demand_w
    eta = side.prob.final_drive_efficiency
    p_in = np.where(wheel_w >= 0, wheel_w / eta, wheel_w * eta)
    return {
        "time_s": d.time_s.copy(),
        "speed_mps": d.speed_mps.copy(),
        "P_wheel_demand_kw": iv(demand) / KW,
        "P_wheel_kw": iv(wheel_w) / KW,
        "P_brake_kw": iv(np.maximum(wheel_w - demand, 0.0)) / KW,
        "P_final_drive_loss_kw": iv(p_in - wheel_w) / KW,
        "P_motor_mech_kw": iv(motor_mech_w) / KW,
        "P_motor_loss_kw": iv(motor_elec_w - motor_mech_w - side.kinetic_w) / KW,
        "P_motor_elec_kw": iv(motor_elec_w) / KW,
    }


@dataclass
class StageSignals:
    """Per (stage, mode, column) arrays of shape (S, n_modes, n_cols), SI units [W].

    drive_w : the buffer's net power from storage ``P_s - L`` (the kernel's drive; positive
    discharging) = bus demand - engine - charger. fuel_w : fuel power. grid_w : power the
    charger delivers into the buffer. engine_w : the engine's output (EGU electrical, or the
    parallel engine's shaft). motor_mech_w, motor_elec_w : the traction machine. wheel_w : power
    at the wheels (the demand, more when the friction brake works). engine_on : bool.
    reason : int8, 0 = feasible.
    """

    drive_w: np.ndarray
    fuel_w: np.ndarray
    grid_w: np.ndarray
    engine_w: np.ndarray
    motor_mech_w: np.ndarray
    motor_elec_w: np.ndarray
    wheel_w: np.ndarray
    engine_on: np.ndarray
    reason: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)


def new_signals(side: ElectricSide, n_modes: int = 1) -> StageSignals:
    """Signals with every column unused (``REASON_UNUSED``) and every power 0."""
    shape = (side.n, int(n_modes), side.n_cols)

    def z() -> np.ndarray:
        return np.zeros(shape)

    return StageSignals(
        drive_w=z(),
        fuel_w=z(),
        grid_w=z(),
        engine_w=z(),
        motor_mech_w=z(),
        motor_elec_w=z(),
        wheel_w=z(),
        engine_on=np.zeros(shape, bool),
        reason=np.full(shape, REASON_UNUSED, np.int8),
    )


def charger_grid_w(side: ElectricSide) -> np.ndarray:
    """The charger powers of the control axis on charging stages, 0 included [W]."""
    lo, hi, n = side.p_grid_lo_w, side.p_grid_hi_w, side.n_u
    if hi <= lo:
        return np.full(n, lo)
    u = np.linspace(lo, hi, n)
    if lo < 0 < hi:  # put 0 on the grid (no charging) in place of the nearest point
        u[int(np.argmin(np.abs(u)))] = 0.0
    return u


def fill_charging(
    sig: StageSignals,
    side: ElectricSide,
    p_need_w: np.ndarray,
    motor_mech_w: np.ndarray,
    mode: int = 0,
) -> None:
    """Columns 0..n_u-1 of the charging stages: the charger power grid, engine off.

    ``p_need_w`` (S,) is the bus power the motor and auxiliaries draw there with the engine
    off [W], ``motor_mech_w`` (S,) the motor's mechanical power [W] (0 at standstill).
    """
    idx = np.flatnonzero(side.charging)
    if idx.size == 0:
        return
    u = charger_grid_w(side)
    n_u = side.n_u
    cols = slice(0, n_u)
    sig.grid_w[idx, mode, cols] = u[None, :]
    sig.drive_w[idx, mode, cols] = p_need_w[idx, None] - u[None, :]
    sig.fuel_w[idx, mode, cols] = 0.0
    sig.engine_w[idx, mode, cols] = 0.0
    sig.engine_on[idx, mode, cols] = False
    sig.motor_mech_w[idx, mode, cols] = motor_mech_w[idx, None]
    sig.motor_elec_w[idx, mode, cols] = (p_need_w - side.aux_w)[idx, None]
    sig.wheel_w[idx, mode, cols] = np.maximum(wheel_power_w(side, motor_mech_w), side.demand_w)[
        idx, None
    ]
    sig.reason[idx, mode, cols] = 0


def brake_fractions(side: ElectricSide, drive_of_r: np.ndarray, r_fine: np.ndarray) -> np.ndarray:
    """Regenerated shares r of the friction-brake columns per braking stage, (S_b, n_brake).

    ``drive_of_r`` (S_b, n_fine) is the buffer's net power at the shares ``r_fine`` (0..1,
    decreasing in r: more regeneration charges more). Where the charge-current limit can bind
    (the full regeneration charges harder than the most restrictive state accepts), half the
    columns lie between the shares where the limit binds at the bottom and at the top of the
    window (the optimum rides that limit: a gridded share there loses up to one step of
    braking energy), the rest uniformly below; elsewhere they are uniform on [0, 1).
    """
    n_b = side.n_brake
    lo_hull, _ = side.drive_hull_w()
    lo_tight, _ = side.drive_tight_w()
    n_s = drive_of_r.shape[0]
    out = np.broadcast_to(np.arange(n_b) / n_b, (n_s, n_b)).copy()
    if not np.isfinite(lo_tight):
        return out
    full = drive_of_r[:, -1]
    bind = full < lo_tight
    if not np.any(bind) or n_b < 4:
        return out
    # r where drive(r) = the limit: interpolation on the decreasing drive (flipped to increase)
    flip_d, flip_r = drive_of_r[bind][:, ::-1], r_fine[::-1]
    r_a = np.array([np.interp(lo_tight, d, flip_r) for d in flip_d])
    r_b = np.array([np.interp(lo_hull, d, flip_r) for d in flip_d])
    n_hi = n_b // 2
    n_lo = n_b - n_hi
    below = r_a[:, None] * (np.arange(n_lo) / n_lo)[None, :]
    band = r_a[:, None] + (r_b - r_a)[:, None] * (np.arange(n_hi) / max(n_hi - 1, 1))[None, :]
    out[bind] = np.concatenate([below, band], axis=1)
    return out


def fill_braking(
    sig: StageSignals,
    side: ElectricSide,
    p_mm_full_w: np.ndarray,
    active: np.ndarray,
    mode: int = 0,
) -> np.ndarray:
    """The friction-brake columns (module docstring, "Braking"); returns the braking mask.

    ``p_mm_full_w`` (S,) is the motor's mechanical power at full regeneration (within its
    generating limit) with the engine off [W]; stages where it is < 0 and no charger is
    connected get ``n_brake`` columns with the motor at ``r p_mm_full_w``, the shares r of
    :func:`brake_fractions`.
    """
    brk = (p_mm_full_w < 0) & ~side.charging
    idx = np.flatnonzero(brk)
    if idx.size == 0:
        return brk
    act = np.asarray(active, bool)[idx]
    r_fine = np.linspace(0.0, 1.0, 201)
    # the columns' places by the model (with a map too: a place, not a loss)
    d_fine = (
        motor_electric_w(side, p_mm_full_w[idx, None] * r_fine[None, :], act, idx, model=True)
        + side.aux_w[idx, None]
    )
    r = brake_fractions(side, d_fine, r_fine)
    cols = slice(side.n_u, side.n_cols)
    p_mm = p_mm_full_w[idx, None] * r
    p_me = motor_electric_w(side, p_mm, act, idx)
    off_map = np.isnan(p_me)  # dp_losses: map, a torque the map does not cover
    p_me = np.where(off_map, 0.0, p_me)
    sig.motor_mech_w[idx, mode, cols] = p_mm
    sig.motor_elec_w[idx, mode, cols] = p_me
    sig.drive_w[idx, mode, cols] = p_me + side.aux_w[idx, None]
    sig.wheel_w[idx, mode, cols] = wheel_power_w(side, p_mm)
    sig.fuel_w[idx, mode, cols] = 0.0
    sig.engine_w[idx, mode, cols] = 0.0
    sig.engine_on[idx, mode, cols] = False
    sig.grid_w[idx, mode, cols] = 0.0
    sig.reason[idx, mode, cols] = np.where(off_map, REASON_OFF_MAP, 0)
    return brk


def plug_power_w(side: ElectricSide, grid_w: np.ndarray) -> np.ndarray:
    """Power at the plug for the power delivered into the vehicle (eq. 48) [W]."""
    ch = side.prob.charger
    if ch is None:
        return np.zeros_like(grid_w)
    return np.where(grid_w >= 0, grid_w / ch.efficiency, grid_w * ch.efficiency)


def fuel_eur_per_j(side: ElectricSide) -> float:
    eco = side.prob.economy
    return eco.fuel_price_eur_per_l / eco.fuel_energy_j_per_l


def electricity_eur_per_j(side: ElectricSide) -> float:
    return side.prob.economy.electricity_price_eur_per_kwh / J_PER_KWH


def stage_tables(
    sig: StageSignals, side: ElectricSide, reason_names: Mapping[int, str] | None = None
) -> StageTables:
    """The engine's tables: drive = ``sig.drive_w``, cost = fuel + electricity at the plug
    over the stage [EUR], reasons (0 where feasible). ``u`` holds column labels only
    (0..n_u-1, then -1..-n_brake for the friction-brake columns): the controls differ per
    stage, their powers are in the signals."""
    dt = side.stages.dt_s[:, None, None]
    cost = (
        sig.fuel_w * fuel_eur_per_j(side)
        + plug_power_w(side, sig.grid_w) * electricity_eur_per_j(side)
    ) * dt
    cols = np.concatenate(
        [np.arange(side.n_u, dtype=float), -1.0 - np.arange(side.n_brake, dtype=float)]
    )
    return StageTables(
        drive=sig.drive_w,
        cost=cost,
        reason=sig.reason.astype(np.int8),
        dt_s=side.stages.dt_s.copy(),
        u=cols,
        reason_names={**REASON_NAMES, **(reason_names or {})},
    )


# --------------------------------------------------------------------------------------------
# the solution
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Operating:
    """A solved schedule's energies over the cycle and its operating cost (``operating``): fuel
    and plug energy [J], fuel volume [L], fuel, electricity and final-shortfall cost [EUR],
    ``per100`` [per 100 km of ``demand.distance_m``] and the operating cost ``op``
    [EUR/100 km]."""

    fuel_j: float
    plug_j: float
    per100: float
    fuel_l: float
    fuel_eur: float
    elec_eur: float
    op: float

    def solution_fields(self, comp_total: float) -> dict[str, Any]:
        """The ``Solution`` fields of the costs [EUR/100 km], fuel [L/100 km] and plug
        electricity [kWh/100 km], with the design's component cost ``comp_total``."""
        op = self.op
        return {
            "costs_eur_per_100km": {
                "operational": op,
                "component": comp_total,
                "total": op + comp_total,
            },
            "fuel_l_per_100km": self.fuel_l * self.per100,
            "electricity_kwh_per_100km": self.plug_j / J_PER_KWH * self.per100,
        }


def shortfall_eur(prob: Problem, amount: float) -> float:
    """A final shortfall's cost ``amount`` in the objective's unit, in EUR at the real prices:
    bought back through the charger if there is one, else as fuel (as the DP prices it)."""
    return prob.economy.to_eur(amount, electricity=prob.charger is not None)


def operating(
    prob: Problem, dt_s: np.ndarray, fuel_w: np.ndarray, plug_w: np.ndarray, short_eur: float
) -> Operating:
    """The operating cost of a solved schedule: fuel power ``fuel_w`` and plug power
    ``plug_w`` [W] per stage of ``dt_s`` [s] at the study's prices, plus the final-shortfall
    cost ``short_eur`` [in the objective's unit: EUR under ``objective: cost``], bought back
    through the charger if there is one, else as fuel (``shortfall_eur``)."""
    fuel_j = float(dt_s @ fuel_w)
    plug_j = float(dt_s @ plug_w)
    eco = prob.economy
    short_eur = shortfall_eur(prob, short_eur)
    per100 = 1e5 / prob.demand.distance_m
    fuel_l = fuel_j / eco.fuel_energy_j_per_l
    fuel_eur = fuel_l * eco.fuel_eur_per_l
    elec_eur = plug_j / J_PER_KWH * eco.electricity_eur_per_kwh
    op = (fuel_eur + elec_eur + short_eur) * per100
    return Operating(fuel_j, plug_j, per100, fuel_l, fuel_eur, elec_eur, op)


def energy_record(
    side: ElectricSide,
    acc: Operating,
    comp: dict[str, float],
    dt_s: np.ndarray,
    wheel_w: np.ndarray,
) -> dict[str, Any]:
    """The record keys every series-side DP writes alike: fuel and plug energy [kWh], their
    costs and the component costs [EUR/100 km], distance [m], vehicle mass [kg] and the
    friction-brake energy [kWh] (wheel power ``wheel_w`` above the demand)."""
    return {
        "fuel_kwh": acc.fuel_j / J_PER_KWH,
        "plug_kwh": acc.plug_j / J_PER_KWH,
        "fuel_cost_eur_per_100km": acc.fuel_eur * acc.per100,
        "electricity_cost_eur_per_100km": acc.elec_eur * acc.per100,
        "component_costs_eur_per_100km": comp,
        "distance_m": side.prob.demand.distance_m,
        "vehicle_mass_kg": side.mass_kg,
        "brake_energy_kwh": float(dt_s @ np.maximum(wheel_w - side.demand_w, 0.0)) / J_PER_KWH,
    }


def engine_record(on: np.ndarray, dt_s: np.ndarray) -> dict[str, Any]:
    """``engine_starts`` [-], ``engine_on_fraction`` (of the time) [-] and ``engine_on_time_s``
    [s] of an on/off sequence per stage of ``dt_s`` [s]."""
    starts = int(np.sum(np.diff(on.astype(int)) > 0) + int(on[0])) if on.size else 0
    on_s = float(dt_s @ on)
    return {
        "engine_starts": starts,
        "engine_on_fraction": on_s / float(np.sum(dt_s)),
        "engine_on_time_s": on_s,
    }


def solution(
    side: ElectricSide,
    sig: StageSignals,
    res: DPResult,
    *,
    engine_column: str,
    message: str,
    solve_time_s: float,
    extra: Mapping[str, Any] | None = None,
) -> Solution:
    """The ``Solution`` of a solve: costs per 100 km of ``demand.distance_m`` (operational =
    fuel + electricity at the plug; component = the fixed design's, eq. 31), the convex
    record's trajectory columns per model interval, ``final_soc_<buffer>``,
    ``initial_soc_<buffer>`` and the engine's ``diagnostics`` in ``extra``.

    ``engine_column`` names the engine power column (``P_engine_elec_kw`` for an EGU,
    ``P_engine_mech_kw`` for a parallel engine, as ``convex.post``).
    """
    prob, b, st = side.prob, side.buffer, side.stages
    s_idx = np.arange(st.n)
    m_idx = res.mode[1:].astype(np.int64)
    j_idx = res.u_index.astype(np.int64)

    def pick(a: np.ndarray) -> np.ndarray:
        return a[s_idx, m_idx, j_idx]

    drive = pick(sig.drive_w)
    fuel = pick(sig.fuel_w)
    grid = pick(sig.grid_w)
    plug = plug_power_w(side, grid)
    soc = res.x[:-1]
    fl = buffer_flows_w(b, side.scales[b.name], soc, drive)
    dt = st.dt_s
    short_soc = max(side.x0 - float(res.x[-1]), 0.0) if side.shortfall_eur_per_soc > 0 else 0.0
    short_eur = side.shortfall_eur_per_soc * short_soc
    acc = operating(prob, dt, fuel, plug, short_eur)
    comp = component_costs(prob, side.scales)
    comp_total = float(sum(comp.values()))

    def iv(a: np.ndarray) -> np.ndarray:
        return st.per_interval(np.asarray(a, float))

    wheel = pick(sig.wheel_w)
    on = pick(sig.engine_on)
    x_iv = res.x[np.append(st.start, st.n)]
    e_kwh = pack_energy_j(b, side.scales[b.name], x_iv) / J_PER_KWH
    nm = b.name
    traj = {
        **drivetrain_columns(side, wheel, pick(sig.motor_mech_w), pick(sig.motor_elec_w)),
        "engine_on": iv(on.astype(float)),
        engine_column: iv(pick(sig.engine_w)) / KW,
        "P_fuel_kw": iv(fuel) / KW,
        f"E_{nm}_kwh": e_kwh[:-1],
        f"soc_{nm}": x_iv[:-1],
        f"P_{nm}_internal_kw": iv(fl["internal_w"]) / KW,
        f"P_{nm}_loss_kw": iv(fl["loss_w"]) / KW,
        f"P_{nm}_grid_kw": iv(grid) / KW,
        f"P_{nm}_terminal_kw": iv(drive + grid) / KW,
        f"I_{nm}_cell_a": iv(fl["current_a"]),
    }
    if prob.charger is not None:
        traj["P_charger_plug_kw"] = iv(plug) / KW
    for key, a in sig.extra.items():
        traj[key] = iv(pick(a))
    chg = side.charging
    out_extra: dict[str, Any] = {
        **energy_record(side, acc, comp, dt, wheel),
        f"final_soc_{nm}": float(res.x[-1]),
        f"initial_soc_{nm}": float(res.x[0]),
        f"soc_range_used_{nm}": [float(np.min(res.x)), float(np.max(res.x))],
        f"charged_energy_kwh_{nm}": float(dt @ (chg * np.maximum(-fl["internal_w"], 0.0)))
        / J_PER_KWH,
        **engine_record(on, dt),
        "terminal": side.terminal_note,
        "final_shortfall_soc": short_soc,
        "final_shortfall_eur": shortfall_eur(prob, short_eur),
        "dp_grid": [int(side.grid.n), int(side.n_u)],
        "dp_brake_columns": int(side.n_brake),
        "dp_stages": int(st.n),
        "dp_max_loss_form_error": float(
            np.nanmax(
                np.abs(fl["loss_w"] - fl["loss_convex_w"])
                / np.maximum(np.abs(fl["internal_w"]), 1.0)
            )
        ),
        **diagnostics(res),
        **dict(extra or {}),
    }
    # the model's loss check, as the convex record has it (a loss model that creates energy is
    # the study's, whichever method solves it)
    loss_check, warns = loss_record(prob, traj)
    out_extra["loss_check"] = loss_check
    warns = [*warns, *out_extra.get("warnings", [])]
    warn = start_of_stage_warning(b, dt, fl["current_a"], soc)
    if warn:
        warns.append(warn)
    out_extra["warnings"] = warns
    return Solution(
        method="dp",
        status=res.status,
        sizes=sizes(prob, side.scales),
        **acc.solution_fields(comp_total),
        solve_time_s=solve_time_s,
        trajectories=traj,
        extra=out_extra,
        message=message,
    )
