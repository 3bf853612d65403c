"""The JSON schema of `hevstudy schema` accepts what the loader accepts (issue 14): `extends`
files, list-form sweeps, {start, stop, num} ranges; and still flags typos and missing fields."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from hevstudy.cli.cmd_schema import study_json_schema
from hevstudy.schemas.load import load_study

jsonschema = pytest.importorskip("jsonschema")
ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "configs").glob("*.yaml")) + [
    ROOT / "tests" / "data" / "studies" / "series_min.yaml"
]


@pytest.fixture(scope="module")
def validator():
    schema = study_json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _errors(validator, data):
    return [e.message for e in validator.iter_errors(data)]


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_study_is_valid_for_loader_and_schema(validator, path):
    load_study(path)  # the loader accepts it ...
    assert _errors(validator, yaml.safe_load(path.read_text())) == []  # ... and so does the schema


def test_extends_file_may_be_partial_but_not_misspelt(validator):
    sweep = yaml.safe_load((ROOT / "configs" / "phev_parallel_sweep.yaml").read_text())
    assert "extends" in sweep and "vehicle" not in sweep and isinstance(sweep["sweep"], list)
    assert (
        _errors(validator, {"extends": "base.yaml", "components": {"battery": {"scale": 2}}}) == []
    )
    assert _errors(validator, {"extends": "base.yaml", "sweepp": {}})
    assert _errors(validator, {"extends": "base.yaml", "components": {"battery": {"scael": 2}}})


def test_a_whole_study_still_needs_its_fields(validator):
    base = yaml.safe_load((ROOT / "configs" / "phev_parallel.yaml").read_text())
    del base["vehicle"]
    assert _errors(validator, base) == ["'vehicle' is a required property"]


@pytest.mark.parametrize(
    ("sweep", "ok"),
    [
        ({"grid": {"components.battery.scale": [1.0, 2.0]}}, True),
        ({"grid": {"components.battery.scale": {"start": 1, "stop": 2, "num": 3}}}, True),
        ([{"grid": {"prices.fuel_eur_per_l": [1.5]}}, {"methods": ["convex", "dp"]}], True),
        ({"scenarios": {"cheap": {"prices.fuel_eur_per_l": 1.0}}, "combine": "zip"}, True),
        ({"grid": {"components.battery.scale": {"start": 1, "stop": 2}}}, False),
        ({"grid": {"components.battery.scale": []}}, False),
        ([], False),
        ({"combine": "outer"}, False),
    ],
)
def test_sweep_forms(validator, sweep, ok):
    base = yaml.safe_load((ROOT / "configs" / "phev_parallel.yaml").read_text())
    base["sweep"] = sweep
    assert (_errors(validator, base) == []) is ok
