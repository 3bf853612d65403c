"""Cycle operations and statistics, each on a case small enough to check by hand."""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.cycles import (
    Cycle,
    append_performance_cycle,
    concatenate,
    cycle_stats,
    insert_parking,
    load_cycle,
    mark_charging,
    performance_profile,
    repeat,
    resample,
    standstill_runs,
)
from hevstudy.errors import ConfigError


def make(t, v, grade=None, stop=None, charging=None, gear=None, name="c") -> Cycle:
    t = np.asarray(t, dtype=float)
    n = t.size
    return Cycle(
        name=name,
        time_s=t,
        speed_mps=np.asarray(v, dtype=float),
        grade=np.zeros(n) if grade is None else np.asarray(grade, dtype=float),
        stop=np.zeros(n, bool) if stop is None else np.asarray(stop, bool),
        charging=np.zeros(n, bool) if charging is None else np.asarray(charging, bool),
        gear=None if gear is None else np.asarray(gear, int),
    )


# A hand cycle: stand 10 s, ramp to 10 m/s in 10 s, hold 10 s, brake in 10 s, stand 5 s,
# ramp and brake again (5 s each to 5 m/s), stand 5 s.
T = [0, 10, 20, 30, 40, 45, 50, 55, 60]
V = [0, 0, 10, 10, 0, 0, 5, 0, 0]
# distance: 50 + 100 + 50 + 12.5 + 12.5 = 225 m over 60 s; standstill 10 + 5 + 5 = 20 s
HAND = make(T, V)


# --- stats -------------------------------------------------------------------------------------


def test_stats_by_hand():
    s = cycle_stats(HAND)
    assert s["duration_s"] == 60
    assert s["distance_km"] == pytest.approx(0.225)
    assert s["max_speed_kmh"] == pytest.approx(36)
    assert s["mean_speed_kmh"] == pytest.approx(225 / 60 * 3.6)
    assert s["mean_moving_speed_kmh"] == pytest.approx(225 / 40 * 3.6)
    assert s["stops"] == 1  # the 40-45 s standstill; initial and final do not count
    assert s["idle_fraction"] == pytest.approx(20 / 60)


def test_touching_zero_is_a_stop():
    c = make([0, 1, 2, 3, 4], [0, 5, 0, 5, 0])
    assert cycle_stats(c)["stops"] == 1
    np.testing.assert_array_equal(standstill_runs(c.speed_mps), [[0, 0], [2, 2], [4, 4]])


# --- resample ----------------------------------------------------------------------------------


def test_resample_up_keeps_values_and_distance():
    r = resample(HAND, 2.5)
    assert r.time_s[0] == 0 and r.time_s[-1] == 60
    assert np.all(np.diff(r.time_s) == 2.5)
    # on the ramp 10..20 s: v = t - 10
    np.testing.assert_allclose(r.speed_mps[(r.time_s > 10) & (r.time_s <= 20)], [2.5, 5, 7.5, 10])
    assert r.distance_m == pytest.approx(HAND.distance_m)  # piecewise-linear speed: exact
    assert r.meta["resampled_dt_s"] == 2.5


def test_resample_shorter_last_step():
    r = resample(HAND, 7.0)
    np.testing.assert_array_equal(r.time_s[-2:], [56, 60])


def test_resample_down_udds_changes_distance_a_little():
    u = load_cycle("udds")
    r = resample(u, 2.0)
    assert r.duration_s == u.duration_s
    assert r.time_s.size == 1369 // 2 + 2  # 0, 2, ..., 1368, then 1369
    # cutting corners of the 1 s trace: a fraction of a per mille
    assert abs(r.distance_m / u.distance_m - 1) < 1e-3


def test_resample_marks_hold_the_previous_sample():
    c = make([0, 1, 2], [0, 0, 0], stop=[1, 0, 0], charging=[0, 1, 0], gear=[3, 4, 5])
    r = resample(c, 0.5)
    np.testing.assert_array_equal(r.stop, [1, 1, 0, 0, 0])
    np.testing.assert_array_equal(r.charging, [0, 0, 1, 1, 0])
    np.testing.assert_array_equal(r.gear, [3, 3, 4, 4, 5])


def test_resample_bad_step():
    with pytest.raises(ConfigError, match="> 0"):
        resample(HAND, 0)


# --- repeat / concatenate ----------------------------------------------------------------------


def test_repeat_doubles_distance_and_duration():
    u = load_cycle("udds")
    r = repeat(u, 2)
    # UDDS ends and starts at standstill: the joint sample is shared, 1369 + 1369 s
    assert r.duration_s == 2738
    assert r.n_samples == 2 * u.n_samples - 1
    assert r.distance_m == pytest.approx(2 * u.distance_m)
    assert np.all(np.diff(r.time_s) > 0)
    assert [s["start_s"] for s in r.meta["segments"]] == [0, 1369]
    assert repeat(u, 1) is u
    with pytest.raises(ConfigError):
        repeat(u, 0)


def test_concatenate_with_speed_jump_uses_a_step_gap():
    a = make([0, 1, 2], [0, 2, 4], name="a")
    b = make([5, 6], [0, 0], name="b")
    c = concatenate([a, b])
    np.testing.assert_array_equal(c.time_s, [0, 1, 2, 3, 4])  # gap = a's last step, 1 s
    np.testing.assert_array_equal(c.speed_mps, [0, 2, 4, 0, 0])
    assert c.name == "a + b"
    c = concatenate([a, b], gap_s=3)
    np.testing.assert_array_equal(c.time_s, [0, 1, 2, 5, 6])


def test_concatenate_shared_joint_ors_marks():
    a = make([0, 1], [3, 0], charging=[0, 0])
    b = make([0, 1], [0, 3], charging=[1, 0], stop=[1, 0])
    c = concatenate([a, b])
    np.testing.assert_array_equal(c.time_s, [0, 1, 2])
    np.testing.assert_array_equal(c.charging, [0, 1, 0])
    np.testing.assert_array_equal(c.stop, [0, 1, 0])


def test_concatenate_gear_mismatch():
    a = make([0, 1], [0, 0], gear=[0, 0])
    with pytest.raises(ConfigError, match="gears"):
        concatenate([a, make([0, 1], [0, 0])])
    with pytest.raises(ConfigError):
        concatenate([])


# --- performance segment -----------------------------------------------------------------------


def test_performance_constant_accel_hand_case():
    # a = 2 m/s^2 from 0 to 20 m/s: 10 s and 20^2 / (2 * 2) = 100 m; braking at 1.5 m/s^2:
    # 20 / 1.5 = 13.33 s and 20^2 / (2 * 1.5) = 133.3 m.
    c = append_performance_cycle(HAND, ([0.0, 50.0], [2.0, 2.0]), 1.0, 20.0, 1.0)
    keys = ("performance_start_index", "performance_top_index", "performance_end_index")
    i0, it, i1 = (c.meta[k] for k in keys)
    assert i0 == HAND.n_samples - 1 and i1 == c.n_samples - 1
    assert c.time_s[it] - c.time_s[i0] == pytest.approx(10.0)
    part = slice(i0, it + 1)
    accel = Cycle(
        c.name, c.time_s[part], c.speed_mps[part], c.grade[part], c.stop[part], c.charging[part]
    )
    assert accel.distance_m == pytest.approx(100.0)
    assert c.time_s[-1] - c.time_s[it] == pytest.approx(20 / 1.5)
    assert c.distance_m - HAND.distance_m == pytest.approx(100 + 400 / 3)
    assert c.speed_mps[-1] == 0 and c.speed_mps.max() == 20
    assert c.meta["performance_start_s"] == 60


def test_performance_last_step_clipped_to_top_speed():
    # dt = 0.3 s does not divide 10 s: 33 steps of 0.3 s then one of 0.1 s, still 10 s
    t, v, it = performance_profile(([0.0], [2.0]), 1.0, 20.0, 0.3)
    assert it == 34 and t[it] == pytest.approx(10.0) and v[it] == 20.0
    assert t[it] - t[it - 1] == pytest.approx(0.1)


def test_performance_curve_scaled_and_interpolated():
    # a(v) = 4 - 0.1 v (points (0, 4) and (20, 2)), alpha_p = 0.5: a = 2 at v = 0,
    # v1 = 2, a = 0.5 * (4 - 0.2) = 1.9, v2 = 3.9 (explicit Euler, dt = 1 s)
    _t, v, _ = performance_profile(([0.0, 20.0], [4.0, 2.0]), 0.5, 10.0, 1.0)
    np.testing.assert_allclose(v[:3], [0.0, 2.0, 3.9])


def test_performance_errors():
    with pytest.raises(ConfigError, match="<= 0"):
        performance_profile(([0.0, 10.0], [2.0, -1.0]), 1.0, 20.0, 1.0)
    with pytest.raises(ConfigError, match="standstill"):
        append_performance_cycle(make([0, 1], [0, 5]), ([0.0], [2.0]), 1.0, 20.0, 1.0)
    with pytest.raises(ConfigError, match="increasing"):
        performance_profile(([5.0, 1.0], [2.0, 2.0]), 1.0, 20.0, 1.0)
    with pytest.raises(ConfigError, match="alpha_p"):
        performance_profile(([0.0], [2.0]), 0.0, 20.0, 1.0)


# --- parking and charging ----------------------------------------------------------------------


def test_insert_parking_at_a_sample():
    c = insert_parking(HAND, 45.0, 3600.0)
    np.testing.assert_array_equal(c.time_s, [0, 10, 20, 30, 40, 45, 3645, 3650, 3655, 3660])
    np.testing.assert_array_equal(c.speed_mps, [0, 0, 10, 10, 0, 0, 0, 5, 0, 0])
    np.testing.assert_array_equal(c.stop, [0, 0, 0, 0, 0, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(c.charging, c.stop)
    assert c.distance_m == pytest.approx(HAND.distance_m)
    assert cycle_stats(c)["charging_s"] == 3600
    assert c.meta["parking"] == [{"start_s": 45.0, "duration_s": 3600.0, "charging": True}]


def test_insert_parking_between_samples_sampled_without_charging():
    c = insert_parking(HAND, 42.0, 30.0, charging=False, dt_s=10.0)
    np.testing.assert_array_equal(c.time_s[4:10], [40, 42, 52, 62, 72, 75])
    assert not c.charging.any()
    np.testing.assert_array_equal(c.stop[4:10], [0, 1, 1, 1, 1, 0])


def test_insert_parking_when_moving_is_an_error():
    with pytest.raises(ConfigError, match="moving") as exc:
        insert_parking(HAND, 25.0, 60.0)
    assert exc.value.path == "at_time_s"
    with pytest.raises(ConfigError, match="moving"):
        insert_parking(HAND, 39.0, 60.0)  # braking towards the 40 s standstill
    with pytest.raises(ConfigError, match="outside"):
        insert_parking(HAND, 61.0, 60.0)


def test_mark_charging_only_long_stops():
    # standstills: 0-10 s (10 s), 40-45 s (5 s), 55-60 s (5 s); min 8 s: only the first
    c = mark_charging(HAND, 8.0)
    np.testing.assert_array_equal(c.charging, [1, 1, 0, 0, 0, 0, 0, 0, 0])
    np.testing.assert_array_equal(c.stop, c.charging)
    c = mark_charging(HAND, 5.0)
    np.testing.assert_array_equal(c.charging, [1, 1, 0, 0, 1, 1, 0, 1, 1])
    assert cycle_stats(c)["charging_s"] == 20
    assert not HAND.charging.any()  # the input is untouched


def test_concatenate_two_sample_parts_with_jumps():
    # the previous part's last step is the gap, also after a shared joint
    a = make([0, 2], [0, 0])
    b = make([0, 1], [0, 3])
    c = concatenate([a, b, a])
    np.testing.assert_array_equal(c.time_s, [0, 2, 3, 4, 6])
