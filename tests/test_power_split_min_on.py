"""Least engine on and off times in the power-split DP and ECMS (issue 25: "minimum on-time is
respected in every DP trajectory"): the counter modes of ``dp.engine.hold_problem`` as the
series and parallel DPs build them, dp_grid's mode count, ECMS's held engine state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hevstudy.cycles.core import Cycle
from hevstudy.cycles.library import load_cycle
from hevstudy.dp.engine import hold_stages, runs_respect_min_times
from hevstudy.dp.formulations.power_split import solve_power_split_study
from hevstudy.dp.from_study import dp_grid
from hevstudy.schemas.load import load_study
from hevstudy.schemas.study import Study

ROOT = Path(__file__).resolve().parents[1]
PRIUS = ROOT / "configs" / "prius_power_split.yaml"
#: a coarser engine grid than the shipped 24 x 20 (the test's speed; the counter does not
#: depend on it) and SOC in steps of 0.004
GRID = [
    "solver.options.engine_speed_points=12",
    "solver.options.engine_torque_points=8",
    "solver.soc_points=101",
]
HOLD = ["components.engine.min_on_s=5", "components.engine.min_off_s=3"]
#: UDDS's first 400 s (1 s steps): its first hills, with stops between them
CUT_S = 400


@pytest.fixture(scope="module")
def udds_cut() -> Cycle:
    c = load_cycle("udds")
    n = CUT_S + 1
    return Cycle(
        name="udds_cut",
        time_s=np.asarray(c.time_s[:n], float),
        speed_mps=np.asarray(c.speed_mps[:n], float),
        grade=np.asarray(c.grade[:n], float),
        stop=np.asarray(c.stop[:n], bool),
        charging=np.asarray(c.charging[:n], bool),
    )


@pytest.fixture(scope="module")
def solved(udds_cut):
    free = load_study(PRIUS, GRID)
    held = load_study(PRIUS, GRID + HOLD)
    return (
        free,
        held,
        solve_power_split_study(free, udds_cut),
        solve_power_split_study(held, udds_cut),
    )


def _runs_ok(sol, min_on: float, min_off: float) -> bool:
    """The record's engine state per interval (1 s each) against the least times; the first
    run (continuing the state before the cycle) and the last (ended by the cycle) are exempt,
    as ``runs_respect_min_times`` and tests/test_switching.py define them."""
    on = np.asarray(sol.trajectories["engine_on"], float) > 0.5
    return runs_respect_min_times(on, np.ones(on.size), min_on, min_off)


def test_dp_keeps_the_least_on_and_off_times(solved):
    _free, _held, free, held = solved
    assert free.ok and held.ok
    # the free optimum has runs shorter than 5 s on or 3 s off (else the test shows nothing)
    assert not _runs_ok(free, 5.0, 3.0)
    assert _runs_ok(held, 5.0, 3.0)
    assert (held.extra["min_on_s"], held.extra["min_off_s"]) == (5.0, 3.0)


def test_the_least_times_cost_fuel(solved):
    # a constraint on the schedule: the held optimum cannot be cheaper than the free one; it
    # is dearer here since the free one has shorter runs (test above). Measured at this grid:
    # 2.860 -> 2.867 l/100 km (+0.2 %), 9 -> 8 starts
    _free, _held, free, held = solved
    assert held.costs_eur_per_100km["total"] > free.costs_eur_per_100km["total"]
    assert held.fuel_l_per_100km > free.fuel_l_per_100km


def test_the_mode_count_is_dp_grids(solved, udds_cut):
    fs, hs, free, held = solved
    # 1 s steps: 5 s on -> 5 levels, 3 s off -> 3 levels (hold_stages), 8 modes; 2 without
    assert hold_stages(5.0, np.ones(1)) + hold_stages(3.0, np.ones(1)) == 8
    assert held.extra["dp_grid"]["modes"] == 8 == dp_grid(hs, udds_cut).n_modes
    assert free.extra["dp_grid"]["modes"] == 2 == dp_grid(fs, udds_cut).n_modes


def test_ecms_holds_the_least_on_and_off_times(udds_cut):
    # the causal controller holds the engine state as the series and parallel ones do
    # (``ecms.controller.EngineClock``); a given factor, no DP beside it
    from hevstudy.planner.execute import method_entry

    sols = []
    for extra in ([], HOLD):
        data = load_study(
            PRIUS, GRID + ["solver.ecms.equivalence=2.5", "solver.ecms.compare_dp=false"] + extra
        ).model_dump()
        # one cycle, no sweep: the ECMS job as the planner runs it on the cut of UDDS
        data.update(method="ecms", sweep={}, cycles=None, cycle={"name": "udds"})
        st = Study.model_validate(data)
        sols.append(method_entry("ecms").solve(st, udds_cut, None))
    free, held = sols
    # measured: free 16 starts with runs shorter than the least times, held 14, every run held
    assert free.ok and held.ok
    assert not _runs_ok(free, 5.0, 3.0) and _runs_ok(held, 5.0, 3.0)
    assert held.extra["engine_starts"] < free.extra["engine_starts"]
    assert (held.extra["min_on_s"], held.extra["min_off_s"]) == (5.0, 3.0)
