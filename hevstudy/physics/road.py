"""Longitudinal vehicle dynamics: road-load and inertial forces at the wheels."""

from __future__ import annotations

import numpy as np


def road_load_force(
    speed_mps: np.ndarray,
    grade: np.ndarray,
    mass_kg: float,
    *,
    a_n: float = 0.0,
    b_n_per_mps: float = 0.0,
    c_n_per_mps2: float = 0.0,
    rolling_coefficient: float = 0.0,
    gravity_mps2: float = 9.81,
) -> np.ndarray:
    """Resistance force opposing motion, without inertia [N].

    Parameters
    ----------
    speed_mps : vehicle speed [m/s].
    grade : road grade, rise over run [m/m]; the slope angle is arctan(grade).
    mass_kg : vehicle mass acting on the road [kg].
    a_n, b_n_per_mps, c_n_per_mps2 : coast-down coefficients A [N], B [N/(m/s)], C [N/(m/s)^2];
        for a drag-area description use C = rho c_d A_f / 2 and A = B = 0.
    rolling_coefficient : c_r [-].
    gravity_mps2 : g [m/s^2].

    Notes
    -----
    F = A + B v + C v^2 + c_r m g cos(alpha) + m g sin(alpha), alpha = arctan(grade).
    Rolling resistance acts only while moving (v > 0), so a vehicle at rest on a level road
    needs no force. The coast-down polynomial is also applied only while moving.
    """
    v = np.asarray(speed_mps, dtype=float)
    alpha = np.arctan(np.asarray(grade, dtype=float))
    moving = v > 0
    f_coast = np.where(moving, a_n + b_n_per_mps * v + c_n_per_mps2 * v * v, 0.0)
    f_roll = np.where(moving, rolling_coefficient * mass_kg * gravity_mps2 * np.cos(alpha), 0.0)
    f_grade = mass_kg * gravity_mps2 * np.sin(alpha)
    return f_coast + f_roll + f_grade


def aero_c_coefficient(
    drag_coefficient: float, frontal_area_m2: float, air_density_kg_per_m3: float
) -> float:
    """Quadratic road-load coefficient C = rho c_d A_f / 2 [N/(m/s)^2]."""
    return 0.5 * air_density_kg_per_m3 * drag_coefficient * frontal_area_m2


def inertial_force(
    accel_mps2: np.ndarray, mass_kg: float, rotating_mass_kg: float = 0.0
) -> np.ndarray:
    """Force to accelerate the vehicle and its rotating parts, (m + m_r) a [N]."""
    return (mass_kg + rotating_mass_kg) * np.asarray(accel_mps2, dtype=float)
