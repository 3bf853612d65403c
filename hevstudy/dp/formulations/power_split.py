"""The power-split topology (Toyota THS) as a DP, generated from the method-neutral model
(``powertrain.planetary.power_split_model``).

State: the battery's SOC (``electric.pack_transition``: the buffer's affine cell, its current
limits). Modes: engine off (0) and on (1); a start costs ``engine.start_penalty_g`` of fuel.
With ``engine.min_on_s`` / ``min_off_s`` each state carries a counter of the stages since the
last switch (``dp.engine.hold_problem``, as the series and parallel DPs): ``hold_stages(on) +
hold_stages(off)`` modes in all, 2 without a least time.
Controls, engine on: the engine's speed (``engine_speed_points`` from idle to its top speed)
times its torque (``engine_torque_points`` from 0 to its limit at that speed), one column
per pair; the planetary then sets the rest (``powertrain.planetary``):

* MG1 holds the sun: ``T_mg1 = -T_e S / (S + R)`` at the Willis speed
  ``w_s = (w_e (S + R) - w_r R) / S``;
* the ring gets ``T_e R / (S + R) w_r`` less the planetary's loss ``(1 - eta) P_e``; MG2
  gives the rest of the ring's demand (the wheel power through the final drive); where MG2
  cannot absorb a braking demand, the friction brake takes the rest;
* battery power = both machines' electrical powers (mechanical + loss map) + auxiliary load;
* infeasible where a machine exceeds its power, torque or speed limit.

Engine off: carrier at rest, MG1 spins at ``-w_r R / S`` without torque (its no-load loss),
MG2 carries the ring alone; while braking the off mode's columns regenerate 0..100 % of what
MG2 can take (the friction brake the rest), else every column is the one operating point.

The stage tables are built in numpy over (stage, mode, column) once; the DP engine's backward
pass (``dp.engine.solve``) does the rest. Stage cost: fuel in EUR (fuel price / energy per
litre); the final SOC at or above the initial one (charge-sustaining), boundary-line method.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hevstudy.dp import engine as dpe
from hevstudy.dp.engine import Modes, StageTables, TabulatedProblem
from hevstudy.dp.formulations import electric as E
from hevstudy.errors import ConfigError
from hevstudy.powertrain.planetary import (
    POINT_MG1,
    POINT_MG1_SPEED_OFF,
    POINT_MG2,
    POINT_MG2_OFF,
    PowerSplitModel,
    engine_grid,
    power_split_model,
)
from hevstudy.powertrain.planetary import stage_points as planetary_points
from hevstudy.results.solution import Solution
from hevstudy.schemas.solver_options import power_split_options as study_options

KW = 1e3

#: the planetary's reasons (``powertrain.planetary.POINT_*``, 1..4) as the DP's codes
REASON_MG1 = E.FIRST_FORMULATION_REASON + POINT_MG1 - 1
REASON_MG2 = E.FIRST_FORMULATION_REASON + POINT_MG2 - 1
REASON_MG1_SPEED_OFF = E.FIRST_FORMULATION_REASON + POINT_MG1_SPEED_OFF - 1
REASON_MG2_OFF = E.FIRST_FORMULATION_REASON + POINT_MG2_OFF - 1
REASON_NAMES = {
    REASON_MG1: "engine on: MG1 above its torque, power or speed limit at this operating point",
    REASON_MG2: "engine on: MG2 cannot give (or absorb) the rest of the ring's demand",
    REASON_MG1_SPEED_OFF: "engine off: MG1 would spin above its top speed (-w_ring R/S)",
    REASON_MG2_OFF: "engine off: demand above MG2's limit",
}

#: grid defaults (``solver.options`` of the power_split formulation)
ENGINE_SPEED_POINTS = 24
ENGINE_TORQUE_POINTS = 20


@dataclass(frozen=True)
class Built:
    """The tabulated problem and the operating points behind its columns (N, 2, n_u) [SI]."""

    model: PowerSplitModel
    problem: TabulatedProblem
    window: tuple[float, float]
    fuel_eur_per_j: float
    start_eur: float
    points: dict[str, np.ndarray]
    #: the counter of the least on/off times (None without one): ``problem``'s modes map to
    #: the base modes (0 off, 1 on) by ``held.base``
    held: dpe.HeldModes | None = None
    min_on_s: float = 0.0
    min_off_s: float = 0.0


def stage_points(m: PowerSplitModel, w_e: np.ndarray, t_e: np.ndarray) -> dict[str, np.ndarray]:
    """``powertrain.planetary.stage_points`` with its reasons as the DP's codes (``REASON_*``)."""
    pts = dict(planetary_points(m, w_e, t_e))
    r = pts["reason"]
    pts["reason"] = np.where(r > 0, r + (E.FIRST_FORMULATION_REASON - 1), 0).astype(np.int8)
    return pts


def build(
    m: PowerSplitModel,
    *,
    n_soc: int = 201,
    n_w: int = ENGINE_SPEED_POINTS,
    n_t: int = ENGINE_TORQUE_POINTS,
    soc_initial: float | None = None,
    fuel_density_kg_per_l: float = 0.745,
    start_penalty_g: float = 0.0,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
) -> Built:
    """The tabulated DP of a power-split model (module docstring); ``min_on_s`` and
    ``min_off_s`` [s] the engine's least on and off times."""
    w_e, t_e = engine_grid(m, n_w, n_t)
    pts = stage_points(m, w_e, t_e)
    eco = m.economy
    fuel_eur_per_j = eco.fuel_price_eur_per_l / eco.fuel_energy_j_per_l
    dt = np.asarray(m.demand.dt_s, float)
    reason = pts["reason"]
    cost = np.where(reason == 0, pts["P_fuel_w"] * dt[:, None, None] * fuel_eur_per_j, 0.0)
    drive = np.where(reason == 0, pts["P_battery_w"], 0.0)
    tables = StageTables(
        drive=drive,
        cost=cost,
        reason=reason,
        dt_s=dt,
        u=np.arange(w_e.size, dtype=float),
        reason_names=dict(REASON_NAMES),
    )
    b = m.buffer
    lo, hi = E.soc_window(b)
    if soc_initial is not None:
        x0 = float(soc_initial)
    elif b.initial_cell_energy_j is not None:
        x0 = float(E.soc_of_cell_energy(b, b.initial_cell_energy_j))
    else:
        x0 = 0.5 * (lo + hi)
    x0 = float(np.clip(x0, lo, hi))
    start_eur = start_penalty_g * eco.fuel_price_eur_per_l / (fuel_density_kg_per_l * 1e3)
    modes = Modes.free(("engine off", "engine on"), np.array([[0.0, start_eur], [0.0, 0.0]]))
    problem = TabulatedProblem(
        grid=dpe.StateGrid(lo, hi, int(n_soc)),
        tables=tables,
        transition=E.pack_transition(b, 1.0),
        x0=x0,
        modes=modes,
        mode0=0,
    )
    # the engine is on in base mode 1; the stage tables of every counter level are its mode's
    problem, held = dpe.hold_problem(problem, (False, True), min_on_s, min_off_s)
    return Built(
        m,
        problem,
        (x0, hi),
        fuel_eur_per_j,
        start_eur,
        pts,
        held,
        float(min_on_s),
        float(min_off_s),
    )


def brute_force(b: Built) -> tuple[float, list[tuple[int, int]]]:
    """The least cost [EUR] over every (mode, column) sequence of the stages, the battery's
    SOC simulated exactly (no grid), ending at or above the initial SOC and inside the window
    all along: the check of the DP on a short horizon (the number of sequences is
    (2 n_u) ^ N: keep N and the grid small). Returns (cost, [(mode, column), ...])."""
    p = b.problem
    if b.held is not None:
        raise ValueError("brute_force enumerates the two base modes: build without least times")
    tr = p.transition
    assert isinstance(tr, dpe.BatteryTransition)
    tb = p.tables
    n, _, n_u = tb.drive.shape
    lo, hi = p.grid.lo, p.grid.hi
    # the options of one stage: engine off or on, at a column
    opts = [(md, j) for md in (0, 1) for j in range(n_u)]
    cost = np.zeros(1)
    soc = np.full(1, p.x0)
    mode = np.zeros(1, int)
    seqs = np.zeros((1, 0), int)
    for k in range(n):
        new_cost, new_soc, new_mode, new_seq = [], [], [], []
        for i, (md, j) in enumerate(opts):
            c = tb.cost[k, md, j] + p.modes.switch_cost[mode, md]
            feasible = np.full(soc.shape, tb.reason[k, md, j] == 0)
            x1, ok = _battery_step(tr, soc, float(tb.drive[k, md, j]), float(tb.dt_s[k]))
            feasible &= ok & (x1 >= lo - 1e-12) & (x1 <= hi + 1e-12)
            new_cost.append(np.where(feasible, cost + c, np.inf))
            new_soc.append(x1)
            new_mode.append(np.full(soc.shape, md))
            new_seq.append(np.column_stack([seqs, np.full(soc.shape, i)]))
        cost = np.concatenate(new_cost)
        soc = np.concatenate(new_soc)
        mode = np.concatenate(new_mode)
        seqs = np.concatenate(new_seq)
        keep = np.isfinite(cost)
        cost, soc, mode, seqs = cost[keep], soc[keep], mode[keep], seqs[keep]
    end_ok = soc >= b.window[0] - 1e-12
    if not np.any(end_ok):
        return float("inf"), []
    best = int(np.flatnonzero(end_ok)[np.argmin(cost[end_ok])])
    return float(cost[best]), [opts[i] for i in seqs[best]]


def _battery_step(
    tr: dpe.BatteryTransition, soc: np.ndarray, p_w: float, dt_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """The engine's battery equation (``dp.engine.BatteryTransition``) on states ``soc``:
    (next SOC, feasible)."""
    voc = np.interp(soc, tr.soc, tr.voc_V)
    r = np.interp(soc, tr.soc, tr.r_dis_ohm if p_w > 0 else tr.r_chg_ohm)
    disc = voc * voc - 4.0 * r * p_w
    ok = disc >= 0
    ib = (voc - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * r)
    if p_w <= 0:
        ib = ib * tr.eta_chg
    ok &= (ib <= tr.i_max_dis_A + 1e-9) & (-ib <= tr.i_max_chg_A + 1e-9)
    return soc - ib * dt_s / tr.capacity_As, ok


def solve_built(b: Built, *, penalty_eur: float = 1e4) -> tuple[dpe.DPResult, dict[str, Any]]:
    """Solve the tables by the DP engine; (the engine's result, the record's figures)."""
    res = dpe.unhold(dpe.solve(b.problem, b.window, method="line", penalty=penalty_eur), b.held)
    m = b.model
    n = m.demand.n
    k = np.arange(n)
    md = np.asarray(res.mode[1:], int)
    j = np.asarray(res.u_index, int)
    traj = {name: arr[k, md, j] for name, arr in b.points.items() if name != "reason"}
    dt = np.asarray(m.demand.dt_s, float)
    fuel_j = float(dt @ traj["P_fuel_w"])
    eco = m.economy
    litres = fuel_j / eco.fuel_energy_j_per_l
    per100 = 1e5 / m.demand.distance_m
    starts = int(np.count_nonzero(np.diff(np.concatenate([[0], md])) > 0))
    figures = {
        "fuel_l_per_100km": litres * per100,
        "fuel_j": fuel_j,
        "engine_starts": starts,
        "engine_on_fraction": float(dt @ (md == 1)) / float(dt.sum()),
        "final_soc": float(res.x[-1]),
        "initial_soc": float(res.x[0]),
        "trajectories": traj,
        "mode": md,
    }
    return res, figures


def prepare_power_split_study(study: Any, cycle: Any, file: str | None = None) -> Built:
    """The tabulated problem of a power-split study, not solved (for ``validate``)."""
    opts = study_options(study)
    try:
        m = power_split_model(study, cycle)
        eng = study.components[m.names["engine"]]
        return build(
            m,
            n_soc=study.solver.soc_points,
            n_w=int(opts["engine_speed_points"]),
            n_t=int(opts["engine_torque_points"]),
            soc_initial=opts["soc_initial"],
            fuel_density_kg_per_l=float(study.prices.fuel_density_kg_per_l),
            start_penalty_g=float(eng.start_penalty_g),
            min_on_s=float(eng.min_on_s),
            min_off_s=float(eng.min_off_s),
        )
    except ConfigError as exc:
        raise exc.in_file(file) from None


def solve_power_split_study(study: Any, cycle: Any, file: str | None = None) -> Solution:
    """The fuel-optimal energy management of a power-split study by DP (module docstring)."""
    t0 = time.perf_counter()
    b = prepare_power_split_study(study, cycle, file)
    opts = study_options(study)
    res, fig = solve_built(b, penalty_eur=float(opts["penalty_eur"]))
    m = b.model
    d = m.demand
    per100 = 1e5 / d.distance_m
    op = fig["fuel_l_per_100km"] * m.economy.fuel_eur_per_l
    traj: dict[str, np.ndarray] = {
        "time_s": d.time_s.copy(),
        "speed_mps": d.speed_mps.copy(),
        "P_ring_demand_kw": m.ring_power_w / KW,
        "engine_on": fig["mode"].astype(float),
        "engine_speed_rpm": fig["trajectories"]["engine_speed_rad_s"] * 60 / (2 * np.pi),
        "mg1_speed_rpm": fig["trajectories"]["mg1_speed_rad_s"] * 60 / (2 * np.pi),
        "P_engine_kw": fig["trajectories"]["P_engine_w"] / KW,
        "P_mg1_mech_kw": fig["trajectories"]["P_mg1_mech_w"] / KW,
        "P_mg2_mech_kw": fig["trajectories"]["P_mg2_mech_w"] / KW,
        "P_battery_kw": fig["trajectories"]["P_battery_w"] / KW,
        "P_fuel_kw": fig["trajectories"]["P_fuel_w"] / KW,
        "soc_" + m.names["battery"]: np.asarray(res.x[:-1], float),  # states at the start
    }
    grid = b.problem
    extra: dict[str, Any] = {
        "topology": "power_split",
        "formulation": "power_split",
        "fuel_g": fig["fuel_j"]
        / m.economy.fuel_energy_j_per_l
        * float(study.prices.fuel_density_kg_per_l)
        * 1e3,
        "initial_soc": fig["initial_soc"],
        "final_soc": fig["final_soc"],
        # named by the buffer as every other record (a cycles entry, convex+dp's dp_check)
        f"initial_soc_{m.names['battery']}": fig["initial_soc"],
        f"final_soc_{m.names['battery']}": fig["final_soc"],
        "engine_starts": fig["engine_starts"],
        "engine_on_fraction": fig["engine_on_fraction"],
        "distance_m": d.distance_m,
        "vehicle_mass_kg": m.vehicle_mass_kg,
        "penalty_eur_per_100km": fig["engine_starts"] * b.start_eur * per100,
        "min_on_s": b.min_on_s,
        "min_off_s": b.min_off_s,
        "dp_grid": {
            "stages": int(d.n),
            "modes": int(grid.modes.n),
            "soc_points": int(grid.grid.n),
            "columns": int(grid.tables.u.size),
        },
        "dp_options": opts,
    }
    sizes: dict[str, dict[str, float]] = {name: {"scale": 1.0} for name in m.names.values()}
    for role in ("engine", "mg1", "mg2"):
        sizes[m.names[role]]["power_kw"] = float(study.components[m.names[role]].max_power_kw)
    bat = study.components[m.names["battery"]]
    sizes[m.names["battery"]]["cells"] = float(bat.n_cells)
    sizes[m.names["battery"]]["energy_kwh"] = (
        float(E.pack_energy_j(m.buffer, 1.0, 1.0) - E.pack_energy_j(m.buffer, 1.0, 0.0)) / 3.6e6
    )
    return Solution(
        method="dp",
        status=res.status,
        sizes=sizes,
        costs_eur_per_100km={"operational": op, "component": 0.0, "total": op},
        fuel_l_per_100km=fig["fuel_l_per_100km"],
        electricity_kwh_per_100km=0.0,
        solve_time_s=time.perf_counter() - t0,
        trajectories=traj,
        extra=extra,
        message=" ".join(res.notes),
    )


__all__ = [
    "REASON_NAMES",
    "Built",
    "brute_force",
    "build",
    "engine_grid",
    "prepare_power_split_study",
    "solve_built",
    "solve_power_split_study",
    "stage_points",
]
