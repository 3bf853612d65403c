"""A racing lap built, not measured: a quasi-steady lap-time simulation over a circuit of
straights and constant-radius corners (docs/references/series_racing.md section 3c; the laps of
cycles/magny_cours_lap.csv and magny_cours_lap_aggressive.csv).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hevstudy.cycles.core import Cycle

# Magny-Cours Grand Prix circuit, 4.411 km, as straights (radius None) and constant-radius
# corners, in driving order from the start/finish line. Lengths and radii are assumed (read off
# the public circuit map at the scale of its 4.411 km length, not surveyed): Grande Courbe,
# Estoril, the Golf straight, Adelaide hairpin, Nurburgring, 180, Imola, Chateau d'Eau, Lycee.
MAGNY_COURS_SEGMENTS: tuple[tuple[str, float, float | None], ...] = (
    ("start/finish straight", 330.0, None),
    ("Grande Courbe", 260.0, 160.0),
    ("run to Estoril", 120.0, None),
    ("Estoril", 300.0, 80.0),
    ("Golf straight", 1000.0, None),
    ("Adelaide hairpin", 70.0, 17.0),
    ("run to Nurburgring", 420.0, None),
    ("Nurburgring", 130.0, 45.0),
    ("run to 180", 300.0, None),
    ("180", 75.0, 20.0),
    ("run to Imola", 340.0, None),
    ("Imola", 160.0, 50.0),
    ("run to Chateau d'Eau", 230.0, None),
    ("Chateau d'Eau", 110.0, 35.0),
    ("run to Lycee", 330.0, None),
    ("Lycee", 110.0, 22.0),
    ("to the line", 126.0, None),
)


@dataclass(frozen=True)
class LapSpec:
    """Vehicle and driving limits of the lap-time simulation (SI units)."""

    mass_eq_kg: float = 1385.0
    mass_kg: float = 1200.0
    cda_m2: float = 0.70
    rolling: float = 0.012
    air_density: float = 1.2
    wheel_power_W: float = 90e3
    a_lat_mps2: float = 10.8
    a_brake_mps2: float = 10.8
    a_traction_mps2: float = 9.0
    ds_m: float = 1.0
    g: float = 9.81


def lap_speed_profile(
    spec: LapSpec, segments=MAGNY_COURS_SEGMENTS
) -> tuple[np.ndarray, np.ndarray]:
    """(distance [m], speed [m/s]) of a flying lap: corner limit sqrt(a_lat R), forward pass
    with the wheel-power and traction limits, backward pass with the braking limit, repeated
    until the lap closes on its own end speed."""
    lengths = np.array([s[1] for s in segments])
    total = float(lengths.sum())
    n = int(round(total / spec.ds_m))
    s = np.linspace(0.0, total, n + 1)
    ends = np.cumsum(lengths)
    seg = np.minimum(np.searchsorted(ends, s, side="right"), len(segments) - 1)
    radius = np.array([np.inf if r is None else r for _, _, r in segments])[seg]
    vmax = np.sqrt(spec.a_lat_mps2 * radius)
    vmax = np.where(np.isfinite(vmax), vmax, 200.0)
    ds = total / n

    def resist(v):
        return 0.5 * spec.air_density * spec.cda_m2 * v * v + spec.rolling * spec.mass_kg * spec.g

    v_start = float(vmax.min())
    for _ in range(6):
        v = np.empty(n + 1)
        v[0] = min(v_start, vmax[0])
        for i in range(n):  # forward pass (a per-point recursion)
            vi = max(v[i], 1.0)
            a = min(spec.wheel_power_W / vi - resist(vi), spec.a_traction_mps2 * spec.mass_eq_kg)
            a /= spec.mass_eq_kg
            v[i + 1] = min(np.sqrt(max(v[i] ** 2 + 2 * a * ds, 0.0)), vmax[i + 1])
        v[-1] = min(v[-1], v[0]) if _ > 0 else v[-1]
        for i in range(n - 1, -1, -1):  # backward pass: braking
            v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * spec.a_brake_mps2 * ds))
        if abs(v[-1] - v_start) < 1e-9:
            break
        v_start = float(v[-1])
    return s, v


def lap_cycle(
    spec: LapSpec, dt_s: float = 0.5, segments=MAGNY_COURS_SEGMENTS, name: str = "Magny-Cours lap"
) -> Cycle:
    """The flying lap as a cycle sampled every ``dt_s`` (last sample at the lap time, rounded
    to dt_s: the speed profile is stretched by less than dt_s / 2 to fit)."""
    s, v = lap_speed_profile(spec, segments)
    dts = 2.0 * np.diff(s) / (v[1:] + v[:-1])
    t = np.concatenate([[0.0], np.cumsum(dts)])
    t_lap = max(round(t[-1] / dt_s) * dt_s, dt_s)
    t = t * (t_lap / t[-1])
    grid = np.arange(0.0, t_lap + dt_s / 2, dt_s)
    vg = np.interp(grid, t, v)
    vg[-1] = vg[0]  # closed lap: repeat() joins laps at the shared sample
    z = np.zeros(grid.size)
    return Cycle(
        name=name,
        time_s=grid,
        speed_mps=vg,
        grade=z,
        stop=z.astype(bool),
        charging=z.astype(bool),
        source="quasi-steady lap-time simulation",
    )


__all__ = ["LapSpec", "MAGNY_COURS_SEGMENTS", "lap_cycle", "lap_speed_profile"]
