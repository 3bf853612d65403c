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
from hevstudy.physics.thermal import pack_parameters, temperature_trajectory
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
    return on_cycle_steps(replace(sol, sizes=sizes), cycle, merge_exact)


def on_cycle_steps(sol: Solution, cycle: Cycle, merge_exact: bool | None = None) -> Solution:
    """``sol``, solved on ``cycle``, with its trajectories on the cycle's own steps where the
    solve ran on merged standstill steps (``powertrain.mission.expand_trajectories``, each
    buffer's SOC to its ``final_soc_<buffer>``) and ``standstill_merge`` in ``extra`` (with
    ``exact`` when ``merge_exact`` is given); ``sol`` itself when nothing was merged."""
    merge = merge_summary(cycle)
    if merge is None:
        return sol
    if merge_exact is not None:
        merge["exact"] = merge_exact
    extra = dict(sol.extra)
    final = {k[len("final_soc_") :]: v for k, v in extra.items() if k.startswith("final_soc_")}
    traj = expand_trajectories(sol.trajectories, cycle, final) if sol.trajectories else {}
    extra["standstill_merge"] = merge
    return replace(sol, trajectories=traj, extra=extra)


def thermal_record(
    sol: Solution,
    prob: Problem,
    cycle: Cycle,
    temperatures_c: dict[str, np.ndarray] | None = None,
) -> Solution:
    """``sol`` with each thermal buffer's pack temperature (docs/results.md): the trajectory
    column ``temperature_c_<buffer>`` (at each step's start) and in ``extra``
    ``max_temperature_c_<buffer>`` (the highest reached), ``final_temperature_c_<buffer>`` and
    ``temperature_limit_c_<buffer>`` [C].

    ``temperatures_c`` gives a method's own temperature at the samples of ``cycle`` (the DP's
    state; interpolated in time onto the record's steps where they differ, within a merged
    standstill step); omitted, it is integrated exactly
    (``physics.thermal``) from the solved loss ``P_<buffer>_loss_kw`` on the record's steps,
    constant over each (a merged standstill step's loss on each of its original steps:
    the exact step composes, so the merged step's ends are reproduced).
    """
    traj = dict(sol.trajectories)
    extra = dict(sol.extra)
    done = False
    for b in prob.buffers:
        th = b.thermal
        loss_col = f"P_{b.name}_loss_kw"
        if th is None or "time_s" not in traj:
            continue
        given = None if temperatures_c is None else temperatures_c.get(b.name)
        if given is not None:
            T = np.asarray(given, float)
            t = np.asarray(traj["time_s"], float)
            if T.size != t.size + 1:  # solved on merged steps: onto the record's own steps
                T = np.interp(np.append(t, cycle.time_s[-1]), cycle.time_s, T)
        elif loss_col in traj:
            t = np.asarray(traj["time_s"], float)
            dt = np.diff(np.append(t, float(cycle.time_s[-1])))
            s = float(sol.sizes.get(b.name, {}).get("scale", b.scale.lower))
            C, R = pack_parameters(th.heat_capacity_j_per_k, th.thermal_resistance_k_per_w, s)
            loss_w = np.asarray(traj[loss_col], float) * 1e3
            T = temperature_trajectory(loss_w, dt, C, R, th.ambient_c, th.initial_c)
        else:
            continue
        traj[f"temperature_c_{b.name}"] = T[:-1]
        extra[f"max_temperature_c_{b.name}"] = float(np.max(T))
        extra[f"final_temperature_c_{b.name}"] = float(T[-1])
        extra[f"temperature_limit_c_{b.name}"] = th.max_temperature_c
        done = True
    return replace(sol, trajectories=traj, extra=extra) if done else sol
