"""``convex+dp``'s ``dp_check`` when the DP prices engine starts and the convex does not
(issue 25's loose end): the flag names the start penalties, the check carries their total, and
the gap compares the operational costs, which leave the penalties out on both sides."""

from __future__ import annotations

from pathlib import Path

import pytest

from hevstudy.planner.execute import method_entry
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.schemas.load import load_study

STUDIES = Path(__file__).parent / "data" / "studies"
#: a coarse DP grid (the test's speed): 51 SOC x 11 EGU points on the NEDC
GRID = ["method=convex+dp", "solver.soc_points=51", "solver.control_points=11"]


def _check(extra: list[str]):
    st = load_study(STUDIES / "series_min.yaml", GRID + extra)
    cycle = mission_cycle(st, STUDIES)
    sol = method_entry("convex+dp").solve(st, cycle, None)
    return st, cycle, sol, sol.extra["dp_check"]


@pytest.fixture(scope="module")
def with_penalty():
    return _check(["components.egu.start_penalty_g=2"])


def test_the_flag_blames_the_start_penalties(with_penalty):
    _st, _c, sol, check = with_penalty
    assert check["status"] == "optimal" and check["flagged"]
    assert "start (and shift) penalties the convex does not price" in check["flag"]
    assert "the grid or a model difference" not in check["flag"]
    assert "dp_check: " + check["flag"] in sol.message


def test_the_check_carries_the_penalty_total(with_penalty):
    st, cycle, _sol, check = with_penalty
    # by hand: starts x 2 g x fuel price per gram (EUR/L over g/L) per 100 km of the NEDC
    eur_per_g = st.prices.fuel_eur_per_l / (st.prices.fuel_density_kg_per_l * 1e3)
    want = check["engine_starts"] * 2.0 * eur_per_g * 1e5 / cycle.distance_m
    assert check["engine_starts"] >= 1
    assert check["penalty_eur_per_100km"] == pytest.approx(want, rel=1e-9)
    assert f"{want:.3g} EUR/100 km" in check["flag"]


def test_the_gap_leaves_the_penalties_out(with_penalty):
    # relative_gap compares operational costs (fuel + electricity, no penalty) on both sides
    _st, _c, sol, check = with_penalty
    c_op = sol.costs_eur_per_100km["operational"]
    d_op = check["costs_eur_per_100km"]["operational"]
    assert check["relative_gap"] == pytest.approx((c_op - d_op) / c_op, rel=1e-12)


def test_without_a_penalty_the_record_has_none():
    _st, _c, _sol, check = _check([])
    assert "penalty_eur_per_100km" not in check or check["penalty_eur_per_100km"] == 0
    if check["flagged"]:
        assert "start (and shift) penalties" not in check["flag"]
