"""Case study 1 of the convex paper (series plug-in city bus, battery + supercapacitor).

The bus line is ``examples.city_bus_cycle`` (30 stops 500 m apart, 14.5 km; built with
``hevstudy.cycles.build_bus_line``), not the paper's Gothenburg line, so the numbers of
Table II are not expected, only its trends:

- one long charge: a battery several times larger, no fuel, a lower total cost;
- seven short charges: a larger supercapacitor that absorbs most of the charged energy.

The engine-on threshold grid is cut to a few values around the optimum found with the full
default grid (64 kW for seven charges; engine never on for one long charge), to keep the
test short.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hevstudy.convex import solve_convex
from hevstudy.errors import InfeasibleDesign
from hevstudy.powertrain.problem import Scale, replace_sized
from hevstudy.powertrain.schedule import engine_on_by_threshold

from convex_examples import battery, city_bus_cycle, city_bus_problem, supercap


@pytest.fixture(scope="module")
def seven():
    p = city_bus_problem("seven-short-charges", city_bus_cycle("seven-short-charges"))
    return p, solve_convex(p, thresholds_w=[32e3, 64e3, 96e3, np.inf], refine=False)


@pytest.fixture(scope="module")
def one_long():
    p = city_bus_problem("one-long-charge", city_bus_cycle("one-long-charge"))
    return p, solve_convex(p, thresholds_w=[96e3, np.inf], refine=False)


def test_table2_trends(seven, one_long):
    _, a = seven
    _, b = one_long
    assert a.status == "optimal" and b.status == "optimal"
    # battery several times larger with one long charge (paper: 2.4 -> 15.6 kWh available)
    assert b.sizes["battery"]["usable_energy_kwh"] > 3 * a.sizes["battery"]["usable_energy_kwh"]
    # supercapacitor larger with seven short charges (paper: 0.8 vs 0.4 kWh)
    assert a.sizes["supercap"]["energy_kwh"] > b.sizes["supercap"]["energy_kwh"]
    # all-electric with one long charge (paper: 0 l/100 km), diesel with seven (paper: 16.4)
    assert b.fuel_l_per_100km == pytest.approx(0.0, abs=1e-6)
    assert a.fuel_l_per_100km > 1.0
    # total cost lower with one long charge (paper: 16.3 vs 31.7 EUR/100 km)
    assert b.costs_eur_per_100km["total"] < 0.9 * a.costs_eur_per_100km["total"]
    # seven short charges: the supercapacitor takes most of the charging energy (paper, Fig. 11)
    ea = a.extra
    assert ea["charged_energy_kwh_supercap"] > 10 * ea["charged_energy_kwh_battery"]
    # one long charge: the charger is sized down from 200 kW (paper: 121 kW)
    assert b.sizes["charger"]["power_kw"] < 200.0


def test_threshold_search_reports_every_try(seven):
    _, a = seven
    tried = a.extra["threshold_search"]
    assert [t for t, _ in tried] == [32.0, 64.0, 96.0, np.inf]
    # engine never on cannot sustain the bus with 3.9 kWh of charging: infeasible (None)
    assert tried[-1][1] is None
    best = min(c for _, c in tried if c is not None)
    assert a.costs_eur_per_100km["total"] == pytest.approx(best)
    assert a.extra["threshold_kw"] == 64.0


def test_relaxation_is_tight_and_reevaluation_agrees(seven, one_long):
    # Sidebar 3 of the paper: at the optimum every relaxed loss equals its model value. Measured
    # here ~1e-7 or below; braking waste is reported apart (``brake_energy_kwh``), not as slack.
    # The final drive has no relaxed loss (its loss is eliminated exactly, convex.build).
    for _, s in (seven, one_long):
        assert set(s.extra["slack"]) == {"motor", "battery", "supercap"}
        assert s.max_relative_slack < 1e-6
        # exact re-simulation of the buffers and the bus balance with unrelaxed losses
        assert s.extra["energy_balance_rel_error"] < 1e-6


def test_trajectories_have_units_and_equal_lengths(seven):
    p, a = seven
    tr = a.trajectories
    n = p.demand.n
    assert all(v.shape == (n,) for v in tr.values())
    for col in (
        "time_s",
        "soc_battery",
        "soc_supercap",
        "E_battery_kwh",
        "P_motor_mech_kw",
        "P_engine_elec_kw",
        "P_fuel_kw",
        "P_supercap_internal_kw",
        "P_charger_plug_kw",
    ):
        assert col in tr
    assert np.all(tr["soc_battery"] >= 0.2 - 1e-7) and np.all(tr["soc_battery"] <= 0.8 + 1e-7)
    # energy stays at the same level at the end of the cycle (default: E(end) = E(start))
    assert a.extra["final_soc_supercap"] == pytest.approx(a.extra["initial_soc_supercap"], abs=1e-6)
    a.record(job_id="x", name="seven", params={})  # JSON-serialisable


def test_ecos_agrees_with_clarabel():
    # Fixed sizes, one schedule (ECOS reaches its iteration limit on the free-size two-buffer
    # case, with the objective still within 2e-8; see docs/convex.md).
    cyc = city_bus_cycle("seven-short-charges", n_stops=8)
    p = city_bus_problem(
        "seven-short-charges",
        cyc,
        buffers=(battery(scale=Scale.at(1.0)), supercap(scale=Scale.at(2.0))),
    )
    on = engine_on_by_threshold(p.demand.baseline_power_w, 64e3)
    p = dataclasses.replace(p, engine=dataclasses.replace(p.engine, on=on))
    a = solve_convex(p, solver="clarabel")
    b = solve_convex(p, solver="ecos")
    assert b.status == "optimal"
    assert b.costs_eur_per_100km["total"] == pytest.approx(a.costs_eur_per_100km["total"], rel=1e-6)
    assert b.fuel_l_per_100km == pytest.approx(a.fuel_l_per_100km, rel=1e-5)


def test_too_small_motor_is_reported_with_time():
    cyc = city_bus_cycle("seven-short-charges", n_stops=4)
    p = city_bus_problem("seven-short-charges", cyc)
    small = dataclasses.replace(p, motor=replace_sized(p.motor, scale=Scale.at(0.5)))
    with pytest.raises(
        InfeasibleDesign,
        match=r"^motor: the cycle needs [\d.]+ kW at t = \d+ s "
        r"but the motor provides at most 100.0 kW",
    ):
        solve_convex(small, thresholds_w=[64e3])


def test_buffers_too_weak_is_caught_before_solving():
    # engine never on, buffers capped small: the power pre-check names the time
    cyc = city_bus_cycle("seven-short-charges", n_stops=8)
    p = city_bus_problem(
        "seven-short-charges",
        cyc,
        buffers=(battery(scale=Scale(0.05, 0.1)), supercap(scale=Scale(0.05, 0.1))),
    )
    with pytest.raises(InfeasibleDesign, match=r"electric supply: the motor needs .* at t = \d+ s"):
        solve_convex(p, thresholds_w=[np.inf])


def test_energy_shortfall_is_diagnosed_with_time(seven):
    # Engine never on with seven 10 s charges (3.9 kWh per lap): every power limit holds, but
    # the energy does not balance over the line; the diagnosis re-solve names where it starts.
    p, _ = seven
    with pytest.raises(InfeasibleDesign, match=r"electric supply: from t = \d+ s .* kW short"):
        solve_convex(p, thresholds_w=[np.inf])


def test_performance_part_keeps_the_engine_on():
    # A performance run (0 -> 12 m/s at 0.6 m/s^2, a bus-like requirement, assumed) appended
    # to a short line: the engine is on over the whole performance part (performance_engine
    # "on", the default), whatever the threshold; the schedule outside follows the rule.
    from hevstudy.cycles import append_performance_cycle

    cyc = append_performance_cycle(
        city_bus_cycle("seven-short-charges", n_stops=6), ([0.0, 20.0], [0.6, 0.6]), 1.0, 12.0, 1.0
    )
    p = city_bus_problem("seven-short-charges", cyc)
    assert p.demand.performance is not None and p.demand.performance.sum() > 10
    sol = solve_convex(p, thresholds_w=[np.inf])
    on = sol.trajectories["engine_on"].astype(bool)
    assert on[p.demand.performance].all()
    assert not on[~p.demand.performance].any()
    assert sol.max_relative_slack < 1e-6
