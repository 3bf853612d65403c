"""The engine behind a CVT in the convex program: speed free, rotational energy a state.

The convex paper's CVT extension ("Continuously variable transmissions", worked out in its
ref. [38]): the gear choice becomes the continuous speed ratio, the driveline splits into the
wheel side (vehicle, motor, final drive: speeds fixed by the cycle) and the engine side,
whose rotational energy ``E = J(s) w^2 / 2`` is a state, and the engine's losses and limits
are convex functions of the squared speed. Per interval k where the engine is on:

- ``cvt-X`` [-] is ``s x_k``, ``x = (w / w_ref)^2`` (``Problem.cvt``), bounded by the ratio
  range, idle and top speed: ``s x_lo <= X <= s x_hi`` (a constant ``s x`` where the speed is
  fixed); ``E_k = (J_1 w_ref^2 / 2) X_k`` with ``J(s) = J_1 s``;
- the crank power ``combustion-P_crank`` >= 0 drives the CVT input and spins the engine up:
  ``P_crank = P_cvt_in + (E_k - E_k-1) / dt_k`` (``E_k-1`` = 0 after an engine stop: the
  spin-up at a start is paid, the energy left at a stop is lost);
- fuel ``a_k s + b_k X + c1_k P + g P^2 / s + d P^2 / X`` (the perspective of the convex
  fit in (P, x), ``powertrain.cvt``, a_k, b_k, c1_k over the interval's own speed range;
  ``P^2 / X`` one rotated cone per interval) and the limit
  ``P <= alpha_j s + beta_j X`` on the chords that cover the interval's speed range;
- on ``stepped_model`` intervals (idle with a slipping launch clutch, over-speed) the fuel and
  the limit of the ``combustion`` engine at that fixed speed, as ``build.define_combustion``.

``combustion-P_Em`` is the CVT input power (what the engine gives the transmission, the term
the wheel balance and the post-processing read).
"""

from __future__ import annotations

from typing import Any

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from hevstudy.errors import ConfigError
from hevstudy.powertrain.cvt import chord_lines
from hevstudy.powertrain.problem import Problem

KW = 1e3  # W per kW

#: the helpers of ``convex.build`` that ``define_cvt`` uses, passed in by ``build`` (this module
#: does not import ``build``: build calls it, and two modules never import each other)
BuildTools = dict[str, Any]


def _times(a: np.ndarray, s: Any) -> Any:
    """``a * s`` elementwise for a size that is a number or a scalar cvxpy expression."""
    a = np.asarray(a, float)
    if isinstance(s, cp.Expression):
        return cp.multiply(a, s * np.ones(a.size))
    return a * float(s)


def rotational_energy_unit_j(p: Problem) -> float:
    """Rotational energy of the engine side per unit of ``cvt-X`` [J]: ``J_1 w_ref^2 / 2``."""
    c = p.cvt
    assert c is not None
    return 0.5 * c.inertia_kgm2_per_scale * c.speed_ref_rad_s**2


def check_cvt(p: Problem) -> None:
    """ConfigError when the CVT's data cannot make a convex program: shapes, an engine
    speed range that reaches zero (the ``P^2 / x`` term needs ``x > 0``)."""
    c = p.cvt
    if c is None:
        return
    n = p.demand.n
    for name in (
        "output_speed_rad_s",
        "speed_min_rad_s",
        "speed_max_rad_s",
        "stepped_model",
        "fuel_a_w",
        "fuel_b_w",
        "fuel_c1",
    ):
        if np.shape(getattr(c, name)) != (n,):
            raise ConfigError(f"length {np.shape(getattr(c, name))} != ({n},)", path=f"cvt.{name}")
    if np.any(c.speed_min_rad_s <= 0):
        raise ConfigError(
            "a CVT needs an engine idle speed above 0 (the fuel term P^2 / w^2 is the "
            "convex form only for w > 0)",
            path="combustion.idle_speed_rpm",
        )
    if np.any(c.speed_max_rad_s < c.speed_min_rad_s):
        raise ConfigError("speed_max below speed_min", path="cvt.speed_max_rad_s")


def define_cvt(m: Any, s_E: Any, tools: BuildTools, fuel_price: Any) -> None:
    """The parallel engine behind a CVT (module docstring) in ``convex.build.Model`` ``m``;
    replaces ``define_combustion``. ``tools``: build's ``masked_var``,
    ``quad_over_lin_epigraph`` and ``fuel_quadratic_kwh``; ``fuel_price``: the model's fuel
    price Parameter [EUR/100 km per kWh]."""
    masked_var = tools["masked_var"]
    quad_over_lin_epigraph = tools["quad_over_lin_epigraph"]
    fuel_quadratic = tools["fuel_quadratic_kwh"]
    p = m.problem
    eng, cvt = p.combustion, p.cvt
    assert eng is not None and cvt is not None
    check_cvt(p)
    if m.quad_mode == "cuts":
        raise ConfigError(
            "the CVT's fuel model is a cone per interval: use a conic solver",
            path="solver.backend",
            hint="backend: clarabel or ecos",
        )
    n = p.demand.n
    on = np.asarray(m.engine_on, bool)
    dt_h = m.dt_h
    stepped = np.asarray(cvt.stepped_model, bool)
    x_lo = cvt.x_of(cvt.speed_min_rad_s)
    x_hi = cvt.x_of(cvt.speed_max_rad_s)
    free_speed = on & ~stepped & (x_hi > x_lo * (1 + 1e-9))
    X_var, X_free, vi = masked_var(m, "cvt-X", free_speed)
    X: Any = X_free + _times(np.where(on & ~free_speed, x_lo, 0.0), s_E)
    if X_var is not None:
        m.constraints += [X_var >= _times(x_lo[vi], s_E), X_var <= _times(x_hi[vi], s_E)]
    m.expr["cvt-X"] = X

    P_on, P_crank, idx = masked_var(m, "combustion-P_crank", on)
    m.expr["combustion-P_crank"] = P_crank
    # rotational power of the engine side (eq. 4, 39 with E a state): (E_k - E_k-1) / dt_k
    e_unit = rotational_energy_unit_j(p)
    P_rot: Any = np.zeros(n)
    if e_unit > 0 and idx.size:
        shift = sp.diags([np.ones(n - 1)], [-1], shape=(n, n), format="csr")
        X_prev = shift @ X
        P_rot = cp.multiply(e_unit / KW / p.demand.dt_s, X - X_prev)
        P_rot = cp.multiply(on.astype(float), P_rot)
    m.expr["cvt-P_rot"] = P_rot
    P_in = P_crank - P_rot
    m.expr["combustion-P_Em"] = P_in
    m.expr["motor-P_Mm"] = m.expr["motor-P_Mm"] - P_in

    fuel_kwh: Any = 0.0
    if P_on is not None:
        st = stepped[idx]
        j_s = np.flatnonzero(st)  # positions in P_on
        j_f = np.flatnonzero(~st)
        m.constraints.append(P_on >= 0)
        if j_s.size:
            k = idx[j_s]
            m.constraints.append(P_on[j_s] <= _times(eng.power_max_w[k] / KW, s_E))
            fuel_kwh = fuel_kwh + float(np.sum(dt_h[k] * eng.fuel_c0_w[k] / KW)) * s_E
            # the shaft's power: the clutch's k times what it passes, plus the spin-up, which
            # does not pass it (Cvt.slip_factor); the model's coefficients are in the passed
            # power (c1 k, c2 k^2), so in the shaft's c1 and c2
            kf = cvt.slip()[k]
            P_sh = P_on[j_s]
            if isinstance(P_rot, cp.Expression):
                P_sh = P_sh - cp.multiply((kf - 1.0) / kf, P_rot[k])
                # a slipping clutch passes torque from the engine only: P_in = P_crank - P_rot
                # >= 0 there (with P_crank >= 0 the shaft's k P_in + P_rot is >= 0 too)
                slipping = np.flatnonzero(kf > 1.0)
                if slipping.size:
                    m.constraints.append(P_on[j_s][slipping] >= P_rot[k][slipping])
            fuel_kwh = fuel_kwh + (dt_h[k] * eng.fuel_c1[k]) @ P_sh
            c2 = eng.fuel_c2_per_w[k] * KW
            p_ref = eng.power_max_w[k] / KW
            fuel_kwh = fuel_kwh + fuel_quadratic(m, "cvt-stepped", P_sh, dt_h[k], c2, s_E, p_ref)
        if j_f.size:
            k = idx[j_f]
            P = P_on[j_f]
            Xk = X[k]
            rows, alpha, beta = chord_lines(cvt.limit_x, cvt.limit_w, x_lo[k], x_hi[k])
            m.constraints.append(
                P[rows] <= _times(alpha / KW, s_E) + cp.multiply(beta / KW, Xk[rows])
            )
            fuel_kwh = fuel_kwh + float(np.sum(dt_h[k] * cvt.fuel_a_w[k] / KW)) * s_E
            fuel_kwh = fuel_kwh + (dt_h[k] * cvt.fuel_b_w[k] / KW) @ Xk
            fuel_kwh = fuel_kwh + (dt_h[k] * cvt.fuel_c1[k]) @ P
            if cvt.fuel_g_per_w > 0:
                g = np.full(k.size, cvt.fuel_g_per_w * KW)
                p_ref = np.full(k.size, eng.rated_power_w / KW)
                fuel_kwh = fuel_kwh + fuel_quadratic(m, "cvt", P, dt_h[k], g, s_E, p_ref)
            if cvt.fuel_d_per_w > 0:
                T = cp.Variable(k.size, name="cvt-fuel_d")
                m.vars["cvt-fuel_d"] = T
                coef = np.full(k.size, cvt.fuel_d_per_w * KW)
                p_ref = np.full(k.size, eng.rated_power_w / KW)
                quad_over_lin_epigraph(m, "cvt", T, coef, P, Xk, p_ref=p_ref)
                fuel_kwh = fuel_kwh + dt_h[k] @ T
    m.expr["engine-fuel_kwh"] = fuel_kwh
    m.cost_terms["fuel"] = fuel_price * fuel_kwh


def engine_speed_rad_s(m: Any, scales: dict[str, float]) -> np.ndarray:
    """The solved engine speed per interval, 0 where off [rad/s]."""
    p = m.problem
    assert p.cvt is not None
    X = _value(m.expr["cvt-X"], p.demand.n)
    s = scales["combustion"]
    return np.sqrt(np.maximum(X / s, 0.0)) * p.cvt.speed_ref_rad_s * m.engine_on


def _value(e: Any, n: int) -> np.ndarray:
    v = e.value if isinstance(e, cp.Expression) else e
    return np.asarray(v, float) * np.ones(n)


def cvt_fuel_kwh(m: Any, scales: dict[str, float], traj: dict[str, np.ndarray]) -> float:
    """Fuel over the cycle [kWh] from the engine's own fuel map at the solved speeds and crank
    powers (the program used the convex fit; ``P_fuel_model_kw`` is that); adds the engine's
    trajectories [kW], [rpm] to ``traj``."""
    p = m.problem
    eng, cvt = p.combustion, p.cvt
    assert eng is not None and cvt is not None
    n = p.demand.n
    s = scales["combustion"]
    on = np.asarray(m.engine_on, bool)
    P = _value(m.expr["combustion-P_crank"], n) * KW  # [W]
    w = engine_speed_rad_s(m, scales)
    c0 = np.interp(w, cvt.map_speed_rad_s, cvt.map_c0_w)
    c1 = np.interp(w, cvt.map_speed_rad_s, cvt.map_c1)
    c2 = np.interp(w, cvt.map_speed_rad_s, cvt.map_c2_per_w)
    st = np.asarray(cvt.stepped_model, bool)
    c0 = np.where(st, eng.fuel_c0_w, c0)
    c1 = np.where(st, eng.fuel_c1, c1)
    c2 = np.where(st, eng.fuel_c2_per_w, c2)
    # a slipping clutch: the stepped model is in the power it passes, the spin-up does not
    # pass it (``Cvt.slip_factor``, as ``define_cvt`` prices it)
    kf = cvt.slip()
    P_rot = _value(m.expr["cvt-P_rot"], n) * KW
    P_f = np.where(st, P - (kf - 1.0) / kf * P_rot, P)  # the power the coefficients are in
    exact = np.where(on, c0 * s + c1 * P_f + c2 * P_f**2 / s, 0.0) / KW
    x = np.where(on, (w / cvt.speed_ref_rad_s) ** 2, 1.0)
    fit = (
        (cvt.fuel_a_w + cvt.fuel_b_w * x) * s
        + cvt.fuel_c1 * P
        + (cvt.fuel_g_per_w + cvt.fuel_d_per_w / x) * P**2 / s
    )
    model = np.where(on, np.where(st, exact * KW, fit), 0.0) / KW
    traj["engine_on"] = on.astype(float)
    traj["P_engine_mech_kw"] = P / KW
    traj["P_engine_rotational_kw"] = _value(m.expr["cvt-P_rot"], n)
    traj["P_cvt_in_kw"] = _value(m.expr["combustion-P_Em"], n)
    traj["engine_speed_rpm"] = w * 60.0 / (2.0 * np.pi)
    traj["cvt_ratio"] = np.where(
        on & (cvt.output_speed_rad_s > 0), w / np.maximum(cvt.output_speed_rad_s, 1e-9), np.nan
    )
    traj["P_fuel_kw"] = exact
    traj["P_fuel_model_kw"] = model
    return float(m.dt_h @ exact)
