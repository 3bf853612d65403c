"""Backward (quasi-static) simulation: from a cycle to force, torque, speed and power at the wheels."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.physics.road import aero_c_coefficient, inertial_force, road_load_force
from hevstudy.schemas.vehicle import CoastDown, Vehicle


@dataclass(frozen=True)
class WheelDemand:
    """What the wheels need on each interval k = 0..N-1 of a cycle. Units in the names."""

    dt_s: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    grade: np.ndarray
    force_road_n: np.ndarray
    force_inertia_n: np.ndarray
    force_n: np.ndarray
    torque_nm: np.ndarray
    wheel_speed_rad_s: np.ndarray
    power_w: np.ndarray
    mass_kg: float

    @property
    def traction_energy_j(self) -> float:
        """Positive energy at the wheels [J]."""
        return float(np.sum(np.maximum(self.power_w, 0.0) * self.dt_s))

    @property
    def braking_energy_j(self) -> float:
        """Energy the wheels must absorb (a positive number) [J]."""
        return float(-np.sum(np.minimum(self.power_w, 0.0) * self.dt_s))

    @property
    def distance_m(self) -> float:
        return float(np.sum(self.speed_mps * self.dt_s))


def road_coefficients(vehicle: Vehicle) -> dict[str, float]:
    """Coast-down form (A [N], B [N/(m/s)], C [N/(m/s)^2]) of the vehicle's aerodynamic data."""
    aero = vehicle.aero
    if isinstance(aero, CoastDown):
        return {"a_n": aero.a_n, "b_n_per_mps": aero.b_n_per_mps, "c_n_per_mps2": aero.c_n_per_mps2}
    c = aero_c_coefficient(
        aero.drag_coefficient, aero.frontal_area_m2, vehicle.air_density_kg_per_m3
    )
    return {"a_n": 0.0, "b_n_per_mps": 0.0, "c_n_per_mps2": c}


def wheel_demand(cycle: Cycle, vehicle: Vehicle, *, extra_mass_kg: float = 0.0) -> WheelDemand:
    """Backward model of the vehicle on ``cycle``.

    Discretisation (per interval between samples k and k+1, length dt):
    speed v = (v_k + v_{k+1}) / 2 (interval mean), acceleration a = (v_{k+1} - v_k) / dt
    (constant over the interval), grade = mean of the end samples. Then
    F = (m + m_r) a + A + B v + C v^2 + c_r m g cos(alpha) + m g sin(alpha), P = F v,
    T = F r_w, omega = v / r_w. With these choices m v a = m (v_{k+1}^2 - v_k^2) / (2 dt): the
    inertial power is exactly the change of kinetic energy over the interval.

    ``extra_mass_kg`` adds component mass to ``vehicle.mass_kg`` [kg].
    """
    iv = cycle.intervals()
    m = vehicle.mass_kg + extra_mass_kg
    f_road = road_load_force(
        iv.speed_mps,
        iv.grade,
        m,
        rolling_coefficient=vehicle.rolling_resistance_coefficient,
        gravity_mps2=vehicle.gravity_mps2,
        **road_coefficients(vehicle),
    )
    f_in = inertial_force(iv.accel_mps2, m, vehicle.rotating_mass_kg())
    f = f_road + f_in
    r = vehicle.wheel_radius_m
    return WheelDemand(
        dt_s=iv.dt_s,
        speed_mps=iv.speed_mps,
        accel_mps2=iv.accel_mps2,
        grade=iv.grade,
        force_road_n=f_road,
        force_inertia_n=f_in,
        force_n=f,
        torque_nm=f * r,
        wheel_speed_rad_s=iv.speed_mps / r,
        power_w=f * iv.speed_mps,
        mass_kg=m,
    )
