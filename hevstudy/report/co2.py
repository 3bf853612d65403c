"""The cost-versus-CO2 front of a sweep over a CO2 price or a CO2 cap: its figure (the table is
``report.tables.co2_front``).

A sweep of ``prices.co2_eur_per_t`` traces the front by weighting (every method; each job the
optimum of cost + price x CO2), a sweep of ``emissions.co2_cap_g_per_km`` by epsilon-constraint
(convex; each job the cheapest design under its cap), a sweep of ``objective.co2_per_kg`` by a
weighted-sum objective (``{cost_per_eur: 1, co2_per_kg: w}``, as a CO2 price of 1000 w EUR/t
that is in no record's cost). Either way a point is the job's own cost
(the CO2 price taken out: ``costs_eur_per_100km.total`` - ``co2_cost_eur_per_100km``) against
its CO2 on the basis the study counts (``co2_basis``: well- or tank-to-wheel).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hevstudy.report.tables import _co2_points, co2_of, co2_sweep_how, co2_sweeps, own_cost
from hevstudy.results.pareto import pareto_mask


def co2_front_figures(plt, records: list[dict[str, Any]], plots: Path, save) -> list[Path]:
    """``co2_front_<field>`` per CO2 price or cap swept (``co2_front_figure``)."""
    return [f for k in co2_sweeps(records) for f in co2_front_figure(plt, records, k, plots, save)]


def co2_front_figure(plt, records: list[dict[str, Any]], key: str, plots: Path, save) -> list[Path]:
    """Cost against CO2 over the jobs that sweep ``key``, one line per group, each point
    labelled with its swept value; dominated points as crosses. ``save(plt, fig, base)``
    writes the files."""
    groups = _co2_points(records, key)
    if not groups or sum(len(g) for g in groups.values()) < 2:
        return []
    fig, ax = plt.subplots(figsize=(3.5, 2.6))
    unit, _how = co2_sweep_how(key)
    basis = "/".join(sorted({r.get("co2_basis", "wtw") for g in groups.values() for r in g}))
    for label, recs in groups.items():
        pts = np.array([[co2_of(r), own_cost(r)] for r in recs], dtype=float)
        m = pareto_mask(pts)
        order = np.argsort(pts[m, 0])
        line = ax.plot(pts[m, 0][order], pts[m, 1][order], "o-", label=label)[0]
        if (~m).any():
            ax.plot(pts[~m, 0], pts[~m, 1], "x", color=line.get_color(), alpha=0.6)
        for r, (x, y) in zip(recs, pts):
            ax.annotate(
                f"{r['params'][key]:g}",
                (x, y),
                textcoords="offset points",
                xytext=(3, 3),
                fontsize=6,
            )
    ax.set_xlabel(f"CO2, {basis} [g/km]")
    ax.set_ylabel("cost without CO2 price [EUR/100 km]")
    ax.set_title(f"cost against CO2; labels: {key.split('.')[-1]} [{unit}]")
    if len(groups) > 1:
        ax.legend()
    return save(plt, fig, plots / f"co2_front_{key.split('.')[-1]}")
