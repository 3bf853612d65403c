"""The co-state of each buffer's energy balance in a solved convex model: what a joule of stored
energy is worth at the optimum, for an online controller tuned from it (ECMS, docs/ecms.md).

The builder (``convex.build.define_buffer``) writes the balance ``E[k+1] = E[k] - dt P_s[k]``
(eq. 11) in the buffer's energy unit (``build.energy_unit_j``) with the objective in EUR per
100 km. cvxpy's dual ``nu`` of an equality ``lhs == rhs`` is the fall of the optimal cost per
unit rise of ``rhs`` (``minimize x s.t. x == a`` has ``nu = -1``: checked in tests/test_ecms.py),
so the dual of the row at step k is the cost saved per unit of energy injected into the buffer
at step k: ``lambda_k = nu_k`` [EUR/100 km per energy unit], and

    lambda_k [EUR/J] = nu_k / energy_unit_j / (1e5 / distance_m)

and the dimensionless equivalence factor of ECMS (joules of fuel per joule drawn from storage)
is ``lambda_k`` over the fuel price per joule. Between the times where the energy window binds
the co-state is constant (Pontryagin: no explicit dependence of the cost on E); where the window
binds it jumps. The loss penalty of ``build`` (1e-3 EUR/kWh on relaxed losses) shifts it by
less than that price.
"""

from __future__ import annotations

from typing import Any

import cvxpy as cp
import numpy as np

from hevstudy.convex.build import Model, energy_unit_j


def energy_balance_constraint(m: Model, name: str) -> cp.Constraint | None:
    """The energy-update row ``E[1:] == E[:-1] - dt P_s`` of buffer ``name``: the one equality
    over both its energy and its internal-power variables (None if the model has none)."""
    e, p_s = m.vars.get(f"{name}-E"), m.vars.get(f"{name}-P_s")
    if e is None or p_s is None:
        return None
    want = {e.id, p_s.id}
    for c in m.constraints:
        if isinstance(c, cp.constraints.Equality) and want <= {v.id for v in c.variables()}:
            return c
    return None


def costate_eur_per_j(m: Model, name: str) -> np.ndarray | None:
    """Co-state ``lambda_k`` of buffer ``name``'s energy balance per interval [EUR/J] (module
    docstring); None before a solve or without the row."""
    c = energy_balance_constraint(m, name)
    if c is None or c.dual_value is None:
        return None
    b = next(b for b in m.problem.buffers if b.name == name)
    nu = np.asarray(c.dual_value, float).reshape(-1)
    return nu / energy_unit_j(b) / m.per_100km


def buffer_costates(m: Model) -> dict[str, dict[str, Any]]:
    """Per buffer: the co-state summarised for the record [EUR/J] and as an equivalence factor
    [J fuel per J stored] (``eur_per_j`` over the fuel price per joule): its time-weighted
    median over the driving intervals (``equivalence``: what ECMS uses), first value, minimum,
    maximum, and the share of driving time within 1 % of the median (1 where the energy window
    never binds). ``equivalence`` is None when the fuel is free."""
    p = m.problem
    eco = p.economy
    fuel_eur_per_j = eco.fuel_price_eur_per_l / eco.fuel_energy_j_per_l
    keep = p.demand.driving()
    dt = p.demand.dt_s
    out: dict[str, dict[str, Any]] = {}
    for b in p.buffers:
        lam = costate_eur_per_j(m, b.name)
        if lam is None or lam.size == 0:
            continue
        lam_d, w = (lam[keep], dt[keep]) if np.any(keep) else (lam, dt)
        order = np.argsort(lam_d)
        cum = np.cumsum(w[order])
        med = float(lam_d[order][int(np.searchsorted(cum, 0.5 * cum[-1]))])
        flat = float(w @ (np.abs(lam_d - med) <= 0.01 * abs(med)) / np.sum(w)) if med else 0.0
        out[b.name] = {
            "eur_per_j": med,
            "first_eur_per_j": float(lam[0]),
            "min_eur_per_j": float(np.min(lam)),
            "max_eur_per_j": float(np.max(lam)),
            "flat_share": flat,
            "fuel_eur_per_j": fuel_eur_per_j,
            # no fuel price (a study of electricity alone): no fuel to compare with
            "equivalence": med / fuel_eur_per_j if fuel_eur_per_j > 0 else None,
        }
    return out
