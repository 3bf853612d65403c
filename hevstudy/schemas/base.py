"""Base class and small shared field types of the study-file schemas."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, model_validator


class Model(BaseModel):
    """Frozen, strict-keys base of every schema: unknown keys are errors, instances immutable."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=False, allow_inf_nan=False)


PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]


class ScaleRange(Model):
    """A free size scale: the optimiser chooses the scale factor within [min, max] [-]."""

    min: NonNegFloat = Field(description="Lowest allowed scale factor [-].")
    max: PositiveFloat = Field(description="Highest allowed scale factor [-].")

    @model_validator(mode="after")
    def _ordered(self) -> "ScaleRange":
        if self.min > self.max:
            raise ValueError(f"min ({self.min}) must not exceed max ({self.max})")
        return self


Scale = Annotated[
    float | ScaleRange,
    Field(
        description=(
            "Size scale factor s of the component relative to its nominal data [-]: a number "
            "fixes it, {min, max} leaves it to the optimiser (convex method only)."
        )
    ),
]


def scale_bounds(scale: float | ScaleRange) -> tuple[float, float]:
    """(lower, upper) bounds of a scale field; equal bounds mean a fixed size [-]."""
    if isinstance(scale, ScaleRange):
        return float(scale.min), float(scale.max)
    return float(scale), float(scale)


def check_increasing(name: str, values: list[float]) -> None:
    """Raise ValueError unless ``values`` is strictly increasing."""
    if any(b <= a for a, b in zip(values, values[1:])):
        raise ValueError(f"{name} must be strictly increasing")


def check_same_length(**lists: list) -> None:
    """Raise ValueError unless all given lists have the same length."""
    lengths = {k: len(v) for k, v in lists.items()}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k} has {n}" for k, n in lengths.items())
        raise ValueError(f"lists must have equal lengths: {desc}")
