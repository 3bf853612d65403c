"""The ECMS method's adapter: Study -> ``Problem`` (``powertrain.model``) -> simulated record.

The equivalence factor comes from outside (the planner passes the convex co-state,
``planner.ecms_chain``) or from a charge-sustaining bisection on the design cycle
(:func:`bisection_factor`). The record (:func:`solution`) has the convex and DP records' cost
and trajectory fields, and the controller's own: the factor used and where it came from, the
initial and final SOC, the fuel corrected for the SOC change (docs/ecms.md).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.ecms.controller import (
    J_PER_KWH,
    KW,
    Run,
    Settings,
    check_problem,
    fixed_scales,
    simulate,
    soc_window,
)
from hevstudy.ecms.parallel import (
    KINETIC_SHARE,
    GearModels,
    ParallelRun,
    ParallelSettings,
    simulate_parallel,
)
from hevstudy.ecms.power_split import (
    SplitProblem,
    SplitRun,
    replay,
    simulate_power_split,
    tabulate,
)
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.physics.buffers import cell_energy_from_charge, replay_constant_power
from hevstudy.physics.losses import quadratic_loss
from hevstudy.powertrain import problem as P
from hevstudy.powertrain.model import one_component, parallel_components, study_problem
from hevstudy.powertrain.planetary import power_split_model
from hevstudy.powertrain.record import study_record
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study

#: bisection on the design cycle: the bracket of the factor [-], iterations, SOC tolerance [-]
BISECTION_BRACKET = (1.0, 6.0)
#: the parallel controller's bracket: with the SOC feedback its charge-sustaining factor lies
#: below 1 on WLTC 3b (the final SOC is +0.005 at s0 = 1 on configs/phev_parallel.yaml at
#: its convex sizes: the feedback, not s0, holds the SOC, and the closing braking adds to it)
PARALLEL_BISECTION_BRACKET = (0.0, 6.0)
#: the topologies whose convex solution records the battery's co-state
#: (``convex.costate``), the source of ``equivalence: convex``; a power-split convex that
#: records one (``costate.<battery>.equivalence`` in its record, as the others) joins by adding
#: its topology here: the chain (``planner.ecms_chain``) reads it the same way
CONVEX_COSTATE_TOPOLOGIES = ("series", "parallel")
BISECTION_STEPS = 40
BISECTION_TOL = 1e-4


@dataclass(frozen=True)
class EcmsInput:
    """What a simulation needs: the model, the study's names, the initial SOC [-], the fuel
    energy of one EGU start [J], the options (``solver.ecms``)."""

    problem: P.Problem
    names: dict[str, str]
    soc_initial: float
    start_penalty_j: float
    options: Any
    #: parallel only: the models per gear, the fuel energy of a shift [J], the DP's shift rule
    #: and first gear (``solver.options.shifts``, ``initial_gear``), the study and its cycle
    #: (the record's replay through ``parallel_components``)
    gears: GearModels | None = None
    shift_penalty_j: float = 0.0
    shifts: str = "adjacent"
    initial_gear: int = 1
    study: Any = None
    cycle: Any = None
    #: the engine's or EGU's least on and off times [s] (``min_on_s``, ``min_off_s``); the
    #: controller holds the longer of ``min_on_s`` and ``solver.ecms.min_on_s``
    min_on_s: float = 0.0
    min_off_s: float = 0.0


@dataclass(frozen=True)
class SplitInput:
    """``EcmsInput`` of a power-split study: the model with the DP's engine grid, the study's
    names, the initial SOC [-], the fuel energy of a start [J], the options, the engine's
    least on and off times [s], and the DP's tabulation of its columns (``power_split.
    tabulate``, once for every run of a bisection)."""

    problem: SplitProblem
    names: dict[str, str]
    soc_initial: float
    start_penalty_j: float
    options: Any
    min_on_s: float
    min_off_s: float
    points: dict[str, np.ndarray]
    fuel_density_kg_per_l: float


Input = EcmsInput | SplitInput


def prepare(study: Study, cycle: Cycle, file: str | None = None) -> Input:
    """The model and every check that needs no simulation (``validate``): a series topology
    with an EGU, a parallel one with its stepped gearbox or a power split, one buffer, every
    size fixed (bad input naming the free ones)."""
    eq = study.solver.ecms.equivalence
    if eq == "convex" and study.topology not in CONVEX_COSTATE_TOPOLOGIES:
        raise ConfigError(
            f"equivalence: convex takes the co-state of the convex solution, and the convex "
            f"method does not solve the {study.topology} topology yet",
            file=file,
            path="solver.ecms.equivalence",
            hint="use equivalence: bisection (the factor that ends the design cycle at its "
            "initial SOC) or give the factor as a number",
        )
    if study.topology == "parallel":
        return prepare_parallel(study, cycle, file)
    if study.topology == "power_split":
        return prepare_power_split(study, cycle, file)
    if study.topology != "series":
        raise ConfigError(
            f"method ecms does not solve the {study.topology} topology (series, parallel and "
            "power_split)",
            file=file,
            path="topology",
        )
    prob, names = study_problem(study, cycle)
    try:
        check_problem(prob, names)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    b = prob.buffers[0]
    lo, hi = soc_window(b)
    bat = study.components[b.name]
    soc0 = getattr(bat, "soc_initial", None)
    soc0 = 0.5 * (lo + hi) if soc0 is None else float(np.clip(soc0, lo, hi))
    pen = 0.0
    egu: Any = study.components.get(names.get("engine", ""))
    if egu is not None and getattr(egu, "start_penalty_g", 0.0) > 0:
        pen = egu.start_penalty_g / 1e3 * study.prices.fuel_lhv_mj_per_kg * 1e6
    return EcmsInput(
        prob,
        names,
        soc0,
        pen,
        study.solver.ecms,
        min_on_s=float(getattr(egu, "min_on_s", 0.0)) if egu is not None else 0.0,
        min_off_s=float(getattr(egu, "min_off_s", 0.0)) if egu is not None else 0.0,
    )


def _fuel_energy_j_per_g(study: Study) -> float:
    """The fuel energy of one gram [J] (the LHV), as a start or shift penalty enters H."""
    return study.prices.fuel_lhv_mj_per_kg * 1e6 / 1e3


def prepare_parallel(study: Study, cycle: Cycle, file: str | None = None) -> EcmsInput:
    """``prepare`` for a parallel study: the model (``study_problem``), its engine and motor
    per gear (``parallel_components`` with that gear on every interval, as the DP), one
    battery of the affine cell with R > 0, a stepped gearbox, every size fixed; the start and
    shift penalties of the engine and the gearbox as fuel energy, the DP's ``shifts`` and
    ``initial_gear`` options (``solver.options``)."""
    # a CVT is refused at validate (schemas.checks.check_method_topology)
    for name, c in study.of_type("battery").items():
        kind = getattr(getattr(c, "cell", None), "kind", "affine")
        if kind != "affine":
            raise ConfigError(
                f"method ecms runs on the model's affine cell (kind: affine), got {kind!r}",
                file=file,
                path=f"components.{name}.cell.kind",
            )
    try:
        prob, names = study_problem(study, cycle)
        if len(prob.buffers) != 1:
            raise ConfigError(
                f"ECMS takes exactly one buffer, the study has {len(prob.buffers)}",
                path="components",
            )
        b = prob.buffers[0]
        if not b.cell_resistance_ohm > 0:
            raise ConfigError(
                "ECMS's battery model needs a cell resistance > 0",
                path=f"components.{names.get(b.name, b.name)}.cell.resistance_ohm",
            )
        fixed_scales(prob, names)
        _, gb = one_component(study, "gearbox")
        _, eng = one_component(study, "engine")
        n = prob.demand.n
        per = [parallel_components(study, cycle, np.full(n, g + 1)) for g in range(len(gb.ratios))]
    except ConfigError as exc:
        raise exc.in_file(file) from None
    gears = GearModels(
        problem=prob,
        motors=tuple(c.motor for c in per),
        engines=tuple(c.engine for c in per),
        motor_over_speed=np.array([c.motor_over_speed for c in per]),
        engine_over_speed=np.array([c.engine_over_speed for c in per]),
    )
    opts = dict(study.solver.options or {})
    shifts = str(opts.get("shifts", "adjacent"))
    if shifts not in ("adjacent", "free"):
        raise ConfigError(
            f"shifts must be one of adjacent, free, not {shifts!r}",
            file=file,
            path="solver.options.shifts",
        )
    first = int(opts.get("initial_gear", 1))
    if not 1 <= first <= len(gb.ratios):
        raise ConfigError(
            f"initial gear {first} outside 1..{len(gb.ratios)}",
            file=file,
            path="solver.options.initial_gear",
        )
    lo, hi = soc_window(b)
    bat = study.components[b.name]
    soc0 = getattr(bat, "soc_initial", None)
    soc0 = 0.5 * (lo + hi) if soc0 is None else float(np.clip(soc0, lo, hi))
    per_g = _fuel_energy_j_per_g(study)
    return EcmsInput(
        prob,
        names,
        soc0,
        float(eng.start_penalty_g) * per_g,
        study.solver.ecms,
        gears=gears,
        shift_penalty_j=float(gb.shift_penalty_g) * per_g,
        shifts=shifts,
        initial_gear=first,
        study=study,
        cycle=cycle,
        min_on_s=float(eng.min_on_s),
        min_off_s=float(eng.min_off_s),
    )


def prepare_power_split(study: Study, cycle: Cycle, file: str | None = None) -> SplitInput:
    """``prepare`` for a power-split study: its model (``planetary.power_split_model``, the
    sizes as given) with the DP's engine grid (``solver.options``), tabulated once; the
    battery's affine cell with R > 0; the engine's start penalty and holds."""
    from hevstudy.schemas.solver_options import power_split_options as study_options

    try:
        m = power_split_model(study, cycle)
        b = m.buffer
        if not b.cell_resistance_ohm > 0:
            raise ConfigError(
                "ECMS's battery model needs a cell resistance > 0",
                path=f"components.{m.names['battery']}.cell.resistance_ohm",
            )
        opts = study_options(study)
        sp = SplitProblem(m, int(opts["engine_speed_points"]), int(opts["engine_torque_points"]))
        points = tabulate(sp)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    _, eng = one_component(study, "engine")
    lo, hi = soc_window(b)
    bat = study.components[m.names["battery"]]
    soc0 = getattr(bat, "soc_initial", None)
    if soc0 is None and opts["soc_initial"] is not None:
        soc0 = opts["soc_initial"]
    soc0 = 0.5 * (lo + hi) if soc0 is None else float(np.clip(soc0, lo, hi))
    return SplitInput(
        problem=sp,
        names=dict(m.names),
        soc_initial=soc0,
        start_penalty_j=float(eng.start_penalty_g) * _fuel_energy_j_per_g(study),
        options=study.solver.ecms,
        min_on_s=float(eng.min_on_s),
        min_off_s=float(eng.min_off_s),
        points=points,
        fuel_density_kg_per_l=float(study.prices.fuel_density_kg_per_l),
    )


def settings(inp: Input, s0: float) -> Settings:
    """The controller's settings at factor ``s0`` with the study's options (a parallel
    study's: ``ParallelSettings`` with the gearbox's)."""
    o = inp.options
    common: dict[str, Any] = {
        "s0": float(s0),
        "soc_feedback": float(o.soc_feedback),
        "min_on_s": max(float(o.min_on_s), inp.min_on_s),
        "min_off_s": inp.min_off_s,
        "start_penalty_j": inp.start_penalty_j,
        "control_points": int(o.control_points),
    }
    if isinstance(inp, EcmsInput) and inp.gears is not None:
        shifts: Any = inp.shifts
        return ParallelSettings(
            **common,
            shift_penalty_j=inp.shift_penalty_j,
            shifts=shifts,
            initial_gear=inp.initial_gear,
            kinetic_share=KINETIC_SHARE,
        )
    return Settings(**common)


def run(inp: Input, s0: float) -> Run | SplitRun:
    """Simulate the study's cycle at factor ``s0``."""
    st = settings(inp, s0)
    if isinstance(inp, SplitInput):
        return simulate_power_split(
            inp.problem,
            st,
            soc_initial=inp.soc_initial,
            kinetic_share=KINETIC_SHARE,
            points=inp.points,
        )
    if inp.gears is not None:
        assert isinstance(st, ParallelSettings)
        scales = fixed_scales(inp.problem, inp.names)
        return simulate_parallel(inp.problem, inp.gears, st, scales, soc_initial=inp.soc_initial)
    return simulate(inp.problem, st, soc_initial=inp.soc_initial, names=inp.names)


def bisection_factor(inp: Input) -> tuple[float, dict[str, Any]]:
    """The factor s0 at which the controller (with its SOC feedback) ends the design cycle at
    its initial SOC, by bisection on ``BISECTION_BRACKET`` (a parallel study's:
    ``PARALLEL_BISECTION_BRACKET``; the final SOC rises with s0: a
    dearer stored joule makes the EGU run more); a factor at which the simulation is
    infeasible counts as too low (the buffer ran empty). Where the final SOC jumps across the
    target (a discrete choice flipping), the factor on the side at or above it. Returns (s0,
    the search's record)."""
    target = inp.soc_initial

    def end(s: float) -> float:
        try:
            return float(run(inp, s).soc[-1]) - target
        except InfeasibleDesign:
            return -np.inf

    series = isinstance(inp, EcmsInput) and inp.gears is None
    lo, hi = BISECTION_BRACKET if series else PARALLEL_BISECTION_BRACKET
    f_lo, f_hi = end(lo), end(hi)
    if f_hi < 0 or f_lo > 0:
        raise InfeasibleDesign(
            f"no equivalence factor in [{lo}, {hi}] sustains the charge on the design cycle "
            f"(final SOC - initial: {f_lo:.3g} at {lo}, {f_hi:.3g} at {hi})",
            hint="give solver.ecms.equivalence as a number, or use equivalence: convex",
        )
    steps = 0
    mid, f_mid = hi, f_hi
    for steps in range(1, BISECTION_STEPS + 1):  # noqa: B007
        mid = 0.5 * (lo + hi)
        f_mid = end(mid)
        if abs(f_mid) <= BISECTION_TOL:
            break
        if f_mid < 0:
            lo = mid
        else:
            hi, f_hi = mid, f_mid
    if abs(f_mid) > BISECTION_TOL:
        # the final SOC jumps inside the bracket (a start or a gear more or less flips
        # between two factors closer than any tolerance): the side at or above the target,
        # the DP's terminal condition
        mid, f_mid = hi, f_hi
    return mid, {"steps": steps, "final_soc_error": f_mid, "bracket": [lo, hi]}


def stored_energy_j(b: P.Buffer, scale: float, soc: float | np.ndarray) -> np.ndarray:
    """Pack energy at SOC ``soc`` [J] (eq. 14)."""
    q = np.asarray(soc, float) * b.cell_charge_max_c
    return scale * b.n_cells * cell_energy_from_charge(q, b.cell_u0_v, b.cell_capacitance_f)


def solution(
    inp: Input,
    r: Run | SplitRun,
    s0: float,
    source: str,
    cycle: Cycle,
    *,
    solve_time_s: float = 0.0,
    extra: dict[str, Any] | None = None,
) -> Solution:
    """The record of a simulated run: costs per 100 km (operational = fuel + electricity at the
    plug; component = the design's, eq. 31), the DP record's trajectory columns, and in
    ``extra`` the factor, the SOC at both ends and the fuel corrected for the SOC change
    (``fuel_l_per_100km_soc_corrected``: the stored energy gained or lost valued at the EGU's
    best fuel per electrical joule ``1 + a1 + 2 sqrt(a0 a2)``, ``soc_correction_j_per_j``).
    A power-split run: ``split_solution``."""
    if isinstance(inp, SplitInput):
        assert isinstance(r, SplitRun)
        return split_solution(inp, r, s0, source, solve_time_s=solve_time_s, extra=extra)
    assert isinstance(r, Run)
    prob = inp.problem
    d = prob.demand
    eco = prob.economy
    b = prob.buffers[0]
    nm = b.name
    dt = d.dt_s
    per100 = 1e5 / d.distance_m
    fuel_j = float(dt @ r.fuel_w)
    plug_j = float(dt @ r.plug_w)
    fuel_l = fuel_j / eco.fuel_energy_j_per_l
    fuel_eur = fuel_l * eco.fuel_eur_per_l
    elec_eur = plug_j / J_PER_KWH * eco.electricity_eur_per_kwh
    op = (fuel_eur + elec_eur) * per100
    comp = prob.component_costs_eur_per_100km(r.scales)
    comp_total = float(sum(comp.values()))
    s_b = r.scales[nm]
    e = stored_energy_j(b, s_b, r.soc)
    d_stored_j = float(e[-1] - e[0])
    parallel = isinstance(r, ParallelRun)
    if parallel:
        assert inp.gears is not None  # prepare_parallel
        # the engine's best fuel per shaft joule over the cycle's speeds and gears, as the
        # parallel DP prices a final shortfall (the motor's loss on the way left out)
        best = min(
            float(np.min(e.fuel_c1 + 2.0 * np.sqrt(np.maximum(e.fuel_c0_w * e.fuel_c2_per_w, 0))))
            for e in inp.gears.engines
        )
    else:
        eng = prob.engine
        assert eng is not None  # check_problem
        # a stored joule gained or lost is valued at the EGU's best fuel per electrical joule,
        # as the series DP buys back a final shortfall (not at s0: the convex co-state lies
        # above it)
        best = 1.0 + eng.loss_a1 + 2.0 * np.sqrt(max(eng.loss_a0_w * eng.loss_a2_per_w, 0.0))
    fuel_corr_l = (fuel_j - best * d_stored_j) / eco.fuel_energy_j_per_l
    eta = prob.final_drive_efficiency
    p_in = np.where(r.wheel_w >= 0, r.wheel_w / eta, r.wheel_w * eta)
    on = r.engine_on
    traj = {
        "time_s": d.time_s.copy(),
        "speed_mps": d.speed_mps.copy(),
        "P_wheel_demand_kw": r.demand_w / KW,
        "P_wheel_kw": r.wheel_w / KW,
        "P_brake_kw": np.maximum(r.wheel_w - r.demand_w, 0.0) / KW,
        "P_final_drive_loss_kw": (p_in - r.wheel_w) / KW,
        "P_motor_mech_kw": r.motor_mech_w / KW,
        "P_motor_elec_kw": r.motor_elec_w / KW,
        "engine_on": on,
        ("P_engine_mech_kw" if parallel else "P_engine_elec_kw"): r.engine_w / KW,
        "P_fuel_kw": r.fuel_w / KW,
        f"E_{nm}_kwh": e[:-1] / J_PER_KWH,
        f"soc_{nm}": r.soc[:-1],
        f"P_{nm}_internal_kw": r.internal_w / KW,
        f"P_{nm}_loss_kw": (r.internal_w - r.terminal_w + r.grid_w) / KW,
        f"P_{nm}_grid_kw": r.grid_w / KW,
        f"P_{nm}_terminal_kw": r.terminal_w / KW,
        f"I_{nm}_cell_a": r.cell_current_a,
        "equivalence_factor": r.equivalence,
    }
    if prob.charger is not None:
        traj["P_charger_plug_kw"] = r.plug_w / KW
    par_extra: dict[str, Any] = {}
    if isinstance(r, ParallelRun):
        traj["gear"] = r.gear.copy()
        traj["P_motor_loss_kw"] = r.motor_loss_w / KW
        par_extra = {
            "gear_shifts": int(r.shifts),
            "replay": replay_parallel(inp, r),
            "terminal": terminal_check(inp, r),
        }
    held = max(float(inp.options.min_on_s), inp.min_on_s)  # the longer of the two holds
    off = f", least off-time {inp.min_off_s:g} s" if inp.min_off_s > 0 else ""
    out_extra: dict[str, Any] = {
        "equivalence_factor": float(s0),
        "equivalence_source": source,
        "soc_feedback": float(inp.options.soc_feedback),
        "min_on_s": held,
        "min_off_s": inp.min_off_s,
        "equivalence_range": [float(np.min(r.equivalence)), float(np.max(r.equivalence))],
        "fuel_kwh": fuel_j / J_PER_KWH,
        "fuel_l": fuel_l,
        "plug_kwh": plug_j / J_PER_KWH,
        "fuel_cost_eur_per_100km": fuel_eur * per100,
        "electricity_cost_eur_per_100km": elec_eur * per100,
        "component_costs_eur_per_100km": comp,
        "distance_m": d.distance_m,
        "vehicle_mass_kg": r.mass_kg,
        "brake_energy_kwh": float(dt @ np.maximum(r.wheel_w - r.demand_w, 0.0)) / J_PER_KWH,
        f"initial_soc_{nm}": float(r.soc[0]),
        f"final_soc_{nm}": float(r.soc[-1]),
        f"soc_range_used_{nm}": [float(np.min(r.soc)), float(np.max(r.soc))],
        "stored_energy_change_kwh": d_stored_j / J_PER_KWH,
        "fuel_l_per_100km_soc_corrected": fuel_corr_l * per100,
        "soc_correction_j_per_j": float(best),
        "engine_starts": int(r.starts),
        "engine_on_fraction": float(dt @ on) / float(np.sum(dt)),
        "engine_on_time_s": float(dt @ on),
        **par_extra,
        **dict(extra or {}),
    }
    msg = (
        f"ECMS (causal; equivalence factor {s0:.4g} from {source}, SOC feedback "
        f"{inp.options.soc_feedback:g} per unit SOC, least on-time {held:g} s{off}): "
        f"SOC {r.soc[0]:.4f} -> {r.soc[-1]:.4f}"
    )
    if par_extra:
        msg = f"parallel {msg}; {r.starts} engine starts, {par_extra['gear_shifts']} shifts"
        if not par_extra["terminal"]["met"]:
            msg += f"; {par_extra['terminal']['note']}"
        if not par_extra["replay"]["ok"]:
            msg += "; the replay does not agree (replay)"
    sol = Solution(
        method="ecms",
        status="optimal",
        sizes=prob.size_record(r.scales),
        costs_eur_per_100km={"operational": op, "component": comp_total, "total": op + comp_total},
        fuel_l_per_100km=fuel_l * per100,
        electricity_kwh_per_100km=plug_j / J_PER_KWH * per100,
        solve_time_s=solve_time_s,
        trajectories=traj,
        extra=out_extra,
        message=msg,
    )
    return study_record(sol, prob, inp.names, cycle)


def split_solution(
    inp: SplitInput,
    r: SplitRun,
    s0: float,
    source: str,
    *,
    solve_time_s: float = 0.0,
    extra: dict[str, Any] | None = None,
) -> Solution:
    """The record of a power-split run, in the power-split DP record's terms
    (``dp.formulations.power_split.solve_power_split_study``: its trajectory columns and
    sizes) with the controller's fields of ``solution``: the factor and its source, the SOC
    at both ends, the fuel corrected for the stored energy gained or lost (valued at the
    engine's best fuel per shaft joule over the DP's engine grid, a lower bound as for the
    parallel), the starts, the replay (``power_split.replay``) and the DP's terminal
    condition (at or above the initial SOC)."""
    m = inp.problem.model
    d = m.demand
    eco = m.economy
    b = m.buffer
    nm = inp.names.get("battery", b.name)
    dt = d.dt_s
    per100 = 1e5 / d.distance_m
    fuel_j = float(dt @ r.fuel_w)
    fuel_l = fuel_j / eco.fuel_energy_j_per_l
    e = stored_energy_j(b, 1.0, r.soc)
    d_stored_j = float(e[-1] - e[0])
    pts = inp.points
    p_on = pts["P_engine_w"][:, 1, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        per_j = np.where(p_on > 0, pts["P_fuel_w"][:, 1, :] / p_on, np.inf)
    best = float(np.min(per_j))
    fuel_corr_l = (fuel_j - best * d_stored_j) / eco.fuel_energy_j_per_l
    on = r.engine_on
    rpm = 60.0 / (2.0 * np.pi)
    traj = {
        "time_s": d.time_s.copy(),
        "speed_mps": d.speed_mps.copy(),
        "P_ring_demand_kw": m.ring_power_w / KW,
        "engine_on": on,
        "engine_speed_rpm": r.engine_speed_rad_s * rpm,
        "engine_torque_nm": r.engine_torque_nm,
        "mg1_speed_rpm": r.mg1_speed_rad_s * rpm,
        "P_engine_kw": r.engine_w / KW,
        "P_mg1_mech_kw": r.mg1_mech_w / KW,
        "P_mg2_mech_kw": r.mg2_mech_w / KW,
        "P_mg1_elec_kw": r.mg1_elec_w / KW,
        "P_mg2_elec_kw": r.mg2_elec_w / KW,
        "P_battery_kw": r.terminal_w / KW,
        f"P_{nm}_internal_kw": r.internal_w / KW,
        f"I_{nm}_cell_a": r.cell_current_a,
        "P_fuel_kw": r.fuel_w / KW,
        f"soc_{nm}": r.soc[:-1],
        "equivalence_factor": r.equivalence,
    }
    rp = replay(inp.problem, r)
    end = float(r.soc[-1])
    met = end >= float(r.soc[0]) - BISECTION_TOL
    terminal = {
        "condition": "at or above the initial SOC",
        "final_soc": end,
        "met": bool(met),
        "note": f"final SOC {end:.4f} "
        + (
            "at or above the initial SOC"
            if met
            else "not at or above the initial SOC (the causal controller does not hold the "
            "DP's terminal condition: fuel_l_per_100km_soc_corrected values the difference)"
        ),
    }
    held = max(float(inp.options.min_on_s), inp.min_on_s)
    out_extra: dict[str, Any] = {
        "topology": "power_split",
        "equivalence_factor": float(s0),
        "equivalence_source": source,
        "soc_feedback": float(inp.options.soc_feedback),
        "kinetic_share": KINETIC_SHARE,
        "min_on_s": held,
        "min_off_s": inp.min_off_s,
        "equivalence_range": [float(np.min(r.equivalence)), float(np.max(r.equivalence))],
        "fuel_kwh": fuel_j / J_PER_KWH,
        "fuel_l": fuel_l,
        "fuel_g": fuel_l * inp.fuel_density_kg_per_l * 1e3,
        "distance_m": d.distance_m,
        "vehicle_mass_kg": m.vehicle_mass_kg,
        "initial_soc": float(r.soc[0]),
        "final_soc": end,
        f"initial_soc_{nm}": float(r.soc[0]),
        f"final_soc_{nm}": end,
        f"soc_range_used_{nm}": [float(np.min(r.soc)), float(np.max(r.soc))],
        "stored_energy_change_kwh": d_stored_j / J_PER_KWH,
        "fuel_l_per_100km_soc_corrected": fuel_corr_l * per100,
        "soc_correction_j_per_j": best,
        "engine_starts": int(r.starts),
        "engine_on_fraction": float(dt @ on) / float(np.sum(dt)),
        "engine_on_time_s": float(dt @ on),
        "dp_grid": {
            "engine_speed_points": inp.problem.n_speed,
            "engine_torque_points": inp.problem.n_torque,
        },
        "replay": rp,
        "terminal": terminal,
        **dict(extra or {}),
    }
    msg = (
        f"power-split ECMS (causal; equivalence factor {s0:.4g} from {source}, SOC feedback "
        f"{inp.options.soc_feedback:g} per unit SOC, least on-time {held:g} s): SOC "
        f"{r.soc[0]:.4f} -> {end:.4f}; {r.starts} engine starts"
    )
    if not met:
        msg += f"; {terminal['note']}"
    if not rp["ok"]:
        msg += "; the replay does not agree (replay)"
    sizes: dict[str, dict[str, float]] = {name: {"scale": 1.0} for name in m.names.values()}
    for role in ("engine", "mg1", "mg2"):
        comp = getattr(m, role) if role == "engine" else getattr(m, role).comp
        sizes[m.names[role]]["power_kw"] = float(comp.max_power_kw)
    sizes[m.names["battery"]]["cells"] = float(b.n_cells)
    op = fuel_l * per100 * eco.fuel_eur_per_l
    return Solution(
        method="ecms",
        status="optimal",
        sizes=sizes,
        costs_eur_per_100km={"operational": op, "component": 0.0, "total": op},
        fuel_l_per_100km=fuel_l * per100,
        electricity_kwh_per_100km=0.0,
        solve_time_s=solve_time_s,
        trajectories=traj,
        extra=out_extra,
        message=msg,
    )


#: the replay's tolerances: fuel energy relative [-] (the same algebra: rounding only),
#: SOC [-] (the controller takes each step's current at its start, the replay integrates the
#: exact cell at constant power: of the order of the OCV's change over a step, 1e-5 here)
REPLAY_FUEL_REL_TOL = 1e-9
REPLAY_SOC_TOL = 1e-3


def replay_parallel(inp: EcmsInput, r: ParallelRun) -> dict[str, Any]:
    """The parallel run recomputed from its decisions by the model alone: the engine and
    motor at the run's gear sequence (``parallel_components``, as the convex method builds
    them for a sequence), the fuel ``quadratic_loss`` of the engine's powers where on, the
    motor's electrical power from its mechanical power (loss, inertia; its no-load loss where
    neither the wheels nor the engine turn it), the battery's net terminal power (plus the
    auxiliary load, less the charger's) replayed through the exact cell at constant power per
    interval (``physics.buffers.replay_constant_power``). Figures: the fuel [kWh] and its
    relative error, the final SOC and the largest SOC error against the run's, ``ok`` within
    ``REPLAY_FUEL_REL_TOL`` and ``REPLAY_SOC_TOL``."""
    prob = inp.problem
    d = prob.demand
    b = prob.buffers[0]
    s_m, s_e, s_b = r.scales["motor"], r.scales["combustion"], r.scales[b.name]
    comp = parallel_components(inp.study, inp.cycle, np.asarray(r.gear, int))
    eng, mot = comp.engine, comp.motor
    on = r.engine_on > 0
    fuel = np.where(
        on, quadratic_loss(r.engine_w, eng.fuel_c0_w, eng.fuel_c1, eng.fuel_c2_per_w, scale=s_e), 0
    )
    moving = (np.asarray(d.wheel_power_fixed_w) != 0) | (np.asarray(d.wheel_power_per_kg_w) != 0)
    loss = np.where(moving | on, mot.loss_w(r.motor_mech_w, s_m), np.asarray(mot.loss_a0_w) * s_m)
    inertia = (mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * s_m) * np.asarray(
        mot.kinetic_rate_rad2_s3
    )
    aux = np.broadcast_to(np.asarray(prob.auxiliary_power_w, float), (d.n,))
    terminal = r.motor_mech_w + loss + inertia + aux - r.grid_w
    cells = s_b * b.n_cells
    rp = replay_constant_power(
        float(r.soc[0]) * b.cell_charge_max_c,
        terminal / cells,
        d.dt_s,
        u0_v=b.cell_u0_v,
        capacitance_f=b.cell_capacitance_f,
        resistance_ohm=b.cell_resistance_ohm,
    )
    soc = rp["charge_c"] / b.cell_charge_max_c
    fuel_j = float(d.dt_s @ fuel)
    run_j = float(d.dt_s @ r.fuel_w)
    fuel_err = abs(fuel_j - run_j) / max(abs(run_j), 1.0)
    soc_err = float(np.max(np.abs(soc - r.soc))) if np.all(np.isfinite(soc)) else float("inf")
    return {
        "fuel_kwh": fuel_j / J_PER_KWH,
        "fuel_rel_error": fuel_err,
        "final_soc": float(soc[-1]),
        "max_soc_error": soc_err,
        "ok": bool(fuel_err <= REPLAY_FUEL_REL_TOL and soc_err <= REPLAY_SOC_TOL),
    }


def terminal_check(inp: EcmsInput, r: Run) -> dict[str, Any]:
    """The study's terminal condition as the DP has it: the final SOC in
    ``solver.final_soc_min`` / ``final_soc_max`` when given, else at or above the initial SOC
    (within ``BISECTION_TOL``); ``met`` and a ``note`` saying by how much it is missed."""
    sol = inp.study.solver if inp.study is not None else None
    lo = getattr(sol, "final_soc_min", None)
    hi = getattr(sol, "final_soc_max", None)
    end = float(r.soc[-1])
    if lo is None and hi is None:
        lo, hi, what = float(r.soc[0]) - BISECTION_TOL, None, "at or above the initial SOC"
    else:
        what = f"in the final window [{lo}, {hi}]"
    low = lo is not None and end < lo
    high = hi is not None and end > hi
    met = not (low or high)
    note = (
        f"final SOC {end:.4f} {what}"
        if met
        else f"final SOC {end:.4f} not {what} (the causal controller does not hold the DP's "
        "terminal condition: fuel_l_per_100km_soc_corrected values the difference)"
    )
    return {"condition": what, "final_soc": end, "met": bool(met), "note": note}


def solve_ecms_study(
    study: Study,
    cycle: Cycle,
    file: str | None = None,
    *,
    s0: float | None = None,
    source: str | None = None,
) -> Solution:
    """Simulate the controller on the study's cycle at factor ``s0`` (None: the study's
    ``solver.ecms.equivalence`` when a number, else the bisection on this cycle)."""
    t0 = time.perf_counter()
    inp = prepare(study, cycle, file)
    extra: dict[str, Any] = {}
    eq = inp.options.equivalence
    if s0 is None:
        if isinstance(eq, (int, float)):
            s0, source = float(eq), "solver.ecms.equivalence"
        elif eq == "bisection":
            s0, extra["bisection"] = bisection_factor(inp)
            source = "bisection"
        else:
            raise ConfigError(
                "equivalence: convex needs the convex solve first (method ecms runs it)",
                file=file,
                path="solver.ecms.equivalence",
            )
    r = run(inp, s0)
    return solution(
        inp,
        r,
        s0,
        source or "given",
        cycle,
        solve_time_s=time.perf_counter() - t0,
        extra=extra,
    )
