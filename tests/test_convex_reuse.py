"""Compiled-structure reuse: jobs that differ only in prices share the compiled cvxpy problem
and give exactly the answers of a fresh build."""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import pytest

from hevstudy.convex import solve as S
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study

DATA = Path(__file__).parent / "data" / "studies"


@pytest.fixture(scope="module")
def problem():
    study = load_study(DATA / "series_min.yaml")
    return study_problem(study, mission_cycle(study, DATA))[0]


def _sweep(problem, reuse):
    out = []
    for fuel, weight in [(1.2, 1.0), (1.6, 0.5), (2.0, 2.0)]:
        q = replace(
            problem,
            economy=replace(
                problem.economy, fuel_price_eur_per_l=fuel, component_cost_weight=weight
            ),
        )
        out.append(S.solve_convex(q, thresholds_w=[10e3], reuse=reuse))
    return out


def test_reuse_gives_the_same_answers_and_hits_the_cache(problem):
    S.clear_compiled_cache()
    fresh = _sweep(problem, reuse=False)
    assert len(S._COMPILED) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a non-DPP problem would warn on every re-solve
        reused = _sweep(problem, reuse=True)
    assert len(S._COMPILED) == 1  # one structure: one compiled problem for three jobs
    for a, b in zip(fresh, reused):
        assert b.costs_eur_per_100km["total"] == pytest.approx(
            a.costs_eur_per_100km["total"], rel=1e-7
        )
        assert b.fuel_l_per_100km == pytest.approx(a.fuel_l_per_100km, rel=1e-6)
    # the price change shows in the reported costs (not the cached model's first prices)
    assert (
        reused[2].costs_eur_per_100km["operational"] > reused[0].costs_eur_per_100km["operational"]
    )


def test_structure_key_ignores_prices_only(problem):
    on = problem.demand.baseline_power_w > 10e3
    k = S.structure_key(problem, on, "clarabel", 1e-3)
    cheaper = replace(problem, economy=replace(problem.economy, electricity_price_eur_per_kwh=0.01))
    assert S.structure_key(cheaper, on, "clarabel", 1e-3) == k
    heavier = replace(
        problem, demand=replace(problem.demand, mass_fixed_kg=problem.demand.mass_fixed_kg + 1)
    )
    assert S.structure_key(heavier, on, "clarabel", 1e-3) != k
    assert S.structure_key(problem, ~on, "clarabel", 1e-3) != k
