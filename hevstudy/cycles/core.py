"""The drive-cycle type every other layer consumes: samples in time, and the intervals between them."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Cycle:
    """A drive cycle sampled at times ``time_s[0..N]`` (N + 1 samples, N intervals).

    Attributes
    ----------
    name : label (file stem or builder name).
    time_s : sample times, strictly increasing [s].
    speed_mps : vehicle speed at each sample, >= 0 [m/s].
    grade : road grade at each sample, rise over run [m/m].
    stop : True where the sample belongs to a stop (bus stop, parking) [-].
    charging : True where a charger is connected at that sample [-].
    gear : optional prescribed gear index (1-based) per sample; 0 means neutral [-].
    source : where the numbers come from (regulation, file, builder).

    The solvers work on intervals k = 0..N-1 between samples k and k+1; see ``intervals``.
    """

    name: str
    time_s: np.ndarray
    speed_mps: np.ndarray
    grade: np.ndarray
    stop: np.ndarray
    charging: np.ndarray
    gear: np.ndarray | None = None
    source: str = ""
    meta: dict = field(default_factory=dict)

    @property
    def n_samples(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0])

    def intervals(self) -> Intervals:
        """Per-interval quantities for a quasi-static (backward) model.

        Speed is the mean of the end samples, acceleration is the speed difference over the
        interval (constant acceleration over the interval), grade is the mean of the end samples,
        and the charging mark holds on an interval when it holds at both ends.
        """
        t = self.time_s
        v = self.speed_mps
        dt = np.diff(t)
        v_mean = 0.5 * (v[1:] + v[:-1])
        accel = np.diff(v) / dt
        grade = 0.5 * (self.grade[1:] + self.grade[:-1])
        charging = self.charging[1:] & self.charging[:-1]
        stop = self.stop[1:] & self.stop[:-1]
        gear = None if self.gear is None else self.gear[:-1].copy()
        return Intervals(
            dt_s=dt,
            speed_mps=v_mean,
            accel_mps2=accel,
            grade=grade,
            charging=charging,
            stop=stop,
            gear=gear,
            v_start_mps=v[:-1].copy(),
            v_end_mps=v[1:].copy(),
        )

    @property
    def distance_m(self) -> float:
        """Distance by the trapezoidal rule [m]."""
        return float(
            np.sum(np.diff(self.time_s) * 0.5 * (self.speed_mps[1:] + self.speed_mps[:-1]))
        )


@dataclass(frozen=True)
class Intervals:
    """Quantities per interval between cycle samples (length N). Units in the names."""

    dt_s: np.ndarray
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    grade: np.ndarray
    charging: np.ndarray
    stop: np.ndarray
    gear: np.ndarray | None
    v_start_mps: np.ndarray
    v_end_mps: np.ndarray

    @property
    def n(self) -> int:
        return int(self.dt_s.size)

    @property
    def distance_m(self) -> np.ndarray:
        return self.dt_s * self.speed_mps
