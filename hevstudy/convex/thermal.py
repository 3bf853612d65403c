"""A buffer's pack temperature in the convex model: linear dynamics driven by its loss, a limit.

The convex paper's thermal extension ("Extensions: thermal states"): the lumped pack model of
``hevstudy.physics.thermal``, discretised exactly for a loss constant over each interval,
driven by the buffer's loss epigraph variable ``{buffer}-loss`` (``P_Bd``, eq. 18), with the
maximum temperature as a constraint at every sample. In the variable
``{buffer}-theta = s (T - T_amb)`` [K] (s the buffer's size factor) a pack of ``s`` nominal
packs (heat capacity ``s C``, thermal resistance ``R_th / s``) follows

``theta_k+1 = a_k theta_k + (1 - a_k) R_th L_k``,  ``a_k = exp(-dt_k / (R_th C))``,
``theta_0 = s (T_0 - T_amb)``,  ``theta_k <= s (T_max - T_amb)``,

affine in theta, L and s: the problem stays an SOCP for a free size too. It stays convex only
while the cell resistance does not depend on the temperature: ``R(T)`` would make the loss
``R(T) P_s^2 / D`` a product of two variables, so :func:`check_thermal` rejects a temperature
coefficient (the DP takes it). A larger loss only heats the pack, so the loss relaxation
stays tight under the limit.
"""

from __future__ import annotations

from typing import Any

import cvxpy as cp
import numpy as np

from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.physics.thermal import decay_factor
from hevstudy.powertrain.problem import Buffer, Problem

KW = 1e3  # W per kW


def check_thermal(problem: Problem) -> None:
    """ConfigError naming the field when a buffer's thermal model is outside the convex
    model: a temperature-dependent cell resistance."""
    for b in problem.buffers:
        th = b.thermal
        if th is not None and th.resistance_coefficient_per_k != 0.0:
            raise ConfigError(
                "a cell resistance that depends on the temperature makes the loss a product "
                "of two variables: the convex method needs it constant",
                path=f"components.{b.name}.thermal.resistance_temperature_coefficient_per_k",
                hint="set it to 0 for the convex method, or solve with method: dp",
            )


def define_thermal(m: Any, b: Buffer, s_B: Any) -> None:
    """Add buffer ``b``'s temperature ``{name}-theta`` [K] and its limit to model ``m``
    (``hevstudy.convex.build.Model``); nothing when ``b`` has no thermal model. Its loss
    ``{name}-loss`` [kW] must be defined (``build.define_buffer``)."""
    th = b.thermal
    if th is None:
        return
    nm = b.name
    dt = np.asarray(m.problem.demand.dt_s, float)
    n = dt.size
    L = m.vars[f"{nm}-loss"]  # [kW]
    a = decay_factor(dt, th.heat_capacity_j_per_k, th.thermal_resistance_k_per_w)
    theta = cp.Variable(n + 1, name=f"{nm}-theta")
    m.vars[f"{nm}-theta"] = theta
    gain = (1.0 - a) * th.thermal_resistance_k_per_w * KW  # [K per kW]
    m.constraints.append(theta[1:] == cp.multiply(a, theta[:-1]) + cp.multiply(gain, L))
    m.constraints.append(theta[0] == (th.initial_c - th.ambient_c) * s_B)
    m.constraints.append(theta[1:] <= (th.max_temperature_c - th.ambient_c) * s_B)
    m.expr[f"{nm}-thermal"] = th


def thermal_infeasible(exc: InfeasibleDesign, problem: Problem) -> InfeasibleDesign:
    """``exc`` with a note when a buffer has a temperature limit: the diagnosis (unserved
    power on the bus) relieves the buffers, so a shortfall it reports may be the limit's."""
    limits = [
        f"components.{b.name}.thermal.max_temperature_c = {b.thermal.max_temperature_c:g} C"
        for b in problem.buffers
        if b.thermal is not None
    ]
    if not limits:
        return exc
    return InfeasibleDesign(
        exc.message + "; with the temperature limit " + ", ".join(limits) + " the shortfall "
        "may be what the limit leaves the buffers (the diagnosis does not tell them apart)",
        hint="run the engine more (lower engine_on_thresholds_kw) or raise the limit"
        + (f"; {exc.hint}" if exc.hint else ""),
        shortfall_kw=getattr(exc, "shortfall_kw", None),
    )


__all__ = ["check_thermal", "define_thermal", "thermal_infeasible"]
