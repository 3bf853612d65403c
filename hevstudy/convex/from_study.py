"""The convex method's adapter: Study -> ``Problem`` (``powertrain.model``) -> solved record.

It builds the method-neutral model, solves it with :func:`hevstudy.convex.solve.solve_convex`
(engine threshold search included) and adds what a convex design record carries beyond the
solver's figures: component names of the study, the charger at the plug, the standstill merge,
``buffer_sizing``, the all-electric range.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from hevstudy.convex.post import exact_replay_warning
from hevstudy.convex.relinearise import solve_relinearised
from hevstudy.convex.sensitivity import study_sensitivities
from hevstudy.convex.solve import check_osqp_fits, solve_convex
from hevstudy.convex.thermal import check_thermal, thermal_infeasible
from hevstudy.convex.wear import wear_record
from hevstudy.cycles.core import Cycle
from hevstudy.errors import InfeasibleDesign
from hevstudy.physics.buffers import cell_current_a, charge_from_cell_energy
from hevstudy.powertrain import problem as P
from hevstudy.powertrain.checks import with_model_fit
from hevstudy.powertrain.mission import merge_is_exact
from hevstudy.powertrain.model import electric_consumption, study_problem
from hevstudy.powertrain.record import study_record, thermal_record
from hevstudy.powertrain.schedule import with_engine_schedule
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study


def prepare(study: Study, cycle: Cycle, file: str | None = None) -> P.Problem:
    """The convex ``Problem`` as ``solve_convex_study`` builds it, with the solver's own
    checks before solving (``validate`` runs this on every job); a power-split study's
    program data (``convex.power_split``)."""
    if study.topology == "power_split":
        from hevstudy.convex.power_split import prepare_power_split

        return prepare_power_split(study, cycle, file)  # type: ignore[return-value]
    prob, _ = study_problem(study, cycle)
    prob.check()
    check_thermal(prob)
    check_osqp(study, prob, file)
    return prob


def check_osqp(study: Study, prob: P.Problem, file: str | None) -> None:
    """With backend osqp: ConfigError unless ``prob`` is the QP sub-case and has at most
    ``limits.osqp_intervals`` intervals (its cut loop is a cross-check for small problems)."""
    if study.solver.backend != "osqp":
        return
    check_osqp_fits(
        prob,
        study.limits.osqp_intervals,
        raise_with="limits.osqp_intervals",
        file=file,
        path="solver.backend",
        hint="use backend: clarabel or ecos (SOCP)",
    )


def solve_convex_study(
    study: Study, cycle: Cycle, file: str | None = None, *, engine_on: np.ndarray | None = None
) -> Solution:
    """Build the convex problem of a study and solve it (engine threshold search included).

    ``engine_on``: the engine's state per interval of ``cycle`` [-], solved as given instead of
    searching thresholds (``method: alternate`` passes the DP's schedule). A power-split
    study is solved by its own program (``convex.power_split``)."""
    if study.topology == "power_split":
        from hevstudy.convex.power_split import solve_power_split_convex

        return solve_power_split_convex(study, cycle, file, engine_on=engine_on)
    prob, names = study_problem(study, cycle)
    if engine_on is not None:
        prob = with_engine_schedule(prob, engine_on)
    check_thermal(prob)
    check_osqp(study, prob, file)
    thresholds = study.solver.engine_on_thresholds_kw
    try:
        sol = solve_relinearised(
            prob,
            lambda p: solve_convex(
                p,
                solver=study.solver.backend,
                thresholds_w=None if thresholds is None else [t * 1e3 for t in thresholds],
                reuse=bool(study.solver.options.get("reuse_compiled", True)),
                solver_options=dict(study.solver.options.get(study.solver.backend, {}) or {}),
                accept_inaccurate=study.solver.accept_inaccurate,
                osqp_max_intervals=study.limits.osqp_intervals,
            ),
        )
    except InfeasibleDesign as exc:
        raise thermal_infeasible(exc, prob) from None
    sol = wear_record(sol, prob)  # battery wear, on the program's own steps (convex/wear.py)
    # on the study's names, the charger on both sides, the cycle's own steps (if merged)
    sol = study_record(sol, prob, names, cycle, merge_exact=merge_is_exact(study))
    sol = thermal_record(sol, prob, cycle)  # pack temperatures, from the solved losses
    sol = with_study_sensitivities(sol, study, prob, names)
    sol = with_replay_warning(sol)
    sol = with_model_fit(sol, study)  # the fit of an efficiency_map, as the DP records have it
    if sol.status in ("optimal", "optimal_inaccurate") and sol.trajectories:
        aux_kwh = (
            float(
                np.sum(
                    np.broadcast_to(np.asarray(prob.auxiliary_power_w, float), (prob.demand.n,))
                    * prob.demand.dt_s
                )
            )
            / 3.6e6
        )
        extra = dict(
            sol.extra, buffer_sizing=buffer_sizing(prob, sol), auxiliary_energy_kwh=aux_kwh
        )
        # the range of a plug-in parallel car, of a battery-electric car (no engine), and of
        # any design under a range requirement
        if prob.topology == "parallel" or prob.engine is None or prob.min_usable_energy_j > 0:
            extra.update(electric_range(prob, sol, names))
        sol = replace(sol, extra=extra)
    if study.topology == "conventional":
        sol = without_motor(sol)
    return sol


def without_motor(sol: Solution) -> Solution:
    """A conventional car's record without the motor the program carries for it
    (``powertrain.model.no_motor``: no power, no cost) and without the electric bus's
    figures, which measure nothing there (0 against 0), in the record and in each entry of
    its ``cycles``."""
    extra = _motorless(dict(sol.extra))
    if isinstance(extra.get("cycles"), list):
        extra["cycles"] = [
            _motorless(dict(c)) if isinstance(c, dict) else c for c in extra["cycles"]
        ]
    extra["topology"] = "conventional"
    sizes = {k: v for k, v in sol.sizes.items() if k != "motor"}
    slack = extra.get("slack")
    mrs = max(slack.values(), default=0.0) if isinstance(slack, dict) else 0.0
    return replace(sol, sizes=sizes, extra=extra, max_relative_slack=mrs)


def _motorless(extra: dict[str, Any]) -> dict[str, Any]:
    """``without_motor`` on one record's (or one cycle entry's) fields."""
    for key in ("component_costs_eur_per_100km", "slack", "loss_check"):
        if isinstance(extra.get(key), dict):
            extra[key] = {k: v for k, v in extra[key].items() if k != "motor"}
    if "slack" in extra and isinstance(extra["slack"], dict):
        extra["max_relative_slack"] = max(extra["slack"].values(), default=0.0)
    eb = extra.get("energy_balance")
    if isinstance(eb, dict):
        eb = {k: v for k, v in eb.items() if k != "bus_rel_error"}
        extra["energy_balance"] = eb
    if "energy_balance_rel_error" in extra:
        # no buffer: the buffer-state errors are 0, and the bus carries nothing
        vals = [v for v in (eb or {}).values() if isinstance(v, float)]
        extra["energy_balance_rel_error"] = max(vals, default=0.0)
    for key in ("buffer_sizing", "electric_wh_per_km", "aer_km", "equivalent_aer_km", "aer_note"):
        extra.pop(key, None)
    return extra


def with_replay_warning(sol: Solution) -> Solution:
    """``sol`` with the warning of its forward simulation's exact replay where that fails its
    limits (``post.exact_replay_warning``): the record says so beside the model's own check."""
    fw = sol.extra.get("forward_simulation")
    warn = exact_replay_warning(fw) if isinstance(fw, dict) else ""
    if not warn:
        return sol
    return replace(sol, extra=dict(sol.extra, warnings=[*sol.extra.get("warnings", []), warn]))


def with_study_sensitivities(
    sol: Solution, study: Study, prob: P.Problem, names: dict[str, str]
) -> Solution:
    """``sol`` with the solver's ``problem_sensitivities`` as ``sensitivities_eur_per_100km``,
    keyed by the study's field paths (``convex.sensitivity.study_sensitivities``)."""
    extra = dict(sol.extra)
    ps = extra.pop("problem_sensitivities", None)
    if ps is None:
        return sol
    extra["sensitivities_eur_per_100km"] = study_sensitivities(study, prob, names, ps)
    return replace(sol, extra=extra)


def electric_range(prob: P.Problem, sol: Solution, names: dict[str, str]) -> dict[str, Any]:
    """The design's all-electric range (docs/results.md): its usable buffer energy over its
    electric consumption of driving on the motor alone (``electric_consumption`` at the solved
    mass and motor size) [km]; ``aer_km`` None with ``aer_note`` when the motor alone cannot
    follow the cycle. ``equivalent_aer_km`` is the same energy over the consumption as if the
    motor could follow it (the convex paper's "equivalent to approximately 20 km of AER");
    equal to ``aer_km`` where that is defined."""
    mass = sol.extra.get("vehicle_mass_kg")
    s_m = sol.sizes.get(names.get("motor", "motor"), {}).get("scale", 1.0)
    per_m, note = electric_consumption(
        prob.demand,
        prob.motor,
        prob.final_drive_efficiency,
        aux_w=prob.auxiliary_power_w,
        mass_kg=mass,
        motor_scale=s_m,
    )
    usable_kwh = sum(sol.sizes.get(b.name, {}).get("usable_energy_kwh", 0.0) for b in prob.buffers)
    out: dict[str, Any] = {
        "electric_wh_per_km": None if note else per_m / 3.6,
        "aer_km": None if note or per_m <= 0 else usable_kwh * 3.6e6 / per_m / 1e3,
    }
    if note:
        out["aer_note"] = note
        per_m, _ = electric_consumption(
            prob.demand,
            prob.motor,
            prob.final_drive_efficiency,
            aux_w=prob.auxiliary_power_w,
            mass_kg=mass,
            motor_scale=s_m,
            follow_limits=False,
        )
    out["equivalent_aer_km"] = usable_kwh * 3.6e6 / per_m / 1e3 if per_m > 0 else None
    return out


#: a limit counts as binding when the solution comes within this share of it [-]
BINDING_TOLERANCE = 5e-3


def buffer_sizing(prob: P.Problem, sol: Solution) -> dict[str, dict[str, Any]]:
    """What sizes each buffer, read from the solution: its peak cell currents against the
    limits [A], the SOC range used against the window [-], and ``sized_by``, the limits that
    bind (within ``BINDING_TOLERANCE``): ``energy window`` (both ends reached), ``discharge
    current``, ``charge current``, ``lower size bound``, ``upper size bound``,
    ``electric range requirement`` (docs/convex.md, "What sizes the battery")."""
    out: dict[str, dict[str, Any]] = {}
    tr = sol.trajectories
    usable_total = sum(
        sol.sizes.get(b.name, {}).get("usable_energy_kwh", 0.0) for b in prob.buffers
    )
    for b in prob.buffers:
        nm = b.name
        if f"P_{nm}_internal_kw" not in tr or f"E_{nm}_kwh" not in tr:
            continue
        scale = float(sol.sizes.get(nm, {}).get("scale", 1.0))
        i = cell_current_a(
            np.asarray(tr[f"P_{nm}_internal_kw"]) * 1e3,
            np.asarray(tr[f"E_{nm}_kwh"]) * 3.6e6,
            scale=scale,
            n_cells=b.n_cells,
            u0_v=b.cell_u0_v,
            capacitance_f=b.cell_capacitance_f,
        )
        q_max = b.cell_charge_max_c
        soc_lo = (
            float(charge_from_cell_energy(b.cell_energy_min_j, b.cell_u0_v, b.cell_capacitance_f))
            / q_max
        )
        soc_hi = (
            float(charge_from_cell_energy(b.cell_energy_max_j, b.cell_u0_v, b.cell_capacitance_f))
            / q_max
        )
        soc = np.append(
            np.asarray(tr[f"soc_{nm}"], float), sol.extra.get(f"final_soc_{nm}", np.nan)
        )
        used_lo, used_hi = float(np.nanmin(soc)), float(np.nanmax(soc))
        tol = BINDING_TOLERANCE
        rec: dict[str, Any] = {
            "peak_discharge_current_a": float(max(np.max(i), 0.0)),
            "peak_charge_current_a": float(max(-np.min(i), 0.0)),
            "max_discharge_current_a": b.cell_i_max_a if np.isfinite(b.cell_i_max_a) else None,
            "max_charge_current_a": -b.cell_i_min_a if np.isfinite(b.cell_i_min_a) else None,
            "soc_window": [soc_lo, soc_hi],
            "soc_used": [used_lo, used_hi],
        }
        by = []
        width = soc_hi - soc_lo
        if used_lo <= soc_lo + tol * width and used_hi >= soc_hi - tol * width:
            by.append("energy window")
        if b.current_limit != "none":
            i_dis = (
                b.cell_i_max_a
                if b.current_limit == "asymmetric"
                else max(b.cell_i_max_a, -b.cell_i_min_a)
            )
            i_chg = -b.cell_i_min_a if b.current_limit == "asymmetric" else i_dis
            if rec["peak_discharge_current_a"] >= (1 - tol) * i_dis:
                by.append("discharge current")
            if rec["peak_charge_current_a"] >= (1 - tol) * i_chg:
                by.append("charge current")
        if not b.scale.fixed:
            if scale <= b.scale.lower * (1 + tol):
                by.append("lower size bound")
            if scale >= b.scale.upper * (1 - tol):
                by.append("upper size bound")
        need = prob.min_usable_energy_j / 3.6e6
        if need > 0 and usable_total <= need * (1 + tol):
            by.append("electric range requirement")
        rec["sized_by"] = by if not b.scale.fixed else ["fixed size"]
        out[nm] = rec
    return out
