"""``hevstudy validate``: check everything that can be checked without solving."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from hevstudy.cli.output import JsonOption, cells, console, err_console, print_json, table
from hevstudy.cycles import cycle_stats
from hevstudy.errors import ConfigError
from hevstudy.planner.jobs import expand
from hevstudy.planner.preflight import preflight
from hevstudy.powertrain.checks import fitted_components, model_fit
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
    fits, fit_warns = _model_fits(jobs)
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
        "model_fit": fits,
        "warnings": fit_warns,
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
    if fits:
        console.print(_fit_table(fits))
    for w in fit_warns:
        err_console.print(f"warning: {w}", markup=False, soft_wrap=True)
    console.print(f"{len(jobs)} job(s)")


def _model_fits(jobs: list) -> tuple[dict[str, Any], list[str]]:
    """``model_fit`` of every fitted component, as the records carry it
    (``powertrain.checks.model_fit``), and its warnings. A sweep that changes a component's
    map gives one entry per distinct map, named ``<component> (job <i>)`` after the first."""
    fits: dict[str, Any] = {}
    warns: list[str] = []
    seen: dict[str, list[str]] = {}
    for i, job in enumerate(jobs):
        new = {
            n: key
            for n, c in fitted_components(job.study).items()
            if (key := c.loss.model_dump_json()) not in seen.get(n, [])
        }
        if not new:
            continue
        fig, w = model_fit(job.study)
        for n, key in new.items():
            label = n if not seen.get(n) else f"{n} (job {i})"
            seen.setdefault(n, []).append(key)
            fits[label] = fig[n]
            warns += [x for x in w if x.startswith(f"{n}:")]
    return fits, warns


def _fit_table(fits: dict[str, Any]) -> Any:
    """The fit of each fitted loss model: loss error [W], the worst over-estimate of the
    map's efficiency [points] and where, the best efficiency of the model (at the map's
    points and between them) and of the map [%]."""
    t = table(
        "fitted loss",
        "RMS [W]",
        "max [W]",
        "worst over-estimate [points]",
        "at [rpm, N m]",
        "best: model at / between points, map [%]",
        title="efficiency_map fits (the model at the map's points)",
    )
    for name, f in fits.items():
        at = f["overestimate_at"]
        best = f["best_efficiency"]
        over = f["max_overestimate_points"]
        t.add_row(
            *cells(
                (
                    name,
                    f"{f['rms_error_w']:.4g}",
                    f"{f['max_error_w']:.4g}",
                    "-"
                    if over is None
                    else f"{over:+.2f}"
                    + (f" (> {f['tolerance_points']:g})" if over > f["tolerance_points"] else ""),
                    "-" if at is None else f"{at['speed_rpm']:.0f}, {at['torque_nm']:.4g}",
                    "-"
                    if best["model"] is None
                    else f"{100 * best['model']:.2f} / "
                    + (
                        "-"
                        if best["model_between_points"] is None
                        else f"{100 * best['model_between_points']:.2f}"
                    )
                    + f", {100 * best['map']:.2f}",
                )
            )
        )
    return t
