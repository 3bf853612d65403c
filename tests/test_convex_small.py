"""Small series problems whose optimum is derived by hand, and the solver back-ends on them."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from hevstudy.convex import solve_convex
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.powertrain.problem import (
    Buffer,
    Charger,
    Demand,
    Economy,
    EngineGenerator,
    Machine,
    Problem,
    Scale,
    replace_sized,
    sized,
)

DT = 10.0  # [s] interval length of the small problems


def lossless_motor(n: int, p_max_w: float = 1e6) -> Machine:
    z = np.zeros(n)
    return sized(
        Machine,
        speed_rad_s=np.ones(n),
        kinetic_rate_rad2_s3=z,
        loss_a0_w=z,
        loss_a1=z,
        loss_a2_per_w=z,
        power_max_w=np.full(n, p_max_w),
        power_min_w=np.full(n, -p_max_w),
        rated_power_w=p_max_w,
        scale=Scale.at(1.0),
    )


def fixed_demand(p_w) -> Demand:
    p = np.asarray(p_w, float)
    n = p.size
    return Demand(
        time_s=DT * np.arange(n),
        dt_s=np.full(n, DT),
        speed_mps=np.ones(n),
        wheel_power_fixed_w=p,
        wheel_power_per_kg_w=np.zeros(n),
        mass_fixed_kg=0.0,
        baseline_power_w=p,
        distance_m=100.0,
    )


def cv_battery(**kw) -> Buffer:
    """One constant-voltage cell: u0 = 100 V, R = 0.1 Ohm, so f(P) = R P^2 / u0^2 = 1e-5 P^2."""
    base = dict(
        name="battery",
        n_cells=1.0,
        cell_u0_v=100.0,
        cell_capacitance_f=np.inf,
        cell_resistance_ohm=0.1,
        cell_energy_min_j=0.0,
        cell_energy_max_j=1e6,
        cell_charge_max_c=1e4,
        cell_energy_nominal_j=1e6,
        cell_i_max_a=1e4,
        cell_i_min_a=-1e4,
        current_limit="none",
        scale=Scale.at(1.0),
    )
    base.update(kw)
    return sized(Buffer, **base)


ECO = Economy(
    fuel_price_eur_per_l=1.6, fuel_energy_j_per_l=38.6e6, electricity_price_eur_per_kwh=0.2
)


def battery_and_charger_problem() -> Problem:
    """Drive 10 kW for one interval on the battery, then charge it over two intervals."""
    return Problem(
        name="hand 1",
        demand=fixed_demand([10e3, 0.0, 0.0]),
        motor=lossless_motor(3),
        economy=ECO,
        buffers=(cv_battery(),),
        charger=sized(
            Charger, available=np.array([False, True, True]), power_max_w=1e5, efficiency=0.9
        ),
    )


def test_battery_loss_and_charging_split_by_hand():
    """Hand optimum.

    Interval 1 (no engine, no charger): the terminal power must equal the 10 kW demand (lossless
    motor and gear), so the internal power solves P - k P^2 = 10e3 with k = R/u0^2 = 1e-5 1/W:
    P1 = (1 - sqrt(1 - 4 k 10e3)) / (2k) = (1 - sqrt(0.6)) / 2e-5 = 11,270.17 W.
    Intervals 2-3 (charging, no demand): grid power into the cell G_j = -P_j + k P_j^2 with
    P_2 + P_3 = -P1 (E(end) = E(start), equal dt). By convexity and symmetry the optimum splits
    evenly, P_2 = P_3 = -P1/2, so the grid energy is dt (P1 + k P1^2 / 2). Cost at the plug:
    0.2 EUR/kWh / 0.9 per 100 m of cycle, times 1000 for EUR/100 km.
    """
    sol = solve_convex(battery_and_charger_problem())
    k = 1e-5
    p1 = (1 - math.sqrt(1 - 4 * k * 10e3)) / (2 * k)
    assert p1 == pytest.approx(11270.17, abs=0.01)
    grid_j = DT * (p1 + k * p1**2 / 2)
    cost = 0.2 / 0.9 * grid_j / 3.6e6 * 1000
    tr = sol.trajectories
    # P1 is pinned by the demand; the split is a flat (second-order) optimum: splitting
    # -P1/2 (1 +- e) costs 2 k (e P1/2)^2 dt more grid energy, a relative cost change of about
    # k P1 e^2 / 2 = 0.06 e^2, so the solver's 1e-7 gap tolerance pins e only to ~1e-3
    assert tr["P_battery_internal_kw"][0] * 1e3 == pytest.approx(p1, rel=1e-7)
    assert tr["P_battery_internal_kw"][1:] * 1e3 == pytest.approx([-p1 / 2, -p1 / 2], rel=2e-3)
    assert sol.costs_eur_per_100km["total"] == pytest.approx(cost, rel=1e-6)
    assert sol.electricity_kwh_per_100km == pytest.approx(grid_j / 0.9 / 3.6e6 * 1000, rel=1e-6)
    assert sol.max_relative_slack < 1e-6
    assert sol.extra["energy_balance_rel_error"] < 1e-6


def test_engine_quadratic_fuel_by_hand():
    """Hand optimum: a lossless constant-voltage battery lets the EGU level its output.

    Demands d = (30, 10) kW, EGU fuel P_f = P + a2 P^2 (a0 = a1 = 0, a2 = 1e-5 1/W), battery
    lossless (R = 0), E(end) = E(start). With x the battery's internal power in interval 1
    (-x in interval 2), EGU outputs are 30e3 - x and 10e3 + x; the sum of convex fuel terms is
    least when they are equal: x = 10 kW, both 20 kW. Fuel = 2 dt (20e3 + 1e-5 * 20e3^2)
    = 2 * 10 * 24e3 J = 480 kJ.
    """
    p = Problem(
        name="hand 2",
        demand=fixed_demand([30e3, 10e3]),
        motor=lossless_motor(2),
        economy=ECO,
        buffers=(cv_battery(cell_resistance_ohm=0.0),),
        engine=sized(
            EngineGenerator,
            loss_a0_w=0.0,
            loss_a1=0.0,
            loss_a2_per_w=1e-5,
            power_max_w=1e5,
            on=np.array([True, True]),
        ),
    )
    sol = solve_convex(p)
    assert sol.trajectories["P_engine_elec_kw"] == pytest.approx([20.0, 20.0], rel=1e-6)
    fuel_j = 480e3
    assert sol.extra["fuel_kwh"] * 3.6e6 == pytest.approx(fuel_j, rel=1e-6)
    assert sol.fuel_l_per_100km == pytest.approx(fuel_j / 38.6e6 * 1000, rel=1e-6)


def test_solver_backends_agree_on_the_qp_subcase():
    # Clarabel (SOCP), ECOS (SOCP) and OSQP (QP with tangent cuts) on the same fixed-size,
    # constant-OCV problem; the optimum is the hand value of the first test.
    p = battery_and_charger_problem()
    ref = solve_convex(p, solver="clarabel")
    for solver in ("ecos", "osqp"):
        sol = solve_convex(p, solver=solver)
        assert sol.costs_eur_per_100km["total"] == pytest.approx(
            ref.costs_eur_per_100km["total"], rel=1e-6
        )
        got = sol.trajectories["P_battery_internal_kw"]
        want = ref.trajectories["P_battery_internal_kw"]
        # the pinned interval and the charged total agree tightly; the split itself is a flat
        # optimum (its cost error is second order: 1e-3 off in the split is ~1e-8 in cost)
        assert got[0] == pytest.approx(want[0], rel=1e-6)
        assert got[1:].sum() == pytest.approx(want[1:].sum(), rel=1e-6)
        assert got[1:] == pytest.approx(want[1:], rel=2e-3)


def test_osqp_without_current_limits():
    # a battery without current limits (as a study without max_*_current_a gives): the OSQP
    # cuts start from tangents over a reference power, which was infinite (NaN problem data)
    p = dataclasses.replace(
        battery_and_charger_problem(),
        buffers=(cv_battery(cell_i_max_a=np.inf, cell_i_min_a=-np.inf),),
    )
    ref = solve_convex(p, solver="clarabel")
    sol = solve_convex(p, solver="osqp")
    assert sol.status == "optimal"
    assert sol.costs_eur_per_100km["total"] == pytest.approx(
        ref.costs_eur_per_100km["total"], rel=1e-6
    )


def test_osqp_is_rejected_outside_the_qp_subcase():
    p = battery_and_charger_problem()
    free = dataclasses.replace(p, buffers=(cv_battery(scale=Scale(0.5, 2.0)),))
    with pytest.raises(ConfigError, match="battery size is free"):
        solve_convex(free, solver="osqp")
    varying = dataclasses.replace(p, buffers=(cv_battery(cell_capacitance_f=1e6, cell_u0_v=90.0),))
    with pytest.raises(ConfigError, match="OCV varies"):
        solve_convex(varying, solver="osqp")


def test_initial_energy_option():
    # With a given initial energy E0 and E(end) >= E(start), the cell starts at E0.
    p = battery_and_charger_problem()
    e0 = 5e5
    q = dataclasses.replace(p, buffers=(cv_battery(initial_cell_energy_j=e0),))
    sol = solve_convex(q)
    assert sol.trajectories["E_battery_kwh"][0] * 3.6e6 == pytest.approx(e0, rel=1e-7)
    # ending lower than the start is not allowed; ending higher costs electricity, so equal
    assert sol.extra["final_soc_battery"] == pytest.approx(
        sol.extra["initial_soc_battery"], rel=1e-6
    )


def test_too_small_motor_names_the_time():
    p = battery_and_charger_problem()
    small = dataclasses.replace(p, motor=lossless_motor(3, p_max_w=8e3))
    with pytest.raises(InfeasibleDesign, match=r"motor: the cycle needs 10.0 kW at t = 0 s"):
        solve_convex(small)


def test_empty_soc_window():
    p = battery_and_charger_problem()
    bad = dataclasses.replace(p, buffers=(cv_battery(cell_energy_min_j=2e6),))
    with pytest.raises(InfeasibleDesign, match="battery: empty SOC window"):
        solve_convex(bad)


def test_buffer_too_weak_names_the_time():
    # 10 kW needed at t = 0 s with no engine and a 50 A cell limit (100 V x 50 A = 5 kW)
    p = battery_and_charger_problem()
    weak = dataclasses.replace(
        p, buffers=(cv_battery(current_limit="symmetric", cell_i_max_a=50.0, cell_i_min_a=-50.0),)
    )
    with pytest.raises(InfeasibleDesign, match=r"electric supply: .* at t = 0 s"):
        solve_convex(weak)


def test_electric_range_requirement_sizes_the_battery():
    # Free battery scale 0.1..10 with usable 1 MJ per scale; an AER energy of 3 MJ forces s >= 3.
    p = dataclasses.replace(
        battery_and_charger_problem(), buffers=(cv_battery(scale=Scale(0.1, 10.0)),)
    )
    # a price (1e4 EUR per scale, ~18 EUR/100 km) above any loss saving (the whole electricity
    # bill is ~7 EUR/100 km) keeps the battery at the smallest size the range allows
    p = dataclasses.replace(
        p,
        buffers=(replace_sized(p.buffers[0], cost_eur_per_scale=1e4),),
        min_usable_energy_j=3e6,
    )
    sol = solve_convex(p)
    assert sol.sizes["battery"]["scale"] == pytest.approx(3.0, rel=1e-6)
    assert sol.sizes["battery"]["usable_energy_kwh"] == pytest.approx(3e6 / 3.6e6, rel=1e-6)


def test_component_cost_weight_zero_buys_the_largest_battery():
    # Pareto end point: with weight 0 on the component cost, a larger battery only lowers its
    # loss (R P^2 / (s n0 u0^2) falls as 1/s), so the scale goes to its upper bound 10.
    p = dataclasses.replace(
        battery_and_charger_problem(),
        buffers=(cv_battery(scale=Scale(0.1, 10.0), cost_eur_per_scale=1e4),),
        economy=dataclasses.replace(ECO, component_cost_weight=0.0),
    )
    sol = solve_convex(p)
    assert sol.sizes["battery"]["scale"] == pytest.approx(10.0, rel=1e-6)


def test_delivery_to_the_grid_earns_eta_times_the_price():
    """Fuel priced at 0, a buffer port and a charger that may send power back (50 kW): the EGU
    sells 50 kW for the
    whole interval. Revenue = eta * price * energy = 0.9 * 0.2 EUR/kWh * 50 kW * 10 s / 3600
    = 0.025 EUR per 100 m of cycle, -25 EUR/100 km.
    """
    p = Problem(
        name="v2g",
        demand=fixed_demand([0.0]),
        motor=lossless_motor(1),
        economy=dataclasses.replace(ECO, fuel_price_eur_per_l=0.0),
        buffers=(cv_battery(grid_power_min_w=-1e5),),  # eq. 21 lower limit < 0 at the port
        engine=sized(
            EngineGenerator,
            loss_a0_w=0.0,
            loss_a1=0.0,
            loss_a2_per_w=0.0,
            power_max_w=1e5,
            on=np.array([True]),
        ),
        charger=sized(
            Charger, available=np.array([True]), power_max_w=1e5, power_min_w=-50e3, efficiency=0.9
        ),
    )
    sol = solve_convex(p)
    assert sol.trajectories["P_charger_plug_kw"][0] == pytest.approx(-0.9 * 50.0, rel=1e-6)
    assert sol.costs_eur_per_100km["total"] == pytest.approx(-25.0, rel=1e-6)


def test_asymmetric_current_limit_with_constant_ocv_sizes_the_battery_by_hand():
    """Constant OCV: the eq. 22 limits are linear in the size (no cone), checked by hand.

    One cell of u0 = 100 V, R = 0.1 Ohm per unit of scale s (s cells in parallel-equivalent:
    loss R P^2 / (s u0^2)); discharge limit 50 A, so P_s <= 100 * 50 * s = 5000 s [W]. The
    10 kW interval needs P_s - 1e-5 P_s^2 / s = 10e3 W; with a battery price far above the
    losses the optimum is the smallest s whose limit admits that: at P_s = 5000 s the loss is
    1e-5 * 5000^2 s = 250 s, so 4750 s = 10e3 and s = 2.105263. Charging over three intervals
    at -P_s/3 = -3509 W stays inside the -20 A charge limit (-2000 s = -4211 W).
    """
    bat = cv_battery(
        current_limit="asymmetric",
        cell_i_max_a=50.0,
        cell_i_min_a=-20.0,
        scale=Scale(0.5, 5.0),
        cost_eur_per_scale=1e5,
    )
    p = Problem(
        name="hand asym",
        demand=fixed_demand([10e3, 0.0, 0.0, 0.0]),
        motor=lossless_motor(4),
        economy=ECO,
        buffers=(bat,),
        charger=sized(
            Charger, available=np.array([False, True, True, True]), power_max_w=1e5, efficiency=0.9
        ),
    )
    sol = solve_convex(p)
    s = 10e3 / 4750.0
    assert sol.status == "optimal"
    assert sol.sizes["battery"]["scale"] == pytest.approx(s, rel=1e-6)
    assert sol.trajectories["P_battery_internal_kw"][0] * 1e3 == pytest.approx(5000 * s, rel=1e-6)
    assert np.all(sol.trajectories["P_battery_internal_kw"][1:] * 1e3 > -2000 * s)
