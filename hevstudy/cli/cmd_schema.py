"""``hevstudy schema``: the JSON schema of a study file."""

from __future__ import annotations

from hevstudy.cli.output import JsonOption, print_json
from hevstudy.schemas.study import Study


def schema(as_json: JsonOption = True) -> None:
    """Print the JSON schema of a study file (every field with its unit); always JSON."""
    print_json(Study.model_json_schema())
