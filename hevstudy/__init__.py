"""hevstudy: design studies of hybrid and plug-in hybrid electric vehicles.

Convex simultaneous sizing and energy management (Egardt et al. 2014) and dynamic programming
(DPM-style) energy management, driven by YAML study files. From Python (docs/api.md):
``hevstudy.load_study``, ``hevstudy.run``, ``hevstudy.open_results``; imported on first use, so
``import hevstudy`` loads no solver.
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"
__all__ = ["__version__", "load_study", "open_results", "run"]


def __getattr__(name: str) -> Any:
    if name in ("load_study", "run", "open_results", "Results", "LoadedStudy"):
        from hevstudy import api

        return getattr(api, name)
    raise AttributeError(f"module 'hevstudy' has no attribute {name!r}")
