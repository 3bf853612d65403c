"""``hevstudy validate``: check everything that can be checked without solving."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hevstudy.cli.output import JsonOption, cells, console, print_json, table
from hevstudy.cycles import cycle_stats
from hevstudy.errors import ConfigError
from hevstudy.planner.jobs import expand
from hevstudy.planner.preflight import preflight
from hevstudy.powertrain.mission import merge_summary
from hevstudy.schemas.base import scale_bounds
from hevstudy.schemas.load import load_study_data

SetOption = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override a field: PATH=VALUE (e.g. solver.soc_points=61).",
        metavar="PATH=VALUE",
    ),
]


def validate(
    study_file: Annotated[Path, typer.Argument(help="The study YAML file.")],
    set_: SetOption = None,
    as_json: JsonOption = False,
) -> None:
    """Check a study file and every job it expands to, as `run` does before solving: schema,
    cross-field checks, sweep, limits, each job's mission cycle and solver problem (built, not
    solved). Prints a summary."""
    data = load_study_data(study_file, set_ or [])
    jobs = expand(data, file=str(study_file), base_dir=study_file.resolve().parent)
    if not jobs:
        raise ConfigError("the study expands to no job", file=str(study_file), path="sweep")
    cycles = preflight(jobs, file=str(study_file))
    study = jobs[0].study
    cycle = cycles[0]
    stats = cycle_stats(cycle)
    merge = merge_summary(cycle)
    convex = next((i for i, j in enumerate(jobs) if j.method == "convex"), None)
    if merge is None and convex is not None and convex != 0:
        # a method sweep: the first job is DP (never merged), a convex job may be
        merge = merge_summary(cycles[convex])
    comps: list[dict[str, Any]] = []
    for name, c in study.components.items():
        lo, hi = scale_bounds(c.scale) if hasattr(c, "scale") else (1.0, 1.0)
        comps.append({"name": name, "type": c.type, "scale_min": lo, "scale_max": hi})
    summary = {
        "study": study.name,
        "file": str(study_file),
        "topology": study.topology,
        "method": study.method,
        "components": comps,
        "cycle": stats,
        "steps": cycle.n_samples - 1 if merge is None else merge["steps"],
        "jobs": len(jobs),
        "standstill_merge": merge,
        "valid": True,
    }
    if as_json:
        print_json(summary)
        return
    console.print(
        f"{study.name}: {study.topology} powertrain, method {study.method}, valid", markup=False
    )
    t = table("component", "type", "scale")
    for row in comps:
        scale = (
            f"{row['scale_min']:g}"
            if row["scale_min"] == row["scale_max"]
            else f"{row['scale_min']:g} .. {row['scale_max']:g} (free)"
        )
        t.add_row(*cells((row["name"], row["type"], scale)))
    console.print(t)
    console.print(
        f"cycle {stats['name']}: {stats['duration_s']:.0f} s, {stats['distance_km']:.2f} km, "
        f"max {stats['max_speed_kmh']:.1f} km/h, {stats['stops']} stops",
        markup=False,
    )
    if merge is not None:
        console.print(
            f"convex: standstills merged into steps of at most {merge['max_dt_s']:g} s: "
            f"{merge['steps_solved']} steps solved instead of {merge['steps']}"
        )
    console.print(f"{len(jobs)} job(s)")
