"""The backward pass's block kernel (``kernels._stage_blocks`` / ``block_best``) gives the
same bits as the per-state kernel (``kernels.best_per_mode``) on one stage.

The cases push every path of the block kernel: the shifted lookup (same grid step), the cells
more than one off the base shift (an OCV that changes steeply with the state, so the shift
drifts along a block: the scalar pass), the states whose next state is off the grid (the
middle state included), the additive transition, several blocks (threads), and a next grid of
another step (no shift: the cell pass and the scalar lookup).
"""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.dp import kernels as K

N_X = 201
N_U = 41
N_M = 2
PENALTY = 1e6
# dt / Q [1/A]: 60 kW moves the state by 15 cells at 200 V and 7.5 at 400 V
DTQ = 2e-4


def _tables(kind: int, seed: int, zero_power: bool = False):
    """One stage, two modes, table-masked controls, compressed as ``kernels.backward`` does;
    ``zero_power``: the middle battery power set to 0 (next state = state: a run of two
    cells, tests/test_dp_speed_kernels.py)."""
    rng = np.random.default_rng(seed)
    if kind == K.KIND_BATTERY:
        drive = np.sort(rng.uniform(-60e3, 60e3, N_U))  # battery power [W]
        if zero_power:
            drive[N_U // 2] = 0.0
    else:
        drive = np.sort(rng.uniform(-0.08, 0.08, N_U))  # state change [state unit]
    drive = np.stack([drive, drive[::-1] * 0.5])[None]  # (1 stage, 2 modes, N_U)
    cost = rng.uniform(0.0, 3.0, drive.shape)
    reason = (rng.uniform(size=drive.shape) < 0.15).astype(np.int8)  # table-masked controls
    drive_c = np.empty_like(drive)
    cost_c = np.empty_like(cost)
    n_feasible = np.zeros((1, N_M), np.int64)
    for m in range(N_M):
        ok = np.flatnonzero(reason[0, m] == 0)
        drive_c[0, m, : ok.size] = drive[0, m, ok]
        cost_c[0, m, : ok.size] = cost[0, m, ok]
        n_feasible[0, m] = ok.size
    return drive_c, cost_c, reason, n_feasible


def _battery():
    # a steep OCV (200 -> 400 V over the state range): the cell shift of a large power
    # changes by several cells along a block, so the scalar pass is needed
    bp = np.array([0.0, 0.5, 1.0])
    return bp, np.array([200.0, 300.0, 400.0]), np.full(3, 0.2), np.array([0.25, 0.25, 0.3])


def _lines(k, grids, lines):
    """(lo, hi, J at lo, J at hi) of the next stage: its grid's ends without lines."""
    gx0, gh = grids
    if lines is None:
        return gx0[k + 1], gx0[k + 1] + (N_X - 1) * gh[k + 1], np.zeros(N_M), np.zeros(N_M)
    return lines


def _reference(k, a, b, kind, tabs, bat, grids, jnext, allowed, switch, lines=None):
    drive_c, cost_c, reason, n_feasible = tabs
    bp, voc_bp, rd_bp, rc_bp = bat
    gx0, gh = grids
    x_min, h = gx0[k], gh[k]
    x_max = x_min + (N_X - 1) * h
    J = np.full((N_M, N_X), PENALTY)
    out = np.empty(N_M)
    buf = np.empty(N_U)
    ibuf = np.empty(N_U, np.int64)
    lo_n, hi_n, jl, jh = _lines(k, grids, lines)
    for i in range(a, b + 1):
        x = gx0[k] + i * gh[k]
        voc, rd, rc = K.battery_terms(x, bp, voc_bp, rd_bp, rc_bp)
        K.best_per_mode(
            k, x, voc, rd, rc, kind, drive_c, cost_c, reason, DTQ, 0.95, 400.0, 300.0,
            x_min, x_max, h, N_X, jnext, jl, jh, lo_n, hi_n, lines is not None, PENALTY, out,
            gx0[k + 1], gh[k + 1], buf, ibuf, n_feasible, lines is None,
        )  # fmt: skip
        for m in range(N_M):
            v = PENALTY
            for mp in range(N_M):
                if allowed[m, mp] and switch[m, mp] + out[mp] < v:
                    v = switch[m, mp] + out[mp]
            J[m, i] = min(v, PENALTY)
    return J


def _blocks(k, a, b, kind, tabs, bat, grids, jnext, allowed, switch, n_threads, lines=None):
    drive_c, cost_c, _, n_feasible = tabs
    bp, voc_bp, rd_bp, rc_bp = bat
    gx0, gh = grids
    x_min, h = gx0[k], gh[k]
    J = np.empty((2, N_M, N_X))
    lo_n, hi_n, jl, jh = _lines(k, grids, lines)
    terms = np.empty((7, N_X))
    K.state_terms(gx0[k], gh[k], N_X, bp, voc_bp, rd_bp, rc_bp, 0.95, terms)
    K._stage_blocks(
        k, a, b, kind, drive_c, cost_c, n_feasible, DTQ, terms,
        400.0, 300.0, x_min, x_min + (N_X - 1) * h, h, N_X, allowed, switch, lo_n, hi_n,
        lines is not None, PENALTY, gx0, gh, jnext.copy(), np.zeros((N_M, 3 * N_X)), J,
        n_threads, lines is None, jl, jh,
    )  # fmt: skip
    return J[k]


@pytest.mark.parametrize("kind", [K.KIND_BATTERY, K.KIND_ADDITIVE])
@pytest.mark.parametrize("same_step", [True, False])
@pytest.mark.parametrize("n_threads", [1, 3])
def test_block_kernel_is_bit_identical_to_the_per_state_kernel(kind, same_step, n_threads):
    rng = np.random.default_rng(7)
    tabs = _tables(kind, seed=3)
    bat = _battery()
    # this stage's grid [0.1, 0.9]; the next one the same step moved by 0.3 steps, or spanning
    # [0.15, 0.85] (another step)
    h = 0.8 / (N_X - 1)
    gx0 = np.array([0.1, 0.1 + 0.3 * h if same_step else 0.15])
    gh = np.array([h, h if same_step else 0.7 / (N_X - 1)])
    # a cost-to-go with a penalty plateau on the low side (as the penalty method makes)
    jnext = np.cumsum(rng.uniform(-1.0, 1.0, (N_M, N_X)), axis=1) + 50.0
    jnext[:, :30] = PENALTY
    allowed = np.array([[True, True], [False, True]])
    switch = np.array([[0.0, 0.4], [0.0, 0.0]])
    a, b = 5, N_X - 3  # states outside a..b are not computed (penalty)
    ref = _reference(0, a, b, kind, tabs, bat, (gx0, gh), jnext, allowed, switch)
    new = _blocks(0, a, b, kind, tabs, bat, (gx0, gh), jnext, allowed, switch, n_threads)
    assert np.isfinite(ref).all() and (ref < PENALTY).any()
    np.testing.assert_array_equal(new.view(np.int64), ref.view(np.int64))


def test_block_kernel_where_the_middle_state_has_no_next_state():
    """Only the lowest states of the block can move (a large discharge from the top leaves the
    grid, and the next grid's upper part is cut off): the base shift is found elsewhere."""
    tabs = _tables(K.KIND_ADDITIVE, seed=5)
    drive_c, _, _, n_feasible = tabs
    drive_c[0, :, : n_feasible[0].max()] = 0.6  # every control moves the state up by 0.6
    bat = _battery()
    h = 0.8 / (N_X - 1)
    gx0 = np.array([0.1, 0.1])
    gh = np.array([h, h])
    jnext = np.linspace(10.0, 20.0, N_X)[None].repeat(N_M, 0)
    allowed = np.ones((N_M, N_M), bool)
    switch = np.zeros((N_M, N_M))
    ref = _reference(0, 0, N_X - 1, K.KIND_ADDITIVE, tabs, bat, (gx0, gh), jnext, allowed, switch)
    new = _blocks(0, 0, N_X - 1, K.KIND_ADDITIVE, tabs, bat, (gx0, gh), jnext, allowed, switch, 1)
    assert (ref[:, :10] < PENALTY).all() and (ref[:, -10:] == PENALTY).all()
    np.testing.assert_array_equal(new.view(np.int64), ref.view(np.int64))


@pytest.mark.parametrize("kind", [K.KIND_BATTERY, K.KIND_ADDITIVE])
def test_block_kernel_with_lines_between_two_grid_nodes(kind):
    """Lines closer than a grid step (no node between them, ``line_rows`` False): every next
    state is looked up with the lines, as the per-state kernel's slow path does."""
    tabs = _tables(kind, seed=11)
    bat = _battery()
    h = 0.8 / (N_X - 1)
    gx0 = np.array([0.1, 0.1])
    gh = np.array([h, h])
    rng = np.random.default_rng(2)
    jnext = np.cumsum(rng.uniform(0.0, 1.0, (N_M, N_X)), axis=1)
    lo_n = 0.1 + 100.2 * h  # both lines inside one cell
    hi_n = 0.1 + 100.9 * h
    lines = (lo_n, hi_n, np.array([3.0, 4.0]), np.array([2.0, 5.5]))
    allowed = np.ones((N_M, N_M), bool)
    switch = np.zeros((N_M, N_M))
    args = (0, 0, N_X - 1, kind, tabs, bat, (gx0, gh), jnext, allowed, switch)
    ref = _reference(*args, lines=lines)
    new = _blocks(*args, 2, lines=lines)
    assert (ref < PENALTY).any() and (ref == PENALTY).any()
    np.testing.assert_array_equal(new.view(np.int64), ref.view(np.int64))
