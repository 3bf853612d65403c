"""Study + mission cycle -> the method-neutral powertrain model (``powertrain.problem.Problem``).

Units are converted here, once, and the component physics is fitted here, once: road load split
into mass-free and per-kg parts, machine and engine losses as quadratics per speed, cells as the
affine model, gears from the schedule. Both methods consume the result: the convex method
(``hevstudy.convex.from_study``) relaxes it into a convex program; the DP
(``hevstudy.dp.from_study``) tabulates it with the engine state and gears free. This module
imports neither solver.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import Any, Literal, NamedTuple

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.physics.buffers import cell_energy_from_charge, open_circuit_voltage
from hevstudy.physics.losses import (
    QuadraticLossMap,
    fit_quadratic_loss,
    no_load_loss_where_turning,
    willans_coefficients,
)
from hevstudy.powertrain import problem as P
from hevstudy.powertrain.co2 import co2_cap
from hevstudy.powertrain.demand import road_coefficients
from hevstudy.powertrain.mission import (
    auxiliary_power_profile,
    merged_intervals,
    parked_intervals,
)
from hevstudy.powertrain.objective import cost_prices, objective_prices
from hevstudy.powertrain.select import ON_BOARD, RPM, one_of_type
from hevstudy.schemas.base import scale_bounds
from hevstudy.schemas.components import Charger
from hevstudy.schemas.losses import EfficiencyMap, QuadraticLoss, WillansLoss
from hevstudy.schemas.study import Study


def loss_map(loss: Any, where: str, *, engine: bool = False) -> QuadraticLossMap:
    """The convex loss map (per speed, SI units) of a schema loss model.

    ``engine``: the model of an engine or an EGU, whose output power is never negative: an
    efficiency map is fitted on its positive torques only (never mirrored), and a quadratic
    model's generating fields are refused (they could only be ignored).
    """
    if isinstance(loss, QuadraticLoss):
        if loss.two_branch and engine:
            raise ConfigError(
                "an engine's output power is never negative: it has no generating branch",
                path=where,
                hint="drop c1_generating / c2_generating_per_kw / c1_abs (add c1_abs to c1)",
            )
        if not loss.two_branch:
            return QuadraticLossMap(
                np.asarray(loss.speed_rpm) * RPM,
                np.asarray(loss.c0_kw) * 1e3,
                np.asarray(loss.c1, dtype=float),
                np.asarray(loss.c2_per_kw) / 1e3,
            )
        c1_mot, c1_gen = loss.branch_slopes()
        c2_gen = loss.c2_per_kw if loss.c2_generating_per_kw is None else loss.c2_generating_per_kw
        return QuadraticLossMap(
            np.asarray(loss.speed_rpm) * RPM,
            np.asarray(loss.c0_kw) * 1e3,
            np.asarray(c1_mot, dtype=float),
            np.asarray(loss.c2_per_kw) / 1e3,
            a1_gen=np.asarray(c1_gen, dtype=float),
            a2_gen_per_w=np.asarray(c2_gen, dtype=float) / 1e3,
        )
    if isinstance(loss, WillansLoss):
        w = np.asarray(loss.speed_rpm) * RPM
        coeffs = [
            willans_coefficients(e, t * wi)
            for e, t, wi in zip(loss.efficiency, loss.drag_torque_nm, w)
        ]
        a0, a1, a2 = (np.array(c) for c in zip(*coeffs))
        return QuadraticLossMap(w, a0, a1, a2)
    if isinstance(loss, EfficiencyMap):
        try:
            return _fitted_map(
                tuple(loss.speed_rpm),
                tuple(loss.torque_nm),
                tuple(tuple(row) for row in loss.efficiency),
                engine,
            )
        except ValueError as exc:
            raise ConfigError(str(exc), path=where) from exc
    raise ConfigError(f"unsupported loss model {type(loss).__name__}", path=where)


@functools.lru_cache(maxsize=32)
def _fitted_map(
    speed_rpm: tuple[float, ...],
    torque_nm: tuple[float, ...],
    efficiency: tuple[tuple[float, ...], ...],
    engine: bool,
) -> QuadraticLossMap:
    """``fit_quadratic_loss`` of an efficiency map, once per map: a parallel study builds its
    machines once per gear, and each fit is a QP per speed (about 0.1 s each). The arrays are
    read-only, the map being shared."""
    fit = fit_quadratic_loss(
        np.asarray(speed_rpm) * RPM,
        np.asarray(torque_nm, dtype=float),
        np.asarray(efficiency, dtype=float),
        branches="motoring" if engine else "both",
    )
    for value in vars(fit).values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return fit


def _lifetime(comp: Any, study: Study) -> float:
    return float(comp.lifetime_years or study.prices.lifetime_years)


def _scale(comp: Any) -> P.Scale:
    lo, hi = scale_bounds(comp.scale)
    return P.Scale(lo, hi)


def _sizing(
    comp: Any, study: Study, *, cost_eur_per_scale: float, mass_kg_per_scale: float = 0.0
) -> P.Sizing:
    """A study component's sizing record: its scale bounds, its fixed mass and cost (the
    component's ``mass_fixed_kg``, ``cost_fixed_eur``; a charger has no mass on the vehicle),
    the per-scale mass and cost of the nominal component [kg], [EUR], and its life (the
    component's, else the study's) [years]."""
    return P.Sizing(
        scale=_scale(comp),
        mass_kg_fixed=float(getattr(comp, "mass_fixed_kg", 0.0)),
        mass_kg_per_scale=float(mass_kg_per_scale),
        cost_eur_fixed=float(comp.cost_fixed_eur),
        cost_eur_per_scale=float(cost_eur_per_scale),
        lifetime_years=_lifetime(comp, study),
        mass_exponent=float(getattr(comp, "mass_scale_exponent", 1.0)),
        cost_exponent=float(getattr(comp, "cost_scale_exponent", 1.0)),
    )


def _rated_sizing(comp: Any, study: Study) -> P.Sizing:
    """``_sizing`` of a machine priced and weighed per kW of its rated power (motor, engine,
    engine-generator): the nominal component's mass [kg] and cost [EUR] per unit of scale are
    its per-kW figures x its rated power [kW]."""
    return _sizing(
        comp,
        study,
        mass_kg_per_scale=comp.mass_kg_per_kw * comp.max_power_kw,
        cost_eur_per_scale=comp.cost_eur_per_kw * comp.max_power_kw,
    )


def _clutch_slip(w: np.ndarray, idle_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Engine shaft speed [rad/s] and slip factor [-] for a clutch input speed ``w`` [rad/s].

    Below idle the clutch slips: the shaft turns at idle speed with the torque that reaches the
    gearbox, so shaft power = transmitted power x k with k = w_idle / w >= 1 (1 at or above
    idle, and at standstill); fuel stays a convex quadratic in the transmitted power.
    """
    we = np.maximum(w, idle_rad_s)
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.where(w > 0, we / np.where(w > 0, w, 1.0), 1.0)
    return we, k


def _slipping_engine(
    eng: Any,
    study: Study,
    em: Any,
    speed_rad_s: np.ndarray,
    k: np.ndarray,
    cap_w: np.ndarray,
    kinetic_rate_rad2_s3: np.ndarray | float = 0.0,
) -> P.Engine:
    """The combustion engine at shaft speed ``speed_rad_s`` [rad/s] in the transmitted power:
    the loss map's coefficients there, c1 x k and c2 x k^2 for the clutch slip factor ``k``
    [-] (``_clutch_slip``), the transmitted-power limit ``cap_w`` [W] at scale 1."""
    c0, c1, c2 = em.coefficients(speed_rad_s)
    return P.Engine(
        speed_rad_s=speed_rad_s,
        fuel_c0_w=c0,
        fuel_c1=(1.0 + c1) * k,
        fuel_c2_per_w=c2 * k**2,
        power_max_w=cap_w,
        rated_power_w=eng.max_power_kw * 1e3,
        sizing=_rated_sizing(eng, study),
        inertia_kgm2_per_scale=float(eng.inertia_kgm2),
        kinetic_rate_rad2_s3=kinetic_rate_rad2_s3,
    )


def _power_limits(
    comp: Any, speed_rad_s: np.ndarray, lower_default_neg: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Speed-dependent mechanical power limits of a machine at scale 1 [W]."""
    p_max = comp.max_power_kw * 1e3
    w = np.abs(speed_rad_s)
    if comp.limits is None:
        hi = np.full(w.shape, p_max)
        lo = -hi if lower_default_neg else np.zeros_like(hi)
    else:
        grid = np.asarray(comp.limits.speed_rpm) * RPM
        t_max = np.interp(w, grid, comp.limits.max_torque_nm)
        hi = np.minimum(t_max * w, p_max)
        if comp.limits.min_torque_nm is not None:
            t_min = np.interp(w, grid, comp.limits.min_torque_nm)
            lo = np.maximum(t_min * w, -p_max)
        else:
            lo = -hi if lower_default_neg else np.zeros_like(hi)
    if comp.max_speed_rpm is not None:
        over = w > comp.max_speed_rpm * RPM * (1 + 1e-9)
        hi = np.where(over, 0.0, hi)
        lo = np.where(over, 0.0, lo)
    return hi, lo


def generating_limit_w(
    p_min_w: np.ndarray,
    a1: np.ndarray,
    a2_per_w: np.ndarray,
    a1_gen: np.ndarray | None = None,
    a2_gen_per_w: np.ndarray | None = None,
) -> np.ndarray:
    """Generating limit clipped where harder braking would only add loss [W].

    Electrical power P + a0 + a1 P + a2 P^2 has its vertex at P = -(1 + a1) / (2 a2): beyond it,
    more braking torque returns less power, the loss is not increasing there and the relaxed
    loss would not be tight (the convex paper's relaxation argument needs it increasing). The
    limit stops at 90 % of the vertex; the friction brake takes the rest. With a generating
    branch the electrical power is the larger of two such pieces, increasing beyond the vertex
    nearer to zero: that one counts.
    """
    with np.errstate(divide="ignore"):
        vertex = np.where(a2_per_w > 0, (1.0 + a1) / (2.0 * a2_per_w), np.inf)
        if a1_gen is not None and a2_gen_per_w is not None:
            vertex = np.minimum(
                vertex, np.where(a2_gen_per_w > 0, (1.0 + a1_gen) / (2.0 * a2_gen_per_w), np.inf)
            )
    return np.maximum(p_min_w, -0.9 * vertex)


def charger_component(study: Study) -> Charger:
    """The charger ``charging.charger`` names (the schema checks it names a charger)."""
    cc = study.components[str(study.charging.charger)]
    if not isinstance(cc, Charger):
        raise ConfigError(f"{study.charging.charger!r} is not a charger", path="charging.charger")
    return cc


def buffer_problem(name: str, b: Any, study: Study) -> P.Buffer:
    """A battery or supercapacitor component as a convex-problem buffer."""
    cell = b.cell
    table = None
    if cell.kind == "tabulated" and study.method == "dp":
        table, u0_v, cap, r_ohm = _tabulated_cell(cell)
    elif cell.kind != "affine":
        raise ConfigError(
            f"the {study.method} method needs the affine cell model (kind: affine), got "
            f"{cell.kind!r}"
            + (" (a tabulated cell is the DP's alone)" if cell.kind == "tabulated" else ""),
            path=f"components.{name}.cell.kind",
        )
    else:
        u0_v, r_ohm = float(cell.u0_v), float(cell.resistance_ohm)
        cap = float("inf") if cell.capacitance_f is None else float(cell.capacitance_f)
    q_max = cell.capacity_ah * 3600.0
    e = lambda soc: float(cell_energy_from_charge(np.asarray(soc * q_max), u0_v, cap))  # noqa: E731
    n = b.n_cells
    e_nom = e(1.0)
    if b.cost_eur_per_kwh is not None:
        cost = b.cost_eur_per_kwh * n * e_nom / 3.6e6
    else:
        cost = (b.cost_eur_per_cell or 0.0) * n
    i_max = b.max_discharge_current_a
    i_min = b.max_charge_current_a
    limit: Literal["symmetric", "asymmetric", "none"] = (
        "none"
        if i_max is None and i_min is None
        else ("symmetric" if i_max == i_min else "asymmetric")
    )
    ch = study.charging
    grid_max = 0.0
    grid_min = 0.0
    if ch.mode != "none":
        charger = charger_component(study)
        grid_max = charger.power_kw * 1e3 * scale_bounds(charger.scale)[1]
        grid_min = -grid_max if charger.allow_grid_delivery else 0.0
    return P.Buffer(
        name=name,
        n_cells=float(n),
        cell_u0_v=u0_v,
        cell_capacitance_f=cap,
        cell_resistance_ohm=r_ohm,
        cell_energy_min_j=e(b.soc_min),
        cell_energy_max_j=e(b.soc_max),
        cell_charge_max_c=q_max,
        cell_energy_nominal_j=e_nom,
        cell_i_max_a=float(i_max if i_max is not None else np.inf),
        cell_i_min_a=-float(i_min if i_min is not None else np.inf),
        current_limit=limit,
        grid_power_max_w=grid_max,
        grid_power_min_w=grid_min,
        initial_cell_energy_j=None if b.soc_initial is None else e(b.soc_initial),
        sizing=_sizing(
            b,
            study,
            mass_kg_per_scale=b.mass_kg_per_cell * b.packaging_mass_factor * n,
            cost_eur_per_scale=cost,
        ),
        thermal=buffer_thermal(b.thermal),
        wear=buffer_wear(b, study, cap),
        cell_table=table,
    )


def _tabulated_cell(cell: Any) -> tuple[P.CellTable, float, float, float]:
    """A tabulated cell as the model's ``CellTable`` and its affine stand-in (u0 [V], C [F],
    R [Ohm]): the least-squares line of the OCV over SOC (C infinite where it does not rise)
    and the mean discharge resistance. The DP's battery is the table; the stand-in gives the
    records' stored energies and the SOC window's energies (which map back to the same SOCs)."""
    soc = np.asarray(cell.soc, float)
    ocv = np.asarray(cell.ocv_v, float)
    slope, u0 = np.polyfit(soc, ocv, 1)
    q_max = cell.capacity_ah * 3600.0
    cap = q_max / slope if slope > 0 else float("inf")
    table = P.CellTable(
        soc=soc,
        ocv_v=ocv,
        r_discharge_ohm=np.asarray(cell.r_discharge_ohm, float),
        r_charge_ohm=np.asarray(cell.r_charge_ohm, float),
        coulombic_efficiency_charge=float(cell.coulombic_efficiency_charge),
    )
    return table, float(u0), float(cap), float(np.mean(cell.r_discharge_ohm))


def buffer_wear(b: Any, study: Study, capacitance_f: float) -> P.BufferWear | None:
    """A battery's ``wear`` block as the model's ``BufferWear`` (None when absent); the
    voltage defaults to the OCV at the middle of the SOC window."""
    w = getattr(b, "wear", None)
    if w is None:
        return None
    cell = b.cell
    u = w.reference_voltage_v
    if u is None:
        q_mid = 0.5 * (b.soc_min + b.soc_max) * cell.capacity_ah * 3600.0
        u = float(open_circuit_voltage(np.asarray(q_mid), cell.u0_v, capacitance_f))
    return P.BufferWear(
        end_of_life_throughput_ah_per_ah=float(w.end_of_life_throughput_ah_per_ah),
        reference_c_rate_per_h=float(w.reference_c_rate_per_h),
        severity_slope_per_c=float(w.severity_slope_per_c),
        cell_capacity_ah=float(cell.capacity_ah),
        voltage_v=float(u),
        replacement_price_factor=float(w.replacement_price_factor),
        vehicle_life_years=float(
            w.vehicle_life_years
            if w.vehicle_life_years is not None
            else study.prices.lifetime_years
        ),
    )


def buffer_thermal(th: Any) -> P.BufferThermal | None:
    """A buffer's ``thermal`` block as the model's ``BufferThermal`` (None when absent)."""
    if th is None:
        return None
    return P.BufferThermal(
        heat_capacity_j_per_k=float(th.heat_capacity_j_per_k),
        thermal_resistance_k_per_w=float(th.thermal_resistance_k_per_w),
        ambient_c=float(th.ambient_c),
        initial_c=float(th.initial_c),
        max_temperature_c=float(th.max_temperature_c),
        resistance_coefficient_per_k=float(th.resistance_temperature_coefficient_per_k),
        resistance_reference_c=float(th.resistance_reference_c),
    )


def _sized_mass_per_scale(study: Study) -> float:
    """Mass of every sized component at scale 1 beyond its fixed part [kg]."""
    total = 0.0
    for c in study.components.values():
        if c.type in ("engine", "electric_machine", "egu"):
            total += c.mass_kg_per_kw * c.max_power_kw
        elif c.type in ("battery", "supercapacitor"):
            total += c.mass_kg_per_cell * c.packaging_mass_factor * c.n_cells
    return total


def _demand(study: Study, cycle: Cycle) -> P.Demand:
    """Wheel demand split into mass-free and per-kg parts; baseline = every scale at 1.

    ``Demand.mass_fixed_kg`` is the body alone: each component brings its own fixed and
    per-scale mass into the convex model's mass expression, so neither is added here twice.
    """
    veh = study.vehicle
    if veh.regen_share < 1 and (study.method != "dp" or study.topology != "series"):
        raise ConfigError(
            "a regeneration share below 1 (a fixed brake blending) is the series DP's alone: "
            f"the {study.method} method on the {study.topology} topology would ignore it",
            path="vehicle.regen_share",
            hint="use method: dp on a series powertrain, or drop regen_share",
        )
    on_board_fixed = sum(
        float(getattr(c, "mass_fixed_kg", 0.0))
        for c in study.components.values()
        if c.type in ON_BOARD
    )
    return P.demand_from_intervals(
        cycle.intervals(),
        time_s=cycle.time_s,
        mass_fixed_kg=veh.mass_kg,
        baseline_mass_kg=veh.mass_kg + on_board_fixed + _sized_mass_per_scale(study),
        rolling_coefficient=veh.rolling_resistance_coefficient,
        rotating_mass_kg=veh.rotating_mass_kg(),
        gravity_mps2=veh.gravity_mps2,
        performance=P.performance_mask(cycle),
        merged=merged_intervals(cycle),
        parked=parked_intervals(cycle),
        **road_coefficients(veh),
    )


def _machine(
    name: str,
    motor: Any,
    study: Study,
    w: np.ndarray,
    w0: np.ndarray,
    w1: np.ndarray,
    dt: np.ndarray,
) -> P.Machine:
    """An electric machine at speeds ``w`` (interval mean), ``w0``/``w1`` (interval ends) [rad/s]."""
    lm = loss_map(motor.loss, f"components.{name}.loss")
    a0, a1, a2 = lm.coefficients(w)
    a0 = no_load_loss_where_turning(a0, w0, w1)
    a1g, a2g = lm.generating_coefficients(w) or (None, None)
    hi, lo = _power_limits(motor, w, lower_default_neg=True)
    return P.Machine(
        speed_rad_s=w,
        kinetic_rate_rad2_s3=(w1**2 - w0**2) / (2.0 * dt),
        loss_a0_w=a0,
        loss_a1=a1,
        loss_a2_per_w=a2,
        power_max_w=hi,
        power_min_w=generating_limit_w(lo, a1, a2, a1g, a2g),
        rated_power_w=motor.max_power_kw * 1e3,
        inertia_kgm2_per_scale=motor.inertia_kgm2,
        sizing=_rated_sizing(motor, study),
        loss_a1_gen=a1g,
        loss_a2_gen_per_w=a2g,
    )


def _charger(study: Study, cycle: Cycle) -> P.Charger | None:
    ch = study.charging
    if ch.mode == "none":
        return None
    cc = charger_component(study)
    return P.Charger(
        available=cycle.intervals().charging.copy(),
        power_max_w=cc.power_kw * 1e3,
        power_min_w=-cc.power_kw * 1e3 if cc.allow_grid_delivery else 0.0,
        efficiency=cc.efficiency,
        sizing=_sizing(cc, study, cost_eur_per_scale=cc.cost_eur_per_kw * cc.power_kw),
    )


def _economy(study: Study) -> P.Economy:
    pr = study.prices
    # every method minimises with the objective's prices (a CO2 price is paid with the energy
    # bought, a carbon tax, so ``cost`` includes it); the records' costs with the real ones
    obj, cost = objective_prices(study), cost_prices(study)
    real = study.objective != "cost"
    return P.Economy(
        fuel_price_eur_per_l=obj.fuel_per_l,
        fuel_energy_j_per_l=pr.fuel_lhv_mj_per_kg * 1e6 * pr.fuel_density_kg_per_l,
        electricity_price_eur_per_kwh=obj.electricity_per_kwh,
        interest_rate=pr.interest_rate,
        yearly_distance_m=pr.yearly_distance_km * 1e3,
        component_cost_weight=obj.component_weight,
        real_fuel_eur_per_l=cost.fuel_per_l if real else None,
        real_electricity_eur_per_kwh=cost.electricity_per_kwh if real else None,
    )


def _buffers(study: Study) -> tuple[P.Buffer, ...]:
    return tuple(
        buffer_problem(n, c, study)
        for n, c in study.components.items()
        if c.type in ("battery", "supercapacitor")
    )


def series_problem(study: Study, cycle: Cycle) -> tuple[P.Problem, dict[str, str]]:
    """The convex series Problem and the map from solver names to the study's component names."""
    iv = cycle.intervals()
    veh = study.vehicle
    m_name, motor = one_of_type(study, "electric_machine")
    g_name, egu = one_of_type(study, "egu", required=False)
    _, fd = one_of_type(study, "final_drive", required=False)
    k = (fd.ratio if fd is not None else 1.0) / veh.wheel_radius_m
    machine = _machine(
        m_name, motor, study, iv.speed_mps * k, iv.v_start_mps * k, iv.v_end_mps * k, iv.dt_s
    )
    engine = None
    if egu is not None:
        gm = loss_map(egu.loss, f"components.{g_name}.loss", engine=True)
        if gm.a0_w.size != 1:
            raise ConfigError(
                "an engine-generator unit runs on its optimal line: give a speed-independent loss "
                "(one speed point)",
                path=f"components.{g_name}.loss.speed_rpm",
            )
        engine = P.EngineGenerator(
            loss_a0_w=float(gm.a0_w[0]),
            loss_a1=float(gm.a1[0]),
            loss_a2_per_w=float(gm.a2_per_w[0]),
            power_max_w=egu.max_power_kw * 1e3,
            power_min_w=egu.min_power_kw * 1e3,
            sizing=_rated_sizing(egu, study),
            on=np.ones(iv.n, bool) if egu.always_on else None,
        )
    demand = _demand(study, cycle)
    aux = auxiliary_power_profile(study, cycle)
    eta = fd.efficiency if fd is not None else 1.0
    prob = P.Problem(
        name=study.name,
        demand=demand,
        motor=machine,
        economy=_economy(study),
        co2_cap=co2_cap(study),
        buffers=_buffers(study),
        engine=engine,
        charger=_charger(study, cycle),
        final_drive_efficiency=eta,
        # the motor alone follows a series or electric car's cycle: its range is the baseline
        # car's consumption, as for the parallel car
        min_usable_energy_j=aer_energy_j(study, demand, machine, eta, aux_w=aux),
        auxiliary_power_w=aux,
        regen_share=float(veh.regen_share),
    )
    return prob, {"motor": m_name, "engine": g_name or "egu", "charger": study.charging.charger}


def hold_gear_through_neutral(gear: np.ndarray) -> np.ndarray:
    """A prescribed gear sequence with neutral (0, parked or at a stop) replaced by the gear
    held before it (the first engaged gear for a leading neutral) [-]."""
    gear = np.asarray(gear, int).copy()
    engaged = np.flatnonzero(gear >= 1)
    idx = np.maximum.accumulate(np.where(gear >= 1, np.arange(gear.size), -1))
    out = np.where(idx >= 0, gear[np.maximum(idx, 0)], gear[engaged[0]])
    return out.astype(int)


def gear_schedule(
    study: Study, cycle: Cycle, gearbox: Any, gb_name: str, overall: np.ndarray
) -> np.ndarray:
    """Gear per interval: the cycle's gear column if it has one, else the hysteresis rule.

    The rule shifts up from gear g when the input speed would exceed ``upshift_speed_rpm`` and down
    from g + 1 when it would fall below ``downshift_speed_rpm``, converted to vehicle speeds with
    the overall ratios (gear x final drive over the wheel radius); later under hard acceleration.
    """
    from hevstudy.powertrain.schedule import hysteresis_gears

    iv = cycle.intervals()
    n_gears = overall.size
    if iv.gear is not None and np.any(iv.gear >= 1):
        gear = np.asarray(iv.gear, int)
        if gear.max() > n_gears or gear.min() < 0:
            raise ConfigError(f"cycle gears must lie in 0..{n_gears} (0 = neutral)", path="cycle")
        return hold_gear_through_neutral(gear)
    if n_gears == 1:
        return np.ones(iv.n, int)
    if gearbox.upshift_speed_rpm is None or gearbox.downshift_speed_rpm is None:
        raise ConfigError(
            "the convex method needs a gear sequence: give upshift_speed_rpm and downshift_speed_rpm "
            "(or a cycle with a gear column)",
            path=f"components.{gb_name}",
        )
    up = gearbox.upshift_speed_rpm * RPM / overall[:-1]
    down = gearbox.downshift_speed_rpm * RPM / overall[1:]
    if np.any(down >= up):
        raise ConfigError(
            "downshift speeds must lie below the upshift speeds in every gear pair "
            "(downshift_speed_rpm x ratio[g] < upshift_speed_rpm x ratio[g+1])",
            path=f"components.{gb_name}.downshift_speed_rpm",
        )
    return hysteresis_gears(
        iv.speed_mps, iv.accel_mps2, upshift_speed_mps=up, downshift_speed_mps=down
    )


def one_component(study: Study, kind: str) -> tuple[str, Any]:
    """(name, component) of the study's one required component of type ``kind``."""
    name, comp = one_of_type(study, kind)
    assert name is not None  # one_of_type raises ConfigError when it is missing
    return name, comp


def parallel_overall_ratios(study: Study) -> np.ndarray:
    """Gearbox-input speed per vehicle speed in each gear: gear ratio x final drive over the
    wheel radius [rad/m], one value per gear (gear g is entry g - 1)."""
    veh = study.vehicle
    _, fd = one_of_type(study, "final_drive", required=False)
    return gear_ratios(study) * (fd.ratio if fd is not None else 1.0) / veh.wheel_radius_m


def gear_ratios(study: Study) -> np.ndarray:
    """The gearbox's ratios [-]; one gear of ratio 1 for a conventional car with a final drive
    and no gearbox (the final drive alone between engine and wheels)."""
    if study.topology == "conventional" and not study.of_type("gearbox"):
        return np.ones(1)
    _, gb = one_component(study, "gearbox")
    return np.asarray(gb.ratios, float)


class ParallelComponents(NamedTuple):
    """The motor and engine models of a parallel powertrain at one gear sequence.

    ``motor`` and ``engine`` are what ``parallel_problem`` puts in the ``Problem`` (the fitted
    quadratics at that sequence's speeds). ``motor_over_speed`` / ``engine_over_speed`` are
    True on intervals where the gearbox input turns faster than the motor's / the engine's
    ``max_speed_rpm`` in that gear [-], shape (N,). The models keep zero power limits there
    (``_power_limits``; what the convex method sees), but the gear cannot be engaged at all
    where the motor would over-speed (it is fixed to the gearbox input), nor with the engine
    on where the engine would: a method that chooses gears marks those intervals infeasible
    for that gear (the DP: ``dp.formulations.parallel``).
    """

    motor: P.Machine
    engine: P.Engine
    motor_over_speed: np.ndarray
    engine_over_speed: np.ndarray


def _over_speed(comp: Any, w: np.ndarray) -> np.ndarray:
    """Where speed ``w`` [rad/s] exceeds the component's ``max_speed_rpm`` (as ``_power_limits``)."""
    if comp.max_speed_rpm is None:
        return np.zeros(np.shape(w), bool)
    return np.abs(w) > comp.max_speed_rpm * RPM * (1 + 1e-9)


def parallel_components(study: Study, cycle: Cycle, gear: np.ndarray) -> ParallelComponents:
    """Motor and engine models of a parallel powertrain with gear ``gear[k]`` (1-based) engaged
    on interval k.

    Engine and motor turn at the gearbox input speed. Below its idle speed the engine slips its
    clutch at idle: speed floored at idle, power limited by the torque there. The engine's fuel
    power is the loss model plus the shaft power (eq. 49). ``parallel_problem`` calls this with
    the schedule's gears; the DP once per gear with that gear on every interval.
    """
    iv = cycle.intervals()
    m_name, motor = one_component(study, "electric_machine")
    w = gearbox_input_speed(study, cycle, gear)
    k = parallel_overall_ratios(study)[np.asarray(gear, int) - 1]
    w0, w1 = iv.v_start_mps * k, iv.v_end_mps * k
    machine = _machine(m_name, motor, study, w, w0, w1, iv.dt_s)
    combustion, engine_over = engine_in_gear(study, cycle, gear)
    return ParallelComponents(machine, combustion, _over_speed(motor, w), engine_over)


def gearbox_input_speed(study: Study, cycle: Cycle, gear: np.ndarray) -> np.ndarray:
    """Gearbox input speed [rad/s] per interval with gear ``gear[k]`` (1-based) engaged on
    interval k (the interval's mean speed x that gear's overall ratio)."""
    iv = cycle.intervals()
    overall = parallel_overall_ratios(study)
    gear = np.asarray(gear, int)
    if gear.shape != (iv.n,) or gear.min() < 1 or gear.max() > overall.size:
        gb_name = next(iter(study.of_type("gearbox")), None)
        raise ConfigError(
            f"a gear per interval in 1..{overall.size} is needed, got shape {gear.shape}",
            path=f"components.{gb_name}.ratios" if gb_name else "components",
        )
    return iv.speed_mps * overall[gear - 1]


def engine_in_gear(study: Study, cycle: Cycle, gear: np.ndarray) -> tuple[P.Engine, np.ndarray]:
    """The combustion engine on the gearbox input with gear ``gear[k]`` engaged on interval k,
    and where it would turn above its ``max_speed_rpm`` there [-], shape (N,).

    Below its idle speed the engine slips its clutch at idle: speed floored at idle, power
    limited by the torque there (``_clutch_slip``). Shared by the parallel car
    (``parallel_components``) and the conventional car (``conventional_problem``)."""
    e_name, eng = one_component(study, "engine")
    w = gearbox_input_speed(study, cycle, gear)
    idle = eng.idle_speed_rpm * RPM
    we, k = _clutch_slip(w, idle)
    em = loss_map(eng.loss, f"components.{e_name}.loss", engine=True)
    hi, _ = _power_limits(eng, we, lower_default_neg=False)
    hi = np.where(w > 0, hi / k, 0.0)
    # the crank's kinetic rate at the shaft speeds of the interval's ends (slipping: at idle
    # below it; below_idle: off, the crank turns with the gearbox input)
    iv = cycle.intervals()
    ratio = parallel_overall_ratios(study)[np.asarray(gear, int) - 1]
    floor = idle if eng.below_idle == "slip" else 0.0
    w0, w1 = (np.maximum(v * ratio, floor) for v in (iv.v_start_mps, iv.v_end_mps))
    kin = (w1**2 - w0**2) / (2.0 * iv.dt_s)
    out = _over_speed(eng, w)
    if eng.below_idle == "off":  # the engine cannot fire below idle (DPM's): no slipping
        out = out | (w < idle * (1 - 1e-9))
    return _slipping_engine(eng, study, em, we, k, hi, kin), out


def parallel_gears(study: Study, cycle: Cycle) -> np.ndarray:
    """The gear sequence the convex method uses: ``gear_schedule`` (cycle column or hysteresis
    rule) [-], 1-based, one per interval."""
    if study.topology == "conventional" and not study.of_type("gearbox"):
        return np.ones(cycle.intervals().n, int)  # the final drive alone: one gear
    gb_name, gb = one_component(study, "gearbox")
    return gear_schedule(study, cycle, gb, gb_name, parallel_overall_ratios(study))


def parallel_problem(
    study: Study, cycle: Cycle, gears: np.ndarray | None = None
) -> tuple[P.Problem, dict[str, str]]:
    """The convex parallel Problem: engine and motor on the gearbox input, one battery.

    Gears come from ``gear_schedule`` (``parallel_gears``), or ``gears`` (1-based, one per
    interval: a DP that chooses its gears needs no schedule); the motor and engine models from
    ``parallel_components`` at those gears.
    """
    if study.of_type("cvt"):
        return cvt_parallel_problem(study, cycle)
    e_name, _ = one_component(study, "engine")
    m_name, _ = one_component(study, "electric_machine")
    _, gb = one_component(study, "gearbox")
    _, fd = one_of_type(study, "final_drive", required=False)
    seq = parallel_gears(study, cycle) if gears is None else np.asarray(gears, int)
    parts = parallel_components(study, cycle, seq)
    names = {"motor": m_name, "combustion": e_name, "engine": e_name}
    return _parallel_assembly(study, cycle, parts.motor, parts.engine, gb.efficiency, fd, names)


def _parallel_assembly(
    study: Study,
    cycle: Cycle,
    machine: P.Machine,
    combustion: P.Engine,
    gearbox_efficiency: float,
    fd: Any,
    names: dict[str, str],
    cvt: P.Cvt | None = None,
) -> tuple[P.Problem, dict[str, str]]:
    """The parallel Problem around its motor and engine models (stepped gearbox or CVT): the
    demand, buffers, charger, auxiliary load, the drivetrain efficiency (gearbox x final
    drive) and the all-electric-range energy; ``names`` gains the charger."""
    demand = _demand(study, cycle)
    aux = auxiliary_power_profile(study, cycle)
    eta = gearbox_efficiency * (fd.efficiency if fd is not None else 1.0)
    prob = P.Problem(
        name=study.name,
        demand=demand,
        motor=machine,
        economy=_economy(study),
        co2_cap=co2_cap(study),
        buffers=_buffers(study),
        combustion=combustion,
        charger=_charger(study, cycle),
        final_drive_efficiency=eta,
        min_usable_energy_j=aer_energy_j(study, demand, machine, eta, aux_w=aux),
        auxiliary_power_w=aux,
        topology="parallel",
        cvt=cvt,
    )
    return prob, {**names, "charger": study.charging.charger}


#: speed samples of the CVT engine's convex-in-x fit and its exact fuel map [-]
CVT_FIT_POINTS = 64
#: speed samples of the CVT engine's power-limit chords [-]
CVT_LIMIT_POINTS = 40


def cvt_parallel_problem(study: Study, cycle: Cycle) -> tuple[P.Problem, dict[str, str]]:
    """The parallel Problem of a car with a CVT (``components.<name>.type: cvt``).

    The engine drives the wheels through the CVT (speed free within ``ratio_min..ratio_max``
    times the CVT output speed, at least idle, at most the engine's top speed); the motor
    drives the CVT output through its fixed gear ``motor_ratio``; both paths have the CVT's
    efficiency, the final drive its own. Where ``ratio_max`` x output speed is below idle the
    engine runs at idle with the launch clutch slipping, modelled as the stepped gearbox's
    first gear is (``parallel_components``). The engine's fuel and limit in the squared speed
    come from ``powertrain.cvt.fit_squared_speed`` over idle..top speed.
    """
    from hevstudy.powertrain.cvt import fit_affine_per_range, fit_squared_speed, mean_per_range

    iv = cycle.intervals()
    veh = study.vehicle
    g_name, gb = one_of_type(study, "cvt")
    e_name, eng = one_component(study, "engine")
    m_name, motor = one_component(study, "electric_machine")
    _, fd = one_of_type(study, "final_drive", required=False)
    k_out = (fd.ratio if fd is not None else 1.0) / veh.wheel_radius_m
    w_out, w0, w1 = iv.speed_mps * k_out, iv.v_start_mps * k_out, iv.v_end_mps * k_out
    r_m = gb.motor_ratio
    machine = _machine(m_name, motor, study, w_out * r_m, w0 * r_m, w1 * r_m, iv.dt_s)
    em = loss_map(eng.loss, f"components.{e_name}.loss", engine=True)
    idle = eng.idle_speed_rpm * RPM
    if not idle > 0:
        raise ConfigError(
            "a CVT needs the engine's idle speed above 0: its fuel term c2 P^2 is convex in "
            "the squared speed only as (g + d / w^2) P^2 with w > 0",
            path=f"components.{e_name}.idle_speed_rpm",
        )
    if eng.max_speed_rpm is not None:
        top = eng.max_speed_rpm * RPM
    else:
        top = float(np.max(em.speed_grid_rad_s))
    if not top > idle:
        raise ConfigError(
            "a CVT needs the engine's top speed above its idle speed (max_speed_rpm, or the "
            "loss map's highest speed without it)",
            path=f"components.{e_name}.max_speed_rpm",
        )
    slip = gb.ratio_max * w_out < idle
    over = gb.ratio_min * w_out > top * (1 + 1e-9)
    stepped = slip | over
    lo = np.where(stepped, np.where(slip, idle, top), np.maximum(idle, gb.ratio_min * w_out))
    hi = np.where(stepped, lo, np.minimum(top, gb.ratio_max * w_out))
    # the combustion engine as the stepped gearbox's first gear would model it at ratio_max
    # (clutch slip below idle, parallel_components); on the free intervals its limit is the
    # best over the speed range (for the pre-checks) and its fuel map at the top of the range
    w_in = gb.ratio_max * w_out
    we, kslip = _clutch_slip(w_in, idle)
    w_ref = np.where(stepped, we, hi)
    kslip = np.where(slip, kslip, 1.0)
    cap_at, _ = _power_limits(eng, w_ref, lower_default_neg=False)
    cap = np.where(slip, np.where(w_in > 0, cap_at / kslip, 0.0), cap_at)
    cap = np.where(over, 0.0, cap)
    free = ~stepped
    if np.any(free):
        span = np.linspace(0.0, 1.0, 9)
        ws = lo[free, None] + (hi[free] - lo[free])[:, None] * span[None, :]
        best, _ = _power_limits(eng, ws.ravel(), lower_default_neg=False)
        cap[free] = best.reshape(ws.shape).max(axis=1)
    combustion = _slipping_engine(eng, study, em, w_ref, kslip, cap)
    grid = np.linspace(idle, top, CVT_FIT_POINTS)
    g0, g1, g2 = em.coefficients(grid)
    lim_grid = np.linspace(idle, top, CVT_LIMIT_POINTS)
    lim, _ = _power_limits(eng, lim_grid, lower_default_neg=False)
    fit = fit_squared_speed(grid, g0, 1.0 + g1, g2, np.interp(grid, lim_grid, lim), top)
    if np.any(g2 < 0):
        raise ConfigError(
            "the engine's fuel map must be convex in power (c2 >= 0) for the CVT",
            path=f"components.{e_name}.loss",
        )
    # c0 per interval as the chord over its own speed range, c1 its mean there (the c0 of a
    # Willans map is concave in x: over idle..top one line misses it by kilowatts)
    a, b, c0_err = fit_affine_per_range(lo, hi, lambda w: em.coefficients(w)[0], top)
    c1_k, c1_err = mean_per_range(lo, hi, lambda w: 1.0 + em.coefficients(w)[1])
    c0_err = np.where(stepped, 0.0, c0_err)
    c1_err = np.where(stepped, 0.0, c1_err)
    cvt = P.Cvt(
        efficiency=gb.efficiency,
        ratio_min=gb.ratio_min,
        ratio_max=gb.ratio_max,
        motor_ratio=r_m,
        output_speed_rad_s=w_out,
        speed_min_rad_s=lo,
        speed_max_rad_s=hi,
        stepped_model=stepped,
        speed_ref_rad_s=top,
        fuel_a_w=a,
        fuel_b_w=b,
        fuel_c1=c1_k,
        fuel_g_per_w=fit.fuel_g_per_w,
        fuel_d_per_w=fit.fuel_d_per_w,
        limit_x=(lim_grid / top) ** 2,
        limit_w=lim,
        inertia_kgm2_per_scale=eng.inertia_kgm2 + gb.input_inertia_kgm2,
        map_speed_rad_s=grid,
        map_c0_w=g0,
        map_c1=1.0 + g1,
        map_c2_per_w=g2,
        slip_factor=kslip,
        fit_errors={
            **fit.errors,
            "c0_one_line_max_w": fit.errors["c0_max_w"],
            "c0_max_w": float(np.max(c0_err, initial=0.0)),
            "c1_max": float(np.max(c1_err, initial=0.0)),
            "limit_max_w": float(
                np.max(
                    _power_limits(eng, grid, lower_default_neg=False)[0]
                    - np.interp(grid, lim_grid, lim)
                )
            ),
        },
    )
    names = {"motor": m_name, "combustion": e_name, "engine": e_name}
    prob, names = _parallel_assembly(
        study, cycle, machine, combustion, gb.efficiency, fd, names, cvt
    )
    return prob, {**names, "cvt": g_name or "cvt"}


def aer_energy_j(
    study: Study, demand: P.Demand, motor: P.Machine, eta: float, aux_w: np.ndarray | float = 0.0
) -> float:
    """Usable buffer energy that an all-electric-range requirement asks for [J]: range x the
    baseline vehicle's electric consumption (``electric_consumption``, every scale at 1, as if
    the motor could follow the whole cycle: the requirement is set before the sizes are known,
    so it is the paper's "equivalent" range of the baseline car)."""
    aer = study.performance.aer_km
    if not aer:
        return 0.0
    per_m, _ = electric_consumption(demand, motor, eta, aux_w=aux_w, follow_limits=False)
    return per_m * aer * 1e3


def electric_consumption(
    demand: P.Demand,
    motor: P.Machine,
    eta: float,
    *,
    aux_w: np.ndarray | float = 0.0,
    mass_kg: float | None = None,
    motor_scale: float = 1.0,
    follow_limits: bool = True,
) -> tuple[float, str]:
    """Electric energy per metre of driving on the motor alone, and why it cannot [J/m], [-].

    The consumption of the all-electric range (the convex paper, case study 2, Figure 13):
    the mission's driving only (parking and charging time and the appended performance run
    left out), the battery's net terminal energy of the motor (traction minus what
    regeneration returns within the motor's generating limit; losses of the fitted model,
    none where the machine stands still) plus the auxiliary load while driving, over the
    distance driven. At vehicle mass ``mass_kg`` [kg] (None: the baseline, every scale 1) and
    motor scale ``motor_scale`` [-].

    The second value is "" when the motor alone can follow the driving, else a sentence
    naming the first interval where it cannot (the range is then not defined: returned as
    ``nan``). ``follow_limits=False`` gives the consumption as if the motor could follow the
    whole cycle (its loss model beyond its limit): the paper's "equivalent" range.
    """
    keep = demand.driving()
    p = demand.baseline_power_w if mass_kg is None else demand.wheel_power_w(mass_kg)
    p_mm = np.where(p > 0, p / eta, p * eta)
    s = float(motor_scale)
    p_max = np.broadcast_to(motor.power_max_w, p_mm.shape) * s
    short = keep & (p_mm > p_max * (1 + 1e-9) + 1e-6)
    if follow_limits and np.any(short):
        k = int(np.flatnonzero(short)[0])
        note = (
            f"the motor alone cannot follow the cycle: it needs {p_mm[k] / 1e3:.1f} kW at "
            f"t = {demand.time_s[k]:.0f} s and provides {p_max[k] / 1e3:.1f} kW"
        )
        return float("nan"), note
    p_mm = np.clip(p_mm, np.broadcast_to(motor.power_min_w, p_mm.shape) * s, None)
    p_me = p_mm + motor.loss_a0_w * s + motor.loss_a1 * p_mm + motor.loss_a2_per_w * p_mm**2 / s
    if motor.two_branch:
        p_me = p_mm + motor.loss_w(p_mm, s)
    p_me = p_me + np.broadcast_to(np.asarray(aux_w, float), p_me.shape)
    energy = float(np.sum((p_me * demand.dt_s)[keep]))
    dist = float(np.sum((demand.speed_mps * demand.dt_s)[keep]))
    return max(energy, 0.0) / max(dist, 1e-9), ""


#: a conventional car stops its engine at standstill (stop-start): the schema has no field
#: for it yet, so every conventional study has it; ``conventional_problem(stop_start=False)``
#: idles instead
STOP_START = True


def no_motor(n: int, reference_power_w: float) -> P.Machine:
    """The motor of a car that has none: zero power limits, losses, mass and cost at a fixed
    scale 1 [W]. The parallel program with it carries no electric power (its bus has no
    source), so the engine alone drives the gearbox input: the conventional car. Its
    ``rated_power_w`` is ``reference_power_w`` (the engine's): the scale the solver's checks
    measure the motor's relative slack and limit excess against (solver noise of 1e-11 kW
    against a rating of 0 read as a violation); the record lists no motor."""
    z = np.zeros(n)
    return P.Machine(
        speed_rad_s=z,
        kinetic_rate_rad2_s3=z,
        loss_a0_w=z,
        loss_a1=z,
        loss_a2_per_w=z,
        power_max_w=z,
        power_min_w=z,
        rated_power_w=float(reference_power_w),
    )


def conventional_engine_on(prob: P.Problem, *, stop_start: bool = STOP_START) -> np.ndarray:
    """The conventional car's engine state per interval [-]: on wherever the wheels need
    power (the demand positive at either mass bound of the sizes, so the state holds for any
    engine size), on while the car coasts or brakes in gear (idling: the model has no fuel
    cut-off), at a stop off with stop-start and idling without, off while parked."""
    d = prob.demand
    moving = (np.asarray(d.wheel_power_fixed_w) != 0) | (np.asarray(d.wheel_power_per_kg_w) != 0)
    moving |= np.asarray(d.speed_mps) > 0
    on = moving | (not stop_start)
    if d.parked is not None:
        on &= ~np.asarray(d.parked, bool)
    return on


def conventional_problem(
    study: Study, cycle: Cycle, gear: np.ndarray | None = None, *, stop_start: bool = STOP_START
) -> tuple[P.Problem, dict[str, str]]:
    """The conventional car as the parallel Problem without motor and battery: the engine on
    the gearbox input (``engine_in_gear``, the parallel car's), gears from ``gear`` (1-based
    per interval) or the gear schedule's rule (``parallel_gears``; one gear with a final drive
    and no gearbox, ``gear_ratios``), the engine state from
    ``conventional_engine_on``. No buffer, no charger: the program's bus carries nothing
    (``no_motor``), so the engine follows the demand exactly, and its fuel is the loss model
    replayed on that schedule (the engine size free within its scale bounds, the performance
    run included)."""
    e_name, _ = one_component(study, "engine")
    _, gb = one_of_type(study, "gearbox", required=False)
    _, fd = one_of_type(study, "final_drive", required=False)
    aux = auxiliary_power_profile(study, cycle)
    if np.any(np.asarray(aux) != 0):
        raise ConfigError(
            "a conventional car has no electric bus for vehicle.auxiliary_power_w (its "
            "alternator is not modelled)",
            path="vehicle.auxiliary_power_w",
            hint="set it to 0, or add the load to the road load",
        )
    if gear is None:
        gear = parallel_gears(study, cycle)
    engine, _ = engine_in_gear(study, cycle, gear)
    demand = _demand(study, cycle)
    eta = (gb.efficiency if gb is not None else 1.0) * (fd.efficiency if fd is not None else 1.0)
    prob = P.Problem(
        name=study.name,
        demand=demand,
        motor=no_motor(demand.n, engine.rated_power_w),
        economy=_economy(study),
        co2_cap=co2_cap(study),
        combustion=engine,
        final_drive_efficiency=eta,
        topology="parallel",
    )
    on = conventional_engine_on(prob, stop_start=stop_start)
    prob = replace(prob, combustion=replace(engine, on=on))
    return prob, {"combustion": e_name, "engine": e_name}


def study_problem(study: Study, cycle: Cycle) -> tuple[P.Problem, dict[str, str]]:
    """The convex Problem of a study, by topology (a battery-electric car is the series model
    without its engine-generator unit, a conventional car the parallel one without its motor
    and battery)."""
    if study.topology in ("series", "electric"):
        return series_problem(study, cycle)
    if study.topology == "conventional":
        return conventional_problem(study, cycle)
    if study.topology == "power_split":
        # its model is powertrain.planetary.power_split_model; no convex Problem of it yet
        raise ConfigError(
            "topology power_split has no convex model yet (its DP model is "
            "powertrain.planetary.power_split_model)",
            path="topology",
            hint="use method: dp",
        )
    return parallel_problem(study, cycle)
