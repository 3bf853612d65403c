"""Machine maps of a convex job whose standstills were merged, and of a machine limited by
power alone (series_min's motor: 80 kW, no torque limit, no top speed)."""

from __future__ import annotations

import json
import math

import pytest

from tests.conftest import copy_results


def test_a_merged_convex_job_gets_its_maps_on_a_bounded_torque_axis(
    cli, series_min_solved, tmp_path
):
    # on 43d8e1a: no maps ("its trajectory's rows are not the model's intervals"), since the
    # map rebuilt the merged cycle while the trajectory is on the cycle's own grid. tests/data/studies/series_min.yaml's
    # run: the session's (tests/conftest.py), copied since plot writes into the folder
    out = copy_results(series_min_solved, tmp_path)
    code, stdout, err = cli("plot", str(out), "--format", "svg", "--json")
    assert code == 0, err
    files = json.loads(stdout)["files"]
    assert any("map_motor" in f for f in files) and any("map_egu" in f for f in files)

    from hevstudy.planner.maps import output_maps
    from hevstudy.report.plots import read_trajectory

    records = json.loads((out / "results.json").read_text())["jobs"]
    by_job, notes = output_maps(out, records, read_trajectory)
    assert notes == []
    (maps,) = by_job.values()
    motor = next(m for m in maps if m.role == "motor")
    # P / w grows without bound towards standstill: the torque grid spans the limits from a
    # tenth of the top speed up, 80 kW / w at the first map speed at or above 10 % of the top
    # speed (hand calculation); the top speed is the highest the motor ran at (no max_speed_rpm)
    assert motor.point_x.max() <= motor.speed_rpm[-1] + 1e-9  # every point inside the map
    first = motor.speed_rpm[motor.speed_rpm >= 0.1 * motor.speed_rpm[-1]][0]
    assert motor.torque_nm.max() == pytest.approx(80e3 / (first * 2 * math.pi / 60), rel=1e-9)
