"""A study and its sweep -> jobs: one resolved Study and method per job, with a content-hashed id."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hevstudy.cycles.io import MAX_CYCLE_FILE_BYTES
from hevstudy.errors import ConfigError
from hevstudy.files import read_regular_file
from hevstudy.planner.cycle_weights import complete_weights, weight_index
from hevstudy.schemas.limits import too_much
from hevstudy.schemas.load import build_study, set_path
from hevstudy.schemas.study import Study


@dataclass(frozen=True)
class Job:
    """One solve: ``study`` is the resolved study (sweep values applied), ``params`` what varies."""

    id: str
    name: str
    method: str
    params: dict[str, Any]
    study: Study
    base_dir: Path
    scenario: str | None = None


def _range_values(
    path: str, spec: Any, file: str | None, where: str = "sweep", max_values: int | None = None
) -> list[Any]:
    if isinstance(spec, list):
        if not spec:
            raise ConfigError("empty list of values", file=file, path=f"{where}.grid.{path}")
        return spec
    if isinstance(spec, dict) and set(spec) == {"start", "stop", "num"}:
        try:
            num = int(spec["num"])
            start, stop = float(spec["start"]), float(spec["stop"])
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(
                "expected numbers for start, stop and an integer num",
                file=file,
                path=f"{where}.grid.{path}",
            ) from None
        if num < 1:
            raise ConfigError("num must be >= 1", file=file, path=f"{where}.grid.{path}")
        if max_values is not None and num > max_values:
            raise too_much(
                "the number of values",
                num,
                "jobs",
                max_values,
                file=file,
                path=f"{where}.grid.{path}.num",
            )
        return [round(float(v), 12) for v in np.linspace(start, stop, num)]
    raise ConfigError(
        "expected a list of values or {start, stop, num}", file=file, path=f"{where}.grid.{path}"
    )


#: labels that do not change what is solved: editing them must not make jobs run again
_LABEL_KEYS = {"source", "description"}


def _content(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _content(v) for k, v in obj.items() if k not in _LABEL_KEYS}
    if isinstance(obj, list):
        return [_content(v) for v in obj]
    return obj


def job_id(data: dict[str, Any], method: str, inputs_digest: str = "") -> str:
    """Deterministic id from the job's content: the resolved study and method, without the
    sweep that produced it, the study name and the descriptive ``source``/``description`` texts;
    ``inputs_digest`` stands for files the study reads (a cycle CSV), so editing them re-runs."""
    body = _content({k: v for k, v in data.items() if k not in ("sweep", "name")})
    text = json.dumps(
        {"study": body, "method": method, "files": inputs_digest}, sort_keys=True, default=str
    )
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def inputs_digest(study: Study, base_dir: Path | None) -> str:
    """Hash of the files a study reads (its cycle CSVs), empty when it reads none."""
    specs = [study.cycle] if study.cycle is not None else list(study.cycles or [])
    digests = [_file_digest(s.file, base_dir) for s in specs if s.file is not None]
    return "+".join(digests) if len(digests) != 1 else digests[0]


def _file_digest(file: str, base_dir: Path | None) -> str:
    p = Path(file)
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    try:
        return hashlib.sha256(
            read_regular_file(p, max_bytes=MAX_CYCLE_FILE_BYTES, what="a cycle file")
        ).hexdigest()[:16]
    except ConfigError:
        return ""  # reading the cycle reports what is wrong with the file


def _label(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def expand(
    data: dict[str, Any], *, file: str | None = None, base_dir: Path | None = None
) -> list[Job]:
    """Expand a study dict's sweep into validated jobs (scenarios x grid x methods).

    A list of sweeps gives the jobs of each, joined in order (duplicates dropped).
    """
    base = build_study(data, file=file, base_dir=base_dir)
    sweeps = base.sweep if isinstance(base.sweep, list) else [base.sweep]
    check_job_count(base, file)
    jobs: list[Job] = []
    seen: set[str] = set()
    for i, sweep in enumerate(sweeps):
        where = f"sweep[{i}]" if isinstance(base.sweep, list) else "sweep"
        for job in _expand_one(data, base, sweep, where, file, base_dir):
            if job.id not in seen:
                seen.add(job.id)
                jobs.append(job)
    return jobs


def check_job_count(base: Study, file: str | None) -> int:
    """The number of jobs the study's sweeps ask for (duplicates counted), counted without
    building them; ConfigError naming the sweep when it exceeds ``limits.jobs``."""
    limit = base.limits.jobs
    sweeps = base.sweep if isinstance(base.sweep, list) else [base.sweep]
    total = 0
    for i, sweep in enumerate(sweeps):
        where = f"sweep[{i}]" if isinstance(base.sweep, list) else "sweep"
        lengths = [
            len(_range_values(p, v, file, where, max_values=limit)) for p, v in sweep.grid.items()
        ]
        if sweep.combine == "zip":
            combos = max(lengths) if lengths else 1
        else:
            combos = math.prod(lengths)
        total += max(len(sweep.scenarios), 1) * combos * max(len(sweep.methods), 1)
        if total > limit:
            raise too_much("the number of jobs", total, "jobs", limit, file=file, path=where)
    return total


def _set(data: dict[str, Any], path: str, value: Any, file: str | None, at: str) -> dict[str, Any]:
    """``set_path`` with its error naming the study file and the sweep part that gave the path."""
    try:
        return set_path(data, path, value)
    except ConfigError as exc:
        raise ConfigError(exc.detail, file=file, path=at, hint=exc.hint) from None


def _expand_one(data, base: Study, sweep, where: str, file, base_dir) -> list[Job]:
    scenarios: list[tuple[str | None, dict[str, Any]]] = [
        (name, dict(over)) for name, over in sweep.scenarios.items()
    ] or [(None, {})]
    paths = list(sweep.grid)
    value_lists = [_range_values(p, sweep.grid[p], file, where) for p in paths]
    if sweep.combine == "zip" and value_lists:
        lengths = {len(v) for v in value_lists}
        if len(lengths) > 1:
            raise ConfigError(
                "zipped lists must have equal lengths", file=file, path=f"{where}.grid"
            )
        combos = list(zip(*value_lists))
    else:
        combos = list(itertools.product(*value_lists))
    methods = list(sweep.methods) or [base.method]
    jobs: list[Job] = []
    for (scen, overrides), combo, method in itertools.product(scenarios, combos, methods):
        resolved = data
        params: dict[str, Any] = {}
        at = f"{where}.scenarios.{scen}" if scen else where
        for path, value in overrides.items():
            resolved = _set(resolved, path, value, file, at)
            params[path] = value
        for path, value in zip(paths, combo):
            resolved = _set(resolved, path, value, file, f"{where}.grid")
            params[path] = value
        # weights of cycles: the ones this job sets stay, the others fill up to 1
        resolved = complete_weights(resolved, list(params))
        resolved = set_path(resolved, "method", method)
        if len(methods) > 1:
            params["method"] = method
        try:
            study = build_study(resolved, file=file, base_dir=base_dir)
        except ConfigError as exc:
            raise ConfigError(f"in {at}: {exc.detail}", file=file, path=exc.path) from None
        parts = [scen] if scen else []
        parts += [
            f"{p if weight_index(p) is not None else p.split('.')[-1]}={_label(v)}"
            for p, v in zip(paths, combo)
        ]
        if len(methods) > 1:
            parts.append(method)
        name = "/".join(parts) or base.name
        digest = inputs_digest(study, base_dir)
        jobs.append(
            Job(
                job_id(resolved, method, digest),
                name,
                method,
                params,
                study,
                base_dir or Path.cwd(),
                scen,
            )
        )
    return jobs
