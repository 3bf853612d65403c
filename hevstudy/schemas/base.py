"""Base class and small shared field types of the study-file schemas."""

from __future__ import annotations

import types
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from annotated_types import GroupedMetadata
from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    JsonValue,
    model_validator,
)


class Model(BaseModel):
    """Frozen, strict-keys base of every schema: unknown keys are errors, instances immutable,
    and a boolean is no number: ``mass_kg: true`` is refused, not read as 1 (pydantic's lax mode
    takes true for 1 and false for 0 in a number field, a list of numbers included)."""

    model_config = ConfigDict(
        frozen=True, extra="forbid", populate_by_name=False, allow_inf_nan=False
    )

    @model_validator(mode="before")
    @classmethod
    def _no_boolean_numbers(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        for name, value in data.items():
            field = cls.model_fields.get(name) if isinstance(name, str) else None
            if (
                isinstance(value, (bool, list))
                and field is not None
                and _bool_for_number(value, field.annotation)
            ):
                raise ValueError(
                    f"{name}: true/false where a number is expected (a boolean is not "
                    "read as 1 or 0)"
                )
        return data


@dataclass(frozen=True)
class Range(GroupedMetadata):
    """A number within physical plausibility bounds [lo, hi] (``(lo, hi]`` with ``open_lo``).

    Used as ``Annotated[float, Range(0, 3, "m")]`` (or ``Annotated[int, ...]``). Where a wrong
    unit or order of magnitude is the likely typo (a heating value in kJ/kg, an efficiency in
    percent, a radius in mm), the error names the expected range. The bounds are wide: they
    catch typos, not unusual designs; every shipped study lies well inside them. The JSON schema
    carries the bounds (``minimum``/``exclusiveMinimum``, ``maximum``).
    """

    lo: float
    hi: float
    unit: str = ""
    open_lo: bool = False

    def __iter__(self) -> Iterator[object]:
        left = "(" if self.open_lo else "["
        text = f"{left}{self.lo:g}, {self.hi:g}]" + (f" {self.unit}" if self.unit else "")
        lo, hi, open_lo = self.lo, self.hi, self.open_lo

        def check(v: float) -> float:
            if v > hi or v < lo or (open_lo and v == lo):
                raise ValueError(
                    f"expected a value in {text} (a wrong unit or order of magnitude?)"
                )
            return v

        extra: dict[str, JsonValue] = (
            {"exclusiveMinimum": lo, "maximum": hi} if open_lo else {"minimum": lo, "maximum": hi}
        )
        yield AfterValidator(check)
        yield Field(json_schema_extra=extra)


def _takes_bool(tp: Any) -> bool:
    """True when a field of type ``tp`` accepts a boolean as itself (bool, Any, a Literal of
    one, a union with one of them), or the type is one this check does not look into."""
    origin = get_origin(tp)
    if tp is bool or tp is Any:
        return True
    if origin is Annotated:
        return _takes_bool(get_args(tp)[0])
    if origin in (Union, types.UnionType):
        return any(_takes_bool(a) for a in get_args(tp))
    if origin is Literal:
        return any(isinstance(a, bool) for a in get_args(tp))
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return False  # a mapping: pydantic reports a boolean there itself
    return tp not in (int, float) and origin is not list


def _list_item_types(tp: Any) -> list[Any]:
    """The item types of the ``list[...]`` arms of ``tp``."""
    origin = get_origin(tp)
    if origin is Annotated:
        return _list_item_types(get_args(tp)[0])
    if origin in (Union, types.UnionType):
        return [t for a in get_args(tp) for t in _list_item_types(a)]
    if origin is list:
        return list(get_args(tp)[:1])
    return []


def _bool_for_number(value: Any, tp: Any) -> bool:
    """True when ``value`` is a boolean, or a list holding one, and ``tp`` takes numbers there."""
    if isinstance(value, bool):
        return not _takes_bool(tp)
    items = _list_item_types(tp)
    return bool(items) and any(
        isinstance(v, bool) and not any(_takes_bool(t) for t in items) for v in value
    )


PositiveFloat = Annotated[float, Field(gt=0)]
NonNegFloat = Annotated[float, Field(ge=0)]
Fraction = Annotated[float, Field(ge=0, le=1)]


class ScaleRange(Model):
    """A free size scale: the optimiser chooses the scale factor within [min, max] [-]."""

    min: Annotated[float, Range(0, 1000)] = Field(description="Lowest allowed scale factor [-].")
    max: Annotated[float, Range(0, 1000, open_lo=True)] = Field(
        description="Highest allowed scale factor [-]."
    )

    @model_validator(mode="after")
    def _ordered(self) -> ScaleRange:
        if self.min > self.max:
            raise ValueError(f"min ({self.min}) must not exceed max ({self.max})")
        return self


Scale = Annotated[
    Annotated[float, Range(0, 1000, open_lo=True)] | ScaleRange,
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
