"""Backward vehicle model against hand calculations."""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.cycles.core import Cycle
from hevstudy.physics.road import road_load_force
from hevstudy.powertrain.demand import wheel_demand
from hevstudy.schemas import Vehicle


def make_cycle(t, v, grade=None):
    t = np.asarray(t, float)
    v = np.asarray(v, float)
    g = np.zeros_like(t) if grade is None else np.asarray(grade, float)
    z = np.zeros(t.size, bool)
    return Cycle("hand", t, v, g, z, z.copy())


VEH = Vehicle.model_validate(
    {
        "mass_kg": 1000,
        "aero": {"kind": "drag_area", "drag_coefficient": 0.3, "frontal_area_m2": 2.0},
        "rolling_resistance_coefficient": 0.01,
        "wheel_radius_m": 0.3,
        "rotating_inertia": {"kind": "equivalent_mass", "mass_kg": 50},
    }
)


def test_one_interval_by_hand():
    # 0 -> 10 m/s in 2 s: v_mean = 5 m/s, a = 5 m/s^2.
    # F = (1000 + 50)*5 + 0.5*1.2*0.3*2*5^2 + 0.01*1000*9.81
    #   = 5250 + 9 + 98.1 = 5357.1 N; P = F*5 = 26785.5 W; T = F*0.3 = 1607.13 N m.
    d = wheel_demand(make_cycle([0, 2], [0, 10]), VEH)
    assert d.speed_mps[0] == 5 and d.accel_mps2[0] == 5
    assert d.force_n[0] == pytest.approx(5357.1)
    assert d.power_w[0] == pytest.approx(26785.5)
    assert d.torque_nm[0] == pytest.approx(1607.13)
    assert d.wheel_speed_rad_s[0] == pytest.approx(5 / 0.3)


def test_inertial_power_is_kinetic_energy_change():
    # m v_mean a dt = m (v1^2 - v0^2)/2 exactly with interval-mean speed and constant acceleration
    veh = Vehicle.model_validate(
        {
            "mass_kg": 1000,
            "aero": {"kind": "coastdown", "a_n": 0, "c_n_per_mps2": 0},
            "wheel_radius_m": 0.3,
        }
    )
    d = wheel_demand(make_cycle([0, 1, 3, 4], [3, 7, 2, 0]), veh)
    energy = np.cumsum(d.power_w * d.dt_s)
    assert energy[-1] == pytest.approx(1000 * (0**2 - 3**2) / 2)
    assert energy[0] == pytest.approx(1000 * (7**2 - 3**2) / 2)


def test_grade_and_standstill():
    # At rest on a 10 % grade: no rolling or aero force, but gravity m g sin(atan 0.1).
    f = road_load_force(
        np.array([0.0]), np.array([0.1]), 1000.0, c_n_per_mps2=0.5, rolling_coefficient=0.01
    )
    assert f[0] == pytest.approx(1000 * 9.81 * np.sin(np.arctan(0.1)))
    # Moving at 10 m/s on it: + rolling c_r m g cos(alpha) + C v^2
    f = road_load_force(
        np.array([10.0]), np.array([0.1]), 1000.0, c_n_per_mps2=0.5, rolling_coefficient=0.01
    )
    a = np.arctan(0.1)
    assert f[0] == pytest.approx(50 + 0.01 * 1000 * 9.81 * np.cos(a) + 1000 * 9.81 * np.sin(a))


def test_coastdown_coefficients():
    # DPM reference vehicle: F = 144 + 0.48 v^2 + 1800 a (dpm_parallel_hev_jn1015.json, 'wheel_torque')
    veh = Vehicle.model_validate(
        {
            "mass_kg": 1800,
            "aero": {"kind": "coastdown", "a_n": 144, "c_n_per_mps2": 0.48},
            "wheel_radius_m": 0.3,
        }
    )
    d = wheel_demand(make_cycle([0, 1], [4, 6]), veh)
    assert d.force_n[0] == pytest.approx(144 + 0.48 * 25 + 1800 * 2)
    assert d.torque_nm[0] == pytest.approx((144 + 0.48 * 25 + 1800 * 2) * 0.3)


def test_energies_split_traction_and_braking():
    veh = Vehicle.model_validate(
        {
            "mass_kg": 1000,
            "aero": {"kind": "coastdown", "a_n": 0, "c_n_per_mps2": 0},
            "wheel_radius_m": 0.3,
        }
    )
    d = wheel_demand(make_cycle([0, 10, 20], [0, 10, 0]), veh)
    assert d.traction_energy_j == pytest.approx(0.5 * 1000 * 100)
    assert d.braking_energy_j == pytest.approx(0.5 * 1000 * 100)
