"""Operations on drive cycles: resample, repeat, concatenate, append a performance segment,
insert parking, mark charging. Each returns a new Cycle and leaves its inputs alone.

``meta`` is carried over from the (first) input, except keys ending in ``_index``/``_indices``
and per-sample arrays, which would no longer match the new samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt

from hevstudy.cycles.core import Cycle
from hevstudy.cycles.io import STANDSTILL_MPS
from hevstudy.cycles.stats import standstill_runs
from hevstudy.errors import ConfigError

#: Default deceleration after the performance segment [m/s^2]; a firm but comfortable stop
#: for passengers (passenger-comfort limits are usually put around 1.5-2 m/s^2).
COMFORT_DECEL_MPS2 = 1.5

_MAX_STEPS = 1_000_000


def _carry_meta(meta: dict, n_old: int) -> dict:
    out = {}
    for k, v in meta.items():
        if k.endswith(("_index", "_indices")):
            continue
        if isinstance(v, np.ndarray) and v.shape[:1] == (n_old,):
            continue
        out[k] = v
    return out


def _positive(value: float, name: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a number, got {value!r}", path=name) from None
    if not (math.isfinite(x) and x > 0):
        raise ConfigError(f"must be a finite number > 0, got {value!r}", path=name)
    return x


def _time_grid(t0: float, t1: float, dt: float) -> np.ndarray:
    """t0, t0+dt, ... up to t1, with t1 itself as the last sample (a shorter last step)."""
    n = int(math.floor((t1 - t0) / dt + 1e-9))
    grid = t0 + dt * np.arange(n + 1)
    if t1 - grid[-1] > 1e-9 * max(1.0, dt):
        grid = np.append(grid, t1)
    else:
        grid[-1] = t1
    return grid


def resample(cycle: Cycle, dt_s: float) -> Cycle:
    """The cycle on a uniform time grid of step ``dt_s`` [s].

    Speed, grade (and ``meta["altitude_m"]`` if present) are interpolated linearly; the marks
    ``stop``, ``charging`` and ``gear`` take the value of the previous original sample (zero-order
    hold). When the duration is not a multiple of ``dt_s`` the last step is shorter, so the
    cycle still ends at the original end time. Upsampling keeps the distance exactly (the speed is
    piecewise linear); downsampling changes it by cutting corners of the speed trace.
    """
    dt = _positive(dt_s, "dt_s")
    t = cycle.time_s
    grid = _time_grid(float(t[0]), float(t[-1]), dt)
    prev = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, t.size - 1)
    meta = _carry_meta(cycle.meta, t.size)
    if isinstance(cycle.meta.get("altitude_m"), np.ndarray):
        meta["altitude_m"] = np.interp(grid, t, cycle.meta["altitude_m"])
    meta["resampled_dt_s"] = dt
    return replace(
        cycle,
        time_s=grid,
        speed_mps=np.maximum(np.interp(grid, t, cycle.speed_mps), 0.0),
        grade=np.interp(grid, t, cycle.grade),
        stop=cycle.stop[prev].copy(),
        charging=cycle.charging[prev].copy(),
        gear=None if cycle.gear is None else cycle.gear[prev].copy(),
        meta=meta,
    )


def concatenate(
    cycles: Sequence[Cycle], *, name: str | None = None, gap_s: float | None = None
) -> Cycle:
    """The cycles one after the other, time shifted so that it keeps increasing.

    When a cycle ends at the speed the next one starts with (within 1e-6 m/s), the two share the
    joint sample: it keeps the first cycle's grade and the union (or) of both cycles' marks.
    Otherwise the next cycle starts ``gap_s`` [s] after the end (default: the last step of the
    cycle before), and the speed jumps over that step.

    ``meta["segments"]`` lists each part's ``name``, ``start_s`` and ``end_s`` [s].
    """
    cycles = list(cycles)
    if not cycles:
        raise ConfigError("nothing to concatenate", path="cycles", hint="give at least one cycle")
    has_gear = [c.gear is not None for c in cycles]
    if any(has_gear) and not all(has_gear):
        raise ConfigError(
            "some cycles prescribe gears and some do not",
            path="cycles",
            hint="drop the gears (dataclasses.replace(cycle, gear=None)) or give all of them",
        )
    for i, c in enumerate(cycles):
        if c.n_samples < 2:
            raise ConfigError("a cycle needs at least 2 samples", path=f"cycles[{i}]")
    first = cycles[0]
    last_dt = float(first.time_s[-1] - first.time_s[-2])
    ts, vs, gs, ss, cs = (
        [first.time_s - first.time_s[0]],
        [first.speed_mps],
        [first.grade],
        [first.stop.copy()],
        [first.charging.copy()],
    )
    gears = None if first.gear is None else [first.gear]  # all cycles have gears, or none
    segments = [{"name": first.name, "start_s": 0.0, "end_s": float(first.duration_s)}]
    t_end = float(ts[0][-1])
    for c in cycles[1:]:
        v_last = vs[-1][-1]
        if abs(c.speed_mps[0] - v_last) <= 1e-6:
            start = t_end
            ss[-1][-1] |= c.stop[0]
            cs[-1][-1] |= c.charging[0]
            sl = slice(1, None)
        else:
            gap = last_dt if gap_s is None else _positive(gap_s, "gap_s")
            start = t_end + gap
            sl = slice(0, None)
        ts.append((c.time_s - c.time_s[0] + start)[sl])
        vs.append(c.speed_mps[sl])
        gs.append(c.grade[sl])
        ss.append(c.stop[sl].copy())
        cs.append(c.charging[sl].copy())
        if gears is not None and c.gear is not None:
            gears.append(c.gear[sl])
        t_end = start + float(c.duration_s)
        last_dt = float(c.time_s[-1] - c.time_s[-2])
        segments.append({"name": c.name, "start_s": start, "end_s": t_end})
    meta = _carry_meta(first.meta, first.n_samples)
    meta["segments"] = segments
    return Cycle(
        name=name or " + ".join(c.name for c in cycles),
        time_s=np.concatenate(ts),
        speed_mps=np.concatenate(vs),
        grade=np.concatenate(gs),
        stop=np.concatenate(ss),
        charging=np.concatenate(cs),
        gear=None if gears is None else np.concatenate(gears),
        source="; ".join(dict.fromkeys(c.source for c in cycles if c.source)),
        meta=meta,
    )


def repeat(cycle: Cycle, n: int) -> Cycle:
    """``n`` copies of ``cycle`` one after the other (see :func:`concatenate` for the joints)."""
    count = _whole_count(n, "n")
    if count == 1:
        return cycle
    return concatenate([cycle] * count, name=f"{cycle.name} x{count}")


def _whole_count(value: object, name: str) -> int:
    """``value`` as an int, or ConfigError unless it is a whole number >= 1 (not a bool)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"must be a whole number >= 1, got {value!r}", path=name)
    return int(value)


def performance_profile(
    accel_curve: tuple[npt.ArrayLike, npt.ArrayLike],
    alpha_p: float,
    top_speed_mps: float,
    dt_s: float,
    decel_mps2: float = COMFORT_DECEL_MPS2,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Full-acceleration run from standstill to top speed, then a stop at ``decel_mps2``.

    Parameters
    ----------
    accel_curve : (speeds [m/s], accelerations [m/s^2]) of the required acceleration a(v);
        linear interpolation between the points, end values held outside them.
    alpha_p : scale of the curve [-].
    top_speed_mps : speed to reach [m/s].
    dt_s : time step [s].
    decel_mps2 : deceleration back to standstill [m/s^2].

    Returns
    -------
    time_s [s], speed_mps [m/s] from t = 0, v = 0, and the index of the sample at top speed.

    Notes
    -----
    Each step holds the acceleration ``alpha_p * a(v_k)`` of its start speed (explicit Euler in
    speed, so the speed is piecewise linear and the trapezoidal distance is exact). The step that
    would pass top speed is shortened to end exactly on it; the stop likewise ends with a
    shorter step. Constant a = 2 m/s^2 from 0 to 20 m/s: 10 s and 100 m.
    """
    try:
        v_pts = np.asarray(accel_curve[0], dtype=float).ravel()
        a_pts = np.asarray(accel_curve[1], dtype=float).ravel()
    except (TypeError, ValueError, IndexError):
        raise ConfigError(
            "must be (speeds, accelerations)", path="accel_curve", hint="e.g. ([0, 30], [3.0, 1.0])"
        ) from None
    if v_pts.size == 0 or v_pts.size != a_pts.size or len(accel_curve) != 2:
        raise ConfigError(
            "needs as many speeds as accelerations (at least one)", path="accel_curve"
        )
    if not (np.all(np.isfinite(v_pts)) and np.all(np.isfinite(a_pts))):
        raise ConfigError("has non-finite values", path="accel_curve")
    if np.any(np.diff(v_pts) <= 0):
        raise ConfigError("speeds must be strictly increasing", path="accel_curve")
    alpha = _positive(alpha_p, "alpha_p")
    top = _positive(top_speed_mps, "top_speed_mps")
    dt = _positive(dt_s, "dt_s")
    dec = _positive(decel_mps2, "decel_mps2")

    # a(v) is piecewise linear: its minimum on [0, top] is at a breakpoint or an end.
    v_chk = np.concatenate(([0.0, top], v_pts[(v_pts > 0) & (v_pts < top)]))
    a_chk = np.interp(v_chk, v_pts, a_pts)
    if np.any(a_chk <= 0):
        v_bad = float(v_chk[np.argmin(a_chk)])
        raise ConfigError(
            f"the acceleration curve is <= 0 at {v_bad:.3g} m/s, below top speed {top:.3g} m/s",
            path="accel_curve",
            hint="the curve must stay positive up to the top speed",
        )
    if top / (alpha * float(a_chk.min()) * dt) > _MAX_STEPS:
        raise ConfigError(
            "reaching top speed takes more than 1e6 steps", path="dt_s", hint="use a larger dt_s"
        )
    # a(v) feeds back on v: a recursion in time, so a loop (bounded by the check above).
    ts, vs = [0.0], [0.0]
    t = v = 0.0
    while v < top:
        a = alpha * float(np.interp(v, v_pts, a_pts))
        if v + a * dt >= top * (1 - 1e-12):
            t += (top - v) / a
            v = top
        else:
            t += dt
            v += a * dt
        ts.append(t)
        vs.append(v)
    i_top = len(ts) - 1
    t_stop = top / dec
    tt = _time_grid(0.0, t_stop, dt)[1:]
    ts.extend(t + tt)
    vs.extend(np.maximum(top - dec * tt, 0.0))
    vs[-1] = 0.0
    return np.asarray(ts), np.asarray(vs), i_top


def append_performance_cycle(
    cycle: Cycle,
    accel_curve: tuple[npt.ArrayLike, npt.ArrayLike],
    alpha_p: float,
    top_speed_mps: float,
    dt_s: float,
    *,
    decel_mps2: float = COMFORT_DECEL_MPS2,
) -> Cycle:
    """``cycle`` followed by a performance segment (see :func:`performance_profile`).

    The cycle must end at standstill; the segment shares that last sample. The segment is flat
    (grade 0) with no marks. ``meta`` gains ``performance_start_index`` (the shared sample),
    ``performance_top_index``, ``performance_end_index``, their times ``performance_start_s``,
    ``performance_top_s``, and the parameters ``performance_alpha_p``,
    ``performance_top_speed_mps``, ``performance_decel_mps2``.
    """
    if cycle.speed_mps[-1] > STANDSTILL_MPS:
        raise ConfigError(
            f"the cycle ends at {cycle.speed_mps[-1]:.3g} m/s; "
            "the performance segment starts from standstill",
            path="cycle",
            hint="end the cycle at standstill first",
        )
    if cycle.gear is not None:
        raise ConfigError(
            "the cycle prescribes gears; the performance segment has none",
            path="cycle",
            hint="drop the gears first: dataclasses.replace(cycle, gear=None)",
        )
    tp, vp, i_top = performance_profile(accel_curve, alpha_p, top_speed_mps, dt_s, decel_mps2)
    n0 = cycle.n_samples
    t_end = float(cycle.time_s[-1])
    k = tp.size - 1
    meta = _carry_meta(cycle.meta, n0)
    meta.update(
        performance_start_index=n0 - 1,
        performance_top_index=n0 - 1 + i_top,
        performance_end_index=n0 - 1 + k,
        performance_start_s=t_end,
        performance_top_s=t_end + float(tp[i_top]),
        performance_alpha_p=float(alpha_p),
        performance_top_speed_mps=float(top_speed_mps),
        performance_decel_mps2=float(decel_mps2),
    )
    return replace(
        cycle,
        name=f"{cycle.name} + performance",
        time_s=np.concatenate((cycle.time_s, t_end + tp[1:])),
        speed_mps=np.concatenate((cycle.speed_mps, vp[1:])),
        grade=np.concatenate((cycle.grade, np.zeros(k))),
        stop=np.concatenate((cycle.stop, np.zeros(k, dtype=bool))),
        charging=np.concatenate((cycle.charging, np.zeros(k, dtype=bool))),
        meta=meta,
    )


def insert_parking(
    cycle: Cycle,
    at_time_s: float,
    duration_s: float,
    charging: bool = True,
    *,
    dt_s: float | None = None,
) -> Cycle:
    """Insert a standstill of ``duration_s`` [s] at ``at_time_s`` [s], shifting the rest later.

    The vehicle must stand still at ``at_time_s`` (at that sample, or at both ends of the
    interval holding it). The parking is one interval (``dt_s=None``) or sampled every ``dt_s``
    [s]; its samples are marked ``stop`` and, if ``charging``, ``charging``; grade is held; a
    prescribed gear is 0 (neutral). ``meta["parking"]`` lists the inserted periods.
    """
    dur = _positive(duration_s, "duration_s")
    try:
        at = float(at_time_s)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a number, got {at_time_s!r}", path="at_time_s") from None
    t = cycle.time_s
    v = cycle.speed_mps
    tol = 1e-9 * max(1.0, abs(float(t[-1])))
    if not (math.isfinite(at) and t[0] - tol <= at <= t[-1] + tol):
        raise ConfigError(
            f"{at:g} s is outside the cycle ({t[0]:g} to {t[-1]:g} s)", path="at_time_s"
        )
    k = int(np.argmin(np.abs(t - at)))
    on_sample = abs(t[k] - at) <= tol
    if on_sample:
        moving = v[k] > STANDSTILL_MPS
    else:
        k = int(np.searchsorted(t, at)) - 1  # t[k] < at < t[k+1]
        moving = max(v[k], v[k + 1]) > STANDSTILL_MPS
    if moving:
        raise ConfigError(
            f"the vehicle is moving at {at:g} s ({float(np.interp(at, t, v)):.3g} m/s)",
            path="at_time_s",
            hint="park at a moment of standstill (speed 0)",
        )
    grade_at = float(np.interp(at, t, cycle.grade))
    head = slice(0, k + 1)
    tail = slice(k + 1, None)
    step = dur if dt_s is None else _positive(dt_s, "dt_s")
    park_t = _time_grid(at, at + dur, step)
    if on_sample:
        park_t = park_t[1:]  # sample k itself starts the parking
        start_t = np.array([], dtype=float)
    else:
        start_t = park_t[:1]  # a new sample at ``at`` starts the parking
        park_t = park_t[1:]
    m = start_t.size + park_t.size

    def marks(arr: np.ndarray, value: bool) -> np.ndarray:
        h = arr[head].copy()
        if on_sample:
            h[-1] = h[-1] or value
        return np.concatenate((h, np.full(m, value), arr[tail]))

    gear = None
    if cycle.gear is not None:
        parked = np.zeros(m, dtype=cycle.gear.dtype)
        gear = np.concatenate((cycle.gear[head], parked, cycle.gear[tail]))
        if on_sample:
            gear[k] = 0
    meta = _carry_meta(cycle.meta, cycle.n_samples)
    # a parking recorded earlier that starts at or after this one moves with the rest
    earlier = [
        dict(p, start_s=p["start_s"] + dur) if p["start_s"] >= at - tol else dict(p)
        for p in cycle.meta.get("parking", [])
    ]
    meta["parking"] = earlier + [{"start_s": at, "duration_s": dur, "charging": bool(charging)}]
    stop = marks(cycle.stop, True)
    chg = marks(cycle.charging, bool(charging))
    return replace(
        cycle,
        time_s=np.concatenate((t[head], start_t, park_t, t[tail] + dur)),
        speed_mps=np.concatenate((v[head], np.zeros(m), v[tail])),
        grade=np.concatenate((cycle.grade[head], np.full(m, grade_at), cycle.grade[tail])),
        stop=stop,
        charging=chg,
        gear=gear,
        meta=meta,
    )


def mark_charging(cycle: Cycle, min_stop_s: float) -> Cycle:
    """Allow charging at every standstill lasting at least ``min_stop_s`` [s].

    A standstill is a maximal run of samples at speed <= ``STANDSTILL_MPS``; its duration is the
    time from its first to its last sample. The initial and final standstill count too (a parked
    vehicle may charge). The samples of each such run are marked ``charging`` and ``stop``; other
    marks are kept as they are.
    """
    try:
        lim = float(min_stop_s)
    except (TypeError, ValueError):
        raise ConfigError(f"must be a number, got {min_stop_s!r}", path="min_stop_s") from None
    if not (math.isfinite(lim) and lim >= 0):
        raise ConfigError(f"must be a finite number >= 0, got {min_stop_s!r}", path="min_stop_s")
    chg = cycle.charging.copy()
    stop = cycle.stop.copy()
    t = cycle.time_s
    for i0, i1 in standstill_runs(cycle.speed_mps):
        if t[i1] - t[i0] >= lim:
            chg[i0 : i1 + 1] = True
            stop[i0 : i1 + 1] = True
    return replace(cycle, charging=chg, stop=stop, meta=dict(cycle.meta))


def coarsen_standstill(cycle: Cycle, max_dt_s: float) -> Cycle:
    """Merge the 1 s (or finer) steps of every standstill into steps of at most ``max_dt_s`` [s].

    A standstill sample has speed exactly 0. Kept: every sample that moves or neighbours one
    that moves, the first and last sample of every standstill run, every sample where a mark
    (``stop``, ``charging``, ``gear``) differs from a neighbour, and inside a run the farthest
    sample at most ``max_dt_s`` after the last kept one. So every merged interval lies in
    one standstill with constant marks: the wheel power is 0 throughout, and the energy
    management can only spread charging over it. For a buffer with constant OCV and losses
    convex in power, a constant power is optimal over such an interval (Jensen), so merging
    leaves the optimum unchanged; with an SOC-dependent OCV it is an approximation (the convex
    model takes a merged step's loss at its mid-point energy; docs/cycles.md).

    Grade and ``meta`` per-sample arrays of dropped samples are dropped with them (grade does
    not act at standstill).
    """
    dt = _positive(max_dt_s, "standstill_max_dt_s")
    t = cycle.time_s
    n = t.size
    still = cycle.speed_mps == 0.0
    interior = np.zeros(n, dtype=bool)
    interior[1:-1] = still[1:-1] & still[:-2] & still[2:]
    marks = [cycle.stop, cycle.charging] + ([] if cycle.gear is None else [cycle.gear])
    for a in marks:
        same = np.zeros(n, dtype=bool)
        same[1:-1] = (a[1:-1] == a[:-2]) & (a[1:-1] == a[2:])
        interior &= same
    keep = ~interior
    # inside each run of interior samples, from the kept sample before it, keep the farthest
    # sample no more than dt later (greedy: every merged step <= dt, or one original step
    # where that alone is longer); one searchsorted per kept sample, not per sample
    edges = np.flatnonzero(np.diff(np.r_[0, interior.astype(np.int8), 0]))
    for i0, i1 in zip(edges[::2], edges[1::2]):  # interior samples i0..i1-1
        last, end = i0 - 1, i1  # both kept (not interior)
        while True:
            j = int(np.searchsorted(t, t[last] + dt * (1 + 1e-12), side="right")) - 1
            if j >= end:
                break
            j = max(j, last + 1)
            keep[j] = True
            last = j
    if keep.all():
        return cycle
    meta = _carry_meta(cycle.meta, n)
    if isinstance(cycle.meta.get("altitude_m"), np.ndarray):
        meta["altitude_m"] = cycle.meta["altitude_m"][keep]
    meta["standstill_max_dt_s"] = dt
    # for putting results back on the original grid (powertrain.mission.expand_trajectories)
    meta["merged_from_time_s"] = t.copy()
    meta["merged_samples"] = int(np.count_nonzero(keep))
    return replace(
        cycle,
        time_s=t[keep].copy(),
        speed_mps=cycle.speed_mps[keep].copy(),
        grade=cycle.grade[keep].copy(),
        stop=cycle.stop[keep].copy(),
        charging=cycle.charging[keep].copy(),
        gear=None if cycle.gear is None else cycle.gear[keep].copy(),
        meta=meta,
    )
