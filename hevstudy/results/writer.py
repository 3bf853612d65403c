"""Atomic file writers of the output folder: trajectory CSVs and JSON files."""

from __future__ import annotations

import contextlib
import csv
import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from hevstudy.results.solution import jsonable


def write_trajectories(path: Path, trajectories: dict[str, np.ndarray]) -> None:
    """One CSV with a column per trajectory (equal lengths; shorter ones padded with blanks)."""
    if not trajectories:
        return
    cols = list(trajectories)
    arrays = [np.asarray(trajectories[c]).ravel() for c in cols]
    n = max(a.size for a in arrays)
    tmp = path.with_suffix(f".csv.{os.getpid()}.tmp")  # unique: two runs never share a temp file
    # formatted a column at a time (a csv.writer row per sample took 1.1 s for 83,042 x 19
    # cells); the same text as the csv module writes: no value needs quoting; rows end in \n (LF)
    columns = [_column(a, n) for a in arrays]
    try:
        with tmp.open("w", newline="") as fh:
            csv.writer(fh, lineterminator="\n").writerow(cols)
            fh.write("".join(",".join(row) + "\n" for row in zip(*columns)))
        os.replace(tmp, path)
    finally:
        _discard(tmp)


def _discard(tmp: Path) -> None:
    """Remove a temporary file left by a failed write (a full disk must not leave 0-byte files)."""
    with contextlib.suppress(OSError):
        tmp.unlink(missing_ok=True)


#: a multi-cycle Solution's trajectory columns are ``<cycle>/<column>`` (powertrain.multicycle)
CYCLE_COLUMN_SEP = "/"


def split_cycle_trajectories(
    trajectories: dict[str, np.ndarray],
) -> dict[str, dict[str, np.ndarray]] | None:
    """``<cycle>/<column>`` columns grouped by cycle, in order; None for one cycle's columns."""
    if not trajectories or not all(CYCLE_COLUMN_SEP in k for k in trajectories):
        return None
    out: dict[str, dict[str, np.ndarray]] = {}
    for key, arr in trajectories.items():
        cycle, col = key.split(CYCLE_COLUMN_SEP, 1)
        out.setdefault(cycle, {})[col] = arr
    return out


def cycle_file_part(name: str) -> str:
    """A cycle's name as it appears in a file name (letters, digits, ``._-``; others ``_``)."""
    return re.sub(r"[^A-Za-z0-9._-]", "_", name) or "cycle"


def _column(a: np.ndarray, n: int) -> list[str]:
    """A column's cells: ``%.10g``, booleans as 1/0, blanks below a shorter column."""
    if a.dtype == np.bool_:
        cells = ["1" if v else "0" for v in a.tolist()]
    else:
        cells = [f"{v:.10g}" for v in a.astype(float).tolist()]
    return cells + [""] * (n - len(cells))


def write_json_atomic(path: Path, obj: Any) -> None:
    """Write JSON via a temporary file and rename, so a kill never leaves half a file."""
    tmp = path.with_suffix(f"{path.suffix}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(jsonable(obj), indent=2) + "\n")
        os.replace(tmp, path)
    finally:
        _discard(tmp)
