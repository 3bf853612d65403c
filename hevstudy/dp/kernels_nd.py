"""numba kernels of the n-state DP's fast path (``engine_nd.SeparableProblemND``): the backward
stage over a tensor grid of d states whose moves are separable (state i moves with state i
and the control only), with DynaProg's level-set rule. Knows nothing of vehicles.

Per stage the driver turns each state's move table (n_i, n_modes, n_u) into the lower node
index and the weight of the next state's grid cell; the kernel then combines the d cells of
every grid point (2^d corners of the multilinear interpolation) and reduces over modes and
controls in parallel over the grid points.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from hevstudy.dp import kernels as K

LEVEL_TOL = 1e-9
LEVEL_DEAD = 1e30
#: a stored level at or above this marks a dead grid point
LEVEL_DEAD_AT = 1e29
#: rows of state 1 per work item of ``stage_backward_2d_rows``
ROWS_BLOCK = 8
#: the drift of the next temperature's cell offset over a segment of
#: ``_pack_thermal_row`` ((1 - decay) x points [grid steps]) below which it is one cell or the
#: next: a row in one segment when ``(1 - decay) n2`` is below it (1 s stages of the shipped
#: study: 0.09 over 101 points)
SEG_DRIFT = 0.9
#: else segments of a multiple of 8 points drifting below this, the cell picked among three
#: (60 s stages, decay 0.948: 32 points; 4.4-4.9 in place of 5.2-6.1 ns of CPU per evaluation
#: against two cells in segments of 16, one thread, 2026-12-25)
SEG_DRIFT_WIDE = 1.8


@njit(inline="always", fastmath=False)
def _best_of_modes(s, c, i_ok, q_ok, i_lv, q_lv, l_min, allowed, switch, penalty, n_u, Jk, Lk, Pk):
    """State ``s``'s cost-to-go, level and policy per mode from the best control of every next
    mode (column ``c`` of the (n_m, ...) running minima: ``i_ok``/``q_ok`` the least cost
    among controls landing in the final window, ``i_lv``/``q_lv``/``l_min`` the least level
    among the others), with the switching cost of each allowed mode change; a state with
    neither is dead (``penalty``, ``LEVEL_DEAD``). One rule for every backward kernel here."""
    n_m = allowed.shape[0]
    for m in range(n_m):
        best = np.inf
        bi = -1
        lbest = np.inf
        lval = 0.0
        li = -1
        for mp in range(n_m):
            if not allowed[m, mp]:
                continue
            if i_ok[mp, c] >= 0:
                v = switch[m, mp] + q_ok[mp, c]
                if v < best:
                    best = v
                    bi = mp * n_u + i_ok[mp, c]
            if i_lv[mp, c] >= 0 and l_min[mp, c] < lbest:
                lbest = l_min[mp, c]
                lval = switch[m, mp] + q_lv[mp, c]
                li = mp * n_u + i_lv[mp, c]
        if bi >= 0:
            Jk[m, s] = min(best, penalty)
            Lk[m, s] = lbest
            Pk[m, s] = bi
        elif li >= 0:
            Jk[m, s] = min(lval, penalty)
            Lk[m, s] = lbest
            Pk[m, s] = li
        else:
            Jk[m, s] = penalty
            Lk[m, s] = LEVEL_DEAD
            Pk[m, s] = -1


@njit(inline="always", fastmath=False)
def _modes_reduce(m, c, i_ok, q_ok, l_min, allowed, switch, n_u):
    """Mode ``m``'s reduction over the next modes at column ``c`` of the (n_m, ...) running
    minima of the rows kernels: the least cost among controls keeping the windows reachable
    with its switching cost and policy index (``best``, ``bi``; -1: none), the least level and
    its next mode (``lbest``, ``lmp``; -1: none), whose value and control the caller
    recomputes where ``bi`` is -1 (``_least_level_2d``, ``_least_level_pack``)."""
    best = np.inf
    bi = -1
    lbest = np.inf
    lmp = -1
    for mp in range(allowed.shape[0]):
        if not allowed[m, mp]:
            continue
        if i_ok[mp, c] >= 0:
            v = switch[m, mp] + q_ok[mp, c]
            if v < best:
                best = v
                bi = mp * n_u + i_ok[mp, c]
        if l_min[mp, c] < lbest:
            lbest = l_min[mp, c]
            lmp = mp
    return best, bi, lbest, lmp


@njit(inline="always", fastmath=False)
def _keep(vl, val, u, j, q_ok, i_ok, q_lv, l_min, i_lv):
    """Update the running minima at index ``j`` with control ``u`` of level ``vl`` and value
    ``val``: the cheapest value among the controls keeping the windows reachable (level within
    ``LEVEL_TOL``; ``q_ok``, ``i_ok``) and the least level (``l_min``, its value and control
    ``q_lv``, ``i_lv``), the first control on ties. One rule for the per-point kernels."""
    if vl <= LEVEL_TOL and val < q_ok[j]:
        q_ok[j] = val
        i_ok[j] = u
    if vl < l_min[j]:
        l_min[j] = vl
        q_lv[j] = val
        i_lv[j] = u


@njit(cache=True, parallel=True, fastmath=False)
def stage_backward(
    idx,  # (d, n_max, n_m, n_u) int64: lower node of the next state's cell, -1 if infeasible
    wt,  # (d, n_max, n_m, n_u) float64: weight of the upper node
    nxt,  # (d, n_max, n_m, n_u) float64: next state (for the exact level of the last stage)
    scost,  # (d, n_max, n_m, n_u) float64: the state-dependent part of the stage cost
    cost,  # (n_m, n_u)
    shape,  # (d,) int64
    strides,  # (d,) int64 (row-major over the states)
    J1,  # (n_m * n_s,) float64 cost-to-go of stage k+1, flat (mode, states)
    L1,  # (n_m * n_s,) float64 level of stage k+1
    last,  # bool: level from the windows exactly, cost-to-go from J1 interpolated
    w_lo,  # (d,) window lower ends
    w_hi,  # (d,) window upper ends
    steps,  # (d,) grid steps
    allowed,  # (n_m, n_m) bool
    switch,  # (n_m, n_m) float64
    penalty,
    l_dead,  # level a dead corner counts with [grid steps]
    Jk,  # out (n_m, n_s)
    Lk,  # out (n_m, n_s)
    Pk,  # out (n_m, n_s) int64 flat choice mp * n_u + u, -1 without a feasible one
):
    d = shape.shape[0]
    n_m = cost.shape[0]
    n_u = cost.shape[1]
    n_s = Jk.shape[1]
    n_corner = 1 << d
    for s in prange(n_s):
        sub = np.empty(d, np.int64)
        for i in range(d):
            sub[i] = (s // strides[i]) % shape[i]
        q_ok = np.full(n_m, np.inf)
        i_ok = np.full(n_m, -1, np.int64)
        q_lv = np.full(n_m, np.inf)  # value of the least-level choice
        l_min = np.full(n_m, np.inf)
        i_lv = np.full(n_m, -1, np.int64)
        for mp in range(n_m):
            base_m = mp * n_s
            for u in range(n_u):
                base = base_m
                dead = False
                for i in range(d):
                    ii = idx[i, sub[i], mp, u]
                    if ii < 0:
                        dead = True
                        break
                    base += ii * strides[i]
                if dead:
                    continue
                vj = 0.0
                vl = 0.0
                wsum = 0.0
                for c in range(n_corner):
                    w = 1.0
                    off = 0
                    for i in range(d):
                        t = wt[i, sub[i], mp, u]
                        if (c >> i) & 1:
                            w *= t
                            off += strides[i]
                        else:
                            w *= 1.0 - t
                    if w == 0.0:
                        continue
                    lc = L1[base + off]
                    if lc >= LEVEL_DEAD_AT:
                        vl += w * l_dead
                    else:
                        vj += w * J1[base + off]
                        vl += w * lc
                        wsum += w
                if wsum <= 0.0:
                    continue
                vj /= wsum
                if last:
                    vl = -np.inf
                    for i in range(d):
                        x = nxt[i, sub[i], mp, u]
                        v = max(w_lo[i] - x, x - w_hi[i]) / steps[i]
                        if v > vl:
                            vl = v
                val = cost[mp, u] + vj
                for i in range(d):
                    val += scost[i, sub[i], mp, u]
                _keep(vl, val, u, mp, q_ok, i_ok, q_lv, l_min, i_lv)
        _best_of_modes(
            s, 0, i_ok.reshape((n_m, 1)), q_ok.reshape((n_m, 1)), i_lv.reshape((n_m, 1)),
            q_lv.reshape((n_m, 1)), l_min.reshape((n_m, 1)), allowed, switch, penalty, n_u, Jk, Lk,
            Pk,
        )  # fmt: skip


def dead_level(grids) -> float:
    """The level a dead grid point (no feasible control) counts with in the interpolation
    [grid steps]: one step outside the target set, which puts the edge of the dead region
    inside the cell between the dead point and its live neighbour. The marker LEVEL_DEAD
    itself spread backwards through every tiny move (city bus: the level at x0 reached 1e7
    after 600 one-second charging stages); the largest grid size (31 steps) made the DP keep
    clear of the dead region (the EGU ran on the all-electric one-long-charge bus, +37 %)."""
    return 1.0


def cell_tables(stage, grids, n_m: int, n_u: int):
    """(idx, wt, nxt, scost) arrays of ``stage_backward`` from a ``SeparableStage``."""
    d = len(grids)
    n_max = max(g.n for g in grids)
    idx = np.full((d, n_max, n_m, n_u), -1, np.int64)
    wt = np.zeros((d, n_max, n_m, n_u))
    nxt = np.zeros((d, n_max, n_m, n_u))
    scost = np.zeros((d, n_max, n_m, n_u))
    common_ok = np.asarray(stage.reason).reshape(n_m, n_u) == 0
    for i, g in enumerate(grids):
        x = np.asarray(stage.next_states[i], float).reshape(g.n, n_m, n_u)
        r = np.asarray(stage.reasons[i]).reshape(g.n, n_m, n_u)
        tol = K.TOL_STEPS * g.step
        ok = (r == 0) & (x >= g.lo - tol) & (x <= g.hi + tol) & common_ok[None]
        u = (np.clip(x, g.lo, g.hi) - g.lo) / g.step
        i0 = np.clip(np.floor(u), 0, g.n - 2)
        idx[i, : g.n] = np.where(ok, i0, -1).astype(np.int64)
        wt[i, : g.n] = np.clip(u - i0, 0.0, 1.0)
        nxt[i, : g.n] = x
        if stage.state_costs:
            scost[i, : g.n] = np.broadcast_to(np.asarray(stage.state_costs[i], float), x.shape)
    return idx, wt, nxt, scost


def backward(problem, windows, J, L, policy, penalty, threads, rows=True) -> int:
    """The backward pass of a separable problem into J, L, policy (engine_nd's arrays);
    returns the numba thread count it ran with. ``rows`` False keeps every two-state stage on
    ``stage_backward_2d`` (the per-point kernel, the reference of ``stage_backward_2d_rows``)."""
    grids = problem.grids
    shape = np.array([g.n for g in grids], np.int64)
    strides = np.array([math.prod(int(v) for v in shape[i + 1 :]) for i in range(len(grids))])
    n_s = int(np.prod(shape))
    n_m = problem.modes.n
    n_u = math.prod(len(c) for c in problem.controls)
    allowed = np.ascontiguousarray(problem.modes.allowed, dtype=np.bool_)
    switch = np.ascontiguousarray(problem.modes.switch_cost, dtype=np.float64)
    w_lo = np.array([w[0] for w in windows], float)
    w_hi = np.array([w[1] for w in windows], float)
    steps = np.array([g.step for g in grids], float)
    sentinel = np.iinfo(policy.dtype).max
    l_dead = dead_level(grids)
    Jk = np.empty((n_m, n_s))
    Lk = np.empty((n_m, n_s))
    Pk = np.empty((n_m, n_s), np.int64)
    before = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(int(threads))
    try:
        used = numba.get_num_threads()
        n = problem.n_stages
        for k in range(n - 1, -1, -1):
            st = problem.stage(k)
            idx, wt, nxt, scost = cell_tables(st, grids, n_m, n_u)
            cost = np.ascontiguousarray(np.asarray(st.cost, float).reshape(n_m, n_u))
            J1 = np.ascontiguousarray(J[k + 1], dtype=np.float64).reshape(-1)
            L1 = np.ascontiguousarray(L[k + 1], dtype=np.float64).reshape(-1)
            if len(grids) == 2:
                n1, n2 = int(shape[0]), int(shape[1])
                if rows and k < n - 1:
                    stage_backward_2d_rows(
                        np.ascontiguousarray(idx[0, :n1]), np.ascontiguousarray(wt[0, :n1]),
                        np.ascontiguousarray(scost[0, :n1]),
                        np.ascontiguousarray(idx[1, :n2].transpose(1, 2, 0)),
                        np.ascontiguousarray(wt[1, :n2].transpose(1, 2, 0)),
                        np.ascontiguousarray(scost[1, :n2].transpose(1, 2, 0)), cost, J1, L1,
                        bool(L1.max() >= LEVEL_DEAD_AT), ROWS_BLOCK, l_dead, allowed, switch,
                        float(penalty), Jk, Lk, Pk,
                    )  # fmt: skip
                    J[k] = Jk.reshape(J[k].shape)
                    L[k] = Lk.reshape(L[k].shape)
                    policy[k] = np.where(Pk < 0, sentinel, Pk).reshape(policy[k].shape)
                    continue

                def tr(a: np.ndarray, n2: int = n2) -> np.ndarray:
                    return np.ascontiguousarray(a[1, :n2].transpose(1, 2, 0))

                stage_backward_2d(
                    np.ascontiguousarray(idx[0, :n1]), np.ascontiguousarray(wt[0, :n1]),
                    np.ascontiguousarray(nxt[0, :n1]), np.ascontiguousarray(scost[0, :n1]), tr(idx),
                    tr(wt), tr(nxt), tr(scost), cost, J1, L1, k == n - 1, w_lo, w_hi, steps,
                    allowed, switch, float(penalty), l_dead, Jk, Lk, Pk,
                )  # fmt: skip
            else:
                stage_backward(
                    idx, wt, nxt, scost, cost, shape, strides, J1, L1, k == n - 1, w_lo, w_hi,
                    steps, allowed, switch, float(penalty), l_dead, Jk, Lk, Pk,
                )  # fmt: skip
            J[k] = Jk.reshape(J[k].shape)
            L[k] = Lk.reshape(L[k].shape)
            policy[k] = np.where(Pk < 0, sentinel, Pk).reshape(policy[k].shape)
    finally:
        numba.set_num_threads(before)
    return int(used)


@njit(inline="always", fastmath=False)
def _bilinear(r0, t1, s0, t2, a, p0, p1):
    """Plain bilinear interpolation of the flat array ``a`` between the corners ``p0``,
    ``p0 + 1`` (one row) and ``p1``, ``p1 + 1`` (the next), weights ``r0 = 1 - t1``, ``t1``
    across the rows and ``s0 = 1 - t2``, ``t2`` along them."""
    return r0 * (s0 * a[p0] + t2 * a[p0 + 1]) + t1 * (s0 * a[p1] + t2 * a[p1 + 1])


@njit(inline="always", fastmath=False)
def _dead_bilinear(r0, t1, t2, J1, L1, p0, p1, l_dead):
    """(cost-to-go, level, live weight) of the bilinear point with the dead-corner rule: a
    dead corner (no feasible control there) counts with the level ``l_dead`` and is left out
    of the cost-to-go, the other corners renormalised (docs/dp.md, "Dead grid points"); the
    cost-to-go is 0 without a live corner (``wsum <= 0``: not a candidate)."""
    w00 = r0 * (1.0 - t2)
    w01 = r0 * t2
    w10 = t1 * (1.0 - t2)
    w11 = t1 * t2
    a00 = L1[p0]
    a01 = L1[p0 + 1]
    a10 = L1[p1]
    a11 = L1[p1 + 1]
    v00 = 0.0 if a00 >= LEVEL_DEAD_AT else w00
    v01 = 0.0 if a01 >= LEVEL_DEAD_AT else w01
    v10 = 0.0 if a10 >= LEVEL_DEAD_AT else w10
    v11 = 0.0 if a11 >= LEVEL_DEAD_AT else w11
    a00 = l_dead if a00 >= LEVEL_DEAD_AT else a00
    a01 = l_dead if a01 >= LEVEL_DEAD_AT else a01
    a10 = l_dead if a10 >= LEVEL_DEAD_AT else a10
    a11 = l_dead if a11 >= LEVEL_DEAD_AT else a11
    wsum = v00 + v01 + v10 + v11
    vl = w00 * a00 + w01 * a01 + w10 * a10 + w11 * a11
    if wsum <= 0.0:
        return 0.0, vl, wsum
    vj = (v00 * J1[p0] + v01 * J1[p0 + 1] + v10 * J1[p1] + v11 * J1[p1 + 1]) / wsum
    return vj, vl, wsum


@njit(cache=True, parallel=True, fastmath=False)
def stage_backward_2d(
    idx1,  # (n1, n_m, n_u) int64 lower node of state 1's next cell, -1 infeasible
    wt1,  # (n1, n_m, n_u) weight of its upper node
    nx1,  # (n1, n_m, n_u) next state 1
    sc1,  # (n1, n_m, n_u) state-1 part of the stage cost
    idx2,  # (n_m, n_u, n2) the same for state 2, transposed: contiguous over state 2
    wt2,
    nx2,
    sc2,
    cost,  # (n_m, n_u)
    J1,  # (n_m * n1 * n2,) flat cost-to-go of stage k+1
    L1,  # (n_m * n1 * n2,) flat level of stage k+1
    last,
    w_lo,
    w_hi,
    steps,
    allowed,
    switch,
    penalty,
    l_dead,
    Jk,  # out (n_m, n1 * n2)
    Lk,
    Pk,
):
    """``stage_backward`` for two states, the loops ordered for the memory: per row of state
    1 (in parallel), per (mode, control), a contiguous sweep over state 2."""
    n1 = idx1.shape[0]
    n_m = cost.shape[0]
    n_u = cost.shape[1]
    n2 = idx2.shape[2]
    n_s = n1 * n2
    fast = not last
    if fast:
        for i in range(L1.shape[0]):
            if L1[i] >= LEVEL_DEAD_AT:
                fast = False
                break
    for s1 in prange(n1):
        q_ok = np.full((n_m, n2), np.inf)
        i_ok = np.full((n_m, n2), -1, np.int64)
        q_lv = np.full((n_m, n2), np.inf)
        l_min = np.full((n_m, n2), np.inf)
        i_lv = np.full((n_m, n2), -1, np.int64)
        for mp in range(n_m):
            base_m = mp * n_s
            for u in range(n_u):
                a = idx1[s1, mp, u]
                if a < 0:
                    continue
                t1 = wt1[s1, mp, u]
                c1 = cost[mp, u] + sc1[s1, mp, u]
                row = base_m + a * n2
                x1 = nx1[s1, mp, u]
                lv1 = max(w_lo[0] - x1, x1 - w_hi[0]) / steps[0]
                for s2 in range(n2):
                    b = idx2[mp, u, s2]
                    if b < 0:
                        continue
                    t2 = wt2[mp, u, s2]
                    p0 = row + b
                    p1 = p0 + n2
                    r0 = 1.0 - t1
                    if fast:  # no dead grid point, not the last stage: plain bilinear
                        s0 = 1.0 - t2
                        vj = _bilinear(r0, t1, s0, t2, J1, p0, p1)
                        vl = _bilinear(r0, t1, s0, t2, L1, p0, p1)
                        val = c1 + sc2[mp, u, s2] + vj
                        _keep(vl, val, u, (mp, s2), q_ok, i_ok, q_lv, l_min, i_lv)
                        continue
                    vj, vl, wsum = _dead_bilinear(r0, t1, t2, J1, L1, p0, p1, l_dead)
                    if wsum <= 0.0:
                        continue
                    if last:
                        x2 = nx2[mp, u, s2]
                        vl = max(lv1, max(w_lo[1] - x2, x2 - w_hi[1]) / steps[1])
                    val = c1 + sc2[mp, u, s2] + vj
                    _keep(vl, val, u, (mp, s2), q_ok, i_ok, q_lv, l_min, i_lv)
        for s2 in range(n2):
            s = s1 * n2 + s2
            _best_of_modes(
                s, s2, i_ok, q_ok, i_lv, q_lv, l_min, allowed, switch, penalty, n_u, Jk, Lk, Pk
            )


@njit(cache=True, fastmath=False)
def _least_level_2d(
    s1, s2, mp, dead, idx1, wt1, sc1, idx2, wt2, sc2, cost, J1, L1, n2, n_s, l_dead
):
    """(level, value, control) of the least-level control of next mode ``mp`` at grid point
    (s1, s2), the first one on ties: ``stage_backward_2d``'s choice when no control keeps the
    windows reachable, recomputed with the same operations as ``stage_backward_2d_rows``."""
    n_u = cost.shape[1]
    best_l = np.inf
    best_v = np.inf
    best_u = -1
    for u in range(n_u):
        a = idx1[s1, mp, u]
        b = idx2[mp, u, s2]
        if a < 0 or b < 0:
            continue
        t1 = wt1[s1, mp, u]
        r0 = 1.0 - t1
        t2 = wt2[mp, u, s2]
        p0 = mp * n_s + a * n2 + b
        p1 = p0 + n2
        if not dead:
            s0 = 1.0 - t2
            vj = _bilinear(r0, t1, s0, t2, J1, p0, p1)
            vl = _bilinear(r0, t1, s0, t2, L1, p0, p1)
        else:
            vj, vl, wsum = _dead_bilinear(r0, t1, t2, J1, L1, p0, p1, l_dead)
            if wsum <= 0.0:
                continue
        if vl < best_l:
            best_l = vl
            best_v = cost[mp, u] + sc1[s1, mp, u] + sc2[mp, u, s2] + vj
            best_u = u
    return best_l, best_v, best_u


@njit(cache=True, parallel=True, fastmath=False)
def stage_backward_2d_rows(
    idx1,  # (n1, n_m, n_u) int64 lower node of state 1's next cell, -1 infeasible
    wt1,  # (n1, n_m, n_u) weight of its upper node
    sc1,  # (n1, n_m, n_u) state-1 part of the stage cost
    idx2,  # (n_m, n_u, n2) the same for state 2, transposed: contiguous over state 2
    wt2,
    sc2,
    cost,  # (n_m, n_u)
    J1,  # (n_m * n1 * n2,) flat cost-to-go of stage k+1
    L1,  # (n_m * n1 * n2,) flat level of stage k+1
    dead,  # bool: stage k+1 has dead grid points
    block,  # rows of state 1 per work item
    l_dead,
    allowed,
    switch,
    penalty,
    Jk,  # out (n_m, n1 * n2)
    Lk,
    Pk,
):
    """``stage_backward_2d`` for every stage but the last: the same floating-point operations
    in the same order (so the same bits), arranged so that the inner loops run over contiguous
    memory and compile to vector instructions.

    Per work item (``block`` rows of state 1) and (mode, control), state 2's next cells form
    a few runs over which the cell index moves with the point (``b - s2`` constant: the move
    does not depend on the state, or changes cell only a few times along the grid); over a run
    the corners of consecutive points are consecutive in memory. The values and levels of one
    row of state 1 for one control are computed into work rows (a next state outside the grid
    is NaN, which no comparison selects) and merged into the running minima: the cheapest
    control among those keeping the windows reachable, and the least level.

    Without dead grid points in stage k+1 the interpolation is plain bilinear, and state 2's
    cell and weight do not depend on state 1: ``H[a, s2] = (1 - t2) J[a, b] + t2 J[a, b + 1]``,
    the interpolation along state 2 of row a, is shared by every point of state 1 whose cell
    starts at row a. It is computed once per (mode, control, row) and work item, and the
    point's value is ``(1 - t1) H[a] + t1 H[a + 1]``, ``stage_backward_2d``'s expression. With
    dead points (``dead``) the corners are combined point by point with the dead-corner rule.

    Only where no control keeps the windows reachable does the least-level control itself
    matter; it is recomputed for those points (``_least_level_2d``), which keeps the merge
    loop to three running arrays.
    """
    n1 = idx1.shape[0]
    n_m = cost.shape[0]
    n_u = cost.shape[1]
    n2 = idx2.shape[2]
    n_s = n1 * n2
    n_blocks = (n1 + block - 1) // block
    dead_c = -2 * n2 - 1  # run offset marking infeasible moves of state 2
    for ib in prange(n_blocks):
        r_lo = ib * block
        r_hi = min(n1, r_lo + block)
        nb = r_hi - r_lo
        q_ok = np.full((nb, n_m, n2), np.inf)
        i_ok = np.full((nb, n_m, n2), -1, np.int32)
        l_min = np.full((nb, n_m, n2), np.inf)
        HJ = np.empty((n1, n2))
        HL = np.empty((n1, n2))
        stamp = np.full(n1, -1, np.int64)
        tv = np.empty(n2)  # value of each point of the row for the control
        tl = np.empty(n2)  # its level
        run_lo = np.empty(n2 + 1, np.int64)
        run_c = np.empty(n2, np.int64)
        for mp in range(n_m):
            base_m = mp * n_s
            for u in range(n_u):
                tag = mp * n_u + u
                ui = np.int32(u)
                n_runs = 0
                q = 0
                while q < n2:
                    b = idx2[mp, u, q]
                    c = b - q if b >= 0 else dead_c
                    e = q + 1
                    while e < n2:
                        b = idx2[mp, u, e]
                        if (b - e if b >= 0 else dead_c) != c:
                            break
                        e += 1
                    run_lo[n_runs] = q
                    run_c[n_runs] = c
                    n_runs += 1
                    q = e
                run_lo[n_runs] = n2
                c0 = cost[mp, u]
                w2 = wt2[mp, u]
                cc = sc2[mp, u]
                for s1 in range(r_lo, r_hi):
                    a = idx1[s1, mp, u]
                    if a < 0:
                        continue
                    t1 = wt1[s1, mp, u]
                    r0 = 1.0 - t1
                    c1 = c0 + sc1[s1, mp, u]
                    if not dead:
                        for row in range(a, a + 2):
                            if stamp[row] == tag:
                                continue
                            stamp[row] = tag
                            hj = HJ[row]
                            hl = HL[row]
                            for r in range(n_runs):
                                q0 = run_lo[r]
                                m = run_lo[r + 1] - q0
                                if run_c[r] == dead_c:
                                    for q in range(q0, q0 + m):
                                        hj[q] = np.nan
                                        hl[q] = np.nan
                                    continue
                                p = base_m + row * n2 + run_c[r] + q0
                                ww = w2[q0 : q0 + m]
                                j0 = J1[p : p + m]
                                j1 = J1[p + 1 : p + m + 1]
                                hjr = hj[q0 : q0 + m]
                                for q in range(m):
                                    hjr[q] = (1.0 - ww[q]) * j0[q] + ww[q] * j1[q]
                                l0 = L1[p : p + m]
                                l1 = L1[p + 1 : p + m + 1]
                                hlr = hl[q0 : q0 + m]
                                for q in range(m):
                                    hlr[q] = (1.0 - ww[q]) * l0[q] + ww[q] * l1[q]
                        hj0 = HJ[a]
                        hj1 = HJ[a + 1]
                        for s2 in range(n2):
                            tv[s2] = c1 + cc[s2] + (r0 * hj0[s2] + t1 * hj1[s2])
                        hl0 = HL[a]
                        hl1 = HL[a + 1]
                        for s2 in range(n2):
                            tl[s2] = r0 * hl0[s2] + t1 * hl1[s2]
                    else:
                        for r in range(n_runs):
                            q0 = run_lo[r]
                            m = run_lo[r + 1] - q0
                            if run_c[r] == dead_c:
                                for q in range(q0, q0 + m):
                                    tv[q] = np.nan
                                    tl[q] = np.nan
                                continue
                            p = base_m + a * n2 + run_c[r] + q0
                            ww = w2[q0 : q0 + m]
                            cr = cc[q0 : q0 + m]
                            j00 = J1[p : p + m]
                            j01 = J1[p + 1 : p + m + 1]
                            j10 = J1[p + n2 : p + n2 + m]
                            j11 = J1[p + n2 + 1 : p + n2 + m + 1]
                            l00 = L1[p : p + m]
                            l01 = L1[p + 1 : p + m + 1]
                            l10 = L1[p + n2 : p + n2 + m]
                            l11 = L1[p + n2 + 1 : p + n2 + m + 1]
                            tvr = tv[q0 : q0 + m]
                            tlr = tl[q0 : q0 + m]
                            for q in range(m):
                                t2 = ww[q]
                                w00 = r0 * (1.0 - t2)
                                w01 = r0 * t2
                                w10 = t1 * (1.0 - t2)
                                w11 = t1 * t2
                                a00 = l00[q]
                                a01 = l01[q]
                                a10 = l10[q]
                                a11 = l11[q]
                                d00 = a00 >= LEVEL_DEAD_AT
                                d01 = a01 >= LEVEL_DEAD_AT
                                d10 = a10 >= LEVEL_DEAD_AT
                                d11 = a11 >= LEVEL_DEAD_AT
                                v00 = 0.0 if d00 else w00
                                v01 = 0.0 if d01 else w01
                                v10 = 0.0 if d10 else w10
                                v11 = 0.0 if d11 else w11
                                a00 = l_dead if d00 else a00
                                a01 = l_dead if d01 else a01
                                a10 = l_dead if d10 else a10
                                a11 = l_dead if d11 else a11
                                wsum = v00 + v01 + v10 + v11
                                vj = (
                                    v00 * j00[q] + v01 * j01[q] + v10 * j10[q] + v11 * j11[q]
                                ) / wsum
                                vl = w00 * a00 + w01 * a01 + w10 * a10 + w11 * a11
                                tvr[q] = c1 + cr[q] + vj
                                # no live corner: not a candidate (NaN selects nothing)
                                tlr[q] = vl if wsum > 0.0 else np.nan
                    j = s1 - r_lo
                    qo = q_ok[j, mp]
                    io = i_ok[j, mp]
                    lm = l_min[j, mp]
                    for s2 in range(n2):
                        v = tv[s2]
                        lv = tl[s2]
                        ok = (lv <= LEVEL_TOL) & (v < qo[s2])
                        qo[s2] = v if ok else qo[s2]
                        io[s2] = ui if ok else io[s2]
                        lmin = lm[s2]
                        lm[s2] = lv if lv < lmin else lmin
        for s1 in range(r_lo, r_hi):
            j = s1 - r_lo
            io_j, qo_j, lm_j = i_ok[j], q_ok[j], l_min[j]
            for s2 in range(n2):
                s = s1 * n2 + s2
                for m in range(n_m):
                    best, bi, lbest, lmp = _modes_reduce(
                        m, s2, io_j, qo_j, lm_j, allowed, switch, n_u
                    )
                    if bi >= 0:
                        Jk[m, s] = min(best, penalty)
                        Lk[m, s] = lbest
                        Pk[m, s] = bi
                    elif lmp >= 0:
                        _, qv, iu = _least_level_2d(
                            s1, s2, lmp, dead, idx1, wt1, sc1, idx2, wt2, sc2, cost, J1, L1, n2,
                            n_s, l_dead,
                        )  # fmt: skip
                        Jk[m, s] = min(switch[m, lmp] + qv, penalty)
                        Lk[m, s] = lbest
                        Pk[m, s] = lmp * n_u + iu
                    else:
                        Jk[m, s] = penalty
                        Lk[m, s] = LEVEL_DEAD
                        Pk[m, s] = -1


# --------------------------------------------------------------------------------------------
# the compiled two-state pack model: SOC x pack temperature (engine_nd.PackThermalProblemND)
# --------------------------------------------------------------------------------------------


@njit(inline="always", fastmath=False, error_model="numpy")
def _corners(w00, w01, w10, w11, j00, j01, j10, j11, l00, l01, l10, l11, l_dead):
    """(sum of weight x cost-to-go, level, live weight) over the four corners of a bilinear
    point in engine_nd._interp2's order (0, 0), (0, 1), (1, 0), (1, 1): a dead corner (level
    >= LEVEL_DEAD_AT) counts with the level ``l_dead`` and is left out of the cost-to-go
    (adds 0.0 * 0.0), the per-point kernel's sums to the bit. Selects, no branch."""
    a00 = l00 < LEVEL_DEAD_AT
    a01 = l01 < LEVEL_DEAD_AT
    a10 = l10 < LEVEL_DEAD_AT
    a11 = l11 < LEVEL_DEAD_AT
    vj = 0.0 + (w00 * j00 if a00 else 0.0 * 0.0)
    vl = 0.0 + w00 * (l00 if a00 else l_dead)
    wsum = 0.0 + (w00 if a00 else 0.0)
    vj = vj + (w01 * j01 if a01 else 0.0 * 0.0)
    vl = vl + w01 * (l01 if a01 else l_dead)
    wsum = wsum + (w01 if a01 else 0.0)
    vj = vj + (w10 * j10 if a10 else 0.0 * 0.0)
    vl = vl + w10 * (l10 if a10 else l_dead)
    wsum = wsum + (w10 if a10 else 0.0)
    vj = vj + (w11 * j11 if a11 else 0.0 * 0.0)
    vl = vl + w11 * (l11 if a11 else l_dead)
    wsum = wsum + (w11 if a11 else 0.0)
    return vj, vl, wsum


@njit(inline="always", fastmath=False, error_model="numpy")
def _pack_current(p, voc, r, i_dis, i_chg):
    """The pack's current at net power ``p`` (``engine_nd.pack_thermal_model``'s arithmetic)
    and whether it is feasible: the power deliverable (Voc^2 >= 4 R P) and the current within
    the limit of its sign."""
    disc = voc * voc - 4.0 * r * p
    if disc < 0.0:
        return 0.0, False
    ib = 2.0 * p / (voc + math.sqrt(disc))
    return ib, not (abs(ib) > (i_dis if p > 0.0 else i_chg))


@njit(cache=True, parallel=True, fastmath=False, error_model="numpy")
def stage_backward_pack_thermal(
    p_net,  # (n_m, n_u) net power from storage [W]
    cost,  # (n_m, n_u) stage cost
    reason,  # (n_m, n_u) int8 the formulation's reasons (0 feasible)
    pack,  # (15,) float64: engine_nd.PackThermalProblemND.pack_vector(k)
    g1,  # (4,) lo, step, n, hi of state 1 (SOC)
    g2,  # (4,) lo, step, n, hi of state 2 (temperature)
    J1,  # (n_m * n1 * n2,) flat cost-to-go of stage k+1 (the last stage: unused)
    L1,  # (n_m * n1 * n2,) flat level of stage k+1
    last,  # bool: the exact level of the windows and the exact terminal cost
    w_lo,  # (2,) windows
    w_hi,
    term,  # (2,) terminal cost ``term[1] * max(term[0] - SOC, 0)`` (price 0: none)
    allowed,
    switch,
    penalty,
    l_dead,
    Jk,  # out (n_m, n1 * n2)
    Lk,
    Pk,
):
    """One backward stage of the battery with its pack temperature, the model evaluated per
    grid point and (mode, control) in the kernel (no callback): the arithmetic of
    ``engine_nd.pack_thermal_model`` (the numpy model of the callback path) and the
    interpolation and reduction rules of ``engine_nd._interp2`` / ``_reduce_stage``.

    ``pack``: Voc at the reference SOC, the reference SOC, dVoc/dSOC, R0, alpha, T_ref,
    dt / Q, the discharge and charge current limits, the temperature decay factor of the
    stage, R_th, the ambient, the stage's excess price per kelvin, the limit and the top of
    the temperature grid (``PackThermalProblemND.pack_vector``)."""
    n_m = cost.shape[0]
    n_u = cost.shape[1]
    lo1, h1, n1, hi1 = g1[0], g1[1], int(g1[2]), g1[3]
    lo2, h2, n2, hi2 = g2[0], g2[1], int(g2[2]), g2[3]
    tol1 = K.TOL_STEPS * h1
    tol2 = K.TOL_STEPS * h2
    n_s = n1 * n2
    voc_ref, soc_ref, dvoc, r0, alpha, t_ref = pack[0], pack[1], pack[2], pack[3], pack[4], pack[5]
    dtq, i_dis, i_chg, decay, r_th, amb = pack[6], pack[7], pack[8], pack[9], pack[10], pack[11]
    excess_k, t_hi, t_top = pack[12], pack[13], pack[14]
    two_n1 = n1 - 2.0
    two_n2 = n2 - 2.0
    for s in prange(n_s):
        i1 = s // n2
        i2 = s - i1 * n2
        soc = lo1 + h1 * i1
        T = lo2 + h2 * i2
        voc = voc_ref + dvoc * (soc - soc_ref)
        r = r0 * (1.0 + alpha * (T - t_ref)) if alpha != 0.0 else r0
        q_ok = np.full(n_m, np.inf)
        i_ok = np.full(n_m, -1, np.int64)
        q_lv = np.full(n_m, np.inf)
        l_min = np.full(n_m, np.inf)
        i_lv = np.full(n_m, -1, np.int64)
        for mp in range(n_m):
            base_m = mp * n_s
            for u in range(n_u):
                if reason[mp, u] != 0:
                    continue
                ib, ok = _pack_current(p_net[mp, u], voc, r, i_dis, i_chg)
                if not ok:
                    continue
                x1 = soc - ib * dtq
                loss = r * ib * ib
                t_ss = amb + r_th * loss
                x2 = t_ss + (T - t_ss) * decay
                val = cost[mp, u] + excess_k * max(x2 - t_hi, 0.0)
                x2 = min(x2, t_top)
                if x1 < lo1 - tol1 or x1 > hi1 + tol1 or x2 < lo2 - tol2 or x2 > hi2 + tol2:
                    continue
                c1 = min(max(x1, lo1), hi1)
                c2 = min(max(x2, lo2), hi2)
                if last:
                    vl = max(
                        max(w_lo[0] - x1, x1 - w_hi[0]) / h1, max(w_lo[1] - x2, x2 - w_hi[1]) / h2
                    )
                    vj = 0.0
                    if term[1] != 0.0:
                        vj = term[1] * max(term[0] - c1, 0.0)
                else:
                    a1 = (c1 - lo1) / h1
                    j1 = min(max(math.floor(a1), 0.0), two_n1)
                    t1 = min(max(a1 - j1, 0.0), 1.0)
                    a2 = (c2 - lo2) / h2
                    j2 = min(max(math.floor(a2), 0.0), two_n2)
                    t2 = min(max(a2 - j2, 0.0), 1.0)
                    base = base_m + int(j1) * n2 + int(j2)
                    vj = 0.0
                    vl = 0.0
                    wsum = 0.0
                    # corners in engine_nd._interp2's order: (0, 0), (0, 1), (1, 0), (1, 1)
                    # (branches, not _corners' selects: 12.0-13.4 against 13.5-15.8 s of CPU
                    # for every stage of 41 x 23 on this kernel, 3 runs each alternated, load
                    # 6.5, same bits, 2026-12-25)
                    for c in range(4):
                        b1 = c >> 1
                        b2 = c & 1
                        w = 1.0
                        w = w * (t1 if b1 else 1.0 - t1)
                        w = w * (t2 if b2 else 1.0 - t2)
                        idx = base + b1 * n2 + b2
                        lc = L1[idx]
                        if lc < LEVEL_DEAD_AT:
                            vj = vj + w * J1[idx]
                            vl = vl + w * lc
                            wsum = wsum + w
                        else:
                            vj = vj + 0.0 * 0.0
                            vl = vl + w * l_dead
                            wsum = wsum + 0.0
                    if not wsum > 0.0:
                        continue
                    vj = vj / wsum
                val = val + vj
                _keep(vl, val, u, mp, q_ok, i_ok, q_lv, l_min, i_lv)
        _best_of_modes(
            s, 0, i_ok.reshape((n_m, 1)), q_ok.reshape((n_m, 1)), i_lv.reshape((n_m, 1)),
            q_lv.reshape((n_m, 1)), l_min.reshape((n_m, 1)), allowed, switch, penalty, n_u, Jk, Lk,
            Pk,
        )  # fmt: skip


def backward_pack_thermal(problem, windows, J, L, policy, penalty, threads, rows=True) -> int:
    """The backward pass of an ``engine_nd.PackThermalProblemND`` into J, L, policy (the
    engine's arrays); returns the numba thread count it ran with. Every stage but the last of
    a temperature-independent resistance runs ``stage_backward_pack_thermal_rows`` (``rows``
    False: none, the reference), the others ``stage_backward_pack_thermal``."""
    g_soc, g_t = problem.grids
    g1 = np.array([g_soc.lo, g_soc.step, g_soc.n, g_soc.hi], float)
    g2 = np.array([g_t.lo, g_t.step, g_t.n, g_t.hi], float)
    n_m = problem.modes.n
    n_u = math.prod(len(c) for c in problem.controls)
    n_s = g_soc.n * g_t.n
    allowed = np.ascontiguousarray(problem.modes.allowed, dtype=np.bool_)
    switch = np.ascontiguousarray(problem.modes.switch_cost, dtype=np.float64)
    w_lo = np.array([w[0] for w in windows], float)
    w_hi = np.array([w[1] for w in windows], float)
    term = np.array(problem.shortfall if problem.shortfall is not None else (0.0, 0.0), float)
    sentinel = np.iinfo(policy.dtype).max
    l_dead = dead_level(problem.grids)
    drive = np.ascontiguousarray(problem.drive_w, dtype=np.float64).reshape(-1, n_m, n_u)
    cost = np.ascontiguousarray(problem.cost, dtype=np.float64).reshape(-1, n_m, n_u)
    reason = np.ascontiguousarray(problem.reason, dtype=np.int8).reshape(-1, n_m, n_u)
    Jk = np.empty((n_m, n_s))
    Lk = np.empty((n_m, n_s))
    Pk = np.empty((n_m, n_s), np.int64)
    empty = np.zeros(1)
    pad = g_t.n + 10  # the shifted loads of _pack_thermal_row stay inside the padded rows
    zpad = np.zeros(pad)
    before = numba.get_num_threads()
    if threads is not None:
        numba.set_num_threads(int(threads))
    try:
        used = numba.get_num_threads()
        n = problem.n_stages
        for k in range(n - 1, -1, -1):
            last = k == n - 1
            J1 = empty if last else np.ascontiguousarray(J[k + 1], dtype=np.float64).reshape(-1)
            L1 = empty if last else np.ascontiguousarray(L[k + 1], dtype=np.float64).reshape(-1)
            head = (drive[k], cost[k], reason[k], problem.pack_vector(k), g1, g2, J1, L1)
            tail = (allowed, switch, float(penalty), l_dead, Jk, Lk, Pk)
            if rows and not last and problem.alpha_per_k == 0.0:
                J1p = np.concatenate((zpad, J1, zpad))
                L1p = np.concatenate((zpad, L1, zpad))
                stage_backward_pack_thermal_rows(*head, J1p, L1p, pad, *tail)
            else:
                stage_backward_pack_thermal(*head, last, w_lo, w_hi, term, *tail)
            J[k] = Jk.reshape(J[k].shape)
            L[k] = Lk.reshape(L[k].shape)
            policy[k] = np.where(Pk < 0, sentinel, Pk).reshape(policy[k].shape)
    finally:
        numba.set_num_threads(before)
    return int(used)


@njit(inline="always", fastmath=False, error_model="numpy")
def _pick(a0, a1, a2, z):
    """(value at the cell, at the cell + 1) from three contiguous values: cell 0 or 1."""
    return (a0 if z else a1), (a1 if z else a2)


@njit(inline="always", fastmath=False, error_model="numpy")
def _temperature_cell(T, t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, two_n2):
    """(stage value before the cost-to-go, inside the grid, lower node j2 as a float, weight
    t2 of the upper node) of the next temperature from temperature ``T``: the per-point
    kernel's arithmetic (``np.floor`` of the clamped position: ``math.floor``'s value)."""
    x2 = t_ss + (T - t_ss) * decay
    val = c0 + excess_k * max(x2 - t_hi, 0.0)
    x2 = min(x2, t_top)
    ok = (x2 >= lo2 - tol2) & (x2 <= hi2 + tol2)
    c2 = min(max(x2, lo2), hi2)
    a2 = (c2 - lo2) / h2
    j2 = min(max(np.floor(a2), 0.0), two_n2)
    t2 = min(max(a2 - j2, 0.0), 1.0)
    return val, ok, j2, t2


@njit(inline="always", fastmath=False, error_model="numpy")
def _soc_move(p, c0, voc, r, soc, dtq, i_dis, i_chg, r_th, amb, lo1, h1, hi1, tol1, two_n1):
    """(feasible, steady-state temperature, stage cost, 1 - t1, t1, lower node j1) of one
    (SOC point, mode, control) at net power ``p`` of a temperature-independent resistance
    ``r``: the current, the next SOC and its cell, the loss heating the pack (the per-point
    kernel's arithmetic)."""
    ib, ok = _pack_current(p, voc, r, i_dis, i_chg)
    if not ok:
        return False, 0.0, 0.0, 0.0, 0.0, 0
    x1 = soc - ib * dtq
    if x1 < lo1 - tol1 or x1 > hi1 + tol1:
        return False, 0.0, 0.0, 0.0, 0.0, 0
    loss = r * ib * ib
    t_ss = amb + r_th * loss
    c1 = min(max(x1, lo1), hi1)
    a1 = (c1 - lo1) / h1
    j1 = min(max(math.floor(a1), 0.0), two_n1)
    t1 = min(max(a1 - j1, 0.0), 1.0)
    return True, t_ss, c0, 1.0 - t1, t1, int(j1)


@njit(inline="always", fastmath=False, error_model="numpy")
def _pick3(a0, a1, a2, a3, z1, z2):
    """(value at the cell, at the cell + 1) from four contiguous values: cell 0, 1 (``z1``)
    or 2 (``z2``)."""
    lo = a2 if z2 else (a1 if z1 else a0)
    hi = a3 if z2 else (a2 if z1 else a1)
    return lo, hi


@njit(cache=True, fastmath=False, error_model="numpy")
def _pack_thermal_row(
    Ts, t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, n2, seg, s1, t1, J1p, L1p,
    r0, r1, u, qo, io, lm, l_dead, wide,
):  # fmt: skip
    """The running minima of ``stage_backward_pack_thermal_rows`` (``qo``, ``io``: the
    cheapest value keeping the windows reachable and its control; ``lm``: the least level) at
    every temperature point i2, updated by control ``u`` of one (SOC point, mode): the stage
    value (cost + interpolated cost-to-go) and the interpolated level, by the per-point
    kernel's rules (dead corners included). The least level's value and control are not kept
    (two running arrays fewer: 3.1 in place of 4.2 ns per evaluation of a 1 s stage, 4.5 in
    place of 10.1 of a 60 s one, one thread, 2026-12-25): ``_least_level_pack`` recomputes
    them where they are the choice.

    The next temperature rises with the temperature at a slope ``decay`` below 1 [grid steps
    per step], so over a segment of ``seg`` points with ``seg (1 - decay) < 1`` the next cell
    of point i2 is ``i2 + b`` or the one above (``wide``: or the one above that, segments
    drifting below 2), ``b`` the least offset at the segment's ends:
    the corners are picked by selects from contiguous loads of the padded rows ``J1p[r0 ..]``,
    ``J1p[r1 ..]`` (no gather), and the loop vectorises. The cell and weight are the per-point
    kernel's (``_temperature_cell``, clamped edges included), so the picked cell is that
    kernel's wherever it is one of the two; the other points (a cell two or more away: rows
    whose next temperature is held at the top of the grid) are done one by one after their
    segment. ``Ts`` holds the ``n2`` temperatures and NaN up to its length, a multiple of 8
    (no candidate; the loops run whole vectors)."""
    two_n2 = n2 - 2.0
    n2p = Ts.shape[0]
    for e0 in range(0, n2, seg):
        e1 = min(e0 + seg, n2)  # the segment's grid points
        m = min(e0 + seg, n2p) - e0  # its loop, whole vectors
        b = 0.0
        for e in (e0, e1 - 1):
            _, _, j2, _ = _temperature_cell(
                Ts[e], t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, two_n2
            )
            b = j2 - e if e == e0 else min(b, j2 - e)
        if not (b >= -n2 and b <= n2):  # no cell (NaN): every point one by one
            b = 0.0
            m = 0
        ib = int(b)
        nfar = 1 if m == 0 else 0
        q0 = r0 + ib + e0
        q1 = r1 + ib + e0
        j0 = J1p[q0 : q0 + m + 3]
        j1 = J1p[q1 : q1 + m + 3]
        l0 = L1p[q0 : q0 + m + 3]
        l1 = L1p[q1 : q1 + m + 3]
        tq = Ts[e0 : e0 + m]
        qos = qo[e0 : e0 + m]
        ios = io[e0 : e0 + m]
        lms = lm[e0 : e0 + m]
        for i in range(m):
            val, ok, j2, t2 = _temperature_cell(
                tq[i], t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, two_n2
            )
            fo = b + (e0 + i)
            z = j2 == fo
            z1 = j2 == fo + 1.0
            s2 = 1.0 - t2
            if wide:
                z2 = j2 == fo + 2.0
                near = ok & (z | z1 | z2)
                ja0, ja1 = _pick3(j0[i], j0[i + 1], j0[i + 2], j0[i + 3], z1, z2)
                jb0, jb1 = _pick3(j1[i], j1[i + 1], j1[i + 2], j1[i + 3], z1, z2)
                la0, la1 = _pick3(l0[i], l0[i + 1], l0[i + 2], l0[i + 3], z1, z2)
                lb0, lb1 = _pick3(l1[i], l1[i + 1], l1[i + 2], l1[i + 3], z1, z2)
            else:
                near = ok & (z | z1)
                ja0, ja1 = _pick(j0[i], j0[i + 1], j0[i + 2], z)
                jb0, jb1 = _pick(j1[i], j1[i + 1], j1[i + 2], z)
                la0, la1 = _pick(l0[i], l0[i + 1], l0[i + 2], z)
                lb0, lb1 = _pick(l1[i], l1[i + 1], l1[i + 2], z)
            vj, vl, wsum = _corners(
                s1 * s2, s1 * t2, t1 * s2, t1 * t2, ja0, ja1, jb0, jb1, la0, la1, lb0, lb1,
                l_dead,
            )  # fmt: skip
            nfar += ok & (not near)
            near = near & (wsum > 0.0)
            val = val + vj / wsum
            take = near & (vl <= LEVEL_TOL) & (val < qos[i])
            qos[i] = val if take else qos[i]
            ios[i] = u if take else ios[i]
            lms[i] = vl if near & (vl < lms[i]) else lms[i]
        if nfar == 0:
            continue
        for i2 in range(e0, e1):
            val, ok, j2, t2 = _temperature_cell(
                Ts[i2], t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, two_n2
            )
            fo = b + i2
            if m > 0 and (not ok or j2 == fo or j2 == fo + 1.0 or (wide and j2 == fo + 2.0)):
                continue  # out of the grid, or done in the loop above
            vl, val = _point_value(val, ok, j2, t2, s1, t1, J1p, L1p, r0, r1, l_dead)
            if vl == np.inf:
                continue
            if vl <= LEVEL_TOL and val < qo[i2]:
                qo[i2] = val
                io[i2] = u
            if vl < lm[i2]:
                lm[i2] = vl


@njit(inline="always", fastmath=False, error_model="numpy")
def _point_value(val, ok, j2, t2, s1, t1, J1p, L1p, r0, r1, l_dead):
    """(level, value) of one point from ``_temperature_cell``'s (val, ok, j2, t2) and the
    SOC cell's weights and padded rows, one by one; level inf when it is no candidate (out of
    the grid, no live corner)."""
    if not ok:
        return np.inf, 0.0
    s2 = 1.0 - t2
    p0 = r0 + int(j2)
    p1 = r1 + int(j2)
    vj, vl, wsum = _corners(
        s1 * s2, s1 * t2, t1 * s2, t1 * t2, J1p[p0], J1p[p0 + 1], J1p[p1], J1p[p1 + 1],
        L1p[p0], L1p[p0 + 1], L1p[p1], L1p[p1 + 1], l_dead,
    )  # fmt: skip
    if not wsum > 0.0:
        return np.inf, 0.0
    return vl, val + vj / wsum


@njit(cache=True, fastmath=False, error_model="numpy")
def _least_level_pack(
    i1, i2, mp, p_net, cost, reason, pack, g1, g2, J1p, L1p, pad, l_dead
):  # fmt: skip
    """(value, control) of the least-level control of next mode ``mp`` at grid point
    (i1, i2), the first on ties: ``stage_backward_pack_thermal``'s choice where no control
    keeps the windows reachable, recomputed with ``stage_backward_pack_thermal_rows``'s
    operations (``_soc_move``, ``_temperature_cell``, ``_corners``): the same bits."""
    n_u = cost.shape[1]
    lo1, h1, n1, hi1 = g1[0], g1[1], int(g1[2]), g1[3]
    lo2, h2, n2, hi2 = g2[0], g2[1], int(g2[2]), g2[3]
    tol1 = K.TOL_STEPS * h1
    tol2 = K.TOL_STEPS * h2
    voc_ref, soc_ref, dvoc, r = pack[0], pack[1], pack[2], pack[3]
    dtq, i_dis, i_chg, decay, r_th, amb = pack[6], pack[7], pack[8], pack[9], pack[10], pack[11]
    excess_k, t_hi, t_top = pack[12], pack[13], pack[14]
    soc = lo1 + h1 * i1
    voc = voc_ref + dvoc * (soc - soc_ref)
    T = lo2 + h2 * i2
    base_m = mp * n1 * n2
    best_l = np.inf
    best_v = np.inf
    best_u = -1
    for u in range(n_u):
        if reason[mp, u] != 0:
            continue
        ok, t_ss, c0, s1, t1, j1 = _soc_move(
            p_net[mp, u], cost[mp, u], voc, r, soc, dtq, i_dis, i_chg, r_th, amb, lo1, h1, hi1,
            tol1, n1 - 2.0,
        )  # fmt: skip
        if not ok:
            continue
        val, ok2, j2, t2 = _temperature_cell(
            T, t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, n2 - 2.0
        )
        r0 = pad + base_m + j1 * n2
        vl, v = _point_value(val, ok2, j2, t2, s1, t1, J1p, L1p, r0, r0 + n2, l_dead)
        if vl < best_l:
            best_l = vl
            best_v = v
            best_u = u
    return best_v, best_u


@njit(cache=True, parallel=True, fastmath=False, error_model="numpy")
def stage_backward_pack_thermal_rows(
    p_net,
    cost,
    reason,
    pack,
    g1,
    g2,
    J1,
    L1,
    J1p,  # J1 with ``pad`` zeros on each side (the shifted loads of ``_pack_thermal_row``)
    L1p,
    pad,
    allowed,
    switch,
    penalty,
    l_dead,
    Jk,
    Lk,
    Pk,
):
    """``stage_backward_pack_thermal`` for a resistance that does not depend on the
    temperature (alpha = 0) and a stage that is not the last: the current, the next SOC and
    its cell, the loss and the steady-state temperature depend on the SOC and the control only,
    so they are computed once per (SOC point, mode, control) and the loop over the temperature
    points runs inside, with running minima per temperature point. The same operations in the
    same order per (point, mode, control) as the per-point kernel: the same bits; the reduction
    over the next modes is ``_best_of_modes``'s, the least level's value and control
    recomputed (``_least_level_pack``) where no control keeps the windows reachable."""
    n_m = cost.shape[0]
    n_u = cost.shape[1]
    lo1, h1, n1, hi1 = g1[0], g1[1], int(g1[2]), g1[3]
    lo2, h2, n2, hi2 = g2[0], g2[1], int(g2[2]), g2[3]
    tol1 = K.TOL_STEPS * h1
    tol2 = K.TOL_STEPS * h2
    voc_ref, soc_ref, dvoc, r0 = pack[0], pack[1], pack[2], pack[3]
    dtq, i_dis, i_chg, decay, r_th, amb = pack[6], pack[7], pack[8], pack[9], pack[10], pack[11]
    excess_k, t_hi, t_top = pack[12], pack[13], pack[14]
    n_s = n1 * n2
    two_n1 = n1 - 2.0
    n2p = (n2 + 7) // 8 * 8
    wide = (1.0 - decay) * n2 >= SEG_DRIFT
    seg = n2p if not wide else max(8, int(SEG_DRIFT_WIDE / (1.0 - decay)) // 8 * 8)
    for i1 in prange(n1):
        soc = lo1 + h1 * i1
        voc = voc_ref + dvoc * (soc - soc_ref)
        Ts = np.full(n2p, np.nan)
        for i2 in range(n2):
            Ts[i2] = lo2 + h2 * i2
        q_ok = np.full((n_m, n2p), np.inf)
        i_ok = np.full((n_m, n2p), -1, np.int64)
        l_min = np.full((n_m, n2p), np.inf)
        for mp in range(n_m):
            base_m = mp * n_s
            for u in range(n_u):
                if reason[mp, u] != 0:
                    continue
                ok, t_ss, c0, s1, t1, j1 = _soc_move(
                    p_net[mp, u], cost[mp, u], voc, r0, soc, dtq, i_dis, i_chg, r_th, amb, lo1,
                    h1, hi1, tol1, two_n1,
                )  # fmt: skip
                if not ok:
                    continue
                row0 = pad + base_m + j1 * n2
                _pack_thermal_row(
                    Ts, t_ss, decay, c0, excess_k, t_hi, t_top, lo2, hi2, h2, tol2, n2, seg,
                    s1, t1, J1p, L1p, row0, row0 + n2, u, q_ok[mp], i_ok[mp], l_min[mp], l_dead,
                    wide,
                )  # fmt: skip
        for i2 in range(n2):
            s = i1 * n2 + i2
            for m in range(n_m):
                best, bi, lbest, lmp = _modes_reduce(m, i2, i_ok, q_ok, l_min, allowed, switch, n_u)
                if bi >= 0:
                    Jk[m, s] = min(best, penalty)
                    Lk[m, s] = lbest
                    Pk[m, s] = bi
                elif lmp >= 0:
                    qv, iu = _least_level_pack(
                        i1, i2, lmp, p_net, cost, reason, pack, g1, g2, J1p, L1p, pad, l_dead
                    )
                    Jk[m, s] = min(switch[m, lmp] + qv, penalty)
                    Lk[m, s] = lbest
                    Pk[m, s] = lmp * n_u + iu
                else:
                    Jk[m, s] = penalty
                    Lk[m, s] = LEVEL_DEAD
                    Pk[m, s] = -1
