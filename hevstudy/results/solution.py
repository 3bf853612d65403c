"""The one result type both solvers return (DESIGN.md: Solution), and its results.json record."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Solution:
    """Outcome of one job, from either solver.

    Attributes
    ----------
    method : "convex" or "dp".
    status : "optimal", "optimal_inaccurate" (the solver's accuracy warning: a success only
        when the study opts in with ``solver.accept_inaccurate``, then ``extra`` holds
        ``accept_inaccurate: true``), "inexact" (convex: the forward simulation of the solved
        powers disagrees with the solution), "infeasible", "failed", ... (``is_success``).
    sizes : per component name (``battery``, ``motor``, ...), a dict with at least ``scale`` [-]
        and physical sizes such as ``energy_kwh`` [kWh], ``power_kw`` [kW], ``cells`` [-].
    costs_eur_per_100km : ``operational``, ``component``, ``total`` [EUR/100 km]; None if not
        computed (a DP fuel-only study).
    fuel_l_per_100km : fuel consumption [L/100 km].
    electricity_kwh_per_100km : grid electricity drawn (at the plug) [kWh/100 km].
    max_relative_slack : convex only: largest relative gap of any relaxed equality [-].
    solve_time_s : wall time of the solve [s].
    trajectories : equal-length 1-D arrays by column name with the unit as suffix
        (``time_s``, ``soc_battery``, ``P_motor_mech_kw``, ...); written as CSV.
    extra : method-specific scalars and small tables (``fuel_g``, ``final_soc``,
        ``gear_shifts``, ``engine_starts``, slack per constraint, threshold search, ...);
        must be JSON-serialisable.
    message : a human-readable note (why infeasible, solver remarks).
    """

    method: str
    status: str
    sizes: dict[str, dict[str, float]] = field(default_factory=dict)
    costs_eur_per_100km: dict[str, float] | None = None
    fuel_l_per_100km: float | None = None
    electricity_kwh_per_100km: float | None = None
    max_relative_slack: float | None = None
    solve_time_s: float = 0.0
    trajectories: dict[str, np.ndarray] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)
    message: str = ""

    @property
    def ok(self) -> bool:
        """A usable result (``is_success``)."""
        return is_success(self.status, bool(self.extra.get("accept_inaccurate")))

    def record(self, *, job_id: str, name: str, params: dict[str, Any]) -> dict[str, Any]:
        """The JSON record of this solution in ``results.json`` (docs/results.md)."""
        rec: dict[str, Any] = {
            "id": job_id,
            "name": name,
            "method": self.method,
            "status": self.status,
            "params": params,
            "sizes": self.sizes,
            "costs_eur_per_100km": self.costs_eur_per_100km,
            "fuel_l_per_100km": self.fuel_l_per_100km,
            "electricity_kwh_per_100km": self.electricity_kwh_per_100km,
            "max_relative_slack": self.max_relative_slack,
            "solve_time_s": self.solve_time_s,
            "message": self.message,
        }
        for key, value in self.extra.items():
            rec.setdefault(key, value)
        return jsonable(rec)


#: the one status that is a success whatever the study says
OPTIMAL = "optimal"


def is_success(status: str, accept_inaccurate: bool = False) -> bool:
    """True for a usable result: ``optimal``, or ``optimal_inaccurate`` when the study opted in
    (``solver.accept_inaccurate: true``). Everything else counts as failed in reports and in
    the exit code of ``hevstudy run``."""
    return status == OPTIMAL or (bool(accept_inaccurate) and status == "optimal_inaccurate")


def record_ok(rec: dict[str, Any]) -> bool:
    """``is_success`` of a results.json record (its ``status`` and ``accept_inaccurate``)."""
    return is_success(str(rec.get("status")), bool(rec.get("accept_inaccurate")))


def jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays and non-finite floats into plain JSON values."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    return obj
