"""The convex sizing program of the power-split (THS) topology: a stated relaxation.

Built from the method-neutral model (``powertrain.planetary.power_split_model``, its bounds in
the same module); no second planetary model. Per interval k, in kW, with the engine on where
the schedule says (a threshold on the ring's demand, searched; or given, ``method:
alternate``):

- the engine gives ``P_e >= 0``; its torque ``T_e`` puts ``P_mr = T_e k w_r`` on the ring
  (``k = R / (S + R)``, the Willis relation's share, ``w_r`` the ring speed of the cycle), and
  MG1 carries the rest, ``P_1 = P_mr - P_e`` (the recirculating power: negative, generating,
  when the engine turns faster than the mechanical point ``k w_r``, positive, motoring, when
  slower). The engine speed is ``w_c = k w_r P_e / P_mr``, so its range (idle to top, MG1
  within its top speed, ``planetary.engine_on_speed_range``) is the linear pair
  ``k w_r / w_hi P_e <= P_mr <= k w_r / w_lo P_e``; the torque limits of the engine and of
  MG1 (``T_mg1 = T_e S / (S + R)``) bound ``P_mr`` linearly;
- the ring gets ``P_mr - (1 - eta_p) P_e + P_2 >= its demand`` (MG2's mechanical power
  ``P_2`` at the ring's speed; ``>=``: the friction brake);
- the battery gives ``P_1 + L_1 + P_2 + L_2 + P_aux`` at its terminals (its internal power,
  loss ``R P_s^2 / D(s, E)`` and current limits as the convex paper's eq. 10-22).

The relaxation, which makes the program a lower bound of the same design's fuel on the same
engine schedule (every DP operating point of ``dp/formulations/power_split.py`` maps to a
feasible point of it that costs no more):

1. the fuel is the engine's best-efficiency line, ``F >= max_j (alpha_j s_E + beta_j P_e)``,
   the lines of the lower convex hull of the least fuel over speed at each power
   (``planetary.best_line_fuel_w``): at its own speed the engine burns at least that;
2. MG1's loss is the least over the MG1 speeds of the interval's engine speed range
   (``planetary.loss_coefficient_bounds``), ``a0_min s_1 + max(a1_min P_1, a1_max P_1) +
   a2_min P_1^2 / s_1``: convex in the power it carries, below its loss at every such speed;
   with the engine off MG1 spins at ``-w_r R / S`` and its no-load loss is exact;
3. the engine's and MG1's power limits are their largest over speed (the torque limits are
   kept as the rows on ``P_mr``).

So the engine speed the fuel assumes (its best line) and the one the split implies
(``k w_r P_e / P_mr``) may differ: the record's ``exact_replay`` evaluates the solved powers
at the implied speed with the engine's own map and MG1's loss at its own speed, which bounds
the relaxation's error a posteriori. MG2 (speed fixed by the cycle) and the battery are
exact, as in the parallel program. Sizes: every component's ``scale`` (engine, MG1, MG2
torque-scaled at their speeds, the battery's cells), with their masses in the road load and
their costs per 100 km (eq. 27-31). The planetary is ideal apart from its efficiency on the
engine's power, and it has no inertia (nor has the DP).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import cvxpy as cp
import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError, InfeasibleDesign, SolverFailure
from hevstudy.physics.buffers import charge_from_cell_energy, replay_constant_power
from hevstudy.powertrain import planetary as PL
from hevstudy.powertrain import problem as P
from hevstudy.powertrain.planetary import PowerSplitModel
from hevstudy.powertrain.record import on_cycle_steps
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study

KW = 1e3  # W per kW
#: engine-on thresholds on the ring's demand searched when the study gives none [kW]
DEFAULT_THRESHOLDS_KW = (0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 18.0, 22.0, 27.0, 33.0)
#: powers of the best-line table (``best_line_fuel_w``) from 0 to the engine's largest [-]
BEST_LINE_POINTS = 241
#: at most this many lines of the fuel's hull per interval (a subset of a convex hull's
#: supporting lines is still below it: the bound stays a bound)
MAX_FUEL_LINES = 24
#: price on every relaxed loss [EUR/kWh], as ``convex.build``'s ``loss_penalty``: waste goes
#: to the friction brake, not into a loss epigraph's slack; not counted in any cost
LOSS_PENALTY_EUR_PER_KWH = 1e-3


@dataclass
class SplitData:
    """Everything the program of one cycle reads, at scale 1 of each component (SI)."""

    model: PowerSplitModel
    sizings: dict[str, P.Sizing]
    k_ratio: float  # R / (S + R): the ring's share of the engine torque
    sun_share: float  # S / (S + R): the sun's (MG1's)
    w_lo: np.ndarray  # engine-on carrier speed range [rad/s]
    w_hi: np.ndarray
    can_run: np.ndarray  # the range is not empty
    must_run: np.ndarray  # electric driving impossible (MG1 over speed, MG2 short)
    engine_p_max_w: float
    engine_t_max_nm: float
    fuel_alpha_w: np.ndarray  # hull lines F >= alpha s + beta P [W], [-]
    fuel_beta: np.ndarray
    mg1_off_a0_w: np.ndarray  # MG1's no-load loss with the engine off [W]
    mg1_on: dict[str, np.ndarray]  # loss coefficient bounds with the engine on
    mg1_t_max_nm: float
    mg1_p_max_w: float
    mg2_w: np.ndarray  # MG2 speed [rad/s]
    mg2_hi_w: np.ndarray
    mg2_lo_w: np.ndarray
    mg2_coef: tuple[np.ndarray, np.ndarray, np.ndarray]
    mg2_gen: tuple[np.ndarray, np.ndarray] | None
    battery: P.Buffer
    start_penalty_eur: float
    final_drive_efficiency: float
    #: the fixed mass of the components without a size (planetary, final drive) [kg]
    unsized_mass_kg: float
    names: dict[str, str] = field(default_factory=dict)


def split_data(study: Study, cycle: Cycle) -> SplitData:
    """The program's data of a power-split study on a cycle (module docstring)."""
    nominal = PL.nominal_study(study)
    m = PL.power_split_model(nominal, cycle)
    # the planetary's reactions to one unit of engine torque: the ring's share k = R / (S + R)
    # drives the car, the sun's S / (S + R) is what MG1 holds (``planetary.reaction_torques``)
    t_sun, t_ring = PL.reaction_torques(1.0, m.sun_teeth, m.ring_teeth)
    k = -float(t_ring)
    w_lo, w_hi = PL.engine_on_speed_range(m)
    can_run = w_lo <= w_hi
    p_max, t_max = PL.engine_power_max_w(m)
    alpha, beta = PL.lower_convex_hull(*PL.best_line_points(m, BEST_LINE_POINTS))
    if alpha.size > MAX_FUEL_LINES:
        pick = np.unique(np.linspace(0, alpha.size - 1, MAX_FUEL_LINES).round().astype(int))
        alpha, beta = alpha[pick], beta[pick]
    w1_off = np.abs(PL.electric_mg1_speed(m.ring_rad_s, m.sun_teeth, m.ring_teeth))
    a0_off, _, _ = m.mg1.loss.coefficients(w1_off)
    lo1, hi1 = PL.mg1_speed_bounds(m, np.minimum(w_lo, w_hi), np.maximum(w_lo, w_hi))
    w2 = m.ring_rad_s * m.mg2_ratio
    hi2, lo2 = m.mg2.limits_w(w2)
    coef2 = m.mg2.loss.coefficients(w2)
    gen2 = m.mg2.loss.generating_coefficients(w2)
    p_ring = m.ring_power_w
    must = (w1_off > m.mg1.max_speed_rad_s * (1 + 1e-9)) | (p_ring > hi2 * (1 + 1e-9))
    eng: Any = study.components[m.names["engine"]]
    fd: Any = study.components[m.names["final_drive"]]
    eco = m.economy
    start_eur = (
        float(eng.start_penalty_g)
        * eco.fuel_price_eur_per_l
        / (float(study.prices.fuel_density_kg_per_l) * 1e3)
    )
    mg1 = m.mg1
    return SplitData(
        model=m,
        sizings=PL.split_sizings(study, m.names),
        k_ratio=k,
        sun_share=-float(t_sun),
        w_lo=w_lo,
        w_hi=w_hi,
        can_run=can_run,
        must_run=must,
        engine_p_max_w=p_max,
        engine_t_max_nm=t_max,
        fuel_alpha_w=alpha,
        fuel_beta=beta,
        mg1_off_a0_w=np.asarray(a0_off, float) * np.ones(m.demand.n),
        mg1_on=PL.loss_coefficient_bounds(mg1.loss, lo1, hi1),
        mg1_t_max_nm=float(
            np.max(PL.torque_limit_nm(mg1.comp, np.linspace(0.0, mg1.max_speed_rad_s, 64)))
        ),
        mg1_p_max_w=float(mg1.comp.max_power_kw) * KW,
        mg2_w=np.asarray(w2, float),
        mg2_hi_w=np.asarray(hi2, float),
        mg2_lo_w=np.asarray(lo2, float),
        mg2_coef=tuple(np.asarray(c, float) * np.ones(m.demand.n) for c in coef2),  # type: ignore[arg-type]
        mg2_gen=None
        if gen2 is None
        else tuple(np.asarray(g, float) * np.ones(m.demand.n) for g in gen2),  # type: ignore[arg-type]
        battery=m.buffer,
        start_penalty_eur=start_eur,
        final_drive_efficiency=float(fd.efficiency),
        unsized_mass_kg=sum(
            float(getattr(c, "mass_fixed_kg", 0.0))
            for n, c in study.components.items()
            if n not in {m.names[r] for r in ("engine", "mg1", "mg2", "battery")}
        ),
        names=dict(m.names),
    )


def check_split(d: SplitData, file: str | None = None) -> None:
    """ConfigError where the data cannot make the program: a fuel line set that is empty, a
    MG1 whose torque limit is unbounded (the ring rows need it finite)."""
    if d.fuel_alpha_w.size == 0:
        raise ConfigError(
            "the engine's best-efficiency line is empty (no speed gives any power)",
            file=file,
            path=f"components.{d.names['engine']}",
        )
    if not np.isfinite(d.mg1_t_max_nm):
        raise ConfigError(
            "the convex power split needs MG1's torque limit (limits.max_torque_nm): it "
            "bounds the engine torque MG1 can hold on the sun",
            file=file,
            path=f"components.{d.names['mg1']}.limits",
        )


def _scale(prog: Program, name: str, sizing: P.Sizing) -> Any:
    sc = sizing.scale
    if sc.fixed:
        return float(sc.lower)
    v = cp.Variable(name=f"{name}-scale")
    prog.constraints += [v >= sc.lower, v <= sc.upper]
    prog.vars[f"{name}-scale"] = v
    return v


def _times(a: Any, s: Any) -> Any:
    """``a * s`` elementwise for a size that is a number or a scalar expression."""
    if isinstance(s, cp.Expression):
        return cp.multiply(a, s * np.ones(np.shape(a)[0] if np.ndim(a) else 1))
    return a * float(s)


def _quad_over(prog: Program, T: Any, c: np.ndarray, x: Any, s: Any) -> None:
    """``T >= c x^2 / s`` elementwise (c >= 0 constant, s > 0 a size), one rotated cone per
    element: ``||(2 sqrt(c) x, s - T)|| <= s + T``."""
    n = int(np.size(c))
    sv = s * np.ones(n) if isinstance(s, cp.Expression) else np.full(n, float(s))
    z = cp.vstack([cp.multiply(2.0 * np.sqrt(np.asarray(c, float)), x), sv - T])
    prog.constraints.append(cp.SOC(sv + T, z, axis=0))


@dataclass
class Program:
    """A built program of one cycle on one engine schedule (``on``)."""

    data: SplitData
    on: np.ndarray
    vars: dict[str, Any] = field(default_factory=dict)
    expr: dict[str, Any] = field(default_factory=dict)
    constraints: list = field(default_factory=list)
    cvx: cp.Problem | None = None


def build_program(d: SplitData, on: np.ndarray, scales: dict[str, Any] | None = None) -> Program:
    """The program of one cycle (module docstring) on the engine schedule ``on`` (a bool per
    interval); ``scales``: shared size expressions (several cycles), else its own.

    A program per schedule, the schedule as numbers: the fuel's hull lines only where the
    engine is on (off, ``G = P_e = 0`` and the lines say ``F >= 0``, which ``F``'s bound
    already does). With the schedule as cvxpy Parameters, one program for every schedule of a
    cycle, the first solve compiled for 6.7 s and 1.8 GB on UDDS, each later one 0.005 s, and
    every interval kept all 24 lines; built per schedule each compiles in 0.10-0.16 s (measured
    2026-12-25, docs/benchmarks.md "Power split")."""
    prog = Program(d, np.asarray(on, bool).copy())
    m = d.model
    n = m.demand.n
    dt_h = m.demand.dt_s / 3600.0
    per100 = 1e5 / m.demand.distance_m
    if scales is None:
        scales = {r: _scale(prog, r, d.sizings[r]) for r in ("engine", "mg1", "mg2", "battery")}
    sE, s1, s2, sB = (scales[r] for r in ("engine", "mg1", "mg2", "battery"))
    prog.expr["scales"] = scales
    onf = prog.on.astype(float)
    on_idx = np.flatnonzero(prog.on)
    # MG1's no-load loss: the least over its speed range with the engine on, exact with it off
    a0_1 = (onf * d.mg1_on["a0_min"] + (1.0 - onf) * d.mg1_off_a0_w) / KW
    # mass and the ring's demand (eq. 27, 38): traction through the final drive's efficiency
    mass: Any = m.demand.mass_fixed_kg + d.unsized_mass_kg
    for r in ("engine", "mg1", "mg2", "battery"):
        z = d.sizings[r]
        mass = mass + z.mass_kg_fixed + z.mass_kg_per_scale * scales[r]
    prog.expr["mass_kg"] = mass
    wf = m.demand.wheel_power_fixed_w / KW
    wk = m.demand.wheel_power_per_kg_w / KW
    demand = wf + (
        cp.multiply(wk, mass * np.ones(n)) if isinstance(mass, cp.Expression) else wk * mass
    )
    prog.expr["wheel_kw"] = demand
    eta_fd = d.final_drive_efficiency
    P_e = cp.Variable(n, nonneg=True, name="engine-P")
    P_mr = cp.Variable(n, nonneg=True, name="ring-P_engine")
    P_2 = cp.Variable(n, name="mg2-P")
    F = cp.Variable(n, nonneg=True, name="engine-fuel")
    L1 = cp.Variable(n, nonneg=True, name="mg1-loss")
    L2 = cp.Variable(n, nonneg=True, name="mg2-loss")
    prog.vars.update(P_e=P_e, P_mr=P_mr, P_2=P_2, F=F, L1=L1, L2=L2)
    kw_r = d.k_ratio * m.ring_rad_s
    c = prog.constraints
    # the engine: on by the schedule (G = on s_E), its largest power, the fuel's hull lines
    G = cp.Variable(n, nonneg=True, name="engine-on_scale")
    prog.vars["G"] = G
    c.append(G == _times_const(onf, sE, n))
    c.append(P_e <= (d.engine_p_max_w / KW) * G)
    if on_idx.size:
        F_on, G_on, P_on = F[on_idx], G[on_idx], P_e[on_idx]
        for a, b in zip(d.fuel_alpha_w, d.fuel_beta):
            c.append(F_on >= (a / KW) * G_on + b * P_on)
    # the split: engine speed range, engine and MG1 torque limits
    w_lo = np.maximum(d.w_lo, 1e-9)
    w_hi = np.maximum(d.w_hi, 1e-9)
    c.append(P_mr >= cp.multiply(kw_r / w_hi, P_e))
    c.append(P_mr <= cp.multiply(kw_r / w_lo, P_e))
    moving = kw_r > 0
    if np.any(moving):
        i = np.flatnonzero(moving)
        c.append(P_mr[i] <= _times(kw_r[i] * d.engine_t_max_nm / KW, sE))
        t1 = kw_r[i] * d.mg1_t_max_nm / d.sun_share / KW
        c.append(P_mr[i] <= _times(t1, s1))
    P_1 = P_mr - P_e
    prog.expr["P_1"] = P_1
    c += [P_1 <= _times(np.full(n, d.mg1_p_max_w / KW), s1)]
    c += [P_1 >= -_times(np.full(n, d.mg1_p_max_w / KW), s1)]
    # MG1's loss: the least over its speed range with the engine on, exact with it off
    b1 = d.mg1_on
    T1 = cp.Variable(n, nonneg=True, name="mg1-quad")
    _quad_over(prog, T1, b1["a2_min"] * KW, P_1, s1)
    base1 = _times_const(a0_1, s1, n)
    c.append(L1 >= base1 + cp.multiply(b1["a1_min"], P_1) + T1)
    c.append(L1 >= base1 + cp.multiply(b1["a1_max"], P_1) + T1)
    if "a1g_min" in b1:
        T1g = cp.Variable(n, nonneg=True, name="mg1-quad_gen")
        _quad_over(prog, T1g, b1["a2g_min"] * KW, P_1, s1)
        c.append(L1 >= base1 + cp.multiply(b1["a1g_min"], P_1) + T1g)
        c.append(L1 >= base1 + cp.multiply(b1["a1g_max"], P_1) + T1g)
    # MG2 at the ring's speed (exact), 0 at standstill
    turning = d.mg2_w > 0
    still = np.flatnonzero(~turning)
    if still.size:
        c += [P_2[still] == 0, L2[still] == 0]
    j2 = np.flatnonzero(turning)
    if j2.size:
        P2 = P_2[j2]
        c += [P2 <= _times(d.mg2_hi_w[j2] / KW, s2), P2 >= _times(d.mg2_lo_w[j2] / KW, s2)]
        a0, a1, a2 = (x[j2] for x in d.mg2_coef)
        T2 = cp.Variable(j2.size, nonneg=True, name="mg2-quad")
        _quad_over(prog, T2, a2 * KW, P2, s2)
        c.append(L2[j2] >= _times(a0 / KW, s2) + cp.multiply(a1, P2) + T2)
        if d.mg2_gen is not None:
            a1g, a2g = (x[j2] for x in d.mg2_gen)
            T2g = cp.Variable(j2.size, nonneg=True, name="mg2-quad_gen")
            _quad_over(prog, T2g, a2g * KW, P2, s2)
            c.append(L2[j2] >= _times(a0 / KW, s2) + cp.multiply(a1g, P2) + T2g)
    # the ring: the engine's share, less the planetary's loss, plus MG2, at least the demand
    ring = P_mr - (1.0 - m.planetary_efficiency) * P_e + P_2
    prog.expr["ring_kw"] = ring
    d_lo, d_hi = _demand_range(d, scales)
    trac, brake = np.flatnonzero(d_hi > 0), np.flatnonzero(d_lo < 0)
    if trac.size:
        c.append(ring[trac] >= demand[trac] / eta_fd)
    if brake.size:
        c.append(ring[brake] >= demand[brake] * eta_fd)
    rest = np.flatnonzero((d_hi <= 0) & (d_lo >= 0))
    if rest.size:
        c.append(ring[rest] >= 0)
    # the battery (eq. 10-22): terminal power = both machines' electrical powers + auxiliary
    aux = np.broadcast_to(np.asarray(m.auxiliary_w, float), (n,)) / KW
    P_t = P_1 + L1 + P_2 + L2 + aux
    prog.expr["P_battery_kw"] = P_t
    _battery(prog, d.battery, sB, P_t, dt_h)
    # the objective: fuel, components (weighted), the loss penalty (not counted)
    eco = m.economy
    fuel_eur_per_kwh = eco.fuel_price_eur_per_l / (eco.fuel_energy_j_per_l / 3.6e6)
    fuel_kwh = dt_h @ F
    prog.expr["fuel_kwh"] = fuel_kwh
    fuel_cost = fuel_eur_per_kwh * per100 * fuel_kwh
    comp: Any = 0.0
    for r in ("engine", "mg1", "mg2", "battery"):
        z = d.sizings[r]
        f = eco.per_100km_factor(z.lifetime_years)
        comp = comp + f * (z.cost_eur_fixed + z.cost_eur_per_scale * scales[r])
    prog.expr["component_eur_per_100km"] = comp
    prog.expr["fuel_eur_per_100km"] = fuel_cost
    pen = LOSS_PENALTY_EUR_PER_KWH * per100 * (dt_h @ (L1 + L2 + prog.vars["battery-loss"]))
    prog.expr["objective"] = fuel_cost + eco.component_cost_weight * comp + pen
    return prog


def _times_const(a: np.ndarray, s: Any, n: int) -> Any:
    """A vector of numbers times a size (a variable or a number)."""
    if isinstance(s, cp.Expression):
        return cp.multiply(a, s * np.ones(n))
    return a * float(s)


def _demand_range(d: SplitData, scales: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Least and largest wheel demand per interval over the size bounds [kW]."""
    dem = d.model.demand
    ends = []
    for bound in ("lower", "upper"):
        mass = dem.mass_fixed_kg + d.unsized_mass_kg
        for r in ("engine", "mg1", "mg2", "battery"):
            z = d.sizings[r]
            s = z.scale.lower if bound == "lower" else z.scale.upper
            mass += z.mass_kg_fixed + z.mass_kg_per_scale * s
        ends.append(dem.wheel_power_w(mass) / KW)
    return np.minimum(*ends), np.maximum(*ends)


def _battery(prog: Program, b: P.Buffer, sB: Any, P_t: Any, dt_h: np.ndarray) -> None:
    """The battery of the convex paper (eq. 10-22) in kW and kWh: internal power ``P_s``,
    loss ``L >= R P_s^2 / D``, ``D = n0 (s u0^2 + 2 e / C)`` per unit of ``n0 u0^2``, energy
    window, charge-sustaining end, current limits (exact for a constant OCV; the
    two-sided cone ``Q^2 <= c^2 s D`` per direction otherwise)."""
    n = dt_h.size
    n0, u0, R = b.n_cells, b.cell_u0_v, b.cell_resistance_ohm
    inv_c = 0.0 if np.isinf(b.cell_capacitance_f) else 1.0 / b.cell_capacitance_f
    E = cp.Variable(n + 1, name="battery-E")  # [kWh]
    P_s = cp.Variable(n, name="battery-P_s")
    L = cp.Variable(n, nonneg=True, name="battery-loss")
    prog.vars.update({"battery-E": E, "battery-P_s": P_s, "battery-loss": L})
    c = prog.constraints
    c.append(E[1:] == E[:-1] - cp.multiply(dt_h, P_s))
    c.append(P_t == P_s - L)
    e_lo = n0 * b.cell_energy_min_j / 3.6e6
    e_hi = n0 * b.cell_energy_max_j / 3.6e6
    c += [E >= e_lo * sB, E <= e_hi * sB]
    e0 = n0 * float(b.initial_cell_energy_j or 0.5 * (b.cell_energy_min_j + b.cell_energy_max_j))
    c += [E[0] == e0 / 3.6e6 * sB, E[n] >= E[0]]
    # D / (n0 u0^2) = s + 2 (E_J / n0) / (C u0^2), E_J = 3.6e6 E
    d_e = 2.0 * 3.6e6 * inv_c / (n0 * u0 * u0)
    D: Any = sB * np.ones(n) if isinstance(sB, cp.Expression) else np.full(n, float(sB))
    if d_e > 0:
        D = D + d_e * E[:-1]
    coef = R * KW / (n0 * u0 * u0)  # L_kW >= coef P_kW^2 / D
    z = cp.vstack([2.0 * np.sqrt(coef) * P_s, D - L])
    c.append(cp.SOC(D + L, z, axis=0))
    prog.expr["battery-D"] = D
    for i_lim, sign in ((b.cell_i_max_a, 1.0), (-b.cell_i_min_a, -1.0)):
        if not np.isfinite(i_lim):
            continue
        cap = i_lim * n0 * u0 / KW  # |P_s| <= cap sqrt(s D) [kW]
        if d_e == 0:
            c.append(sign * P_s <= _times(np.full(n, cap), sB))
        else:
            Q = cp.Variable(n, nonneg=True, name=f"battery-Q{'+' if sign > 0 else '-'}")
            c.append(Q >= sign * P_s)
            sv = sB * np.ones(n) if isinstance(sB, cp.Expression) else np.full(n, float(sB))
            zz = cp.vstack([2.0 * Q / cap, sv - D])
            c.append(cp.SOC(sv + D, zz, axis=0))


def schedule(d: SplitData, threshold_w: float | None) -> np.ndarray:
    """The engine on where the ring's demand (at the rated sizes) is above the threshold, and
    where electric driving is impossible; off where its speed range is empty."""
    p = d.model.ring_power_w
    on = np.zeros(p.size, bool) if threshold_w is None else p > threshold_w
    return (on | d.must_run) & d.can_run


def starts(on: np.ndarray) -> int:
    """Engine starts of a schedule (off at the start of the cycle, as the DP's mode 0)."""
    return int(np.count_nonzero(np.diff(np.concatenate([[0], np.asarray(on, int)])) > 0))


#: Clarabel's settings on each try, until one ends optimal: without iterative refinement (each
#: iteration cheaper; the convergence test uses the true residuals, so "optimal" means the same
#: tolerances, as ``convex.solve``), with it, then with a stronger static regularisation.
#: Every key is sent on every try (cvxpy would keep a cached solver's previous settings)
CLARABEL_TRIES = (
    {
        "tol_gap_rel": 1e-7,
        "tol_gap_abs": 1e-7,
        "static_regularization_constant": 1e-8,
        "iterative_refinement_enable": False,
    },
    {
        "tol_gap_rel": 1e-7,
        "tol_gap_abs": 1e-7,
        "static_regularization_constant": 1e-8,
        "iterative_refinement_enable": True,
    },
    {
        "tol_gap_rel": 1e-7,
        "tol_gap_abs": 1e-7,
        "static_regularization_constant": 1e-7,
        "iterative_refinement_enable": True,
    },
)


def _solve(prog: Program, solver: str, opts: dict[str, Any]) -> str:
    """Solve the built program; its cvxpy status ("solver_error: ..." on a solver error)."""
    if prog.cvx is None:
        prog.cvx = cp.Problem(cp.Minimize(prog.expr["objective"]), prog.constraints)
    return solve_problem(prog.cvx, solver, opts)


def solve_problem(problem: cp.Problem, solver: str, opts: dict[str, Any]) -> str:
    """Solve a cvxpy problem by Clarabel's ``CLARABEL_TRIES`` (or ECOS once), the solver's
    accuracy warning left to the status; the status of the last try. A fresh solver each
    try (no warm start: Clarabel has none of its iterates, and cvxpy's would reuse the
    previous schedule's equilibration, making a schedule's answer depend on the one before).
    A user's ``iterative_refinement_enable`` skips the tries that differ from it."""
    tries: tuple[dict[str, Any], ...] = CLARABEL_TRIES if solver == "clarabel" else ({},)
    if "iterative_refinement_enable" in opts:
        want = bool(opts["iterative_refinement_enable"])
        tries = tuple(t for t in tries if t.get("iterative_refinement_enable", want) == want)
    name = cp.CLARABEL if solver == "clarabel" else cp.ECOS
    status = "not solved"
    for base in tries:
        try:
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                problem.solve(solver=name, warm_start=False, **{**base, **opts})
        except cp.error.SolverError as exc:
            status = f"solver_error: {exc}"
            continue
        status = str(problem.status)
        if status == "optimal":
            break
    return status


def _thresholds(study: Study) -> list[float | None]:
    given = study.solver.engine_on_thresholds_kw
    kws = list(given) if given is not None else list(DEFAULT_THRESHOLDS_KW)
    return [t * KW for t in kws]


def solve_on(
    d: SplitData,
    on: np.ndarray,
    solver: str,
    opts: dict[str, Any],
    accept_inaccurate: bool = False,
) -> tuple[Program, str, float]:
    """Build and solve the program on one schedule: (program, status, objective + start
    penalties per 100 km); an infinite cost where the status is not a success (``optimal``,
    or ``optimal_inaccurate`` when the study accepts it: ``solver.accept_inaccurate``)."""
    prog = build_program(d, on)
    status = _solve(prog, solver, opts)
    usable = ("optimal", "optimal_inaccurate") if accept_inaccurate else ("optimal",)
    if status not in usable:
        return prog, status, float("inf")
    per100 = 1e5 / d.model.demand.distance_m
    cost = float(prog.cvx.value) + starts(on) * d.start_penalty_eur * per100  # type: ignore[union-attr]
    return prog, status, cost


def solve_power_split_convex(
    study: Study,
    cycle: Cycle,
    file: str | None = None,
    *,
    engine_on: np.ndarray | None = None,
) -> Solution:
    """The convex record of a power-split study on one cycle: the threshold search over the
    engine schedule (or the schedule ``engine_on`` given, on ``cycle``'s steps), the best design,
    its exact replay, its trajectories on the cycle's own steps (``record.on_cycle_steps``; until
    2026-12-25 the power split kept the merged rows, 1,144 of UDDS's 1,369, found by an
    independent replay)."""
    return on_cycle_steps(_solve_merged(study, cycle, file, engine_on=engine_on), cycle)


def _solve_merged(
    study: Study,
    cycle: Cycle,
    file: str | None = None,
    *,
    engine_on: np.ndarray | None = None,
) -> Solution:
    """``solve_power_split_convex`` with the trajectories on ``cycle``'s own (possibly merged)
    intervals, as the program solves them."""
    t0 = time.perf_counter()
    try:
        d = split_data(study, cycle)
        check_split(d, file)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    solver = study.solver.backend if study.solver.backend in ("clarabel", "ecos") else "clarabel"
    opts = dict(study.solver.options.get(solver, {}) or {})
    accept = bool(study.solver.accept_inaccurate)
    tries: list[dict[str, Any]] = []
    # the cheapest try so far: its cost, schedule, threshold, solved program and status
    best: tuple[float, np.ndarray, float | None, Program, str] | None = None
    if engine_on is not None:
        cands: list[tuple[float | None, np.ndarray]] = [
            (None, (np.asarray(engine_on, bool) | d.must_run) & d.can_run)
        ]
    else:
        cands = [(thr, schedule(d, thr)) for thr in _thresholds(study)]
    seen: dict[bytes, dict[str, Any]] = {}
    for thr, on in cands:
        key = on.tobytes()
        if key in seen:
            tries.append({**seen[key], "threshold_kw": None if thr is None else thr / KW})
            continue
        t1 = time.perf_counter()
        prog, status, cost = solve_on(d, on, solver, opts, accept)
        rec = {
            "threshold_kw": None if thr is None else thr / KW,
            "status": status,
            "cost_eur_per_100km": cost if np.isfinite(cost) else None,
            "engine_on_fraction": float(np.mean(on)),
            "solve_s": time.perf_counter() - t1,
        }
        tries.append(rec)
        seen[key] = rec
        if np.isfinite(cost) and (best is None or cost < best[0]):
            best = (cost, on, thr, prog, status)
        del prog  # one solved program kept: the best's
    if best is None:
        raise InfeasibleDesign(
            "the power-split design follows the cycle on no engine schedule searched: "
            + "; ".join(f"{t['threshold_kw']} kW: {t['status']}" for t in tries)
        )
    # the record is the best try's own solve (a schedule's program is built and solved afresh
    # each time, so solving it again would give the same figures)
    _, on, thr, prog, status = best
    sol = split_record(prog, on, study, status, time.perf_counter() - t0)
    search = {
        "engine_on_threshold_kw": None if thr is None else thr / KW,
        "threshold_search": tries,
        "schedule": "given" if engine_on is not None else "threshold search",
        "accept_inaccurate": accept,
    }
    return replace(sol, extra=dict(sol.extra, **search))


def _v(x: Any, n: int) -> np.ndarray:
    val = x.value if isinstance(x, cp.Expression) else x
    return np.asarray(val, float) * np.ones(n)


def split_record(
    prog: Program, on: np.ndarray, study: Study, status: str, solve_s: float
) -> Solution:
    """The Solution of a solved program: sizes, costs, trajectories, the exact replay."""
    d = prog.data
    m = d.model
    n = m.demand.n
    dt = m.demand.dt_s
    sc = {r: float(_v(v, 1)[0]) for r, v in prog.expr["scales"].items()}
    P_e = _v(prog.vars["P_e"], n) * KW
    P_mr = _v(prog.vars["P_mr"], n) * KW
    P_1 = P_mr - P_e
    P_2 = _v(prog.vars["P_2"], n) * KW
    F = _v(prog.vars["F"], n) * KW
    P_t = _v(prog.expr["P_battery_kw"], n) * KW
    E = _v(prog.vars["battery-E"], n + 1) * 3.6e6
    eco = m.economy
    per100 = 1e5 / m.demand.distance_m
    fuel_j = float(dt @ F)
    fuel_l100 = fuel_j / eco.fuel_energy_j_per_l * per100
    op = fuel_l100 * eco.fuel_eur_per_l
    comp = float(_v(prog.expr["component_eur_per_100km"], 1)[0])
    b = d.battery
    cells = b.n_cells * sc["battery"]
    soc = (
        charge_from_cell_energy(E / cells, b.cell_u0_v, b.cell_capacitance_f) / b.cell_charge_max_c
    )
    rep = exact_replay(d, sc, on, P_e, P_mr, P_2, P_t, float(E[0]))
    names = d.names
    sizes: dict[str, dict[str, float]] = {name: {"scale": 1.0} for name in names.values()}
    for r in ("engine", "mg1", "mg2"):
        comp_r: Any = study.components[names[r]]
        sizes[names[r]] = {"scale": sc[r], "power_kw": float(comp_r.max_power_kw) * sc[r]}
    sizes[names["battery"]] = {
        "scale": sc["battery"],
        "cells": cells,
        "energy_kwh": cells * b.cell_energy_nominal_j / 3.6e6,
        "usable_energy_kwh": cells * (b.cell_energy_max_j - b.cell_energy_min_j) / 3.6e6,
    }
    bn = names["battery"]
    w_c = rep.pop("engine_speed_rad_s")
    w_s = rep.pop("mg1_speed_rad_s")
    traj = {
        "time_s": m.demand.time_s.copy(),
        "speed_mps": m.demand.speed_mps.copy(),
        "P_ring_demand_kw": m.ring_power_w / KW,
        "engine_on": np.asarray(on, float),
        "engine_speed_rpm": w_c * 60 / (2 * np.pi),
        "mg1_speed_rpm": w_s * 60 / (2 * np.pi),
        "P_engine_kw": P_e / KW,
        "P_ring_engine_kw": P_mr / KW,
        "P_mg1_mech_kw": P_1 / KW,
        "P_mg2_mech_kw": P_2 / KW,
        "P_battery_kw": P_t / KW,
        "P_fuel_kw": F / KW,
        "P_fuel_exact_kw": rep.pop("fuel_w") / KW,
        "soc_" + bn: np.asarray(soc[:-1], float),
    }
    fuel_g = fuel_j / eco.fuel_energy_j_per_l * float(study.prices.fuel_density_kg_per_l) * 1e3
    n_starts = starts(on)
    extra: dict[str, Any] = {
        "topology": "power_split",
        "formulation": "power_split convex relaxation (convex/power_split.py)",
        "relaxation": (
            "lower bound on the engine schedule: fuel on the engine's best-efficiency line, "
            "MG1's loss the least over its speed range, the split's engine speed free "
            "within its range (docs/convex.md, power split)"
        ),
        "fuel_g": fuel_g,
        "fuel_kwh": fuel_j / 3.6e6,
        f"initial_soc_{bn}": float(soc[0]),
        f"final_soc_{bn}": float(soc[-1]),
        "initial_soc": float(soc[0]),
        "final_soc": float(soc[-1]),
        "engine_starts": n_starts,
        "engine_on_fraction": float(dt @ np.asarray(on, float)) / float(dt.sum()),
        "penalty_eur_per_100km": n_starts * d.start_penalty_eur * per100,
        "distance_m": m.demand.distance_m,
        "vehicle_mass_kg": float(_v(prog.expr["mass_kg"], 1)[0]),
        "component_costs_eur_per_100km": _component_costs(d, sc),
        "exact_replay": rep,
        "fuel_cost_eur_per_100km": op,
    }
    return Solution(
        method="convex",
        status=status,
        message=(
            "a relaxation: on its engine schedule a lower bound of the design's fuel, so a DP "
            "check above it is expected (docs/convex.md, Power split); exact_replay has the "
            "solved powers at the speeds they imply"
        ),
        sizes=sizes,
        costs_eur_per_100km={"operational": op, "component": comp, "total": op + comp},
        fuel_l_per_100km=fuel_l100,
        electricity_kwh_per_100km=0.0,
        max_relative_slack=rep["max_relative_slack"],
        solve_time_s=solve_s,
        trajectories=traj,
        extra=extra,
    )


def _component_costs(d: SplitData, sc: dict[str, float]) -> dict[str, float]:
    eco = d.model.economy
    return {
        d.names[r]: eco.per_100km_factor(z.lifetime_years) * z.cost_eur(sc[r])
        for r, z in d.sizings.items()
    }


def exact_replay(
    d: SplitData,
    sc: dict[str, float],
    on: np.ndarray,
    P_e: np.ndarray,
    P_mr: np.ndarray,
    P_2: np.ndarray,
    P_t: np.ndarray,
    e0_j: float,
) -> dict[str, Any]:
    """The solved powers [W] at the operating point they imply, with the model's own maps:
    the engine speed ``w_c = k w_r P_e / P_mr`` (its best-line speed at standstill, where the
    split sets none), the engine's fuel there, MG1's and MG2's electrical powers at their
    speeds, the battery replayed at those powers in the exact cell
    (``physics.buffers.replay_constant_power``), and where a limit is broken. Its fuel minus
    the program's is the relaxation's error on this schedule (>= 0 up to solver accuracy)."""
    m = d.model
    n = m.demand.n
    w_r = m.ring_rad_s
    kw_r = d.k_ratio * w_r
    on = np.asarray(on, bool)
    sE, s1, s2 = sc["engine"], sc["mg1"], sc["mg2"]
    _, w_best = PL.best_line_fuel_w(m, np.clip(P_e / sE, 0.0, d.engine_p_max_w))
    with np.errstate(divide="ignore", invalid="ignore"):
        w_split = np.where(P_mr > 1e-6 * KW, kw_r * P_e / P_mr, w_best)
    w_c = np.where(on, np.where(kw_r > 0, w_split, w_best), 0.0)
    w_c = np.where(on, np.clip(w_c, m.engine_idle_rad_s, m.engine_max_rad_s), 0.0)
    fuel = np.where(on, P_e + m.engine_loss.loss_w(P_e, w_c, scale=sE), 0.0)
    t_e = np.where(on & (w_c > 0), P_e / np.maximum(w_c, 1e-9), 0.0)
    t_cap = PL.torque_limit_nm(m.engine, w_c) * sE
    w_s = np.where(
        on,
        PL.sun_speed(w_c, w_r, m.sun_teeth, m.ring_teeth),
        PL.electric_mg1_speed(w_r, m.sun_teeth, m.ring_teeth),
    )
    P_1 = P_mr - P_e
    e1 = P_1 + m.mg1.loss.loss_w(P_1, np.abs(w_s), scale=s1)
    w2 = d.mg2_w
    e2 = np.where(w2 > 0, P_2 + m.mg2.loss.loss_w(P_2, w2, scale=s2), P_2)
    aux = np.broadcast_to(np.asarray(m.auxiliary_w, float), (n,))
    p_bat = e1 + e2 + aux
    b = d.battery
    cells = b.n_cells * sc["battery"]
    q0 = float(charge_from_cell_energy(e0_j / cells, b.cell_u0_v, b.cell_capacitance_f))
    rp = replay_constant_power(
        q0,
        p_bat / cells,
        m.demand.dt_s,
        u0_v=b.cell_u0_v,
        capacitance_f=b.cell_capacitance_f,
        resistance_ohm=b.cell_resistance_ohm,
    )
    soc = rp["charge_c"] / b.cell_charge_max_c
    dt = m.demand.dt_s
    eco = m.economy
    per100 = 1e5 / m.demand.distance_m
    fuel_l100 = float(dt @ fuel) / eco.fuel_energy_j_per_l * per100
    mg1_top = m.mg1.max_speed_rad_s * (1 + 1e-6)
    t1 = np.abs(t_e) * d.sun_share
    t1_cap = PL.torque_limit_nm(m.mg1.comp, w_s) * s1
    ref = max(float(np.max(np.abs(P_t))), 1.0)
    slack = float(np.max(np.abs(p_bat - P_t))) / ref
    soc_lo = (
        float(charge_from_cell_energy(b.cell_energy_min_j, b.cell_u0_v, b.cell_capacitance_f))
        / b.cell_charge_max_c
    )
    return {
        "engine_speed_rad_s": w_c,
        "mg1_speed_rad_s": w_s,
        "fuel_w": fuel,
        "fuel_l_per_100km": fuel_l100,
        "battery_energy_kwh_model": float(dt @ P_t) / 3.6e6,
        "battery_energy_kwh_exact": float(dt @ p_bat) / 3.6e6,
        "final_soc": float(soc[-1]) if np.isfinite(soc[-1]) else None,
        "initial_soc": float(soc[0]),
        "min_soc": float(np.nanmin(soc)),
        "below_window": bool(np.nanmin(soc) < soc_lo - 1e-6),
        "engine_torque_over_limit_steps": int(
            np.count_nonzero(on & (t_e > t_cap * (1 + 1e-6) + 1e-6))
        ),
        "mg1_over_speed_steps": int(np.count_nonzero(np.abs(w_s) > mg1_top)),
        "mg1_torque_over_limit_steps": int(np.count_nonzero(t1 > t1_cap * (1 + 1e-6) + 1e-6)),
        "max_relative_slack": slack,
        "note": (
            "the solved powers at the engine speed the split implies, on the model's own maps; "
            "fuel_l_per_100km minus the record's is the relaxation's error on this schedule"
        ),
    }


# --------------------------------------------------------------------------------------------
# several cycles (``cycles:``): one design
# --------------------------------------------------------------------------------------------


def prepare_power_split(study: Study, cycle: Cycle, file: str | None = None) -> SplitData:
    """The program's data with its checks, not solved (``validate``)."""
    try:
        d = split_data(study, cycle)
        check_split(d, file)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    return d


def solve_power_split_cycles(study: Study, cases: list, file: str | None = None) -> Solution:
    """A study with ``cycles:``: with every size fixed, each cycle's program on its own (the
    cycles share nothing else); with a free size, each cycle's schedule from its own search
    at the sizes' nominal values, then one joint program of every cycle over the shared sizes
    (the weighted operating cost plus the component cost)."""
    from hevstudy.powertrain.multicycle import call_on_case, weighted_solution

    names = [c.name for c, _ in cases]
    weights = [c.weight for c, _ in cases]
    sols = [call_on_case(case, _solve_merged, case.study, cycle, file) for case, cycle in cases]
    per = [on_cycle_steps(s, cycle) for s, (_, cycle) in zip(sols, cases)]
    free = [r for r, z in split_data(study, cases[0][1]).sizings.items() if not z.scale.fixed]
    if not free:
        out = weighted_solution(names, weights, per, method="convex")
        out = replace(out, extra=dict(out.extra, schedule="threshold search per cycle"))
    else:
        out = _joint(study, cases, file, sols, names, weights)
    return _per_cycle_keys(out, per)


#: one cycle's figures a ``cycles:`` record keeps in that cycle's entry, not at the top
PER_CYCLE = (
    "standstill_merge",
    "exact_replay",
    "engine_on_threshold_kw",
    "threshold_search",
    "initial_soc",
    "final_soc",
    "vehicle_mass_kg",
)


def _per_cycle_keys(out: Solution, sols: list[Solution]) -> Solution:
    """``out`` with each cycle's ``PER_CYCLE`` figures in its ``cycles`` entry (the weighted
    record would otherwise show the first cycle's at its top)."""
    extra = dict(out.extra)
    entries = [dict(e) for e in extra.get("cycles", [])]
    for e, s in zip(entries, sols):
        for k in PER_CYCLE:
            if k in s.extra:
                e[k] = s.extra[k]
    for k in PER_CYCLE:
        extra.pop(k, None)
    extra["cycles"] = entries
    return replace(out, extra=extra)


def _joint(
    study: Study,
    cases: list,
    file: str | None,
    sols: list[Solution],
    names: list[str],
    weights: list[float],
) -> Solution:
    """The joint program of every cycle on each one's best schedule (``solve_power_split_cycles``)."""
    from hevstudy.powertrain.multicycle import weighted_solution

    t0 = time.perf_counter()
    data = [split_data(case.study, cycle) for case, cycle in cases]
    holder = Program(data[0], np.zeros(data[0].model.demand.n, bool))
    scales = {r: _scale(holder, r, data[0].sizings[r]) for r in ("engine", "mg1", "mg2", "battery")}
    ons = [np.asarray(s.trajectories["engine_on"], bool) for s in sols]
    progs = [build_program(d, on, scales) for d, on in zip(data, ons)]
    obj: Any = 0.0
    cons = list(holder.constraints)
    for p, w in zip(progs, weights):
        e = p.expr
        comp = e["component_eur_per_100km"]
        op = e["objective"] - p.data.model.economy.component_cost_weight * comp
        obj = obj + w * op
        cons += p.constraints
    obj = (
        obj + data[0].model.economy.component_cost_weight * progs[0].expr["component_eur_per_100km"]
    )
    prob = cp.Problem(cp.Minimize(obj), cons)
    solver = study.solver.backend if study.solver.backend in ("clarabel", "ecos") else "clarabel"
    status = solve_problem(prob, solver, dict(study.solver.options.get(solver, {}) or {}))
    if status.startswith("solver_error"):
        raise SolverFailure(f"the joint power-split program failed: {status}")
    usable = ("optimal", "optimal_inaccurate") if study.solver.accept_inaccurate else ("optimal",)
    if status not in usable:
        raise InfeasibleDesign(f"the joint power-split program ended {status}")
    per = [
        on_cycle_steps(split_record(p, on, case.study, str(prob.status), 0.0), cycle)
        for p, on, (case, cycle) in zip(progs, ons, cases)
    ]
    out = weighted_solution(names, weights, per, method="convex")
    return replace(
        out,
        solve_time_s=time.perf_counter() - t0 + sum(s.solve_time_s for s in sols),
        extra=dict(
            out.extra,
            schedule="threshold search per cycle at the nominal sizes, then "
            "one joint program over the shared sizes",
        ),
    )


__all__ = [
    "SplitData",
    "build_program",
    "exact_replay",
    "prepare_power_split",
    "schedule",
    "solve_power_split_convex",
    "solve_power_split_cycles",
    "split_data",
]
