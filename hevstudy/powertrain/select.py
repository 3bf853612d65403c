"""Small helpers shared by the adapters from a Study to a solver's problem."""

from __future__ import annotations

from typing import Any

import numpy as np

from hevstudy.errors import ConfigError
from hevstudy.schemas.study import Study

RPM = 2.0 * np.pi / 60.0  # rad/s per rpm

#: component types carried by the vehicle (a charger stands at the depot or the wall)
ON_BOARD = ("engine", "electric_machine", "egu", "battery", "supercapacitor")


def one_of_type(
    study: Study, *types: str, required: bool = True
) -> tuple[str, Any] | tuple[None, None]:
    """(name, component) of the single component of one of ``types``; ConfigError if several
    (or none, when ``required``)."""
    found = study.of_type(*types)
    if len(found) > 1:
        raise ConfigError(
            f"this topology takes one component of type {'/'.join(types)}, found {', '.join(found)}",
            path="components",
        )
    if not found:
        if required:
            raise ConfigError(f"needs a component of type {'/'.join(types)}", path="components")
        return None, None
    return next(iter(found.items()))
