"""Cleaning a measured drive cycle (smoothing, clipping) and telling a plausible cycle from a
noisy or impossible one: pure functions on arrays, used by the CSV reader (docs/cycles.md,
"What is refused" and "Measured traces").
"""

from __future__ import annotations

import numpy as np

#: fastest speed a cycle may hold [km/h]: above the fastest production car's record
#: (490.5 km/h, 2019); a faster sample is a unit or logging error (mph read as km/h, m/s as
#: km/h, a stray spike)
MAX_SPEED_KMH = 500.0
#: steepest acceleration or braking a cycle may hold [m/s^2] (about 1.5 g): a tyre transmits
#: at most mu * g, and mu stays below about 1.5 even for racing slicks on dry asphalt without
#: aerodynamic downforce (the road load has none); the shipped race laps brake at 10.2 and
#: 10.7 m/s^2, so the 1 g of a road tyre (mu about 1) would refuse them
MAX_ACCEL_MPS2 = 15.0
#: an acceleration this large [m/s^2] that reverses into one as large on the next step is a
#: candidate for noise; the shipped cycles reverse by at most 1.81 m/s^2 (the aggressive race
#: lap, 0.5 s steps) and 1.07 m/s^2 (US06, 1 s steps); measured
NOISE_ACCEL_MPS2 = 2.0
#: the change of acceleration per second above which such a reversal is noise [m/s^3]:
#: assumed, because drivability calibrations rate-limit a road vehicle's torque to a jerk of
#: about this order, and a driver needs some 0.2-0.3 s to move the foot from the accelerator
#: to the brake; 10 m/s^3 lets a 1 s step reverse +2 into -2 m/s^2 (4 m/s^3, hard but
#: possible driving) and refuses the same reversal within a 0.1 s step (40 m/s^3)
NOISE_JERK_MPS3 = 10.0


def moving_average(
    x: np.ndarray, coord: np.ndarray, window: float, runs: np.ndarray | None = None
) -> np.ndarray:
    """Centred moving average of ``x`` over a window of ``window`` in ``coord`` (time [s] or
    distance [m]), with the window shrunk symmetrically near the ends.

    Parameters
    ----------
    x : the samples [any unit].
    coord : the coordinate of each sample, non-decreasing (time or distance) [s or m].
    window : full width of the window [same unit as ``coord``], > 0.
    runs : optional run label of each sample, non-decreasing: each run is averaged on its own,
        its ends taken as the ends [-]; None = one run.

    Returns
    -------
    The mean of ``x`` over the samples ``j`` with ``|coord[j] - coord[i]| <= h_i`` for each
    ``i``, where ``h_i = min(window / 2, coord[i] - coord[start], coord[end] - coord[i])`` and
    ``start``, ``end`` are the first and last samples of ``i``'s run.

    Notes
    -----
    The window stays centred so that a ramp stays a ramp (no lag), and shrinks at the ends so
    that the first and last samples keep their values (a cycle that starts and ends at rest
    still does). White noise of standard deviation sigma over ``n`` samples in the window
    drops to sigma / sqrt(n), and its step-to-step difference to about sqrt(2) sigma / n.
    """
    x = np.asarray(x, dtype=float)
    c = np.asarray(coord, dtype=float)
    if x.size < 3:
        return x.copy()
    idx = np.arange(c.size)
    if runs is None:
        start, end = np.zeros(c.size, dtype=int), np.full(c.size, c.size - 1)
    else:
        lab = np.asarray(runs)
        first = np.concatenate(([True], lab[1:] != lab[:-1]))
        start = np.maximum.accumulate(np.where(first, idx, 0))
        last = np.concatenate((lab[1:] != lab[:-1], [True]))
        end = np.minimum.accumulate(np.where(last, idx, c.size - 1)[::-1])[::-1]
    half = np.minimum(0.5 * window, np.minimum(c - c[start], c[end] - c))
    # a sample at the window's edge is in on both sides however c +- half rounds (0.1 s
    # steps are not exact in binary): the window stays symmetric on a uniform grid
    eps = 1e-9 * max(float(window), float(c[-1] - c[0]))
    lo = np.maximum(np.searchsorted(c, c - half - eps, side="left"), start)
    hi = np.minimum(np.searchsorted(c, c + half + eps, side="right"), end + 1)
    csum = np.concatenate(([0.0], np.cumsum(x)))
    return (csum[hi] - csum[lo]) / (hi - lo)


def distance_mean(h: np.ndarray, s: np.ndarray, window_m: float) -> np.ndarray:
    """Mean of ``h`` over a distance window centred on each sample's position (cut at the
    route's ends), with ``h`` linear between positions; samples at one position (a
    standstill) count as one point at their mean.

    Parameters
    ----------
    h : altitude at each sample [m].
    s : distance along the road at each sample, non-decreasing [m].
    window_m : full width of the window [m], > 0.

    Returns
    -------
    ``(H(b) - H(a)) / (b - a)`` at each sample, with ``H(x)`` the integral of ``h`` over
    distance, ``a = max(s - window_m / 2, s[0])`` and ``b = min(s + window_m / 2, s[-1])`` [m].

    Notes
    -----
    A mean over distance, not over samples: its slope is ``(h(b) - h(a)) / (b - a)``, at most
    the altitude's range over the window width however slowly the vehicle creeps, so noise of
    standard deviation sigma gives a grade of about sqrt(2) sigma / window_m. A mean over
    samples or over time divides the same noise by the few centimetres a creeping vehicle
    moves between samples.
    """
    h = np.asarray(h, dtype=float)
    s = np.asarray(s, dtype=float)
    s_u, inverse = np.unique(s, return_inverse=True)
    inverse = inverse.ravel()
    if s_u.size < 2:
        return np.full_like(h, h.mean())
    h_u = np.bincount(inverse, weights=h) / np.bincount(inverse)
    ds = np.diff(s_u)
    H = np.concatenate(([0.0], np.cumsum(0.5 * ds * (h_u[1:] + h_u[:-1]))))
    slope = np.diff(h_u) / ds

    def integral(x: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(s_u, x, side="right") - 1, 0, s_u.size - 2)
        d = x - s_u[j]
        return H[j] + h_u[j] * d + 0.5 * slope[j] * d**2

    a = np.maximum(s_u - 0.5 * window_m, s_u[0])
    b = np.minimum(s_u + 0.5 * window_m, s_u[-1])
    mean_u = (integral(b) - integral(a)) / (b - a)
    return mean_u[inverse]


def smooth_segments(x: np.ndarray, t: np.ndarray, window_s: float, keep: np.ndarray) -> np.ndarray:
    """``moving_average`` over time of each run of samples where ``keep`` is False; samples
    where ``keep`` is True (a charger connected, at standstill) keep their values, and no
    window reaches across them."""
    keep = np.asarray(keep, dtype=bool)
    runs = np.cumsum(np.concatenate(([0], keep[1:] != keep[:-1])))  # a label per run
    out = moving_average(x, t, window_s, runs)
    return np.where(keep, np.asarray(x, dtype=float), out)


def noise_reversals(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Indices ``k`` of the steps whose acceleration reverses on step ``k + 1`` in a way no
    vehicle drives: opposite signs, both above ``NOISE_ACCEL_MPS2`` in magnitude, and a change
    faster than ``NOISE_JERK_MPS3`` over the time between the steps' midpoints.

    Speed measured with noise and differentiated gives exactly this pattern: a sample too high
    makes the step into it accelerate and the step out of it brake.
    """
    dt = np.diff(t)
    a = np.diff(v) / dt
    if a.size < 2:
        return np.zeros(0, dtype=int)
    a0, a1 = a[:-1], a[1:]
    mid_dt = 0.5 * (dt[:-1] + dt[1:])
    bad = (
        (a0 * a1 < 0)
        & (np.minimum(np.abs(a0), np.abs(a1)) > NOISE_ACCEL_MPS2)
        & (np.abs(a1 - a0) > NOISE_JERK_MPS3 * mid_dt)
    )
    return np.flatnonzero(bad)


def step_noise_kmh(v: np.ndarray) -> float:
    """An estimate of the speed's sample-to-sample noise [km/h]: the median absolute second
    difference over 0.6745 * sqrt(6) (the MAD of white noise's second difference) [km/h]."""
    if v.size < 3:
        return 0.0
    d2 = v[2:] - 2.0 * v[1:-1] + v[:-2]
    return float(np.median(np.abs(d2)) / 0.6745 / np.sqrt(6.0) * 3.6)
