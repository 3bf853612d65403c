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
                if vl <= LEVEL_TOL and val < q_ok[mp]:
                    q_ok[mp] = val
                    i_ok[mp] = u
                if vl < l_min[mp]:
                    l_min[mp] = vl
                    q_lv[mp] = val
                    i_lv[mp] = u
        for m in range(n_m):
            best = np.inf
            bi = -1
            lbest = np.inf
            lval = 0.0
            li = -1
            for mp in range(n_m):
                if not allowed[m, mp]:
                    continue
                if i_ok[mp] >= 0:
                    v = switch[m, mp] + q_ok[mp]
                    if v < best:
                        best = v
                        bi = mp * n_u + i_ok[mp]
                if i_lv[mp] >= 0 and l_min[mp] < lbest:
                    lbest = l_min[mp]
                    lval = switch[m, mp] + q_lv[mp]
                    li = mp * n_u + i_lv[mp]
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


def backward(problem, windows, J, L, policy, penalty, threads) -> int:
    """The backward pass of a separable problem into J, L, policy (engine_nd's arrays);
    returns the numba thread count it ran with."""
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

                def tr(a: np.ndarray, n2: int = n2) -> np.ndarray:
                    return np.ascontiguousarray(a[1, :n2].transpose(1, 2, 0))

                stage_backward_2d(
                    np.ascontiguousarray(idx[0, :n1]),
                    np.ascontiguousarray(wt[0, :n1]),
                    np.ascontiguousarray(nxt[0, :n1]),
                    np.ascontiguousarray(scost[0, :n1]),
                    tr(idx),
                    tr(wt),
                    tr(nxt),
                    tr(scost),
                    cost,
                    J1,
                    L1,
                    k == n - 1,
                    w_lo,
                    w_hi,
                    steps,
                    allowed,
                    switch,
                    float(penalty),
                    l_dead,
                    Jk,
                    Lk,
                    Pk,
                )
            else:
                stage_backward(
                    idx,
                    wt,
                    nxt,
                    scost,
                    cost,
                    shape,
                    strides,
                    J1,
                    L1,
                    k == n - 1,
                    w_lo,
                    w_hi,
                    steps,
                    allowed,
                    switch,
                    float(penalty),
                    l_dead,
                    Jk,
                    Lk,
                    Pk,
                )
            J[k] = Jk.reshape(J[k].shape)
            L[k] = Lk.reshape(L[k].shape)
            policy[k] = np.where(Pk < 0, sentinel, Pk).reshape(policy[k].shape)
    finally:
        numba.set_num_threads(before)
    return int(used)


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
                    if fast:  # no dead grid point, not the last stage: plain bilinear
                        s0 = 1.0 - t2
                        r0 = 1.0 - t1
                        vj = r0 * (s0 * J1[p0] + t2 * J1[p0 + 1]) + t1 * (
                            s0 * J1[p1] + t2 * J1[p1 + 1]
                        )
                        vl = r0 * (s0 * L1[p0] + t2 * L1[p0 + 1]) + t1 * (
                            s0 * L1[p1] + t2 * L1[p1 + 1]
                        )
                        val = c1 + sc2[mp, u, s2] + vj
                        if vl <= LEVEL_TOL and val < q_ok[mp, s2]:
                            q_ok[mp, s2] = val
                            i_ok[mp, s2] = u
                        if vl < l_min[mp, s2]:
                            l_min[mp, s2] = vl
                            q_lv[mp, s2] = val
                            i_lv[mp, s2] = u
                        continue
                    # a dead corner (no feasible control there) counts with the level
                    # ``l_dead`` and is left out of the cost-to-go, the other corners
                    # renormalised (docs/dp.md, "Dead grid points")
                    w00 = (1.0 - t1) * (1.0 - t2)
                    w01 = (1.0 - t1) * t2
                    w10 = t1 * (1.0 - t2)
                    w11 = t1 * t2
                    a00 = L1[p0]
                    a01 = L1[p0 + 1]
                    a10 = L1[p1]
                    a11 = L1[p1 + 1]
                    v00 = w00
                    v01 = w01
                    v10 = w10
                    v11 = w11
                    if a00 >= LEVEL_DEAD_AT:
                        v00 = 0.0
                        a00 = l_dead
                    if a01 >= LEVEL_DEAD_AT:
                        v01 = 0.0
                        a01 = l_dead
                    if a10 >= LEVEL_DEAD_AT:
                        v10 = 0.0
                        a10 = l_dead
                    if a11 >= LEVEL_DEAD_AT:
                        v11 = 0.0
                        a11 = l_dead
                    wsum = v00 + v01 + v10 + v11
                    if wsum <= 0.0:
                        continue
                    vj = (v00 * J1[p0] + v01 * J1[p0 + 1] + v10 * J1[p1] + v11 * J1[p1 + 1]) / wsum
                    if last:
                        x2 = nx2[mp, u, s2]
                        vl = max(lv1, max(w_lo[1] - x2, x2 - w_hi[1]) / steps[1])
                    else:
                        vl = w00 * a00 + w01 * a01 + w10 * a10 + w11 * a11
                    val = c1 + sc2[mp, u, s2] + vj
                    if vl <= LEVEL_TOL and val < q_ok[mp, s2]:
                        q_ok[mp, s2] = val
                        i_ok[mp, s2] = u
                    if vl < l_min[mp, s2]:
                        l_min[mp, s2] = vl
                        q_lv[mp, s2] = val
                        i_lv[mp, s2] = u
        for s2 in range(n2):
            s = s1 * n2 + s2
            for m in range(n_m):
                best = np.inf
                bi = -1
                lbest = np.inf
                lval = 0.0
                li = -1
                for mp in range(n_m):
                    if not allowed[m, mp]:
                        continue
                    if i_ok[mp, s2] >= 0:
                        v = switch[m, mp] + q_ok[mp, s2]
                        if v < best:
                            best = v
                            bi = mp * n_u + i_ok[mp, s2]
                    if i_lv[mp, s2] >= 0 and l_min[mp, s2] < lbest:
                        lbest = l_min[mp, s2]
                        lval = switch[m, mp] + q_lv[mp, s2]
                        li = mp * n_u + i_lv[mp, s2]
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
