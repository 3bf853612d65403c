"""Reading a results folder: the files its records name."""

from __future__ import annotations

from typing import Any


def record_trajectory_files(rec: dict[str, Any]) -> list[str]:
    """The trajectory files a record names, relative to the output folder: its
    ``trajectory_file``, the values of ``trajectory_files`` (a study with ``cycles:``) and each
    ``cycles`` entry's ``trajectory_file``; entries that are not text are left out."""
    out: list[str] = []
    if isinstance(rec.get("trajectory_file"), str):
        out.append(rec["trajectory_file"])
    files = rec.get("trajectory_files")
    if isinstance(files, dict):
        out += [f for f in files.values() if isinstance(f, str)]
    for entry in rec.get("cycles") or []:
        if isinstance(entry, dict) and isinstance(entry.get("trajectory_file"), str):
            out.append(entry["trajectory_file"])
    return list(dict.fromkeys(out))
