"""Merging standstill steps (``cycles.coarsen_standstill``, ``cycle.standstill_max_dt_s``).

The merge keeps every moving sample and cuts each standstill into steps of at most
``max_dt_s``; the convex optimum is unchanged for a constant-OCV battery (a constant power is
optimal over a merged interval, Jensen) and nearly unchanged with an SOC-dependent OCV.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.solve import solve_convex
from hevstudy.cycles import Cycle, coarsen_standstill, mark_charging
from hevstudy.powertrain.build import study_problem
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.schemas.load import load_study

DATA = Path(__file__).parent / "data" / "studies"


def _cycle() -> Cycle:
    # 0-2 s drive, 2-12 s standstill (10 intervals, charging from 4 s), 12-14 s drive
    t = np.arange(15.0)
    v = np.array([0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5, 0], float)
    chg = np.zeros(15, bool)
    chg[4:13] = True
    return Cycle(name="toy", time_s=t, speed_mps=v, grade=np.zeros(15), stop=v == 0,
                 charging=chg, source="hand-made")


def test_merge_keeps_moving_samples_marks_and_distance():
    c = coarsen_standstill(_cycle(), 3.0)
    # kept: 0, 1 (moving), 2 (first standstill sample: its neighbour 1 moves), 3 and 4 (the
    # charging mark changes between them), then inside the charging run 5..11 one sample each
    # 3 s after its start at 4: 7 and 10; 12 (last standstill sample), 13, 14
    assert c.time_s.tolist() == [0, 1, 2, 3, 4, 7, 10, 12, 13, 14]
    assert c.distance_m == pytest.approx(_cycle().distance_m)
    iv, iv0 = c.intervals(), _cycle().intervals()
    # charging time and standstill time are the same as before the merge
    assert float(iv.dt_s[iv.charging].sum()) == float(iv0.dt_s[iv0.charging].sum()) == 8.0
    moving = (iv.v_start_mps > 0) | (iv.v_end_mps > 0)
    assert float(iv.dt_s[moving].sum()) == 4.0
    assert iv.dt_s.max() == 3.0


def test_merge_is_a_no_op_without_long_standstills():
    c = _cycle()
    assert coarsen_standstill(c, 1.0) is c


def test_bad_step_is_a_clear_error():
    from hevstudy.errors import ConfigError

    with pytest.raises(ConfigError, match="standstill_max_dt_s"):
        coarsen_standstill(_cycle(), 0.0)


def _solve(overrides):
    study = load_study(DATA / "series_min.yaml", overrides)
    cycle = mission_cycle(study, DATA)
    problem, _ = study_problem(study, cycle)
    return problem, solve_convex(problem, thresholds_w=[10e3])


# NEDC twice with 2 h of 1 s parking between, charging when parked for 10 min or more, the
# battery size free: the parking is 7,200 steps at full resolution, 120 merged
PARKED = [
    "cycle.name=nedc", "cycle.repeat=2",
    "cycle.parking=[{at_s: 1180, duration_s: 7200, charging: false, dt_s: 1}]",
    "components.battery.scale={min: 0.1, max: 2.0}",
    "components.charger={type: charger, power_kw: 3.7, efficiency: 0.95}",
    "charging={mode: parking, min_parking_s: 600, charger: charger}",
    "components.battery.cost_eur_per_kwh=300",
]


@pytest.fixture(scope="module")
def full_and_merged():
    return _solve(PARKED), _solve(PARKED + ["cycle.standstill_max_dt_s=60"])


def test_merging_leaves_the_constant_ocv_optimum_unchanged(full_and_merged):
    (p_full, full), (p_merged, merged) = full_and_merged
    assert p_full.demand.n == 2 * 1179 + 7200  # NEDC ships 1179 s
    assert p_merged.demand.n < p_full.demand.n - 7000
    assert full.status == merged.status == "optimal"
    # the series_min battery has a constant OCV: the merge is exact, up to the solver tolerance
    assert merged.costs_eur_per_100km["total"] == pytest.approx(
        full.costs_eur_per_100km["total"], rel=1e-6)
    assert merged.sizes["battery"]["scale"] == pytest.approx(full.sizes["battery"]["scale"],
                                                              rel=1e-4)
    assert merged.electricity_kwh_per_100km == pytest.approx(full.electricity_kwh_per_100km,
                                                              rel=1e-5)


def test_merging_with_an_soc_dependent_ocv_is_close():
    # Saft-like cells with an OCV rising 0.6 V over the charge (configs/city_bus_buffers.yaml):
    # the loss of a merged 60 s step uses the energy at its start, so the merge is an
    # approximation; measured 1.4e-6 relative on the total here
    cell = ["components.battery.cell={kind: affine, u0_v: 3.4, capacitance_f: 270000, "
            "capacity_ah: 45, resistance_ohm: 0.0012}"]
    _, full = _solve(PARKED + cell)
    _, merged = _solve(PARKED + cell + ["cycle.standstill_max_dt_s=60"])
    assert full.status == merged.status == "optimal"
    assert merged.costs_eur_per_100km["total"] == pytest.approx(
        full.costs_eur_per_100km["total"], rel=1e-4)
