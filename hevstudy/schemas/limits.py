"""Bounds on the work a study asks for, checked before the work starts (``limits:`` section).

Each bound is a field of :class:`Limits` with a default that is far above the shipped studies
and below what would exhaust a workstation; a study that needs more raises the field. The error
names the field that asked for the work, the work it asked for and the limit to raise.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from hevstudy.errors import ConfigError
from hevstudy.schemas.base import Model

#: the default of ``Limits.osqp_intervals`` (also ``convex.solve.solve_convex``'s)
OSQP_INTERVALS = 50


class Limits(Model):
    """Most work one study may ask for; raise a field to allow more."""

    jobs: Annotated[int, Field(ge=1)] = Field(
        default=1000,
        description="Most jobs the sweep may expand to (scenarios x grid x methods, all sweeps) [-].",
    )
    cycle_samples: Annotated[int, Field(ge=2)] = Field(
        default=200_000,
        description=(
            "Most samples of the mission cycle, after repeat, resampling, parking, the charging "
            "period and the performance run (the shipped long_haul cycle has 83,043) [-]."
        ),
    )
    dp_grid_points: Annotated[float, Field(ge=1)] = Field(
        default=1e10,
        description=(
            "Most SOC points x modes x control points x stages of one DP solve: the evaluations "
            "of its backward pass, masked ones included (the paper DP studies need at most "
            "8.0e7; the parallel DP of configs/phev_parallel.yaml 3.3e9, about 20 s) [-]."
        ),
    )
    dp_memory_mb: Annotated[float, Field(gt=0)] = Field(
        default=4000.0,
        description=(
            "Most memory one DP solve may need, estimated as 8 bytes per stored cost-to-go value "
            "(stages x modes x SOC points) plus 128 bytes per stage-table entry (stages x modes x "
            "control points) [MB]."
        ),
    )
    osqp_intervals: Annotated[int, Field(ge=1)] = Field(
        default=OSQP_INTERVALS,
        description=(
            "Most intervals of a convex program solved by backend osqp, whose loop of OSQP "
            "solves with tangent cuts is a cross-check for small problems: measured, 10 "
            "intervals end optimal in 4 s, 30 optimal_inaccurate (8e-5 above Clarabel) in 29 s, "
            "100 still 0.75 % above after 60 rounds and 220 s, NEDC's 914 7.4 % above after "
            "340 s (docs/convex.md) [-]."
        ),
    )


def too_much(
    what: str, need: float, limit_field: str, limit: float, *, file: str | None, path: str | None
) -> ConfigError:
    """The ConfigError for work above a limit: names the field, the need and the limit."""
    return ConfigError(
        f"{what} would be {need:,.0f}, more than limits.{limit_field} = {limit:,.0f}",
        file=file,
        path=path,
        hint=f"set limits.{limit_field} higher to allow it (docs/study-format.md, Limits)",
    )


def check_samples(n: float, limits: Limits, *, file: str | None, path: str) -> None:
    """ConfigError when a mission cycle of ``n`` samples exceeds ``limits.cycle_samples``."""
    if n > limits.cycle_samples:
        raise too_much(
            "the mission cycle's sample count",
            n,
            "cycle_samples",
            limits.cycle_samples,
            file=file,
            path=path,
        )


def dp_memory_mb(n_stages: int, n_modes: int, n_soc: int, n_u: int) -> float:
    """Estimated memory of one DP solve [MB] (see ``Limits.dp_memory_mb``)."""
    return ((n_stages + 1) * n_modes * n_soc * 8.0 + n_stages * n_modes * n_u * 128.0) / 1e6


def check_dp_grid(
    n_stages: int, n_modes: int, n_soc: int, n_u: int, limits: Limits, *, file: str | None
) -> None:
    """ConfigError when one DP solve exceeds ``limits.dp_grid_points`` or ``dp_memory_mb``."""
    points = float(n_stages) * n_modes * n_soc * n_u
    if points > limits.dp_grid_points:
        raise too_much(
            f"the DP grid ({n_soc} SOC points x {n_modes} modes x {n_u} control points x "
            f"{n_stages} stages)",
            points,
            "dp_grid_points",
            limits.dp_grid_points,
            file=file,
            path="solver.soc_points",
        )
    mb = dp_memory_mb(n_stages, n_modes, n_soc, n_u)
    if mb > limits.dp_memory_mb:
        raise too_much(
            f"the DP's estimated memory in MB ({n_soc} SOC points x {n_modes} modes x {n_u} "
            f"control points x {n_stages} stages)",
            mb,
            "dp_memory_mb",
            limits.dp_memory_mb,
            file=file,
            path="solver.soc_points",
        )
