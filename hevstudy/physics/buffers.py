"""Cell equations of electric buffers (battery, supercapacitor): OCV affine in charge, series R.

One model covers both (convex paper, eq. 12-22): a cell is an open-circuit voltage
``u = u0 + q / C`` in series with a resistance R. ``u0 = 0`` gives a supercapacitor,
``C = inf`` a battery with constant OCV. A pack of ``s n0`` cells stores
``E = s n0 (u0 q + q^2 / (2C))`` and dissipates ``R P_s^2 / (s n0 u0^2 + 2E/C)``.
Arrays in, arrays out; SI units throughout.

References
----------
Egardt, Murgovski, Pourabdollah, Johannesson, "Electromobility studies based on convex
optimization", IEEE Control Systems Magazine, 2014, eq. (12)-(22).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt


def _inv_c(capacitance_f: float) -> float:
    return 0.0 if np.isinf(capacitance_f) else 1.0 / capacitance_f


def open_circuit_voltage(charge_c: npt.ArrayLike, u0_v: float, capacitance_f: float) -> np.ndarray:
    """Cell OCV ``u = u0 + q / C`` [V] (eq. 12); ``charge_c`` is q [C], 0 at u = u0."""
    return u0_v + np.asarray(charge_c, dtype=float) * _inv_c(capacitance_f)


def cell_energy_from_charge(
    charge_c: npt.ArrayLike, u0_v: float, capacitance_f: float
) -> np.ndarray:
    """Energy stored in one cell, ``u0 q + q^2 / (2C)`` [J] (eq. 14 per cell)."""
    q = np.asarray(charge_c, dtype=float)
    return u0_v * q + 0.5 * q * q * _inv_c(capacitance_f)


def cell_energy_from_voltage(
    voltage_v: npt.ArrayLike, u0_v: float, capacitance_f: float
) -> np.ndarray:
    """Energy stored in one cell at OCV u, ``C (u^2 - u0^2) / 2`` [J] (eq. 14); needs finite C."""
    if np.isinf(capacitance_f):
        raise ValueError("with constant OCV (C = inf) the energy is not a function of the voltage")
    u = np.asarray(voltage_v, dtype=float)
    return 0.5 * capacitance_f * (u * u - u0_v * u0_v)


def charge_from_cell_energy(
    energy_j: npt.ArrayLike, u0_v: float, capacitance_f: float
) -> np.ndarray:
    """Inverse of ``cell_energy_from_charge``: q >= 0 [C] from the cell energy [J]."""
    e = np.asarray(energy_j, dtype=float)
    if np.isinf(capacitance_f):
        return e / u0_v
    return capacitance_f * (np.sqrt(u0_v * u0_v + 2.0 * np.maximum(e, 0.0) / capacitance_f) - u0_v)


def voltage_from_cell_energy(
    energy_j: npt.ArrayLike, u0_v: float, capacitance_f: float
) -> np.ndarray:
    """Cell OCV [V] from the cell energy [J]: ``sqrt(u0^2 + 2 e / C)``."""
    e = np.asarray(energy_j, dtype=float)
    return np.sqrt(u0_v * u0_v + 2.0 * np.maximum(e, 0.0) * _inv_c(capacitance_f))


def loss_denominator_v2(
    energy_j: np.ndarray, scale: float, n_cells: float, u0_v: float, capacitance_f: float
) -> np.ndarray:
    """``s n0 u0^2 + 2 E / C`` [V^2], the denominator of the dissipation (eq. 18).

    It equals ``s n0 u^2``: the number of cells times the squared OCV of each.
    """
    return scale * n_cells * u0_v * u0_v + 2.0 * np.asarray(energy_j, dtype=float) * _inv_c(
        capacitance_f
    )


def dissipation_w(
    internal_power_w: np.ndarray,
    energy_j: np.ndarray,
    *,
    scale: float,
    n_cells: float,
    u0_v: float,
    capacitance_f: float,
    resistance_ohm: float,
) -> np.ndarray:
    """Pack dissipation ``R P_s^2 / (s n0 u0^2 + 2E/C)`` [W] (eq. 16, 18).

    Parameters
    ----------
    internal_power_w : P_Bs, power drawn from the stored energy, positive discharging [W].
    energy_j : pack energy E_B [J].
    scale : s_B [-]; n_cells : n0 cells of the nominal pack [-].
    u0_v [V], capacitance_f [F] (inf for constant OCV), resistance_ohm : cell R [Ohm].
    """
    p = np.asarray(internal_power_w, dtype=float)
    d = loss_denominator_v2(energy_j, scale, n_cells, u0_v, capacitance_f)
    return resistance_ohm * p * p / d


def internal_from_terminal_power(
    terminal_power_w: np.ndarray,
    energy_j: np.ndarray,
    *,
    scale: float,
    n_cells: float,
    u0_v: float,
    capacitance_f: float,
    resistance_ohm: float,
) -> np.ndarray:
    """P_s from the net terminal power ``P_t = P_s - R P_s^2 / D`` (eq. 10 without charging) [W].

    The physical root is ``P_s = D (1 - sqrt(1 - 4 R P_t / D)) / (2 R)``; NaN where the
    terminal power exceeds the pack's maximum ``D / (4R)``.
    """
    pt = np.asarray(terminal_power_w, dtype=float)
    d = loss_denominator_v2(energy_j, scale, n_cells, u0_v, capacitance_f)
    if resistance_ohm == 0:
        return pt.copy()
    disc = 1.0 - 4.0 * resistance_ohm * pt / d
    with np.errstate(invalid="ignore"):
        root = np.sqrt(disc)
    # 2 P_t / (1 + root) is the same root, written without cancellation for small P_t.
    return np.where(disc >= 0, 2.0 * pt / (1.0 + root), np.nan)


def cell_current_a(
    internal_power_w: np.ndarray,
    energy_j: np.ndarray,
    *,
    scale: float,
    n_cells: float,
    u0_v: float,
    capacitance_f: float,
) -> np.ndarray:
    """Cell current ``i = P_s / (s n0 u)`` [A], positive discharging (eq. 15)."""
    e_cell = np.asarray(energy_j, dtype=float) / (scale * n_cells)
    u = voltage_from_cell_energy(e_cell, u0_v, capacitance_f)
    return np.asarray(internal_power_w, dtype=float) / (scale * n_cells * u)


def max_dissipation_w(scale: float, n_cells: float, resistance_ohm: float, i_max_a: float) -> float:
    """Symmetric current limit as a dissipation bound, ``s n0 R i_max^2`` [W] (eq. 19)."""
    return scale * n_cells * resistance_ohm * i_max_a * i_max_a


def power_limits_from_current_w(
    energy_j: np.ndarray,
    *,
    scale: float,
    n_cells: float,
    u0_v: float,
    capacitance_f: float,
    i_min_a: float,
    i_max_a: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Internal power limits of the asymmetric current limit (eq. 22) [W].

    ``n0 i sqrt(s (2E/(n0 C) + s u0^2))`` for i = i_min (< 0, charging) and i = i_max.
    """
    g = np.sqrt(
        scale
        * (
            2.0 * np.asarray(energy_j, dtype=float) * _inv_c(capacitance_f) / n_cells
            + scale * u0_v**2
        )
    )
    return n_cells * i_min_a * g, n_cells * i_max_a * g


#: a step over which a cell's OCV can move by more than this share of itself (``ocv_step_share``)
#: needs the step's OCV change in its update: the convex method takes such a step's loss at its
#: mid-point energy, the one-buffer DP warns (its kernel takes the stage's start) [-]
OCV_STEP_SHARE = 1e-3


def ocv_step_share(
    dt_s: npt.ArrayLike,
    current_a: float,
    u0_v: float,
    capacitance_f: float,
    energy_min_j: float,
) -> np.ndarray:
    """Largest relative change of a cell's OCV over steps of ``dt_s`` at ``current_a`` [-]:
    ``i dt / (C u_min)``, ``u_min`` the OCV at the cell energy ``energy_min_j`` (the bottom of
    the window, ``u^2 = u0^2 + 2 E / C``); 0 for a constant OCV (C = inf), inf for an
    unlimited current. The city bus's Saft cell (270,000 F, 150 A): 1.6e-4 per 1 s; its
    supercapacitor (2000 F, 400 A, from 1.35 V): 0.15."""
    dt = np.asarray(dt_s, float)
    if np.isinf(capacitance_f):
        return np.zeros_like(dt)
    u_min = float(voltage_from_cell_energy(energy_min_j, u0_v, capacitance_f))
    if not np.isfinite(current_a) or u_min <= 0:
        return np.full_like(dt, np.inf)
    return current_a * dt / (capacitance_f * u_min)


#: the exact replay's sub-step: at most this share of the cell's OCV moves in one RK4 sub-step
#: [-] (RK4's error is then of order 1e-10 of the step's charge)
REPLAY_OCV_SUBSTEP = 1e-2


def _constant_power_current(q: float, p: float, u0: float, inv_c: float, r: float) -> float:
    """The cell current at charge ``q`` [C] delivering terminal power ``p`` [W] [A] (NaN past
    the cell's largest power): the root ``i = (u - sqrt(u^2 - 4 R p)) / (2R)`` of
    ``p = u i - R i^2``, ``u = u0 + q / C``, written ``2p / (u + sqrt(...))`` (no cancellation
    at small p; ``p / u`` at R = 0)."""
    u = u0 + q * inv_c
    disc = u * u - 4.0 * r * p
    if not disc >= 0.0 or u + math.sqrt(disc) <= 0.0:
        return math.nan
    return 2.0 * p / (u + math.sqrt(disc))


def replay_constant_power(
    charge0_c: float,
    terminal_power_w: npt.ArrayLike,
    dt_s: npt.ArrayLike,
    *,
    u0_v: float,
    capacitance_f: float,
    resistance_ohm: float,
) -> dict[str, np.ndarray]:
    """Replay a cell at a constant terminal power per step with the exact cell equation.

    Over step k the cell delivers ``terminal_power_w[k]`` [W] (positive discharging) for
    ``dt_s[k]`` [s]; its current follows from ``p = u i - R i^2`` at the charge of each instant
    (``u = u0 + q / C``, eq. 12), and its charge from ``dq/dt = -i``, integrated by RK4 on
    sub-steps over which the OCV moves by at most ``REPLAY_OCV_SUBSTEP``. This is the cell
    itself, with none of a solver's conventions (no energy at a step's start or mid-point, no
    loss form): a method-neutral check of a schedule of powers.

    Returns ``charge_c`` at the n + 1 samples [C] and, per step, the largest
    (``current_max_a``) and smallest (``current_min_a``) current over the step [A]; a step the
    cell cannot deliver (the power beyond ``u^2 / 4R`` at some instant) is NaN from there on.
    """
    p = np.asarray(terminal_power_w, float).ravel()
    dt = np.broadcast_to(np.asarray(dt_s, float), p.shape)
    n = p.size
    inv_c = _inv_c(capacitance_f)
    r = float(resistance_ohm)
    u0 = float(u0_v)
    q_out = np.full(n + 1, np.nan)
    i_hi = np.full(n, np.nan)
    i_lo = np.full(n, np.nan)
    q = float(charge0_c)
    q_out[0] = q
    for k in range(n):
        pk, h_all = float(p[k]), float(dt[k])
        i0 = _constant_power_current(q, pk, u0, inv_c, r)
        if not math.isfinite(i0):
            break
        u = u0 + q * inv_c
        move = abs(i0) * h_all * inv_c / u if u > 0 else math.inf
        m = int(min(max(math.ceil(move / REPLAY_OCV_SUBSTEP), 1), 100_000))
        h = h_all / m
        lo = hi = i0
        for _ in range(m):
            k1 = _constant_power_current(q, pk, u0, inv_c, r)
            k2 = _constant_power_current(q - 0.5 * h * k1, pk, u0, inv_c, r)
            k3 = _constant_power_current(q - 0.5 * h * k2, pk, u0, inv_c, r)
            k4 = _constant_power_current(q - h * k3, pk, u0, inv_c, r)
            q -= h * (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0
            i_end = _constant_power_current(q, pk, u0, inv_c, r)
            lo, hi = min(lo, k1, i_end), max(hi, k1, i_end)
        if not (math.isfinite(q) and math.isfinite(lo) and math.isfinite(hi)):
            break
        q_out[k + 1], i_hi[k], i_lo[k] = q, hi, lo
    return {"charge_c": q_out, "current_max_a": i_hi, "current_min_a": i_lo}
