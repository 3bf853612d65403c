"""Sweeps over the weights of ``cycles:``: the weights a job sets are kept, the others scaled so
that all still sum to 1 (docs/study-format.md, "Several cycles")."""

from __future__ import annotations

import copy
import math
from typing import Any

from hevstudy.errors import ConfigError
from hevstudy.schemas.load import split_path


def weight_index(path: str) -> int | None:
    """The cycle index of a ``cycles[i].weight`` field path, else None."""
    try:
        parts = split_path(path)
    except ConfigError:
        return None
    ok = len(parts) == 3 and parts[0] == "cycles" and parts[2] == "weight"
    return parts[1] if ok and isinstance(parts[1], int) else None


def complete_weights(data: dict[str, Any], set_paths: list[str]) -> dict[str, Any]:
    """``data`` with the weights of ``cycles`` that ``set_paths`` do not set scaled in proportion
    to their given values (equal shares when those are all 0) so that the weights sum to 1.

    With two cycles, sweeping ``cycles[0].weight`` over w sets ``cycles[1].weight`` to 1 - w.
    When the set weights alone exceed 1, or every weight is set, nothing is scaled: the schema
    then reports a sum other than 1 with the field path ``cycles``.
    """
    cycles = data.get("cycles")
    idx = {weight_index(p) for p in set_paths} - {None}
    if not isinstance(cycles, list) or not idx:
        return data
    n = len(cycles)
    if any(not isinstance(c, dict) for c in cycles) or any(
        i is None or not -n <= i < n for i in idx
    ):
        return data  # the schema names what is wrong
    fixed = {i % n for i in idx if i is not None}
    try:
        set_sum = math.fsum(float(cycles[i]["weight"]) for i in fixed)
        rest = [j for j in range(n) if j not in fixed]
        given = [float(cycles[j].get("weight", 0.0)) for j in rest]
    except (TypeError, ValueError, KeyError):
        return data
    left = 1.0 - set_sum
    if not rest or left < -1e-12:
        return data
    out = copy.deepcopy(data)
    base = math.fsum(given)
    for j, g in zip(rest, given):
        out["cycles"][j]["weight"] = max(left, 0.0) * (g / base if base > 0 else 1.0 / len(rest))
    return out
