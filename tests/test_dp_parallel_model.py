"""The parallel DP generated from the model (``dp.formulations.parallel``) against independent
references: a fine-grid DP written here from the model's fields on a 30 s horizon, the convex
method on the same fixed design with its gears and engine schedule, and the convex's cost
with gears and engine free.

The design is ``configs/phev_parallel.yaml`` at its convex optimum (the sizes of
``hevstudy run configs/phev_parallel.yaml``: motor 0.5664, engine 1.0989, battery 1.8707 with
the signed motor c1 shipped before issue 23; 0.5667, 1.0985, 1.8720 with c1_abs, kept: a design
0.1 % from the optimum serves as well), fixed by overrides.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.solve import solve_convex
from hevstudy.cycles.core import Cycle
from hevstudy.cycles.library import load_cycle
from hevstudy.dp.formulations import parallel as par
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import (
    RPM,
    parallel_components,
    parallel_gears,
    parallel_overall_ratios,
    parallel_problem,
)
from hevstudy.schemas.load import load_study

ROOT = Path(__file__).resolve().parent.parent
CONFIG = ROOT / "configs" / "phev_parallel.yaml"
SIZES = [
    "components.motor.scale=0.566363964406542",
    "components.engine.scale=1.0988735199488646",
    "components.battery.scale=1.8707474822940786",
]
#: one commute leg and one hour of charging: WLTC 3b once, parked 1 h at 600 s steps
SHORT = [
    "cycle.repeat=1",
    "cycle.parking=[{at_s: 1800, duration_s: 3600, charging: true, dt_s: 600}]",
]


def _study(extra=()):
    return load_study(CONFIG, overrides=SIZES + SHORT + list(extra))


# --------------------------------------------------------------------------------------------
# the model per gear
# --------------------------------------------------------------------------------------------


def test_components_at_the_schedule_are_the_convex_models():
    study = _study()
    cycle = mission_cycle(study, CONFIG.parent)
    prob, _ = parallel_problem(study, cycle)
    parts = parallel_components(study, cycle, parallel_gears(study, cycle))
    for f in (
        "speed_rad_s",
        "loss_a0_w",
        "loss_a1",
        "loss_a2_per_w",
        "power_max_w",
        "power_min_w",
        "kinetic_rate_rad2_s3",
    ):
        assert np.array_equal(getattr(parts.motor, f), getattr(prob.motor, f))
    for f in ("speed_rad_s", "fuel_c0_w", "fuel_c1", "fuel_c2_per_w", "power_max_w"):
        assert np.array_equal(getattr(parts.engine, f), getattr(prob.combustion, f))


def test_over_speed_marks_by_hand():
    """Gear 1 (3.6 x 3.7 / 0.30 m = 44.4 rad per metre): the motor (8594 rpm = 900.0 rad/s)
    over-speeds above 20.27 m/s, the engine (6500 rpm = 680.7 rad/s) above 15.33 m/s."""
    study = _study()
    cycle = mission_cycle(study, CONFIG.parent)
    n = cycle.n_samples - 1
    k1 = parallel_overall_ratios(study)[0]
    assert k1 == pytest.approx(3.6 * 3.7 / 0.30)
    g1 = parallel_components(study, cycle, np.ones(n, int))
    v = cycle.intervals().speed_mps
    assert np.array_equal(g1.motor_over_speed, v * k1 > 8594 * RPM * (1 + 1e-9))
    assert np.array_equal(g1.engine_over_speed, v * k1 > 6500 * RPM * (1 + 1e-9))
    assert g1.motor_over_speed.any() and (g1.engine_over_speed & ~g1.motor_over_speed).any()
    # the models keep zero limits there (what the convex sees)
    assert np.all(g1.motor.power_max_w[g1.motor_over_speed] == 0)
    assert np.all(g1.engine.power_max_w[g1.engine_over_speed] == 0)


# --------------------------------------------------------------------------------------------
# (a) a 30 s horizon against a fine-grid DP written from the model's fields
# --------------------------------------------------------------------------------------------


def _slice_cycle(a: int, b: int) -> Cycle:
    """WLTC 3b samples a..b (b - a intervals), level, no charger."""
    c = load_cycle("wltc_class3b")
    t = c.time_s[a : b + 1] - c.time_s[a]
    n = t.size
    return Cycle(
        name="wltc3b-slice",
        time_s=t,
        speed_mps=c.speed_mps[a : b + 1].copy(),
        grade=np.zeros(n),
        stop=np.zeros(n, bool),
        charging=np.zeros(n, bool),
    )


def reference_dp(
    parts: par.ParallelParts, x0: float, n_x: int, n_p: int, initial_gear: int, half_width: float
) -> float:
    """Least cost [EUR] (fuel + shift and start penalties) from SOC x0 to a final SOC >= x0.

    Written from the model's fields, not from the formulation: every gear and engine state,
    the motor's power on a uniform grid of ``n_p`` points over its whole range, the engine
    giving what the gearbox input still needs (the friction brake takes any surplus), the
    cell equations with current limits, a uniform SOC grid of ``n_x`` points with x0 on it,
    linear interpolation of the cost-to-go, adjacent shifts. The SOC grid spans only
    ``x0 +- half_width`` (a 30 s horizon moves the SOC by a few thousandths): a restriction,
    exact when the optimal path stays inside, and fine where it matters.
    """
    p = parts.problem
    d = p.demand
    b = p.buffers[0]
    sc = {
        "motor": p.motor.scale.lower,
        "combustion": p.combustion.scale.lower,
        b.name: b.scale.lower,
    }
    mass = (
        d.mass_fixed_kg
        + p.motor.mass_kg_fixed
        + p.motor.mass_kg_per_scale * sc["motor"]
        + p.combustion.mass_kg_fixed
        + p.combustion.mass_kg_per_scale * sc["combustion"]
        + b.mass_kg_fixed
        + b.mass_kg_per_scale * sc[b.name]
    )
    eta = p.final_drive_efficiency
    wheel = d.wheel_power_fixed_w + d.wheel_power_per_kg_w * mass
    p_req = np.where(wheel >= 0, wheel / eta, wheel * eta)
    eco = p.economy
    eur_per_j = eco.fuel_price_eur_per_l / eco.fuel_energy_j_per_l
    eur_per_g = eco.fuel_price_eur_per_l / (parts.fuel_density_kg_per_l * 1e3)
    cells = sc[b.name] * b.n_cells
    q_max = b.cell_charge_max_c
    x_lo = b.cell_energy_min_j  # SOC bounds from the energy window (affine cell)
    lo = (
        (np.sqrt(b.cell_u0_v**2 + 2 * x_lo / b.cell_capacitance_f) - b.cell_u0_v)
        * b.cell_capacitance_f
        / q_max
    )
    hi = (
        (np.sqrt(b.cell_u0_v**2 + 2 * b.cell_energy_max_j / b.cell_capacitance_f) - b.cell_u0_v)
        * b.cell_capacitance_f
        / q_max
    )
    # a uniform grid with x0 in the middle, within the window
    xs = np.linspace(max(lo, x0 - half_width), min(hi, x0 + half_width), n_x)
    assert np.min(np.abs(xs - x0)) < 1e-12
    voc = cells * (b.cell_u0_v + xs * q_max / b.cell_capacitance_f)  # (n_x,)
    r = cells * b.cell_resistance_ohm
    big = 1e6
    n_g = parts.n_gears
    n = d.n
    J = np.where(xs >= x0 - 1e-12, 0.0, big)[None, :].repeat(2 * n_g, axis=0)  # per mode
    for k in range(n - 1, -1, -1):
        q = np.full((2 * n_g, xs.size), big)  # best over controls, per mode used in stage k
        for g in range(n_g):
            mot, eng = parts.motors[g], parts.engines[g]
            if parts.motor_over_speed[g, k]:
                continue
            s_m, s_e = sc["motor"], sc["combustion"]
            p_mm = np.linspace(mot.power_min_w[k] * s_m, mot.power_max_w[k] * s_m, n_p)
            loss = (
                mot.loss_a0_w[k] * s_m
                + mot.loss_a1[k] * p_mm
                + mot.loss_a2_per_w[k] * p_mm**2 / s_m
            )
            if mot.loss_a1_gen is not None:  # a generating branch (c1_abs): the larger piece
                loss = np.maximum(
                    loss,
                    mot.loss_a0_w[k] * s_m
                    + mot.loss_a1_gen[k] * p_mm
                    + mot.loss_a2_gen_per_w[k] * p_mm**2 / s_m,
                )
            inertia = (
                mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * s_m
            ) * mot.kinetic_rate_rad2_s3[k]
            p_t = p_mm + loss + inertia + np.broadcast_to(p.auxiliary_power_w, (n,))[k]
            for e in (0, 1):
                if e:
                    if parts.engine_over_speed[g, k]:
                        continue
                    p_e = np.maximum(p_req[k] - p_mm, 0.0)
                    ok_u = p_e <= eng.power_max_w[k] * s_e
                    fuel = (
                        eng.fuel_c0_w[k] * s_e
                        + eng.fuel_c1[k] * p_e
                        + eng.fuel_c2_per_w[k] * p_e**2 / s_e
                    )
                else:
                    ok_u = p_mm >= p_req[k]
                    fuel = np.zeros(n_p)
                disc = voc[:, None] ** 2 - 4 * r * p_t[None, :]
                i = (voc[:, None] - np.sqrt(np.maximum(disc, 0.0))) / (2 * r)
                ok = (disc >= 0) & ok_u[None, :] & (i <= b.cell_i_max_a) & (-i <= -b.cell_i_min_a)
                xn = xs[:, None] - i * d.dt_s[k] / q_max
                ok &= (xn >= xs[0] - 1e-12) & (xn <= xs[-1] + 1e-12)
                jn = np.interp(xn, xs, J[2 * g + e])
                v = np.where(ok, fuel[None, :] * d.dt_s[k] * eur_per_j + jn, big)
                q[2 * g + e] = np.minimum(v.min(axis=1), big)
        # entering stage k in mode m: switch to mode mp (adjacent gears), pay the penalties
        gm, em = np.divmod(np.arange(2 * n_g), 2)
        allowed = np.abs(gm[:, None] - gm[None, :]) <= 1
        cost = (
            parts.shift_penalty_g * (gm[:, None] != gm[None, :])
            + parts.start_penalty_g * ((em[:, None] == 0) & (em[None, :] == 1))
        ) * eur_per_g
        J = np.min(np.where(allowed[:, :, None], cost[:, :, None] + q[None, :, :], big), axis=1)
    return float(J[2 * (initial_gear - 1), int(np.argmin(np.abs(xs - x0)))])


def test_short_horizon_matches_a_fine_grid_reference():
    """30 s of WLTC 3b (t = 1522..1552 s: braking from 74 km/h to 60, then up to 94 km/h with
    up to 40 kW at the wheels, above the 19.8 kW motor) from SOC 0.5 back to at least 0.5, with
    penalties of 0.3 g per shift and 2 g per start. The reference (301 SOC points over
    0.5 +- 0.015 x 601 motor powers per gear and engine state) has converged: 0.0641839 EUR,
    and 0.0641831 with 601 x 601, 0.0643721 with 301 x 151 (measured 2026-12-24 on the motor's
    two-branch loss, c1_abs; 0.0636650 with the signed c1 shipped before issue 23). The
    formulation's grid is coarser (401 x 101: +0.01 %); with 1601 x 401 it lies 0.08 % below
    the reference, whose uniform control grid misses the battery's exact current limits."""
    study = _study(
        ["components.gearbox.shift_penalty_g=0.3", "components.engine.start_penalty_g=2.0"]
    )
    parts = par.parallel_parts(study, _slice_cycle(1522, 1552))
    assert parts.problem.demand.n == 30
    ref = reference_dp(parts, 0.5, n_x=301, n_p=601, initial_gear=4, half_width=0.015)
    ref_coarse = reference_dp(parts, 0.5, n_x=301, n_p=151, initial_gear=4, half_width=0.015)
    assert ref_coarse == pytest.approx(ref, rel=5e-3)  # the reference itself has converged
    sol = par.solve_parallel(parts, n_soc=401, n_u=101, soc_initial=0.5, initial_gear=4, threads=1)
    per100 = 1e5 / parts.problem.demand.distance_m
    dp_eur = sol.extra["objective_eur_per_100km"] / per100
    assert sol.status == "optimal"
    assert sol.extra["final_soc_battery"] >= 0.5 - 1e-9
    assert dp_eur == pytest.approx(ref, rel=2e-3)
    lo, hi = sol.extra["soc_range_used_battery"]
    assert 0.5 - 0.015 < lo and hi < 0.5 + 0.015  # inside the reference's grid
    # the operational cost is the objective without the penalties
    pen = sol.extra["penalty_cost_eur_per_100km"]
    assert sol.costs_eur_per_100km["operational"] == pytest.approx(
        sol.extra["objective_eur_per_100km"] - pen, rel=1e-9
    )
    eur_g = par.penalty_eur_per_g(parts)
    shifts, starts = sol.extra["gear_shifts"], sol.extra["engine_starts"]
    assert pen / per100 == pytest.approx((0.3 * shifts + 2.0 * starts) * eur_g, rel=1e-9)
    assert starts >= 1  # 40 kW at the wheels needs the engine


# --------------------------------------------------------------------------------------------
# (b), (c) the convex method on the same fixed design
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def convex_short():
    """The convex solution of the fixed design on the short mission (threshold 18.2 kW, the
    full mission's best) and its problem."""
    study = _study()
    cycle = mission_cycle(study, CONFIG.parent)
    prob, _ = parallel_problem(study, cycle)
    cv = solve_convex(prob, thresholds_w=[18.2e3])
    assert cv.status == "optimal"
    return study, cycle, prob, cv


def test_forced_convex_schedule_reproduces_the_convex_cost(convex_short):
    """The convex's gears and engine schedule forced: the DP solves the convex's problem, so
    its operational cost approaches the convex's as the control grid is refined (the
    relaxation is tight), never below it by more than the solver tolerance. Measured at 401
    SOC points: +0.12 % with 26 control points, +0.06 % with 101 (3.010 EUR/100 km in the
    convex); with the signed motor c1 shipped before issue 23: +0.22 %, +0.15 %, +0.07 % with
    401 (2.966 EUR/100 km)."""
    _, _, prob, cv = convex_short
    # measured 1.07e-5 of the motor's 19.8 kW (5.0e-7 with the signed c1): the loss is 0.21 W
    # above the exact two-branch loss on 35 of 1845 intervals, all hard braking with the
    # friction brake on (0.03-66 kW) and the motor at -17.4 to -17.7 kW, inside its -19.8 kW
    # limit: something else limits the regeneration (presumably the battery's charge
    # current), so a watt more of motor loss is a watt less of brake and costs nothing; the
    # same 0.21 W on each (2.5e-4 of the 0.83 kW loss), the interior point's choice among
    # equal optima, not a relaxation gap
    assert cv.max_relative_slack < 2e-5
    c_cvx = cv.costs_eur_per_100km["operational"]
    on = cv.trajectories["engine_on"] > 0.5
    soc0 = cv.extra["initial_soc_battery"]
    forced = replace(prob, combustion=replace(prob.combustion, on=on))
    errors = []
    for n_u in (26, 101):
        dp = par.solve_parallel(forced, n_soc=401, n_u=n_u, soc_initial=soc0)
        assert dp.status == "optimal"
        assert np.array_equal(dp.trajectories["engine_on"] > 0.5, on)
        errors.append(dp.costs_eur_per_100km["operational"] / c_cvx - 1.0)
    assert min(errors) > -1e-4
    assert errors[1] < errors[0]
    assert errors[1] < 5e-3


def test_free_gears_and_engine_cost_no_more_than_the_convex(convex_short):
    """Gears and engine chosen by the DP: at most the convex's cost (its gears and engine
    follow rules) plus 0.5 % of grid error. Measured (with the signed motor c1 shipped before
    issue 23): 1.6 % below it at 401 x 101, 1.5 % at 201 x 51 (used here, for time)."""
    study, cycle, _, cv = convex_short
    parts = par.parallel_parts(study, cycle)
    dp = par.solve_parallel(parts, n_soc=201, n_u=51, soc_initial=cv.extra["initial_soc_battery"])
    assert dp.status == "optimal"
    assert dp.costs_eur_per_100km["operational"] <= 1.005 * cv.costs_eur_per_100km["operational"]
    assert dp.extra["final_soc_battery"] >= cv.extra["initial_soc_battery"] - 1e-9
    # the performance run keeps the engine on, as the convex does
    perf = parts.problem.demand.performance
    assert np.all(dp.trajectories["engine_on"][perf] > 0.5)


# --------------------------------------------------------------------------------------------
# the study entry and the named reasons
# --------------------------------------------------------------------------------------------


def _with_options(study, **options):
    """The study with DP options set past the schema (the method routing is the lead's)."""
    return study.model_copy(
        update={
            "solver": study.solver.model_copy(
                update={"options": options, "soc_points": 101, "control_points": 21}
            )
        }
    )


def test_study_entry_refuses_free_sizes_by_name():
    study = load_study(CONFIG, overrides=SIZES[:2] + SHORT)  # the battery scale left free
    cycle = mission_cycle(study, CONFIG.parent)
    for entry in (par.solve_parallel_study, par.prepare_parallel_study):
        with pytest.raises(ConfigError, match=r"components\.battery\.scale") as exc:
            entry(_with_options(study), cycle, file="phev.yaml")
        assert exc.value.file == "phev.yaml"
    with pytest.raises(ConfigError, match="shifts"):
        par.prepare_parallel_study(_with_options(_study(), shifts="any"), cycle)


def test_study_entry_in_the_schedule_gears():
    """``gears: schedule`` solves in the convex's gear sequence (its shifts counted, one gear
    mode), the sizes under the study's component names."""
    study = _study()
    cycle = mission_cycle(study, CONFIG.parent)
    opts = _with_options(study, gears="schedule", soc_initial=0.79)
    built = par.prepare_parallel_study(opts, cycle)
    assert built.problem.tables.drive.shape[:2] == par.parallel_dp_grid(opts, cycle)[:2]
    assert built.problem.tables.drive.shape[2] == par.parallel_dp_grid(opts, cycle)[3]
    sol = par.solve_parallel_study(opts, cycle)
    assert sol.status == "optimal"
    assert sol.extra["dp_modes"] == 2
    assert sol.extra["initial_soc_battery"] == pytest.approx(0.79)
    gears = parallel_gears(study, cycle)
    assert np.array_equal(sol.trajectories["gear"], gears)
    assert sol.extra["gear_shifts"] == int(np.count_nonzero(np.diff(gears)))
    assert set(sol.sizes) == {"motor", "engine", "battery", "charger"}


def test_initial_soc_search_returns_its_cheapest_try():
    """The search (coarse grid here) returns the start of least cost among those it solved;
    on this mission (WLTC 3b, then 1 h of charging, then the performance run) a start in the
    lower half of the window costs more than one near the top."""
    study = _study()
    cycle = mission_cycle(study, CONFIG.parent)
    prob, names = parallel_problem(study, cycle)
    x0, tries = par.search_initial_soc(
        par.parts_from_problem(prob, names=names), grid=(51, 6, 2, 1), scan=3, refine=2
    )
    costs = {x: c for x, c in tries if c is not None}
    assert len(tries) == 5 and costs[x0] == min(costs.values())
    assert x0 > 0.5
    assert min(c for x, c in costs.items() if x < 0.5) > costs[x0]


def test_infeasible_stage_names_the_reason():
    """The engine forced off through 40 kW at the wheels: the 19.8 kW motor cannot drive it."""
    study = _study()
    prob, _ = parallel_problem(study, _slice_cycle(1522, 1552))
    off = replace(prob, combustion=replace(prob.combustion, on=np.zeros(prob.demand.n, bool)))
    with pytest.raises(InfeasibleDesign, match=par.REASON_NAMES[par.REASON_MOTOR_ALONE]):
        par.solve_parallel(off, n_soc=51, n_u=11, soc_initial=0.5)
