"""Figures with matplotlib (Agg backend): Pareto fronts, cost against swept values, trajectories."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from hevstudy.errors import ConfigError
from hevstudy.report.tables import _pareto_records, group_labels, range_key, swept_params, x_value
from hevstudy.results.pareto import pareto_mask
from hevstudy.results.solution import record_ok


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, base: Path) -> list[Path]:
    out = []
    for ext in ("png", "svg"):
        p = base.with_suffix(f".{ext}")
        fig.savefig(p, dpi=120, bbox_inches="tight")
        out.append(p)
    return out


def read_trajectory(path: Path) -> dict[str, np.ndarray]:
    """A trajectories/<id>.csv as columns of floats (blank cells as NaN)."""
    with path.open() as fh:
        rows = list(csv.reader(fh))
    cols = rows[0]
    data = np.array([[float(c) if c != "" else np.nan for c in r] for r in rows[1:]], dtype=float)
    return {c: data[:, i] for i, c in enumerate(cols)}


def make_plots(
    records: list[dict[str, Any]], out_dir: Path, *, job: str | None = None
) -> list[Path]:
    """Draw every figure that fits the records into ``out_dir/plots``; return the files."""
    plt = _plt()
    plots = out_dir / "plots"
    plots.mkdir(exist_ok=True)
    files: list[Path] = []
    ok = [r for r in records if record_ok(r)]
    costed = [r for r in ok if r.get("costs_eur_per_100km")]
    if len(costed) > 1:
        pts_recs, weight = _pareto_records(costed)
        if weight:
            fig, ax = plt.subplots(figsize=(6, 4.5))
            groups: dict[str, list] = {}
            for r, label in zip(pts_recs, group_labels(pts_recs, weight)):
                groups.setdefault(label, []).append(r)
            for label, recs in groups.items():
                pts = np.array(
                    [
                        [
                            r["costs_eur_per_100km"]["component"],
                            r["costs_eur_per_100km"]["operational"],
                        ]
                        for r in recs
                    ]
                )
                m = pareto_mask(pts)
                order = np.argsort(pts[m, 0])
                line = ax.plot(pts[m, 0][order], pts[m, 1][order], "o-", label=label)[0]
                if (~m).any():
                    ax.plot(pts[~m, 0], pts[~m, 1], "x", color=line.get_color(), alpha=0.6)
            ax.set_xlabel("component cost [EUR/100 km]")
            ax.set_ylabel("operational cost [EUR/100 km]")
            ax.set_title("Pareto front (x: dominated)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            files += _save(fig, plots / "pareto")
            plt.close(fig)
        keys = [p for p in swept_params(costed) if "weight" not in p]
        sized = [
            r for r in costed if any(k.endswith("battery.scale") for k in (r.get("params") or {}))
        ]
        rk = range_key(sized)
        if rk is not None:
            keys.append(rk)
        for key in keys:
            excl = {key} | (
                {k for k in keys if k.endswith("battery.scale")} if key == rk else set()
            )
            recs = [r for r in costed if x_value(r, key) is not None]
            if key == rk:  # only the jobs that sweep the battery size
                recs = [r for r in recs if excl & set(r.get("params") or {})]
            fig, ax = plt.subplots(figsize=(6, 4.5))
            series: dict[str, list[tuple[float, float]]] = {}
            for r, label in zip(recs, group_labels(recs, excl)):
                series.setdefault(label, []).append(
                    (float(x_value(r, key)), r["costs_eur_per_100km"]["total"])
                )
            for label, points in series.items():
                points.sort()
                xs, ys = zip(*points)
                line = ax.plot(xs, ys, "o-", label=label)[0]
                i = int(np.argmin(ys))
                ax.plot([xs[i]], [ys[i]], "*", ms=14, color=line.get_color())
            axis_label = {
                "aer_km": "all-electric range [km]",
                "equivalent_aer_km": "equivalent all-electric range [km]",
            }
            ax.set_xlabel(axis_label.get(key, key))
            ax.set_ylabel("total cost [EUR/100 km]")
            ax.set_title(f"total cost against {key.split('.')[-1]} (star: minimum)")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
            files += _save(fig, plots / f"cost_vs_{key.split('.')[-1]}")
            plt.close(fig)
    chosen = _pick(ok, job)
    if chosen is not None and chosen.get("trajectory_file"):
        files += _trajectory_plots(
            plt, read_trajectory(out_dir / chosen["trajectory_file"]), chosen, plots
        )
    return files


def _pick(ok: list[dict[str, Any]], job: str | None) -> dict[str, Any] | None:
    if job is None:
        return ok[0] if ok else None
    for r in ok:
        if r["id"] == job or r["name"] == job:
            return r
    raise ConfigError(f"no finished job with id or name {job!r}", path="--job")


def _trajectory_plots(
    plt, tr: dict[str, np.ndarray], rec: dict[str, Any], plots: Path
) -> list[Path]:
    files: list[Path] = []
    t = tr.get("time_s")
    if t is None:
        return files
    soc_cols = [c for c in tr if c.startswith("soc")]
    power_cols = [c for c in tr if c.endswith("_kw") and c.startswith("P_")][:6]
    panels = [  # columns, y label, title, file stem, line width, legend size
        (soc_cols, "state of charge [-]", "state of charge", "soc", None, 8),
        (power_cols, "power [kW]", "operating points (power flows)", "power", 0.8, 7),
    ]
    for cols, ylabel, title, stem, lw, legend in panels:
        if not cols:
            continue
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for c in cols:
            ax.plot(t[: tr[c].size], tr[c], label=c, **({} if lw is None else {"lw": lw}))
        ax.set_xlabel("time [s]")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{rec['name']}: {title}")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=legend)
        files += _save(fig, plots / f"{stem}_{rec['id']}")
        plt.close(fig)
    return files
