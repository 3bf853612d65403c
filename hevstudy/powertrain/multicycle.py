"""A study over several weighted cycles (``cycles:``): each cycle as a one-cycle study, its mission
cycle, and the weighted record both methods return (docs/study-format.md, "Several cycles").

The weights are shares of the yearly distance, so a quantity per 100 km over the year is the
weighted sum of the cycles' (fuel, electricity, operating cost); the component cost per 100 km
is the design's, the same on every cycle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.results.solution import Solution, is_success
from hevstudy.results.writer import CYCLE_COLUMN_SEP
from hevstudy.schemas.study import CycleSpec, Study, cycle_labels


@dataclass(frozen=True)
class CycleCase:
    """One cycle of ``cycles:``: its name, weight [-], field path, and the study with that one
    cycle (``cycle:`` set, ``cycles`` None), which every one-cycle step takes."""

    name: str
    weight: float
    path: str
    study: Study


def cycle_cases(study: Study) -> list[CycleCase]:
    """The study's cycles as one-cycle studies, in order; a one-cycle study gives one case of
    weight 1 named after its cycle."""
    if study.cycles is None:
        spec = study.cycle_spec
        return [CycleCase(spec.name or spec.file or "cycle", 1.0, "cycle", study)]
    out = []
    for i, (c, name) in enumerate(zip(study.cycles, cycle_labels(study.cycles))):
        spec = CycleSpec.model_validate(c.model_dump(exclude={"weight", "label"}))
        one = study.model_copy(update={"cycle": spec, "cycles": None})
        out.append(CycleCase(name, float(c.weight), f"cycles[{i}]", one))
    return out


def _at(exc: ConfigError, case: CycleCase) -> ConfigError:
    """``exc`` with a ``cycle...`` path moved to the case's ``cycles[i]...``."""
    path = exc.path
    if path is not None and (path == "cycle" or path.startswith("cycle.")):
        path = case.path + path[len("cycle") :]
    return ConfigError(
        f"cycle {case.name!r}: {exc.detail}", file=exc.file, path=path, hint=exc.hint
    )


def mission_cases(
    study: Study, base_dir: Path, *, file: str | None = None
) -> list[tuple[CycleCase, Cycle]]:
    """Each case with its mission cycle (``powertrain.mission.mission_cycle``); a ConfigError
    names the case's field path (``cycles[1].parking[0]``)."""
    out = []
    for case in cycle_cases(study):
        try:
            out.append((case, mission_cycle(case.study, base_dir, file=file)))
        except ConfigError as exc:
            raise _at(exc, case) from None
    return out


def call_on_case(case: CycleCase, fn: Any, *args: Any) -> Any:
    """``fn(*args)`` with a ConfigError's ``cycle`` path moved to the case's."""
    try:
        return fn(*args)
    except ConfigError as exc:
        raise _at(exc, case) from None


def prefixed_trajectories(per_cycle: list[tuple[str, dict[str, Any]]]) -> dict[str, Any]:
    """One trajectories dict with every column as ``<cycle>/<column>``."""
    return {
        f"{name}{CYCLE_COLUMN_SEP}{col}": arr
        for name, traj in per_cycle
        for col, arr in traj.items()
    }


#: keys of a one-cycle record's ``extra`` kept in its ``cycles`` entry
CYCLE_KEYS = (
    "distance_m",
    "fuel_kwh",
    "plug_kwh",
    "fuel_cost_eur_per_100km",
    "electricity_cost_eur_per_100km",
    "engine_on_fraction",
    "engine_starts",
    "engine_on_time_s",
    "engine_starts_dp",
    "start_penalty_eur_total",
    "penalty_cost_eur_per_100km",
    "objective_eur_per_100km",
    "brake_energy_kwh",
    "forward_simulation",
    "buffer_sizing",
    "dp_grid",
    "gear_shifts",
    "fuel_g",
    "slack",
    "energy_balance",
    "energy_balance_rel_error",
    "loss_check",
    "electric_wh_per_km",
    "aer_km",
    "aer_note",
    "equivalent_aer_km",
    "auxiliary_energy_kwh",
    # ECMS: each cycle's own equivalence factor, its SOC-corrected fuel and its check
    "equivalence_factor",
    "fuel_l_per_100km_soc_corrected",
    "ecms_check",
    # the figures of the records that name no buffer in them (the power-split DP's and
    # ECMS's): at the top of the record they were the first cycle's (found by an independent
    # replay of configs/prius_power_split.yaml's records, 2026-12-25)
    "initial_soc",
    "final_soc",
    "fuel_l",
    "replay",
    "stored_energy_change_kwh",
    "bisection",
    "penalty_eur_per_100km",
)
CYCLE_KEY_PREFIXES = ("final_soc_", "initial_soc_", "soc_range_used_", "charged_energy_kwh_")
#: switching penalties per 100 km [EUR/100 km]: each cycle's in its entry, the record's the
#: weighted sum (each present when every cycle's record has it), as the fuel is
WEIGHTED_RATE_KEYS = ("penalty_eur_per_100km", "penalty_cost_eur_per_100km")


def cycle_entry(name: str, weight: float, sol: Solution) -> dict[str, Any]:
    """The ``cycles`` entry of one cycle: name, weight, status, its per-100-km figures on its own
    distance, and its SOC figures (docs/results.md)."""
    costs = sol.costs_eur_per_100km or {}
    entry: dict[str, Any] = {
        "name": name,
        "weight": weight,
        "status": sol.status,
        "fuel_l_per_100km": sol.fuel_l_per_100km,
        "electricity_kwh_per_100km": sol.electricity_kwh_per_100km,
        "operational_cost_eur_per_100km": costs.get("operational"),
        "max_relative_slack": sol.max_relative_slack,
    }
    for k, v in sol.extra.items():
        if k in CYCLE_KEYS or k.startswith(CYCLE_KEY_PREFIXES):
            entry[k] = v
    if sol.message and sol.status != "optimal":
        entry["message"] = sol.message
    return entry


def start_penalty_rate(extra: dict[str, Any]) -> float | None:
    """A series DP's ``start_penalty_eur_total`` over its cycle's ``distance_m`` [EUR/100 km],
    None where the record has either not (also ``planner.crosscheck.dp_penalty_eur_per_100km``)."""
    total, dist = extra.get("start_penalty_eur_total"), extra.get("distance_m")
    if total is None or not dist:
        return None
    return float(total) * 1e5 / float(dist)


def _weighted(values: list[float | None], weights: list[float]) -> float | None:
    if any(v is None for v in values):
        return None
    return float(sum(w * float(v) for v, w in zip(values, weights) if v is not None))


#: counts of one cycle's record (``extra``) whose year figure is a rate per 100 km: each
#: cycle's count stays in its ``cycles`` entry (a count on one cycle's distance), and the record
#: carries ``<key>_per_100km``, the weighted sum of the cycles' counts per 100 km
COUNT_KEYS = ("engine_starts", "gear_shifts", "engine_on_time_s")


def weighted_counts(weights: list[float], sols: list[Solution]) -> dict[str, float]:
    """``<key>_per_100km`` of every ``COUNT_KEYS`` count that each cycle's record carries with
    its distance: sum of w_i c_i / d_i x 1e5 [1/100 km; s/100 km for the on-time], the weights
    being shares of the yearly distance as for the fuel."""
    out: dict[str, float] = {}
    raw = [s.extra.get("distance_m") for s in sols]
    if not all(isinstance(d, (int, float)) and d > 0 for d in raw):
        return out
    dist = [float(d) for d in raw if d is not None]
    for key in COUNT_KEYS:
        vals = [s.extra.get(key) for s in sols]
        if all(isinstance(v, (int, float)) for v in vals):
            rates = [float(v) / d * 1e5 for v, d in zip(vals, dist) if v is not None]
            out[f"{key}_per_100km"] = float(np.dot(weights, rates))
    return out


def weighted_solution(
    names: list[str],
    weights: list[float],
    sols: list[Solution],
    *,
    method: str,
    extra: dict[str, Any] | None = None,
) -> Solution:
    """One record of a design over several cycles from each cycle's solution of that design.

    Sizes and component cost are the first cycle's (the same design on each); fuel,
    electricity and operating cost per 100 km the weighted sums, and so the starts, shifts and
    engine-on time per 100 km (``weighted_counts``); the status the first
    unsuccessful cycle's (else the first cycle's); ``cycles`` lists each cycle
    (``cycle_entry``); trajectories are ``prefixed_trajectories``.
    """
    first = sols[0]
    ok = [s.ok for s in sols]
    bad = next((s for s, good in zip(sols, ok) if not good), None)
    status = first.status if bad is None else bad.status
    costs: dict[str, float] | None = None
    op = _weighted([(s.costs_eur_per_100km or {}).get("operational") for s in sols], weights)
    comp = (first.costs_eur_per_100km or {}).get("component")
    if op is not None and comp is not None and all(s.costs_eur_per_100km for s in sols):
        costs = {"operational": op, "component": comp, "total": op + comp}
    slacks = [s.max_relative_slack for s in sols if s.max_relative_slack is not None]
    msgs = [f"{n}: {s.message}" for n, s in zip(names, sols) if s.message]
    rec_extra: dict[str, Any] = {
        k: v
        for k, v in first.extra.items()
        if k not in CYCLE_KEYS and not k.startswith(CYCLE_KEY_PREFIXES)
    }
    rec_extra.update(weighted_counts(weights, sols))
    for key in WEIGHTED_RATE_KEYS:
        rate = _weighted([s.extra.get(key) for s in sols], weights)
        if rate is not None:
            rec_extra[key] = rate
    if not any(k in rec_extra for k in WEIGHTED_RATE_KEYS):
        # the series DPs record a start penalty per cycle [EUR]: as a rate on its distance
        rate = _weighted([start_penalty_rate(s.extra) for s in sols], weights)
        if rate is not None:
            rec_extra["penalty_eur_per_100km"] = rate
    rec_extra.update(extra or {})
    rec_extra["cycles"] = [cycle_entry(n, w, s) for n, w, s in zip(names, weights, sols)]
    rec_extra["accept_inaccurate"] = bool(first.extra.get("accept_inaccurate"))
    return replace(
        first,
        method=method,
        status=status,
        costs_eur_per_100km=costs,
        fuel_l_per_100km=_weighted([s.fuel_l_per_100km for s in sols], weights),
        electricity_kwh_per_100km=_weighted([s.electricity_kwh_per_100km for s in sols], weights),
        max_relative_slack=max(slacks) if slacks else None,
        solve_time_s=float(sum(s.solve_time_s for s in sols)),
        trajectories=prefixed_trajectories(
            [(n, s.trajectories) for n, s in zip(names, sols) if s.trajectories]
        ),
        extra=rec_extra,
        message="; ".join(msgs),
    )


def all_success(sols: list[Solution]) -> bool:
    """Every cycle's solution usable (``is_success``)."""
    return all(is_success(s.status, bool(s.extra.get("accept_inaccurate"))) for s in sols)
