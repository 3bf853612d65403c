"""The efficiency maps of a finished job's engine/EGU and motor, with its operating points.

The report layer draws plain arrays (``hevstudy.report.maps.ComponentMap``); this module
rebuilds what the job's method used from the study stored with it (the store's ``input_json``):
the method-neutral model (``powertrain.model``: quadratic losses per speed from
``physics.losses``, the power limits, the gears) for the convex method and the DP formulations
built on it. The operating points are the job's
trajectory placed on the model's axes: the machine speeds of the model at the job's gears,
torque = power / speed.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from hevstudy.errors import ConfigError
from hevstudy.physics.losses import quadrant_efficiency, quadratic_loss
from hevstudy.powertrain import model as M
from hevstudy.powertrain.mission import mission_cycle, standstill_merge_dt
from hevstudy.powertrain.multicycle import cycle_cases
from hevstudy.powertrain.select import RPM, one_of_type
from hevstudy.report.maps import ComponentMap, job_trajectories, map_key
from hevstudy.results.store import ResultStore
from hevstudy.schemas.base import scale_bounds
from hevstudy.schemas.losses import EfficiencyMap
from hevstudy.schemas.solver_options import MODEL_FORMULATIONS
from hevstudy.schemas.study import Study

#: grid points per axis of a speed x torque map, and of an efficiency-against-power curve
N_GRID = 80
#: powers [kW] and torques [N m] below this count as the machine idle (no operating point)
IDLE = 1e-6


def _scale(study: Study, record: dict[str, Any], name: str) -> float:
    """The job's scale of component ``name`` [-]: its record's size, else the study's fixed
    scale (1 when none is given)."""
    size = (record.get("sizes") or {}).get(name) or {}
    if size.get("scale") is not None:
        return float(size["scale"])
    comp: Any = study.components[name]
    lo, hi = scale_bounds(comp.scale)
    return float(lo) if lo == hi else 1.0


def _speed_range_rpm(comp: Any, low_rpm: float, seen_rpm: float = 0.0) -> np.ndarray:
    """A speed grid from ``low_rpm`` to the component's top speed [rpm]; without a stated top
    speed, to the highest of its loss model's grid and the speeds it ran at (``seen_rpm``)."""
    top = comp.max_speed_rpm
    if top is None and comp.limits is not None:
        top = max(comp.limits.speed_rpm)
    if top is None:
        top = max(max(getattr(comp.loss, "speed_rpm", [0.0]) or [0.0]), seen_rpm) or 6000.0
    return np.linspace(max(low_rpm, 1e-3 * top), top, N_GRID)


def engine_model_map(
    name: str, eng: Any, study: Study, scale: float, seen_rpm: float = 0.0
) -> dict[str, Any]:
    """The engine of a parallel powertrain as the model has it: fuel power ``P + c0(w) s +
    c1(w) P + c2(w) P^2 / s`` (eq. 49, ``powertrain.model.parallel_components``) over the
    speeds from idle to the top speed [rpm] and the torques up to the limit [N m]; efficiency
    = shaft / fuel power [-], NaN beyond the torque limit ``min(T_max, P_max / w) s``."""
    rpm = _speed_range_rpm(eng, eng.idle_speed_rpm, seen_rpm)
    w = rpm * RPM
    hi, _ = M._power_limits(eng, w, lower_default_neg=False)
    t_max = hi * scale / w
    torque = np.linspace(0.0, float(t_max.max()), N_GRID)[1:]
    p = w[:, None] * torque[None, :]
    lm = M.loss_map(eng.loss, f"components.{name}.loss", engine=True)
    c0, c1, c2 = (c[:, None] for c in lm.coefficients(w))
    fuel = p + quadratic_loss(p, c0, c1, c2, scale=scale)
    eff = np.where(torque[None, :] <= t_max[:, None] * (1 + 1e-9), p / fuel, np.nan)
    return {"speed_rpm": rpm, "torque_nm": torque, "efficiency": eff, "max_torque_nm": t_max}


def motor_model_map(
    name: str, motor: Any, study: Study, scale: float, seen_rpm: float = 0.0
) -> dict[str, Any]:
    """The electric machine as the model has it (``powertrain.model._machine``): loss ``a0(w)
    s + a1(w) P + a2(w) P^2 / s`` per speed (the larger of it and the generating branch's
    piece when the model has one), mechanical power between the generating limit
    (``generating_limit_w``) and ``min(T_max w, P_max)``, times the scale; efficiency =
    mechanical / electrical power motoring, electrical / mechanical generating
    (``physics.losses.quadrant_efficiency``) [-]."""
    rpm = _speed_range_rpm(motor, 0.0, seen_rpm)
    w = rpm * RPM
    mach = M._machine(name, motor, study, w, w, w, np.ones_like(w))
    t_max = mach.power_max_w * scale / w
    t_min = mach.power_min_w * scale / w
    # a machine limited by power alone has a torque limit P / w that grows without bound
    # towards standstill: the grid spans the limits from a tenth of the top speed up (the
    # figure's axis then also takes in every operating point)
    span = rpm >= 0.1 * rpm[-1]
    torque = np.linspace(float(t_min[span].min()), float(t_max[span].max()), 2 * N_GRID + 1)
    p = w[:, None] * torque[None, :]
    a0, a1, a2 = (
        np.asarray(c)[:, None] for c in (mach.loss_a0_w, mach.loss_a1, mach.loss_a2_per_w)
    )
    gen = {key: np.asarray(v)[:, None] for key, v in mach.generating_kw().items()}
    if gen:
        gen["a2_gen_per_w"] = gen["a2_gen_per_w"] / scale
    eff = quadrant_efficiency(p, a0 * scale, a1, a2 / scale, **gen)
    inside = (torque[None, :] <= t_max[:, None] * (1 + 1e-9)) & (
        torque[None, :] >= t_min[:, None] * (1 + 1e-9)
    )
    eff = np.where(inside, eff, np.nan)
    return {
        "speed_rpm": rpm,
        "torque_nm": torque,
        "efficiency": eff,
        "max_torque_nm": t_max,
        "min_torque_nm": t_min,
    }


def egu_curve(name: str, egu: Any, scale: float) -> dict[str, Any]:
    """The EGU as the model has it (``powertrain.model.series_problem``): fuel power ``P + a0
    s + a1 P + a2 P^2 / s`` of the electrical output P, no speed; efficiency = output / fuel
    power [-] from its smallest output while on (or 1 % of the largest) to the largest, times
    the scale [kW]."""
    lm = M.loss_map(egu.loss, f"components.{name}.loss", engine=True)
    p_hi = egu.max_power_kw * 1e3 * scale
    p_lo = max(egu.min_power_kw * 1e3 * scale, 0.01 * p_hi)
    p = np.linspace(p_lo, p_hi, N_GRID)
    loss = quadratic_loss(p, float(lm.a0_w[0]), float(lm.a1[0]), float(lm.a2_per_w[0]), scale=scale)
    return {"power_kw": p / 1e3, "efficiency": p / (p + loss)}


# ---- operating points -------------------------------------------------------------------------


def _rows(traj: dict[str, np.ndarray], n: int, col: str) -> np.ndarray | None:
    c = traj.get(col)
    return None if c is None or c.size < n else np.asarray(c[:n], float)


def _model_points(
    study: Study, cycle: Any, traj: dict[str, np.ndarray]
) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] | str:
    """(speed [rpm], torque [N m] or power [kW], time [s]) per role for a trajectory of the
    method-neutral model's intervals, or why there are none."""
    iv = cycle.intervals()
    n = iv.n
    t = _rows(traj, n, "time_s")
    if t is None or not np.allclose(t, cycle.time_s[:n], atol=1e-6):
        return "its trajectory's rows are not the model's intervals"
    dt = iv.dt_s
    out: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    p_mm = _rows(traj, n, "P_motor_mech_kw")
    if study.topology == "parallel":
        gear = _rows(traj, n, "gear")
        gears = M.parallel_gears(study, cycle) if gear is None else np.rint(gear).astype(int)
        parts = M.parallel_components(study, cycle, gears)
        w, we = parts.motor.speed_rad_s, parts.engine.speed_rad_s
        p_em = _rows(traj, n, "P_engine_mech_kw")
        if p_em is not None:
            on = (p_em > IDLE) & (w > 0)
            # the clutch slips below idle: the shaft turns at idle with the gearbox's torque
            torque = p_em[on] * 1e3 / w[on]
            out["engine"] = (we[on] / RPM, torque, dt[on])
    else:
        w = M.series_problem(study, cycle)[0].motor.speed_rad_s
        p_ge = _rows(traj, n, "P_engine_elec_kw")
        if p_ge is not None:
            on = p_ge > IDLE
            out["egu"] = (p_ge[on], np.zeros(0), dt[on])
    if p_mm is not None:
        run = (np.abs(p_mm) > IDLE) & (w > 0)
        out["motor"] = (w[run] / RPM, p_mm[run] * 1e3 / w[run], dt[run])
    return out


def _unmerged(study: Study) -> Study:
    """``study`` with its cycle's standstills left unmerged (``standstill_max_dt_s: 0``)."""
    if study.cycle is None or standstill_merge_dt(study) is None:
        return study
    spec = study.cycle.model_copy(update={"standstill_max_dt_s": 0})
    return study.model_copy(update={"cycle": spec})


# ---- a job ------------------------------------------------------------------------------------


def job_maps(
    study: Study, record: dict[str, Any], traj: dict[str, np.ndarray], base_dir: Path
) -> tuple[list[ComponentMap], str]:
    """The engine/EGU and motor maps of a finished job with its operating points, and a note
    ("" or why some or all are missing)."""
    if study.cycles is not None:
        return [], "a study with cycles: has its maps per cycle (output_maps)"
    formulation = getattr(study.solver, "formulation", None) if study.method == "dp" else None
    if formulation is not None and formulation not in MODEL_FORMULATIONS:
        return [], f"the DP formulation {formulation!r} has no map here"
    else:
        # the trajectory is on the cycle's own grid (merged standstills expanded, docs/results.md):
        # the operating points come from the same cycle without the merge
        cycle = mission_cycle(_unmerged(study), base_dir)
        points = _model_points(study, cycle, traj)
    if isinstance(points, str):
        return [], points
    maps: list[ComponentMap] = []
    where = (
        f" ({formulation})"
        if formulation and formulation not in MODEL_FORMULATIONS
        else " (the model)"
    )
    for role, (x, y, dt) in points.items():
        kind = "electric_machine" if role == "motor" else role
        name, comp = one_of_type(study, kind)
        s = _scale(study, record, name)
        if role == "egu":
            arrays = egu_curve(name, comp, s)
            maps.append(
                ComponentMap(
                    component=name,
                    role="egu",
                    kind="power",
                    model=f"loss quadratic in output power{where[:-1]}, no speed)",
                    scale=s,
                    efficiency_label="efficiency = electrical output / fuel power [-]",
                    point_x=x,
                    point_time_s=dt,
                    power_label="EGU electrical output power [kW]",
                    **arrays,
                )
            )
            continue
        if role == "engine":
            arrays = engine_model_map(name, comp, study, s, float(np.max(x, initial=0.0)))
            what = f"fuel power quadratic per speed{where}"
            label = "efficiency = shaft / fuel power [-]"
        else:
            arrays = motor_model_map(name, comp, study, s, float(np.max(x, initial=0.0)))
            what = f"loss quadratic in power per speed{where}"
            label = "efficiency [-]: mech./elec. motoring, elec./mech. generating"
        if isinstance(comp.loss, EfficiencyMap):
            arrays.update(fitted_map_data(comp.loss, s, motor=role == "motor"))
        maps.append(
            ComponentMap(
                component=name,
                role="engine" if role == "engine" else "motor",
                kind="speed_torque",
                model=what,
                scale=s,
                efficiency_label=label,
                point_x=x,
                point_y=y,
                point_time_s=dt,
                **arrays,
            )
        )
    return maps, ""


def fitted_map_data(loss: EfficiencyMap, scale: float, *, motor: bool) -> dict[str, Any]:
    """The ``efficiency_map`` a model was fitted to, on the scaled machine's axes: a map point
    (w, T) of the nominal machine is the scaled machine's (w, s T) at the same efficiency
    (eq. 7); a motor's map of torque >= 0 only covers generating at |T| too (the fit's rule,
    ``schemas.losses.EfficiencyMap``)."""
    torque = np.asarray(loss.torque_nm, float)
    return {
        "data_speed_rpm": np.asarray(loss.speed_rpm, float),
        "data_torque_nm": torque * scale,
        "data_efficiency": np.asarray(loss.efficiency, float),
        "data_mirrored": motor and bool(np.all(torque >= 0)),
    }


def output_maps(
    out_dir: Path, records: list[dict[str, Any]], read_trajectory
) -> tuple[dict[str, list[ComponentMap]], list[str]]:
    """The maps of each record with a trajectory, by job id, from the studies in ``out_dir``'s
    store; and a note per job without them. ``read_trajectory(path)`` reads a trajectory file.
    """
    ids = [r["id"] for r in records if job_trajectories(r)]
    if not ids:
        return {}, []
    if not (out_dir / ResultStore.FILE).is_file():
        return {}, [
            f"no efficiency maps: {out_dir / ResultStore.FILE} (the jobs' studies) is missing"
        ]
    try:
        with ResultStore(out_dir) as store:
            rows = store.inputs(ids)
            base = store.get_meta("base_dir")
    except ConfigError as exc:  # a foreign or damaged store: the other figures still come
        return {}, [f"no efficiency maps: {exc.message}"]
    base_dir = Path(base) if base else Path(".")
    out: dict[str, list[ComponentMap]] = {}
    notes: list[str] = []
    for rec in records:
        if rec["id"] not in rows:
            continue
        try:
            study = Study.model_validate(rows[rec["id"]])
        except ConfigError as exc:
            notes.append(f"{rec['name']}: no efficiency maps: its study does not load ({exc})")
            continue
        # a study with cycles: one map set per cycle, each on its one-cycle study
        one_cycle = {c.name: c.study for c in cycle_cases(study)} if study.cycles else {}
        for cycle, rel in job_trajectories(rec):
            name = rec["name"] if cycle is None else f"{rec['name']}, cycle {cycle}"
            try:
                traj = read_trajectory(out_dir / rel)
                if cycle is not None and cycle not in one_cycle:
                    raise ConfigError(f"the study has no cycle named {cycle!r}", path="cycles")
                one = study if cycle is None else one_cycle[cycle]
                maps, note = job_maps(one, rec, traj, base_dir)
                if cycle is not None:  # the figure's title names the cycle
                    maps = [replace(m, model=f"{m.model}; cycle {cycle}") for m in maps]
            except ConfigError as exc:
                maps, note = [], f"its model does not build ({exc.message})"
            if note:
                notes.append(f"{name}: no efficiency maps: {note}")
            out[map_key(rec["id"], cycle)] = maps
    return out, notes
