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
    simulate,
    soc_window,
)
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.physics.buffers import cell_energy_from_charge
from hevstudy.powertrain import problem as P
from hevstudy.powertrain.model import study_problem
from hevstudy.powertrain.record import study_record
from hevstudy.results.solution import Solution
from hevstudy.schemas.study import Study

#: bisection on the design cycle: the bracket of the factor [-], iterations, SOC tolerance [-]
BISECTION_BRACKET = (1.0, 6.0)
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


def prepare(study: Study, cycle: Cycle, file: str | None = None) -> EcmsInput:
    """The model and every check that needs no simulation (``validate``): series topology
    with an EGU, one buffer, every size fixed (bad input naming the free ones)."""
    if study.topology != "series":
        raise ConfigError(
            "method ecms is built for the series topology only", file=file, path="topology"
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
    return EcmsInput(prob, names, soc0, pen, study.solver.ecms)


def settings(inp: EcmsInput, s0: float) -> Settings:
    """The controller's settings at factor ``s0`` with the study's options."""
    o = inp.options
    return Settings(
        s0=float(s0),
        soc_feedback=float(o.soc_feedback),
        min_on_s=float(o.min_on_s),
        start_penalty_j=inp.start_penalty_j,
        control_points=int(o.control_points),
    )


def run(inp: EcmsInput, s0: float) -> Run:
    """Simulate the study's cycle at factor ``s0``."""
    return simulate(inp.problem, settings(inp, s0), soc_initial=inp.soc_initial, names=inp.names)


def bisection_factor(inp: EcmsInput) -> tuple[float, dict[str, Any]]:
    """The factor s0 at which the controller (with its SOC feedback) ends the design cycle at
    its initial SOC, by bisection on ``BISECTION_BRACKET`` (the final SOC rises with s0: a
    dearer stored joule makes the EGU run more); a factor at which the simulation is
    infeasible counts as too low (the buffer ran empty). Returns (s0, the search's record)."""
    target = inp.soc_initial

    def end(s: float) -> float:
        try:
            return float(run(inp, s).soc[-1]) - target
        except InfeasibleDesign:
            return -np.inf

    lo, hi = BISECTION_BRACKET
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
            hi = mid
    return mid, {"steps": steps, "final_soc_error": f_mid, "bracket": [lo, hi]}


def stored_energy_j(b: P.Buffer, scale: float, soc: float | np.ndarray) -> np.ndarray:
    """Pack energy at SOC ``soc`` [J] (eq. 14)."""
    q = np.asarray(soc, float) * b.cell_charge_max_c
    return scale * b.n_cells * cell_energy_from_charge(q, b.cell_u0_v, b.cell_capacitance_f)


def solution(
    inp: EcmsInput,
    r: Run,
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
    best fuel per electrical joule ``1 + a1 + 2 sqrt(a0 a2)``, ``soc_correction_j_per_j``)."""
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
    fuel_eur = fuel_l * eco.fuel_price_eur_per_l
    elec_eur = plug_j / J_PER_KWH * eco.electricity_price_eur_per_kwh
    op = (fuel_eur + elec_eur) * per100
    comp = prob.component_costs_eur_per_100km(r.scales)
    comp_total = float(sum(comp.values()))
    s_b = r.scales[nm]
    e = stored_energy_j(b, s_b, r.soc)
    d_stored_j = float(e[-1] - e[0])
    eng = prob.engine
    assert eng is not None  # check_problem
    # a stored joule gained or lost is valued at the EGU's best fuel per electrical joule, as
    # the series DP buys back a final shortfall (not at s0: the convex co-state lies above it)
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
        "P_engine_elec_kw": r.engine_w / KW,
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
    out_extra: dict[str, Any] = {
        "equivalence_factor": float(s0),
        "equivalence_source": source,
        "soc_feedback": float(inp.options.soc_feedback),
        "min_on_s": float(inp.options.min_on_s),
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
        **dict(extra or {}),
    }
    msg = (
        f"ECMS (causal; equivalence factor {s0:.4g} from {source}, SOC feedback "
        f"{inp.options.soc_feedback:g} per unit SOC, least on-time {inp.options.min_on_s:g} s): "
        f"SOC {r.soc[0]:.4f} -> {r.soc[-1]:.4f}"
    )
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
