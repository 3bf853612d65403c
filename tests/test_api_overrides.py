"""The Python API's mapping overrides get the checks ``--set`` gives a value read from text."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import hevstudy
from hevstudy.errors import ConfigError

MIN = Path(__file__).resolve().parent / "data" / "studies" / "series_min.yaml"


@pytest.mark.parametrize(
    ("key", "value", "shown"),
    [
        # both accepted by load_study on 60a53d4: a free text and a sweep's list take anything
        ("description", "a\x00b", "description"),
        ("sweep", {"grid": {"vehicle.mass_kg": [1500, math.nan]}}, "sweep.grid.vehicle.mass_kg[1]"),
    ],
)
def test_mapping_override_is_checked_like_set(key, value, shown):
    with pytest.raises(ConfigError) as info:
        hevstudy.load_study(MIN, {key: value})
    assert shown in str(info.value)


def test_pydantic_still_names_a_non_finite_number():
    with pytest.raises(ConfigError, match="vehicle.mass_kg"):
        hevstudy.load_study(MIN, {"vehicle.mass_kg": math.inf})
