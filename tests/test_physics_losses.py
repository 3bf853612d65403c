"""Quadratic machine losses (convex paper eq. 7, 45, 46), map fits and the Willans line."""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.physics.losses import (
    QuadraticLossMap,
    fit_quadratic_loss,
    interpolate_coefficients,
    loss_from_efficiency_map,
    power_limits_from_torque,
    quadratic_loss,
    willans_coefficients,
    willans_line,
)


def test_perspective_scales_power_and_loss_together():
    # eq. (7): s f(P/s). A machine twice the size at twice the power loses twice as much.
    p = np.array([-5e3, 0.0, 20e3])
    base = quadratic_loss(p, 500.0, 0.02, 1e-6)
    assert np.allclose(quadratic_loss(2 * p, 500.0, 0.02, 1e-6, scale=2.0), 2 * base)
    # hand value: 500 + 0.02 * 20e3 + 1e-6 * 4e8 = 500 + 400 + 400 = 1300 W
    assert base[2] == pytest.approx(1300.0)


def test_interpolation_is_linear_between_grid_speeds_and_held_outside():
    grid = np.array([0.0, 100.0])
    a0, a1, a2 = interpolate_coefficients(
        grid, [0.0, 1000.0], [0.0, 0.1], [1e-6, 3e-6], np.array([-10.0, 25.0, 200.0])
    )
    # at 25 rad/s a quarter of the way: 250 W, 0.025, 1.5e-6; outside: end values
    assert np.allclose(a0, [0.0, 250.0, 1000.0])
    assert np.allclose(a1, [0.0, 0.025, 0.1])
    assert np.allclose(a2, [1e-6, 1.5e-6, 3e-6])
    m = QuadraticLossMap(
        grid, np.array([0.0, 1000.0]), np.array([0.0, 0.1]), np.array([1e-6, 3e-6])
    )
    assert m.loss_w(np.array([1e3]), np.array([25.0]))[0] == pytest.approx(250 + 25 + 1.5)


def test_fit_recovers_a_map_made_from_a_known_quadratic():
    # Build an efficiency map from loss = a0 + a1 P + a2 P^2 (a known convex quadratic per
    # speed); the least-squares fit must give back the coefficients with ~0 error.
    w = np.array([50.0, 100.0, 200.0])
    t = np.linspace(-800, 800, 17)
    a0 = np.array([300.0, 600.0, 1200.0])
    a1 = np.array([0.01, 0.02, 0.03])
    a2 = np.array([4e-6, 2e-6, 1e-6])
    p = w[:, None] * t[None, :]
    loss = a0[:, None] + a1[:, None] * p + a2[:, None] * p**2
    # invert the map convention of loss_from_efficiency_map
    with np.errstate(divide="ignore", invalid="ignore"):
        eta = np.where(p > 0, p / (p + loss), np.where(p < 0, 1 + loss / p, np.nan))
    fit = fit_quadratic_loss(w, t, eta)
    assert np.allclose(fit.a0_w, a0, rtol=1e-8)
    assert np.allclose(fit.a1, a1, rtol=1e-8, atol=1e-12)
    assert np.allclose(fit.a2_per_w, a2, rtol=1e-8)
    assert np.all(fit.max_error_w < 1e-6)
    _p_m, l_back = loss_from_efficiency_map(w, t, eta)
    ok = np.isfinite(l_back)
    assert np.allclose(l_back[ok], loss[ok])


def test_fit_never_returns_a_concave_loss():
    # A concave data set (loss = 1000 - 1e-6 P^2) has no convex quadratic fit with a2 > 0:
    # the fit falls back to a2 = 0 (a straight line), and reports its error.
    w = np.array([100.0])
    t = np.linspace(100, 500, 9)
    p = w[:, None] * t[None, :]
    loss = 1000.0 - 1e-6 * p**2
    eta = p / (p + loss)
    fit = fit_quadratic_loss(w, t, eta)
    assert fit.a2_per_w[0] == 0.0
    assert fit.rms_error_w[0] > 0


def test_willans_line_and_its_quadratic_form_agree():
    # P_in = (P_out + P0) / e; with e = 0.4, P0 = 4 kW, P_out = 36 kW: P_in = 100 kW
    assert willans_line(np.array([36e3]), 0.4, 4e3)[0] == pytest.approx(100e3)
    a0, a1, a2 = willans_coefficients(0.4, 4e3)
    assert 36e3 + quadratic_loss(np.array([36e3]), a0, a1, a2)[0] == pytest.approx(100e3)


def test_power_limit_envelope():
    # min(T_max w, P_max): 2400 N m x 50 rad/s = 120 kW below base speed, 200 kW above
    assert np.allclose(
        power_limits_from_torque(np.array([50.0, 200.0]), 2400.0, 200e3), [120e3, 200e3]
    )
