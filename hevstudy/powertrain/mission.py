"""The study's mission: the drive cycle with its operations, charging marks and performance run."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from hevstudy import cycles as cyc
from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.schemas.limits import check_samples
from hevstudy.schemas.study import CycleSpec, Study


def base_cycle(study: Study, base_dir: Path, *, file: str | None = None) -> Cycle:
    """The cycle named by ``study.cycle`` with repeat, resampling and parking applied (no charging)."""
    spec = study.cycle_spec
    lim = study.limits
    if spec.bus_line is not None:
        b = spec.bus_line
        check_samples(bus_line_samples(b), lim, file=file, path="cycle.bus_line")
        ch = study.charging
        chargers = ch.stops if ch.mode == "stops" else []
        altitude = list(zip(b.altitude_distance_m, b.altitude_m)) if b.altitude_m else None
        try:
            cycle = cyc.build_bus_line(
                stops=b.stop_positions_m,
                cruise_speed_mps=b.cruise_speed_kmh / 3.6,
                accel_mps2=b.accel_mps2,
                decel_mps2=b.decel_mps2,
                dwell_s=b.dwell_s,
                chargers=chargers,
                charge_s=ch.duration_s if chargers else 0.0,
                altitude_profile=altitude,
                dt_s=b.dt_s,
                name=study.name,
            )
        except ConfigError as exc:
            raise ConfigError(exc.detail, file=file, path="cycle.bus_line") from None
    else:
        ref = spec.name if spec.name is not None else str(_resolve(spec.file, base_dir))
        try:
            cycle = cyc.load_cycle(ref, **cleaning_options(spec))
        except ConfigError as exc:
            # a cycle file's error names the study file and cycle.file, then the cycle file
            # and its line (excerpts of its text are short: cycles.io); an unknown name's
            # names no file
            raise ConfigError(
                exc.message if exc.file else exc.detail,
                file=file,
                path="cycle.name" if spec.name is not None else "cycle.file",
                hint=exc.hint,
            ) from None
        check_samples(
            cycle.n_samples, lim, file=file, path="cycle.file" if spec.file else "cycle.name"
        )
        _check_moves(cycle, spec, file, resampled=False)
    duration = float(cycle.time_s[-1] - cycle.time_s[0])
    if spec.repeat > 1:
        check_samples((cycle.n_samples - 1) * spec.repeat + 1, lim, file=file, path="cycle.repeat")
        cycle = cyc.repeat(cycle, spec.repeat)
    if spec.dt_s is not None:
        check_samples(duration * spec.repeat / spec.dt_s + 1, lim, file=file, path="cycle.dt_s")
        cycle = cyc.resample(cycle, spec.dt_s)
        _check_moves(cycle, spec, file, resampled=True)
    for i, park in enumerate(spec.parking):
        check_samples(
            cycle.n_samples + park.duration_s / (park.dt_s or park.duration_s) + 1,
            lim,
            file=file,
            path=f"cycle.parking[{i}]",
        )
        try:
            cycle = cyc.insert_parking(
                cycle, park.at_s, park.duration_s, charging=park.charging, dt_s=park.dt_s
            )
        except ConfigError as exc:
            raise ConfigError(exc.detail, file=file, path=f"cycle.parking[{i}]") from None
    return cycle


def cleaning_options(spec: CycleSpec) -> dict[str, float | None]:
    """``read_cycle_csv``'s cleaning keywords from ``cycle.clip_negative_speed_kmh``,
    ``smooth_speed_s`` and ``smooth_altitude_m`` (SI: the clip in m/s)."""
    return {
        "clip_negative_speed_mps": spec.clip_negative_speed_kmh / 3.6,
        "smooth_speed_s": spec.smooth_speed_s,
        "smooth_altitude_m": spec.smooth_altitude_m,
    }


def _check_moves(cycle: Cycle, spec: CycleSpec, file: str | None, *, resampled: bool) -> None:
    """ConfigError unless the cycle (as read, or ``resampled`` at ``cycle.dt_s``) moves: a cycle
    at standstill has no distance to price per 100 km and nothing for a powertrain to do."""
    if float(np.max(cycle.speed_mps)) > cyc.STANDSTILL_MPS:
        return
    if resampled:
        raise ConfigError(
            f"resampled at {spec.dt_s:g} s the cycle has no motion left (its "
            f"{cycle.n_samples} samples are all at standstill)",
            file=file,
            path="cycle.dt_s",
            hint="use a step shorter than the cycle's runs, e.g. its own (1 s for the "
            "shipped cycles), or leave dt_s out",
        )
    raise ConfigError(
        "the cycle never moves (every speed is 0)",
        file=file,
        path="cycle.file" if spec.file is not None else "cycle.name",
        hint="a drive cycle needs motion: give one that drives (parking is added with "
        "cycle.parking or charging.mode)",
    )


#: the longest merged standstill step where the merge is automatic [s]: exact for any length,
#: but long steps next to 1 s steps cost Clarabel iterations (the constant-OCV long haul:
#: 37-38 iterations with 60-300 s steps, 41 with 600 s, 45 with 1800 s; measured)
AUTO_MERGE_MAX_DT_S = 120.0


def merge_is_exact(study: Study) -> bool:
    """True when merging standstill steps leaves the optimum unchanged: the convex method with
    every buffer at a constant OCV (an affine cell without capacitance).

    At standstill with constant marks, the wheel power is 0 and every loss depends on power
    only and is convex in it, so a constant power over the merged step is optimal (Jensen);
    the energy is monotone within the step, so its window holds inside when it holds at the
    ends (docs/cycles.md).
    """
    if study.method != "convex":
        return False
    return all(
        getattr(b.cell, "kind", None) == "affine"
        and b.cell.capacitance_f is None
        # a thermal limit can bind within a standstill, where a constant power is no longer
        # optimal (the power may follow the limit): not exact (docs/convex.md, "Thermal state")
        and getattr(b, "thermal", None) is None
        for b in study.of_type("battery", "supercapacitor").values()
    )


def standstill_merge_dt(study: Study) -> float | None:
    """Longest merged standstill step for this study [s], or None for no merge.

    ``cycle.standstill_max_dt_s``: a positive value merges (the user's choice, exact or not),
    0 never merges, omitted merges only where it is exact (``merge_is_exact``).
    """
    given = study.cycle_spec.standstill_max_dt_s
    if given is not None:
        return float(given) if given > 0 else None
    return AUTO_MERGE_MAX_DT_S if merge_is_exact(study) else None


def _unmerged_times(cycle: Cycle) -> np.ndarray | None:
    """Every sample time of ``cycle`` before its standstills were merged [s]: the merged part's
    (``meta["merged_from_time_s"]``) and then the samples appended after the merge (a
    performance run); None if nothing was merged."""
    orig = cycle.meta.get("merged_from_time_s")
    if orig is None:
        return None
    return np.concatenate(
        [np.asarray(orig, float), cycle.time_s[int(cycle.meta["merged_samples"]) :]]
    )


def merge_summary(cycle: Cycle) -> dict | None:
    """What a merged cycle solves: ``max_dt_s`` [s], ``steps_solved`` and ``steps`` (the
    intervals before the merge, a performance run included) [-]; None if nothing was merged."""
    times = _unmerged_times(cycle)
    if times is None:
        return None
    return {
        "max_dt_s": float(cycle.meta["standstill_max_dt_s"]),
        "steps_solved": cycle.n_samples - 1,
        "steps": times.size - 1,
    }


def merged_intervals(cycle: Cycle) -> np.ndarray | None:
    """True on the intervals of ``cycle`` that merge several of the original steps."""
    times = _unmerged_times(cycle)
    if times is None:
        return None
    t = cycle.time_s
    return np.diff(np.searchsorted(times, t)) > 1


def expand_trajectories(
    traj: dict[str, np.ndarray], cycle: Cycle, final_soc: dict[str, float]
) -> dict[str, np.ndarray]:
    """Trajectories of a merged cycle back on the cycle's own time grid (one row per step).

    ``traj`` has one row per interval of ``cycle`` (merged standstills, then any performance
    run); ``cycle.meta["merged_from_time_s"]`` holds the sample times before the merge. Within a
    merged step every power is constant, so each original step gets the merged step's powers;
    a buffer's energy ``E_<name>_kwh`` follows from its internal power (``E - t P_s``, exact),
    its ``soc_<name>`` is interpolated in time (exact for a constant OCV); ``final_soc`` gives
    each buffer's SOC at the end of the cycle [-].
    """
    times = _unmerged_times(cycle)
    if times is None:
        return traj
    t = cycle.time_s
    start = times[:-1]  # original interval starts
    k = np.clip(np.searchsorted(t, start, side="right") - 1, 0, t.size - 2)
    into = start - t[k]  # time since the merged step began [s]
    frac = into / (t[k + 1] - t[k])
    out: dict[str, np.ndarray] = {}
    for name, col in traj.items():
        col = np.asarray(col)
        if name == "time_s":
            out[name] = start.copy()
        elif name.startswith("E_") and name.endswith("_kwh"):
            nm = name[2:-4]
            out[name] = col[k] - into / 3600.0 * np.asarray(traj[f"P_{nm}_internal_kw"])[k]
        elif name.startswith("soc_"):
            nm = name[4:]
            nxt = np.append(col[1:], final_soc.get(nm, col[-1]))
            out[name] = col[k] + frac * (nxt[k] - col[k])
        else:
            out[name] = col[k]
    return out


def _still_intervals(cycle: Cycle) -> np.ndarray:
    """True on the intervals at standstill at both ends (``cycles.STANDSTILL_MPS``) [-]."""
    v = cycle.speed_mps
    return (v[:-1] <= cyc.STANDSTILL_MPS) & (v[1:] <= cyc.STANDSTILL_MPS)


def _charging_standstills(cycle: Cycle) -> list[tuple[float, float]]:
    """(start, end) [s] of every maximal run of charging-marked standstill intervals."""
    mark = np.concatenate(([False], cycle.intervals().charging & _still_intervals(cycle), [False]))
    edges = np.flatnonzero(np.diff(mark.astype(np.int8)))
    t = cycle.time_s
    return [(float(t[a]), float(t[b])) for a, b in zip(edges[::2], edges[1::2])]


def parked_intervals(cycle: Cycle) -> np.ndarray | None:
    """True on the intervals where the vehicle is parked (``meta["parked_periods_s"]``, set by
    ``mission_cycle``: inserted parkings, standstills charged in mode parking, the charging
    period of mode before_route), at standstill; None when nothing is parked.

    A parked vehicle is switched off: its machines stand still and lose nothing, and its
    auxiliary load runs only if ``charging.auxiliary_while_parked`` says so.
    """
    periods = cycle.meta.get("parked_periods_s") if cycle.meta else None
    if not periods:
        return None
    t = cycle.time_s
    mid = 0.5 * (t[:-1] + t[1:])
    tol = 1e-9 * max(1.0, float(abs(t[-1])))
    mask = np.zeros(mid.size, bool)
    for a, b in periods:
        mask |= (mid >= a - tol) & (mid <= b + tol)
    mask &= _still_intervals(cycle)
    return mask if mask.any() else None


def auxiliary_power_profile(study: Study, cycle: Cycle) -> np.ndarray | float:
    """Electrical auxiliary load per interval of ``cycle`` [W]: ``vehicle.auxiliary_power_w``
    while in service, 0 while parked unless ``charging.auxiliary_while_parked``."""
    aux = float(study.vehicle.auxiliary_power_w)
    parked = parked_intervals(cycle)
    if aux == 0.0 or parked is None or study.charging.auxiliary_while_parked:
        return aux
    return np.where(parked, 0.0, aux)


def bus_line_samples(b) -> float:
    """An upper bound on the samples of a bus line: every run at least as long as cruising
    plus a full acceleration and deceleration, every dwell, at step ``b.dt_s`` [-]."""
    v = b.cruise_speed_kmh / 3.6
    runs = len(b.stop_positions_m) - 1
    drive_s = (b.stop_positions_m[-1] - b.stop_positions_m[0]) / v + runs * (
        v / b.accel_mps2 + v / b.decel_mps2
    )
    dwell = b.dwell_s if isinstance(b.dwell_s, list) else [b.dwell_s] * len(b.stop_positions_m)
    return (drive_s + sum(dwell)) / b.dt_s + 2 * len(b.stop_positions_m) + 1


def _resolve(path: str | None, base_dir: Path) -> Path:
    p = Path(str(path))
    return p if p.is_absolute() else base_dir / p


def mission_cycle(study: Study, base_dir: Path, *, file: str | None = None) -> Cycle:
    """The cycle a solver sees: base cycle, charging marks of the scenario, standstills merged
    (``cycle.standstill_max_dt_s``), performance run.

    Charging modes (``study.charging.mode``): ``stops`` marks the bus-line builder set; ``parking``
    marks every standstill of at least ``min_parking_s``; ``before_route`` prepends a standstill of
    ``duration_s`` with the charger connected; ``none`` clears every charging mark.
    """
    cycle = base_cycle(study, base_dir, file=file)
    ch = study.charging
    # parked periods: the inserted parkings, and (below) what the charging scenario parks
    parked = [
        (float(p["start_s"]), float(p["start_s"]) + float(p["duration_s"]))
        for p in cycle.meta.get("parking", [])
    ]
    if ch.mode == "none":
        cycle = replace(cycle, charging=np.zeros_like(cycle.charging))
    elif ch.mode == "parking":
        cycle = cyc.mark_charging(cycle, ch.min_parking_s)
        parked += _charging_standstills(cycle)
    elif ch.mode == "before_route":
        dt = float(np.median(np.diff(cycle.time_s)))
        check_samples(
            cycle.n_samples + ch.duration_s / dt + 1,
            study.limits,
            file=file,
            path="charging.duration_s",
        )
        n = max(int(round(ch.duration_s / dt)), 1)
        t = np.arange(n + 1) * (ch.duration_s / n)
        park = Cycle(
            name="charging",
            time_s=t,
            speed_mps=np.zeros(n + 1),
            grade=np.zeros(n + 1),
            stop=np.ones(n + 1, dtype=bool),
            charging=np.ones(n + 1, dtype=bool),
            source="charging before the route",
        )
        first_charging = cycle.charging.copy()
        first_charging[0] = True  # the joint sample belongs to the charging period
        cycle = cyc.concatenate([park, replace(cycle, charging=first_charging)])
        cycle = replace(cycle, name=study.cycle_spec.name or cycle.name)
        parked = [(0.0, float(ch.duration_s))] + [
            (a + ch.duration_s, b + ch.duration_s) for a, b in parked
        ]
    elif study.cycle_spec.bus_line is None:  # mode "stops": it marks the bus-line builder's stops
        raise ConfigError(
            "charging at stops needs a bus_line cycle (stops are the builder's stops)",
            file=file,
            path="charging.mode",
            hint="use mode: parking for a cycle read from a file",
        )
    cycle = replace(cycle, meta=dict(cycle.meta, parked_periods_s=parked))
    # the performance run's step is the cycle's own, taken before standstills are merged
    dt = float(np.median(np.diff(cycle.time_s)))
    merge_dt = standstill_merge_dt(study)
    if merge_dt is not None:
        cycle = cyc.coarsen_standstill(cycle, merge_dt)
    perf = study.performance
    # the schema requires a top speed with an acceleration curve
    if perf.has_performance_cycle and perf.top_speed_kmh is not None:
        # an upper bound on the run's steps: top speed at the curve's lowest acceleration
        top = perf.top_speed_kmh / 3.6
        steps = top / (perf.alpha_p * min(perf.accel_mps2) * dt) + top / (perf.decel_mps2 * dt)
        check_samples(cycle.n_samples + steps + 2, study.limits, file=file, path="performance")
        cycle = cyc.append_performance_cycle(
            cycle,
            (np.asarray(perf.accel_speed_kmh) / 3.6, np.asarray(perf.accel_mps2)),
            perf.alpha_p,
            perf.top_speed_kmh / 3.6,
            dt,
            decel_mps2=perf.decel_mps2,
        )
    return cycle
