"""The Python API: load a study, run it, open its results as pandas tables (docs/api.md).

``import hevstudy`` stays light: these functions import the planner, the solvers and pandas
only when called.

>>> import hevstudy
>>> study = hevstudy.load_study("configs/phev_parallel.yaml", {"cycle.repeat": 1})
>>> res = hevstudy.run(study, out="out/phev")          # doctest: +SKIP
>>> res.to_dataframe()[["name", "status", "cost_total_eur_per_100km"]]   # doctest: +SKIP
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from hevstudy.errors import ConfigError

if TYPE_CHECKING:
    import pandas as pd

    from hevstudy.schemas.study import Study


@dataclass(frozen=True)
class LoadedStudy:
    """A validated study with what is needed to run it: its data (``extends`` and overrides
    applied), the file it came from and the folder its relative paths start from."""

    study: Study
    data: dict[str, Any]
    file: str | None
    base_dir: Path

    def __getattr__(self, name: str) -> Any:  # the Study's fields: loaded.name, loaded.components
        return getattr(self.study, name)


def load_study(path: str | Path, overrides: Mapping[str, Any] | None = None) -> LoadedStudy:
    """Read and validate a study file; ``overrides`` maps field paths to values, as ``--set``
    does (``{"components.battery.scale": 2.0, "sweep": {}}``). Raises ConfigError naming the
    file and the field."""
    from hevstudy.schemas.load import build_study, load_study_data, set_path

    data = load_study_data(path)
    for key, value in (overrides or {}).items():
        data = set_path(data, str(key), value)
    base_dir = Path(path).resolve().parent
    study = build_study(data, file=str(path), base_dir=base_dir)
    return LoadedStudy(study, data, str(path), base_dir)


def run(
    study_or_path: LoadedStudy | str | Path,
    out: str | Path | None = None,
    *,
    jobs: int = 1,
    executor: str = "process",
    overrides: Mapping[str, Any] | None = None,
    force: bool = False,
    only: list[str] | None = None,
    filters: list[str] | None = None,
) -> Results:
    """Run every job of a study not yet in ``out``'s store (default out/<study name>) and
    return its results. Jobs run in ``jobs`` workers (``executor``: process, serial, dask).

    A job whose own values are bad input is not solved; its message is in
    ``Results.bad_input``. Raises ConfigError for a study that is bad input as a whole.
    ``only`` (ids or names) and ``filters`` (``"FIELD=VALUE"``) solve part of a sweep, as
    ``run --only/--filter`` (``planner.run.select_jobs``).
    """
    from hevstudy.planner.jobs import expand
    from hevstudy.planner.run import run_study, select_jobs, slug

    loaded = (
        study_or_path
        if isinstance(study_or_path, LoadedStudy)
        else load_study(study_or_path, overrides)
    )
    if isinstance(study_or_path, LoadedStudy) and overrides:
        raise ConfigError(
            "give overrides to load_study, not to run, for a loaded study", path="overrides"
        )
    job_list = expand(loaded.data, file=loaded.file, base_dir=loaded.base_dir)
    if not job_list:
        raise ConfigError("the study expands to no job", file=loaded.file, path="sweep")
    out_dir = Path(out) if out is not None else Path("out") / slug(job_list[0].study.name)
    selected = (
        [j.id for j in select_jobs(job_list, only, filters, file=loaded.file)]
        if only or filters
        else None
    )
    outcome = run_study(
        job_list,
        out_dir,
        file=loaded.file,
        workers=jobs,
        executor=executor,
        force=force,
        solve_only=selected,
    )
    return Results(outcome.study, out_dir, outcome.records, bad_input=outcome.bad_input)


def open_results(out_dir: str | Path) -> Results:
    """The results of a finished (or partly finished) run from its folder's results.json;
    ConfigError naming the file and the entry when it is not of the shape hevstudy writes."""
    from hevstudy.results.reader import read_results_json

    path = Path(out_dir) / "results.json"
    if not path.is_file():
        raise ConfigError(
            f"no results.json in {out_dir}",
            path="out_dir",
            hint="run the study first: hevstudy run STUDY --out DIR",
        )
    study, records = read_results_json(path)
    return Results(study, Path(out_dir), records)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """Numeric and text leaves of nested dicts as dotted columns; lists are left out."""
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(value, bool) or value is None or isinstance(value, (int, float, str)):
        out[prefix] = value


#: record fields that get a column of their own under a plain name (unit in the name)
_MAIN = {
    "operational": "cost_operational_eur_per_100km",
    "component": "cost_component_eur_per_100km",
    "total": "cost_total_eur_per_100km",
}


@dataclass
class Results:
    """The records of one study's jobs (results.json, docs/results.md), and its trajectories."""

    study: str
    out_dir: Path
    records: list[dict[str, Any]]
    bad_input: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.records)

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(self.records)

    def job(self, key: str) -> dict[str, Any]:
        """The record of the job with id or name ``key``; KeyError listing the names if none."""
        for rec in self.records:
            if key in (rec.get("id"), rec.get("name")):
                return rec
        names = ", ".join(str(r.get("name")) for r in self.records[:20])
        raise KeyError(f"no job {key!r} in {self.out_dir}; jobs: {names}")

    def to_dataframe(self) -> pd.DataFrame:
        """One row per job: ``id``, ``name``, ``method``, ``status``, ``scenario``, each swept
        parameter under its field path, the costs (``cost_total_eur_per_100km``, ...),
        ``fuel_l_per_100km``, ``electricity_kwh_per_100km``, the sizes flattened
        (``sizes.battery.energy_kwh``) and every other scalar of the record under its dotted
        path (``dp_check.relative_gap``, ``forward_simulation.ok``, ...); lists are left out."""
        import pandas as pd

        rows = []
        for rec in self.records:
            row: dict[str, Any] = {
                k: rec.get(k) for k in ("id", "name", "method", "status", "scenario")
            }
            for path, value in (rec.get("params") or {}).items():
                row[path] = value
            for key, col in _MAIN.items():
                row[col] = (rec.get("costs_eur_per_100km") or {}).get(key)
            rest: dict[str, Any] = {}
            for key, value in rec.items():
                if key in (
                    "id",
                    "name",
                    "method",
                    "status",
                    "scenario",
                    "params",
                    "costs_eur_per_100km",
                ):
                    continue
                _flatten(key, value, rest)
            for key, value in rest.items():
                row.setdefault(key, value)
            rows.append(row)
        return pd.DataFrame(rows)

    def trajectory(self, job: str, cycle: str | None = None) -> pd.DataFrame:
        """The trajectories of the job with id or name ``job``: one column per signal, its unit
        in its name (``time_s``, ``soc_battery``, ``P_motor_mech_kw``, ...).

        A job of a study with ``cycles:`` has one table per cycle: ``cycle`` names it (the
        record's ``cycles[i].name``); ConfigError listing them when it is missing or unknown.
        The file is read only from inside ``out_dir`` (``results.reader.inside``)."""
        import pandas as pd

        from hevstudy.results.reader import inside

        rec = self.job(job)
        per_cycle = rec.get("trajectory_files") or {}
        if per_cycle and not rec.get("trajectory_file"):
            names = ", ".join(map(str, per_cycle))
            if cycle is None:
                raise ConfigError(
                    f"job {job!r} ran on several cycles; say which: cycle= one of {names}",
                    path="cycle",
                )
            if cycle not in per_cycle:
                raise ConfigError(
                    f"job {job!r} has no cycle {cycle!r}; its cycles: {names}", path="cycle"
                )
            rel = per_cycle[cycle]
        else:
            rel = rec.get("trajectory_file")
            if not rel:
                raise KeyError(f"job {job!r} has no trajectories (status {rec.get('status')})")
            if cycle is not None:
                raise ConfigError(
                    f"job {job!r} ran on one cycle; call trajectory({job!r}) without cycle",
                    path="cycle",
                )
        file = str(self.out_dir / "results.json")
        real = inside(self.out_dir, rel, file=file)
        try:
            return pd.read_csv(real)
        except (ValueError, UnicodeDecodeError, pd.errors.ParserError, OSError) as exc:
            # the file's text is not repeated: it may be anything a foreign results.json names
            raise ConfigError(
                f"not a trajectory CSV of hevstudy ({type(exc).__name__})", file=str(real)
            ) from None
