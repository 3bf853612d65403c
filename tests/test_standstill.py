"""Merging standstill steps (``cycles.coarsen_standstill``, ``cycle.standstill_max_dt_s``).

The merge keeps every moving sample and cuts each standstill into steps of at most
``max_dt_s``; the convex optimum is unchanged for a constant-OCV battery (a constant power is
optimal over a merged interval, Jensen) and nearly unchanged with an SOC-dependent OCV. Where
it is exact (convex method, constant OCV) it is applied without being asked, and results come
back on the cycle's own grid (``powertrain.mission.expand_trajectories``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.from_study import solve_convex_study
from hevstudy.convex.solve import solve_convex
from hevstudy.cycles import Cycle, coarsen_standstill
from hevstudy.powertrain.mission import (
    AUTO_MERGE_MAX_DT_S,
    expand_trajectories,
    merged_intervals,
    mission_cycle,
    standstill_merge_dt,
)
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study

DATA = Path(__file__).parent / "data" / "studies"


def _cycle() -> Cycle:
    # 0-2 s drive, 2-12 s standstill (10 intervals, charging from 4 s), 12-14 s drive
    t = np.arange(15.0)
    v = np.array([0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5, 0], float)
    chg = np.zeros(15, bool)
    chg[4:13] = True
    return Cycle(
        name="toy",
        time_s=t,
        speed_mps=v,
        grade=np.zeros(15),
        stop=v == 0,
        charging=chg,
        source="hand-made",
    )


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
    "cycle.name=nedc",
    "cycle.repeat=2",
    "cycle.parking=[{at_s: 1180, duration_s: 7200, charging: false, dt_s: 1}]",
    "components.battery.scale={min: 0.1, max: 2.0}",
    "components.charger={type: charger, power_kw: 3.7, efficiency: 0.95}",
    "charging={mode: parking, min_parking_s: 600, charger: charger}",
    "components.battery.cost_eur_per_kwh=300",
]


@pytest.fixture(scope="module")
def full_and_merged():
    return (
        _solve(PARKED + ["cycle.standstill_max_dt_s=0"]),
        _solve(PARKED + ["cycle.standstill_max_dt_s=60"]),
    )


def test_merging_leaves_the_constant_ocv_optimum_unchanged(full_and_merged):
    (p_full, full), (p_merged, merged) = full_and_merged
    assert p_full.demand.n == 2 * 1179 + 7200  # NEDC ships 1179 s
    assert p_merged.demand.n < p_full.demand.n - 7000
    assert full.status == merged.status == "optimal"
    # the series_min battery has a constant OCV: the merge is exact, up to the solver tolerance
    assert merged.costs_eur_per_100km["total"] == pytest.approx(
        full.costs_eur_per_100km["total"], rel=1e-6
    )
    assert merged.sizes["battery"]["scale"] == pytest.approx(
        full.sizes["battery"]["scale"], rel=1e-4
    )
    assert merged.electricity_kwh_per_100km == pytest.approx(
        full.electricity_kwh_per_100km, rel=1e-5
    )


def test_merging_with_an_soc_dependent_ocv_is_close():
    # Saft-like cells with an OCV rising 0.6 V over the charge (configs/city_bus_buffers.yaml):
    # the merge is an approximation there. A merged step's loss is taken at its mid-point
    # energy (build.loss_energy_weight); measured here: 2.7e-8 (60 s steps) and 2.8e-8
    # (600 s) below the unmerged total, against 1.4e-6 and 1.5e-5 above it with the loss at the
    # step's start energy
    p_full, full = _solve(PARKED + SOC_DEPENDENT)  # not merged without being asked: not exact
    assert p_full.demand.n == 2 * 1179 + 7200
    for dt in (60, 600):
        p_merged, merged = _solve(PARKED + SOC_DEPENDENT + [f"cycle.standstill_max_dt_s={dt}"])
        assert p_merged.demand.merged is not None and p_merged.demand.merged.sum() > 0
        assert full.status == merged.status == "optimal"
        assert merged.costs_eur_per_100km["total"] == pytest.approx(
            full.costs_eur_per_100km["total"], rel=2e-7
        )
        # the exact re-evaluation follows the model's mid-point rule (measured 9.5e-10 with
        # 60 s and 5.4e-9 with 600 s steps; 4.5e-9 unmerged)
        assert merged.extra["energy_balance_rel_error"] < 1e-7


SOC_DEPENDENT = [
    "components.battery.cell={kind: affine, u0_v: 3.4, capacitance_f: 270000, "
    "capacity_ah: 45, resistance_ohm: 0.0012}"
]


def test_merge_is_automatic_only_where_exact():
    study = load_study(DATA / "series_min.yaml", PARKED)
    assert standstill_merge_dt(study) == AUTO_MERGE_MAX_DT_S  # convex, constant OCV
    assert standstill_merge_dt(load_study(DATA / "series_min.yaml", PARKED + SOC_DEPENDENT)) is None
    assert (
        standstill_merge_dt(
            load_study(DATA / "series_min.yaml", PARKED + ["cycle.standstill_max_dt_s=0"])
        )
        is None
    )
    assert (
        standstill_merge_dt(
            load_study(
                DATA / "series_min.yaml", PARKED + SOC_DEPENDENT + ["cycle.standstill_max_dt_s=60"]
            )
        )
        == 60.0
    )
    # 2 h of 1 s parking become 60 steps of 120 s (NEDC's own idling is merged too)
    c = mission_cycle(study, DATA)
    assert np.max(np.diff(c.time_s)) == AUTO_MERGE_MAX_DT_S
    park = (c.time_s > 1180) & (c.time_s < 1180 + 7200)
    assert np.count_nonzero(park) <= 7200 / AUTO_MERGE_MAX_DT_S
    assert c.n_samples < 2 * 1179 + 7200 / AUTO_MERGE_MAX_DT_S + 1


def test_automatic_merge_reports_on_the_cycle_grid(full_and_merged):
    """The study path (solve_convex_study) with the automatic merge against the unmerged solve:
    the same optimum and the same trajectories, row for row on the cycle's 1 s grid."""
    (p_full, full), _ = full_and_merged
    study = load_study(DATA / "series_min.yaml", PARKED + ["solver.engine_on_thresholds_kw=[10]"])
    auto = solve_convex_study(study, mission_cycle(study, DATA))
    assert auto.status == "optimal"
    merge = auto.extra["standstill_merge"]
    assert merge == {
        "max_dt_s": AUTO_MERGE_MAX_DT_S,
        "steps_solved": mission_cycle(study, DATA).n_samples - 1,
        "steps": p_full.demand.n,
        "exact": True,
    }
    assert auto.costs_eur_per_100km["total"] == pytest.approx(
        full.costs_eur_per_100km["total"], rel=1e-6
    )
    tr, ref = auto.trajectories, full.trajectories
    assert set(tr) == set(ref)
    np.testing.assert_array_equal(tr["time_s"], ref["time_s"])
    # energies and powers on every 1 s step: the merged solution spread at constant power
    # matches the full-resolution one to the solver's tolerance (window 0.3 x 8.6 kWh)
    np.testing.assert_allclose(tr["E_battery_kwh"], ref["E_battery_kwh"], atol=1e-3)
    np.testing.assert_allclose(tr["soc_battery"], ref["soc_battery"], atol=1e-3)
    np.testing.assert_allclose(tr["P_battery_grid_kw"], ref["P_battery_grid_kw"], atol=0.05)
    np.testing.assert_allclose(tr["P_motor_elec_kw"], ref["P_motor_elec_kw"], atol=1e-4)


def test_expand_trajectories_by_hand():
    """A 10 s standstill merged into two 5 s steps, charging at 2 kW then 1 kW (hand values)."""
    t = np.arange(15.0)
    v = np.array([0, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 5, 0], float)
    full = Cycle(
        name="toy",
        time_s=t,
        speed_mps=v,
        grade=np.zeros(15),
        stop=v == 0,
        charging=np.zeros(15, bool),
        source="hand-made",
    )
    merged = coarsen_standstill(full, 5.0)
    np.testing.assert_array_equal(merged.time_s, [0, 1, 2, 7, 12, 13, 14])
    np.testing.assert_array_equal(merged_intervals(merged), [0, 0, 1, 1, 0, 0])
    n = merged.n_samples - 1
    P_s = np.array([0.0, 0.0, -2.0, -1.0, 0.0, 0.0])  # charging: internal power < 0 [kW]
    E0 = 1.0
    E = E0 - np.concatenate([[0.0], np.cumsum(P_s * np.diff(merged.time_s))]) / 3600.0
    soc = E / 10.0  # constant OCV: SOC affine in energy (a 10 kWh buffer)
    traj = {
        "time_s": merged.time_s[:-1],
        "P_b_internal_kw": P_s,
        "E_b_kwh": E[:-1],
        "soc_b": soc[:-1],
        "engine_on": np.zeros(n),
    }
    out = expand_trajectories(traj, merged, {"b": float(soc[-1])})
    np.testing.assert_array_equal(out["time_s"], t[:-1])
    np.testing.assert_array_equal(out["P_b_internal_kw"][2:12], [-2.0] * 5 + [-1.0] * 5)
    # 1 s at 2 kW is 2/3600 kWh
    E_ref = E0 + np.concatenate([[0, 0], 2 * np.arange(6), 10 + np.arange(1, 5), [15, 15]]) / 3600
    np.testing.assert_allclose(out["E_b_kwh"], E_ref, rtol=1e-15)
    np.testing.assert_allclose(out["soc_b"], E_ref / 10.0, rtol=1e-14)


def test_validate_says_what_is_merged(cli):
    import json

    code, out, _ = cli("validate", DATA / "series_min.yaml", "--json")
    assert code == 0
    summary = json.loads(out)
    # NEDC's own idling (constant OCV, convex): 1179 steps, fewer solved
    assert summary["steps"] == 1179
    assert summary["standstill_merge"]["max_dt_s"] == AUTO_MERGE_MAX_DT_S
    assert summary["standstill_merge"]["steps_solved"] < 1179
    code, out, _ = cli(
        "validate", DATA / "series_min.yaml", "--json", "--set", "cycle.standstill_max_dt_s=0"
    )
    assert json.loads(out)["standstill_merge"] is None
    # a method sweep whose first job is DP: validate builds every job's solver input, as run
    # does; the series DP takes this fixed design, and refuses a free size (bad input)
    code, out, err = cli(
        "validate", DATA / "series_min.yaml", "--json", "--set", "sweep.methods=[dp, convex]"
    )
    assert code == 0, err
    code, out, err = cli(
        "validate",
        DATA / "series_min.yaml",
        "--json",
        "--set",
        "sweep.methods=[dp, convex]",
        "--set",
        "components.battery.scale={min: 0.5, max: 2}",
    )
    assert code == 2 and "components.battery.scale" in err and "[job dp, method dp]" in err
