"""The conventional car as a DP over its gears, generated from the method-neutral model.

Engine and stepped gearbox only (``powertrain.model.conventional_problem``: the parallel
car's engine, gearbox, road load and gear schedule, without motor and battery). With no
energy store there is no SOC state: the engine gives exactly the gearbox-input demand, and
its state is fixed by the model's rule (``conventional_engine_on``: on while the car moves,
off at a stop with stop-start, off while parked). What is left to decide is the gear: the
DP is a shortest path over the gears, state = the gear engaged on an interval, stage cost
the fuel of the engine in that gear (``engine_in_gear``, the parallel DP's engine: clutch
slip below idle, infeasible above its power limit or its top speed), transition cost the
gearbox's ``shift_penalty_g`` (priced with the fuel price and density, as the parallel DP's),
shifts to an adjacent gear per stage (the parallel DP's default; ``gear_tables(shifts="free")``
allows any gear, not yet a study option: ``solver.options`` of a conventional study are read
as the series formulation's by the schema). Engine starts are fixed by the rule: their penalty is a
constant, reported apart.

The same tables give the rule-based baseline: the gearbox's hysteresis schedule
(``powertrain.model.parallel_gears``, upshift/downshift speeds) replayed forward with a
kick-down where its gear cannot carry the demand (``kickdown``), reported as ``rule_based``
beside the DP's optimum. Where no kick-down is needed its fuel is the convex method's on that
schedule at the same engine size (the convex program of a conventional car has no freedom but
the engine's size; with it free the convex sizes the engine to the hysteresis schedule).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.powertrain.model import (
    conventional_problem,
    engine_in_gear,
    gear_ratios,
    one_component,
    parallel_gears,
)
from hevstudy.powertrain.problem import Problem
from hevstudy.powertrain.select import one_of_type
from hevstudy.results.solution import Solution

KW = 1e3
J_PER_KWH = 3.6e6


@dataclass(frozen=True)
class GearTables:
    """The conventional DP's tables at the fixed engine size.

    problem : the model on the gear rule's schedule (``conventional_problem``).
    names : model names -> the study's component names.
    scales : the fixed sizes by model name [-].
    schedule_gear : the rule's gear per interval (1-based) [-], (N,).
    engine_on : the engine state per interval [-], (N,).
    engine_w : the engine's output power where on, the gearbox-input demand [W], (N,).
    fuel_w : fuel power in gear g + 1 on interval k [W], (G, N); ``inf`` where infeasible.
    reason : why a gear cannot carry interval k ("" where it can), (G, N).
    shift_eur, start_eur : price of one shift / one engine start [EUR].
    fuel_eur_per_j : fuel price per joule of fuel energy [EUR/J].
    adjacent : True when a stage may shift by one gear only.
    """

    problem: Problem
    names: dict[str, str]
    scales: dict[str, float]
    schedule_gear: np.ndarray
    engine_on: np.ndarray
    engine_w: np.ndarray
    fuel_w: np.ndarray
    reason: np.ndarray
    shift_eur: float
    start_eur: float
    fuel_eur_per_j: float
    adjacent: bool = True

    @property
    def n_gears(self) -> int:
        return int(self.fuel_w.shape[0])

    def stage_cost_eur(self) -> np.ndarray:
        """Fuel cost of gear g + 1 on interval k [EUR], (G, N); ``inf`` where infeasible."""
        dt = self.problem.demand.dt_s
        return self.fuel_w * dt[None, :] * self.fuel_eur_per_j

    def transition_eur(self) -> np.ndarray:
        """Cost of engaging gear j + 1 after gear i + 1 [EUR], (G, G); ``inf`` where the
        shift is not allowed in one stage."""
        g = np.arange(self.n_gears)
        dist = np.abs(g[:, None] - g[None, :])
        cost = np.where(dist > 0, self.shift_eur, 0.0)
        return np.where(dist <= 1, cost, np.inf) if self.adjacent else cost


def gear_tables(
    study: Any, cycle: Any, *, shifts: str = "adjacent", file: str | None = None
) -> GearTables:
    """The tables of a conventional study at its fixed engine size (module docstring)."""
    try:
        prob, names = conventional_problem(study, cycle)
        scales = prob.fixed_scales("the DP optimises", names)
        _, gb = one_of_type(study, "gearbox", required=False)
        _, eng = one_component(study, "engine")
    except ConfigError as exc:
        raise exc.in_file(file) from None
    if shifts not in ("adjacent", "free"):
        raise ConfigError(
            f"shifts must be 'adjacent' or 'free', not {shifts!r}",
            file=file,
            path="solver.options.shifts",
        )
    for field in ("min_on_s", "min_off_s"):
        if float(getattr(eng, field, 0.0)) > 0:
            eng_name, _ = one_component(study, "engine")
            raise ConfigError(
                f"the conventional DP cannot honour {field}: the engine state is fixed by the "
                "model's rule (on while moving, off at stops with stop-start), not chosen",
                file=file,
                path=f"components.{eng_name}.{field}",
                hint=f"set {field} to 0 for a conventional car",
            )
    comb = prob.combustion
    assert comb is not None and comb.on is not None
    d = prob.demand
    n = d.n
    s = scales["combustion"]
    p = d.wheel_power_w(prob.vehicle_mass_kg(scales))
    eta = prob.final_drive_efficiency
    p_in = np.where(p > 0, p / eta, p * eta)
    on = np.asarray(comb.on, bool)
    p_e = np.where(on, np.maximum(p_in, 0.0), 0.0)
    n_g = int(gear_ratios(study).size)
    fuel = np.zeros((n_g, n))
    reason = np.full((n_g, n), "", dtype=object)
    for g in range(n_g):
        e, over = engine_in_gear(study, cycle, np.full(n, g + 1))
        burn = e.fuel_c0_w * s + e.fuel_c1 * p_e + e.fuel_c2_per_w * p_e * p_e / s
        cap = e.power_max_w * s
        short = on & (p_e > cap * (1 + 1e-9) + 1e-6)
        fast = on & over
        reason[g, short] = "demand above the engine's limit in this gear"
        reason[g, fast] = "engine above its max speed in this gear"
        fuel[g] = np.where(on, np.where(short | fast, np.inf, burn), 0.0)
    eco = prob.economy
    per_g = eco.fuel_price_eur_per_l / (float(study.prices.fuel_density_kg_per_l) * 1e3)
    return GearTables(
        problem=prob,
        names=names,
        scales=scales,
        schedule_gear=np.asarray(parallel_gears(study, cycle), int),
        engine_on=on,
        engine_w=p_e,
        fuel_w=fuel,
        reason=reason,
        shift_eur=float(gb.shift_penalty_g if gb is not None else 0.0) * per_g,
        start_eur=float(eng.start_penalty_g) * per_g,
        fuel_eur_per_j=eco.fuel_price_eur_per_l / eco.fuel_energy_j_per_l,
        adjacent=shifts == "adjacent",
    )


def shortest_gear_path(
    stage_eur: np.ndarray, transition_eur: np.ndarray, initial_gear: int = 1
) -> tuple[np.ndarray, float]:
    """The gear sequence of least cost and its cost [EUR]: forward DP over the stages, state
    the gear (0-based rows of ``stage_eur`` (G, N)), ``transition_eur`` (G, G) from the gear
    before (row) to the gear engaged (column), gear ``initial_gear`` (1-based) engaged before
    the first stage. Returns (gear per stage, 1-based; total cost); InfeasibleDesign when
    every sequence meets an infeasible stage."""
    n_g, n = stage_eur.shape
    back = np.zeros((n, n_g), np.int64)
    cost = transition_eur[initial_gear - 1] + stage_eur[:, 0]
    cols = np.arange(n_g)
    for k in range(1, n):
        total = cost[:, None] + transition_eur
        arg = np.argmin(total, axis=0)
        back[k] = arg
        cost = total[arg, cols] + stage_eur[:, k]
    last = int(np.argmin(cost))
    best = float(cost[last])
    if not np.isfinite(best):
        raise InfeasibleDesign(
            "no gear sequence lets the engine follow the cycle",
            hint="check the engine's power limit and top speed against the cycle",
        )
    gear = np.zeros(n, np.int64)
    gear[-1] = last
    for k in range(n - 1, 0, -1):
        gear[k - 1] = back[k, gear[k]]
    return gear + 1, best


def sequence_cost_eur(
    stage_eur: np.ndarray, transition_eur: np.ndarray, gear: np.ndarray, initial_gear: int = 1
) -> float:
    """Cost of the gear sequence ``gear`` (1-based per stage) on these tables [EUR]."""
    g = np.asarray(gear, int) - 1
    prev = np.concatenate([[initial_gear - 1], g[:-1]])
    return float(
        np.sum(stage_eur[g, np.arange(g.size)]) + np.sum(transition_eur[prev, g], initial=0.0)
    )


def replay(t: GearTables, gear: np.ndarray, initial_gear: int = 1) -> dict[str, Any]:
    """Fuel, costs and switches of the gear sequence ``gear`` on the tables (the DP's or the
    rule's): ``fuel_l_per_100km`` [L/100 km], ``costs_eur_per_100km`` (operational = fuel),
    ``penalty_eur_per_100km`` (shifts and starts), ``shifts``, ``engine_starts``; ``feasible``
    False with ``infeasible_note`` where the engine cannot carry an interval in that gear."""
    prob = t.problem
    d = prob.demand
    g = np.asarray(gear, int) - 1
    k = np.arange(g.size)
    fuel_w = t.fuel_w[g, k]
    bad = ~np.isfinite(fuel_w)
    fuel_j = float(d.dt_s @ np.where(bad, 0.0, fuel_w))
    per100 = 1e5 / d.distance_m
    shifts = int(np.count_nonzero(np.diff(np.concatenate([[initial_gear - 1], g]))))
    on = t.engine_on
    starts = int(np.count_nonzero(on[1:] & ~on[:-1]) + int(on[0]))
    litres = fuel_j / prob.economy.fuel_energy_j_per_l
    op = litres * prob.economy.fuel_eur_per_l * per100
    comp = float(sum(prob.component_costs_eur_per_100km(t.scales).values()))
    out: dict[str, Any] = {
        "fuel_l_per_100km": litres * per100,
        "fuel_kwh": fuel_j / J_PER_KWH,
        "costs_eur_per_100km": {"operational": op, "component": comp, "total": op + comp},
        "penalty_eur_per_100km": (shifts * t.shift_eur + starts * t.start_eur) * per100,
        "shifts": shifts,
        "engine_starts": starts,
        "feasible": not bool(np.any(bad)),
    }
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        out["infeasible_note"] = (
            f"gear {g[j] + 1} at t = {d.time_s[j]:.0f} s: {t.reason[g[j], j]} "
            f"({int(np.count_nonzero(bad))} intervals)"
        )
    return out


def kickdown(t: GearTables, gear: np.ndarray) -> tuple[np.ndarray, int]:
    """The rule's gear sequence with a kick-down where its gear cannot carry an interval (the
    engine's limit or top speed): the highest lower gear that can, else the lowest higher one
    (an automatic gearbox's kick-down; the hysteresis rule sees speeds, not power). Returns
    (gears, 1-based; the number of intervals changed)."""
    g = np.asarray(gear, int).copy()
    ok = np.isfinite(t.fuel_w)
    bad = np.flatnonzero(~ok[g - 1, np.arange(g.size)])
    for k in bad:
        lower = np.flatnonzero(ok[: g[k] - 1, k])
        higher = np.flatnonzero(ok[g[k] :, k])
        if lower.size:
            g[k] = int(lower[-1]) + 1
        elif higher.size:
            g[k] = int(higher[0]) + g[k] + 1
    return g, int(bad.size)


def solve_tables(t: GearTables, initial_gear: int = 1) -> tuple[np.ndarray, dict[str, Any]]:
    """The DP's gear sequence (1-based) and its ``replay``; InfeasibleDesign naming the first
    interval no gear can carry."""
    none = ~np.any(np.isfinite(t.fuel_w), axis=0)
    if np.any(none):
        k = int(np.flatnonzero(none)[0])
        d = t.problem.demand
        raise InfeasibleDesign(
            f"no gear sequence lets the engine follow the cycle: at t = {d.time_s[k]:.0f} s "
            f"it must give {t.engine_w[k] / KW:.1f} kW and no gear can "
            f"({int(np.count_nonzero(none))} such intervals; gear 1: {t.reason[0, k]})",
            hint="a larger engine (its scale), or the cycle's demand",
        )
    gear, _ = shortest_gear_path(t.stage_cost_eur(), t.transition_eur(), initial_gear)
    return gear, replay(t, gear, initial_gear)


def study_shifts(study: Any) -> str:
    """The shifts a study's DP allows per stage: adjacent (module docstring)."""
    del study
    return "adjacent"


def prepare_conventional_study(study: Any, cycle: Any, file: str | None = None) -> GearTables:
    """The tables of a conventional study, not solved (for ``validate``)."""
    return gear_tables(study, cycle, shifts=study_shifts(study), file=file)


def solve_conventional_study(study: Any, cycle: Any, file: str | None = None) -> Solution:
    """The gears' optimum of a conventional study at its fixed engine size, with the gear
    rule's replay as ``rule_based`` beside it (module docstring). The record as every
    method's: the study's component names, the cycle's own steps (``study_record``)."""
    from hevstudy.powertrain.record import study_record

    t0 = time.perf_counter()
    t = gear_tables(study, cycle, shifts=study_shifts(study), file=file)
    gear, dp = solve_tables(t)
    rule_gear, kicked = kickdown(t, t.schedule_gear)
    rule = replay(t, rule_gear)
    prob = t.problem
    k = np.arange(gear.size)
    sizes = {n: v for n, v in prob.size_record({"motor": 0.0, **t.scales}).items() if n != "motor"}
    rule_keys = (
        "fuel_l_per_100km",
        "costs_eur_per_100km",
        "penalty_eur_per_100km",
        "shifts",
        "feasible",
    )
    extra: dict[str, Any] = {
        "topology": "conventional",
        "fuel_kwh": dp["fuel_kwh"],
        "fuel_g": dp["fuel_kwh"]
        * J_PER_KWH
        / prob.economy.fuel_energy_j_per_l
        * float(study.prices.fuel_density_kg_per_l)
        * 1e3,
        "penalty_eur_per_100km": dp["penalty_eur_per_100km"],
        "gear_shifts": dp["shifts"],
        "engine_starts": dp["engine_starts"],
        "engine_on_fraction": float(prob.demand.dt_s @ t.engine_on) / float(prob.demand.dt_s.sum()),
        "engine_on_time_s": float(prob.demand.dt_s @ t.engine_on),
        "distance_m": prob.demand.distance_m,
        "vehicle_mass_kg": prob.vehicle_mass_kg(t.scales),
        "dp_grid": {"stages": int(gear.size), "gears": t.n_gears, "soc_points": 1},
        "rule_based": {key: rule[key] for key in rule_keys if key in rule},
    }
    extra["rule_based"]["kickdown_intervals"] = kicked
    if "infeasible_note" in rule:
        extra["rule_based"]["infeasible_note"] = rule["infeasible_note"]
    d = prob.demand
    traj = {
        "time_s": d.time_s.copy(),
        "speed_mps": d.speed_mps.copy(),
        "P_wheel_demand_kw": d.wheel_power_w(prob.vehicle_mass_kg(t.scales)) / KW,
        "gear": gear.astype(float),
        "gear_rule": rule_gear.astype(float),
        "engine_on": t.engine_on.astype(float),
        "P_engine_kw": t.engine_w / KW,
        "P_fuel_kw": t.fuel_w[gear - 1, k] / KW,
    }
    sol = Solution(
        method="dp",
        status="optimal",
        sizes=sizes,
        costs_eur_per_100km=dp["costs_eur_per_100km"],
        fuel_l_per_100km=dp["fuel_l_per_100km"],
        electricity_kwh_per_100km=0.0,
        solve_time_s=time.perf_counter() - t0,
        trajectories=traj,
        extra=extra,
    )
    return study_record(sol, prob, dict(t.names), cycle)
