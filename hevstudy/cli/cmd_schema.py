"""``hevstudy schema``: the JSON schema of a study file, accepting what the loader accepts."""

from __future__ import annotations

import copy
from typing import Any

from hevstudy.cli.output import JsonOption, print_json

#: a grid entry: a non-empty list of values or a linear range (planner.jobs._range_values)
_GRID_VALUES: dict[str, Any] = {
    "anyOf": [
        {"type": "array", "minItems": 1, "description": "The values, in order."},
        {
            "type": "object",
            "properties": {
                "start": {"type": "number"},
                "stop": {"type": "number"},
                "num": {"type": "integer", "minimum": 1},
            },
            "required": ["start", "stop", "num"],
            "additionalProperties": False,
            "description": "num values from start to stop (linear, both included).",
        },
    ]
}
_EXTENDS: dict[str, Any] = {
    "type": "string",
    "minLength": 1,
    "description": "Path of a study file (relative to this one) this file adds to: its own "
    "keys are merged over that study's (mappings key by key, lists and values replaced), so "
    "every field may be left out here.",
}


def _partial(node: Any) -> Any:
    """The schema with nothing required: what a file that ``extends`` another may hold (its
    fields are merged over the other's, so any of them may be missing, even a component's
    ``type``). Unknown fields stay errors."""
    if isinstance(node, dict):
        out = {}
        for key, value in node.items():
            if key in ("required", "discriminator"):
                continue
            if key == "oneOf":  # a partial component can match several variants
                key = "anyOf"
            if key == "$ref" and isinstance(value, str) and value.startswith("#/$defs/"):
                value = f"{value}Partial"
            out[key] = _partial(value)
        return out
    if isinstance(node, list):
        return [_partial(v) for v in node]
    return node


def study_json_schema() -> dict[str, Any]:
    """The JSON schema of a study file (draft 2020-12).

    The loader accepts two kinds of file: a whole study (``topology``, ``vehicle``, ... are
    required), and one that ``extends`` another and may hold any part of one. The schema says
    so: its top level allows every field with nothing required, and a file without ``extends``
    must also be a whole ``Study`` (``$defs/StudyFull``). ``sweep`` is one sweep or a non-empty
    list of them; a grid entry is a list of values or ``{start, stop, num}``.
    """
    from hevstudy.schemas.study import Study

    full = Study.model_json_schema()
    defs = full.pop("$defs", {})
    sweep = defs.get("Sweep", {}).get("properties", {}).get("grid")
    if isinstance(sweep, dict):
        sweep["additionalProperties"] = copy.deepcopy(_GRID_VALUES)
    partial_defs = {f"{name}Partial": _partial(d) for name, d in defs.items()}
    top = _partial(full)
    top["properties"] = {"extends": _EXTENDS, **top.get("properties", {})}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        **top,
        "title": "Study",
        "if": {"required": ["extends"]},
        "else": {"$ref": "#/$defs/StudyFull"},
        "$defs": {**defs, **partial_defs, "StudyFull": full},
    }


def schema(as_json: JsonOption = True) -> None:
    """Print the JSON schema of a study file (every field with its unit); always JSON."""
    print_json(study_json_schema())
