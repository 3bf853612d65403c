"""Smaller findings of issue 22, each through the real CLI: a flag that was silently ignored,
a DP message that did not tell the truth, errors that did not name the study file, and numba's
cache inside the package folder."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.test_hostile_inputs import ROOT, assert_bad_input


def write_study(tmp_path: Path, data: dict, name: str = "study.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


# -------------------------------------------------------------------------------------------
# solver.rule_based: only series_racing has a baseline; elsewhere it was ignored silently
# -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("study", "sets", "fragment"),
    [
        ("tests/data/studies/series_min.yaml", ["method=dp"], "the series DP"),
        ("tests/data/studies/series_min.yaml", [], "method convex"),
        ("configs/phev_parallel.yaml", ["method=dp"], "the parallel DP"),
        ("configs/p2_hev_nedc_dp.yaml", [], "the p2 DP"),
    ],
)
def test_rule_based_without_a_baseline_is_refused(cli, study, sets, fragment):
    args = [a for s in [*sets, "solver.rule_based=true"] for a in ("--set", s)]
    code, out, err = cli("validate", ROOT / study, *args)
    assert_bad_input(code, out, err, ROOT / study, "solver.rule_based", fragment, "series_racing")


def test_rule_based_stays_valid_where_there_is_a_baseline(cli):
    code, _, err = cli("validate", ROOT / "configs" / "series_racing_dp.yaml")
    assert code == 0, err
