"""Lumped thermal model of a buffer pack: one heat capacity cooled to a constant ambient.

``C dT/dt = P_loss(t) - (T - T_amb) / R_th`` with C the pack's heat capacity [J/K], R_th its
thermal resistance to the ambient [K/W] and P_loss the cells' resistive dissipation [W]
(the convex paper's ``P_Bd``). For a loss constant over a step of length dt the solution is
exact in closed form (:func:`temperature_step`):

``T(t0 + dt) = T_ss + (T(t0) - T_ss) exp(-dt / tau)``, ``T_ss = T_amb + R_th P_loss``,
``tau = R_th C``,

affine in ``T(t0)`` and in ``P_loss``, for any dt (a merged standstill step of minutes as a
1 s driving step). Within such a step T moves monotonically towards ``T_ss``, so its largest
value over the step is at one of the step's ends: a limit that holds at the samples holds
throughout.

A pack of ``s`` times the nominal cells has ``s C`` and ``R_th / s`` (:func:`pack_parameters`):
the same time constant, and ``s (T - T_amb)`` obeys the nominal pack's equation driven by the
whole pack's loss, which keeps the convex model linear in a free size. Arrays in, arrays out,
SI units (temperatures in degrees Celsius: only differences enter the dynamics).

References
----------
Egardt, Murgovski, Pourabdollah, Johannesson, "Electromobility studies based on convex
optimization", IEEE Control Systems Magazine, 2014, "Extensions: thermal states".
Murgovski, Johannesson, Grauers, Sjoberg, "Dimensioning and control of a thermally constrained
double buffer plug-in HEV powertrain", 51st IEEE CDC, 2012 (the paper's [35]).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def pack_parameters(
    heat_capacity_j_per_k: float, thermal_resistance_k_per_w: float, scale: float
) -> tuple[float, float]:
    """(heat capacity [J/K], thermal resistance [K/W]) of a pack of ``scale`` [-] times the
    nominal pack's cells: ``s C`` and ``R_th / s``."""
    return heat_capacity_j_per_k * scale, thermal_resistance_k_per_w / scale


def decay_factor(
    dt_s: npt.ArrayLike, heat_capacity_j_per_k: float, thermal_resistance_k_per_w: float
) -> np.ndarray:
    """``exp(-dt / (R_th C))`` [-], the share of the temperature rise above steady state left
    after a step of ``dt_s`` [s]."""
    tau = heat_capacity_j_per_k * thermal_resistance_k_per_w
    return np.exp(-np.asarray(dt_s, dtype=float) / tau)


def temperature_step(
    temperature_c: npt.ArrayLike,
    loss_w: npt.ArrayLike,
    dt_s: npt.ArrayLike,
    heat_capacity_j_per_k: float,
    thermal_resistance_k_per_w: float,
    ambient_c: float,
) -> np.ndarray:
    """Pack temperature after a step of ``dt_s`` [s] at constant loss ``loss_w`` [W], exact.

    ``T_ss + (T - T_ss) exp(-dt / (R_th C))`` with ``T_ss = T_amb + R_th P_loss`` [C]; the
    arguments broadcast (a DP evaluates a grid of temperatures against a grid of losses).
    """
    T = np.asarray(temperature_c, dtype=float)
    a = decay_factor(dt_s, heat_capacity_j_per_k, thermal_resistance_k_per_w)
    t_ss = ambient_c + thermal_resistance_k_per_w * np.asarray(loss_w, dtype=float)
    return t_ss + (T - t_ss) * a


def temperature_step_explicit(
    temperature_c: npt.ArrayLike,
    loss_w: npt.ArrayLike,
    dt_s: npt.ArrayLike,
    heat_capacity_j_per_k: float,
    thermal_resistance_k_per_w: float,
    ambient_c: float,
) -> np.ndarray:
    """Forward-Euler step ``T + dt / C (P_loss - (T - T_amb) / R_th)`` [C].

    First-order accurate, and unstable for ``dt > 2 R_th C``; hevstudy integrates with
    :func:`temperature_step`. Kept to show the error the exact step avoids (tests).
    """
    T = np.asarray(temperature_c, dtype=float)
    P = np.asarray(loss_w, dtype=float)
    dt = np.asarray(dt_s, dtype=float)
    return T + dt / heat_capacity_j_per_k * (P - (T - ambient_c) / thermal_resistance_k_per_w)


def temperature_trajectory(
    loss_w: npt.ArrayLike,
    dt_s: npt.ArrayLike,
    heat_capacity_j_per_k: float,
    thermal_resistance_k_per_w: float,
    ambient_c: float,
    initial_c: float,
) -> np.ndarray:
    """Pack temperature at the N + 1 step ends [C] for a loss constant on each of the N steps.

    ``loss_w`` [W] and ``dt_s`` [s] have length N. Written as the linear recursion
    ``T_k+1 = a_k T_k + (1 - a_k) T_ss,k`` (exact per step); a sequential sum, for
    post-processing.
    """
    P = np.asarray(loss_w, dtype=float)
    dt = np.broadcast_to(np.asarray(dt_s, dtype=float), P.shape)
    a = decay_factor(dt, heat_capacity_j_per_k, thermal_resistance_k_per_w)
    b = (1.0 - a) * (ambient_c + thermal_resistance_k_per_w * P)
    T = np.empty(P.size + 1)
    T[0] = initial_c
    for k in range(P.size):
        T[k + 1] = a[k] * T[k] + b[k]
    return T


def resistance_factor(
    temperature_c: npt.ArrayLike, coefficient_per_k: float, reference_c: float
) -> np.ndarray:
    """``R(T) / R(T_ref) = 1 + alpha (T - T_ref)`` [-] (alpha [1/K], temperatures [C])."""
    return 1.0 + coefficient_per_k * (np.asarray(temperature_c, dtype=float) - reference_c)


__all__ = [
    "decay_factor",
    "pack_parameters",
    "resistance_factor",
    "temperature_step",
    "temperature_step_explicit",
    "temperature_trajectory",
]
