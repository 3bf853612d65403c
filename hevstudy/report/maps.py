"""Operating points on a component's efficiency map: the figure and the plain arrays it takes.

The report layer has no component models: ``hevstudy.planner.maps`` builds a ``ComponentMap``
(efficiency on a speed x torque grid, or against power where the model has no speed, with the
limit curves and the job's operating points) from the stored study, and ``map_figure`` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

#: the figure's width: one column of a two-column paper [in] (as ``report.plots.COLUMN_IN``)
COLUMN_IN = 3.5
#: what the map of each role is called on the figure
ROLE_WORDS = {"engine": "engine", "motor": "motor", "egu": "EGU"}


def map_key(job_id: str, cycle: str | None = None) -> str:
    """The key of a job's maps in ``output_maps``' result: the job id, or for one cycle of a
    study with ``cycles:`` the id and the cycle's name (``<id>.<cycle>``, as its trajectory
    file is named)."""
    return job_id if cycle is None else f"{job_id}.{cycle}"


def job_trajectories(rec: dict[str, Any]) -> list[tuple[str | None, str]]:
    """(cycle name or None, trajectory file relative to the output folder) of a record: its
    ``trajectory_file``, or one per cycle of a study with ``cycles:`` (``trajectory_files``);
    the per-job figures of a cycle are named ``<kind>_<job>.<cycle>``."""
    if rec.get("trajectory_file"):
        return [(None, str(rec["trajectory_file"]))]
    files = rec.get("trajectory_files") or {}
    return [(str(c), str(f)) for c, f in files.items()]


@dataclass(frozen=True)
class ComponentMap:
    """One component's efficiency model and where a job ran it.

    Attributes
    ----------
    component : the study's component name (``engine``, ``motor``, ``egu``); the file name
        is ``map_<component>_<job-name>``.
    role : ``engine``, ``motor`` or ``egu`` (the words on the figure).
    kind : ``speed_torque`` (a map over speed [rpm] and torque [N m], contours of
        ``efficiency``) or ``power`` (the model has no speed: efficiency against power [kW]).
    model : the model in words, for the figure's title ("fuel power quadratic per speed (the
        model)").
    scale : the job's size of the component [-] (the map is of the scaled component).
    efficiency_label : what the efficiency is, with its unit ("efficiency, shaft / fuel
        power [-]").
    speed_rpm, torque_nm : the grid of a ``speed_torque`` map [rpm], [N m].
    efficiency : [-], shape (len(speed_rpm), len(torque_nm)) for ``speed_torque``, NaN
        outside the limits; shape (len(power_kw),) for ``power``.
    max_torque_nm, min_torque_nm : the torque limits over ``speed_rpm`` [N m] (min: None when
        the machine does not generate).
    power_kw : the power grid of a ``power`` map [kW].
    power_label : the power axis ("electrical output power [kW]").
    point_x, point_y : the operating points: speed [rpm] and torque [N m] (``speed_torque``),
        or power [kW] and None (``power``).
    point_time_s : the time spent at each point [s] (the interval lengths).
    """

    component: str
    role: Literal["engine", "motor", "egu"]
    kind: Literal["speed_torque", "power"]
    model: str
    efficiency_label: str
    scale: float
    efficiency: np.ndarray
    point_x: np.ndarray
    point_time_s: np.ndarray
    point_y: np.ndarray | None = None
    speed_rpm: np.ndarray | None = None
    torque_nm: np.ndarray | None = None
    max_torque_nm: np.ndarray | None = None
    min_torque_nm: np.ndarray | None = None
    power_kw: np.ndarray | None = None
    power_label: str = "power [kW]"


def _levels(eff: np.ndarray) -> np.ndarray:
    """Contour levels on round values inside the map's range [-]: every 0.1 over the low band,
    finer (0.01 for an engine's efficiencies below 0.5, else 0.02) over the best five steps."""
    e = eff[np.isfinite(eff)]
    if e.size == 0:
        return np.array([])
    lo, hi = float(np.percentile(e, 5)), float(e.max())
    fine = 0.01 if hi < 0.5 else 0.02
    top = np.floor(hi / fine) * fine
    fine_levels = np.arange(top - 4 * fine, top + fine / 2, fine)
    coarse = np.arange(np.ceil(lo / 0.1) * 0.1, fine_levels[0] - fine / 2, 0.1)
    levels = np.concatenate([coarse, fine_levels])
    return np.unique(np.round(levels[(levels > lo) & (levels < hi)], 4))


def _binned(x: np.ndarray, y: np.ndarray, w: np.ndarray, bins: int = 30):
    """Points summed into a grid of cells (the cell centres and the time in each) [-, -, s]."""
    hist, xe, ye = np.histogram2d(x, y, bins=bins, weights=w)
    xc, yc = np.meshgrid(0.5 * (xe[1:] + xe[:-1]), 0.5 * (ye[1:] + ye[:-1]), indexing="ij")
    keep = hist > 0
    return xc[keep], yc[keep], hist[keep]


def _area(t: np.ndarray) -> np.ndarray:
    return 4.0 + 60.0 * t / t.max()


def map_figure(plt: Any, m: ComponentMap, stem: str, plots: Path, save) -> list[Path]:
    """The map of ``m`` with its operating points (area: time spent) into ``plots``;
    ``save(plt, fig, base)`` writes the formats."""
    if m.point_x.size == 0:
        return []
    fig, ax = plt.subplots(figsize=(COLUMN_IN, 2.6))
    who = ROLE_WORDS[m.role]
    total = float(m.point_time_s.sum())
    if m.kind == "speed_torque":
        assert m.speed_rpm is not None and m.torque_nm is not None
        assert m.point_y is not None
        sx, ty = np.meshgrid(m.speed_rpm, m.torque_nm, indexing="ij")
        levels = _levels(m.efficiency)
        if levels.size:
            cs = ax.contour(
                sx, ty, m.efficiency, levels=levels, colors="0.45", linewidths=0.5, zorder=1
            )
            ax.clabel(cs, fontsize=5.5, fmt=lambda v: f"{v:.2f}", inline=True)
        if m.max_torque_nm is not None:
            ax.plot(m.speed_rpm, m.max_torque_nm, color="k", lw=0.9, label="torque limit")
        if m.min_torque_nm is not None:
            ax.plot(m.speed_rpm, m.min_torque_nm, color="k", lw=0.9)
            ax.axhline(0.0, color="0.6", lw=0.4)
        x, y, t = _binned(m.point_x, m.point_y, m.point_time_s)
        ax.scatter(
            x, y, s=_area(t), color="C3", alpha=0.55, lw=0, zorder=3, label="operating points"
        )
        ax.set_xlabel(f"{m.role} speed [rpm]")
        ax.set_ylabel(f"{m.role} torque [N m]")
        ax.plot([], [], color="0.45", lw=0.5, label=m.efficiency_label)
    else:
        assert m.power_kw is not None
        ax.plot(m.power_kw, m.efficiency, color="0.3", lw=1.0, label=m.efficiency_label)
        hist, edges = np.histogram(m.point_x, bins=40, weights=m.point_time_s)
        keep = hist > 0
        pc = 0.5 * (edges[1:] + edges[:-1])[keep]
        ax.scatter(
            pc,
            np.interp(pc, m.power_kw, m.efficiency),
            s=_area(hist[keep]),
            color="C3",
            alpha=0.55,
            lw=0,
            zorder=3,
            label="operating points",
        )
        ax.set_xlabel(m.power_label)
        ax.set_ylabel("efficiency [-]")
    ax.set_title(
        f"{who}: {m.model}\nscale {m.scale:.3g}; point area: time spent ({total:.0f} s in all)",
        fontsize=7,
        loc="left",
    )
    if m.kind == "speed_torque":
        assert m.torque_nm is not None
        pad = 0.04 * float(np.ptp(m.torque_nm))
        ax.set_ylim(float(m.torque_nm.min()) - pad, float(m.torque_nm.max()) + pad)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.2), ncol=1, fontsize=6)
    return save(plt, fig, plots / f"map_{m.component}_{stem}")
