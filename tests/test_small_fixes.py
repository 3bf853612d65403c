"""Smaller findings of issue 22, each through the real CLI: a flag that was silently ignored,
a DP message that did not tell the truth, errors that did not name the study file, and numba's
cache inside the package folder."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from tests.test_hostile_inputs import GOOD, ROOT, assert_bad_input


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


# -------------------------------------------------------------------------------------------
# a DP that ends below its start (the top grid step) says so and corrects its fuel
# -------------------------------------------------------------------------------------------


def test_dp_below_its_start_says_so_and_corrects_the_fuel(cli, tmp_path):
    import json

    d = copy.deepcopy(GOOD)
    d["method"] = "dp"
    # a start at the top of the window (soc_max 0.8): on 31 SOC points the final window is the
    # top grid step [0.78, 0.8] (step 0.6 / 30), and the DP ends inside it, below 0.8
    d["components"]["battery"]["soc_initial"] = 0.8
    d["solver"] = {"soc_points": 31, "control_points": 11}
    d["prices"] = {"fuel_eur_per_l": 1.6}
    p = write_study(tmp_path, d)
    code, _, err = cli("run", p, "--out", tmp_path / "out")
    assert code == 0, err
    job = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    final = job["final_soc_battery"]
    assert 0.78 - 1e-9 <= final < 0.8
    assert job["final_shortfall_soc"] == pytest.approx(0.8 - final)
    # main said "ends at or above it" and reported only the fuel burnt
    assert "ends at or above it" not in job["message"]
    assert f"it ends at SOC {final:.4g}" in job["message"]
    assert "below its start 0.8" in job["message"]
    assert job["terminal"] in job["message"]
    # no charger: the shortfall is bought back at fuel's price (the EGU's best fuel per stored
    # joule), so its cost over the fuel price is its equivalent fuel [L], per 100 km
    extra_l = job["final_shortfall_eur"] / 1.6 * 1e5 / job["distance_m"]
    assert extra_l > 0
    assert job["fuel_l_per_100km_soc_corrected"] == pytest.approx(
        job["fuel_l_per_100km"] + extra_l, rel=1e-12
    )
