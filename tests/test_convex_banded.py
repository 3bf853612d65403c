"""The banded interior-point solver (hevstudy.convex.ipm_banded) against Clarabel.

Both solve the same conic data: cvxpy's Clarabel form of the tool's own model of a small
study. The reference is Clarabel with the tool's tolerances (feasibility 1e-8, gap 1e-7,
``convex.solve.BASE_SETTINGS``); the banded solver stops at the same tolerances, so the two
optima agree to about the gap: 1e-6 of the objective is asserted.
"""

from __future__ import annotations

from pathlib import Path

import clarabel
import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as sp

from hevstudy.convex.build import build
from hevstudy.convex.ipm_banded import solve_conic
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.powertrain.schedule import engine_on_by_threshold
from hevstudy.schemas.load import load_study

STUDIES = Path(__file__).parent / "data" / "studies"


def _conic_data(study: str, overrides: list[str]):
    spec = load_study(STUDIES / study, overrides)
    cycle = mission_cycle(spec, STUDIES)
    problem, _ = study_problem(spec, cycle)
    on = engine_on_by_threshold(problem.demand.baseline_power_w, 10e3)
    m = build(problem, on)
    assert m.cvx is not None
    data, _, _ = m.cvx.get_problem_data(cp.CLARABEL)
    return data


def _clarabel(data):
    d = data["dims"]
    cones = []
    if d.zero:
        cones.append(clarabel.ZeroConeT(d.zero))
    if d.nonneg:
        cones.append(clarabel.NonnegativeConeT(d.nonneg))
    cones += [clarabel.SecondOrderConeT(k) for k in d.soc]
    st = clarabel.DefaultSettings()
    st.verbose = False
    # the tool's settings (convex.solve: BASE_SETTINGS and the gap of _solve_settings)
    st.tol_feas, st.tol_gap_abs, st.tol_gap_rel = 1e-8, 1e-7, 1e-7
    P = sp.triu(data["P"]).tocsc()
    sol = clarabel.DefaultSolver(P, data["c"], data["A"].tocsc(), data["b"], cones, st).solve()
    return sol


@pytest.mark.slow  # numba compiles the kernels on first use (25 s, measured), then 1 s each
@pytest.mark.parametrize(
    ("study", "status"),
    [
        ("series_min.yaml", "optimal"),
        # the sized plug-in battery: the objective within 3e-8 of Clarabel's, but the dual
        # residual stalls at about 2e-6 (the tolerance is 1e-8): Clarabel's reduced
        # tolerances only (measured, docs/benchmarks.md "Convex: a banded interior-point path")
        ("series_plugin_min.yaml", "optimal_inaccurate"),
    ],
)
def test_banded_optimum_equals_clarabel(study, status):
    data = _conic_data(study, [])
    d = data["dims"]
    assert d.exp == 0 and not d.psd  # LP + second-order cones only
    ref = _clarabel(data)
    assert str(ref.status) == "Solved"
    r = solve_conic(data["P"], data["c"], data["A"], data["b"], d.zero, d.nonneg, d.soc)
    assert r.status == status
    # objectives of the conic data (cvxpy's constant offset left out on both sides)
    assert r.objective == pytest.approx(ref.obj_val, rel=1e-6, abs=1e-7)
    # the answer is feasible to the tolerance it claims
    res = data["A"] @ r.x + r.s - data["b"]
    assert np.abs(res).max() <= 1e-8 * max(1.0, np.abs(data["b"]).max() + np.abs(r.x).max())


def test_cones_that_do_not_cover_the_rows_are_refused():
    # an exponential cone's rows are not counted by (zero, nonneg, soc): refused, not solved
    A = sp.csc_matrix(np.eye(3))
    with pytest.raises(ValueError, match="exponential"):
        solve_conic(None, np.ones(3), A, np.ones(3), 0, 0, [])
