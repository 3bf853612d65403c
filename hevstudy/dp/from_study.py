"""The DP method's adapter: Study + mission cycle -> a DP formulation, solved.

Every formulation is built from the study's method-neutral model
(``hevstudy.powertrain.model``): the topology formulations ``series`` (one buffer, two buffers,
with a thermal or a catalyst state), ``parallel``, ``power_split`` and the conventional car.
The papers' DP studies (DPM's example, the P2 report, DynaProg's series HEV, the racing car)
are ordinary studies on them (docs/dp_formulations.md).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.dp.formulations.common import dp_losses, loss_maps  # noqa: F401 (re-exported)
from hevstudy.errors import ConfigError
from hevstudy.results.solution import Solution
from hevstudy.schemas.base import scale_bounds
from hevstudy.schemas.limits import check_dp_grid
from hevstudy.schemas.solver_options import DP_FORMULATIONS, default_formulation
from hevstudy.schemas.study import Study

# --------------------------------------------------------------------------------------------
# solver.options.dp_losses: the raw efficiency maps instead of the fitted models
# --------------------------------------------------------------------------------------------


# dp_losses and loss_maps live in dp.formulations.common (the formulations read them)


@dataclass(frozen=True)
class DpGrid:
    """Size of one DP solve: stages, modes (gear x engine state), SOC points, control points."""

    n_stages: int
    n_modes: int
    n_soc: int
    n_u: int


def formulation(study: Study) -> str:
    """The DP formulation a study's DP jobs use."""
    return study.solver.formulation or default_formulation(study.topology)


def two_buffers(study: Study) -> bool:
    """A series study with two buffers: the two-state DP (``formulations.buffers``)."""
    return formulation(study) == "series" and len(study.of_type("battery", "supercapacitor")) == 2


def dp_grid(study: Study, cycle: Cycle) -> DpGrid:
    """The grid the DP formulation solves on, as the adapters set it up: ``parallel`` has a
    mode per gear and engine state; ``series`` splits long standstill steps
    into stages of at most ``max_stage_s``, adds the friction-brake columns to the controls and
    has the EGU's engine-state modes (``series_engine_modes``), as the two-buffer series DP."""
    sol = study.solver
    form = formulation(study)
    if study.topology == "conventional":  # a shortest path over the gears, no SOC state
        n_gears = max((len(c.ratios) for c in study.of_type("gearbox").values()), default=1)
        return DpGrid(cycle.n_samples - 1, n_gears, 1, 1)
    if study.topology == "power_split":  # engine off/on x (engine speed x torque) columns
        from hevstudy.dp.formulations.power_split import study_options as ps_options

        o = ps_options(study)
        n_cols = int(o["engine_speed_points"]) * int(o["engine_torque_points"])
        # off + on, each with its least-time counter (``dp.engine.hold_problem``)
        from hevstudy.dp.engine import hold_stages

        eng = next(iter(study.of_type("engine").values()))
        dt = cycle.intervals().dt_s
        n_modes = hold_stages(float(eng.min_on_s), dt) + hold_stages(float(eng.min_off_s), dt)
        return DpGrid(cycle.n_samples - 1, n_modes, sol.soc_points, n_cols)
    n_u = sol.control_points
    n_modes = 1
    n_stages = cycle.n_samples - 1
    if form == "parallel":
        from hevstudy.dp.formulations.parallel import parallel_dp_grid

        return DpGrid(*parallel_dp_grid(study, cycle))
    if form == "series" and two_buffers(study):
        from hevstudy.dp.formulations import buffers
        from hevstudy.dp.formulations.electric import split_stages

        opts = {**buffers.STUDY_OPTIONS, **dict(sol.options or {})}
        n1, n2 = (int(v) for v in opts["buffer_soc_points"])
        n_u = (int(opts["source_points"]) + int(opts["brake_points"])) * int(opts["split_points"])
        st = split_stages(cycle.intervals().dt_s, float(opts["max_stage_s"]))
        return DpGrid(st.n, series_engine_modes(study, st.dt_s), n1 * n2, n_u)
    if form == "series":
        from hevstudy.dp.formulations.electric import split_stages
        from hevstudy.dp.formulations.series import STUDY_OPTIONS

        opts = {**STUDY_OPTIONS, **dict(sol.options or {})}
        st = split_stages(cycle.intervals().dt_s, float(opts["max_stage_s"]))
        n_stages = st.n
        n_u += int(opts["brake_points"])
        n_modes = series_engine_modes(study, st.dt_s)
    return DpGrid(n_stages, n_modes, sol.soc_points, n_u)


def series_engine_modes(study: Study, stage_dt_s: np.ndarray) -> int:
    """Modes of the series DPs (one- and two-buffer, thermal, catalyst) on stages of
    ``stage_dt_s`` [s], as ``series.from_problem`` and ``buffers`` build them: one without an
    EGU or with its schedule given (``always_on``); with a start penalty or a least on/off time
    the engine state is a mode, and each state has a counter of the stages since the last
    switch (``dp.engine.held_modes``: ``hold_stages`` levels per state, 1 without a least
    time), so off + on levels in all."""
    from hevstudy.dp.engine import hold_stages

    egu = next(iter(study.of_type("egu").values()), None)
    if egu is None or egu.always_on:
        return 1
    on_s, off_s = float(egu.min_on_s), float(egu.min_off_s)
    if egu.start_penalty_g <= 0 and on_s <= 0 and off_s <= 0:
        return 1
    return hold_stages(on_s, stage_dt_s) + hold_stages(off_s, stage_dt_s)


def check_dp_work(study: Study, cycle: Cycle, *, file: str | None) -> DpGrid:
    """ConfigError when one DP solve of this study needs more than its ``limits`` allow."""
    g = dp_grid(study, cycle)
    check_dp_grid(g.n_stages, g.n_modes, g.n_soc, g.n_u, study.limits, file=file)
    return g


def free_size_fields(study: Study) -> list[str]:
    """Paths of the study's size fields left to an optimiser (``scale: {min, max}`` with
    min < max): the DP optimises the energy management of a fixed design only."""
    out = []
    for name, comp in study.components.items():
        scale = getattr(comp, "scale", None)
        if scale is not None:
            lo, hi = scale_bounds(scale)
            if lo != hi:
                out.append(f"components.{name}.scale")
    return out


def check_fixed_sizes(study: Study, file: str | None = None) -> None:
    """ConfigError naming every free size field: the DP takes a fixed design."""
    free = free_size_fields(study)
    if free:
        raise ConfigError(
            f"the DP optimises the energy management of a fixed design, but {len(free)} size"
            f"{'s are' if len(free) > 1 else ' is'} free: {', '.join(free)}",
            file=file,
            path=free[0],
            hint="give each a number (e.g. --set " + free[0] + "=1.0), or use method: convex "
            "(sizes) or convex+dp (sizes by convex, checked by the DP)",
        )


def check_thermal_formulation(study: Study, form: str, file: str | None = None) -> None:
    """ConfigError naming the thermal block when a formulation other than ``series`` would
    ignore a buffer's thermal model (only the series DP has the temperature state)."""
    buffers = study.of_type("battery", "supercapacitor")
    if form == "series" and len(buffers) < 2:
        return
    what = "two-buffer series" if form == "series" else form
    for name, c in buffers.items():
        if getattr(c, "thermal", None) is not None:
            raise ConfigError(
                f"the {what} DP has no temperature state: a thermal model needs the one-buffer "
                "series DP or the convex method; not yet for this formulation",
                file=file,
                path=f"components.{name}.thermal",
                hint="drop the thermal block, or use method: convex",
            )


def check_no_cvt(study: Study, file: str | None = None) -> None:
    """ConfigError naming the gearbox's type: the DP's gears are a grid of stepped ratios; a
    CVT (the convex method's extension, docs/convex.md "CVT") has no DP formulation yet."""
    for name, c in study.components.items():
        if c.type == "cvt":
            raise ConfigError(
                "the DP takes a stepped gearbox (type: gearbox); a CVT is solved by the convex "
                "method only",
                file=file,
                path=f"components.{name}.type",
                hint="use method: convex, or a gearbox with the ratios to compare",
            )


def affine_cell_only(study: Study, state: str, file: str | None) -> None:
    """ConfigError naming the cell of a tabulated battery (``kind: tabulated``) in a study whose
    DP has a second state ``state`` ("the pack temperature", "the catalyst temperature"): those
    two-state kernels take the cell affine (an OCV linear in SOC, one resistance), and would
    read a table at its first segment and first discharge resistance (found in review: such a
    study validated and ran on that other cell)."""
    for name, comp in study.of_type("battery", "supercapacitor").items():
        cell = getattr(comp, "cell", None)
        if getattr(cell, "kind", None) == "tabulated":
            raise ConfigError(
                f"the DP with {state} as its second state takes an affine cell (OCV linear in "
                "SOC, one resistance), not a tabulated one",
                file=file,
                path=f"components.{name}.cell.kind",
                hint="give the cell as kind: affine (an OCV line and one resistance)",
            )


def prepare(study: Study, cycle: Cycle, file: str | None = None) -> object:
    """The DP formulation's parameters as ``solve_dp_study`` builds them, not solved, after the
    sizes are checked to be fixed and the grid against ``limits`` (``validate`` runs this on
    every job)."""
    check_no_cvt(study, file)
    check_fixed_sizes(study, file)
    check_dp_work(study, cycle, file=file)
    form = formulation(study)
    check_thermal_formulation(study, form, file)
    if study.topology == "conventional":
        from hevstudy.dp.formulations.conventional import prepare_conventional_study

        return prepare_conventional_study(study, cycle, file)
    if study.topology == "power_split":
        from hevstudy.dp.formulations.power_split import prepare_power_split_study

        return prepare_power_split_study(study, cycle, file)
    if form == "series" and two_buffers(study):
        from hevstudy.dp.formulations.buffers import prepare_buffers_study

        return prepare_buffers_study(study, cycle, file)
    if form == "series":
        from hevstudy.dp.formulations import series_thermal as sth
        from hevstudy.dp.formulations.series import prepare_series_study

        if sth.has_thermal_buffer(study):  # SOC and pack temperature (series_thermal.py)
            affine_cell_only(study, "the pack temperature", file)
            return sth.prepare_series_thermal_study(study, cycle, file)
        if study.emissions.catalyst is not None:  # SOC and catalyst temperature (catalyst.py)
            affine_cell_only(study, "the catalyst temperature", file)
            from hevstudy.dp.formulations.catalyst import prepare_catalyst_study

            return prepare_catalyst_study(study, cycle, file)
        return prepare_series_study(study, cycle, file)
    if form == "parallel":
        from hevstudy.dp.formulations.parallel import prepare_parallel_study

        return prepare_parallel_study(study, cycle, file)
    raise ConfigError(
        f"unknown DP formulation {form!r}; expected one of {', '.join(DP_FORMULATIONS)}",
        path="solver.formulation",
    )


def with_fuel_mass(sol: Solution, study: Study) -> Solution:
    """A model DP's record with the DP fields of docs/results.md: ``fuel_g``, its fuel energy
    at the fuel's heating value, and ``final_soc``, the final SOC of its one battery (as
    ``final_soc_<battery>``)."""
    extra = dict(sol.extra)
    fuel_kwh = extra.get("fuel_kwh")
    if fuel_kwh is not None:
        extra["fuel_g"] = float(fuel_kwh) * 3.6e6 / (study.prices.fuel_lhv_mj_per_kg * 1e6) * 1e3
    socs = [k for k in extra if k.startswith("final_soc_") and k != "final_soc_targets"]
    if len(socs) == 1 and isinstance(extra[socs[0]], float):
        extra["final_soc"] = extra[socs[0]]
    return replace(sol, extra=extra)


def solve_dp_study(study: Study, cycle: Cycle, file: str | None = None) -> Solution:
    """Solve a DP study with the formulation its solver section (or its topology) names."""
    check_no_cvt(study, file)
    check_fixed_sizes(study, file)
    check_dp_work(study, cycle, file=file)  # limits.dp_grid_points, dp_memory_mb
    form = formulation(study)
    check_thermal_formulation(study, form, file)
    if study.topology == "conventional":
        from hevstudy.dp.formulations.conventional import solve_conventional_study

        return solve_conventional_study(study, cycle, file)
    if study.topology == "power_split":
        from hevstudy.dp.formulations.power_split import solve_power_split_study

        return solve_power_split_study(study, cycle, file)
    if form == "series" and two_buffers(study):
        from hevstudy.dp.formulations.buffers import solve_buffers_study

        return solve_buffers_study(study, cycle, file)
    if form == "series":
        from hevstudy.dp.formulations import series_thermal as sth
        from hevstudy.dp.formulations.series import solve_series_study

        if sth.has_thermal_buffer(study):  # SOC and pack temperature (series_thermal.py)
            affine_cell_only(study, "the pack temperature", file)
            return sth.solve_series_thermal_study(study, cycle, file)
        if study.emissions.catalyst is not None:  # SOC and catalyst temperature (catalyst.py)
            affine_cell_only(study, "the catalyst temperature", file)
            from hevstudy.dp.formulations.catalyst import solve_catalyst_study

            return with_fuel_mass(solve_catalyst_study(study, cycle, file), study)
        return with_fuel_mass(solve_series_study(study, cycle, file), study)
    if form == "parallel":
        from hevstudy.dp.formulations.parallel import solve_parallel_study

        return with_fuel_mass(solve_parallel_study(study, cycle, file), study)
    raise ConfigError(
        f"unknown DP formulation {form!r}; expected one of {', '.join(DP_FORMULATIONS)}",
        path="solver.formulation",
    )


def prepare_cycles(study: Study, cases: list, file: str | None = None) -> object:
    """``prepare`` on each cycle of a study with ``cycles:`` (``powertrain.multicycle``)."""
    from hevstudy.powertrain.multicycle import call_on_case

    return [call_on_case(case, prepare, case.study, cycle, file) for case, cycle in cases]


def solve_dp_cycles_study(study: Study, cases: list, file: str | None = None) -> Solution:
    """A study with ``cycles:``: the DP on each cycle (one fixed design), the results weighted
    by the cycles' shares of the yearly distance (``powertrain.multicycle.weighted_solution``)."""
    from hevstudy.powertrain.multicycle import call_on_case, weighted_solution

    sols = [call_on_case(case, solve_dp_study, case.study, cycle, file) for case, cycle in cases]
    weights = [c.weight for c, _ in cases]
    sol = weighted_solution([c.name for c, _ in cases], weights, sols, method="dp")
    if study.topology == "conventional" and all("rule_based" in s.extra for s in sols):
        sol = replace(sol, extra=dict(sol.extra, rule_based=_weighted_rule(sols, weights)))
    if study.topology == "series":
        sol = _balance_per_cycle(sol, sols)
    return sol


def _balance_per_cycle(sol: Solution, sols: list[Solution]) -> Solution:
    """The series DP's energy balance (``series.BALANCE_KEYS``) of each cycle in its ``cycles``
    entry, not the first cycle's at the top (sums over different cycles do not add up to a
    year's)."""
    from hevstudy.dp.formulations.series import BALANCE_KEYS

    extra = {k: v for k, v in sol.extra.items() if k not in BALANCE_KEYS}
    extra["cycles"] = [
        {**entry, **{k: s.extra[k] for k in BALANCE_KEYS if k in s.extra}}
        for entry, s in zip(sol.extra["cycles"], sols)
    ]
    return replace(sol, extra=extra)


def _weighted_rule(sols: list[Solution], weights: list[float]) -> dict[str, Any]:
    """The conventional DP's ``rule_based`` over several cycles: fuel and operational cost
    weighted by the cycles' shares of the yearly distance (as the DP's own figures), the
    component cost the design's, shifts and kick-downs summed, feasible on every cycle."""
    rules = [s.extra["rule_based"] for s in sols]
    w = np.asarray(weights, float)
    fuel = float(w @ [r["fuel_l_per_100km"] for r in rules])
    op = float(w @ [r["costs_eur_per_100km"]["operational"] for r in rules])
    comp = float(rules[0]["costs_eur_per_100km"]["component"])
    return {
        "fuel_l_per_100km": fuel,
        "costs_eur_per_100km": {"operational": op, "component": comp, "total": op + comp},
        "penalty_eur_per_100km": float(w @ [r["penalty_eur_per_100km"] for r in rules]),
        "shifts": int(sum(r["shifts"] for r in rules)),
        "feasible": all(r["feasible"] for r in rules),
        "kickdown_intervals": int(sum(r.get("kickdown_intervals", 0) for r in rules)),
    }
