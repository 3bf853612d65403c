"""The complete examples in docs/study-format.md are valid study files."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import yaml

from hevstudy.schemas.load import build_study

DOC = Path(__file__).resolve().parent.parent / "docs" / "study-format.md"
BLOCKS = [
    b for b in re.findall(r"```yaml\n(.*?)```", DOC.read_text(), re.S) if b.startswith("name:")
]


def test_doc_has_one_example_per_topology():
    topologies = sorted(yaml.safe_load(b)["topology"] for b in BLOCKS)
    assert topologies == ["parallel", "series"]


@pytest.mark.parametrize("block", BLOCKS, ids=lambda b: b.split("\n", 1)[0])
def test_doc_examples_validate(block):
    study = build_study(yaml.safe_load(block), file="docs/study-format.md")
    assert study.name
