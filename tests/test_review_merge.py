"""Regression tests from a review of the automatic standstill merge.

The merge is exact for constant-OCV convex studies and the trajectories come back on the
cycle's grid; the record's ``engine_on_fraction`` was the mean of the engine state over the
*solved* intervals, so on a merged cycle a 120 s standstill step weighed as much as a 1 s
driving step (series_min.yaml as shipped: 0.200 against 0.155 on the cycle's grid). It is now
the share of the cycle's time (``convex.solve._solution``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.from_study import solve_convex_study
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.schemas.load import load_study

DATA = Path(__file__).parent / "data" / "studies"


def _solve(overrides):
    study = load_study(DATA / "series_min.yaml", overrides)
    return solve_convex_study(study, mission_cycle(study, DATA))


@pytest.fixture(scope="module")
def full_and_auto():
    ov = ["solver.engine_on_thresholds_kw=[10]"]
    return _solve(ov + ["cycle.standstill_max_dt_s=0"]), _solve(ov)


def test_setup_is_merged_and_exact(full_and_auto):
    full, auto = full_and_auto
    assert "standstill_merge" not in full.extra
    assert auto.extra["standstill_merge"]["exact"] is True
    assert auto.costs_eur_per_100km["total"] == pytest.approx(
        full.costs_eur_per_100km["total"], rel=1e-6
    )
    np.testing.assert_array_equal(auto.trajectories["engine_on"], full.trajectories["engine_on"])
    assert auto.extra["engine_starts"] == full.extra["engine_starts"]


def test_engine_on_fraction_is_that_of_the_cycle_grid(full_and_auto):
    """Measured: full 0.1467 (= the time share of the expanded engine_on column), merged 0.1893."""
    full, auto = full_and_auto
    tr = auto.trajectories
    # the time share of the engine-on state on the expanded (1 s) grid
    on_share = float(np.mean(tr["engine_on"]))
    assert on_share == pytest.approx(full.extra["engine_on_fraction"], rel=1e-9)
    # the record's field must not depend on whether standstills were merged
    assert auto.extra["engine_on_fraction"] == pytest.approx(
        full.extra["engine_on_fraction"], rel=1e-6
    )


PARKED = [
    "cycle.name=nedc",
    "cycle.parking=[{at_s: 590, duration_s: 3600, charging: false, dt_s: 1}]",
    "components.battery.scale={min: 0.1, max: 2.0}",
    "components.charger={type: charger, power_kw: 3.7, efficiency: 0.95}",
    "charging={mode: parking, min_parking_s: 600, charger: charger}",
    "components.battery.cost_eur_per_kwh=300",
    "solver.engine_on_thresholds_kw=[10]",
]


def test_engine_on_fraction_with_a_parking_period():
    """With 1 h parked the error is a factor 5: full 0.0362, merged 0.1833."""
    full = _solve(PARKED + ["cycle.standstill_max_dt_s=0"])
    auto = _solve(PARKED)
    assert auto.extra["standstill_merge"]["exact"] is True
    assert auto.costs_eur_per_100km["total"] == pytest.approx(
        full.costs_eur_per_100km["total"], rel=1e-6
    )
    assert auto.extra["engine_on_fraction"] == pytest.approx(
        full.extra["engine_on_fraction"], rel=1e-6
    )
