"""Compiled (numba) kernels of the DP engine: transition, cost-to-go lookup, passes.

Everything here works on plain arrays; ``engine.py`` builds them from the problem objects.
Conventions shared by every kernel:

* the continuous state grid is uniform: ``x_i = x_min + i*h``, ``i = 0..n_x-1``;
* stage tables are indexed ``[k, mode_next, u]``: the mode chosen at stage k is the one used
  during the stage (``drive``, ``cost`` and ``reason`` belong to it);
* ``reason == 0`` means feasible; codes 1..7 are the engine's (``REASON_*`` below), codes from 8
  on are the formulation's;
* infeasible means "costs ``penalty``"; every cost-to-go is capped at ``penalty`` (DPM's MyInf).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# before the first ``cache=True`` kernel below: numba's cache in a per-user folder, not beside
# this file (see hevstudy/jit_cache.py)
from hevstudy import jit_cache  # noqa: F401

KIND_ADDITIVE = 0  # x' = x + drive
KIND_BATTERY = 1  # x' = x - Ib(x, P=drive) * dt / Q

REASON_OK = 0
REASON_STATE_BOUNDS = 1
REASON_BATTERY_POWER = 2
REASON_BATTERY_DISCHARGE_CURRENT = 3
REASON_BATTERY_CHARGE_CURRENT = 4
REASON_FINAL_WINDOW = 5
N_REASONS = 128

ENGINE_REASONS = {
    REASON_STATE_BOUNDS: "next state outside the state grid",
    REASON_BATTERY_POWER: "battery power above the deliverable maximum (Voc^2 < 4 R P)",
    REASON_BATTERY_DISCHARGE_CURRENT: "battery discharge current above its limit",
    REASON_BATTERY_CHARGE_CURRENT: "battery charge current above its limit",
    REASON_FINAL_WINDOW: "final window not reachable from the next state",
}

# Relative tolerance (in grid steps) for "on the boundary line" / "on the grid edge".
TOL_STEPS = 1e-9


@njit(cache=True, fastmath=False, error_model="numpy")
def transition(kind, x, p, voc, r_dis, r_chg, eta_chg, i_max_dis, i_max_chg, dt_over_q):
    """Next continuous state and reason code (0 = fine) for one state and one control.

    Battery kind (DPM's hev.m, ``battery.current`` of the reference file):
    ``Ib = e*(Voc - sqrt(Voc^2 - 4 r P))/(2 r)`` with ``r = R_dis, e = 1`` for P > 0 and
    ``r = R_chg, e = eta_chg`` for P <= 0; ``x' = x - Ib*dt/Q``.
    """
    if kind == KIND_ADDITIVE:
        return x + p, REASON_OK
    if p > 0.0:
        r = r_dis
        e = 1.0
    else:
        r = r_chg
        e = eta_chg
    disc = voc * voc - 4.0 * r * p
    if disc < 0.0:
        return x, REASON_BATTERY_POWER
    ib = (voc - math.sqrt(disc)) * (e / (2.0 * r))
    if p > 0.0:
        if abs(ib) > i_max_dis:
            return x, REASON_BATTERY_DISCHARGE_CURRENT
    elif abs(ib) > i_max_chg:
        return x, REASON_BATTERY_CHARGE_CURRENT
    return x - ib * dt_over_q, REASON_OK


@njit(cache=True, fastmath=False, error_model="numpy")
def lookup(xn, jrow, jlo, jhi, xlo, xhi, x_min, h, n_x, use_lines):
    """Cost-to-go at a continuous state ``xn`` (caller has checked xn is in range).

    ``x_min`` and ``h`` describe the grid of that stage. Linear interpolation between grid
    values; with boundary lines the nodes outside ``[xlo, xhi]`` are replaced by the boundary
    states and their exact costs (DPM's Line).
    """
    if h <= 0.0:
        return jrow[0]
    if use_lines:
        if xn < xlo:
            xn = xlo
        elif xn > xhi:
            xn = xhi
    s = (xn - x_min) / h
    i0 = int(math.floor(s))
    if i0 < 0:
        i0 = 0
    if i0 > n_x - 2:
        i0 = n_x - 2
    xa = x_min + i0 * h
    xb = xa + h
    ja = jrow[i0]
    jb = jrow[i0 + 1]
    if use_lines:
        if xa < xlo:
            xa = xlo
            ja = jlo
        if xb > xhi:
            xb = xhi
            jb = jhi
    span = xb - xa
    if span <= 0.0:
        return min(ja, jb)
    t = (xn - xa) / span
    if t <= 0.0:
        return ja
    if t >= 1.0:
        return jb
    return ja + (jb - ja) * t


@njit(cache=True, fastmath=False, error_model="numpy")
def battery_terms(x, bp, voc_bp, rdis_bp, rchg_bp):
    """Voc, R_dis, R_chg at x: linear in the (small, sorted) tables, held constant beyond them
    (np.interp's formula, one search for the three tables)."""
    n = bp.size
    if x <= bp[0]:
        return voc_bp[0], rdis_bp[0], rchg_bp[0]
    if x >= bp[n - 1]:
        return voc_bp[n - 1], rdis_bp[n - 1], rchg_bp[n - 1]
    i = 0
    while bp[i + 1] < x:
        i += 1
    if x == bp[i + 1]:
        return voc_bp[i + 1], rdis_bp[i + 1], rchg_bp[i + 1]
    d = x - bp[i]
    w = bp[i + 1] - bp[i]
    return (
        (voc_bp[i + 1] - voc_bp[i]) / w * d + voc_bp[i],
        (rdis_bp[i + 1] - rdis_bp[i]) / w * d + rdis_bp[i],
        (rchg_bp[i + 1] - rchg_bp[i]) / w * d + rchg_bp[i],
    )


@njit(cache=True, fastmath=False, error_model="numpy")
def best_per_mode(
    k, x, voc, r_dis, r_chg, kind, drive, cost, reason, dt_over_q, eta_chg, i_max_dis, i_max_chg,
    x_min, x_max, h, n_x, jnext, jlo_next, jhi_next, lo_next, hi_next, use_lines, penalty, out,
    gx0n, ghn, buf, ibuf, n_feasible, fast,
):  # fmt: skip
    """out[mp] = min over u of cost + cost-to-go(next state) at state x for each next mode.

    The backward pass's minimisation at one state (now used at the line states; the grid states
    go through ``block_best``, which gives the same bits). ``drive`` and ``cost`` are the compressed tables: row
    (k, mp) holds its ``n_feasible[k, mp]`` table-feasible controls first. ``fast``: the rows
    ``jnext`` need no line handling (``line_rows``), else every lookup goes through ``lookup``.
    Passes per mode: next states of all controls (branch-free, so the compiler vectorises it;
    NaN marks an infeasible result); on the fast path the cell index and the position in the
    cell of every next state (branch-free, vectorised; index -1 out of range: ``ibuf``, the
    position overwrites ``buf``), then the lookup and the min. ``transition`` and ``lookup`` are
    written out by hand with the same arithmetic. Splitting the cell computation from the
    lookup made shev at 801 x 81 1.5x faster on one thread with the same bits (2026-12-21).
    """
    n_m = drive.shape[1]
    tol = TOL_STEPS * h
    lo_ok = x_min - tol
    hi_ok = x_max + tol
    if use_lines:
        lo_ok = max(lo_ok, lo_next - tol)
        hi_ok = min(hi_ok, hi_next + tol)
    voc2 = voc * voc
    r4d = 4.0 * r_dis
    r4c = 4.0 * r_chg
    gd = 1.0 / (2.0 * r_dis)  # current per volt of (Voc - sqrt), as in ``transition``
    gc = eta_chg / (2.0 * r_chg)
    inv_h = 1.0 / ghn if ghn > 0.0 else 0.0
    last = n_x - 2
    nan = np.nan
    for mp in range(n_m):
        n_u = n_feasible[k, mp]
        if n_u == 0:
            out[mp] = penalty
            continue
        jl = jlo_next[mp]
        jh = jhi_next[mp]
        if kind == KIND_ADDITIVE:
            for j in range(n_u):
                buf[j] = x + drive[k, mp, j]
        else:
            for j in range(n_u):
                p = drive[k, mp, j]
                pos = p > 0.0
                r4 = r4d if pos else r4c
                g = gd if pos else gc
                imax = i_max_dis if pos else i_max_chg
                ib = (voc - math.sqrt(voc2 - r4 * p)) * g
                xn = x - ib * dt_over_q
                buf[j] = nan if abs(ib) > imax else xn
        best = penalty
        if fast:
            # plain interpolation: with lines, the rows were prepared by ``line_rows``. The
            # cell and the position in it first, for all controls (branch-free: vectorised;
            # cell -1 marks a next state out of range), then the lookup and the min
            for j in range(n_u):
                xn = buf[j]
                ok = (xn >= lo_ok) & (xn <= hi_ok)
                xq = xn if ok else lo_next
                xq = lo_next if xq < lo_next else xq
                xq = hi_next if xq > hi_next else xq
                sv = (xq - gx0n) * inv_h
                i0 = int(sv)
                i0 = 0 if i0 < 0 else i0
                i0 = last if i0 > last else i0
                ibuf[j] = i0 if ok else -1
                buf[j] = sv - i0
            for j in range(n_u):
                i0 = ibuf[j]
                if i0 < 0:
                    continue
                ja = jnext[mp, i0]
                v = cost[k, mp, j] + ja + (jnext[mp, i0 + 1] - ja) * buf[j]
                if v < best:
                    best = v
        else:
            for j in range(n_u):
                xn = buf[j]
                if not (xn >= lo_ok and xn <= hi_ok):
                    continue
                v = cost[k, mp, j] + lookup(
                    xn, jnext[mp], jl, jh, lo_next, hi_next, gx0n, ghn, n_x, use_lines
                )
                if v < best:
                    best = v
        out[mp] = best


@njit(inline="always", fastmath=False, error_model="numpy")
def _battery_next(x, voc, voc2, r4, g, imax, p, dt_over_q, lo_ok, hi_ok):
    """Next state under battery power ``p`` and whether it is feasible (``transition``'s
    arithmetic, branch-free; ``r4 = 4 R``, ``g = eta / (2 R)`` of the power's sign)."""
    ib = (voc - math.sqrt(voc2 - r4 * p)) * g
    xn = x - ib * dt_over_q
    return xn, (abs(ib) <= imax) & (xn >= lo_ok) & (xn <= hi_ok)


@njit(inline="always", fastmath=False, error_model="numpy")
def _next_state(kind, x, voc, voc2, r4, g, imax, p, dt_over_q, lo_ok, hi_ok):
    """Next state and whether it is feasible under either transition kind (the scalar loops;
    the vectorised ones keep one loop per kind)."""
    if kind == KIND_ADDITIVE:
        xn = x + p
        return xn, (xn >= lo_ok) & (xn <= hi_ok)
    return _battery_next(x, voc, voc2, r4, g, imax, p, dt_over_q, lo_ok, hi_ok)


@njit(inline="always", fastmath=False, error_model="numpy")
def _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last):
    """Cell index (in 0..last) of the next state and the position in it (``lookup``'s
    arithmetic, branch-free; an infeasible next state gets cell 0, to be masked by ``ok``)."""
    xq = xn if ok else lo_next
    xq = lo_next if xq < lo_next else xq
    xq = hi_next if xq > hi_next else xq
    sv = (xq - gx0n) * inv_h
    i0 = int(sv)
    i0 = 0 if i0 < 0 else i0
    i0 = last if i0 > last else i0
    return i0, sv - i0


@njit(inline="always", fastmath=False, error_model="numpy")
def _near_value(seg, ii, sv, fo, ok, top, c):
    """c + the cost-to-go at the next cell position ``sv`` (``lookup``'s units: cells of the
    next grid) when its cell is the base cell ``fo`` of state ``ii`` or the one above, and
    whether it is (``ok`` and near). All in floating point: the cell test compares ``sv``
    with the integers ``fo``, ``fo + 1``, ``fo + 2`` (exact), so that where it holds the
    cell ``int(sv)`` is ``fo`` or ``fo + 1`` without clamping (``sv < top``: below the last
    grid point) and the value is ``_cell`` + ``lookup``'s arithmetic to the bit. Three
    contiguous loads and selects; no conversion to an integer (which made the loop 1.7x
    slower than this one, 2026-12-25)."""
    f1 = fo + 1.0
    z = sv < f1
    near = ok & (sv >= fo) & (sv < f1 + 1.0) & (sv < top)
    j1 = seg[ii + 1]
    j2 = seg[ii + 2]
    j3 = seg[ii + 3]
    ja = j1 if z else j2
    jb = j2 if z else j3
    t = sv - (fo if z else f1)
    return c + ja + (jb - ja) * t, near


@njit(inline="always", fastmath=False, error_model="numpy")
def _keep_lookup(best, ii, c, jrow, i0, t):
    """best[ii] = min(best[ii], c + the cost-to-go at position ``t`` of cell ``i0`` of ``jrow``)
    (``lookup``'s interpolation without the lines: the scalar passes of ``block_best``)."""
    ja = jrow[i0]
    v = c + ja + (jrow[i0 + 1] - ja) * t
    if v < best[ii]:
        best[ii] = v


@njit(inline="always", fastmath=False, error_model="numpy")
def _position(xn, lo_next, hi_next, gx0n, inv_h):
    """The next state's position in cells of the next grid, clamped to the lines as ``_cell``
    clamps it (the same arithmetic)."""
    xq = lo_next if xn < lo_next else xn
    xq = hi_next if xq > hi_next else xq
    return (xq - gx0n) * inv_h


@njit(cache=True, fastmath=False, error_model="numpy")
def _cells(
    kind, xs, voc, voc2, r4, g, imax, p, nb, dt_over_q, lo_ok, hi_ok, lo_next, hi_next, gx0n, inv_h,
    last, ibuf, tbuf,
):  # fmt: skip
    """Cell index (-1: infeasible) and position in it of the next state of each of the block's
    ``nb`` states under one control ``p`` (branch-free loops: vectorised), with the
    arithmetic of ``best_per_mode``. One loop per transition kind, so that each vectorises."""
    if kind == KIND_ADDITIVE:
        for ii in range(nb):
            xn = xs[ii] + p
            ok = (xn >= lo_ok) & (xn <= hi_ok)
            i0, t = _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last)
            ibuf[ii] = i0 if ok else -1
            tbuf[ii] = t
        return
    for ii in range(nb):
        xn, ok = _battery_next(
            xs[ii], voc[ii], voc2[ii], r4[ii], g[ii], imax, p, dt_over_q, lo_ok, hi_ok
        )
        i0, t = _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last)
        ibuf[ii] = i0 if ok else -1
        tbuf[ii] = t


@njit(cache=True, fastmath=False, error_model="numpy")
def _shifted(
    kind, xs, voc, voc2, r4, g, imax, p, c, nb, dt_over_q, lo_ok, hi_ok, lo_next, hi_next, gx0n,
    inv_h, last, seg, off, best,
):  # fmt: skip
    """best[ii] = min(best[ii], c + cost-to-go at the next state) for a block under one
    control ``p``, where the next cell of state ii is ``ii + off`` or the one above.

    ``seg[q]`` is the cost-to-go at cell ``q + off - 1`` (the padded row, so every load is in
    bounds); the cell is picked by selects from contiguous loads and the cell test is done in
    floating point (``_near_value``), so the loop vectorises. Returns the number of feasible
    states not handled here (farther off, or on the last grid point), which ``_far`` does with
    ``_cell`` and ``lookup``'s arithmetic. One loop per transition kind, so that each
    vectorises."""
    nbad = 0
    top = float(last + 1)
    foff = float(off)
    if kind == KIND_ADDITIVE:
        for ii in range(nb):
            xn = xs[ii] + p
            ok = (xn >= lo_ok) & (xn <= hi_ok)
            sv = _position(xn, lo_next, hi_next, gx0n, inv_h)
            v, near = _near_value(seg, ii, sv, foff + ii, ok, top, c)
            bq = best[ii]
            best[ii] = v if (near & (v < bq)) else bq
            nbad += ok & (not near)
        return nbad
    for ii in range(nb):
        xn, ok = _battery_next(
            xs[ii], voc[ii], voc2[ii], r4[ii], g[ii], imax, p, dt_over_q, lo_ok, hi_ok
        )
        sv = _position(xn, lo_next, hi_next, gx0n, inv_h)
        v, near = _near_value(seg, ii, sv, foff + ii, ok, top, c)
        bq = best[ii]
        best[ii] = v if (near & (v < bq)) else bq
        nbad += ok & (not near)
    return nbad


@njit(cache=True, fastmath=False, error_model="numpy")
def _far(
    kind, xs, voc, voc2, r4, g, imax, p, c, nb, dt_over_q, lo_ok, hi_ok, lo_next, hi_next, gx0n,
    inv_h, last, seg, off, jrow, best,
):  # fmt: skip
    """The states ``_shifted`` left (feasible, not near): the same next state and cell test
    (the same arithmetic, so the same split), then ``_cell`` and the interpolation of
    ``lookup`` on ``jrow``, a scalar loop."""
    top = float(last + 1)
    foff = float(off)
    for ii in range(nb):
        xn, ok = _next_state(
            kind, xs[ii], voc[ii], voc2[ii], r4[ii], g[ii], imax, p, dt_over_q, lo_ok, hi_ok
        )
        if not ok:
            continue
        sv = _position(xn, lo_next, hi_next, gx0n, inv_h)
        _, near = _near_value(seg, ii, sv, foff + ii, ok, top, c)
        if near:
            continue
        i0, t = _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last)
        _keep_lookup(best, ii, c, jrow, i0, t)


# margin [cells] of the feasible runs (``_run_range``): the rounding of a next state's position
# is of the order of 1e-15 of the terms it is computed from, so the margin is 1e-6 cells plus
# 1e-9 of those terms (``_run_range``'s ``scale``)
RUN_MARGIN_CELLS = 1e-6
RUN_MARGIN_REL = 1e-9
# fewer states in a run: the block's tested loops take them all
RUN_MIN_STATES = 8


@njit(cache=True, fastmath=False, error_model="numpy")
def _run(kind, xs, voc, voc2, r4, g, p, c, i_lo, i_hi, dt_over_q, gx0n, inv_h, seg, off, best,
         two):  # fmt: skip
    """best[ii] = min(best[ii], c + cost-to-go at the next state) for the states ``i_lo ..
    i_hi - 1`` of a block that ``_run_range`` has shown to be feasible, inside the next grid
    (no clamping), below its last point and in the cell ``ii + off`` (``two``: that cell or
    the one above): ``_shifted``'s arithmetic without its tests, so the same bits. ``seg`` and
    ``off`` as in ``_shifted``. The loops run from 0 over views that start at ``i_lo``: an
    index that numba cannot prove non-negative gets a wraparound test, which stopped the loop
    from vectorising (3.2 against 0.37 ns per state and control, 2026-12-25)."""
    n = i_hi - i_lo
    if n <= 0:
        return
    x_ = xs[i_lo:i_hi]
    v_ = voc[i_lo:i_hi]
    v2_ = voc2[i_lo:i_hi]
    s_ = seg[i_lo:]
    b_ = best[i_lo:i_hi]
    foff = float(off + i_lo)  # an integer: foff + ii is the exact float(off + i_lo + ii)
    if kind == KIND_ADDITIVE:
        if two:
            for ii in range(n):
                sv = (x_[ii] + p - gx0n) * inv_h
                v, _ = _near_value(s_, ii, sv, foff + ii, True, np.inf, c)
                bq = b_[ii]
                b_[ii] = v if v < bq else bq
            return
        for ii in range(n):
            sv = (x_[ii] + p - gx0n) * inv_h
            ja = s_[ii + 1]
            v = c + ja + (s_[ii + 2] - ja) * (sv - (foff + ii))
            bq = b_[ii]
            b_[ii] = v if v < bq else bq
        return
    r_ = r4[i_lo:i_hi]
    g_ = g[i_lo:i_hi]
    if two:
        for ii in range(n):
            ib = (v_[ii] - math.sqrt(v2_[ii] - r_[ii] * p)) * g_[ii]
            sv = (x_[ii] - ib * dt_over_q - gx0n) * inv_h
            v, _ = _near_value(s_, ii, sv, foff + ii, True, np.inf, c)
            bq = b_[ii]
            b_[ii] = v if v < bq else bq
        return
    for ii in range(n):
        ib = (v_[ii] - math.sqrt(v2_[ii] - r_[ii] * p)) * g_[ii]
        sv = (x_[ii] - ib * dt_over_q - gx0n) * inv_h
        ja = s_[ii + 1]
        v = c + ja + (s_[ii + 2] - ja) * (sv - (foff + ii))
        bq = b_[ii]
        b_[ii] = v if v < bq else bq


@njit(cache=True, fastmath=False, error_model="numpy")
def _tested(
    kind, xs, voc, voc2, r4, g, imax, p, c, i_lo, i_hi, dt_over_q, lo_ok, hi_ok, lo_next, hi_next,
    gx0n, inv_h, last, jrow, best,
):  # fmt: skip
    """best[ii] = min(best[ii], c + cost-to-go at the next state) for the states ``i_lo ..
    i_hi - 1`` with every test, one state at a time: ``_next_state``, ``_cell`` and the
    interpolation of ``_far`` (which gives the bits of ``_shifted`` for a near state too: the
    same position, the same cell, ``sv - i0`` the same as ``sv - fo``)."""
    for ii in range(i_lo, i_hi):
        xn, ok = _next_state(
            kind, xs[ii], voc[ii], voc2[ii], r4[ii], g[ii], imax, p, dt_over_q, lo_ok, hi_ok
        )
        if not ok:
            continue
        i0, t = _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last)
        _keep_lookup(best, ii, c, jrow, i0, t)


@njit(cache=True, fastmath=False, error_model="numpy")
def _run_premise(xs, voc, voc2, r4d, r4c, gd, gc, nb, gx0n, inv_h, i_a):
    """What ``_run_range`` needs of a block, once per block: the bounds of the grids' part of
    the offset, ``A = (x - gx0n)/h_next - (i_a + ii)``, over its states, and whether the
    current is monotone in the state along it for a discharge and for a charge power.

    ``Ib = 2 P / (Voc + sqrt(Voc^2 - 4 R P))`` (times eta for a charge) falls in magnitude
    as Voc rises, and for a discharge rises with R_dis, for a charge falls with R_chg. So
    with the OCV and its square monotone along the block (one way or the other), the
    discharge current is monotone where R_dis moves against the OCV (or is constant), the
    charge current where R_chg moves with it (DPM's pack: Voc and R_chg rising, R_dis
    falling with SOC; shev's: constant resistances). The terms as the kernel stores them:
    ``r4 = 4 R`` and ``g = eta / (2 R)``, each checked. Counting loops, so that they
    vectorise. Returns ``(a_lo, a_hi, runs for discharge powers, runs for charge powers)``."""
    a_lo = np.inf
    a_hi = -np.inf
    for ii in range(nb):
        a = (xs[ii] - gx0n) * inv_h - (i_a + ii)
        a_lo = min(a_lo, a)
        a_hi = max(a_hi, a)
    m = nb - 1
    v1 = voc[1:nb]
    v0 = voc[0:m]
    w1 = voc2[1:nb]
    w0 = voc2[0:m]
    n_up = 0  # steps along which the OCV and its square do not fall
    n_down = 0  # ... do not rise
    for ii in range(m):
        n_up += (v1[ii] >= v0[ii]) & (w1[ii] >= w0[ii])
        n_down += (v1[ii] <= v0[ii]) & (w1[ii] <= w0[ii])
    rd1 = r4d[1:nb]
    rd0 = r4d[0:m]
    gd1 = gd[1:nb]
    gd0 = gd[0:m]
    rc1 = r4c[1:nb]
    rc0 = r4c[0:m]
    gc1 = gc[1:nb]
    gc0 = gc[0:m]
    d_fall = 0  # steps along which R_dis does not rise (r4 does not rise, g does not fall)
    d_rise = 0
    c_fall = 0
    c_rise = 0
    for ii in range(m):
        d_fall += (rd1[ii] <= rd0[ii]) & (gd1[ii] >= gd0[ii])
        d_rise += (rd1[ii] >= rd0[ii]) & (gd1[ii] <= gd0[ii])
        c_fall += (rc1[ii] <= rc0[ii]) & (gc1[ii] >= gc0[ii])
        c_rise += (rc1[ii] >= rc0[ii]) & (gc1[ii] <= gc0[ii])
    up = n_up == m
    down = n_down == m
    run_dis = (up and d_fall == m) or (down and d_rise == m)
    run_chg = (up and c_rise == m) or (down and c_fall == m)
    return a_lo, a_hi, run_dis, run_chg


@njit(cache=True, fastmath=False, error_model="numpy")
def _run_range(kind, xs, voc, voc2, r4, g, imax, p, nb, dt_over_q, inv_h, i_a, a_lo, a_hi, s_lo,
               s_hi, s_out_lo, s_out_hi, scale):  # fmt: skip
    """The run of a block's states that ``_run`` may take under one control ``p``, from the
    block's two end states alone: (first, end, off, two), end <= first when there is none.

    The premise (``_run_premise``, per block): the current is monotone in the state along the
    block (the OCV monotone, the resistance constant or moving the right way). Then the next
    position's offset from the state's index,
    ``sv - (i_a + ii) = A(ii) + B(ii)``, is bounded by the ends: ``A`` (the grids' part,
    ``(x - gx0n)/h_next - (i_a + ii)``, no control in it) lies in ``[a_lo, a_hi]``, measured
    at every state of the block, and ``B = -Ib dt/Q / h_next`` (``p / h_next``: additive) is
    monotone, so it lies between its end values; widened by a margin far above the rounding
    (``RUN_MARGIN_*``, ``scale``: the size of the terms). From those bounds: the cell
    (``off`` + ii, or that and the one above: ``two``) and the states whose position lies
    above ``s_lo`` and below ``s_hi`` (the positions of the lowest and highest next state
    that is feasible, inside the next grid without clamping and below its last point: a
    position is non-decreasing in the next state, so above ``s_lo`` means feasible), with
    the current limit met at both ends (the current is monotone). A square root argument
    under 1e-6 of Voc^2 at an end (near the deliverable power, where its rounding grows) or
    a spread of two cells or more gives no run.

    Also ``(out_lo, out_hi)``: the states below ``out_lo`` and from ``out_hi`` on have no
    feasible next state (their positions lie below ``s_out_lo`` or above ``s_out_hi``, the
    positions of the state bounds: the next state is outside them), so that only the few
    states between them and the run need the per-state tests (``_tested``). Returns
    ``(first, end, off, two, out_lo, out_hi)``."""
    e1 = nb - 1
    if kind == KIND_ADDITIVE:
        b0 = p * inv_h
        b1 = b0
    else:
        w0 = voc2[0] - r4[0] * p
        w1 = voc2[e1] - r4[e1] * p
        if not (w0 >= 1e-6 * voc2[0] and w1 >= 1e-6 * voc2[e1]):
            return 0, 0, 0, False, 0, nb
        ib0 = (voc[0] - math.sqrt(w0)) * g[0]
        ib1 = (voc[e1] - math.sqrt(w1)) * g[e1]
        if not (abs(ib0) * (1.0 + 1e-9) <= imax and abs(ib1) * (1.0 + 1e-9) <= imax):
            return 0, 0, 0, False, 0, nb
        b0 = -(ib0 * dt_over_q) * inv_h
        b1 = -(ib1 * dt_over_q) * inv_h
    return _run_bounds(b0, b1, nb, i_a, a_lo, a_hi, s_lo, s_hi, s_out_lo, s_out_hi, scale)


@njit(cache=True, fastmath=False, error_model="numpy")
def _run_ends(kind, p_row, n_u, voc, voc2, r4d, r4c, gd, gc, nb, i_max_dis, i_max_chg, dt_over_q,
              inv_h, out):  # fmt: skip
    """``B`` at the block's two end states under every control (``out[0, j]``, ``out[1, j]``),
    NaN where ``_run_range`` gives no run for them (its tests, its arithmetic), in one loop
    over the controls, which vectorises (``block_best``; ``_run_range`` is the same for one
    control)."""
    e1 = nb - 1
    nan = np.nan
    for j in range(n_u):
        p = p_row[j]
        if kind == KIND_ADDITIVE:
            b = p * inv_h
            out[0, j] = b
            out[1, j] = b
            continue
        pos = p > 0.0
        r40 = r4d[0] if pos else r4c[0]
        r41 = r4d[e1] if pos else r4c[e1]
        g0 = gd[0] if pos else gc[0]
        g1 = gd[e1] if pos else gc[e1]
        imax = i_max_dis if pos else i_max_chg
        w0 = voc2[0] - r40 * p
        w1 = voc2[e1] - r41 * p
        ok = (w0 >= 1e-6 * voc2[0]) & (w1 >= 1e-6 * voc2[e1])
        ib0 = (voc[0] - math.sqrt(max(w0, 0.0))) * g0
        ib1 = (voc[e1] - math.sqrt(max(w1, 0.0))) * g1
        ok &= (abs(ib0) * (1.0 + 1e-9) <= imax) & (abs(ib1) * (1.0 + 1e-9) <= imax)
        out[0, j] = -(ib0 * dt_over_q) * inv_h if ok else nan
        out[1, j] = -(ib1 * dt_over_q) * inv_h if ok else nan


@njit(cache=True, fastmath=False, error_model="numpy")
def _run_bounds(b0, b1, nb, i_a, a_lo, a_hi, s_lo, s_hi, s_out_lo, s_out_hi, scale):
    """``_run_range`` from the end values ``b0``, ``b1`` of ``B`` on (NaN: no run)."""
    if not (b0 == b0 and b1 == b1):
        return 0, 0, 0, False, 0, nb
    mu = RUN_MARGIN_CELLS + RUN_MARGIN_REL * (scale + abs(b0) + abs(b1))
    d_lo = a_lo + min(b0, b1) - mu
    d_hi = a_hi + max(b0, b1) + mu
    if not (abs(d_lo) < 1e15 and abs(d_hi) < 1e15):
        return 0, 0, 0, False, 0, nb
    fl = math.floor(d_lo)
    if not d_hi < fl + 2.0:
        return 0, 0, 0, False, 0, nb
    two = not d_hi < fl + 1.0
    fnb = float(nb)
    # first: i_a + ii + d_lo > s_lo; end: i_a + ii + d_hi < s_hi
    first = int(min(max(math.floor(s_lo - i_a - d_lo) + 1.0, 0.0), fnb))
    end = int(min(max(math.ceil(s_hi - i_a - d_hi), 0.0), fnb))
    # out below: i_a + ii + d_hi < s_out_lo; out above: i_a + ii + d_lo > s_out_hi
    out_lo = int(min(max(math.ceil(s_out_lo - i_a - d_hi), 0.0), fnb))
    out_hi = int(min(max(math.floor(s_out_hi - i_a - d_lo) + 1.0, 0.0), fnb))
    return first, end, int(fl), two, min(out_lo, first), max(out_hi, end)


@njit(cache=True, fastmath=False, error_model="numpy")
def _state_cells(
    kind, p_row, n_u, x, voc, voc2, r4d, r4c, gd, gc, i_max_dis, i_max_chg, dt_over_q, lo_ok, hi_ok,
    lo_next, hi_next, gx0n, inv_h, last, out,
):  # fmt: skip
    """out[j] = the next cell of one state (``x`` and its battery terms) under each control
    ``p_row[j]``, -1 where infeasible: ``_battery_next`` and ``_cell`` over the controls in one
    loop (vectorised), for the base shifts of ``block_best``, which took them one control at a
    time (scalar square roots: 15 % of shev's backward pass, 2026-12-25)."""
    for j in range(n_u):
        p = p_row[j]
        pos = p > 0.0
        r4 = r4d if pos else r4c
        g = gd if pos else gc
        imax = i_max_dis if pos else i_max_chg
        xn, ok = _next_state(kind, x, voc, voc2, r4, g, imax, p, dt_over_q, lo_ok, hi_ok)
        i0, _ = _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last)
        out[j] = i0 if ok else -1


@njit(cache=True, fastmath=False, error_model="numpy")
def block_best(
    kind, p_row, c_row, n_u, xs, voc, voc2, r4d, r4c, gd, gc, nb, i_max_dis, i_max_chg, dt_over_q,
    jrow, lo_ok, hi_ok, lo_next, hi_next, gx0n, inv_h, last, penalty, best, ibuf, tbuf, jpad, i_a,
    shifted, fast, jl, jh, ghn, use_lines, cells,
):  # fmt: skip
    """best[ii] = min(penalty, min over u of cost + cost-to-go(next state)) for the block of
    states ``xs`` (grid indices ``i_a ..``), one next mode, in the backward pass.

    Not ``fast`` (lines with no grid node between them): each feasible next state is looked up
    by ``lookup`` with the lines (``jl``, ``jh``: the boundary states' costs; ``ghn``: the next
    grid's step), a scalar loop.

    One control at a time, the inner loops run over the block's states (long loops, the
    control's power and cost hoisted). ``shifted``: the next stage's grid has this stage's
    step, so a control moves the block's states by a number of cells that changes by a cell or
    so along the block (``_shifted``: one vectorised loop, the base shift the smallest at the
    block's middle and end states, the cell test in floating point); the states it leaves get
    a scalar lookup (``_far``), and every state when not ``shifted`` the cell pass (vectorised)
    and a scalar lookup. ``jpad``: the cost-to-go row with ``n_x`` cells
    of padding on each side. Every path does the arithmetic of ``best_per_mode`` and keeps the
    first minimum over the controls in their order, so the values are the same bits.
    """
    n_x = jrow.size
    for ii in range(nb):
        best[ii] = penalty
    mid0 = nb // 2
    # the runs (``_run_range``): the premise per sign of the power, the grids' offsets A, the
    # positions of the lowest and highest feasible next state
    run_dis = False
    run_chg = False
    a_lo = np.inf
    a_hi = -np.inf
    s_lo = 0.0
    s_hi = 0.0
    s_out_lo = 0.0
    s_out_hi = 0.0
    scale = 0.0
    if shifted and fast and nb >= 2:
        a_lo, a_hi, run_dis, run_chg = _run_premise(
            xs, voc, voc2, r4d, r4c, gd, gc, nb, gx0n, inv_h, i_a
        )
        additive = kind == KIND_ADDITIVE
        run_dis |= additive
        run_chg |= additive
        s_lo = (max(lo_ok, lo_next) - gx0n) * inv_h
        s_hi = min((min(hi_ok, hi_next) - gx0n) * inv_h, float(last + 1))
        s_out_lo = (lo_ok - gx0n) * inv_h
        s_out_hi = (hi_ok - gx0n) * inv_h
        scale = n_x + (abs(xs[0]) + abs(xs[nb - 1]) + abs(gx0n)) * inv_h
        scale += abs(a_lo) + abs(a_hi)
        if not additive:
            vmax = max(abs(voc[0]), abs(voc[nb - 1]))
            gmax = max(abs(gd[0]), abs(gd[nb - 1]), abs(gc[0]), abs(gc[nb - 1]))
            scale += vmax * gmax * dt_over_q * inv_h
    cells_done = False
    ends_done = False
    ends = np.empty((2, n_u))
    for j in range(n_u):
        p = p_row[j]
        c = c_row[j]
        pos = p > 0.0
        r4 = r4d if pos else r4c
        g = gd if pos else gc
        imax = i_max_dis if pos else i_max_chg
        if not fast:
            for ii in range(nb):
                xn, ok = _next_state(
                    kind, xs[ii], voc[ii], voc2[ii], r4[ii], g[ii], imax, p, dt_over_q, lo_ok,
                    hi_ok,
                )  # fmt: skip
                if not ok:
                    continue
                v = c + lookup(xn, jrow, jl, jh, lo_next, hi_next, gx0n, ghn, n_x, use_lines)
                if v < best[ii]:
                    best[ii] = v
            continue
        if shifted and (run_dis if pos else run_chg):
            # a run of states with no tests (``_run_range``, ``_run``); the block's other
            # states by ``_shifted`` (and ``_far``) with the run's cell offset
            if not ends_done:
                _run_ends(
                    kind, p_row, n_u, voc, voc2, r4d, r4c, gd, gc, nb, i_max_dis, i_max_chg,
                    dt_over_q, inv_h, ends,
                )  # fmt: skip
                ends_done = True
            first, end, fl, two, out_lo, out_hi = _run_bounds(
                ends[0, j], ends[1, j], nb, i_a, a_lo, a_hi, s_lo, s_hi, s_out_lo, s_out_hi,
                scale,
            )  # fmt: skip
            base = n_x + i_a + fl
            if end - first >= RUN_MIN_STATES and base >= 1 and base + nb + 2 <= jpad.size:
                _run(
                    kind, xs, voc, voc2, r4, g, p, c, first, end, dt_over_q, gx0n, inv_h,
                    jpad[base - 1 : base + nb + 2], i_a + fl, best, two,
                )  # fmt: skip
                for lo_i, hi_i in ((out_lo, first), (end, out_hi)):
                    if hi_i > lo_i:
                        _tested(
                            kind, xs, voc, voc2, r4, g, imax, p, c, lo_i, hi_i, dt_over_q,
                            lo_ok, hi_ok, lo_next, hi_next, gx0n, inv_h, last, jrow, best,
                        )  # fmt: skip
                continue
        if shifted and not cells_done:
            # the cells of the middle and the end states under every control, in three
            # vectorised loops (``_state_cells``; the same arithmetic as one control at a
            # time), when the first control without a run needs them
            for r, e in enumerate((mid0, 0, nb - 1)):
                _state_cells(
                    kind, p_row, n_u, xs[e], voc[e], voc2[e], r4d[e], r4c[e], gd[e], gc[e],
                    i_max_dis, i_max_chg, dt_over_q, lo_ok, hi_ok, lo_next, hi_next, gx0n,
                    inv_h, last, cells[r],
                )  # fmt: skip
            cells_done = True
        if shifted:
            # the base shift: the smallest of the shifts of the block's middle state (or the
            # feasible state nearest above it) and its two end states; the shift changes by
            # a cell or so along a block, so most states are 0 or 1 off it (the others go to
            # the scalar pass below)
            i0m = cells[0, j]
            mid = mid0
            for q in range(1, nb if i0m < 0 else 1):  # the nearest feasible state above
                mid = (nb // 2 + q) % nb
                xn, ok = _next_state(
                    kind, xs[mid], voc[mid], voc2[mid], r4[mid], g[mid], imax, p, dt_over_q,
                    lo_ok, hi_ok,
                )  # fmt: skip
                if ok:
                    i0m, _ = _cell(xn, ok, lo_next, hi_next, gx0n, inv_h, last)
                    break
            if i0m < 0:
                continue  # no state of the block has a feasible next state
            sh = i0m - (i_a + mid)
            for r, e in ((1, 0), (2, nb - 1)):
                i0e = cells[r, j]
                if i0e >= 0:
                    sh = min(sh, i0e - (i_a + e))
            base = n_x + i_a + sh  # padded index of the cell of state 0 of the block
            if base >= 1 and base + nb + 2 <= jpad.size:
                seg = jpad[base - 1 : base + nb + 2]
                nbad = _shifted(
                    kind, xs, voc, voc2, r4, g, imax, p, c, nb, dt_over_q, lo_ok, hi_ok, lo_next,
                    hi_next, gx0n, inv_h, last, seg, i_a + sh, best,
                )  # fmt: skip
                if nbad > 0:
                    _far(
                        kind, xs, voc, voc2, r4, g, imax, p, c, nb, dt_over_q, lo_ok, hi_ok,
                        lo_next, hi_next, gx0n, inv_h, last, seg, i_a + sh, jrow, best,
                    )  # fmt: skip
                continue
        _cells(
            kind, xs, voc, voc2, r4, g, imax, p, nb, dt_over_q, lo_ok, hi_ok, lo_next, hi_next,
            gx0n, inv_h, last, ibuf, tbuf,
        )  # fmt: skip
        for ii in range(nb):
            i0 = ibuf[ii]
            if i0 < 0:
                continue
            _keep_lookup(best, ii, c, jrow, i0, tbuf[ii])


@njit(cache=True, fastmath=False, error_model="numpy")
def line_rows(jnext, jlo, jhi, lo_n, hi_n, x0n, hn, n_x):
    """Make plain interpolation of ``jnext`` equal ``lookup`` with the lines (fixed grid).

    The grid node just below the lower line gets the value on the straight line through
    (lo_n, jlo) and the first node above it, so that interpolating in that cell between
    lo_n and the node gives the boundary-line value; likewise above the upper line. Returns
    False when no grid node lies between the lines (then ``lookup`` is needed).
    """
    if hn <= 0.0:
        return False
    a = int(math.ceil((lo_n - x0n) / hn - TOL_STEPS))
    b = int(math.floor((hi_n - x0n) / hn + TOL_STEPS))
    a = max(a, 0)
    b = min(b, n_x - 1)
    if a > b:
        return False
    n_m = jnext.shape[0]
    ga = x0n + a * hn
    gb = x0n + b * hn
    da = ga - lo_n
    db = hi_n - gb
    # a line within 1e-6 cells of its node: the sliver in between takes the node's value
    # (the exact construction would amplify rounding by 1/da)
    for m in range(n_m):
        if a >= 1:
            if da > 1e-6 * hn:
                jnext[m, a - 1] = jnext[m, a] + (jlo[m] - jnext[m, a]) * (hn / da)
            else:
                jnext[m, a - 1] = jnext[m, a]
        if b <= n_x - 2:
            if db > 1e-6 * hn:
                jnext[m, b + 1] = jnext[m, b] + (jhi[m] - jnext[m, b]) * (hn / db)
            else:
                jnext[m, b + 1] = jnext[m, b]
    return True


@njit(cache=True, fastmath=False, error_model="numpy")
def state_terms(x0, h, n_x, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, terms):
    """Per grid state ``x0 + i h`` the terms of the battery transition that depend on the state
    alone (rows: x, Voc, Voc^2, 4 R_dis, 4 R_chg, 1/(2 R_dis), eta_chg/(2 R_chg)), with the
    arithmetic of ``best_per_mode``. The backward pass computes them again only when the
    stage's grid changes (every stage with the lines' grids, once with a fixed grid)."""
    for i in range(n_x):
        x = x0 + i * h
        voc, rd, rc = battery_terms(x, bp, voc_bp, rdis_bp, rchg_bp)
        terms[0, i] = x
        terms[1, i] = voc
        terms[2, i] = voc * voc
        terms[3, i] = 4.0 * rd
        terms[4, i] = 4.0 * rc
        terms[5, i] = 1.0 / (2.0 * rd)
        terms[6, i] = eta_chg / (2.0 * rc)


@njit(parallel=True, cache=True, fastmath=False, error_model="numpy")
def _stage_blocks(
    k, a, b, kind, drive_c, cost_c, n_feasible, dt_over_q, terms, i_max_dis, i_max_chg, x_min,
    x_max, h, n_x, allowed, switch, lo_n, hi_n, use_lines, penalty, gx0, gh, jnext, jpad, J,
    n_threads, fast, jlo_next, jhi_next,
):  # fmt: skip
    """Stage k of the backward pass: the states ``a..b`` in one block per thread
    (``block_best``), the others at ``penalty``. ``fast``: the rows of ``jnext`` need no line
    handling (``line_rows``); else every next state is looked up with the lines (``lookup``,
    with the boundary states' costs ``jlo_next``, ``jhi_next``). ``terms``: ``state_terms`` of this
    stage's grid. ``jnext`` holds J[k+1] (rows ready for
    plain interpolation); ``jpad`` is filled here from it when the grid step does not change
    between the stages (the shifted lookup)."""
    n_m = jnext.shape[0]
    for i in range(n_x):
        if i < a or i > b:
            for m in range(n_m):
                J[k, m, i] = penalty
    tol = TOL_STEPS * h
    lo_ok = x_min - tol
    hi_ok = x_max + tol
    if use_lines:
        lo_ok = max(lo_ok, lo_n - tol)
        hi_ok = min(hi_ok, hi_n + tol)
    ghn = gh[k + 1]
    inv_h = 1.0 / ghn if ghn > 0.0 else 0.0
    # the same step: along a block of n_x states the cells drift by under a quarter cell
    shifted = fast and ghn > 0.0 and abs(gh[k] - ghn) * (n_x - 1) <= 0.25 * ghn
    if shifted:
        for m in range(n_m):
            for i in range(n_x):
                jpad[m, n_x + i] = jnext[m, i]
    n_c = max(n_threads, 1)
    span = b - a + 1
    for c in prange(n_c):
        i_a = a + (span * c) // n_c
        nb = a + (span * (c + 1)) // n_c - i_a
        if nb <= 0:
            continue
        i_b = i_a + nb
        xs = terms[0, i_a:i_b]
        vv = terms[1, i_a:i_b]
        vv2 = terms[2, i_a:i_b]
        r4d = terms[3, i_a:i_b]
        r4c = terms[4, i_a:i_b]
        gd = terms[5, i_a:i_b]
        gc = terms[6, i_a:i_b]
        ibuf = np.empty(nb, np.int64)
        tbuf = np.empty(nb)
        qq = np.empty((n_m, nb))
        cells = np.empty((3, drive_c.shape[2]), np.int64)
        for mp in range(n_m):
            block_best(
                kind, drive_c[k, mp], cost_c[k, mp], n_feasible[k, mp], xs, vv, vv2, r4d, r4c, gd,
                gc, nb, i_max_dis, i_max_chg, dt_over_q, jnext[mp], lo_ok, hi_ok, lo_n, hi_n,
                gx0[k + 1], inv_h, n_x - 2, penalty, qq[mp], ibuf, tbuf, jpad[mp], i_a, shifted,
                fast, jlo_next[mp], jhi_next[mp], ghn, use_lines, cells,
            )  # fmt: skip
        for ii in range(nb):
            for m in range(n_m):
                v = penalty
                for mp in range(n_m):
                    if allowed[m, mp]:
                        w = switch[m, mp] + qq[mp, ii]
                        if w < v:
                            v = w
                J[k, m, i_a + ii] = min(v, penalty)


@njit(cache=True, fastmath=False, error_model="numpy")
def backward(
    kind, drive, cost, reason, dt_over_q, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis,
    i_max_chg, x_min, h, n_x, allowed, switch, lines_lo, lines_hi, use_lines, penalty, i_first,
    i_last, gx0, gh, lines_grid, J, Jlo, Jhi, n_threads,
):  # fmt: skip
    """Backward recursion over all stages; J[N], Jlo[N], Jhi[N] hold the terminal cost on entry.
    ``n_threads``: numba's thread count (the fast path makes one block of states per thread).

    The grid of stage k is ``gx0[k] + i*gh[k]`` (uniform and fixed: gx0 = x_min, gh = h; or
    spanning the boundary lines, DPM's FixedGrid = 0); ``x_min``, ``h`` are the state bounds'
    grid (bounds check, tolerances). ``lines_grid``: the stage grids span the lines (their end
    nodes are the boundary states), so the rows need no line handling.

    ``i_first[k]..i_last[k]`` is the range of grid points computed at stage k (the per-stage
    feasible bounds); the others get ``penalty``. Returns the number of state-control
    evaluations (grid points x next modes x controls, masked controls included, as DPM and
    DynaProg count them) and the number actually computed (table-masked controls skipped).
    """
    n_stages = drive.shape[0]
    n_m = drive.shape[1]
    n_u = drive.shape[2]
    x_max = x_min + (n_x - 1) * h
    evals = 0
    computed = 0
    bufs = np.empty((1, n_u))  # scratch of ``best_per_mode`` at the line states
    ibufs = np.empty((1, n_u), np.int64)
    jnext = np.empty((n_m, n_x))
    jpad = np.zeros((n_m, 3 * n_x))
    terms = np.empty((7, n_x))
    terms_x0 = np.nan
    terms_h = np.nan
    # compressed tables: the table-feasible controls of each (stage, mode) first
    drive_c = np.empty_like(drive)
    cost_c = np.empty_like(cost)
    n_feasible = np.zeros((n_stages, n_m), dtype=np.int64)
    for k in range(n_stages):
        for m in range(n_m):
            c = 0
            for j in range(n_u):
                if reason[k, m, j] == 0:
                    drive_c[k, m, c] = drive[k, m, j]
                    cost_c[k, m, c] = cost[k, m, j]
                    c += 1
            n_feasible[k, m] = c
    qb = np.empty(n_m)
    for k in range(n_stages - 1, -1, -1):
        for m in range(n_m):
            for i in range(n_x):
                jnext[m, i] = J[k + 1, m, i]
        jlo_next = Jlo[k + 1].copy()
        jhi_next = Jhi[k + 1].copy()
        lo_n = lines_lo[k + 1]
        hi_n = lines_hi[k + 1]
        fast = True
        if use_lines and not lines_grid:
            fast = line_rows(jnext, jlo_next, jhi_next, lo_n, hi_n, gx0[k + 1], gh[k + 1], n_x)
        a = i_first[k]
        b = i_last[k]
        if gx0[k] != terms_x0 or gh[k] != terms_h:
            state_terms(gx0[k], gh[k], n_x, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, terms)
            terms_x0 = gx0[k]
            terms_h = gh[k]
        _stage_blocks(
            k, a, b, kind, drive_c, cost_c, n_feasible, dt_over_q[k], terms, i_max_dis, i_max_chg,
            x_min, x_max, h, n_x, allowed, switch, lo_n, hi_n, use_lines, penalty, gx0, gh, jnext,
            jpad, J, n_threads, fast, jlo_next, jhi_next,
        )  # fmt: skip
        if b >= a:
            evals += (b - a + 1) * n_m * n_u
            computed += (b - a + 1) * n_feasible[k].sum()
        if use_lines:
            for side in range(2):
                xb = lines_lo[k] if side == 0 else lines_hi[k]
                voc, rd, rc = battery_terms(xb, bp, voc_bp, rdis_bp, rchg_bp)
                best_per_mode(
                    k, xb, voc, rd, rc, kind, drive_c, cost_c, reason, dt_over_q[k], eta_chg,
                    i_max_dis, i_max_chg, x_min, x_max, h, n_x, jnext, jlo_next, jhi_next, lo_n,
                    hi_n, use_lines, penalty, qb, gx0[k + 1], gh[k + 1], bufs[0], ibufs[0],
                    n_feasible, fast,
                )  # fmt: skip
                for m in range(n_m):
                    v = penalty
                    for mp in range(n_m):
                        if allowed[m, mp]:
                            w = switch[m, mp] + qb[mp]
                            if w < v:
                                v = w
                    if side == 0:
                        Jlo[k, m] = min(v, penalty)
                    else:
                        Jhi[k, m] = min(v, penalty)
            evals += 2 * n_m * n_u
            computed += 2 * n_feasible[k].sum()
    return evals, computed


@njit(cache=True, fastmath=False, error_model="numpy")
def _extreme_next(k, x, st):
    """(lowest, highest) feasible next state from x over all modes allowed by modes_ok.

    ``st``: the stage's problem as ``boundary_lines`` packs it, ``(kind, drive, reason,
    dt_over_q, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis, i_max_chg, x_min, x_max, h,
    modes_ok)`` (one argument for the bisections that pass it on)."""
    kind, drive, reason, dt_over_q, bp, voc_bp, rdis_bp, rchg_bp = st[:8]
    eta_chg, i_max_dis, i_max_chg, x_min, x_max, h, modes_ok = st[8:]
    n_m = drive.shape[1]
    n_u = drive.shape[2]
    tol = TOL_STEPS * h
    voc, rd, rc = battery_terms(x, bp, voc_bp, rdis_bp, rchg_bp)
    lo = np.inf
    hi = -np.inf
    for mp in range(n_m):
        if not modes_ok[mp]:
            continue
        for j in range(n_u):
            if reason[k, mp, j] != 0:
                continue
            xn, rs = transition(
                kind, x, drive[k, mp, j], voc, rd, rc, eta_chg, i_max_dis, i_max_chg, dt_over_q
            )
            if rs != 0 or xn < x_min - tol or xn > x_max + tol:
                continue
            lo = min(lo, xn)
            hi = max(hi, xn)
    return lo, hi


@njit(cache=True, fastmath=False, error_model="numpy")
def _bisect_end(k, a, b, target, upper, st):
    """Bisection to machine precision. Lower end (not ``upper``): between ``a`` (fails) and
    ``b`` (holds) on "the highest next state reaches ``target``", the lowest state that holds.
    Upper end: between ``a`` (holds) and ``b`` (fails) on "the lowest next state stays below
    ``target``", the highest state that holds."""
    for _ in range(200):
        c = 0.5 * (a + b)
        if c <= a or c >= b:
            break
        lo_c, hi_c = _extreme_next(k, c, st)
        if upper:
            if lo_c <= target and hi_c >= lo_c:
                a = c
            else:
                b = c
        elif hi_c >= target and hi_c >= lo_c:
            b = c
        else:
            a = c
    return a if upper else b


@njit(cache=True, fastmath=False, error_model="numpy")
def _in_window(lo, hi, t_lo, t_hi):
    """Do the next states [lo, hi] reachable from a state meet the window [t_lo, t_hi]?"""
    return hi >= lo and hi >= t_lo and lo <= t_hi


@njit(cache=True, fastmath=False, error_model="numpy")
def _narrow_lines(k, st, t_lo, t_hi):
    """Ends of the set of states that reach [t_lo, t_hi] in one step, found without a state
    inside it: for a set narrower than the sampling (a window narrower than a grid step when
    every control leads to about the same next state, e.g. at standstill with the engine
    off). With next states non-decreasing in the state, the lower end is the first state whose
    highest next state reaches t_lo, the upper end the last whose lowest next state stays
    below t_hi: two bisections over the whole state range. ``st``: as ``_extreme_next``.
    Returns (lower, upper, found)."""
    x_min = st[11]
    x_max = st[12]
    lo, hi = _extreme_next(k, x_max, st)
    if not (hi >= lo and hi >= t_lo):
        return x_min, x_max, False
    lo, hi = _extreme_next(k, x_min, st)
    if hi >= lo and hi >= t_lo:
        xl = x_min
    else:
        xl = _bisect_end(k, x_min, x_max, t_lo, False, st)
    lo, hi = _extreme_next(k, x_max, st)
    if hi >= lo and lo <= t_hi:
        xh = x_max
    else:
        xh = _bisect_end(k, xl, x_max, t_hi, True, st)
    if xh < xl:
        return x_min, x_max, False
    lo, hi = _extreme_next(k, 0.5 * (xl + xh), st)
    return xl, xh, _in_window(lo, hi, t_lo, t_hi)


@njit(cache=True, fastmath=False, error_model="numpy")
def boundary_lines(
    kind, drive, reason, dt_over_q, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis, i_max_chg,
    x_min, h, n_x, final_lo, final_hi, n_samples, lines_lo, lines_hi,
):  # fmt: skip
    """Auxiliary backward pass of the boundary-line method (one continuous state).

    lines_lo[k] is the lowest state from which the window [lines_lo[k+1], lines_hi[k+1]] can be
    reached in one step, lines_hi[k] the highest. The set of such states is taken to be an
    interval (continuous-like controls, next state non-decreasing in x, as for a battery):
    ``n_samples`` states (then every grid point if none qualifies) locate a point inside it,
    and bisection on the highest (lowest) feasible next state finds its ends; a set that no
    grid point falls in (narrower than a grid step) is located by ``_narrow_lines``. Modes are treated
    as free (the lines are an outer bound when transitions are restricted). Returns the stage
    at which no state can reach the window, or -1.
    """
    n_stages = drive.shape[0]
    n_m = drive.shape[1]
    x_max = x_min + (n_x - 1) * h
    all_modes = np.ones(n_m, dtype=np.bool_)
    lines_lo[n_stages] = final_lo
    lines_hi[n_stages] = final_hi
    tol = TOL_STEPS * h
    for k in range(n_stages - 1, -1, -1):
        t_lo = lines_lo[k + 1] - tol
        t_hi = lines_hi[k + 1] + tol
        st = (kind, drive, reason, dt_over_q[k], bp, voc_bp, rdis_bp, rchg_bp, eta_chg,
              i_max_dis, i_max_chg, x_min, x_max, h, all_modes)  # fmt: skip
        # a state inside the set, and the nearest sampled states outside it on either side
        inside = np.nan
        below = -np.inf
        above = np.inf
        for attempt in range(2):
            ns = n_samples if attempt == 0 else n_x
            for s in range(ns):
                x = x_min + (x_max - x_min) * s / (ns - 1)
                lo, hi = _extreme_next(k, x, st)
                if _in_window(lo, hi, t_lo, t_hi):
                    if np.isnan(inside):
                        inside = x
                elif np.isnan(inside):
                    below = x
                elif above == np.inf:
                    above = x
            if not np.isnan(inside):
                break
            below = -np.inf
            above = np.inf
        if np.isnan(inside):
            xl, xh, found = _narrow_lines(k, st, t_lo, t_hi)
            if not found:
                return k
            lines_lo[k] = xl
            lines_hi[k] = xh
            continue
        # lower line: bisection on "the highest next state reaches t_lo"
        if below == -np.inf:
            xl = x_min
        else:
            xl = _bisect_end(k, below, inside, t_lo, False, st)
        # upper line: bisection on "the lowest next state stays below t_hi"
        if above == np.inf:
            xh = x_max
        else:
            xh = _bisect_end(k, inside, above, t_hi, True, st)
        lines_lo[k] = xl
        lines_hi[k] = xh
    return -1


@njit(cache=True, fastmath=False, error_model="numpy")
def _feasible_end(kind, x_inf, x_ok, p, bat, dt_over_q):
    """The state nearest ``x_inf`` between ``x_inf`` (control infeasible there) and ``x_ok``
    (feasible there) at which the control is feasible, and its next state (bisection).
    ``bat``: ``(bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis, i_max_chg)``."""
    bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis, i_max_chg = bat
    a = x_inf
    b = x_ok
    voc, rd, rc = battery_terms(b, bp, voc_bp, rdis_bp, rchg_bp)
    xb, _ = transition(kind, b, p, voc, rd, rc, eta_chg, i_max_dis, i_max_chg, dt_over_q)
    for _ in range(80):
        c = 0.5 * (a + b)
        if c == a or c == b:  # noqa: SIM109 (numba compiles comparisons, not tuple membership)
            break
        voc, rd, rc = battery_terms(c, bp, voc_bp, rdis_bp, rchg_bp)
        xc, rs = transition(kind, c, p, voc, rd, rc, eta_chg, i_max_dis, i_max_chg, dt_over_q)
        if rs == 0:
            b = c
            xb = xc
        else:
            a = c
    return b, xb


@njit(cache=True, fastmath=False, error_model="numpy")
def forward_reach(
    kind, drive, reason, dt_over_q, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis, i_max_chg,
    x_min, h, n_x, x0, mode0, allowed, reach_lo, reach_hi, mode_lo, mode_hi, hist,
):  # fmt: skip
    """Range of states reachable from (x0, mode0), per stage and per mode (interval hulls).

    ``mode_lo[k, m]``, ``mode_hi[k, m]`` bound the states in which mode m can be entered at
    stage k (+inf / -inf: mode m unreachable); ``reach_lo``, ``reach_hi`` are their hull over
    the modes. Per stage and next mode mp, the states it can be chosen from lie in
    [s_lo, s_hi] (hull of the allowed previous modes); for every control of mp the next state
    is non-decreasing in the state (the premise the boundary lines share; docs/dp.md, "Forward
    reach"), so the image of [s_lo, s_hi] is the interval between the images of its ends. A
    control infeasible at one end (current or power limit) and feasible at the other has its
    feasibility threshold located by bisection; the image is then clipped to the state grid
    (a next state outside it is infeasible, not clamped). Two transitions per control and
    stage, plus the bisections: exact bounds of the reachable hull, not samples.

    Returns the first stage with no feasible control from any reachable state (then ``hist``
    counts the reason codes met at the ends of the reachable ranges), or -1.
    """
    n_stages = drive.shape[0]
    n_m = drive.shape[1]
    n_u = drive.shape[2]
    x_max = x_min + (n_x - 1) * h
    tol = TOL_STEPS * h
    bat = (bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis, i_max_chg)
    for m in range(n_m):
        mode_lo[0, m] = np.inf
        mode_hi[0, m] = -np.inf
    mode_lo[0, mode0] = x0
    mode_hi[0, mode0] = x0
    reach_lo[0] = x0
    reach_hi[0] = x0
    for k in range(n_stages):
        dq = dt_over_q[k]
        lo_all = np.inf
        hi_all = -np.inf
        for mp in range(n_m):
            s_lo = np.inf
            s_hi = -np.inf
            for m in range(n_m):
                if allowed[m, mp] and mode_lo[k, m] <= mode_hi[k, m]:
                    s_lo = min(s_lo, mode_lo[k, m])
                    s_hi = max(s_hi, mode_hi[k, m])
            lo = np.inf
            hi = -np.inf
            if s_lo <= s_hi:
                voc_a, rd_a, rc_a = battery_terms(s_lo, bp, voc_bp, rdis_bp, rchg_bp)
                voc_b, rd_b, rc_b = battery_terms(s_hi, bp, voc_bp, rdis_bp, rchg_bp)
                for j in range(n_u):
                    if reason[k, mp, j] != 0:
                        continue
                    p = drive[k, mp, j]
                    xa, ra = transition(
                        kind, s_lo, p, voc_a, rd_a, rc_a, eta_chg, i_max_dis, i_max_chg, dq
                    )
                    xb, rb = transition(
                        kind, s_hi, p, voc_b, rd_b, rc_b, eta_chg, i_max_dis, i_max_chg, dq
                    )
                    if ra != 0 and rb != 0:
                        continue
                    if ra != 0:
                        _, xa = _feasible_end(kind, s_lo, s_hi, p, bat, dq)
                    elif rb != 0:
                        _, xb = _feasible_end(kind, s_hi, s_lo, p, bat, dq)
                    a = min(xa, xb)
                    b = max(xa, xb)
                    if b < x_min - tol or a > x_max + tol:
                        continue
                    lo = min(lo, max(a, x_min))
                    hi = max(hi, min(b, x_max))
            mode_lo[k + 1, mp] = lo
            mode_hi[k + 1, mp] = hi
            if lo <= hi:
                lo_all = min(lo_all, lo)
                hi_all = max(hi_all, hi)
        if hi_all < lo_all:
            # diagnose: every reason met at the ends of the reachable ranges
            for mp in range(n_m):
                for m in range(n_m):
                    if not (allowed[m, mp] and mode_lo[k, m] <= mode_hi[k, m]):
                        continue
                    for side in range(2):
                        x = mode_lo[k, m] if side == 0 else mode_hi[k, m]
                        voc, rd, rc = battery_terms(x, bp, voc_bp, rdis_bp, rchg_bp)
                        for j in range(n_u):
                            r0 = reason[k, mp, j]
                            if r0 != 0:
                                hist[r0] += 1
                                continue
                            _, rs = transition(
                                kind, x, drive[k, mp, j], voc, rd, rc, eta_chg, i_max_dis,
                                i_max_chg, dq,
                            )  # fmt: skip
                            if rs != 0:
                                hist[rs] += 1
                            else:
                                hist[REASON_STATE_BOUNDS] += 1
            reach_lo[k + 1] = reach_lo[k]
            reach_hi[k + 1] = reach_hi[k]
            return k
        reach_lo[k + 1] = lo_all
        reach_hi[k + 1] = hi_all
    return -1


@njit(cache=True, fastmath=False, error_model="numpy")
def forward(
    kind, drive, cost, reason, dt_over_q, bp, voc_bp, rdis_bp, rchg_bp, eta_chg, i_max_dis,
    i_max_chg, x_min, h, n_x, allowed, switch, lines_lo, lines_hi, use_lines, penalty, gx0, gh, J,
    Jlo, Jhi, x0, mode0, xs, ms, js, stage_cost,
):  # fmt: skip
    """Forward pass with the continuous state, re-minimising at each stage against the
    interpolated cost-to-go. Returns the first stage with no feasible control, or -1."""
    n_stages = drive.shape[0]
    n_m = drive.shape[1]
    n_u = drive.shape[2]
    x_max = x_min + (n_x - 1) * h
    tol = TOL_STEPS * h
    jnext = np.empty((n_m, n_x))
    xs[0] = x0
    ms[0] = mode0
    x = x0
    m = mode0
    for k in range(n_stages):
        for mm in range(n_m):
            for i in range(n_x):
                jnext[mm, i] = J[k + 1, mm, i]
        lo_n = lines_lo[k + 1]
        hi_n = lines_hi[k + 1]
        voc, rd, rc = battery_terms(x, bp, voc_bp, rdis_bp, rchg_bp)
        dq = dt_over_q[k]
        best = np.inf
        bm = -1
        bj = -1
        bx = x
        for mp in range(n_m):
            if not allowed[m, mp]:
                continue
            for j in range(n_u):
                if reason[k, mp, j] != 0:
                    continue
                xn, rs = transition(
                    kind, x, drive[k, mp, j], voc, rd, rc, eta_chg, i_max_dis, i_max_chg, dq
                )
                if rs != 0 or xn < x_min - tol or xn > x_max + tol:
                    continue
                if use_lines and (xn < lo_n - tol or xn > hi_n + tol):
                    continue
                q = lookup(
                    xn, jnext[mp], Jlo[k + 1, mp], Jhi[k + 1, mp], lo_n, hi_n, gx0[k + 1],
                    gh[k + 1], n_x, use_lines,
                )  # fmt: skip
                v = switch[m, mp] + cost[k, mp, j] + q
                if v < best:
                    best = v
                    bm = mp
                    bj = j
                    bx = xn
        if bm < 0:
            return k
        if bx < x_min:
            bx = x_min
        if bx > x_max:
            bx = x_max
        if use_lines:
            bx = min(max(bx, lo_n), hi_n)
        js[k] = bj
        ms[k + 1] = bm
        stage_cost[k] = switch[m, bm] + cost[k, bm, bj]
        xs[k + 1] = bx
        x = bx
        m = bm
    return -1
