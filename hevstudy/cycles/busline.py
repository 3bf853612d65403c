"""Build a city-bus line cycle from its stops: trapezoidal stop-to-stop runs, dwell times,
opportunity chargers at chosen stops and grade from an altitude profile.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError


def _steps(x: float, dt: float, name: str) -> int:
    """``x`` [s] as a whole number of steps of ``dt`` [s]."""
    n = round(x / dt)
    if abs(n * dt - x) > 1e-9 * max(1.0, x):
        raise ConfigError(
            f"{x:g} s is not a whole number of time steps ({dt:g} s)",
            path=name,
            hint="make dwell and charge times multiples of dt_s",
        )
    return int(n)


def run_profile(
    distance_m: float, cruise_speed_mps: float, accel_mps2: float, decel_mps2: float, dt_s: float
) -> np.ndarray:
    """Speeds [m/s] every ``dt_s`` [s] of a stop-to-stop run covering ``distance_m`` [m] exactly.

    Parameters
    ----------
    distance_m : distance between the stops [m], > 0.
    cruise_speed_mps : highest speed [m/s].
    accel_mps2, decel_mps2 : highest acceleration and deceleration [m/s^2].
    dt_s : time step [s].

    Returns
    -------
    speed_mps : n + 1 samples, 0 at both ends.

    Notes
    -----
    The profile is a trapezoid (accelerate, cruise, decelerate), a triangle when the run is too
    short to reach cruise speed. It is quantised to the time step: the accelerating, cruising and
    decelerating phases last ``n_a``, ``n_c``, ``n_d`` whole steps, so every corner of the trace
    is a sample and the trapezoidal distance ``V dt (n_a/2 + n_c + n_d/2)`` equals ``distance_m``
    to rounding. We take the fewest steps ``n`` for which some ``n_a + n_c + n_d = n`` admits a
    peak speed ``V = distance / (dt (n - (n_a + n_d)/2))`` with ``V <= cruise``,
    ``V / (n_a dt) <= accel`` and ``V / (n_d dt) <= decel``; among those, the one with the
    gentlest acceleration. So the acceleration, deceleration and cruise speed come out at or
    slightly below the stated ones, and the run takes at most a few steps longer than the
    continuous-time trapezoid.
    """
    D, vmax, a, d, dt = distance_m, cruise_speed_mps, accel_mps2, decel_mps2, dt_s
    if vmax**2 / (2 * a) + vmax**2 / (2 * d) <= D:
        T = D / vmax + vmax / (2 * a) + vmax / (2 * d)
    else:
        T = math.sqrt(2 * D * (a + d) / (a * d))
    n = max(2, int(math.floor(T / dt)))
    n_a_max = int(math.ceil(vmax / (a * dt) - 1e-9))
    n_d_max = int(math.ceil(vmax / (d * dt) - 1e-9))
    rtol = 1 + 1e-12
    while True:
        # Accelerating for more than ceil(vmax / (a dt)) steps never helps: that many steps
        # already satisfy the acceleration limit at any V <= vmax, and fewer leave more time
        # to cruise (a lower V). Same for braking. This keeps the search small.
        na = np.arange(1, min(n, n_a_max + 1))[:, None]
        nd = np.arange(1, min(n, n_d_max + 1))[None, :]
        nc = n - na - nd
        with np.errstate(divide="ignore", invalid="ignore"):
            V = D / (dt * (n - 0.5 * (na + nd)))
            ua = V / (na * dt) / a
            ud = V / (nd * dt) / d
        ok = (nc >= 0) & (V <= vmax * rtol) & (ua <= rtol) & (ud <= rtol)
        if ok.any():
            score = np.where(ok, np.maximum(ua, ud), np.inf)
            i, j = np.unravel_index(int(np.argmin(score)), score.shape)
            n_a, n_d = int(na[i, 0]), int(nd[0, j])
            n_c = n - n_a - n_d
            Vp = float(V[i, j])
            up = Vp * np.arange(n_a + 1) / n_a
            down = Vp * np.arange(n_d, -1, -1) / n_d
            return np.concatenate((up, np.full(n_c, Vp), down[1:]))
        n += 1


def _slope_grade(s: np.ndarray, xp: np.ndarray, hp: np.ndarray) -> np.ndarray:
    """Grade [m/m] at route positions ``s`` [m] of the piecewise-linear altitude (xp, hp)."""
    if xp.size < 2:
        return np.zeros_like(s)
    r = np.diff(hp) / np.diff(xp)  # dh/ds along the road: sine of the road angle
    if np.any(np.abs(r) >= 1):
        raise ConfigError("altitude changes faster than the distance", path="altitude_profile")
    g_seg = r / np.sqrt(1 - r**2)
    k = np.searchsorted(xp, s, side="right") - 1
    inside = (s >= xp[0]) & (s <= xp[-1])  # the end point takes the last segment's grade
    return np.where(inside, g_seg[np.clip(k, 0, r.size - 1)], 0.0)


def build_bus_line(
    stops: Sequence[float],
    cruise_speed_mps: float,
    accel_mps2: float,
    decel_mps2: float,
    dwell_s: float | Sequence[float],
    chargers: Sequence[int] = (),
    charge_s: float | Sequence[float] = 0.0,
    altitude_profile: Sequence[tuple[float, float]] | None = None,
    dt_s: float = 1.0,
    name: str = "bus line",
) -> Cycle:
    """A bus-line cycle: dwell at each stop, a trapezoidal run to the next, and so on.

    Parameters
    ----------
    stops : positions of the stops along the route [m]; the first is 0 (departure terminal),
        strictly increasing; the last is the arrival terminal.
    cruise_speed_mps : cruise speed between stops [m/s].
    accel_mps2, decel_mps2 : acceleration and deceleration [m/s^2].
    dwell_s : standstill time at each stop [s], a scalar or one per stop (terminals included:
        the cycle starts with the dwell at stop 0 and ends with the dwell at the last stop).
        Whole multiples of ``dt_s``.
    chargers : indices into ``stops`` of the stops with a charger.
    charge_s : charging time at each charger stop [s], a scalar or one per charger; the first
        ``charge_s`` of the dwell are marked ``charging``. Must not exceed that stop's dwell.
    altitude_profile : (distance [m], altitude [m]) points along the route, linearly interpolated;
        the grade is that of the segment ahead of each sample (the last one at the end
        point; 0 outside the points). None: flat.
        Distance here is along the road, like the stops, so ``dh/ds`` is the sine of the angle.
    dt_s : time step [s].
    name : cycle name.

    Returns
    -------
    Cycle with uniform step ``dt_s``; dwell samples marked ``stop``; ``meta`` with
    ``stop_positions_m``, ``stop_arrival_s``, ``stop_departure_s``, ``stop_arrival_index``,
    ``dwell_s`` (per stop), ``charger_stops``, ``charge_s`` (per charger), ``builder``.

    Notes
    -----
    Each run is :func:`run_profile`; the bus stands exactly at each stop position (to rounding).
    """
    x = _stop_positions(stops)
    cruise = _positive(cruise_speed_mps, "cruise_speed_mps")
    accel = _positive(accel_mps2, "accel_mps2")
    decel = _positive(decel_mps2, "decel_mps2")
    dt = _positive(dt_s, "dt_s")
    m = x.size
    dwell = _per_stop_times(dwell_s, m, "dwell_s")
    n_dwell = [_steps(float(w), dt, f"dwell_s[{i}]") for i, w in enumerate(dwell)]
    ch, charge, n_charge = _charging_stops(chargers, charge_s, dwell, dt)

    v, stop, charging, arrival_idx = _line_samples(x, n_dwell, n_charge, cruise, accel, decel, dt)
    t = dt * np.arange(v.size)
    s = np.concatenate(([0.0], np.cumsum(dt * 0.5 * (v[1:] + v[:-1]))))
    # Rounding in the cumulative sum is far below a millimetre; snap the stops onto their
    # positions so that a grade breakpoint at a stop is not straddled by rounding.
    for i, k in enumerate(arrival_idx):
        s[k : k + n_dwell[i] + 1] = x[i]
    prof = None if altitude_profile is None else _altitude_points(altitude_profile)
    grade = np.zeros_like(t) if prof is None else _slope_grade(s, prof[:, 0], prof[:, 1])
    departure = [float(t[k]) + n_dwell[i] * dt for i, k in enumerate(arrival_idx)]
    meta: dict[str, object] = {
        "builder": "build_bus_line",
        "stop_positions_m": [float(p) for p in x],
        "stop_arrival_s": [float(t[k]) for k in arrival_idx],
        "stop_departure_s": departure,
        "stop_arrival_index": list(arrival_idx),
        "dwell_s": [float(w) for w in dwell],
        "charger_stops": ch,
        "charge_s": [float(c) for c in charge],
        "cruise_speed_mps": float(cruise_speed_mps),
        "accel_mps2": float(accel_mps2),
        "decel_mps2": float(decel_mps2),
    }
    if prof is not None:
        meta["altitude_profile"] = [tuple(map(float, p)) for p in prof]
    return Cycle(
        name=name,
        time_s=t,
        speed_mps=v,
        grade=grade,
        stop=stop,
        charging=charging,
        gear=None,
        source=f"build_bus_line: {m} stops, {x[-1] / 1000:.3g} km",
        meta=meta,
    )


def _stop_positions(stops: Sequence[float]) -> np.ndarray:
    """The stop positions [m] as an array: at least two, finite, from 0, increasing."""
    try:
        x = np.asarray(stops, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ConfigError("stop positions must be numbers", path="stops") from None
    if x.size < 2:
        raise ConfigError("a line needs at least two stops", path="stops")
    if not np.all(np.isfinite(x)):
        raise ConfigError("stop positions must be finite", path="stops")
    if x[0] != 0:
        raise ConfigError(f"the first stop must be at 0 m, got {x[0]:g}", path="stops[0]")
    if np.any(np.diff(x) <= 0):
        k = int(np.argmax(np.diff(x) <= 0)) + 1
        raise ConfigError("stop positions must increase", path=f"stops[{k}]")
    return x


def _positive(val: object, path: str) -> float:
    """``val`` as a float, or ConfigError unless it is a finite number > 0 (a YAML value may
    be anything)."""
    if not (isinstance(val, (int, float, np.number)) and math.isfinite(val) and val > 0):
        raise ConfigError(f"must be a finite number > 0, got {val!r}", path=path)
    return float(val)


def _per_stop_times(value: float | Sequence[float], count: int, path: str) -> np.ndarray:
    """``count`` times [s] from a scalar (repeated) or a list of ``count``; finite, >= 0."""
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError):
        msg = f"must be a number or a list of numbers, got {value!r}"
        raise ConfigError(msg, path=path) from None
    if arr.size == 1:
        arr = np.full(count, float(arr[0]))
    if arr.size != count:
        raise ConfigError(f"needs 1 or {count} values, got {arr.size}", path=path)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError("times must be finite and >= 0", path=path)
    return arr


def _charging_stops(
    chargers: Sequence[int], charge_s: float | Sequence[float], dwell: np.ndarray, dt: float
) -> tuple[list[int], np.ndarray, dict[int, int]]:
    """(charger stop indices, charging time at each [s], charging steps by stop index)."""
    m = dwell.size
    try:
        ch = [int(c) for c in chargers]
    except (TypeError, ValueError):
        msg = f"must be a list of stop indices, got {chargers!r}"
        raise ConfigError(msg, path="chargers") from None
    if len(set(ch)) != len(ch):
        raise ConfigError("a stop is listed twice", path="chargers")
    for c in ch:
        if not 0 <= c < m:
            raise ConfigError(f"stop index {c} out of range 0..{m - 1}", path="chargers")
    charge = _per_stop_times(charge_s, len(ch), "charge_s") if ch else np.zeros(0)
    n_charge: dict[int, int] = {}
    for c, cs in zip(ch, charge):
        if cs > dwell[c] + 1e-9:
            raise ConfigError(
                f"charging {cs:g} s is longer than the dwell {dwell[c]:g} s at stop {c}",
                path="charge_s",
                hint="lengthen the dwell at charger stops or shorten charge_s",
            )
        n_charge[c] = _steps(float(cs), dt, "charge_s")
    return ch, charge, n_charge


def _line_samples(
    x: np.ndarray,
    n_dwell: list[int],
    n_charge: dict[int, int],
    cruise_mps: float,
    accel_mps2: float,
    decel_mps2: float,
    dt: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[int]]:
    """(speed [m/s], stop mark, charging mark, arrival sample of each stop) of the whole line:
    dwell at stop 0, run to stop 1, dwell there, and so on."""
    m = x.size
    v_parts: list[np.ndarray] = []
    stop_mark: list[np.ndarray] = []
    chg_mark: list[np.ndarray] = []
    arrival_idx: list[int] = []
    n_total = 0  # samples so far
    for i in range(m):
        # Dwell at stop i: n_dwell + 1 samples, the first shared with the run that arrives.
        nw = n_dwell[i]
        nc = n_charge.get(i, 0)
        dv = np.zeros(nw + 1)
        ds = np.ones(nw + 1, dtype=bool)
        dc = np.zeros(nw + 1, dtype=bool)
        if i in n_charge and nc > 0:
            dc[: nc + 1] = True
        if i == 0:
            arrival_idx.append(0)
            v_parts.append(dv)
            stop_mark.append(ds)
            chg_mark.append(dc)
            n_total = nw + 1
        else:
            arrival_idx.append(n_total - 1)
            stop_mark[-1][-1] = True
            chg_mark[-1][-1] = bool(dc[0])
            v_parts.append(dv[1:])
            stop_mark.append(ds[1:])
            chg_mark.append(dc[1:])
            n_total += nw
        if i < m - 1:
            run = run_profile(float(x[i + 1] - x[i]), cruise_mps, accel_mps2, decel_mps2, dt)
            # the run's first sample is the last dwell sample at stop i
            v_parts.append(run[1:])
            stop_mark.append(np.zeros(run.size - 1, dtype=bool))
            chg_mark.append(np.zeros(run.size - 1, dtype=bool))
            n_total += run.size - 1
    return (
        np.concatenate(v_parts),
        np.concatenate(stop_mark),
        np.concatenate(chg_mark),
        arrival_idx,
    )


def _altitude_points(altitude_profile: Sequence[tuple[float, float]]) -> np.ndarray:
    """The (distance [m], altitude [m]) points as an (n, 2) array, distances increasing."""
    try:
        prof = np.asarray(altitude_profile, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError("must be (distance, altitude) pairs", path="altitude_profile") from None
    if prof.ndim != 2 or prof.shape[1] != 2 or prof.shape[0] < 1:
        raise ConfigError(
            "must be a list of (distance_m, altitude_m) pairs", path="altitude_profile"
        )
    if not np.all(np.isfinite(prof)) or np.any(np.diff(prof[:, 0]) <= 0):
        raise ConfigError("distances must be finite and increasing", path="altitude_profile")
    return prof
