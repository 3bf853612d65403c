"""Regressions found by a review of the leaner convex model and the standstill merge.

Each test names the bug it guards against (all four failed before their fixes) and the hand
reasoning behind the expected value.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cvxpy as cp
import numpy as np
import pytest

from hevstudy.cycles import Cycle, coarsen_standstill

from test_convex_small import battery_and_charger_problem, lossless_motor

DATA = Path(__file__).parent / "data" / "studies"


def test_clarabel_solver_error_without_refinement_is_retried_with_refinement(monkeypatch):
    """solve_model (solve.py:70-74) runs Clarabel without iterative refinement first and is
    meant to solve again *with* it whenever the first run is short of "optimal". But Clarabel's
    NumericalError / InsufficientProgress map to cvxpy's SOLVER_ERROR, which cvxpy raises as
    SolverError; ``_run`` turns that into SolverFailure at once, so the re-solve with
    refinement never happens (before the change refinement was on from the start, so such a
    problem could solve). In ``solve_convex`` a SolverFailure silently drops that threshold.

    Here the first (no-refinement) solve is made to fail the way Clarabel does; the hand
    problem itself solves fine with refinement, so the expected status is "optimal".
    """
    from hevstudy.convex.build import build
    from hevstudy.convex.solve import solve_model

    p = battery_and_charger_problem()
    m = build(p, np.zeros(p.demand.n, bool))
    real_solve = m.cvx.solve
    calls = []

    def solve(*args, **kwargs):
        calls.append(kwargs.get("iterative_refinement_enable"))
        if kwargs.get("iterative_refinement_enable") is False:
            raise cp.error.SolverError("Solver 'CLARABEL' failed. Try another solver.")
        return real_solve(*args, **kwargs)

    monkeypatch.setattr(m.cvx, "solve", solve)
    status = solve_model(m, "clarabel")
    assert calls == [False, True]
    assert status == "optimal"


def test_merged_standstill_steps_are_at_most_max_dt():
    """coarsen_standstill promises steps "of at most max_dt_s" (ops.py:421, docs/cycles.md,
    schema description). Hand case: a 20 s standstill of 1 s steps (samples 1..20 at v = 0,
    neighbours 0 and 21 moving) and max_dt_s = 2.5. The implementation keeps the first sample
    at or after each multiple of 2.5 s from the run start t = 1: t = 4 (3.0 s after 1), 6, 9,
    11, ... so the merged steps alternate 3 s and 2 s: 3 s > 2.5 s. Keeping the last sample at
    or before each multiple would honour the bound.
    """
    n = 22
    v = np.array([5.0] + [0.0] * 20 + [5.0])
    c = Cycle(
        name="x",
        time_s=np.arange(n, dtype=float),
        speed_mps=v,
        grade=np.zeros(n),
        stop=v == 0,
        charging=np.zeros(n, bool),
    )
    out = coarsen_standstill(c, 2.5)
    assert out.distance_m == pytest.approx(c.distance_m)
    assert float(np.diff(out.time_s).max()) <= 2.5


def test_performance_segment_keeps_the_cycle_step_after_merging():
    """mission_cycle (powertrain/mission.py:105-110) merges the standstills *before* it appends
    the performance run, whose step is ``median(diff(cycle.time_s))``. With NEDC x 2 (2 x 1179
    steps of 1 s) and a 7,200 s parking of 1 s steps merged at 2 s, the merged cycle has 3,600
    steps of 2 s against 2,358 of 1 s, so the median is 2 s and the acceleration run is sampled
    at 2 s: 14 steps instead of the 28 it has without the merge (measured). The merge of the
    standstill must not change how the performance requirement is discretised.
    """
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study

    base = [
        "cycle.name=nedc",
        "cycle.repeat=2",
        "cycle.parking=[{at_s: 1180, duration_s: 7200, charging: false, dt_s: 1}]",
        "performance={accel_speed_kmh: [0, 100], accel_mps2: [2.0, 2.0], top_speed_kmh: 100}",
    ]

    def perf_steps(overrides):
        c = mission_cycle(load_study(DATA / "series_min.yaml", overrides), DATA)
        return np.diff(c.time_s[c.meta["performance_start_index"] :])

    plain = perf_steps(base)
    merged = perf_steps(base + ["cycle.standstill_max_dt_s=2"])
    assert merged.size == plain.size
    assert merged == pytest.approx(plain)


def test_osqp_cuts_do_not_report_optimal_before_converging():
    """Pre-existing (not introduced by the change), on the cuts path it touches:
    ``_solve_cuts`` (solve.py:91-136) returns the last QP's status when ``max_rounds`` runs out,
    so an unconverged outer approximation is reported "optimal". Measured on the city bus
    (2 stops, fixed battery with constant OCV, engine always on): 60 rounds end with cut
    violation 6.6e-5 > tol 1e-7 and a total of 39.20 EUR/100 km, status "optimal", where
    Clarabel gives 37.13 (the old code: 50.89, also "optimal"). The same mechanism at small
    scale: one round on a lossy-motor version of the hand problem leaves the tangent cuts
    violated, and the status must then not be "optimal".
    """
    from hevstudy.convex.build import build
    from hevstudy.convex.solve import _solve_cuts

    p = battery_and_charger_problem()
    mot = lossless_motor(p.demand.n)
    mot = dataclasses.replace(mot, loss_a2_per_w=np.full(p.demand.n, 1e-5))
    p = dataclasses.replace(p, motor=mot)
    m = build(p, np.zeros(p.demand.n, bool), quad_mode="cuts")
    status = _solve_cuts(m, False, max_rounds=1)
    worst = 0.0
    for q in m.quads:
        P = np.asarray(q["P"].value, float)
        T = np.asarray(q["T"].value, float)
        ref = np.maximum(q["coef"] * q["p_ref"] ** 2, 1e-9)
        worst = max(worst, float(np.max((q["coef"] * P * P - T) / ref)))
    assert worst > 1e-7  # the cuts are not converged after one round
    assert status != "optimal"
