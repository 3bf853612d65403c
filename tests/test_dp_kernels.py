"""The numba kernels against the plain-numpy implementation of the same algorithm."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hevstudy.dp import Modes, StageTables, as_callback, solve, solve_numpy
from hevstudy.dp.formulations.dpm_parallel import DpmParallelParams, build_problem

DATA = Path(__file__).parent / "data"


def dpm_prefix(n_stages: int, n_soc: int, n_u: int, modes: int = 1):
    """DPM's example cut to its first stages (tests/data/dpm_parallel_hev_jn1015.json)."""
    p = DpmParallelParams.from_reference_json(DATA / "dpm_parallel_hev_jn1015.json")
    problem, _ = build_problem(p, n_soc, n_u)
    t = problem.tables
    sl = slice(0, n_stages)
    drive, cost, reason = t.drive[sl], t.cost[sl], t.reason[sl]
    if modes > 1:  # a second mode: same tables, 20 % dearer, entering it costs 1 g
        drive = np.concatenate([drive, drive], axis=1)
        cost = np.concatenate([cost, 1.2 * cost], axis=1)
        reason = np.concatenate([reason, reason], axis=1)
    tables = StageTables(
        drive=drive, cost=cost, reason=reason, dt_s=t.dt_s[sl], u=t.u, reason_names=t.reason_names
    )
    m = Modes() if modes == 1 else Modes.free(("a", "b"), np.array([[0, 1e-3], [0, 0]]))
    return replace(problem, tables=tables, modes=m)


@pytest.mark.parametrize("method", ["line", "penalty"])
@pytest.mark.parametrize("modes", [1, 2])
def test_kernel_matches_numpy(method, modes):
    # first 150 s of JN1015 (two accelerations), 31 x 11 grid; final window around x0
    problem = dpm_prefix(150, 31, 11, modes)
    window = (0.54, 0.56)
    fast = solve(problem, window, method=method, grid_mode="fixed", penalty=1000.0)
    ref = solve_numpy(as_callback(problem), window, method=method, penalty=1000.0)
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.u_index, ref.u_index)
    np.testing.assert_array_equal(fast.mode, ref.mode)
    # the kernel interpolates with (x - x0)/h - i, numpy with (x - x_a)/(x_b - x_a): rounding
    # differs in the last bits, and near the penalty (1000 kg) that is ~1e-13 kg per stage
    assert fast.total_cost == pytest.approx(ref.total_cost, rel=1e-9)
    assert fast.cost_to_go_x0 == pytest.approx(ref.cost_to_go_x0, rel=1e-9)
    if method == "line":
        np.testing.assert_allclose(fast.lines[0], ref.lines[0], atol=1e-12)
        np.testing.assert_allclose(fast.lines[1], ref.lines[1], atol=1e-12)


def test_float32_storage_and_forward_restriction_agree():
    problem = dpm_prefix(300, 61, 21)
    window = (0.54, 0.56)
    ref = solve(problem, window, grid_mode="fixed")
    f32 = solve(problem, window, grid_mode="fixed", store_dtype=np.float32)
    fwd = solve(problem, window, grid_mode="fixed", forward_margin_cells=3)
    # float32 keeps ~7 digits of a cost-to-go of ~0.05 kg: far below a gram
    assert f32.total_cost == pytest.approx(ref.total_cost, abs=1e-6)
    assert fwd.total_cost == pytest.approx(ref.total_cost, abs=1e-6)
    assert fwd.evals < ref.evals
