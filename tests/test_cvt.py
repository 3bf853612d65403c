"""The CVT extension of the convex paper (docs/convex.md, "CVT"): engine speed free, losses
convex in the squared speed, the engine's rotational energy a state."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.convex import solve_convex
from hevstudy.planner.jobs import expand
from hevstudy.powertrain.cvt import (
    chord_lines,
    fit_affine_per_range,
    fit_squared_speed,
    mean_per_range,
)
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.powertrain.problem import Cvt, Engine, Problem, Scale, sized

from test_convex_small import DT, ECO, cv_battery, fixed_demand, lossless_motor

ROOT = Path(__file__).resolve().parent.parent
PHEV = ROOT / "configs" / "phev_parallel.yaml"
CVT_CONFIG = ROOT / "configs" / "phev_parallel_cvt.yaml"
RPM = 2 * np.pi / 60

# an engine map whose fuel the CVT's fit in the squared speed reproduces exactly on every
# speed range (so the tests below compare transmissions, not fits): c0 = 4 kW, c1 = 1.5 (fuel
# 2.5 P), c2 = 1.5e-3 /kW. (A map linear in w between grid points is not affine in w^2: on a
# range of speeds the fit would differ by tens of watts; test_fit_* test the fit itself.)
GRID_RPM = [0.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0, 6000.0, 7000.0]
EXACT_MAP = {
    "kind": "quadratic",
    "speed_rpm": GRID_RPM,
    "c0_kw": [4.0] * len(GRID_RPM),
    "c1": [1.5] * len(GRID_RPM),
    "c2_per_kw": [1.5e-3] * len(GRID_RPM),
}
# a motor indifferent to its speed: one loss point, no torque limit (power limit only)
FLAT_MOTOR_LOSS = {"kind": "quadratic", "speed_rpm": [0.0], "c0_kw": [0.3], "c1": [0.02],
                   "c2_per_kw": [1e-4]}  # fmt: skip


def small_car(gearbox: dict, *, flat_motor: bool = False) -> dict:
    """phev_parallel.yaml on WLTC class 1 without charging or performance run, the exact-fit engine
    map and no torque limit (the limit is the 65 kW power alone), one engine threshold."""
    data = yaml.safe_load(PHEV.read_text())
    data.update({"cycle": {"name": "wltc_class1"}, "charging": {"mode": "none"}, "performance": {}})
    data["solver"]["engine_on_thresholds_kw"] = [4]
    comps = data["components"]
    comps.pop("charger")
    comps["engine"]["loss"] = EXACT_MAP
    comps["engine"].pop("limits")
    comps["gearbox"] = gearbox
    if flat_motor:
        comps["motor"]["loss"] = FLAT_MOTOR_LOSS
        comps["motor"].pop("limits")
    return data


def solve_study(data: dict, solver: str = "clarabel"):
    study = expand(data, base_dir=ROOT / "configs")[0].study
    prob, _ = study_problem(study, mission_cycle(study, ROOT / "configs"))
    return prob, solve_convex(prob, thresholds_w=[4e3], solver=solver)


def cvt(**kw) -> dict:
    return {"type": "cvt", "efficiency": 0.97, "input_inertia_kgm2": 0.0, **kw}


def test_a_cvt_with_one_ratio_is_the_fixed_gear():
    """The issue's limiting case: a CVT whose ratio range is the single ratio 1.4 (motor gear
    1.4, the same 97 %, no inertia) is the one-speed gearbox of ratio 1.4: every interval has
    the engine speed of that gear, so the program is the stepped one written in the squared
    speed, with sizes free. Same total cost to the solver's tolerance (gap 1e-7)."""
    _, stepped = solve_study(small_car({"type": "gearbox", "ratios": [1.4], "efficiency": 0.97}))
    prob, single = solve_study(small_car(cvt(ratio_min=1.4, ratio_max=1.4, motor_ratio=1.4)))
    assert prob.cvt is not None and prob.cvt.fit_errors["c0_max_w"] < 1e-6  # the map is exact
    assert stepped.status == single.status == "optimal"
    a, b = stepped.costs_eur_per_100km, single.costs_eur_per_100km
    assert b["total"] == pytest.approx(a["total"], rel=1e-6)
    assert single.fuel_l_per_100km == pytest.approx(stepped.fuel_l_per_100km, rel=1e-5)
    for name in ("combustion", "motor", "battery"):
        assert single.sizes[name]["scale"] == pytest.approx(
            stepped.sizes[name]["scale"], rel=1e-4, abs=1e-5
        )
    # the engine turns at the gear's speed wherever it is on and not slipping at idle
    free = (single.trajectories["engine_on"] > 0) & ~prob.cvt.stepped_model
    assert free.any()
    assert single.trajectories["cvt_ratio"][free] == pytest.approx(1.4, rel=1e-6)


def test_a_cvt_covering_the_gears_is_never_dearer_when_the_motor_ignores_its_speed():
    """With the ratio range 0.65..3.6 covering the six gears, every engine speed of the
    6-speed's gear sequence is open to the CVT on every interval (slip below idle included, at
    the same first gear). The CVT moves the motor to a fixed gear, so the 6-speed's schedule is
    a feasible point of the CVT's program only when the motor's loss and limit do not depend
    on its speed: with such a motor (one loss point, power limit only) and no inertia the CVT
    cannot cost more, up to the solver's tolerance. (The shipped car's motor does care: see
    docs/convex.md, "CVT", where the comparison is measured.)

    ECOS solves both: with this speed-independent engine map the CVT's speeds are a flat
    direction of the objective, and Clarabel stopped "optimal" 2.2e-5 above the optimum on
    NEDC (motor relaxation slack 7e-4; here 2e-6 off, slack 2.4e-4 on the 6-speed), where
    ECOS gives the two optima equal to 5e-10 (2.4e-10 here).
    """
    six = {
        "type": "gearbox",
        "ratios": [3.6, 2.1, 1.4, 1.0, 0.8, 0.65],
        "efficiency": 0.97,
        "upshift_speed_rpm": 2500,
        "downshift_speed_rpm": 1200,
    }
    _, stepped = solve_study(small_car(six, flat_motor=True), "ecos")
    _, free = solve_study(
        small_car(cvt(ratio_min=0.65, ratio_max=3.6, motor_ratio=1.0), flat_motor=True), "ecos"
    )
    assert stepped.status == free.status == "optimal"
    total_6, total_cvt = stepped.costs_eur_per_100km["total"], free.costs_eur_per_100km["total"]
    assert total_cvt <= total_6 * (1 + 1e-7)
    # a map that ignores the speed leaves the CVT nothing to gain but the slip of the higher
    # gears below idle: equal here to 1e-6
    assert total_cvt == pytest.approx(total_6, rel=1e-6)


def hand_cvt_problem(speed_lo, speed_hi, inertia: float) -> Problem:
    """Three 10 s intervals, demand 10, 20, 15 kW, engine on throughout with fuel 2.5 P (no c0,
    no c2), a lossless motor and battery, the engine's speed in ``[speed_lo, speed_hi]``."""
    n = 3
    demand = fixed_demand([10e3, 20e3, 15e3])
    eng = sized(
        Engine,
        speed_rad_s=np.full(n, 300.0),
        fuel_c0_w=np.zeros(n),
        fuel_c1=np.full(n, 2.5),
        fuel_c2_per_w=np.zeros(n),
        power_max_w=np.full(n, 1e5),
        rated_power_w=1e5,
        on=np.ones(n, bool),
        scale=Scale.at(1.0),
    )
    top = 400.0
    gear = Cvt(
        efficiency=1.0,
        ratio_min=1.0,
        ratio_max=1.0,
        motor_ratio=1.0,
        output_speed_rad_s=np.full(n, 300.0),
        speed_min_rad_s=np.asarray(speed_lo, float),
        speed_max_rad_s=np.asarray(speed_hi, float),
        stepped_model=np.zeros(n, bool),
        speed_ref_rad_s=top,
        fuel_a_w=np.zeros(n),
        fuel_b_w=np.zeros(n),
        fuel_c1=np.full(n, 2.5),
        fuel_g_per_w=0.0,
        fuel_d_per_w=0.0,
        limit_x=np.array([0.0, 1.0]),
        limit_w=np.array([1e5, 1e5]),
        inertia_kgm2_per_scale=inertia,
        map_speed_rad_s=np.array([0.0, top]),
        map_c0_w=np.zeros(2),
        map_c1=np.full(2, 2.5),
        map_c2_per_w=np.zeros(2),
    )
    return Problem(
        name="cvt hand",
        demand=demand,
        motor=lossless_motor(n),
        economy=ECO,
        buffers=(cv_battery(cell_resistance_ohm=0.0),),
        combustion=eng,
        topology="parallel",
        cvt=gear,
    )


def test_rotational_energy_by_hand():
    """The engine's rotational energy E = J w^2 / 2 is a state; its rate enters the crank power.

    Speeds fixed at 100, 200, 300 rad/s over three 10 s intervals, J = 50 kg m^2:
    E = 0.25, 1.0, 2.25 MJ; from standstill (E = 0 before the start, paid) the rotational
    power is (0.25, 0.75, 1.25) MJ / 10 s = 25, 75, 125 kW. The battery is lossless and ends
    where it starts, so the crank delivers the wheels' 450 kJ plus the 2.25 MJ left in the
    flywheel at the end: fuel = 2.5 x 2.7 MJ = 6.75 MJ (J = 0: 2.5 x 0.45 MJ = 1.125 MJ).
    """
    w = np.array([100.0, 200.0, 300.0])
    sol = solve_convex(hand_cvt_problem(w, w, inertia=50.0))
    assert sol.status == "optimal"
    rot = sol.trajectories["P_engine_rotational_kw"]
    assert rot == pytest.approx([25.0, 75.0, 125.0], rel=1e-9)
    assert sol.trajectories["engine_speed_rpm"] == pytest.approx(w / RPM, rel=1e-9)
    assert sol.extra["fuel_kwh"] * 3.6e6 == pytest.approx(6.75e6, rel=1e-6)
    crank = sol.trajectories["P_engine_mech_kw"]
    cvt_in = sol.trajectories["P_cvt_in_kw"]
    assert crank - cvt_in == pytest.approx(rot, abs=1e-6)
    none = solve_convex(hand_cvt_problem(w, w, inertia=0.0))
    assert none.extra["fuel_kwh"] * 3.6e6 == pytest.approx(1.125e6, rel=1e-6)
    assert DT == 10.0


def test_free_speed_ends_where_the_flywheel_costs_least():
    """The same problem with the speed free in 100..300 rad/s on every interval: the fuel is
    linear in the crank energy, so the optimum pays only the flywheel energy the engine keeps at
    the end of the cycle, at the lowest speed: 50 x 100^2 / 2 = 0.25 MJ; fuel 2.5 x (0.45 +
    0.25) MJ = 1.75 MJ, whatever the speeds before the end (the spin-up is recovered when
    the engine slows)."""
    sol = solve_convex(hand_cvt_problem(np.full(3, 100.0), np.full(3, 300.0), inertia=50.0))
    assert sol.status == "optimal"
    assert sol.extra["fuel_kwh"] * 3.6e6 == pytest.approx(1.75e6, rel=1e-6)
    assert sol.trajectories["engine_speed_rpm"][-1] == pytest.approx(100.0 / RPM, rel=1e-5)


def test_fit_in_the_squared_speed():
    """The fit reproduces a map that is affine in w^2 (c0), constant (c1) and g + d / w^2
    (c2) exactly; a Willans friction c0 = 20 W s w is concave in w^2 and the affine fit misses
    it by a reported error. Chords of a concave limit are exact at the grid points."""
    w = np.linspace(85.0, 680.0, 64)
    x = (w / 680.0) ** 2
    fit = fit_squared_speed(
        w, 1e3 + 50.0 * x * 1e3, np.full(64, 2.5), 1e-6 + 2e-7 / x, np.full(64, 6.5e4), 680.0
    )
    assert (fit.fuel_a_w, fit.fuel_b_w, fit.fuel_c1) == pytest.approx((1e3, 5e4, 2.5), rel=1e-9)
    assert (fit.fuel_g_per_w, fit.fuel_d_per_w) == pytest.approx((1e-6, 2e-7), rel=1e-6)
    assert fit.errors["c0_max_w"] < 1e-6
    willans = fit_squared_speed(
        w, 20.0 * w, np.full(64, 2.5), np.full(64, 1.5e-6), np.full(64, 6.5e4), 680.0
    )
    # least squares of 20 w on [85, 680] rad/s against a + b w^2: the error is largest at idle
    assert 1e3 < willans.errors["c0_max_w"] < 2e3
    # the chords of P <= 150 w (concave in x): at a grid point each covering chord is exact
    xs = (np.linspace(85.0, 680.0, 10) / 680.0) ** 2
    rows, alpha, beta = chord_lines(xs, 150.0 * 680.0 * np.sqrt(xs), xs[[3]], xs[[3]])
    assert set(rows) == {0}
    assert np.min(alpha + beta * xs[3]) == pytest.approx(150.0 * 680.0 * np.sqrt(xs[3]))


def test_fit_per_interval_range():
    """Per interval over its own speed range: a single speed gives the value there; a Willans
    friction 20 W s w over 85..170 rad/s misses far less than over the engine's whole range
    (its line over 85..680 rad/s misses by more than 1 kW, above); c1 is the range's mean."""
    lo = np.array([300.0, 85.0, 85.0])
    hi = np.array([300.0, 170.0, 680.0])
    a, b, err = fit_affine_per_range(lo, hi, lambda w: 20.0 * w, 680.0, kind="lstsq")
    assert (a[0], b[0], err[0]) == pytest.approx((6000.0, 0.0, 0.0), abs=1e-9)
    # least squares over 16 samples: 94 W over 85..170 rad/s, 1.63 kW over 85..680 rad/s
    # (measured; the range of 20 w is 1.7 kW and 11.9 kW)
    assert err[1] < 0.1 * err[2]
    assert err[1] == pytest.approx(94.4, abs=0.1) and err[2] == pytest.approx(1634.7, abs=0.1)
    # the chord (the default) is exact at the ends and below the concave 20 w between them.
    # By hand: in w the chord is 20 (w_lo + (w^2 - w_lo^2) / (w_lo + w_hi)), its gap
    # 20 (w - w_lo)(w_hi - w) / (w_lo + w_hi), largest at the mid-speed: 141.7 W on 85..170
    a, b, err = fit_affine_per_range(lo, hi, lambda w: 20.0 * w, 680.0)
    xs = (np.array([85.0, 170.0, 680.0]) / 680.0) ** 2
    assert a[1] + b[1] * xs[0] == pytest.approx(1700.0) and a[1] + b[1] * xs[1] == pytest.approx(
        3400.0
    )
    gap = 20.0 * (127.5 - 85.0) * (170.0 - 127.5) / 255.0
    assert err[1] == pytest.approx(gap, rel=1e-2)  # sampled on 16 speeds, not at the mid-speed
    assert np.all(
        a[2] + b[2] * ((np.linspace(85, 680, 50) / 680) ** 2)
        <= 20 * np.linspace(85, 680, 50) + 1e-9
    )
    m, dev = mean_per_range(lo, hi, lambda w: 2.5 + 0.0 * w)
    assert m == pytest.approx([2.5, 2.5, 2.5]) and dev == pytest.approx([0.0, 0.0, 0.0])


def test_the_shipped_cvt_study_validates_and_the_dp_refuses_it(cli):
    code, _, err = cli("validate", str(CVT_CONFIG))
    assert code == 0, err
    code, out, err = cli("validate", str(CVT_CONFIG), "--set", "method=dp")
    assert code == 2
    assert "components.gearbox.type" in err and "Traceback" not in out + err


@pytest.mark.parametrize(
    "override, fragment",
    [
        ("components.gearbox.ratio_min=4.0", "ratio_min"),
        ("components.gearbox.efficiency=1.5", "components.gearbox.efficiency"),
        ("components.gearbox.motor_ratio=0", "components.gearbox.motor_ratio"),
        ("components.gearbox.ratios=[3.0]", "components.gearbox"),
        ("components.engine.idle_speed_rpm=0", "idle_speed_rpm"),
    ],
)
def test_bad_cvt_values_exit_2_naming_the_field(cli, override, fragment):
    code, out, err = cli("validate", str(CVT_CONFIG), "--set", override)
    assert code == 2, err
    assert fragment in err and "Traceback" not in out + err


def test_osqp_on_a_cvt_is_refused_at_validate_not_at_run(cli):
    """Every size fixed and a constant OCV pass OSQP's other conditions; the CVT's fuel model has
    a cone per interval, which the cut back-end cannot take: `validate` says so (exit 2), as
    `run` would (found at integration: validate passed, run failed)."""
    sets = [
        "solver.backend=osqp",
        "components.engine.scale=1",
        "components.motor.scale=1",
        "components.battery.scale=1",
        "components.battery.cell.capacitance_f=null",
    ]
    code, out, err = cli("validate", str(CVT_CONFIG), *[a for s in sets for a in ("--set", s)])
    assert code == 2, out + err
    assert "components.gearbox.type" in err and "Traceback" not in out + err


def test_a_slipping_launch_prices_the_spin_up_at_the_shaft():
    """``test_rotational_energy_by_hand``'s problem with its first interval a launch below idle:
    the engine at its fixed speed, the clutch slipping with k = 2, the per-interval model in
    the power the clutch passes (c1 x k = 5). The shaft gives k P_in + P_rot: the spin-up (25
    kW, 0.25 MJ) does not pass the clutch and costs the unslipped 2.5 per J, and the passed
    power the slipped 5 (the clutch passes nothing back: P_in >= 0). The lossless battery then
    drives the wheels' 10 kW there (P_in = 0), and the fuel is 2.5 x 2.7 MJ = 6.75 MJ, as with
    no slip. Before 2026-12-25 the slip factor multiplied the spin-up too: 5 x 0.25 MJ + 2.5 x
    2.45 MJ = 7.375 MJ (found by an independent replay of the shipped CVT study's launch)."""
    w = np.array([100.0, 200.0, 300.0])
    base = hand_cvt_problem(w, w, inertia=50.0)
    # the crank's limits (the stepped interval's and the CVT's curve) raised from 100 kW so that
    # they do not bind: the 2.7 MJ could then come from any interval
    eng = dataclasses.replace(
        base.combustion, fuel_c1=np.array([5.0, 2.5, 2.5]), power_max_w=np.full(3, 1e6)
    )
    cvt = dataclasses.replace(
        base.cvt,
        stepped_model=np.array([True, False, False]),
        slip_factor=np.array([2.0, 1, 1]),
        limit_w=np.full(2, 1e6),
    )
    sol = solve_convex(dataclasses.replace(base, combustion=eng, cvt=cvt))
    assert sol.status == "optimal"
    assert sol.trajectories["P_engine_rotational_kw"][0] == pytest.approx(25.0, rel=1e-9)
    assert sol.trajectories["P_cvt_in_kw"][0] == pytest.approx(0.0, abs=1e-5)
    assert sol.extra["fuel_kwh"] * 3.6e6 == pytest.approx(6.75e6, rel=1e-6)
