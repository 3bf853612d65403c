"""The hand-written vectorised rotated cone ``T >= c P^2 / D`` against numpy (convex.md)."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hevstudy.convex.build import Model, quad_over_lin_epigraph


def _model() -> Model:
    no_problem = None
    return Model(
        problem=no_problem,
        engine_on=np.zeros(0, bool),  # type: ignore[arg-type]
        quad_mode="cone",
    )


@pytest.mark.parametrize("p_ref", [None, np.array([100.0, 1.0])])
def test_two_element_cone_equals_numpy(p_ref):
    # 2 elements, P and D fixed by equality constraints, minimise sum(T):
    # T_i = c_i P_i^2 / D_i = [2 * 9 / 4, 0.5 * 16 / 0.5] = [4.5, 16.0]
    c = np.array([2.0, 0.5])
    P0 = np.array([3.0, -4.0])
    D0 = np.array([4.0, 0.5])
    m = _model()
    P = cp.Variable(2)
    D = cp.Variable(2)
    T = cp.Variable(2)
    quad_over_lin_epigraph(m, "x", T, c, P, D, p_ref=p_ref)
    prob = cp.Problem(cp.Minimize(cp.sum(T)), m.constraints + [P == P0, D == D0])
    prob.solve(solver=cp.CLARABEL)
    assert np.allclose(T.value, c * P0**2 / D0, rtol=1e-7)
    assert np.allclose(T.value, [4.5, 16.0], rtol=1e-7)


def test_cone_pairs_the_right_entries_with_a_scalar_size():
    # A scalar denominator s broadcast over elements: T_i >= c P_i^2 / s, s = 2 fixed,
    # P = [1, 2]: T = [0.5, 2.0] (the geo_mean(axis=0) pitfall of convex.md pairs entries wrongly;
    # the cone here must not).
    m = _model()
    P = cp.Variable(2)
    s = cp.Variable()
    T = cp.Variable(2)
    quad_over_lin_epigraph(m, "x", T, np.ones(2), P, s)
    prob = cp.Problem(cp.Minimize(cp.sum(T)), m.constraints + [P == [1.0, 2.0], s == 2.0])
    prob.solve(solver=cp.CLARABEL)
    assert np.allclose(T.value, [0.5, 2.0], rtol=1e-7)


def test_perspective_with_scalar_size_is_quad_over_lin():
    # sum_k a2_k P_k^2 / s = quad_over_lin(sqrt(a2) * P, s): a2 = [1, 4], P = [1, 1], s = 2 -> 2.5
    a2 = np.array([1.0, 4.0])
    P = np.array([1.0, 1.0])
    assert cp.quad_over_lin(np.sqrt(a2) * P, 2.0).value == pytest.approx(2.5)
