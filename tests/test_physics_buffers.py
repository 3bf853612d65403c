"""Cell equations of the buffer model (convex paper eq. 12-22)."""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.physics import buffers as bf


def test_supercap_cell_energy_matches_the_datasheet():
    # Maxwell BCAP2000 P270 (convex.md): 2000 F at 2.70 V stores 2.03 Wh.
    e = bf.cell_energy_from_voltage(2.70, 0.0, 2000.0)
    assert e / 3600 == pytest.approx(2.03, abs=0.005)  # 7290 J = 2.025 Wh


def test_energy_charge_voltage_round_trip_and_integral():
    u0, C = 3.4, 270_000.0
    q = np.array([0.0, 30_000.0, 130_000.0])
    e = bf.cell_energy_from_charge(q, u0, C)
    # eq. (14): integral of u(q) dq by the trapezoidal rule on a fine grid
    qq = np.linspace(0, q[-1], 20001)
    assert e[-1] == pytest.approx(np.trapezoid(u0 + qq / C, qq), rel=1e-9)
    assert np.allclose(bf.charge_from_cell_energy(e, u0, C), q)
    assert np.allclose(bf.voltage_from_cell_energy(e, u0, C), bf.open_circuit_voltage(q, u0, C))
    # same energy from the voltage form C (u^2 - u0^2) / 2
    assert np.allclose(bf.cell_energy_from_voltage(u0 + q / C, u0, C), e)
    # constant OCV (C = inf): e = u0 q
    assert bf.cell_energy_from_charge(10.0, 3.6, np.inf) == pytest.approx(36.0)


def test_dissipation_is_n_r_i_squared():
    # eq. (16): P_d = n R i^2 with i = P_s / (n u); 100 cells at u = 3.7 V, R = 1 mOhm, 37 kW:
    # i = 100 A, P_d = 100 * 1e-3 * 100^2 = 1000 W
    u0, C, n = 3.7, np.inf, 100.0
    d = bf.dissipation_w(
        37e3, 0.0, scale=1.0, n_cells=n, u0_v=u0, capacitance_f=C, resistance_ohm=1e-3
    )
    assert d == pytest.approx(1000.0)
    i = bf.cell_current_a(37e3, 0.0, scale=1.0, n_cells=n, u0_v=u0, capacitance_f=C)
    assert i == pytest.approx(100.0)
    # scaled pack (eq. 18): twice the cells at twice the power lose twice as much
    d2 = bf.dissipation_w(
        74e3, 0.0, scale=2.0, n_cells=n, u0_v=u0, capacitance_f=C, resistance_ohm=1e-3
    )
    assert d2 == pytest.approx(2000.0)


def test_internal_from_terminal_power_inverts_the_loss():
    kw = dict(scale=1.5, n_cells=200.0, u0_v=0.0, capacitance_f=2000.0, resistance_ohm=0.35e-3)
    E = np.array([1e6, 1.5e6, 2e6])
    ps = np.array([150e3, -80e3, 0.0])
    pt = ps - bf.dissipation_w(ps, E, **kw)
    assert np.allclose(bf.internal_from_terminal_power(pt, E, **kw), ps)
    # beyond the maximum terminal power D / (4R) there is no solution
    d = bf.loss_denominator_v2(E[0], 1.5, 200.0, 0.0, 2000.0)
    assert np.isnan(bf.internal_from_terminal_power(1.01 * d / (4 * 0.35e-3), E[0], **kw))


def test_asymmetric_current_limit_is_n_i_u():
    # eq. (22): n0 i sqrt(s (2E/(n0 C) + s u0^2)) = (s n0) i u with u the cell OCV
    s, n0, u0, C = 2.0, 100.0, 3.4, 270_000.0
    e_cell = float(bf.cell_energy_from_charge(81_000.0, u0, C))
    E = s * n0 * e_cell
    lo, hi = bf.power_limits_from_current_w(
        E, scale=s, n_cells=n0, u0_v=u0, capacitance_f=C, i_min_a=-50.0, i_max_a=150.0
    )
    u = float(bf.voltage_from_cell_energy(e_cell, u0, C))
    assert hi == pytest.approx(s * n0 * 150.0 * u)
    assert lo == pytest.approx(-s * n0 * 50.0 * u)
    # symmetric form (eq. 19): s n0 R i_max^2
    assert bf.max_dissipation_w(s, n0, 1e-3, 150.0) == pytest.approx(4500.0)
