"""Study + mission cycle -> a DP formulation's parameters, solved; units converted here, once."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.powertrain.select import ON_BOARD, RPM, one_of_type
from hevstudy.powertrain.demand import road_coefficients
from hevstudy.results.solution import Solution
from hevstudy.schemas.cells import TabulatedCell
from hevstudy.schemas.losses import EfficiencyMap, WillansLoss
from hevstudy.schemas.study import Study


def _pack_tables(name: str, b) -> dict[str, np.ndarray | float]:
    """Pack-level OCV [V], resistances [Ohm], capacity [Ah] and current limits [A] of a battery."""
    cell = b.cell
    if not isinstance(cell, TabulatedCell):
        raise ConfigError(
            f"this DP formulation needs a tabulated cell (kind: tabulated), got {cell.kind!r}",
            path=f"components.{name}.cell.kind",
        )
    ns, npar = b.cells_series, b.cells_parallel
    return {
        "soc": np.asarray(cell.soc, float),
        "voc": np.asarray(cell.ocv_v, float) * ns,
        "r_dis": np.asarray(cell.r_discharge_ohm, float) * ns / npar,
        "r_chg": np.asarray(cell.r_charge_ohm, float) * ns / npar,
        "capacity_ah": cell.capacity_ah * npar,
        "eta_chg": cell.coulombic_efficiency_charge,
        "i_dis": np.inf if b.max_discharge_current_a is None else b.max_discharge_current_a * npar,
        "i_chg": np.inf if b.max_charge_current_a is None else b.max_charge_current_a * npar,
    }


def constant_dt(cycle: Cycle) -> float:
    """The cycle's one time step [s]; ConfigError if the steps differ."""
    dt = np.unique(np.round(np.diff(cycle.time_s), 9))
    if dt.size != 1:
        raise ConfigError("the DP formulation needs a constant time step", path="cycle.dt_s",
                          hint="set cycle.dt_s to resample")
    return float(dt[0])


def fixed_component_mass(study: Study) -> float:
    """Mass the on-board components add to the vehicle in a DP study (sizes fixed there) [kg]."""
    return float(sum(getattr(c, "mass_fixed_kg", 0.0) for c in study.components.values()
                     if c.type in ON_BOARD))


def soc_setup(study: Study, bat) -> tuple[float, float, float]:
    """(initial SOC, final window low, high): the window defaults to the initial SOC [-]."""
    sol = study.solver
    soc0 = bat.soc_initial if bat.soc_initial is not None else 0.5 * (bat.soc_min + bat.soc_max)
    lo = sol.final_soc_min if sol.final_soc_min is not None else soc0
    hi = sol.final_soc_max if sol.final_soc_max is not None else soc0
    return soc0, lo, hi


def battery_fields(pk: dict[str, Any]) -> dict[str, Any]:
    """The tabulated-battery fields the DP formulations share, from ``_pack_tables``."""
    return {
        "battery_soc": pk["soc"], "battery_voc_V": pk["voc"],
        "battery_r_dis_ohm": pk["r_dis"], "battery_r_chg_ohm": pk["r_chg"],
        "battery_capacity_Ah": pk["capacity_ah"], "battery_eta_chg": pk["eta_chg"],
        "battery_i_max_dis_A": pk["i_dis"], "battery_i_max_chg_A": pk["i_chg"],
    }


@dataclass(frozen=True)
class ParallelParts:
    """The components of a parallel DP formulation, checked, with their tables in SI units."""

    engine: Any
    motor: Any
    gearbox: Any
    battery: Any
    engine_name: str
    battery_name: str
    gear_ratios: np.ndarray  # crank / wheel per gear, final drive included [-]
    efficiency: float  # gearbox x final drive [-]
    engine_speed_rad_s: np.ndarray
    engine_max_torque_nm: np.ndarray  # on engine_speed_rad_s
    motor_speed_rad_s: np.ndarray
    motor_torque_abs_nm: np.ndarray
    motor_max_torque_nm: np.ndarray  # on motor_speed_rad_s
    pack: dict[str, Any]


def parallel_parts(study: Study, formulation: str) -> ParallelParts:
    """Engine (Willans line), motor (efficiency map over |torque|), gearbox, battery (tables)."""
    e_name, eng = one_of_type(study, "engine")
    m_name, mot = one_of_type(study, "electric_machine")
    _, gb = one_of_type(study, "gearbox")
    b_name, bat = one_of_type(study, "battery")
    _, fd = one_of_type(study, "final_drive", required=False)
    if not isinstance(eng.loss, WillansLoss):
        raise ConfigError(f"the {formulation} formulation takes the engine as a Willans line "
                          "(kind: willans)", path=f"components.{e_name}.loss.kind")
    if not isinstance(mot.loss, EfficiencyMap):
        raise ConfigError(f"the {formulation} formulation takes the motor as an efficiency map "
                          "(kind: efficiency_map)", path=f"components.{m_name}.loss.kind")
    for name, c in ((e_name, eng), (m_name, mot)):
        if c.limits is None:
            raise ConfigError(f"the {formulation} formulation needs torque limits",
                              path=f"components.{name}.limits")
    tq = np.asarray(mot.loss.torque_nm, float)
    if tq[0] < 0:
        raise ConfigError(f"the {formulation} formulation takes the motor map over |torque| >= 0",
                          path=f"components.{m_name}.loss.torque_nm")
    w_e = np.asarray(eng.loss.speed_rpm, float) * RPM
    w_m = np.asarray(mot.loss.speed_rpm, float) * RPM
    return ParallelParts(
        engine=eng, motor=mot, gearbox=gb, battery=bat, engine_name=e_name, battery_name=b_name,
        gear_ratios=np.asarray(gb.ratios, float) * (fd.ratio if fd is not None else 1.0),
        efficiency=gb.efficiency * (fd.efficiency if fd is not None else 1.0),
        engine_speed_rad_s=w_e,
        engine_max_torque_nm=np.interp(w_e, np.asarray(eng.limits.speed_rpm) * RPM, eng.limits.max_torque_nm),
        motor_speed_rad_s=w_m,
        motor_torque_abs_nm=tq,
        motor_max_torque_nm=np.interp(w_m, np.asarray(mot.limits.speed_rpm) * RPM, mot.limits.max_torque_nm),
        pack=_pack_tables(b_name, bat),
    )


def dpm_parallel_params(study: Study, cycle: Cycle):
    """DPM-style parallel HEV parameters (one SOC state, torque split, gear from the cycle)."""
    from hevstudy.dp.formulations.dpm_parallel import DpmParallelParams

    veh = study.vehicle
    coeff = road_coefficients(veh)
    if coeff["b_n_per_mps"] != 0:
        raise ConfigError("this formulation takes F = A + C v^2: set b_n_per_mps to 0",
                          path="vehicle.aero.b_n_per_mps")
    iv = cycle.intervals()
    if np.any(iv.grade != 0):
        raise ConfigError("the dpm_parallel formulation has no grade term; use a level cycle", path="cycle")
    if iv.gear is None:
        raise ConfigError("the dpm_parallel formulation takes the gear from the cycle: the cycle "
                          "needs a gear column", path="cycle", hint="use a cycle with a gear column")
    dt = constant_dt(cycle)
    parts = parallel_parts(study, "dpm_parallel")
    eng, mot, bat, pk = parts.engine, parts.motor, parts.battery, parts.pack
    gear = np.asarray(iv.gear, int)
    if gear.min() < 1 or gear.max() > parts.gear_ratios.size:
        raise ConfigError(f"cycle gears must lie in 1..{parts.gear_ratios.size}", path="cycle")
    soc0, lo, hi = soc_setup(study, bat)
    return DpmParallelParams(
        mass_kg=veh.mass_kg + veh.rotating_mass_kg() + fixed_component_mass(study),
        rolling_N=coeff["a_n"] + veh.rolling_resistance_coefficient
        * (veh.mass_kg + fixed_component_mass(study)) * veh.gravity_mps2,
        aero_Ns2_per_m2=coeff["c_n_per_mps2"],
        wheel_radius_m=veh.wheel_radius_m,
        gear_ratios=parts.gear_ratios,
        gearbox_eff=parts.efficiency,
        engine_speed_rad_s=parts.engine_speed_rad_s,
        engine_drag_Nm=np.asarray(eng.loss.drag_torque_nm, float),
        engine_eff=np.asarray(eng.loss.efficiency, float),
        engine_max_torque_Nm=parts.engine_max_torque_nm,
        engine_inertia_kgm2=eng.inertia_kgm2,
        lhv_J_per_kg=study.prices.fuel_lhv_mj_per_kg * 1e6,
        min_fire_speed_rad_s=eng.idle_speed_rpm * RPM,
        motor_inertia_kgm2=mot.inertia_kgm2,
        motor_speed_rad_s=parts.motor_speed_rad_s,
        motor_torque_abs_Nm=parts.motor_torque_abs_nm,
        motor_eff_map=np.asarray(mot.loss.efficiency, float),
        motor_max_torque_Nm=parts.motor_max_torque_nm,
        **battery_fields(pk),
        speed_mps=iv.speed_mps.copy(),
        accel_mps2=iv.accel_mps2.copy(),
        gear=gear,
        dt_s=dt,
        soc_min=bat.soc_min,
        soc_max=bat.soc_max,
        soc0=soc0,
        soc_final=(lo, hi),
        penalty=float(study.solver.options.get("penalty_kg", 1000.0)),
        aux_power_W=veh.auxiliary_power_w,
    )


def _terminal(study: Study) -> str:
    return "line" if study.solver.terminal == "boundary_line" else "penalty"


def _with_density(sol: Solution, study: Study, distance_m: float) -> Solution:
    fuel_g = sol.extra.get("fuel_g")
    if fuel_g is None or distance_m <= 0:
        return sol
    litres = fuel_g / 1000.0 / study.prices.fuel_density_kg_per_l
    return replace(sol, fuel_l_per_100km=litres / (distance_m / 1e5))


def solve_dp_study(study: Study, cycle: Cycle) -> Solution:
    """Solve a DP study with the formulation its solver section (or its topology) names."""
    form = study.solver.formulation or ("dpm_parallel" if study.topology == "parallel" else "series_racing")
    sol_opts = study.solver
    if form == "dpm_parallel":
        from hevstudy.dp.formulations.dpm_parallel import solve_dpm_parallel

        p = dpm_parallel_params(study, cycle)
        n_u = sol_opts.control_points if sol_opts.control_points % 2 else sol_opts.control_points + 1
        sol = solve_dpm_parallel(p, n_soc=sol_opts.soc_points, n_u=n_u, method=_terminal(study))
        return _with_density(sol, study, p.distance_m)
    if form == "p2":
        from hevstudy.powertrain.dp_hev import solve_p2_study

        return solve_p2_study(study, cycle, _terminal(study))
    if form == "series_racing":
        from hevstudy.powertrain.dp_hev import solve_series_racing_study

        return solve_series_racing_study(study, cycle, _terminal(study))
    raise ConfigError(
        f"unknown DP formulation {form!r}; expected dpm_parallel, p2 or series_racing",
        path="solver.formulation",
    )
