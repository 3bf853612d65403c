"""Reuse across the solves of a sweep (issue 27, item 3): what one threshold search learns about
its programs, the order jobs reach a worker in, and that neither moves a figure."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from tests.test_hostile_inputs import run_cli

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "studies"


def _records(folder: Path) -> dict[str, dict]:
    return {r["name"]: r for r in json.loads((folder / "results.json").read_text())["jobs"]}


def _phev_wltc1_problem():
    """configs/phev_parallel.yaml on one WLTC class 1 without parking, as the convex solver
    takes it."""
    from hevstudy.convex.from_study import prepare
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study

    study = load_study(
        ROOT / "configs" / "phev_parallel.yaml",
        ["cycle.name=wltc_class1", "cycle.repeat=1", "cycle.parking=[]"],
    )
    return prepare(study, mission_cycle(study, ROOT / "configs"))


class _Holder:
    """A solved program as ``solve_model`` and ``_solve_settings`` take it (``.cvx``)."""

    def __init__(self, problem):
        self.cvx = problem


def _one_big_cone(seed: int, n: int = 50):
    """A small sizing-like program whose quadratic fuel term is one ``quad_over_lin`` over
    every interval: an engine power x >= 0 under a size s, a motor y with a loss cone per
    interval. Its plain Clarabel solve ends "optimal_inaccurate" where the refined one reaches
    "optimal" (seeds 0-3 at n = 50, 400 and 2000, measured while writing this test): the
    pattern of the tool's engine fuel term before it got a cone per interval
    (``convex.build.fuel_quadratic_kwh``)."""
    import cvxpy as cp
    import numpy as np

    rng = np.random.default_rng(seed)
    d = rng.uniform(0, 30, n)
    x, y, L, s = cp.Variable(n), cp.Variable(n), cp.Variable(n), cp.Variable()
    w = rng.uniform(0.01, 0.05, n) * 1e-2
    cons = [x + y >= d, x >= 0, x <= 60 * s, s >= 0.3, s <= 2, y <= 35, y >= -35]
    cons.append(cp.SOC(L + 1, cp.vstack([2 * 0.03 * y, L - 1]), axis=0))
    objective = (
        cp.quad_over_lin(cp.multiply(w, x), s) + 1.5e-3 * cp.sum(x) + 0.043 * s + 1e-3 * cp.sum(L)
    )
    return cp.Problem(cp.Minimize(objective), cons)


def test_search_starts_refined_once_a_plain_solve_fell_short():
    from hevstudy.convex.solve import SolveMemory, _solve_settings

    memory = SolveMemory()
    first, second = _Holder(_one_big_cone(0)), _Holder(_one_big_cone(1))
    # the first program: a plain solve short of optimal, then the refined one; the next starts
    # refined: one solve
    assert _solve_settings(first, "clarabel", False, None, memory) == "optimal"
    assert memory.runs == 2 and not memory.plain_first
    assert _solve_settings(second, "clarabel", False, None, memory) == "optimal"
    assert memory.runs == 3
    # the cold reference: every solve refined from the start (a study's own option), the same
    # programs solved by the same algorithm from scratch, agree to the last digits (1e-9, as
    # store.MERGE_REL_TOL)
    for held, seed in ((first, 0), (second, 1)):
        ref = _Holder(_one_big_cone(seed))
        _solve_settings(ref, "clarabel", False, {"iterative_refinement_enable": True})
        assert held.cvx.value == pytest.approx(ref.cvx.value, rel=1e-9)


def test_the_phev_schedules_are_optimal_without_refinement():
    """With a cone per on-interval for the engine's fuel quadratic, each schedule of the
    parallel PHEV is one plain Clarabel solve (before: a plain solve short of optimal on the
    first schedule, then every schedule refined at about twice the cost per iteration;
    docs/benchmarks.md, "Sweeps"), and its cost is as close to a 1e-10 solve as the refined
    solve's at the tool's tolerances (tol_gap_rel 1e-7, convex.solve): measured while writing
    this test, 8 kW: 2.0e-6 (plain) and 3.3e-6 (refined) above it, 5 kW: 1.9e-6 and 1.3e-6."""
    from hevstudy.convex.solve import clear_compiled_cache, solve_convex

    prob = _phev_wltc1_problem()

    def curve(options):
        clear_compiled_cache()
        sol = solve_convex(prob, thresholds_w=[5e3, 8e3], refine=False, solver_options=options)
        return sol, {r["threshold_kw"]: r for r in sol.extra["threshold_curve"]}

    sol, rows = curve(None)
    assert [(rows[t]["status"], rows[t]["solver_runs"]) for t in (5.0, 8.0)] == [("optimal", 1)] * 2
    tight = {"iterative_refinement_enable": True}
    tight.update(tol_gap_rel=1e-10, tol_gap_abs=1e-10, tol_feas=1e-10)
    ref, ref_rows = curve(tight)
    assert sol.extra["threshold_kw"] == ref.extra["threshold_kw"]
    for t, r in ref_rows.items():
        assert rows[t]["cost_eur_per_100km"] == pytest.approx(r["cost_eur_per_100km"], rel=5e-6)


def _just_short_problem():
    """configs/phev_parallel.yaml on WLTC 1 without current limits: with the engine by the
    rule on the performance run too, its 8 kW schedule is 0.00 kWh short (found in review)."""
    from hevstudy.convex.from_study import prepare
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study

    study = load_study(
        ROOT / "configs" / "phev_parallel.yaml",
        [
            "cycle.name=wltc_class1",
            "cycle.repeat=1",
            "cycle.parking=[]",
            "components.battery.max_discharge_current_a=null",
            "components.battery.max_charge_current_a=null",
        ],
    )
    return prepare(study, mission_cycle(study, ROOT / "configs"))


def test_a_schedule_just_short_of_feasible_is_diagnosed_not_a_solver_failure():
    """With the fuel's cones per interval Clarabel stops with a solver error there (plain and
    refined); one cone over them (``solve.solve_or_single_fuel_cone``) reports "infeasible",
    so the user gets the diagnosis, as before the cones per interval (2026-12-25), for one
    cycle and for a joint program of several."""
    from hevstudy.convex.multicycle import solve_cycles
    from hevstudy.convex.solve import clear_compiled_cache, solve_convex
    from hevstudy.errors import InfeasibleDesign

    prob = _just_short_problem()
    clear_compiled_cache()
    with pytest.raises(InfeasibleDesign, match="electric supply"):
        solve_convex(prob, thresholds_w=[8e3], refine=False, performance_engine="rule")
    with pytest.raises(InfeasibleDesign, match="cycle 'a' .*electric supply"):
        solve_cycles(
            [prob, prob],
            [0.5, 0.5],
            ["a", "b"],
            thresholds_w=[8e3],
            refine=False,
            performance_engine="rule",
        )


def _price_sweep(tmp_path: Path) -> Path:
    """series_min.yaml at one threshold, two fuel-price scenarios x two fixed battery sizes:
    plan order interleaves the two structures (a/1, a/1.5, b/1, b/1.5)."""
    data = yaml.safe_load((DATA / "series_min.yaml").read_text())
    data["name"] = "price-reuse"
    data["solver"] = {"engine_on_thresholds_kw": [10]}
    data["sweep"] = {
        "scenarios": {"a": {}, "b": {"prices.fuel_eur_per_l": 2.1}},
        "grid": {"components.battery.scale": [1.0, 1.5]},
    }
    f = tmp_path / "price_reuse.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


def test_jobs_differing_in_a_price_reach_a_worker_together(tmp_path):
    from hevstudy.planner.executors import dispatch_order
    from hevstudy.planner.run import plan_jobs

    jobs = plan_jobs(_price_sweep(tmp_path), None)
    assert [j.name for j in jobs] == ["a/scale=1", "a/scale=1.5", "b/scale=1", "b/scale=1.5"]
    # same battery size (same program structure) next to each other, plan order otherwise
    order = [j.name for j in dispatch_order(jobs)]
    assert order == ["a/scale=1", "b/scale=1", "a/scale=1.5", "b/scale=1.5"]


def test_reused_price_jobs_equal_cold_solves_to_the_merge_tolerance(tmp_path):
    study = _price_sweep(tmp_path)
    # one process: the b jobs reuse the a jobs' compiled programs (new Parameter values)
    code, _out, err = run_cli("run", study, "--out", tmp_path / "warm", "-q", "-j", "1")
    assert code == 0, err
    warm = _records(tmp_path / "warm")
    for name in ("b/scale=1", "b/scale=1.5"):
        # the same job alone in a fresh process (cold: built and canonicalised for itself)
        out = tmp_path / f"cold-{name.replace('/', '-')}"
        code, _out, err = run_cli("run", study, "--out", out, "-q", "--only", name)
        assert code == 0, err
        cold = _records(out)[name]
        for key in ("operational", "component", "total"):
            # store.MERGE_REL_TOL (1e-9): a merge takes the two for one result
            assert warm[name]["costs_eur_per_100km"][key] == pytest.approx(
                cold["costs_eur_per_100km"][key], rel=1e-9
            )
        assert warm[name]["fuel_l_per_100km"] == pytest.approx(cold["fuel_l_per_100km"], rel=1e-9)
    # the price moved the answer (the reuse did not hand back the a job's figures)
    assert warm["b/scale=1"]["costs_eur_per_100km"]["total"] != pytest.approx(
        warm["a/scale=1"]["costs_eur_per_100km"]["total"], rel=1e-3
    )


def test_osqp_cut_loop_compiles_its_program_once_and_lands_where_it_did():
    import numpy as np

    from hevstudy.convex.solve import CUT_SLOTS, solve_fixed_schedule
    from tests.test_convex_small import battery_and_charger_problem

    p = battery_and_charger_problem()
    off = np.zeros(p.demand.n, bool)
    m, status, _ = solve_fixed_schedule(p, off, solver="osqp")
    assert status == "optimal"
    # 7 starting tangents and the latest CUT_SLOTS - 7 iterates: one program of the base rows
    # and CUT_SLOTS cuts per loss, also when the rounds outnumber the slots (the loop rebuilt
    # cvxpy's problem in every one of its 26 rounds before, then doubled the slots as the cuts
    # outgrew them)
    assert m.expr["cut_rounds"] > CUT_SLOTS - 7
    assert len(m.cvx.constraints) == len(m.constraints) + CUT_SLOTS * len(m.quads)
    # the optimum of the SOCP itself (Clarabel, the reference path) to the solvers' tolerance,
    # as tests/test_convex_small.py::test_solver_backends_agree_on_the_qp_subcase asks of the
    # cut loop
    ref, ref_status, _ = solve_fixed_schedule(p, off, solver="clarabel")
    assert ref_status == "optimal"
    assert float(m.cvx.value) == pytest.approx(float(ref.cvx.value), rel=1e-6)
