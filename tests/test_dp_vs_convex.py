"""Cross-check: DP and the convex program on the same series problem, fixed sizes and engine
schedule, agree in cost within 1 %, the DP approaching the convex optimum as its grid is refined.

The problem is the test study ``series_min.yaml`` (a 1500 kg series car, constant-OCV battery,
no charging) on NEDC with the engine on where the baseline wheel power exceeds 10 kW.
The battery window (8.3 kWh usable) is never reached, so the convex relaxation's braking
freedom and the DP's "regenerate up to the motor limit" are the same choice.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.solve import solve_convex
from hevstudy.dp.formulations.series_fixed import solve_series_fixed
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import series_problem
from hevstudy.powertrain.schedule import engine_on_by_threshold
from hevstudy.schemas.load import load_study

DATA = Path(__file__).parent / "data" / "studies"


@pytest.fixture(scope="module")
def fixed_problem():
    study = load_study(DATA / "series_min.yaml")
    cycle = mission_cycle(study, DATA)
    prob, _ = series_problem(study, cycle)
    on = engine_on_by_threshold(prob.demand.baseline_power_w, 10e3)
    return replace(prob, engine=replace(prob.engine, on=on))


def test_dp_converges_to_the_convex_optimum(fixed_problem):
    conv = solve_convex(fixed_problem)
    assert conv.status == "optimal"
    assert conv.max_relative_slack < 1e-6  # the relaxation is tight, so both solve one problem
    c_cvx = conv.costs_eur_per_100km["operational"]
    errors = []
    for n_x, n_u in [(101, 11), (401, 41), (1601, 161)]:
        dp = solve_series_fixed(fixed_problem, n_x=n_x, n_u=n_u)
        errors.append(dp.costs_eur_per_100km["operational"] / c_cvx - 1.0)
    # the DP cannot beat the optimum of the same problem by more than the solver tolerance
    assert min(errors) > -1e-4
    assert abs(errors[-1]) < 0.01
    assert errors[-1] < errors[0]  # refining the grid approaches the convex optimum
    assert np.all(np.diff(errors) <= 1e-4)
