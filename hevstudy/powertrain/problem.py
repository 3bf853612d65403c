"""The solver-ready ``Problem``: demand, schedule, component models, prices and size bounds.

Everything here is a frozen dataclass of plain floats and numpy arrays in SI units
(W, J, s, kg, V, A, Ohm, F, EUR). Nothing is looked up later: the convex builder
(``hevstudy.convex``) reads only these fields. Per-interval arrays have length N, the number of
intervals of the cycle (``Cycle.intervals().n``); interval k runs from ``time_s[k]`` to
``time_s[k] + dt_s[k]``.

Sizes follow the convex paper (Egardt et al. 2014): every component has a scale factor ``s``
(1 = the nominal component described by the fields). Power limits, losses (by the perspective
``s f(P/s)``, eq. 7), masses and costs are affine in ``s``. A scale is fixed when
``lower == upper``.

Sign conventions: powers are positive in the direction of traction (motor mechanical output,
buffer discharging, grid to vehicle).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Literal, Self, TypeVar

import numpy as np

from hevstudy.errors import ConfigError
from hevstudy.physics.losses import quadratic_loss
from hevstudy.physics.road import road_load_force


@dataclass(frozen=True)
class Scale:
    """Size factor s [-] of a component: fixed (``lower == upper``) or free in [lower, upper]."""

    lower: float = 1.0
    upper: float = 1.0

    @property
    def fixed(self) -> bool:
        return self.lower == self.upper

    @classmethod
    def at(cls, value: float) -> Scale:
        return cls(value, value)


@dataclass(frozen=True)
class Sizing:
    """How a component's size enters the problem: its scale factor bounds and what scales with
    it (eq. 27-28, 34, 40). One record per component instead of the same fields on each.

    Attributes
    ----------
    scale : size factor bounds [-].
    mass_kg_fixed, mass_kg_per_scale : mass m(s) = fixed + per_scale * s^mass_exponent [kg].
    cost_eur_fixed, cost_eur_per_scale : purchase cost c(s) = fixed + per_scale *
        s^cost_exponent [EUR].
    lifetime_years : service life for the per-100-km component cost [years].
    mass_exponent, cost_exponent : 1 for the paper's affine models (eq. 1-2); otherwise the
        convex method solves a tangent (``tangent_at``) and relinearises (convex.relinearise).
    """

    scale: Scale = field(default_factory=Scale)
    mass_kg_fixed: float = 0.0
    mass_kg_per_scale: float = 0.0
    cost_eur_fixed: float = 0.0
    cost_eur_per_scale: float = 0.0
    lifetime_years: float = 10.0
    mass_exponent: float = 1.0
    cost_exponent: float = 1.0

    @property
    def affine(self) -> bool:
        """True when mass and cost are affine in the scale (both exponents 1)."""
        return self.mass_exponent == 1.0 and self.cost_exponent == 1.0

    def mass_kg(self, s: float) -> float:
        """Mass at scale ``s`` [kg]."""
        return self.mass_kg_fixed + self.mass_kg_per_scale * float(s) ** self.mass_exponent

    def cost_eur(self, s: float) -> float:
        """Purchase cost at scale ``s`` [EUR]."""
        return self.cost_eur_fixed + self.cost_eur_per_scale * float(s) ** self.cost_exponent

    def tangent_at(self, s0: float) -> Sizing:
        """The affine sizing that touches this one at scale ``s0`` (value and slope equal):
        ``a s^k`` becomes ``a s0^k (1 - k) + a k s0^(k-1) s`` [kg], [EUR]. Exact (itself) when
        the exponents are 1."""
        if self.affine:
            return self
        s0 = max(float(s0), 1e-9)

        def tangent(fixed: float, per: float, k: float) -> tuple[float, float]:
            return fixed + per * s0**k * (1.0 - k), per * k * s0 ** (k - 1.0)

        m0, m1 = tangent(self.mass_kg_fixed, self.mass_kg_per_scale, self.mass_exponent)
        c0, c1 = tangent(self.cost_eur_fixed, self.cost_eur_per_scale, self.cost_exponent)
        return replace(
            self,
            mass_kg_fixed=m0,
            mass_kg_per_scale=m1,
            cost_eur_fixed=c0,
            cost_eur_per_scale=c1,
            mass_exponent=1.0,
            cost_exponent=1.0,
        )


_S = TypeVar("_S", bound="Sized")


class Sized:
    """A component with a ``Sizing`` record; its fields read as the component's own
    (``c.scale``, ``c.mass_kg_per_scale``, ...), and ``with_sizing`` / ``with_scale`` give a copy
    with other values."""

    sizing: Sizing

    @property
    def scale(self) -> Scale:
        return self.sizing.scale

    @property
    def mass_kg_fixed(self) -> float:
        return self.sizing.mass_kg_fixed

    @property
    def mass_kg_per_scale(self) -> float:
        return self.sizing.mass_kg_per_scale

    @property
    def cost_eur_fixed(self) -> float:
        return self.sizing.cost_eur_fixed

    @property
    def cost_eur_per_scale(self) -> float:
        return self.sizing.cost_eur_per_scale

    @property
    def lifetime_years(self) -> float:
        return self.sizing.lifetime_years

    def with_sizing(self, **changes: Any) -> Self:
        """A copy with the sizing fields in ``changes`` replaced (``scale=Scale.at(2.0)``)."""
        return replace(self, sizing=replace(self.sizing, **changes))  # type: ignore[type-var]

    def with_scale(self, scale: Scale) -> Self:
        """A copy with the scale bounds ``scale``."""
        return self.with_sizing(scale=scale)


#: the fields of ``Sizing``, accepted by ``sized`` and ``replace_sized`` beside a component's own
SIZING_FIELDS = (
    "scale",
    "mass_kg_fixed",
    "mass_kg_per_scale",
    "cost_eur_fixed",
    "cost_eur_per_scale",
    "lifetime_years",
    "mass_exponent",
    "cost_exponent",
)


def _fields(s: Sizing) -> dict[str, Any]:
    return {k: getattr(s, k) for k in SIZING_FIELDS}


def _split(kw: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    own = {k: v for k, v in kw.items() if k not in SIZING_FIELDS}
    return own, {k: v for k, v in kw.items() if k in SIZING_FIELDS}


def sized(cls: type[_S], **kw: Any) -> _S:
    """``cls(**kw)`` with the ``Sizing`` fields among ``kw`` gathered into its ``sizing``:
    ``sized(Machine, speed_rad_s=w, ..., scale=Scale.at(1.0), cost_eur_per_scale=700.0)``."""
    own, siz = _split(kw)
    base = own.pop("sizing", None) or Sizing()
    make: Any = cls  # a Sized dataclass: it takes ``sizing``
    return make(**own, sizing=replace(base, **siz))


def replace_sized(obj: _S, **kw: Any) -> _S:
    """``dataclasses.replace`` that also takes the ``Sizing`` fields (``scale=...``)."""
    own, siz = _split(kw)
    if siz:
        own["sizing"] = replace(own.get("sizing", obj.sizing), **siz)
    target: Any = obj  # a Sized dataclass
    return replace(target, **own)


@dataclass(frozen=True)
class Demand:
    """What the cycle asks of the wheels, per interval, as a function of vehicle mass.

    Attributes
    ----------
    time_s : start time of each interval [s] (for messages and trajectories).
    dt_s : interval length [s].
    speed_mps : mean vehicle speed on the interval [m/s].
    wheel_power_fixed_w : wheel power that does not depend on the mass (aerodynamic drag,
        coast-down A and B terms, rotating parts of fixed inertia) [W].
    wheel_power_per_kg_w : wheel power per kg of vehicle mass (inertia ``v a``, rolling
        resistance, grade) [W/kg]. The wheel demand is
        ``wheel_power_fixed_w + wheel_power_per_kg_w * m(s)`` (eq. 38, 39, 44).
    mass_fixed_kg : vehicle mass that does not scale with any sized component (chassis,
        payload, driver) [kg]; component masses are added from the components.
    baseline_power_w : wheel power of the baseline vehicle (all scales = 1) [W], used by the
        engine on/off threshold rule (eq. 47).
    distance_m : cycle distance [m] (used for the per-100-km figures).
    performance : True on intervals of an appended performance part (convex paper, case
        study 2: acceleration requirement as a cycle), or None; see ``performance_mask``.
    merged : True on intervals that are merged standstill steps (``cycles.coarsen_standstill``:
        several of the cycle's own steps), or None; a buffer's loss there is evaluated at the
        step's mid-point energy instead of its start energy (docs/cycles.md).
    parked : True on intervals where the vehicle is parked (switched off, at standstill:
        ``powertrain.mission.parked_intervals``), or None. Parking and charging time is left
        out of the all-electric range's consumption.
    """

    time_s: np.ndarray
    dt_s: np.ndarray
    speed_mps: np.ndarray
    wheel_power_fixed_w: np.ndarray
    wheel_power_per_kg_w: np.ndarray
    mass_fixed_kg: float
    baseline_power_w: np.ndarray
    distance_m: float
    performance: np.ndarray | None = None
    merged: np.ndarray | None = None
    parked: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.dt_s.size)

    def driving(self) -> np.ndarray:
        """True on the intervals of the mission's driving: neither parked nor the appended
        performance run [-]."""
        keep = np.ones(self.n, bool)
        if self.performance is not None:
            keep &= ~self.performance
        if self.parked is not None:
            keep &= ~self.parked
        return keep

    def wheel_power_w(self, mass_kg: float) -> np.ndarray:
        """Wheel power demand at vehicle mass ``mass_kg`` [W]."""
        return self.wheel_power_fixed_w + self.wheel_power_per_kg_w * mass_kg


def performance_mask(cycle) -> np.ndarray | None:
    """Intervals of the performance part of ``cycle`` (``meta["performance_start_index"]``).

    The index is that of the sample where the performance segment starts
    (``hevstudy.cycles.append_performance_cycle``); intervals from it on are marked. None when
    the cycle has no performance part.
    """
    idx = cycle.meta.get("performance_start_index") if cycle.meta else None
    if idx is None:
        return None
    mask = np.zeros(cycle.n_samples - 1, dtype=bool)
    mask[int(idx) :] = True
    return mask


def demand_from_intervals(
    intervals,
    *,
    time_s: np.ndarray,
    mass_fixed_kg: float,
    baseline_mass_kg: float,
    rolling_coefficient: float,
    a_n: float = 0.0,
    b_n_per_mps: float = 0.0,
    c_n_per_mps2: float = 0.0,
    rotating_mass_kg: float = 0.0,
    gravity_mps2: float = 9.81,
    performance: np.ndarray | None = None,
    merged: np.ndarray | None = None,
    parked: np.ndarray | None = None,
) -> Demand:
    """Split the backward wheel model into mass-free and per-kg parts (road load is linear in m).

    Parameters
    ----------
    intervals : ``Cycle.intervals()``.
    time_s : the cycle's sample times [s] (the first N are used as interval starts).
    mass_fixed_kg : mass not scaling with components [kg].
    baseline_mass_kg : total mass of the baseline vehicle (all scales 1) [kg].
    rolling_coefficient : c_r [-]; a_n [N], b_n_per_mps [N/(m/s)], c_n_per_mps2 [N/(m/s)^2]:
        coast-down coefficients (use C = rho c_d A / 2 for a drag area).
    rotating_mass_kg : equivalent mass of rotating parts of fixed inertia (wheels) [kg].
    """
    v = intervals.speed_mps
    a = intervals.accel_mps2
    f_fixed = (
        road_load_force(
            v,
            intervals.grade,
            0.0,
            a_n=a_n,
            b_n_per_mps=b_n_per_mps,
            c_n_per_mps2=c_n_per_mps2,
            gravity_mps2=gravity_mps2,
        )
        + rotating_mass_kg * a
    )
    f_per_kg = (
        road_load_force(
            v,
            intervals.grade,
            1.0,
            rolling_coefficient=rolling_coefficient,
            gravity_mps2=gravity_mps2,
        )
        + a
    )
    p_fixed = f_fixed * v
    p_kg = f_per_kg * v
    return Demand(
        time_s=np.asarray(time_s, dtype=float)[: v.size].copy(),
        dt_s=intervals.dt_s.copy(),
        speed_mps=v.copy(),
        wheel_power_fixed_w=p_fixed,
        wheel_power_per_kg_w=p_kg,
        mass_fixed_kg=float(mass_fixed_kg),
        baseline_power_w=p_fixed + p_kg * baseline_mass_kg,
        distance_m=float(np.sum(intervals.dt_s * v)),
        performance=None if performance is None else np.asarray(performance, dtype=bool),
        merged=None if merged is None or not np.any(merged) else np.asarray(merged, dtype=bool),
        parked=None if parked is None or not np.any(parked) else np.asarray(parked, dtype=bool),
    )


@dataclass(frozen=True)
class Machine(Sized):
    """A traction machine (electric motor + power electronics), nominal size, per interval.

    Attributes
    ----------
    speed_rad_s : machine speed on each interval [rad/s].
    kinetic_rate_rad2_s3 : ``(w_end^2 - w_start^2) / (2 dt)`` per interval [rad^2/s^3]; the
        machine's inertial power is ``J(s) * kinetic_rate`` (eq. 39).
    loss_a0_w, loss_a1, loss_a2_per_w : loss ``a0 + a1 P + a2 P^2`` of the nominal machine at
        the interval's speed, P the mechanical power [W], [-], [1/W] (eq. 45); a2 >= 0.
    loss_a1_gen, loss_a2_gen_per_w : the generating branch ``a0 + a1g P + a2g P^2`` [-],
        [1/W], a2g >= 0, or None (both) for one branch; with it the loss is the larger of the
        two pieces (``physics.losses``; ``loss_w``).
    power_max_w : largest mechanical power of the nominal machine at that speed, >= 0 [W].
    power_min_w : smallest (most negative, generating) mechanical power, <= 0 [W] (eq. 9).
    rated_power_w : rated power of the nominal machine [W] (reporting only).
    inertia_kgm2_fixed, inertia_kgm2_per_scale : J(s) = fixed + per_scale * s [kg m^2].
    sizing : scale bounds, mass, cost and life (``Sizing``; read as ``scale``,
        ``mass_kg_fixed``, ...).
    """

    speed_rad_s: np.ndarray
    kinetic_rate_rad2_s3: np.ndarray
    loss_a0_w: np.ndarray
    loss_a1: np.ndarray
    loss_a2_per_w: np.ndarray
    power_max_w: np.ndarray
    power_min_w: np.ndarray
    rated_power_w: float
    inertia_kgm2_fixed: float = 0.0
    inertia_kgm2_per_scale: float = 0.0
    sizing: Sizing = field(default_factory=Sizing)
    loss_a1_gen: np.ndarray | None = None
    loss_a2_gen_per_w: np.ndarray | None = None

    @property
    def two_branch(self) -> bool:
        """True when the loss model has its own generating branch."""
        return self.loss_a1_gen is not None

    def generating_kw(self, index: Any = None) -> dict[str, Any]:
        """The generating branch as ``quadratic_loss``'s keywords (``a1_gen``, ``a2_gen_per_w``)
        at the intervals ``index`` (all when None); empty for one branch."""
        if self.loss_a1_gen is None or self.loss_a2_gen_per_w is None:
            return {}
        a1g, a2g = np.asarray(self.loss_a1_gen, float), np.asarray(self.loss_a2_gen_per_w, float)
        if index is not None:
            a1g = a1g if a1g.ndim == 0 else a1g[index]
            a2g = a2g if a2g.ndim == 0 else a2g[index]
        return {"a1_gen": a1g, "a2_gen_per_w": a2g}

    def loss_w(self, power_w: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """Loss ``s f(P / s)`` at mechanical power ``power_w`` (one per interval, or
        broadcasting against the coefficients) of the machine at size ``scale`` [W]."""
        return quadratic_loss(
            power_w,
            self.loss_a0_w,
            self.loss_a1,
            self.loss_a2_per_w,
            scale=scale,
            **self.generating_kw(),
        )


@dataclass(frozen=True)
class EngineGenerator(Sized):
    """Engine-generator unit of a series powertrain (EGU), nominal size.

    Fuel power ``P_f = P_Ge + s f_G(P_Ge / s)`` with ``f_G(P) = a0 + a1 P + a2 P^2`` (eq. 33, 46),
    ``P_Ge`` the electrical output [W]. Operated along its best-efficiency line, so the
    coefficients do not depend on speed.

    Attributes
    ----------
    loss_a0_w [W], loss_a1 [-], loss_a2_per_w [1/W] : nominal loss coefficients, a2 >= 0.
    power_max_w : largest electrical output of the nominal unit [W].
    power_min_w : smallest output while on, >= 0 [W].
    on : engine on/off per interval (sigma_G) or None to have the solver search thresholds on
        ``Demand.baseline_power_w`` (eq. 47).
    sizing : as for ``Machine``.
    """

    loss_a0_w: float
    loss_a1: float
    loss_a2_per_w: float
    power_max_w: float
    power_min_w: float = 0.0
    on: np.ndarray | None = None
    sizing: Sizing = field(default_factory=Sizing)


@dataclass(frozen=True)
class Engine(Sized):
    """Combustion engine on the gearbox input of a parallel powertrain, nominal size.

    Fuel power quadratic in mechanical power at each interval's engine speed (eq. 49),
    scaled by the perspective: ``P_f = c0 s + c1 P + c2 P^2 / s`` while on, 0 while off.

    Attributes
    ----------
    speed_rad_s : engine speed per interval (from the gear sequence) [rad/s].
    fuel_c0_w [W], fuel_c1 [-], fuel_c2_per_w [1/W] : coefficients per interval, c2 >= 0.
    power_max_w : largest mechanical power at that speed, nominal [W].
    rated_power_w : rated power of the nominal engine [W] (reporting).
    on : engine on/off per interval or None to search thresholds (eq. 47).
    sizing : as for ``Machine``.
    inertia_kgm2_per_scale : the crank's inertia at scale 1 [kg m^2]; while the engine is on
        it takes ``J s x kinetic_rate_rad2_s3`` of shaft power more (the DP; the convex
        leaves it out) [W].
    kinetic_rate_rad2_s3 : ``d(w^2 / 2) / dt`` of the shaft per interval [rad^2/s^3].
    """

    speed_rad_s: np.ndarray
    fuel_c0_w: np.ndarray
    fuel_c1: np.ndarray
    fuel_c2_per_w: np.ndarray
    power_max_w: np.ndarray
    rated_power_w: float
    on: np.ndarray | None = None
    sizing: Sizing = field(default_factory=Sizing)
    inertia_kgm2_per_scale: float = 0.0
    kinetic_rate_rad2_s3: np.ndarray | float = 0.0


@dataclass(frozen=True)
class Cvt:
    """A continuously variable transmission between the engine and the wheels (the convex
    paper's CVT extension; ``hevstudy.convex.cvt``, docs/convex.md "CVT").

    The engine speed is a variable per interval within ``[speed_min, speed_max]``; the
    program carries ``X = s x``, ``x = (w / speed_ref)^2``, so that the engine's rotational
    energy is ``E = J(s) w^2 / 2 = (inertia_per_scale speed_ref^2 / 2) X`` with
    ``J(s) = inertia_per_scale * s``. The motor turns at ``output speed x motor_ratio`` and
    is the ``Problem``'s ``motor``; the ``combustion`` engine keeps sizing, on/off and, on the
    ``stepped_model`` intervals, the fuel and limit (engine at idle, clutch slipping, as the
    stepped gearbox's first gear).

    Attributes
    ----------
    efficiency : CVT and motor-gear efficiency (already in ``final_drive_efficiency``) [-].
    ratio_min, ratio_max, motor_ratio : input / output speed [-].
    output_speed_rad_s : CVT output speed at each interval's mean speed [rad/s], (N,).
    speed_min_rad_s, speed_max_rad_s : engine speed range while on [rad/s], (N,); equal where
        the speed is fixed (slip, a single ratio, over-speed).
    stepped_model : intervals where the engine takes the ``combustion``'s per-interval model
        at a fixed speed: at idle with the launch clutch slipping (``ratio_max`` x output
        speed below idle) or over-speeding even at ``ratio_min`` (no power) [-], (N,).
    speed_ref_rad_s : reference of ``x`` [rad/s].
    fuel_a_w, fuel_b_w : ``c0 = a_k + b_k x`` on interval k [W], (N,), fitted over that
        interval's speed range (``powertrain.cvt.fit_affine_per_range``); fuel_c1 [-], (N,):
        the mean over the range; fuel_g_per_w, fuel_d_per_w: ``c2 = g + d / x`` [1/W], one
        fit over idle..top (``powertrain.cvt.fit_squared_speed``).
    limit_x [-], limit_w [W] : the nominal engine's power limit at grid points of x (chords).
    inertia_kgm2_per_scale : engine + CVT input inertia at scale 1 [kg m^2].
    map_speed_rad_s [rad/s], map_c0_w [W], map_c1 [-], map_c2_per_w [1/W] : the engine's fuel
        map (fuel = c0 + c1 P + c2 P^2), for the exact re-evaluation at the solved speeds.
    fit_errors : ``SquaredSpeedFit.errors``.
    slip_factor : per interval, the clutch's slip factor ``k = idle / (ratio_max w_out)`` where
        the engine runs at idle below it (1 elsewhere) [-]: the ``combustion``'s per-interval
        model there is in the power the clutch passes (c1 x k, c2 x k^2); the flywheel's
        spin-up power does not pass the clutch, so the shaft gives ``k P_in + P_rot``.
        None: 1 everywhere.
    """

    efficiency: float
    ratio_min: float
    ratio_max: float
    motor_ratio: float
    output_speed_rad_s: np.ndarray
    speed_min_rad_s: np.ndarray
    speed_max_rad_s: np.ndarray
    stepped_model: np.ndarray
    speed_ref_rad_s: float
    fuel_a_w: np.ndarray
    fuel_b_w: np.ndarray
    fuel_c1: np.ndarray
    fuel_g_per_w: float
    fuel_d_per_w: float
    limit_x: np.ndarray
    limit_w: np.ndarray
    inertia_kgm2_per_scale: float
    map_speed_rad_s: np.ndarray
    map_c0_w: np.ndarray
    map_c1: np.ndarray
    map_c2_per_w: np.ndarray
    fit_errors: dict[str, float] = field(default_factory=dict)
    slip_factor: np.ndarray | None = None

    def slip(self) -> np.ndarray:
        """``slip_factor``, 1 where it is None [-]."""
        if self.slip_factor is None:
            return np.ones(np.shape(self.output_speed_rad_s))
        return np.asarray(self.slip_factor, float)

    def x_of(self, speed_rad_s: np.ndarray) -> np.ndarray:
        """``(w / speed_ref)^2`` [-]."""
        return (np.asarray(speed_rad_s, float) / self.speed_ref_rad_s) ** 2


@dataclass(frozen=True)
class CellTable:
    """A cell's OCV and resistances tabulated over SOC (linear interpolation, held at the
    ends), the DP's battery (``dp.engine.BatteryTransition``); the affine fields of the
    ``Buffer`` are then its least-squares line, for the records' energies only.

    Attributes
    ----------
    soc : SOC grid [-], increasing.
    ocv_v, r_discharge_ohm, r_charge_ohm : one cell's OCV [V] and resistances [Ohm] there.
    coulombic_efficiency_charge : share of the charging current stored [-].
    """

    soc: np.ndarray
    ocv_v: np.ndarray
    r_discharge_ohm: np.ndarray
    r_charge_ohm: np.ndarray
    coulombic_efficiency_charge: float = 1.0


@dataclass(frozen=True)
class BufferThermal:
    """Lumped pack temperature of a buffer (``physics.thermal``), nominal pack at scale 1.

    ``C dT/dt = P_loss - (T - T_amb) / R_th``; a pack at scale s has ``s C`` and ``R_th / s``
    (``physics.thermal.pack_parameters``).

    Attributes
    ----------
    heat_capacity_j_per_k : C of the nominal pack [J/K].
    thermal_resistance_k_per_w : R_th of the nominal pack to the ambient [K/W].
    ambient_c, initial_c, max_temperature_c : ambient, initial and highest allowed pack
        temperature [C].
    resistance_coefficient_per_k : alpha of the cell resistance ``R (1 + alpha (T - T_ref))``,
        0 for a constant R (the convex method needs 0) [1/K].
    resistance_reference_c : T_ref [C].
    """

    heat_capacity_j_per_k: float
    thermal_resistance_k_per_w: float
    ambient_c: float
    initial_c: float
    max_temperature_c: float
    resistance_coefficient_per_k: float = 0.0
    resistance_reference_c: float = 25.0


@dataclass(frozen=True)
class BufferWear:
    """C-rate-weighted throughput wear of a battery's cells (``physics.wear``).

    Attributes
    ----------
    end_of_life_throughput_ah_per_ah : Gamma, throughput to end of life per Ah of capacity
        at the reference C-rate [Ah/Ah].
    reference_c_rate_per_h : c_ref [1/h]; severity_slope_per_c : k of
        ``sigma = 1 + k (c - c_ref)`` [h].
    cell_capacity_ah : Q of one cell [Ah].
    voltage_v : cell voltage turning the internal power into current in the convex model [V].
    replacement_price_factor : price of worn cells over the pack's price [-] (0: not priced).
    vehicle_life_years : for the packs-per-life figures [years].
    """

    end_of_life_throughput_ah_per_ah: float
    reference_c_rate_per_h: float
    severity_slope_per_c: float
    cell_capacity_ah: float
    voltage_v: float
    replacement_price_factor: float = 1.0
    vehicle_life_years: float = 12.0


@dataclass(frozen=True)
class Buffer(Sized):
    """An electric buffer of ``s * n_cells`` identical cells (battery or supercapacitor).

    Cell model (eq. 12-16): OCV ``u = u0 + q / C``, series resistance R. The pack energy
    window, current limit and grid-charging limits follow eq. (19)-(22).

    Attributes
    ----------
    name : column prefix in results (``battery``, ``supercap``, ...).
    n_cells : cells of the nominal pack, n0 [-].
    cell_u0_v : OCV at q = 0 [V] (0 for a supercapacitor).
    cell_capacitance_f : C [F]; ``inf`` for constant OCV.
    cell_resistance_ohm : R [Ohm].
    cell_energy_min_j, cell_energy_max_j : allowed stored energy per cell, e_min < e_max [J]
        (eq. 20; from the SOC window with ``physics.buffers.cell_energy_from_charge``).
    cell_charge_max_c : charge at 100 % SOC [C] (SOC = q / q_max in the results).
    cell_energy_nominal_j : nominal cell energy for reporting pack kWh and pricing [J].
    cell_i_max_a : largest discharge current, > 0 [A]; cell_i_min_a : largest charge current,
        < 0 [A].
    current_limit : ``"symmetric"`` (eq. 19 with i_max = max(i_max, -i_min)), ``"asymmetric"``
        (eq. 22) or ``"none"``.
    grid_power_max_w, grid_power_min_w : limits on the grid power into this buffer,
        P_B,min <= P_Bc <= P_B,max (eq. 21) [W]; min < 0 allows delivery to the grid.
        Applied only where the charger is connected.
    initial_cell_energy_j : None (default) for E(end) = E(start) at a free level; else the
        initial energy per cell [J], with E(end) >= E(start).
    sizing : as for ``Machine``.
    thermal : the pack's temperature model and limit (``BufferThermal``), or None.
    wear : the cells' wear model (``BufferWear``), or None.
    cell_table : the cell tabulated over SOC (``CellTable``; the DP only), or None: affine.
    """

    name: str
    n_cells: float
    cell_u0_v: float
    cell_capacitance_f: float
    cell_resistance_ohm: float
    cell_energy_min_j: float
    cell_energy_max_j: float
    cell_charge_max_c: float
    cell_energy_nominal_j: float
    cell_i_max_a: float
    cell_i_min_a: float
    current_limit: Literal["symmetric", "asymmetric", "none"] = "symmetric"
    grid_power_max_w: float = np.inf
    grid_power_min_w: float = 0.0
    initial_cell_energy_j: float | None = None
    sizing: Sizing = field(default_factory=Sizing)
    thermal: BufferThermal | None = None
    wear: BufferWear | None = None
    cell_table: CellTable | None = None


@dataclass(frozen=True)
class Charger(Sized):
    """Grid connection (sigma_C): where it is available and how much it can deliver.

    Attributes
    ----------
    available : True on intervals where the vehicle is connected [-], length N.
    power_max_w : largest power delivered to the vehicle by the nominal charger [W].
    power_min_w : smallest, <= 0; negative allows delivery to the grid [W].
    efficiency : charger efficiency; plug power = delivered / efficiency (eq. 48) [-].
    sizing : the charger's scale (the ``one-long-charge`` study sizes it) and its cost charged to
        the vehicle (no mass: it stands at the depot or the wall).
    """

    available: np.ndarray
    power_max_w: float
    power_min_w: float = 0.0
    efficiency: float = 1.0
    sizing: Sizing = field(default_factory=Sizing)


@dataclass(frozen=True)
class Economy:
    """Prices and the depreciation model (eq. 34, 40, 48).

    The three prices every method minimises with are the objective's (``powertrain.objective``:
    the study's ``objective``): in EUR under ``objective: cost`` (the default), in kg of fuel
    or CO2 (or a weighted sum) otherwise; the records' costs use ``fuel_eur_per_l`` and
    ``electricity_eur_per_kwh``, the real prices, whatever the objective.

    Attributes
    ----------
    fuel_price_eur_per_l : what a litre of fuel costs in the objective [EUR/L under ``cost``];
        fuel_energy_j_per_l : lower heating value per litre [J/L].
    electricity_price_eur_per_kwh : what a kWh at the plug costs in the objective [EUR/kWh
        under ``cost``].
    interest_rate : yearly rate i [-]; yearly_distance_m : distance driven per year [m].
    component_cost_weight : weight on the component cost in the objective (1 = total cost of
        ownership; sweep it for a Pareto front; 0 under ``fuel`` and ``co2``) [-].
    real_fuel_eur_per_l, real_electricity_eur_per_kwh : the prices (CO2 price included) when
        the objective is not cost [EUR/L, EUR/kWh]; None: the objective's prices are these.

    Component cost per 100 km of a component with purchase cost c and life n years:
    ``c (1 + i (n + 1) / 2) / (n * yearly_distance_m) * 1e5``.
    """

    fuel_price_eur_per_l: float
    fuel_energy_j_per_l: float
    electricity_price_eur_per_kwh: float
    interest_rate: float = 0.05
    yearly_distance_m: float = 70_000e3
    component_cost_weight: float = 1.0
    real_fuel_eur_per_l: float | None = None
    real_electricity_eur_per_kwh: float | None = None

    @property
    def fuel_eur_per_l(self) -> float:
        """The fuel price the records' costs use (CO2 price included) [EUR/L]."""
        r = self.real_fuel_eur_per_l
        return self.fuel_price_eur_per_l if r is None else r

    @property
    def electricity_eur_per_kwh(self) -> float:
        """The plug price the records' costs use (CO2 price included) [EUR/kWh]."""
        r = self.real_electricity_eur_per_kwh
        return self.electricity_price_eur_per_kwh if r is None else r

    def objective_operational(
        self,
        operational_eur: float,
        fuel_l_per_100km: float,
        electricity_kwh_per_100km: float,
    ) -> float:
        """The operational part of the objective per 100 km of a result: its operational
        cost ``operational_eur`` [EUR/100 km] itself under ``objective: cost``, else its fuel
        [L/100 km] and plug energy [kWh/100 km] at the objective's prices."""
        if self.real_fuel_eur_per_l is None and self.real_electricity_eur_per_kwh is None:
            return operational_eur
        return (
            fuel_l_per_100km * self.fuel_price_eur_per_l
            + electricity_kwh_per_100km * self.electricity_price_eur_per_kwh
        )

    def fuel_price_per_g(self, fuel_density_kg_per_l: float) -> float:
        """What one gram of fuel costs in the objective [EUR/g under ``cost``]: how every
        method values a start or shift penalty in fuel-equivalent grams."""
        return self.fuel_price_eur_per_l / (fuel_density_kg_per_l * 1e3)

    def to_eur(self, amount: float, *, electricity: bool) -> float:
        """An ``amount`` in the objective's unit, bought as fuel (or with ``electricity``
        at the plug), in EUR at the real prices (0 when the objective does not price it)."""
        obj, real = (
            (self.electricity_price_eur_per_kwh, self.electricity_eur_per_kwh)
            if electricity
            else (self.fuel_price_eur_per_l, self.fuel_eur_per_l)
        )
        if obj == real:
            return amount
        return amount / obj * real if obj > 0 else 0.0

    def interest_factor(self, lifetime_years: float) -> float:
        """``1 + i (n + 1) / 2`` of eq. 31 for a life of n years [-]."""
        return 1.0 + self.interest_rate * (lifetime_years + 1.0) / 2.0

    def per_100km_factor(self, lifetime_years: float) -> float:
        """EUR per 100 km for each EUR of purchase cost [1/(100 km)]."""
        n = lifetime_years
        return self.interest_factor(n) / (n * self.yearly_distance_m) * 1e5


#: every component with a size scale
SizedComponent = Machine | EngineGenerator | Engine | Charger | Buffer


@dataclass(frozen=True)
class Co2Cap:
    """The most CO2 a design may emit (``emissions.co2_cap_g_per_km``) and what counts.

    Attributes
    ----------
    cap_g_per_km : the cap [g/km].
    fuel_g_per_l : CO2 counted per litre of fuel burned [g/L] (on ``emissions.basis``).
    plug_g_per_kwh : CO2 counted per kWh drawn at the plug [g/kWh] (0 tank-to-wheel).
    """

    cap_g_per_km: float
    fuel_g_per_l: float
    plug_g_per_kwh: float


@dataclass(frozen=True)
class Problem:
    """A series or parallel powertrain design problem, ready for ``solve_convex``.

    Attributes
    ----------
    name : label.
    topology : ``"series"`` (EGU + buffers on an electric bus feeding one traction motor) or
        ``"parallel"`` (combustion engine and motor both on the gearbox input, buffers on the
        motor's electric side; ``combustion`` set, ``engine`` None).
    demand : wheel demand per interval.
    motor : traction machine (mechanical power at the transmission input; in a parallel
        powertrain its speed arrays follow the gear sequence).
    final_drive_efficiency : constant efficiency between the machines and the wheels
        (gearbox x final drive for a parallel powertrain) [-].
    engine : the engine-generator unit of a series powertrain, or None.
    combustion : the engine of a parallel powertrain, or None.
    min_usable_energy_j : all-electric-range requirement as energy: the buffers' usable
        (window) energy summed must be at least this [J]; the adapter computes it as range x
        electric consumption per metre (the paper's AER studies fix the battery size instead).
    buffers : one or more buffers on the electric bus.
    charger : grid connection, or None.
    economy : prices and depreciation.
    auxiliary_power_w : electrical load on the bus (HVAC, steering, lights), a constant or one
        value per interval (0 while parked unless ``charging.auxiliary_while_parked``) [W].
    co2_cap : the most CO2 the design may emit, or None (no cap).
    regen_share : the share of a braking stage's final-drive input the motor may regenerate,
        the rest on the friction brake (a fixed brake blending; the series DP) [-].
    """

    name: str
    demand: Demand
    motor: Machine
    economy: Economy
    buffers: tuple[Buffer, ...] = ()
    engine: EngineGenerator | None = None
    charger: Charger | None = None
    final_drive_efficiency: float = 1.0
    combustion: Engine | None = None
    min_usable_energy_j: float = 0.0
    auxiliary_power_w: float | np.ndarray = 0.0
    topology: Literal["series", "parallel"] = "series"
    #: a CVT between engine and wheels (parallel only; None: the stepped gearbox)
    cvt: Cvt | None = None
    co2_cap: Co2Cap | None = None
    regen_share: float = 1.0

    def mass_kg_at(self, bound: Literal["lower", "upper"]) -> float:
        """Vehicle mass with every size at its lower or upper bound (eq. 27, 28) [kg]."""
        mass = self.demand.mass_fixed_kg
        for c in (self.motor, self.engine, self.combustion, *self.buffers):
            if c is not None:
                s = c.scale.lower if bound == "lower" else c.scale.upper
                mass += c.sizing.mass_kg(s)
        return mass

    def sized_components(self) -> list[tuple[str, SizedComponent]]:
        """(model name, component) of every sized component present: motor, engine,
        combustion, charger, then the buffers by their names (the names of a solution's
        ``sizes`` before the study's names are put on)."""
        comps: list[tuple[str, SizedComponent | None]] = [
            ("motor", self.motor),
            ("engine", self.engine),
            ("combustion", self.combustion),
            ("charger", self.charger),
        ]
        comps += [(b.name, b) for b in self.buffers]
        return [(n, c) for n, c in comps if c is not None]

    def size_record(self, scales: Mapping[str, float]) -> dict[str, dict[str, float]]:
        """The ``Solution.sizes`` of a design at ``scales`` (by model name), as every method's
        record writes them: scale [-], power [kW], cells [-], energy [kWh]."""
        out: dict[str, dict[str, float]] = {
            "motor": {
                "scale": scales["motor"],
                "power_kw": self.motor.rated_power_w / 1e3 * scales["motor"],
            }
        }
        if self.engine is not None:
            out["engine"] = {
                "scale": scales["engine"],
                "power_kw": self.engine.power_max_w / 1e3 * scales["engine"],
            }
        if self.combustion is not None:
            out["combustion"] = {
                "scale": scales["combustion"],
                "power_kw": self.combustion.rated_power_w / 1e3 * scales["combustion"],
            }
        if self.charger is not None:
            out["charger"] = {
                "scale": scales["charger"],
                "power_kw": self.charger.power_max_w / 1e3 * scales["charger"],
            }
        for b in self.buffers:
            cells = scales[b.name] * b.n_cells
            out[b.name] = {
                "scale": scales[b.name],
                "cells": cells,
                "energy_kwh": cells * b.cell_energy_nominal_j / 3.6e6,
                "usable_energy_kwh": cells * (b.cell_energy_max_j - b.cell_energy_min_j) / 3.6e6,
            }
        return out

    def component_costs_eur_per_100km(self, scales: Mapping[str, float]) -> dict[str, float]:
        """Purchase cost per 100 km of each component at ``scales`` (eq. 31, unweighted; the
        true cost model, exponents included) by model name [EUR/100 km]."""
        eco = self.economy
        return {
            n: eco.per_100km_factor(c.lifetime_years) * c.sizing.cost_eur(scales[n])
            for n, c in self.sized_components()
            if n in scales
        }

    def with_sizing_of(self, changes: Mapping[str, Mapping[str, Any]]) -> Problem:
        """This problem with ``changes[model name]`` (``Sizing`` fields) applied to those
        components."""

        def change(c: Any, name: str) -> Any:
            return c if c is None or name not in changes else c.with_sizing(**changes[name])

        return replace(
            self,
            motor=change(self.motor, "motor"),
            engine=change(self.engine, "engine"),
            combustion=change(self.combustion, "combustion"),
            charger=change(self.charger, "charger"),
            buffers=tuple(change(b, b.name) for b in self.buffers),
        )

    def vehicle_mass_kg(self, scales: Mapping[str, float]) -> float:
        """Vehicle mass at ``scales`` (by model name), as the convex's ``mass_expression``: the
        fixed mass and each on-board component's (the charger is not on board) [kg]."""
        mass = self.demand.mass_fixed_kg
        for n, c in self.sized_components():
            if n != "charger":
                mass += c.sizing.mass_kg(scales[n])
        return float(mass)

    def fixed_scales(self, what: str, names: Mapping[str, str] | None = None) -> dict[str, float]:
        """Every component's scale [-] by model name; ConfigError naming every free one in the
        study (``names``: model name -> study name) for a method that takes one fixed design
        (``what`` opens the message: "the DP optimises", "ECMS controls")."""
        names = names or {}
        comps = self.sized_components()
        free = [f"components.{names.get(n, n)}.scale" for n, c in comps if not c.scale.fixed]
        if free:
            raise ConfigError(
                f"{what} one fixed design, but these sizes are free: " + ", ".join(free),
                path=free[0],
                hint="fix each scale to one number (e.g. the convex method's sizes), or use "
                "method: convex to size them",
            )
        return {n: float(c.scale.lower) for n, c in comps}

    @property
    def affine_sizing(self) -> bool:
        """True when every component's mass and cost are affine in its scale (eq. 1-2)."""
        return all(c.sizing.affine for _, c in self.sized_components())

    def with_tangent_sizing(self, scales: Mapping[str, float]) -> Problem:
        """This problem with each component's sizing replaced by its tangent at
        ``scales[model name]`` (``Sizing.tangent_at``; components not named keep theirs)."""

        return self.with_sizing_of(
            {
                n: _fields(c.sizing.tangent_at(scales[n]))
                for n, c in self.sized_components()
                if n in scales
            }
        )

    def check(self) -> None:
        """Raise ``ConfigError`` naming the field when shapes or values are inconsistent."""
        n = self.demand.n
        d = self.demand
        for name in (
            "time_s",
            "speed_mps",
            "wheel_power_fixed_w",
            "wheel_power_per_kg_w",
            "baseline_power_w",
        ):
            if np.shape(getattr(d, name)) != (n,):
                raise ConfigError(
                    f"length {np.shape(getattr(d, name))} != ({n},)", path=f"demand.{name}"
                )
        if d.performance is not None and np.shape(d.performance) != (n,):
            raise ConfigError(
                f"length {np.shape(d.performance)} != ({n},)", path="demand.performance"
            )
        if np.ndim(self.auxiliary_power_w) and np.shape(self.auxiliary_power_w) != (n,):
            raise ConfigError(
                f"length {np.shape(self.auxiliary_power_w)} != ({n},)", path="auxiliary_power_w"
            )
        if d.parked is not None and np.shape(d.parked) != (n,):
            raise ConfigError(f"length {np.shape(d.parked)} != ({n},)", path="demand.parked")
        if np.any(d.dt_s <= 0):
            raise ConfigError("interval lengths must be positive", path="demand.dt_s")
        for name in (
            "speed_rad_s",
            "kinetic_rate_rad2_s3",
            "loss_a0_w",
            "loss_a1",
            "loss_a2_per_w",
            "power_max_w",
            "power_min_w",
        ):
            if np.shape(getattr(self.motor, name)) != (n,):
                raise ConfigError(
                    f"length {np.shape(getattr(self.motor, name))} != ({n},)", path=f"motor.{name}"
                )
        if np.any(self.motor.loss_a2_per_w < 0):
            raise ConfigError(
                "quadratic loss coefficient must be >= 0 (convexity)", path="motor.loss_a2_per_w"
            )
        if (self.motor.loss_a1_gen is None) != (self.motor.loss_a2_gen_per_w is None):
            raise ConfigError(
                "give both generating coefficients or neither", path="motor.loss_a1_gen"
            )
        if self.motor.loss_a1_gen is not None:
            for name in ("loss_a1_gen", "loss_a2_gen_per_w"):
                if np.shape(getattr(self.motor, name)) != (n,):
                    raise ConfigError(
                        f"length {np.shape(getattr(self.motor, name))} != ({n},)",
                        path=f"motor.{name}",
                    )
            if np.any(np.asarray(self.motor.loss_a2_gen_per_w) < 0):
                raise ConfigError(
                    "quadratic loss coefficient must be >= 0 (convexity)",
                    path="motor.loss_a2_gen_per_w",
                )
        if self.engine is not None:
            if self.engine.loss_a2_per_w < 0:
                raise ConfigError("must be >= 0 (convexity)", path="engine.loss_a2_per_w")
            if self.engine.on is not None and np.shape(self.engine.on) != (n,):
                raise ConfigError(f"length {np.shape(self.engine.on)} != ({n},)", path="engine.on")
        if self.topology == "parallel" and (self.combustion is None or self.engine is not None):
            raise ConfigError(
                "a parallel powertrain has a combustion engine and no EGU", path="combustion"
            )
        if self.topology == "series" and self.combustion is not None:
            raise ConfigError(
                "a series powertrain has no combustion engine on the wheels",
                path="combustion",
                hint="use topology='parallel'",
            )
        if self.combustion is not None:
            c = self.combustion
            for name in ("speed_rad_s", "fuel_c0_w", "fuel_c1", "fuel_c2_per_w", "power_max_w"):
                if np.shape(getattr(c, name)) != (n,):
                    raise ConfigError(
                        f"length {np.shape(getattr(c, name))} != ({n},)", path=f"combustion.{name}"
                    )
            if np.any(c.fuel_c2_per_w < 0):
                raise ConfigError("must be >= 0 (convexity)", path="combustion.fuel_c2_per_w")
            if c.on is not None and np.shape(c.on) != (n,):
                raise ConfigError(f"length {np.shape(c.on)} != ({n},)", path="combustion.on")
        if self.charger is not None and np.shape(self.charger.available) != (n,):
            raise ConfigError(
                f"length {np.shape(self.charger.available)} != ({n},)", path="charger.available"
            )
        names = [b.name for b in self.buffers]
        if len(set(names)) != len(names):
            raise ConfigError(f"buffer names must be unique, got {names}", path="buffers")
        comps: list[tuple[str, SizedComponent | None]] = [
            ("motor", self.motor),
            ("engine", self.engine),
            ("charger", self.charger),
            ("combustion", self.combustion),
        ]
        comps += [(f"buffers[{b.name}]", b) for b in self.buffers]
        for path, comp in comps:
            if comp is None:
                continue
            if not (0 < comp.scale.lower <= comp.scale.upper):
                raise ConfigError(
                    f"need 0 < lower <= upper, got {comp.scale}", path=f"{path}.scale"
                )
        if self.cvt is not None and self.combustion is None:
            raise ConfigError("a CVT needs the parallel combustion engine", path="cvt")
        if not 0 < self.final_drive_efficiency <= 1:
            raise ConfigError("must be in (0, 1]", path="final_drive_efficiency")
