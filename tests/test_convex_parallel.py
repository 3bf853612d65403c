"""Parallel topology (convex paper, case study 2 model): engine and motor on the gearbox input."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hevstudy.convex import solve_convex
from hevstudy.errors import InfeasibleDesign
from hevstudy.powertrain.problem import Engine, Problem, Scale, sized

from test_convex_small import ECO, cv_battery, fixed_demand, lossless_motor


def parallel_problem(c0_w: float = 0.0, on=None, demand=(30e3, 10e3)) -> Problem:
    n = len(demand)
    eng = sized(
        Engine,
        speed_rad_s=np.full(n, 200.0),
        fuel_c0_w=np.full(n, c0_w),
        fuel_c1=np.full(n, 2.5),
        fuel_c2_per_w=np.full(n, 1e-5),
        power_max_w=np.full(n, 1e5),
        rated_power_w=1e5,
        on=on,
        scale=Scale.at(1.0),
    )
    return Problem(
        name="parallel hand",
        demand=fixed_demand(list(demand)),
        motor=lossless_motor(n),
        economy=ECO,
        buffers=(cv_battery(cell_resistance_ohm=0.0),),
        combustion=eng,
        topology="parallel",
    )


def test_engine_levels_its_output_by_hand():
    """Hand optimum (eq. 49 fuel, lossless motor and battery, E(end) = E(start)).

    Demands (30, 10) kW over dt = 10 s. The engine outputs x1 + x2 = 40 kW in total (the
    battery only shifts energy); fuel sum c1 x + c2 x^2 is least at x1 = x2 = 20 kW:
    fuel = 2 dt (2.5 * 20e3 + 1e-5 * 20e3^2) = 20 * 54e3 J = 1.08 MJ.
    """
    sol = solve_convex(parallel_problem(on=np.array([True, True])))
    assert sol.trajectories["P_engine_mech_kw"] == pytest.approx([20.0, 20.0], rel=1e-6)
    # the shaft speed the fuel is priced at, 200 rad/s = 1909.86 rpm, is in the record (a replay
    # of P_fuel_kw from the map needs it; the stepped record had none before 2026-12-25)
    assert sol.trajectories["engine_speed_rpm"] == pytest.approx([200 * 60 / (2 * np.pi)] * 2)
    assert sol.extra["fuel_kwh"] * 3.6e6 == pytest.approx(1.08e6, rel=1e-6)
    assert sol.max_relative_slack < 1e-6


def test_threshold_search_switches_the_engine_off_when_idling_costs_more():
    """With idle fuel c0 = 10 kW, on in both intervals: 2 dt (10e3 + 54e3) = 1.28 MJ; on only in
    the 30 kW interval (threshold 20 kW), it gives all 40 kW there:
    dt (10e3 + 2.5 * 40e3 + 1e-5 * 40e3^2) = 10 * 126e3 = 1.26 MJ, the cheaper.
    """
    sol = solve_convex(parallel_problem(c0_w=10e3), thresholds_w=[0.0, 20e3])
    assert sol.extra["threshold_kw"] == 20.0
    assert sol.trajectories["engine_speed_rpm"][1] == 0.0  # off: no speed
    assert sol.trajectories["engine_on"].tolist() == [1.0, 0.0]
    assert sol.extra["fuel_kwh"] * 3.6e6 == pytest.approx(1.26e6, rel=1e-6)
    costs = dict(sol.extra["threshold_search"])
    fuel_eur_per_j = 1.6 / 38.6e6
    # per 100 m of cycle -> x 1000 for EUR/100 km
    assert costs[0.0] == pytest.approx(1.28e6 * fuel_eur_per_j * 1000, rel=1e-6)
    assert costs[20.0] == pytest.approx(1.26e6 * fuel_eur_per_j * 1000, rel=1e-6)


def test_parallel_infeasible_names_both_machines():
    p = parallel_problem(on=np.array([False, False]), demand=(30e3, 10e3))
    weak = dataclasses.replace(p, motor=lossless_motor(2, p_max_w=20e3))
    msg = r"motor \+ engine: the cycle needs 30.0 kW at t = 0 s"
    with pytest.raises(InfeasibleDesign, match=msg):
        solve_convex(weak)


def test_parallel_car_on_wltc_is_tight():
    # Case study 2 set-up (examples.parallel_car_problem, assumed maps) on WLTC class 3b with a
    # 1 h charge before it; gears by the hysteresis rule. Measured: slack ~5e-6 (largest where
    # the battery sits at its upper size bound and the brake takes 0.26 kWh), re-evaluation
    # ~3e-6.
    from hevstudy.cycles import insert_parking, load_cycle

    from convex_examples import parallel_car_problem

    cyc = insert_parking(load_cycle("wltc_class3b"), 0.0, 3600.0, charging=True)
    p = parallel_car_problem(cyc)
    sol = solve_convex(p, thresholds_w=[0.0, 5e3, 10e3], refine=False)  # the scan alone
    assert sol.status == "optimal"
    assert sol.max_relative_slack < 1e-4
    assert sol.extra["energy_balance_rel_error"] < 1e-4
    assert sol.fuel_l_per_100km > 0 and sol.electricity_kwh_per_100km > 0
    assert 0.5 <= sol.sizes["combustion"]["scale"] <= 1.5
    assert len(sol.extra["threshold_search"]) == 3
