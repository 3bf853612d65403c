"""What every method's record says in the study's terms, from a solved ``Problem``.

Both methods solve the method-neutral model under its own component names (``motor``,
``engine``, ``charger``, the buffers'), possibly on merged standstill steps. The record a user
reads names the study's components, gives the charger on both sides, and is on the cycle's own
steps: :func:`study_record`, called by each method's adapter.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.powertrain.mission import expand_trajectories, merge_summary
from hevstudy.powertrain.problem import Problem
from hevstudy.results.solution import Solution


def charger_sizes(
    sizes: dict[str, dict[str, Any]],
    prob: Problem,
    name: str | None,
    trajectories: dict[str, np.ndarray] | None,
) -> dict[str, dict[str, Any]]:
    """The charger's size on both sides: ``power_kw`` is what it delivers to the vehicle (the
    model's limit), ``power_at_plug_kw`` what it draws from the grid at that power (over its
    efficiency); ``peak_power_used_kw`` the most it delivers in the solution [kW]. The convex
    paper gives charger powers without saying on which side (docs/convex.md)."""
    ch = prob.charger
    if ch is None or name is None or name not in sizes:
        return sizes
    size = dict(sizes[name])
    size["power_at_plug_kw"] = size["power_kw"] / ch.efficiency
    plug = (trajectories or {}).get("P_charger_plug_kw")
    if plug is not None and np.size(plug):
        size["peak_power_used_kw"] = float(np.max(plug)) * ch.efficiency
    return dict(sizes, **{name: size})


def study_record(
    sol: Solution,
    prob: Problem,
    names: dict[str, str],
    cycle: Cycle,
    merge_exact: bool | None = None,
) -> Solution:
    """``sol`` with sizes under the study's component names (``names``: model name -> study
    name), the charger on both sides, and, where the solve ran on merged standstill steps,
    trajectories on the cycle's own steps and ``standstill_merge`` in ``extra`` (with
    ``exact`` when ``merge_exact`` is given)."""
    sizes = {names.get(k, k): v for k, v in sol.sizes.items()}
    sizes = charger_sizes(sizes, prob, names.get("charger"), sol.trajectories)
    extra = dict(sol.extra)
    traj = sol.trajectories
    merge = merge_summary(cycle)
    if merge is not None:
        if merge_exact is not None:
            merge["exact"] = merge_exact
        final = {k[len("final_soc_") :]: v for k, v in extra.items() if k.startswith("final_soc_")}
        traj = expand_trajectories(traj, cycle, final) if traj else {}
        extra["standstill_merge"] = merge
    return replace(sol, sizes=sizes, trajectories=traj, extra=extra)
