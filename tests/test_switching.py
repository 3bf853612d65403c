"""Switching costs in the DP formulations built from the model (issue 25, item 1): least
engine on and off times (``min_on_s``, ``min_off_s``, counter modes of ``dp.engine``), the
start penalty in every DP, and the records' starts, shifts and engine-on time.

The reference of the counter is a brute force over every on/off and control sequence of a
short horizon; the formulations' trajectories are checked run by run with
:func:`runs_respect_min_times`.
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from hevstudy.dp.engine import (
    AdditiveTransition,
    Modes,
    StageTables,
    StateGrid,
    TabulatedProblem,
    hold_problem,
    hold_stages,
    runs_respect_min_times,
    solve,
    unhold,
)
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study
from tests.conftest import REDUCED_BUS, ROOT

#: one xdist worker with tests/test_dp_buffers.py: both read the same convex design
pytestmark = REDUCED_BUS

CONFIGS = Path(__file__).parent.parent / "configs"
#: the series plug-in car at the convex method's sizes, as tests/test_dp_series_model.py
SERIES_FIXED = [
    "components.motor.scale=1.19",
    "components.egu.scale=0.68",
    "components.battery.scale=1.76",
]
#: one NEDC, no parking: a short drive for the formulations' tests
SHORT = ["cycle.name=nedc", "cycle.repeat=1", "cycle.parking=[]"]


def _brute_force(cost, switch, on, min_on, min_off, mode0, x0, window):
    """Least cost over every (mode, control) sequence whose runs keep the least times
    [stages]: an exhaustive enumeration, the definition the counter modes must meet."""
    n, n_m, n_u = cost.shape
    best = np.inf
    for modes in itertools.product(range(n_m), repeat=n):
        seq = np.array((mode0,) + modes)
        st = on[seq]
        # every run after the first switch (started at stage k >= 0) that the cycle does not
        # end must last its least number of stages; the run that continues mode0 is free
        edges = np.flatnonzero(np.diff(st.astype(int))) + 1  # index into seq
        ok = True
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            if b - a < (min_on if st[a] else min_off):
                ok = False
        if not ok:
            continue
        sw = sum(switch[seq[k], seq[k + 1]] for k in range(n))
        for us in itertools.product(range(n_u), repeat=n):
            x = x0 + sum(u * 2 - 1 for u in us)  # drive -1 / +1
            if not window[0] <= x <= window[1]:
                continue
            c = sw + sum(cost[k, modes[k], us[k]] for k in range(n))
            best = min(best, c)
    return best


@pytest.mark.parametrize(("min_on", "min_off", "seed"), [(3, 2, 0), (2, 3, 1), (4, 1, 2)])
def test_counter_modes_match_a_brute_force(min_on, min_off, seed):
    # 7 stages, modes off/on, controls -1/+1 on an integer grid (interpolation exact): the DP
    # with the counter modes finds the brute force's least cost, and its runs keep the times
    rng = np.random.default_rng(seed)
    n, n_u = 7, 2
    cost = rng.uniform(0.0, 1.0, (n, 2, n_u))
    # on is much cheaper on even stages, off on odd ones: the free optimum chatters
    cost[::2, 1, :] -= 0.8
    cost[1::2, 0, :] -= 0.8
    switch = np.array([[0.0, 0.05], [0.0, 0.0]])
    drive = np.broadcast_to(np.array([-1.0, 1.0]), (n, 2, n_u)).copy()
    tab = StageTables(
        drive=drive,
        cost=cost,
        reason=np.zeros((n, 2, n_u), np.int8),
        dt_s=np.ones(n),
        u=np.array([-1.0, 1.0]),
    )
    base = TabulatedProblem(
        grid=StateGrid(0.0, 14.0, 15),
        tables=tab,
        transition=AdditiveTransition(),
        x0=7.0,
        modes=Modes.free(("off", "on"), switch),
        mode0=0,
    )
    prob, held = hold_problem(base, (False, True), float(min_on), float(min_off))
    assert held is not None and prob.modes.n == min_on + min_off
    res = unhold(solve(prob, (6.0, 8.0), method="penalty"), held)
    ref = _brute_force(cost, switch, np.array([False, True]), min_on, min_off, 0, 7, (6, 8))
    assert res.total_cost == pytest.approx(ref, abs=1e-9)
    on = res.mode[1:] == 1
    assert runs_respect_min_times(on, np.ones(n), min_on, min_off)
    # and without the times the optimum is cheaper here (the times bind)
    free = solve(base, (6.0, 8.0), method="penalty")
    assert free.total_cost < ref - 1e-9
    assert not runs_respect_min_times(free.mode[1:] == 1, np.ones(n), min_on, min_off)


def test_runs_respect_min_times_counts_time():
    # hand-made: off 1 s, on 2 + 1 s (3 s), off 0.5 s, on 4 s (the last run: the cycle ends it)
    on = np.array([0, 1, 1, 0, 1], bool)
    dt = np.array([1.0, 2.0, 1.0, 0.5, 4.0])
    assert runs_respect_min_times(on, dt, 3.0, 0.5)
    assert not runs_respect_min_times(on, dt, 3.5, 0.5)  # the on run lasts 3 s
    assert not runs_respect_min_times(on, dt, 3.0, 1.0)  # the off run lasts 0.5 s
    # the counter counts stages of the shortest step: 5 s at steps of 1 and 2 s -> 5 stages
    assert hold_stages(5.0, np.array([1.0, 2.0])) == 5
    assert hold_stages(0.0, np.array([1.0])) == 1


# --------------------------------------------------------------------------------------------
# the formulations built from the model
# --------------------------------------------------------------------------------------------


def _interval_s(sol) -> np.ndarray:
    """The record's interval lengths [s]: ``engine_on`` holds from ``time_s[k]`` to the next
    sample, the last interval as long as the one before (the shipped cycles end on their
    uniform step)."""
    t = np.asarray(sol.trajectories["time_s"], float)
    return np.diff(t, append=2 * t[-1] - t[-2])


def _on_runs_ok(sol, min_on, min_off) -> bool:
    """The record's engine state per interval against the least times."""
    on = np.asarray(sol.trajectories["engine_on"], float) > 0.5
    return runs_respect_min_times(on, _interval_s(sol), min_on, min_off)


@pytest.fixture(scope="module")
def series_short():

    study = load_study(CONFIGS / "series_phev.yaml", SERIES_FIXED + SHORT)
    return study_problem(study, mission_cycle(study, CONFIGS))


def test_series_dp_keeps_the_least_on_and_off_times(series_short):
    # the series plug-in car on one NEDC at 101 x 21: the free optimum starts the EGU 40
    # times with runs shorter than 5 s (measured); with 5 s on and off every run lasts 5 s
    # and the cost moves little (the times only forbid chattering)
    from hevstudy.dp.formulations.series import solve_series

    prob, names = series_short
    free = solve_series(prob, names=names, n_soc=101, n_u=21)
    held = solve_series(prob, names=names, n_soc=101, n_u=21, min_on_s=5.0, min_off_s=5.0)
    assert not _on_runs_ok(free, 5.0, 5.0)
    assert _on_runs_ok(held, 5.0, 5.0)
    assert held.extra["min_on_s"] == 5.0 and held.extra["min_off_s"] == 5.0
    assert held.extra["engine_starts"] < free.extra["engine_starts"]
    op_free, op_held = (s.costs_eur_per_100km["operational"] for s in (free, held))
    assert op_free <= op_held <= op_free * 1.02  # a restriction: never cheaper
    for s in (free, held):
        on_s = float(prob.demand.dt_s @ s.trajectories["engine_on"])
        assert s.extra["engine_on_time_s"] == pytest.approx(on_s)


def _parallel_study(extra=()):
    # configs/phev_parallel.yaml at the convex sizes of tests/test_dp_parallel_model.py, one
    # NEDC without parking, a coarse grid, the DP with the initial SOC given (no search)
    sizes = [
        "components.motor.scale=0.566363964406542",
        "components.engine.scale=1.0988735199488646",
        "components.battery.scale=1.8707474822940786",
    ]
    grid = [
        "method=dp",
        "solver.soc_points=101",
        "solver.control_points=21",
        "solver.options={soc_initial: 0.5}",
        "components.engine.start_penalty_g=0",  # the shipped car's cost off: the free case
    ]
    return load_study(CONFIGS / "phev_parallel.yaml", sizes + SHORT + grid + list(extra))


def test_parallel_dp_keeps_the_least_times_and_reports_starts_and_shifts():
    from hevstudy.dp.formulations.parallel import solve_parallel_study

    sols = {}
    for key, extra in (
        ("free", []),
        ("held", ["components.engine.min_on_s=5", "components.engine.min_off_s=5"]),
        ("penalty", ["components.engine.start_penalty_g=1.0"]),
    ):
        study = _parallel_study(extra)
        sols[key] = solve_parallel_study(study, mission_cycle(study, CONFIGS))
    assert not _on_runs_ok(sols["free"], 5.0, 5.0)
    assert _on_runs_ok(sols["held"], 5.0, 5.0)
    # 1 g per start: fewer starts (measured 19 -> 4 on this NEDC)
    assert sols["penalty"].extra["engine_starts"] < sols["free"].extra["engine_starts"]
    for s in sols.values():
        assert {"engine_starts", "gear_shifts", "engine_on_time_s"} <= set(s.extra)
        assert s.extra["engine_starts"] == s.extra["engine_starts_dp"]


@pytest.fixture(scope="module")
def bus(reduced_bus_checked):
    """configs/city_bus_buffers.yaml cut to four stops, as tests/test_dp_buffers.py, at its
    convex design: the job and the fixed design (the session's convex, tests/conftest.py)."""
    from hevstudy.planner.crosscheck import fixed_design

    job, convex = reduced_bus_checked
    return job, fixed_design(job.study, convex)


def _bus_solve(bus, **egu):
    from hevstudy.dp.formulations import buffers
    from hevstudy.planner.execute import mission_cycle

    job, fixed = bus
    data = fixed.model_dump()
    data["solver"]["options"] = {
        "buffer_soc_points": [31, 21],
        "source_points": 9,
        "split_points": 9,
        "brake_points": 4,
    }
    data["components"]["egu"].update(egu)
    study = type(fixed).model_validate(data)
    return buffers.solve_buffers_study(study, mission_cycle(study, job.base_dir))


def test_two_buffer_dp_takes_a_start_penalty_and_the_least_times(bus):
    # before issue 25 the two-buffer DP refused a start penalty; on the reduced bus at the
    # coarse grid the free optimum starts the EGU 22 times (measured), 2 g per start 3 times
    free = _bus_solve(bus)
    dear = _bus_solve(bus, start_penalty_g=2.0)
    held = _bus_solve(bus, min_on_s=5.0, min_off_s=5.0)
    assert dear.extra["engine_starts"] < free.extra["engine_starts"]
    assert dear.extra["start_penalty_eur"] > 0
    assert dear.extra["start_penalty_eur_total"] == pytest.approx(
        dear.extra["start_penalty_eur"] * dear.extra["engine_starts"]
    )
    op = [s.costs_eur_per_100km["operational"] for s in (free, dear, held)]
    assert op[0] <= op[1] and op[0] <= op[2]
    assert not _on_runs_ok(free, 5.0, 5.0)
    assert _on_runs_ok(held, 5.0, 5.0)
    assert held.extra["engine_on_time_s"] > 0


def test_the_ecms_record_carries_the_engine_on_time():
    # configs/series_phev_ecms.yaml through the planner with a given factor (as
    # tests/test_ecms.py's chain test), no DP or convex beside it: the controller's record
    from hevstudy.planner.ecms_chain import as_method
    from hevstudy.planner.execute import method_entry
    from hevstudy.powertrain.mission import mission_cycle

    st = load_study(
        CONFIGS / "series_phev_ecms.yaml",
        ["solver.ecms.equivalence=3.0", "solver.ecms.compare_dp=false"],
    )
    st = as_method(st, "ecms", "jn1015")
    sol = method_entry("ecms").solve(st, mission_cycle(st, CONFIGS), None)
    assert sol.ok
    on = np.asarray(sol.trajectories["engine_on"], float) > 0.5
    assert sol.extra["engine_on_time_s"] == pytest.approx(float(_interval_s(sol) @ on))
    assert sol.extra["engine_starts"] >= 1


def test_thermal_dp_keeps_the_least_on_time():
    # configs/series_phev_thermal.yaml (the series plug-in car with a thermal battery, the
    # two-state DP SOC x temperature) on one NEDC at a coarse grid, without the shipped start
    # penalty (0.56 g, configs/series_phev.yaml: with it no on run is under 3 s to begin with):
    # free, 35 starts with on runs under 3 s; with min_on_s 3, 28 starts (measured), every on
    # run 3 s or more
    from hevstudy.dp.from_study import solve_dp_study
    from hevstudy.powertrain.mission import mission_cycle

    sols = []
    for extra in ([], ["components.egu.min_on_s=3"]):
        study = load_study(
            CONFIGS / "series_phev_thermal.yaml",
            [
                "method=dp",
                *SHORT,
                "solver.soc_points=41",
                "solver.control_points=11",
                "solver.options={temperature_points: 4, brake_points: 5}",
                "components.egu.start_penalty_g=0",
                *extra,
            ],
        )
        sols.append(solve_dp_study(study, mission_cycle(study, CONFIGS)))
    free, held = sols
    assert free.status == held.status == "optimal"
    assert not _on_runs_ok(free, 3.0, 0.0)
    assert _on_runs_ok(held, 3.0, 0.0)
    assert held.extra["min_on_s"] == 3.0 and "max_temperature_c_battery" in held.extra
    assert held.extra["engine_starts"] < free.extra["engine_starts"]


def test_ecms_holds_the_least_on_and_off_times():
    # the causal controller holds the EGU state: on JN10-15 at factor 3.0 (as above) it starts
    # 32 times with off runs shorter than 5 s, with 5 s on and off 19 times, every run held
    # (measured); min_on_s is the longer of the EGU's and solver.ecms.min_on_s (2 s)
    from hevstudy.planner.ecms_chain import as_method
    from hevstudy.planner.execute import method_entry
    from hevstudy.powertrain.mission import mission_cycle

    sols = []
    for extra in ([], ["components.egu.min_on_s=5", "components.egu.min_off_s=5"]):
        st = load_study(
            CONFIGS / "series_phev_ecms.yaml",
            ["solver.ecms.equivalence=3.0", "solver.ecms.compare_dp=false", *extra],
        )
        st = as_method(st, "ecms", "jn1015")
        sols.append(method_entry("ecms").solve(st, mission_cycle(st, CONFIGS), None))
    free, held = sols
    assert free.ok and held.ok
    assert not _on_runs_ok(free, 5.0, 5.0) and _on_runs_ok(free, 2.0, 0.0)
    assert _on_runs_ok(held, 5.0, 5.0)
    assert held.extra["engine_starts"] < free.extra["engine_starts"]
    assert (held.extra["min_on_s"], held.extra["min_off_s"]) == (5.0, 5.0)
    assert free.extra["min_on_s"] == 2.0


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("value", ["-1", "61"])
def test_min_times_out_of_range_are_refused(cli, value):
    # 0 .. 60 s (schemas/components.py: every stage of hold is a DP mode)
    code, out, err = cli(
        "validate", CONFIGS / "series_phev.yaml", "--set", f"components.egu.min_on_s={value}"
    )
    assert code == 2, out + err
    assert "components.egu.min_on_s: expected a value in [0, 60] s" in out + err


def test_min_times_in_range_validate(cli):
    code, out, err = cli(
        "validate", CONFIGS / "series_phev.yaml", "--set", "components.egu.min_on_s=5"
    )
    assert code == 0, out + err


def test_a_conventional_dp_refuses_least_times(cli):
    # the conventional car's engine state is the model's rule, not a DP decision: validate
    # (which builds each job's DP) refuses the times with the reason
    code, out, err = cli(
        "validate",
        CONFIGS / "conventional_baseline.yaml",
        "--set",
        "components.engine.min_on_s=3",
    )
    assert code == 2, out + err
    assert "components.engine.min_on_s" in out + err
    assert "fixed by the model's rule" in " ".join((out + err).split())


def test_a_papers_formulation_refuses_a_least_on_time(cli):
    # the racing study runs on the series model DP, whose counter modes hold a least on-time
    # (its own formulation, which had none and refused it, is gone)
    study = ROOT / "configs" / "series_racing_dp.yaml"
    code, _o, err = cli("validate", study, "--set", "components.egu.min_on_s=5")
    assert code == 0, err
    # the P2 study runs on the parallel model DP, whose counter modes hold it
    p2 = ROOT / "configs" / "p2_hev_nedc_dp.yaml"
    code, _o, err = cli("validate", p2, "--set", "components.engine.min_on_s=5")
    assert code == 0, err
