"""The shipped standard cycles: where the folder is, which names exist, and loading by name or path.

The folder is looked up, in this order:

1. ``$HEVSTUDY_CYCLES_DIR`` when set (an error if it is not a directory);
2. ``cycles/`` next to the package's parent directory (a repo checkout or an editable install);
3. ``hevstudy/cycles/data/`` inside the installed package (package data, for wheels);
4. ``<sys.prefix>/share/hevstudy/cycles`` (a setuptools ``data-files`` install).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from hevstudy.cycles.core import Cycle
from hevstudy.cycles.io import read_cycle_csv
from hevstudy.errors import ConfigError

ENV_VAR = "HEVSTUDY_CYCLES_DIR"

#: Other spellings accepted by ``load_cycle``; keys are lower case without separators.
ALIASES = {
    "wltc1": "wltc_class1",
    "wltc2": "wltc_class2",
    "wltc3a": "wltc_class3a",
    "wltc3b": "wltc_class3b",
    "wltc": "wltc_class3b",
    "ftp": "ftp75",
    "longhaul": "long_haul",
    "longhauldrivecycle": "long_haul",
}

_PKG = Path(__file__).resolve().parent


def _candidates() -> list[Path]:
    return [
        _PKG.parent.parent / "cycles",
        _PKG / "data",
        Path(sys.prefix) / "share" / "hevstudy" / "cycles",
    ]


def cycles_dir() -> Path:
    """The folder holding the shipped cycle CSVs (see the module docstring for the search order)."""
    env = os.environ.get(ENV_VAR)
    if env:
        d = Path(env).expanduser()
        try:
            is_dir = d.is_dir()
        except (OSError, ValueError) as exc:  # a name too long, a NUL
            raise ConfigError(
                f"not a usable folder name ({getattr(exc, 'strerror', None) or exc})",
                file=env[:200],
                path=ENV_VAR,
                hint=f"unset {ENV_VAR} or point it at a folder of cycle CSVs",
            ) from None
        if not is_dir:
            raise ConfigError(
                "not a directory",
                file=env,
                path=ENV_VAR,
                hint=f"unset {ENV_VAR} or point it at a folder of cycle CSVs",
            )
        return d
    for d in _candidates():
        # udds.csv is a marker: a stray folder called "cycles" must not be mistaken for ours.
        if (d / "udds.csv").is_file():
            return d
    raise ConfigError(
        "the shipped cycles folder was not found",
        path="cycles",
        hint=f"set {ENV_VAR} to the repo's cycles/ folder; looked in "
        + ", ".join(str(d) for d in _candidates()),
    )


def _key(name: str) -> str:
    return "".join(ch for ch in name.lower() if ch.isalnum())


def list_cycles() -> list[str]:
    """Names of the cycles in the cycles folder (file stems, sorted)."""
    return sorted(p.stem for p in cycles_dir().glob("*.csv"))


def cycle_path(name: str) -> Path:
    """Path of the shipped cycle ``name`` (case, ``-``/``_`` and aliases forgiven)."""
    d = cycles_dir()
    by_key = {_key(p.stem): p for p in d.glob("*.csv")}
    k = _key(name)
    k = _key(ALIASES.get(k, k))
    if k in by_key:
        return by_key[k]
    raise ConfigError(
        f"unknown cycle {name!r}",
        path="cycle",
        hint="give a CSV path or one of: " + ", ".join(sorted(p.stem for p in by_key.values())),
    )


def load_cycle(name_or_path: str | os.PathLike, **cleaning: Any) -> Cycle:
    """Load a cycle by shipped name (``"wltc_class3b"``, ``"udds"``...) or from a CSV path.

    A string is taken as a path when it names an existing file, ends in ``.csv`` or contains a
    path separator; otherwise as a shipped name. ``cleaning`` holds ``read_cycle_csv``'s
    keywords (``clip_negative_speed_mps``, ``smooth_speed_s``, ``smooth_altitude_m``).
    """
    if isinstance(name_or_path, os.PathLike):
        return read_cycle_csv(name_or_path, **cleaning)
    return read_cycle_csv(cycle_file(str(name_or_path)), **cleaning)


def cycle_file(name_or_path: str) -> Path:
    """The CSV ``load_cycle`` reads for ``name_or_path``: the path itself when it names an
    existing file, ends in ``.csv`` or contains a path separator, else the shipped cycle of
    that name (``cycle_path``). ConfigError for an empty or unknown name."""
    s = name_or_path
    if not s.strip():
        raise ConfigError("empty cycle name", path="cycle", hint="give a cycle name or a CSV path")
    p = Path(s).expanduser()
    if p.exists() or s.lower().endswith(".csv") or os.sep in s or "/" in s:
        return p
    return cycle_path(s)
