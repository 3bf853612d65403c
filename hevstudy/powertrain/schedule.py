"""Decisions taken outside the convex problem: engine on/off by a power threshold, gear sequence.

The convex method cannot decide integers, so the engine state (sigma_G, eq. 47) and the gear
sequence are fixed from the cycle and the baseline vehicle before the solve; the convex side
searches the threshold in an outer loop.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hevstudy.powertrain.problem import Problem


def engine_on_by_threshold(
    baseline_power_w: np.ndarray,
    threshold_w: float,
    *,
    force_on: np.ndarray | None = None,
    force_off: np.ndarray | None = None,
) -> np.ndarray:
    """Engine on where the baseline vehicle's power demand exceeds a threshold (eq. 47).

    Parameters
    ----------
    baseline_power_w : wheel power of the unscaled vehicle per interval [W].
    threshold_w : P_on [W]; ``inf`` keeps the engine off everywhere.
    force_on, force_off : optional boolean masks overriding the rule (e.g. a performance part
        that must be driven with the engine on; charging stops with the engine off).

    Returns
    -------
    Boolean array, True = engine on.
    """
    on = np.asarray(baseline_power_w, dtype=float) > threshold_w
    if force_on is not None:
        on = on | np.asarray(force_on, dtype=bool)
    if force_off is not None:
        on = on & ~np.asarray(force_off, dtype=bool)
    return on


def hysteresis_gears(
    speed_mps: np.ndarray,
    accel_mps2: np.ndarray,
    *,
    upshift_speed_mps: np.ndarray,
    downshift_speed_mps: np.ndarray,
    high_accel_mps2: float = 1.0,
    high_accel_delay_factor: float = 1.3,
    initial_gear: int = 1,
) -> np.ndarray:
    """Speed-dependent hysteresis gear rule that shifts up later under high acceleration.

    Parameters
    ----------
    speed_mps : vehicle speed per interval [m/s].
    accel_mps2 : acceleration per interval [m/s^2].
    upshift_speed_mps : speed above which gear g shifts to g + 1, length G - 1 [m/s].
    downshift_speed_mps : speed below which gear g + 1 shifts to g, length G - 1, each below
        the matching upshift speed (the hysteresis band) [m/s].
    high_accel_mps2 : acceleration above which the upshift is delayed [m/s^2].
    high_accel_delay_factor : the upshift speed is multiplied by this factor while accelerating
        harder than ``high_accel_mps2`` (convex paper, case study 2: "for high acceleration
        demands, the gear shifting happens at higher speeds") [-].
    initial_gear : gear on the first interval (1-based).

    Returns
    -------
    Gear index per interval (1-based, int).

    Notes
    -----
    A sequential rule, one shift per interval at most in each direction. The state is a single
    integer, so the loop over intervals is inherent (it runs once per cycle, not in the solver).
    """
    up = np.asarray(upshift_speed_mps, dtype=float)
    down = np.asarray(downshift_speed_mps, dtype=float)
    if up.shape != down.shape or np.any(down >= up):
        raise ValueError("need downshift < upshift speed for every gear pair")
    v = np.asarray(speed_mps, dtype=float)
    a = np.asarray(accel_mps2, dtype=float)
    n_gears = up.size + 1
    gears = np.empty(v.size, dtype=int)
    g = int(np.clip(initial_gear, 1, n_gears))
    for k in range(v.size):
        factor = high_accel_delay_factor if a[k] > high_accel_mps2 else 1.0
        while g < n_gears and v[k] > up[g - 1] * factor:
            g += 1
        while g > 1 and v[k] < down[g - 2]:
            g -= 1
        gears[k] = g
    return gears


def schedule_on_intervals(
    traj: Mapping[str, np.ndarray], interval_start_s: np.ndarray, column: str
) -> np.ndarray:
    """A record's per-interval ``column`` on another interval grid [column's unit].

    ``traj`` is a solution's trajectories (``time_s``: each row's start time [s]), possibly on
    finer steps than ``interval_start_s`` (a record expands merged standstill steps onto the
    cycle's own steps, every row of a merged step holding its value): each interval takes the
    row that starts when it starts (else the last row before it).
    """
    t = np.asarray(traj["time_s"], float)
    col = np.asarray(traj[column], float)
    starts = np.asarray(interval_start_s, float)
    k = np.searchsorted(t, starts + 1e-9 * np.maximum(1.0, np.abs(starts)), side="right") - 1
    return col[np.clip(k, 0, t.size - 1)]


def with_engine_schedule(prob: Problem, engine_on: np.ndarray) -> Problem:
    """``prob`` with its engine (the series EGU or the parallel engine) on exactly where
    ``engine_on`` says, one flag per interval [-]: the convex method then solves that schedule
    instead of searching thresholds (``convex.solve.solve_convex``)."""
    on = np.asarray(engine_on, bool)
    if on.shape != (prob.demand.n,):
        raise ValueError(f"engine schedule of shape {on.shape}, the problem has {prob.demand.n}")
    if prob.engine is not None:
        return replace(prob, engine=replace(prob.engine, on=on))
    if prob.combustion is not None:
        return replace(prob, combustion=replace(prob.combustion, on=on))
    raise ValueError("the problem has no engine to schedule")
