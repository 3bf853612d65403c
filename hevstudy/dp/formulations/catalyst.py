"""The series topology with the catalyst temperature as a second DP state: cold-start
emissions (issue 25, item 3).

States (SOC [-], catalyst temperature [C]) on a tensor grid, solved by the n-state engine's
separable path (``engine_nd.SeparableProblemND``): the SOC moves with its own value and the
control (the one-state series DP's battery: pack OCV linear in SOC, constant resistance, the
current limits and their reason codes), the catalyst temperature with its own value and the
control (``physics.catalyst.catalyst_step``, exact over a stage at the control's fuel power
and load). The controls, modes (start penalty, least on/off times), stage costs and reasons are
the one-state series DP's (``series.from_problem``), so both share one model of the drive side.

Objective: fuel + electricity [EUR] (the series DP's) + the weighted tailpipe emissions,
``sum_s w_s m_s`` with ``w_s`` [g of fuel per g of species s, ``emissions.catalyst.<s>.
weight_g_per_g``] valued at the fuel's price per gram. The tailpipe mass of a stage is the
engine-out flow (emission index over the load times the fuel's mass flow) times ``1 - eta``,
eta the light-off curve's trapezoid over the stage's start and end temperature
(``physics.catalyst.tailpipe_step_g``): a state-dependent cost part of the catalyst state. With
every weight 0 the DP is the fuel-only series DP (the catalyst state then only reports).

The temperature grid runs from min(ambient, initial) (the catalyst never cools below the
ambient) to the hottest exhaust gas (it never heats above it), ``solver.options.
catalyst_temperature_points`` points; its final window is free. The record adds engine-out and
tailpipe g/km per species, the light-off times (the first time each species' T_50 is reached),
the catalyst temperature (``T_catalyst_c``) and the replay of the emissions by
``physics.catalyst.replay`` (Runge-Kutta along the stored trajectory, no DP grid) with its
largest gap to the DP's figures (``catalyst_replay``).

Entry points: :func:`from_problem`, :func:`solve_catalyst` (a ``Problem``),
:func:`prepare_catalyst_study` / :func:`solve_catalyst_study` (a study).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hevstudy.dp import kernels as K
from hevstudy.dp.engine import StateGrid, with_notes
from hevstudy.dp.engine_nd import (
    SeparableProblemND,
    SeparableStage,
    solve_nd,
)
from hevstudy.dp.formulations import electric as el
from hevstudy.dp.formulations import series
from hevstudy.dp.formulations.common import with_stage_time
from hevstudy.dp.formulations.series_thermal import (
    check_two_state_work,
    one_state_view,
    two_state_solution,
)
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.physics import catalyst as pc
from hevstudy.powertrain.checks import with_model_fit
from hevstudy.powertrain.problem import Problem
from hevstudy.results.solution import Solution

#: catalyst temperature points when ``solver.options.catalyst_temperature_points`` is not given
TEMPERATURE_POINTS = 41
#: Runge-Kutta sub-steps per model interval of the record's replay [-]
REPLAY_SUBSTEPS = 20


def catalyst_of_study(study: Any) -> pc.Catalyst:
    """The study's ``emissions.catalyst`` as the physics model (SI units, the fuel's LHV)."""
    c = study.emissions.catalyst
    if c is None:
        raise ConfigError("the catalyst DP needs emissions.catalyst", path="emissions.catalyst")
    species = tuple(
        pc.Species(
            name=name,
            load=np.asarray(sp.load, float),
            index_g_per_kg=np.asarray(sp.engine_out_g_per_kg, float),
            light_off_c=float(sp.light_off_c),
            width_k=float(sp.light_off_width_k),
            max_conversion=float(sp.max_conversion),
        )
        for name, sp in ((n, getattr(c, n)) for n in pc.SPECIES)
    )
    return pc.Catalyst(
        heat_capacity_j_per_k=float(c.heat_capacity_j_per_k),
        loss_w_per_k=float(c.loss_w_per_k),
        ambient_c=float(c.ambient_c),
        initial_c=float(c.ambient_c if c.initial_c is None else c.initial_c),
        gas_load=np.asarray(c.gas_load, float),
        gas_temperature_c=np.asarray(c.gas_temperature_c, float),
        air_fuel_ratio=float(c.air_fuel_ratio),
        gas_cp_j_per_kg_k=float(c.gas_cp_j_per_kg_k),
        lhv_j_per_kg=float(study.prices.fuel_lhv_mj_per_kg) * 1e6,
        species=species,
    )


def weights_of_study(study: Any) -> dict[str, float]:
    """``emissions.catalyst.<species>.weight_g_per_g`` by species [g fuel per g]."""
    c = study.emissions.catalyst
    return {n: float(getattr(c, n).weight_g_per_g) for n in pc.SPECIES}


def temperature_top_c(study: Any) -> float:
    """The top of the temperature grid (``temperature_max_c``, else the hottest gas) [C]."""
    c = study.emissions.catalyst
    return float(max(c.gas_temperature_c) if c.temperature_max_c is None else c.temperature_max_c)


@dataclass(frozen=True)
class CatalystDP:
    """The two-state problem and what its solution needs; per (stage, mode, column) arrays."""

    base: series.SeriesDP
    problem: SeparableProblemND
    catalyst: pc.Catalyst
    weights_g_per_g: dict[str, float]
    fuel_eur_per_g: float
    fuel_w: np.ndarray  # (S, n_m, n_u) [W]
    load: np.ndarray  # (S, n_m, n_u) EGU power / its largest [-]
    heat_w_per_k: np.ndarray  # (S, n_m, n_u) exhaust m_dot c_p [W/K]
    gas_c: np.ndarray  # (S, n_m, n_u) [C]
    engine_out_g_per_s: dict[str, np.ndarray]  # per species, (S, n_m, n_u)


def from_problem(
    prob: Problem,
    cat: pc.Catalyst,
    *,
    weights_g_per_g: Mapping[str, float],
    fuel_eur_per_g: float,
    names: Mapping[str, str] | None = None,
    n_soc: int = 101,
    n_temp: int = TEMPERATURE_POINTS,
    t_top_c: float | None = None,
    n_u: int = 101,
    n_brake: int = 20,
    soc_initial: float | None = None,
    start_penalty_eur: float = 0.0,
    max_stage_s: float = el.MAX_STAGE_S,
    window: tuple[float, float] | None = None,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
) -> CatalystDP:
    """The two-state problem (module docstring); the one-state tables are built by
    ``series.from_problem`` with the same arguments."""
    if prob.engine is None:
        raise ConfigError("the catalyst DP needs an EGU", path="components")
    if n_temp < 2:
        raise ConfigError(
            "needs at least 2 points", path="solver.options.catalyst_temperature_points"
        )
    b = el.single_buffer(prob)
    base = series.from_problem(
        prob,
        names=names,
        n_soc=n_soc,
        n_u=n_u,
        n_brake=n_brake,
        soc_initial=soc_initial,
        start_penalty_eur=start_penalty_eur,
        max_stage_s=max_stage_s,
        min_on_s=min_on_s,
        min_off_s=min_off_s,
    )
    side, sig = base.side, base.signals
    of_base = base.held.base if base.held is not None else np.arange(sig.drive_w.shape[1])
    tab = base.problem.tables
    n_m = int(base.problem.modes.n)
    dt = side.stages.dt_s
    s_g = side.scales["engine"]
    p_max = prob.engine.power_max_w * s_g
    on = np.asarray(sig.engine_on, bool)[:, of_base]
    fuel = np.where(on, np.asarray(sig.fuel_w, float)[:, of_base], 0.0)
    load = np.where(on, np.asarray(sig.engine_w, float)[:, of_base] / p_max, 0.0)
    heat = pc.exhaust_heat_rate_w_per_k(cat, fuel)
    gas = pc.gas_temperature_c(cat, load)
    out = {sp.name: pc.engine_out_g_per_s(cat, sp, fuel, load) for sp in cat.species}
    eur_per_g = {
        sp.name: float(weights_g_per_g.get(sp.name, 0.0)) * fuel_eur_per_g for sp in cat.species
    }
    t_lo = min(cat.ambient_c, cat.initial_c)
    t_hi = float(np.max(cat.gas_temperature_c)) if t_top_c is None else float(t_top_c)
    if t_hi <= max(t_lo, cat.initial_c):
        raise ConfigError(
            f"the catalyst temperature grid's top ({t_hi:g} C) must lie above the ambient and "
            f"initial temperature",
            path="emissions.catalyst.temperature_max_c",
        )
    t_grid = StateGrid(t_lo, t_hi, int(n_temp))
    t_pts = t_grid.points[:, None, None]
    soc_pts = side.grid.points[:, None, None]
    p_net = np.asarray(sig.drive_w, float)[:, of_base]  # (S, n_m, n_u) from storage [W]
    cost = np.ascontiguousarray(np.asarray(tab.cost, float))
    reason = np.ascontiguousarray(np.asarray(sig.reason, np.int8)[:, of_base])
    tr = el.pack_transition(b, side.scales[b.name])
    sp_soc, sp_voc = np.asarray(tr.soc, float), np.asarray(tr.voc_V, float)
    dvoc = float(sp_voc[1] - sp_voc[0]) / float(sp_soc[1] - sp_soc[0])
    r0 = float(tr.r_dis_ohm[0])
    weighted = any(v > 0 for v in eur_per_g.values())

    def soc_move(k: int, soc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The one-state kernel's battery (``series_thermal``'s model at constant R)."""
        p = p_net[k]
        voc = sp_voc[0] + dvoc * (soc - sp_soc[0])
        disc = voc * voc - 4.0 * r0 * p
        with np.errstate(invalid="ignore", divide="ignore"):
            ib = np.where(disc >= 0, 2.0 * p / (voc + np.sqrt(np.maximum(disc, 0.0))), 0.0)
        shape = np.broadcast_shapes(np.shape(soc), p.shape)
        r = np.zeros(shape, np.int8)
        r[np.broadcast_to(disc < 0, shape)] = K.REASON_BATTERY_POWER
        free = r == 0
        dis = np.broadcast_to(p > 0, shape) & (np.abs(ib) > tr.i_max_dis_A)
        chg = np.broadcast_to(p <= 0, shape) & (np.abs(ib) > tr.i_max_chg_A)
        r[free & dis] = K.REASON_BATTERY_DISCHARGE_CURRENT
        r[free & chg] = K.REASON_BATTERY_CHARGE_CURRENT
        return np.broadcast_to(soc - ib * (dt[k] / tr.capacity_As), shape), r

    def cat_move(k: int, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Next temperature (held in the grid: rounding of the exact step) and the weighted
        tailpipe cost [EUR] from temperatures T."""
        Tn = np.clip(pc.catalyst_step(T, heat[k], gas[k], dt[k], cat), t_lo, t_hi)
        c = np.zeros(Tn.shape)
        if weighted:
            for sp in cat.species:
                w = eur_per_g[sp.name]
                if w > 0:
                    eta0 = pc.conversion_efficiency(T, sp)
                    eta1 = pc.conversion_efficiency(Tn, sp)
                    c = c + w * pc.tailpipe_step_g(out[sp.name][k], eta0, eta1, dt[k])
        return Tn, c

    def stage(k: int) -> SeparableStage:
        x_soc, r_soc = soc_move(k, soc_pts)
        x_t, c_t = cat_move(k, t_pts)
        return SeparableStage(
            next_states=(np.ascontiguousarray(x_soc), x_t),
            reasons=(r_soc, np.zeros(x_t.shape, np.int8)),
            cost=cost[k],
            reason=reason[k],
            state_costs=(np.zeros(x_soc.shape), c_t),
        )

    def next_point(k: int, i: int, x: float):
        if i == 0:
            nx, r = soc_move(k, np.array(float(x)))
            return np.asarray(nx), r, np.zeros((n_m, p_net.shape[2]))
        Tn, c = cat_move(k, np.array(float(x)))
        return Tn, np.zeros(Tn.shape, np.int8), c

    win = side.window if window is None else (float(window[0]), float(window[1]))
    terminal = None
    if side.shortfall_eur_per_soc > 0:

        def terminal(xs: tuple[np.ndarray, ...], mode: int) -> np.ndarray:
            x = np.broadcast_arrays(*xs)[0]
            return side.terminal_cost(x, mode)

    problem = SeparableProblemND(
        grids=(side.grid, t_grid),
        n_stages=side.n,
        controls=(np.arange(side.n_cols, dtype=float),),
        stage=stage,
        next_point=next_point,
        x0=(side.x0, cat.initial_c),
        windows=(win, (t_lo, t_hi)),
        modes=base.problem.modes,
        mode0=base.problem.mode0,
        reason_names={**tab.reason_names, **series.REASON_NAMES},
        terminal_cost=terminal,
        stage_costs=lambda k: (cost[k], reason[k]),
    )
    return CatalystDP(
        base=base,
        problem=problem,
        catalyst=cat,
        weights_g_per_g={sp.name: float(weights_g_per_g.get(sp.name, 0.0)) for sp in cat.species},
        fuel_eur_per_g=float(fuel_eur_per_g),
        fuel_w=fuel,
        load=load,
        heat_w_per_k=heat,
        gas_c=gas,
        engine_out_g_per_s=out,
    )


def emissions_record(
    cat: pc.Catalyst,
    time_s: np.ndarray,
    dt_s: np.ndarray,
    temperature_c: np.ndarray,
    engine_out_g_per_s: Mapping[str, np.ndarray],
    distance_m: float,
    weights_g_per_g: Mapping[str, float],
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The record's emission figures from per-stage engine-out flows [g/s] and the stage
    boundary temperatures (N+1) [C] by the DP's own rule: (extra fields, per-stage tailpipe
    flows [g/s])."""
    km = distance_m / 1e3
    T0, T1 = temperature_c[:-1], temperature_c[1:]
    extra: dict[str, Any] = {}
    rates: dict[str, np.ndarray] = {}
    weighted = 0.0
    light = {}
    for sp in cat.species:
        r = np.asarray(engine_out_g_per_s[sp.name], float)
        tail = pc.tailpipe_step_g(
            r, pc.conversion_efficiency(T0, sp), pc.conversion_efficiency(T1, sp), dt_s
        )
        rates[sp.name] = tail / dt_s
        extra[f"engine_out_{sp.name}_g_per_km"] = float(r @ dt_s) / km
        extra[f"tailpipe_{sp.name}_g_per_km"] = float(tail.sum()) / km
        weighted += float(weights_g_per_g.get(sp.name, 0.0)) * float(tail.sum())
        t_end = np.append(time_s, time_s[-1] + dt_s[-1]) if time_s.size else time_s
        light[sp.name] = pc.light_off_time_s(t_end, temperature_c, sp.light_off_c)
    extra["catalyst_light_off_s"] = light
    extra["catalyst_light_off_c"] = {sp.name: sp.light_off_c for sp in cat.species}
    extra["catalyst_initial_c"] = float(temperature_c[0])
    extra["catalyst_max_c"] = float(np.max(temperature_c))
    extra["emission_weights_g_per_g"] = dict(weights_g_per_g)
    extra["emission_weighted_g_fuel_eq"] = weighted
    return extra, rates


def replay_check(
    cat: pc.Catalyst,
    fuel_kw: np.ndarray,
    engine_kw: np.ndarray,
    engine_max_kw: float,
    dt_s: np.ndarray,
    distance_m: float,
    record: Mapping[str, Any],
    temperature_c: np.ndarray,
) -> dict[str, Any]:
    """``physics.catalyst.replay`` along the record's per-interval fuel and EGU power, and its
    gaps to the record: the largest relative gap of a tailpipe figure and the largest
    temperature gap [K]."""
    load = np.where(np.asarray(fuel_kw) > 0, np.asarray(engine_kw) / engine_max_kw, 0.0)
    rp = pc.replay(cat, np.asarray(fuel_kw) * 1e3, load, dt_s, substeps=REPLAY_SUBSTEPS)
    km = distance_m / 1e3
    tail = {k: v / km for k, v in rp.tailpipe_g.items()}
    eo = {k: v / km for k, v in rp.engine_out_g.items()}
    gaps = []
    for k, v in tail.items():
        rec = float(record[f"tailpipe_{k}_g_per_km"])
        gaps.append(abs(rec - v) / max(abs(v), 1e-12))
    for k, v in eo.items():
        rec = float(record[f"engine_out_{k}_g_per_km"])
        gaps.append(abs(rec - v) / max(abs(v), 1e-12))
    return {
        "method": f"Runge-Kutta 4, {REPLAY_SUBSTEPS} sub-steps per interval, Simpson's rule",
        "tailpipe_g_per_km": tail,
        "engine_out_g_per_km": eo,
        "max_relative_gap": float(max(gaps)),
        "max_temperature_gap_k": float(np.max(np.abs(rp.temperature_c - temperature_c))),
    }


def solve_catalyst(
    prob: Problem,
    cat: pc.Catalyst,
    *,
    weights_g_per_g: Mapping[str, float],
    fuel_eur_per_g: float,
    names: Mapping[str, str] | None = None,
    n_soc: int = 101,
    n_temp: int = TEMPERATURE_POINTS,
    t_top_c: float | None = None,
    n_u: int = 101,
    n_brake: int = 20,
    soc_initial: float | None = None,
    start_penalty_eur: float = 0.0,
    penalty_eur: float = 1e4,
    max_stage_s: float = el.MAX_STAGE_S,
    window: tuple[float, float] | None = None,
    memory_limit_bytes: int | None = None,
    min_on_s: float = 0.0,
    min_off_s: float = 0.0,
) -> Solution:
    """Energy management of a fixed series design by the SOC x catalyst-temperature DP: the
    ``Solution`` of ``electric.solution`` with the emission figures (module docstring)."""
    t0 = time.perf_counter()
    dp = from_problem(
        prob,
        cat,
        weights_g_per_g=weights_g_per_g,
        fuel_eur_per_g=fuel_eur_per_g,
        names=names,
        n_soc=n_soc,
        n_temp=n_temp,
        t_top_c=t_top_c,
        n_u=n_u,
        n_brake=n_brake,
        soc_initial=soc_initial,
        start_penalty_eur=start_penalty_eur,
        max_stage_s=max_stage_s,
        window=window,
        min_on_s=min_on_s,
        min_off_s=min_off_s,
    )
    side, sig = dp.base.side, dp.base.signals
    try:
        res = solve_nd(dp.problem, memory_limit_bytes=memory_limit_bytes, penalty=penalty_eur)
    except InfeasibleDesign as exc:
        raise InfeasibleDesign(with_stage_time(exc.message, side), hint=exc.hint) from None
    modes_used = np.asarray(res.mode, np.int64)  # before unholding: the tables' own modes
    if dp.base.held is not None:
        res = replace(res, mode=dp.base.held.base[modes_used])
    st = side.stages
    win = dp.problem.windows[0]
    one = one_state_view(res, side, win)
    w = dp.weights_g_per_g
    what = (
        "fuel only"
        if not any(v > 0 for v in w.values())
        else ("fuel + " + " + ".join(f"{v:g} g/g {k.upper()}" for k, v in w.items() if v > 0))
    )
    note = side.terminal_note if window is None else f"final SOC window {list(win)} as given"
    msg = with_notes(
        f"series DP with the catalyst temperature (SOC x temperature {side.grid.n} x "
        f"{dp.problem.grids[1].n}; EGU or charger power; objective {what}); {note}",
        one,
    )
    losses = series.losses_record(side.names, None, None, True)
    sol = two_state_solution(dp.base, one, msg, time.perf_counter() - t0, res.setup_s, losses)
    # the emissions by the DP's rule along its own path
    s_idx = np.arange(st.n)
    j_idx = res.u_index[:, 0].astype(np.int64)
    m_idx = modes_used[1:]
    T = np.asarray(res.x[:, 1], float)
    out = {k: v[s_idx, m_idx, j_idx] for k, v in dp.engine_out_g_per_s.items()}
    t_stage = prob.demand.time_s[st.interval] + (np.arange(st.n) - st.start[st.interval]) * st.dt_s
    em, tail_rates = emissions_record(
        dp.catalyst, t_stage, st.dt_s, T, out, prob.demand.distance_m, w
    )
    traj = dict(sol.trajectories)
    traj["T_catalyst_c"] = T[np.asarray(st.start)]
    for k, v in tail_rates.items():
        traj[f"tailpipe_{k}_g_per_s"] = st.per_interval(v)
        traj[f"engine_out_{k}_g_per_s"] = st.per_interval(out[k])
    extra = dict(sol.extra)
    extra.pop("reachable_final_state", None)  # the n-state engine does not compute it
    extra.update(em)
    # the warm-up from the first start: a DP may light the catalyst off late yet fast
    on = np.asarray(sig.engine_on, bool)[s_idx, np.asarray(res.mode[1:], np.int64), j_idx]
    first = float(t_stage[np.argmax(on)]) if on.any() else None
    extra["engine_first_start_s"] = first
    extra["catalyst_warmup_s"] = {
        k: (None if v is None or first is None else float(v) - first)
        for k, v in em["catalyst_light_off_s"].items()
    }
    extra["emission_cost_eur"] = side.prob.economy.to_eur(
        float(em["emission_weighted_g_fuel_eq"] * dp.fuel_eur_per_g), electricity=False
    )
    extra["final_window"] = list(win)
    extra["dp_grid"] = [int(side.grid.n), int(dp.problem.grids[1].n), int(side.n_u)]
    extra["dp_memory_bytes"] = int(res.memory_bytes)
    extra["dp_catalyst_step_k"] = float(dp.problem.grids[1].step)
    # the replay: per model interval at its mean fuel and EGU power, no DP grid
    T_iv = T[np.append(st.start, st.n)]
    extra["catalyst_replay"] = replay_check(
        dp.catalyst,
        np.asarray(traj["P_fuel_kw"], float),
        np.asarray(traj["P_engine_elec_kw"], float),
        prob.engine.power_max_w * side.scales["engine"] / 1e3,  # type: ignore[union-attr]
        np.asarray(prob.demand.dt_s, float),
        prob.demand.distance_m,
        extra,
        T_iv,
    )
    return replace(sol, trajectories=traj, extra=extra)


def _arguments(study: Any, cycle: Any, file: str | None) -> tuple[Problem, dict, dict]:
    prob, names, kw = series.study_arguments(study, cycle, file)
    kw.pop("method")  # the n-state engine's level sets take the final window
    for key in ("motor_map", "egu_map"):
        if kw.pop(key, None) is not None:
            raise ConfigError(
                "the catalyst DP reads the fitted loss models (dp_losses: model)",
                file=file,
                path="solver.options.dp_losses",
            )
    opts = dict(study.solver.options or {})
    kw["n_temp"] = int(opts.get("catalyst_temperature_points", TEMPERATURE_POINTS))
    kw["t_top_c"] = temperature_top_c(study)
    kw["weights_g_per_g"] = weights_of_study(study)
    # a gram of fuel as the objective values it (the start penalty's price, series DP)
    kw["fuel_eur_per_g"] = prob.economy.fuel_price_per_g(float(study.prices.fuel_density_kg_per_l))
    return prob, names, kw


def prepare_catalyst_study(study: Any, cycle: Any, file: str | None = None) -> CatalystDP:
    """The two-state problem of a series study with a catalyst, not solved (``validate``),
    its work and memory checked against ``limits``."""
    prob, _, kw = _arguments(study, cycle, file)
    kw.pop("penalty_eur")
    try:
        dp = from_problem(prob, catalyst_of_study(study), **kw)
    except ConfigError as exc:
        raise exc.in_file(file) from None
    check_two_state_work(dp.problem, study, file, what="catalyst", second="catalyst temperature")
    return dp


def solve_catalyst_study(study: Any, cycle: Any, file: str | None = None) -> Solution:
    """Solve a series study with ``emissions.catalyst`` by the two-state DP; the record as the
    one-state series DP's with the emission figures."""
    prob, names, kw = _arguments(study, cycle, file)
    try:
        sol = solve_catalyst(
            prob,
            catalyst_of_study(study),
            memory_limit_bytes=int(study.limits.dp_memory_mb * 1e6),
            **kw,
        )
    except ConfigError as exc:
        raise exc.in_file(file) from None
    sol = series._study_record(sol, prob, names, cycle)
    return with_model_fit(sol, study)


def has_catalyst(study: Any) -> bool:
    """True when the study has ``emissions.catalyst``."""
    return getattr(study.emissions, "catalyst", None) is not None


__all__ = [
    "TEMPERATURE_POINTS",
    "CatalystDP",
    "catalyst_of_study",
    "emissions_record",
    "from_problem",
    "has_catalyst",
    "prepare_catalyst_study",
    "replay_check",
    "solve_catalyst",
    "solve_catalyst_study",
]
