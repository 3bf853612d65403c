"""An error in a ``--set`` value names the study it overrides as well as the override."""

from __future__ import annotations

from pathlib import Path

import pytest

MIN = Path(__file__).resolve().parent / "data" / "studies" / "series_min.yaml"


@pytest.mark.parametrize(
    ("override", "field"),
    [
        # the three non-finite parameters of issue 22: on 60a53d4 the message began "--set: ..."
        ("prices.fuel_lhv_mj_per_kg=.inf", "prices.fuel_lhv_mj_per_kg"),
        ("prices.fuel_lhv_mj_per_kg=.nan", "prices.fuel_lhv_mj_per_kg"),
        ("components.egu.loss.c1=[.nan]", "components.egu.loss.c1[0]"),
        ("a..b=1", "a..b"),
        ("nothing-to-set", "nothing-to-set"),
    ],
)
def test_set_error_names_the_study_and_the_field(cli, override, field):
    code, out, err = cli("validate", str(MIN), "--set", override)
    assert code == 2, err
    assert str(MIN) in err
    assert field in err
    assert "Traceback" not in out + err
