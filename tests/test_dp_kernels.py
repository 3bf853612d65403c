"""The numba kernels against the plain-numpy implementation of the same algorithm."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hevstudy.dp import Modes, StageTables, as_callback, solve, solve_numpy

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "dpm_parallel_hev_jn1015.yaml"


def dpm_prefix(n_stages: int, n_soc: int, n_u: int, modes: int = 1):
    """DPM's example (configs/dpm_parallel_hev_jn1015.yaml) as the parallel model DP builds it
    (``dp.from_study.prepare``), cut to its first stages. Its two modes are the engine off and
    on; ``modes=1`` puts both modes' columns side by side in one mode (the engine state a free
    choice per stage), ``modes=2`` keeps them and prices a start at 1e-3 EUR."""
    from hevstudy.api import load_study
    from hevstudy.dp.from_study import prepare
    from hevstudy.powertrain.mission import mission_cycle

    loaded = load_study(CONFIG, [f"solver.soc_points={n_soc}", f"solver.control_points={n_u}"])
    problem = prepare(loaded.study, mission_cycle(loaded.study, loaded.base_dir)).problem
    t = problem.tables
    assert problem.modes.names == ("g1|off", "g1|on")  # gears: schedule, one gear mode
    sl = slice(0, n_stages)
    drive, cost, reason, u = t.drive[sl], t.cost[sl], t.reason[sl], t.u
    if modes == 1:
        drive, cost, reason = (a.reshape(a.shape[0], 1, -1) for a in (drive, cost, reason))
        u = np.arange(drive.shape[2], dtype=float)
        m = Modes()
    else:
        m = Modes.free(("off", "on"), np.array([[0, 1e-3], [0, 0]]))
    tables = StageTables(
        drive=drive, cost=cost, reason=reason, dt_s=t.dt_s[sl], u=u, reason_names=t.reason_names
    )
    return replace(problem, tables=tables, modes=m, mode0=0)


@pytest.mark.parametrize("method", ["line", "penalty"])
@pytest.mark.parametrize("modes", [1, 2])
def test_kernel_matches_numpy(method, modes):
    # first 150 s of JN1015 (two accelerations), 31 SOC x 11 motor powers (61 columns with the
    # battery-limit and brake columns); final window around x0. Costs in EUR; the penalty is
    # the parallel formulation's penalty_eur (1e4)
    problem = dpm_prefix(150, 31, 11, modes)
    window = (0.54, 0.56)
    fast = solve(problem, window, method=method, grid_mode="fixed", penalty=1e4)
    ref = solve_numpy(as_callback(problem), window, method=method, penalty=1e4)
    np.testing.assert_allclose(fast.x, ref.x, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(fast.u_index, ref.u_index)
    np.testing.assert_array_equal(fast.mode, ref.mode)
    # the kernel interpolates with (x - x0)/h - i, numpy with (x - x_a)/(x_b - x_a): rounding
    # differs in the last bits, and near the penalty (1e4 EUR) that is ~1e-12 EUR per stage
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
    # float32 keeps ~7 digits of a cost-to-go of well under 1 EUR (300 s of a 120 g cycle):
    # far below a micro-euro
    assert f32.total_cost == pytest.approx(ref.total_cost, abs=1e-6)
    assert fwd.total_cost == pytest.approx(ref.total_cost, abs=1e-6)
    assert fwd.evals < ref.evals
