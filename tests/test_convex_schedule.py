"""Engine on/off threshold rule (eq. 47) and the hysteresis gear rule."""

from __future__ import annotations

import numpy as np

from hevstudy.powertrain.schedule import engine_on_by_threshold, hysteresis_gears


def test_threshold_rule_and_overrides():
    p = np.array([0.0, 5e3, 12e3, 40e3, -20e3])
    assert engine_on_by_threshold(p, 10e3).tolist() == [False, False, True, True, False]
    assert not engine_on_by_threshold(p, np.inf).any()
    force = np.array([True, False, False, False, False])
    assert engine_on_by_threshold(p, 10e3, force_on=force)[0]
    off = np.array([False, False, False, True, False])
    assert not engine_on_by_threshold(p, 10e3, force_off=off)[3]


def test_hysteresis_gears_shift_up_later_when_accelerating_hard():
    # Up at 5 and 10 m/s, down at 4 and 8 m/s (hysteresis bands).
    up, down = np.array([5.0, 10.0]), np.array([4.0, 8.0])
    v = np.array([0.0, 3.0, 5.5, 9.0, 11.0, 9.0, 7.5, 4.5, 3.5])
    a = np.zeros_like(v)
    g = hysteresis_gears(v, a, upshift_speed_mps=up, downshift_speed_mps=down)
    # 5.5 > 5 -> 2; 11 > 10 -> 3; 9 stays 3 (above 8); 7.5 < 8 -> 2; 4.5 stays 2; 3.5 < 4 -> 1
    assert g.tolist() == [1, 1, 2, 2, 3, 3, 2, 2, 1]
    hard = np.full_like(v, 2.0)
    g_hard = hysteresis_gears(
        v,
        hard,
        upshift_speed_mps=up,
        downshift_speed_mps=down,
        high_accel_mps2=1.0,
        high_accel_delay_factor=1.3,
    )
    # upshift speeds become 6.5 and 13 m/s: 5.5 stays in 1st, 11 only reaches 2nd
    assert g_hard[2] == 1 and g_hard[4] == 2
