"""The series DP generated from the model (``dp.formulations.series`` on ``electric``) against
independent references on the same ``Problem``: the convex cell's loss, a brute force on a
short horizon, and the convex method itself (its engine schedule forced, then free).

The study is ``configs/series_phev.yaml`` with its sizes fixed near the convex method's
(``hevstudy run configs/series_phev.yaml``: motor 1.187, EGU 0.676, battery 1.760; rounded up
so that the motor still follows the cycle).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hevstudy.dp.formulations import electric as el
from hevstudy.errors import ConfigError
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study

CONFIGS = Path(__file__).parent.parent / "configs"
SIZES = {"motor": 1.19, "egu": 0.68, "battery": 1.76}
FIXED = [f"components.{n}.scale={v}" for n, v in SIZES.items()]


def _problem(overrides: list[str], file: str = "series_phev.yaml"):
    study = load_study(CONFIGS / file, overrides)
    return study_problem(study, mission_cycle(study, CONFIGS))


@pytest.fixture(scope="module")
def fixed():
    return _problem(FIXED)


def test_pack_loss_is_the_convex_cells(fixed):
    # the kernel's pack (s n0 cells in series, OCV linear in SOC) loses r Ib^2; the convex
    # model charges R P_s^2 / (s n0 u0^2 + 2E/C) (eq. 18) at the same energy
    prob, _ = fixed
    b = prob.buffers[0]
    s = SIZES["battery"]
    soc = np.linspace(0.2, 0.8, 7)
    for p_net in (-15e3, -1e3, 2e3, 18e3):
        f = el.buffer_flows_w(b, s, soc, np.full(soc.size, p_net))
        assert np.allclose(f["loss_w"], f["loss_convex_w"], rtol=1e-12)
        # the net power is the internal power less the loss (eq. 10)
        assert np.allclose(f["internal_w"] - f["loss_w"], p_net, rtol=1e-12)
    # the SOC window of the grid is the Buffer's energy window
    lo, hi = el.soc_window(b)
    assert lo == pytest.approx(0.2, abs=1e-12) and hi == pytest.approx(0.8, abs=1e-12)
    cells = s * b.n_cells
    assert el.pack_energy_j(b, s, hi) == pytest.approx(cells * b.cell_energy_max_j, rel=1e-12)


def test_free_sizes_are_named(fixed):
    prob, names = _problem([])
    with pytest.raises(ConfigError) as exc:
        el.fixed_scales(prob, names)
    for name in ("motor", "egu", "battery"):
        assert f"components.{name}.scale" in str(exc.value)
    assert "components.charger.scale" not in str(exc.value)  # fixed at 1 in the study


def test_two_buffers_need_a_two_state_dp():
    prob, names = _problem([], "city_bus_buffers.yaml")
    with pytest.raises(ConfigError) as exc:
        el.electric_side(prob, names=names)
    assert exc.value.path == "components"
    assert "two buffers need a two-state DP" in str(exc.value)


# --------------------------------------------------------------------------------------------
# (a) a brute force on a short horizon
# --------------------------------------------------------------------------------------------


def _window(prob, k0: int, n: int, soc0: float, stretch: float = 1.0):
    """The model on intervals k0..k0+n-1, no charger, the buffer starting at ``soc0``, each
    interval ``stretch`` times longer at the same powers (so that the SOC moves by many grid
    steps over a horizon short enough to enumerate)."""
    sl = slice(k0, k0 + n)
    d = prob.demand

    def cut(obj, names):
        return dataclasses.replace(
            obj,
            **{
                f: np.asarray(getattr(obj, f))[sl].copy()
                for f in names
                if getattr(obj, f) is not None
            },
        )

    dem = cut(
        d,
        (
            "time_s",
            "dt_s",
            "speed_mps",
            "wheel_power_fixed_w",
            "wheel_power_per_kg_w",
            "baseline_power_w",
            "performance",
            "merged",
            "parked",
        ),
    )
    dem = dataclasses.replace(dem, dt_s=dem.dt_s * stretch)
    dem = dataclasses.replace(dem, distance_m=float(np.sum(dem.dt_s * dem.speed_mps)))
    mot = cut(
        prob.motor,
        (
            "speed_rad_s",
            "kinetic_rate_rad2_s3",
            "loss_a0_w",
            "loss_a1",
            "loss_a2_per_w",
            "loss_a1_gen",
            "loss_a2_gen_per_w",
            "power_max_w",
            "power_min_w",
        ),
    )
    b = prob.buffers[0]
    e0 = float(el.pack_energy_j(b, 1.0, soc0)) / b.n_cells
    aux = np.broadcast_to(np.asarray(prob.auxiliary_power_w, float), (d.n,))[sl].copy()
    return dataclasses.replace(
        prob,
        demand=dem,
        motor=mot,
        charger=None,
        auxiliary_power_w=aux,
        buffers=(dataclasses.replace(b, initial_cell_energy_j=e0),),
    )


def _brute_force(prob, egu_w, regen_share, ok):
    """Cheapest control sequence by enumeration, the model recomputed from the Problem's
    fields (not the DP's tables): per stage every EGU power ``egu_w[k]`` with full
    regeneration and, on braking stages, every regenerated share ``regen_share[k]`` with the
    EGU off; the cell integrated exactly as the kernel's explicit step in charge, SOC window,
    cell current limits, final SOC >= initial. Returns (cost [EUR], final SOC)."""
    d, mot, eng, b = prob.demand, prob.motor, prob.engine, prob.buffers[0]
    s_m, s_g, s_b = SIZES["motor"], SIZES["egu"], SIZES["battery"]
    mass = d.mass_fixed_kg + sum(
        c.mass_kg_fixed + c.mass_kg_per_scale * s for c, s in ((mot, s_m), (eng, s_g), (b, s_b))
    )
    eta = prob.final_drive_efficiency
    cells = s_b * b.n_cells
    q_max = b.cell_charge_max_c
    q0 = float(el.soc_of_cell_energy(b, b.initial_cell_energy_j)) * q_max
    q = np.array([q0])
    cost = np.zeros(1)
    eco = prob.economy
    for k in range(d.n):
        w = d.wheel_power_fixed_w[k] + d.wheel_power_per_kg_w[k] * mass
        p_in = w / eta if w >= 0 else w * eta
        p_full = p_in if p_in >= 0 else max(p_in, mot.power_min_w[k] * s_m)
        opts = [(g, 1.0) for g in egu_w[k]] + [(0.0, r) for r in regen_share[k]]
        opts = [o for o, keep in zip(opts, ok[k]) if keep]
        p_mm = np.array([p_full * r for _, r in opts])
        p_ge = np.array([g for g, _ in opts])
        loss = mot.loss_a0_w[k] * s_m + mot.loss_a1[k] * p_mm + mot.loss_a2_per_w[k] * p_mm**2 / s_m
        if mot.loss_a1_gen is not None:  # a generating branch (c1_abs): the larger piece
            loss = np.maximum(
                loss,
                mot.loss_a0_w[k] * s_m
                + mot.loss_a1_gen[k] * p_mm
                + mot.loss_a2_gen_per_w[k] * p_mm**2 / s_m,
            )
        p_me = p_mm + loss + mot.inertia_kgm2_per_scale * s_m * mot.kinetic_rate_rad2_s3[k]
        p_net = p_me + prob.auxiliary_power_w[k] - p_ge  # from storage [W]
        fuel = np.where(
            p_ge > 0,
            p_ge + eng.loss_a0_w * s_g + eng.loss_a1 * p_ge + eng.loss_a2_per_w * p_ge**2 / s_g,
            0.0,
        )
        # per cell: p = u i - R i^2 with u = u0 + q / C
        u = b.cell_u0_v + q[:, None] / b.cell_capacitance_f
        p_cell = p_net[None, :] / cells
        disc = u * u - 4.0 * b.cell_resistance_ohm * p_cell
        i = (u - np.sqrt(np.maximum(disc, 0.0))) / (2.0 * b.cell_resistance_ohm)
        qn = q[:, None] - i * d.dt_s[k]
        feas = (
            (disc >= 0)
            & (i <= b.cell_i_max_a)
            & (i >= b.cell_i_min_a)
            & (qn >= 0.2 * q_max - 1e-9)
            & (qn <= 0.8 * q_max + 1e-9)
        )  # the study's SOC window
        c = (
            cost[:, None]
            + fuel[None, :] * d.dt_s[k] * eco.fuel_price_eur_per_l / eco.fuel_energy_j_per_l
        )
        q, cost = qn[feas], c[feas]
    end_ok = q >= q0 * (1 - 1e-12)
    j = int(np.argmin(np.where(end_ok, cost, np.inf)))
    return float(cost[j]), float(q[j] / q_max)


def test_dp_matches_a_brute_force_on_a_short_horizon(fixed):
    from hevstudy.dp.engine import solve
    from hevstudy.dp.formulations.series import from_problem

    prob, names = fixed
    d = prob.demand
    # 10 intervals from the first hard stop of the cycle (braking, then accelerating), each
    # 30 s at the powers of its 1 s step: the SOC moves by ~6 steps of a 4001-point grid
    p = d.wheel_power_w(1600.0)
    k0 = int(np.flatnonzero((p[:-9] < -5e3) & (p[9:] > 5e3))[0])
    short = _window(prob, k0, 10, soc0=0.5, stretch=30.0)
    n_u, n_b = 4, 2
    costs = []
    for n_soc in (401, 4001):
        dp = from_problem(short, names=names, n_soc=n_soc, n_u=n_u, n_brake=n_b)
        res = solve(dp.problem, dp.side.window, method="line")
        assert res.x[-1] >= 0.5 - 1e-12
        costs.append(res.total_cost)
    sig = dp.signals
    egu = sig.engine_w[:, 0, :n_u]
    full = sig.motor_mech_w[:, 0, :1]
    share = np.where(full < 0, sig.motor_mech_w[:, 0, n_u:] / np.where(full < 0, full, 1.0), 0.0)
    ok = sig.reason[:, 0, :] == 0
    assert ok[:, n_u:].any() and not ok[:, n_u:].all()  # braking and driving stages
    bf_cost, bf_soc = _brute_force(short, egu, share, ok)
    assert bf_cost > 0 and bf_soc >= 0.5
    # the DP's forward pass is one of the enumerated sequences: never cheaper than the
    # brute force's minimum; on the coarse grid dearer (it cannot resolve the SOC moves:
    # measured +69 %), on the fine grid the minimum itself
    assert costs[0] >= bf_cost * (1 - 1e-12)
    assert costs[1] == pytest.approx(bf_cost, rel=1e-9)


# --------------------------------------------------------------------------------------------
# (b), (c) the convex method on the same fixed design
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def convex_fixed(fixed):
    """The convex solve of the fixed design with the engine on above 15 kW of baseline power
    (the threshold the convex method's own search picks on the study)."""
    from hevstudy.convex.solve import solve_convex
    from hevstudy.powertrain.schedule import engine_on_by_threshold

    prob, _ = fixed
    on = engine_on_by_threshold(prob.demand.baseline_power_w, 15e3)
    cv = solve_convex(dataclasses.replace(prob, engine=dataclasses.replace(prob.engine, on=on)))
    assert cv.status == "optimal"
    return cv


def test_dp_on_the_convex_schedule_reproduces_the_convex_cost(fixed, convex_fixed):
    # the same model, the same engine on/off: the DP differs from the convex optimum only by
    # its grids (controls, SOC, friction-brake shares), so it is dearer by a grid error that
    # shrinks as the grids are refined (measured: +0.46 % at 201 x 51, +0.23 % at 401 x 101,
    # +0.04 % at 1601 x 401 with 100 brake columns)
    from hevstudy.dp.formulations.series import solve_series

    prob, names = fixed
    cv = convex_fixed
    on = np.asarray(cv.trajectories["engine_on"]) > 0.5
    given = dataclasses.replace(prob, engine=dataclasses.replace(prob.engine, on=on))
    c_cvx = cv.costs_eur_per_100km["operational"]
    errors = []
    for n_soc, n_u in ((201, 51), (401, 101)):
        dp = solve_series(given, names=names, n_soc=n_soc, n_u=n_u)
        assert dp.status == "optimal" and dp.extra["engine_schedule"] == "given"
        assert np.array_equal(dp.trajectories["engine_on"] > 0.5, on)
        errors.append(dp.costs_eur_per_100km["operational"] / c_cvx - 1.0)
    assert errors[1] < errors[0]
    # never below the convex optimum by more than the discretisations of the two methods
    # leave (the kernel's explicit step in charge against the convex's energy update: 1e-4
    # of the cost, measured without stage splitting)
    assert min(errors) > -1e-3
    assert errors[1] < 0.005
    # the record carries the convex record's columns and figures
    for col in (
        "time_s",
        "soc_battery",
        "E_battery_kwh",
        "P_engine_elec_kw",
        "P_fuel_kw",
        "P_charger_plug_kw",
        "P_motor_elec_kw",
        "P_brake_kw",
        "P_battery_grid_kw",
    ):
        assert col in dp.trajectories and col in cv.trajectories
        assert dp.trajectories[col].shape == cv.trajectories[col].shape
    assert dp.extra["initial_soc_battery"] == pytest.approx(cv.extra["initial_soc_battery"])
    # ends in the top grid step [0.8 - 0.6 / 400, 0.8], the shortfall priced (electric.py)
    assert dp.extra["final_soc_battery"] >= 0.8 - 0.6 / 400 - 1e-12
    # at 0.15 EUR/kWh / 0.95 for 35.2 cells x 162 kC x 3.88 V per unit SOC: 0.970 EUR
    assert dp.extra["final_shortfall_eur"] <= 0.6 / 400 * 0.971
    assert dp.costs_eur_per_100km["component"] == pytest.approx(
        cv.costs_eur_per_100km["component"], rel=1e-9
    )
    assert dp.electricity_kwh_per_100km == pytest.approx(cv.electricity_kwh_per_100km, rel=0.01)
    tr = dp.trajectories
    assert np.all(tr["P_charger_plug_kw"][~np.asarray(prob.charger.available, bool)] == 0.0)
    # the energy balance of the buffer: its energy falls by what its internal power takes out,
    # less the kernel's explicit step in charge, s n0 (i dt)^2 / (2C) per stage (electric.py's
    # docstring; a stage is 1 / m of an interval, m = ceil(dt / 60 s), at the interval's
    # mean current): 1.4 Wh, 1e-4 of the 13.6 kWh moved
    b = prob.buffers[0]
    dt = prob.demand.dt_s
    e_end = float(el.pack_energy_j(b, SIZES["battery"], dp.extra["final_soc_battery"])) / 3.6e6
    drift = (tr["E_battery_kwh"][0] - e_end) - float(dt @ tr["P_battery_internal_kw"]) / 3600
    m = np.ceil(dt / 60.0 - 1e-9)
    gain = (
        float(
            np.sum(
                SIZES["battery"]
                * b.n_cells
                * (tr["I_battery_cell_a"] * dt) ** 2
                / (2.0 * b.cell_capacitance_f * m)
            )
        )
        / 3.6e6
    )
    assert -drift == pytest.approx(gain, rel=0.01)  # measured: 1.4 Wh, equal to 6e-4


def test_dp_with_the_engine_free_is_at_most_the_convex_cost(fixed, convex_fixed):
    # engine on/off free is a superset of every schedule the convex tries: not dearer than
    # the convex's best schedule beyond the grid error (0.5 %), and not implausibly cheaper
    # (20 %: the engine's share of the cost)
    from hevstudy.dp.formulations.series import solve_series

    prob, names = fixed
    c_cvx = convex_fixed.costs_eur_per_100km["operational"]
    dp = solve_series(prob, names=names, n_soc=201, n_u=51)  # measured -0.01 %
    assert dp.status == "optimal" and dp.extra["engine_schedule"] == "free"
    c_dp = dp.costs_eur_per_100km["operational"]
    assert c_cvx * 0.8 <= c_dp <= c_cvx * 1.005
    # no fuel while parked or charging
    parked = np.asarray(prob.demand.parked, bool)
    assert np.all(dp.trajectories["P_fuel_kw"][parked] == 0.0)


def test_start_penalty_trades_fuel_for_fewer_starts(fixed):
    # with a price per start the engine state is a mode: fewer starts, more fuel and
    # electricity, and a penalised total not above the unpenalised policy's (priced the same)
    from hevstudy.dp.formulations.series import solve_series

    prob, names = fixed
    pen = 0.01  # EUR per start, ~5 g of petrol
    free = solve_series(prob, names=names, n_soc=201, n_u=51)
    dear = solve_series(prob, names=names, n_soc=201, n_u=51, start_penalty_eur=pen)
    assert dear.status == "optimal" and dear.extra["start_penalty_eur"] == pen
    n_free, n_dear = free.extra["engine_starts"], dear.extra["engine_starts"]
    assert n_dear < n_free
    op_free, op_dear = (s.costs_eur_per_100km["operational"] for s in (free, dear))
    assert op_dear >= op_free
    per100 = 1e5 / prob.demand.distance_m
    assert op_dear + pen * n_dear * per100 <= (op_free + pen * n_free * per100) * 1.005


def test_study_entry_reads_the_solver_section():
    from hevstudy.dp.formulations.series import prepare_series_study, solve_series_study

    study = load_study(
        CONFIGS / "series_phev.yaml", FIXED + ["solver.soc_points=101", "solver.control_points=21"]
    )
    tab = prepare_series_study(study, mission_cycle(study, CONFIGS)).problem.tables
    # 21 controls + 20 friction-brake columns; the 12 h park's 600 s steps in 60 s stages; two
    # modes, engine off and on, because the study's EGU prices a start (start_penalty_g 0.56 g,
    # configs/series_phev.yaml) and no least on/off time adds counter modes
    n_iv = mission_cycle(study, CONFIGS).n_samples - 1
    assert tab.drive.shape == (n_iv + 72 * 9, 2, 41)
    sol = solve_series_study(study, mission_cycle(study, CONFIGS))
    assert sol.method == "dp" and sol.status == "optimal"
    assert sol.extra["dp_grid"] == [101, 21]
    assert set(sol.sizes) == {"motor", "egu", "charger", "battery"}  # the study's names
    assert sol.sizes["egu"]["scale"] == SIZES["egu"]
    assert "initial SOC 0.8" in sol.message
    with pytest.raises(ConfigError) as exc:
        solve_series_study(
            load_study(CONFIGS / "series_phev.yaml"),
            mission_cycle(study, CONFIGS),
            file="series_phev.yaml",
        )
    assert exc.value.file == "series_phev.yaml" and exc.value.path == "components.motor.scale"


def test_a_motor_too_small_is_named_with_its_time():
    from hevstudy.dp.formulations.series import solve_series
    from hevstudy.errors import InfeasibleDesign

    over = [
        "components.motor.scale=0.9",
        "components.egu.scale=0.68",
        "components.battery.scale=1.76",
    ]
    prob, names = _problem(over)
    # the first interval whose final-drive input exceeds 0.9 x the motor's limit
    side = el.electric_side(prob, names=names, n_soc=101, n_u=11)
    k = int(np.flatnonzero(side.p_in_w > side.motor_bounds_w()[1] * (1 + 1e-9) + 1e-6)[0])
    with pytest.raises(InfeasibleDesign) as exc:
        solve_series(prob, names=names, n_soc=101, n_u=11)
    t = prob.demand.time_s[side.stages.interval[k]]
    assert f"(t = {t:.0f} s)" in exc.value.message
    assert "motor power outside its limits" in exc.value.message
