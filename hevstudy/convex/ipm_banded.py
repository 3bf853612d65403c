"""A primal-dual interior-point solver for cvxpy's Clarabel-form conic data (LP + second-order
cones) whose KKT solve exploits the sizing problems' structure: banded after a time-local
order, plus a few dense columns (the component sizes).

The problem is Clarabel's standard form

    minimise 1/2 x'Px + q'x  subject to  Ax + s = b,  s in K,

K = {0}^m0 x R+^m1 x SOC(d_1) x ... (cvxpy's order). Method (CVXOPT's ``coneqp`` and ECOS
follow the same lines): an infeasible start, Nesterov-Todd scaling, Mehrotra's predictor-
corrector with Clarabel's centring ``sigma = (1 - alpha_affine)^3``. The nonneg rows are
eliminated (their W^-2 is diagonal); the zero-cone rows and the second-order-cone rows stay,
so each Newton step solves the quasi-definite

    [P + Gn' W^-2 Gn + d I   Ae'     Gq'       ] [dx ]   [r_x]
    [Ae                     -d I    0         ] [dy ] = [r_y]
    [Gq                      0      -W^2 - d I] [dzq]   [r_q]

with a static regularisation ``d`` and iterative refinement against the unregularised matrix.
The rows and columns are ordered by reverse Cuthill-McKee with the dense columns (degree above
``DENSE_DEGREE``) last, and factored as a skyline (profile) LDL': the band of a time-stepped
model stays a band (bandwidth 14 on WLTC 3b x 10 and on the 83,042-step long haul, measured),
the dense rows are full rows at the end (a bordered banded solve), so a factorisation costs
9 (WLTC x 10) to 27 (long haul) million flops. Ruiz equilibration (one factor per cone)
scales the data first.

An experiment, not a path of the tool: it matches Clarabel's optimum but neither its
termination nor its speed (docs/benchmarks.md "Convex: a banded interior-point path").

``solve_conic(P, q, A, b, zero, nonneg, soc)`` returns ``BandedResult(x, y, s, status,
iterations, ...)``: ``y`` Clarabel's dual (``z``) of every row. Exponential, power and PSD
cones are not supported (ValueError).
"""

from __future__ import annotations

import dataclasses
import time

import numba as nb
import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import reverse_cuthill_mckee

from hevstudy import jit_cache  # noqa: F401  (numba's cache folder, before any kernel)

#: a column of the reduced KKT matrix with more nonzeros than this is ordered last and kept as
#: a full row of the skyline (the battery size touches 199,574 rows of the long haul's; every
#: other column at most 10, measured)
DENSE_DEGREE = 200
#: static regularisation of the scaled KKT matrix (Clarabel's default is 1e-8)
STATIC_REG = 1e-8
#: a pivot of the wrong sign or below this is replaced (dynamic regularisation, as Clarabel's)
PIVOT_EPS = 1e-13
PIVOT_REPLACE = 1e-7
#: Clarabel's reduced tolerances (tol_feas_inacc, tol_gap_*_inacc): "optimal_inaccurate"
INACCURATE_FEAS = 1e-4
INACCURATE_GAP = 5e-5
#: fraction of the step to the boundary
STEP_FRACTION = 0.99


@dataclasses.dataclass(frozen=True)
class BandedResult:
    """The answer in cvxpy's Clarabel form: primal ``x``, slacks ``s``, duals ``y`` (every row
    of A, Clarabel's ``z``); ``status`` "optimal" or why not; timings [s] of the parts."""

    x: np.ndarray
    y: np.ndarray
    s: np.ndarray
    status: str
    iterations: int
    objective: float
    primal_residual: float
    dual_residual: float
    gap: float
    setup_s: float
    solve_s: float
    factor_s: float
    assemble_s: float
    refine_steps: int


# ---------------------------------------------------------------------------------------------
# cone kernels (numba): cones are nonneg rows (dim 1) followed by SOCs, as offsets ``cs``
# (cone start in the inequality part) and dims ``cd``; ``nn`` nonneg rows come first


@nb.njit(cache=True)
def _nt_scaling(s, z, nn, cs, cd, wn, wq, eta, lam):
    """Nesterov-Todd scaling per cone: nonneg ``wn = sqrt(s/z)``; SOC ``W = eta [w0 w1'; w1 I +
    w1 w1'/(1+w0)]`` stored as (w0, w1) in ``wq`` and ``eta``; ``lam = W z`` (= W^-1 s)."""
    for i in range(nn):
        wn[i] = np.sqrt(s[i] / z[i])
        lam[i] = np.sqrt(s[i] * z[i])
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        ss = s[o] * s[o]
        zz = z[o] * z[o]
        for k in range(1, d):
            ss -= s[o + k] * s[o + k]
            zz -= z[o + k] * z[o + k]
        if ss <= 0.0 or zz <= 0.0:
            ss = max(ss, 1e-300)
            zz = max(zz, 1e-300)
        aa = np.sqrt(ss)
        bb = np.sqrt(zz)
        dot = 0.0
        for k in range(d):
            dot += (s[o + k] / aa) * (z[o + k] / bb)
        gam = np.sqrt(max((1.0 + dot) / 2.0, 1e-300))
        wq[o] = (s[o] / aa + z[o] / bb) / (2.0 * gam)
        for k in range(1, d):
            wq[o + k] = (s[o + k] / aa - z[o + k] / bb) / (2.0 * gam)
        eta[c] = np.sqrt(aa / bb)
    _apply_w(z, nn, cs, cd, wn, wq, eta, lam, False)


@nb.njit(cache=True)
def _apply_w(v, nn, cs, cd, wn, wq, eta, out, inverse):
    """out = W v (or W^-1 v)."""
    for i in range(nn):
        out[i] = v[i] / wn[i] if inverse else v[i] * wn[i]
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        w0 = wq[o]
        sgn = -1.0 if inverse else 1.0
        dot = 0.0
        for k in range(1, d):
            dot += wq[o + k] * v[o + k]
        e = 1.0 / eta[c] if inverse else eta[c]
        # W v = eta [w0 v0 + w1'v1; v1 + w1 (v0 + w1'v1 / (1 + w0))]; the inverse flips w1
        fac = sgn * v[o] + dot / (1.0 + w0)
        out0 = e * (w0 * v[o] + sgn * dot)
        for k in range(1, d):
            out[o + k] = e * (v[o + k] + wq[o + k] * fac)
        out[o] = out0


@nb.njit(cache=True)
def _jordan_prod(u, v, nn, cs, cd, out):
    for i in range(nn):
        out[i] = u[i] * v[i]
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        acc = 0.0
        for k in range(d):
            acc += u[o + k] * v[o + k]
        for k in range(1, d):
            out[o + k] = u[o] * v[o + k] + v[o] * u[o + k]
        out[o] = acc


@nb.njit(cache=True)
def _jordan_div(lam, r, nn, cs, cd, out):
    """out = lam \\ r: the x with lam o x = r."""
    for i in range(nn):
        out[i] = r[i] / lam[i]
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        det = lam[o] * lam[o]
        dot = 0.0
        for k in range(1, d):
            det -= lam[o + k] * lam[o + k]
            dot += lam[o + k] * r[o + k]
        x0 = (lam[o] * r[o] - dot) / det
        out[o] = x0
        for k in range(1, d):
            out[o + k] = (r[o + k] - x0 * lam[o + k]) / lam[o]


@nb.njit(cache=True)
def _max_step(v, dv, nn, cs, cd):
    """Largest alpha <= 1e10 with v + alpha dv in the cone (v inside)."""
    amax = 1e10
    for i in range(nn):
        if dv[i] < 0.0:
            a = -v[i] / dv[i]
            if a < amax:
                amax = a
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        # (v0 + a dv0)^2 - |v1 + a dv1|^2 >= 0 and v0 + a dv0 >= 0
        qa = dv[o] * dv[o]
        qb = v[o] * dv[o]
        qc = v[o] * v[o]
        for k in range(1, d):
            qa -= dv[o + k] * dv[o + k]
            qb -= v[o + k] * dv[o + k]
            qc -= v[o + k] * v[o + k]
        qb *= 2.0
        qc = max(qc, 0.0)
        a = 1e10
        if dv[o] < 0.0:
            a = -v[o] / dv[o]
        # roots of qa a^2 + qb a + qc
        if qa == 0.0:
            if qb < 0.0:
                a = min(a, -qc / qb)
        else:
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                sq = np.sqrt(disc)
                r1 = (-qb - sq) / (2.0 * qa)
                r2 = (-qb + sq) / (2.0 * qa)
                lo = min(r1, r2)
                hi = max(r1, r2)
                if qa < 0.0:
                    # concave: positive until the larger root
                    if hi > 0.0:
                        a = min(a, hi)
                    else:
                        a = 0.0
                elif lo > 0.0:
                    a = min(a, lo)
        if a < amax:
            amax = a
    return max(amax, 0.0)


@nb.njit(cache=True)
def _min_eig(v, nn, cs, cd):
    m = np.inf
    for i in range(nn):
        m = min(m, v[i])
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        acc = 0.0
        for k in range(1, d):
            acc += v[o + k] * v[o + k]
        m = min(m, v[o] - np.sqrt(acc))
    return m


# ---------------------------------------------------------------------------------------------
# skyline LDL' (numba)


@nb.njit(cache=True)
def _assemble(K0, mn, bptr, bg, bkc, pptr, ppos, K):
    """K = K0 + sum over the nonneg rows b of mn[b] g_b g_b', scattered by the precomputed
    positions: row b's ``bkc[b]`` nonzeros at ``bg[bptr[b]:]``, the skyline position of each
    pair at ``ppos[pptr[b]:]`` (-1 for an upper pair)."""
    K[:] = K0
    for b in range(bkc.shape[0]):
        kc = bkc[b]
        g0 = bptr[b]
        p0 = pptr[b]
        m = mn[b]
        for a in range(kc):
            ga = bg[g0 + a] * m
            for c in range(kc):
                pos = ppos[p0 + a * kc + c]
                if pos >= 0:
                    K[pos] += ga * bg[g0 + c]


@nb.njit(cache=True)
def _ldl(K, first, start, signs, L, D):
    """Skyline LDL' of K (row i holds columns first[i]..i at start[i]..); L strictly lower
    (same storage), D the pivots. A pivot of the wrong sign or tiny is replaced (count back)."""
    n = first.shape[0]
    L[:] = K
    bad = 0
    for i in range(n):
        fi = first[i]
        si = start[i]
        for j in range(fi, i):
            fj = first[j]
            sj = start[j]
            k0 = fi if fi > fj else fj
            acc = L[si + j - fi]
            for k in range(k0, j):
                acc -= L[si + k - fi] * L[sj + k - fj]
            # acc is u_ij = l_ij d_j (kept so that the next columns reuse it)
            L[si + j - fi] = acc
        dii = L[si + i - fi]
        for j in range(fi, i):
            u = L[si + j - fi]
            lij = u / D[j]
            dii -= lij * u
            L[si + j - fi] = lij
        if dii * signs[i] < PIVOT_EPS:
            dii = signs[i] * PIVOT_REPLACE
            bad += 1
        D[i] = dii
        L[si + i - fi] = 1.0
    return bad


@nb.njit(cache=True)
def _ldl_solve(L, D, first, start, b, x):
    n = first.shape[0]
    for i in range(n):
        fi = first[i]
        si = start[i]
        acc = b[i]
        for k in range(fi, i):
            acc -= L[si + k - fi] * x[k]
        x[i] = acc
    for i in range(n):
        x[i] /= D[i]
    for i in range(n - 1, -1, -1):
        fi = first[i]
        si = start[i]
        xi = x[i]
        for k in range(fi, i):
            x[k] -= L[si + k - fi] * xi


@nb.njit(cache=True)
def _sky_matvec(K, first, start, v, out):
    n = first.shape[0]
    out[:] = 0.0
    for i in range(n):
        fi = first[i]
        si = start[i]
        acc = K[si + i - fi] * v[i]
        vi = v[i]
        for k in range(fi, i):
            a = K[si + k - fi]
            acc += a * v[k]
            out[k] += a * vi
        out[i] += acc


# ---------------------------------------------------------------------------------------------


def _ruiz(P, A, q, b, zero, nonneg, soc, iters=15):
    """Ruiz equilibration: column factors D, row factors E (one per cone), cost factor c."""
    n = A.shape[1]
    m = A.shape[0]
    Dv = np.ones(n)
    Ev = np.ones(m)
    Pc = P.tocsc().copy()
    Ac = A.tocsc().copy()
    off = zero + nonneg
    groups = []
    for d in soc:
        groups.append((off, d))
        off += d
    for _ in range(iters):
        colP = np.abs(Pc).max(axis=0).toarray().ravel()
        colA = np.abs(Ac).max(axis=0).toarray().ravel()
        cn = np.maximum(colP, colA)
        cn[cn == 0] = 1.0
        rn = np.abs(Ac).max(axis=1).toarray().ravel()
        rn[rn == 0] = 1.0
        if groups:
            # one factor per cone (a cone scaled unevenly is another cone)
            starts = np.array([o for o, _ in groups])
            lens = np.array([d for _, d in groups])
            top = np.maximum.reduceat(rn[zero + nonneg :], starts - zero - nonneg)
            rn[zero + nonneg :] = np.repeat(top, lens)
        dd = 1.0 / np.sqrt(np.clip(cn, 1e-4, 1e4))
        ee = 1.0 / np.sqrt(np.clip(rn, 1e-4, 1e4))
        Pc = sp.diags(dd) @ Pc @ sp.diags(dd)
        Ac = sp.diags(ee) @ Ac @ sp.diags(dd)
        Dv *= dd
        Ev *= ee
    qs = Dv * q
    pmean = np.abs(Pc).max(axis=0).toarray().ravel().mean() if Pc.nnz else 0.0
    c = 1.0 / max(pmean, np.abs(qs).max(), 1e-8)
    c = float(np.clip(c, 1e-4, 1e4))
    return Pc.tocsc() * c, Ac.tocsr(), qs * c, Ev * b, Dv, Ev, c


class _Structure:
    """The KKT matrix's order and skyline, and the nonneg rows' scatter positions.

    The nonneg rows are eliminated (their W^-2 is diagonal); the equality rows and the
    second-order-cone rows stay, the cones with their -W^2 blocks: eliminating the cones too
    (the matrix P + G' W^-2 G of CVXOPT) left Newton directions whose complementarity row was
    off by more than its right-hand side near the end (WLTC 3b x 10, from mu = 3e-7,
    measured), and no refinement recovered them."""

    def __init__(self, P, B, Gn, ne, soc):
        n = P.shape[1]
        nb_ = B.shape[0]
        N = n + nb_
        nn = Gn.shape[0]
        Gc = Gn.tocsr()
        soc = np.asarray(soc, dtype=np.int64)
        # the lower-right pattern: the equality rows' diagonal, a full d x d block per cone
        cone_of = np.repeat(np.arange(len(soc)), soc)
        rows_q = np.arange(len(cone_of))
        cone_start = np.concatenate([[0], np.cumsum(soc)[:-1]]).astype(np.int64)
        ii, jj = [np.arange(ne)], [np.arange(ne)]
        for k in range(int(soc.max()) if len(soc) else 0):
            has = soc[cone_of] > k
            ii.append(ne + rows_q[has])
            jj.append(ne + cone_start[cone_of[has]] + k)
        ii_, jj_ = np.concatenate(ii), np.concatenate(jj)
        lower_right = sp.csr_matrix((np.ones(len(ii_)), (ii_, jj_)), shape=(nb_, nb_))
        lower_right = lower_right + lower_right.T
        pat = (
            sp.bmat(
                [
                    [abs(P) + abs(P).T + (abs(Gc).T @ abs(Gc)) + sp.eye(n), abs(B).T],
                    [abs(B), lower_right],
                ]
            )
            .tocsr()
            .astype(bool)
            .astype(np.float64)
        )
        deg = np.diff(pat.indptr)
        dense = np.flatnonzero(deg > DENSE_DEGREE)
        sparse_idx = np.setdiff1d(np.arange(N), dense)
        sub = pat[sparse_idx][:, sparse_idx]
        rcm = reverse_cuthill_mckee(sub.tocsr(), symmetric_mode=True)
        order = np.concatenate([sparse_idx[rcm], dense])  # new position -> old index
        perm = np.empty(N, dtype=np.int64)
        perm[order] = np.arange(N)  # old index -> new position
        pp = pat.tocoo()
        r = perm[pp.row]
        c = perm[pp.col]
        low = r >= c
        r, c = r[low], c[low]
        first = np.arange(N, dtype=np.int64)
        np.minimum.at(first, r, c)
        width = np.arange(N) - first + 1
        start = np.zeros(N, dtype=np.int64)
        start[1:] = np.cumsum(width)[:-1]
        self.N, self.n, self.nb = N, n, nb_
        self.perm, self.order = perm, order
        self.first, self.start = first, start
        self.size = int(width.sum())
        self.n_dense = len(dense)
        self.bandwidth = int((width[: N - len(dense)] - 1).max()) if N > len(dense) else 0
        self.signs = np.where(order < n, 1.0, -1.0)

        def pos(i, j):  # old indices -> skyline position (lower pair), vectorised
            a, b_ = perm[i], perm[j]
            hi = np.maximum(a, b_)
            lo = np.minimum(a, b_)
            return start[hi] + lo - first[hi]

        # static part: P (full symmetric), B in the lower-left block
        Pl = sp.tril(P + P.T - sp.diags(P.diagonal())).tocoo()
        K0 = np.zeros(self.size)
        np.add.at(K0, pos(Pl.row, Pl.col), Pl.data)
        Bc = B.tocoo()
        np.add.at(K0, pos(n + Bc.row, Bc.col), Bc.data)
        self.K0 = K0
        self.diag_pos = start + np.arange(N) - first
        # the cones' -W^2 blocks: positions of each d x d block (-1 for an upper pair)
        qa, qc = [], []
        for d in np.unique(soc).tolist():  # every cone of one dimension at once
            o = n + ne + cone_start[soc == d]
            ka, kc = np.meshgrid(np.arange(d), np.arange(d), indexing="ij")
            qa.append((o[:, None] + ka.ravel()[None, :], d))
            qc.append(o[:, None] + kc.ravel()[None, :])
        qpos = np.zeros(int((soc * soc).sum()), dtype=np.int64)
        qoff = np.concatenate([[0], np.cumsum(soc * soc)[:-1]]).astype(np.int64)
        for (ia, d), ic in zip(qa, qc, strict=True):
            where = qoff[soc == d][:, None] + np.arange(d * d)[None, :]
            qpos[where] = np.where(perm[ia] >= perm[ic], pos(ia, ic), -1)
        self.qpos = qpos
        # the nonneg rows: one block each
        dims = np.ones(nn, dtype=np.int64)
        roff = np.arange(nn, dtype=np.int64)
        self.bptr, self.bg, self.bkc, self.pptr, self.ppos = _build_blocks(
            Gc.indptr.astype(np.int64),
            Gc.indices.astype(np.int64),
            Gc.data.astype(np.float64),
            roff,
            dims,
            perm,
            start,
            first,
        )


@nb.njit(cache=True)
def _add_w2(K, qpos, cs, cd, wq, eta):
    """K[cone blocks] -= W^2 (W = eta [w0, w1'; w1, I + w1 w1'/(1+w0)])."""
    p = 0
    dmax = 1
    for c in range(cd.shape[0]):
        dmax = max(dmax, cd[c])
    buf = np.empty(dmax * dmax)
    for c in range(cs.shape[0]):
        o = cs[c]
        d = cd[c]
        w0 = wq[o]
        # W (row-major in buf), then the lower pairs of W W
        buf[0] = w0
        for k in range(1, d):
            buf[k] = wq[o + k]
            buf[k * d] = wq[o + k]
            for j in range(1, d):
                buf[k * d + j] = wq[o + k] * wq[o + j] / (1.0 + w0)
            buf[k * d + k] += 1.0
        e2 = eta[c] * eta[c]
        for a in range(d):
            for b in range(d):
                pos = qpos[p + a * d + b]
                if pos >= 0:
                    acc = 0.0
                    for k in range(d):
                        acc += buf[a * d + k] * buf[k * d + b]
                    K[pos] -= e2 * acc
        p += d * d


@nb.njit(cache=True)
def _block_cols(indices, indptr, r0, d, buf):
    """The sorted distinct columns of rows r0..r0+d-1 into buf; their count."""
    kc = 0
    for r in range(r0, r0 + d):
        for p in range(indptr[r], indptr[r + 1]):
            c = indices[p]
            seen = False
            for k in range(kc):
                if buf[k] == c:
                    seen = True
                    break
            if not seen:
                buf[kc] = c
                kc += 1
    buf[:kc] = np.sort(buf[:kc])
    return kc


@nb.njit(cache=True)
def _build_blocks(indptr, indices, data, roff, dims, perm, start, first):
    """Each cone block's local dense rows (d x kc) and skyline positions of its column pairs."""
    nbk = dims.shape[0]
    buf = np.empty(indptr.shape[0] + 16, dtype=np.int64)
    bkc = np.empty(nbk, dtype=np.int64)
    bptr = np.empty(nbk, dtype=np.int64)
    pptr = np.empty(nbk, dtype=np.int64)
    gp = 0
    pp = 0
    for b in range(nbk):
        kc = _block_cols(indices, indptr, roff[b], dims[b], buf)
        bkc[b] = kc
        bptr[b] = gp
        pptr[b] = pp
        gp += dims[b] * kc
        pp += kc * kc
    bg = np.zeros(gp)
    ppos = np.empty(pp, dtype=np.int64)
    for b in range(nbk):
        kc = _block_cols(indices, indptr, roff[b], dims[b], buf)
        g0 = bptr[b]
        for k in range(dims[b]):
            r = roff[b] + k
            for p in range(indptr[r], indptr[r + 1]):
                c = indices[p]
                for j in range(kc):
                    if buf[j] == c:
                        bg[g0 + k * kc + j] += data[p]
                        break
        p0 = pptr[b]
        for a in range(kc):
            pa = perm[buf[a]]
            for c in range(kc):
                pc = perm[buf[c]]
                if pa >= pc:
                    ppos[p0 + a * kc + c] = start[pa] + pc - first[pa]
                else:
                    ppos[p0 + a * kc + c] = -1
    return bptr, bg, bkc, pptr, ppos


def _symmetric(P: sp.spmatrix) -> sp.csc_matrix:
    """cvxpy hands Clarabel the upper triangle of P: the full symmetric matrix."""
    P = sp.csc_matrix(P)
    if (P - P.T).nnz == 0:
        return P
    up = sp.triu(P)
    return (up + up.T - sp.diags(up.diagonal())).tocsc()


def solve_conic(
    P,
    q,
    A,
    b,
    zero: int,
    nonneg: int,
    soc,
    *,
    max_iter: int = 100,
    tol_feas: float = 1e-8,
    tol_gap_abs: float = 1e-7,
    tol_gap_rel: float = 1e-7,
    refine_max: int = 2,
    refine_full: int = 0,
    verbose: bool = False,
) -> BandedResult:
    """Solve cvxpy's Clarabel-form conic data (module docstring); the tolerances are Clarabel's
    (the tool's: feasibility 1e-8, gap 1e-7) on the unscaled data."""
    t_setup = time.process_time()
    soc = [int(d) for d in soc]
    n = A.shape[1]
    m = A.shape[0]
    if zero + nonneg + sum(soc) != m:
        raise ValueError("cones do not cover the rows of A (exponential, power or PSD cones?)")
    P = _symmetric(P if P is not None else sp.csc_matrix((n, n)))
    q = np.asarray(q, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    Ps, As, qs, bs, Dv, Ev, c = _ruiz(P, sp.csr_matrix(A), q, b, zero, nonneg, soc)
    Ae = As[:zero].tocsr()
    G = As[zero:].tocsr()
    AeT = Ae.T.tocsr()
    GT = G.T.tocsr()
    be = bs[:zero]
    h = bs[zero:]
    nn = nonneg
    Gn = G[:nn].tocsr()
    GnT = Gn.T.tocsr()
    B = sp.vstack([Ae, G[nn:]]).tocsr()
    st = _Structure(Ps, B, Gn, zero, soc)
    cd = np.asarray(soc, dtype=np.int64)
    cs = np.zeros(len(soc), dtype=np.int64)
    if len(soc):
        cs[:] = nn + np.concatenate([[0], np.cumsum(cd)[:-1]])
    mg = G.shape[0]
    nu = nn + len(soc)
    e = np.zeros(mg)
    e[:nn] = 1.0
    e[cs] = 1.0
    wn = np.ones(nn)
    wq = np.zeros(mg)
    eta = np.ones(len(soc))
    lam = np.zeros(mg)
    mn = np.ones(nn)
    perm = st.perm
    K = np.empty(st.size)
    Kr = np.empty(st.size)
    L = np.empty(st.size)
    Dp = np.empty(st.N)
    xp = np.empty(st.N)
    dxp = np.empty(st.N)
    res = np.empty(st.N)
    reg = np.where(st.signs > 0, STATIC_REG, -STATIC_REG)
    timing = {"factor": 0.0, "assemble": 0.0}
    refine_total = [0]
    bad_piv = [0]
    last_res = [0.0]

    def factor() -> None:
        t = time.process_time()
        _assemble(st.K0, mn, st.bptr, st.bg, st.bkc, st.pptr, st.ppos, K)
        _add_w2(K, st.qpos, cs, cd, wq, eta)
        Kr[:] = K
        Kr[st.diag_pos] += reg
        timing["assemble"] += time.process_time() - t
        t = time.process_time()
        bad_piv[0] = _ldl(Kr, st.first, st.start, st.signs, L, Dp)
        timing["factor"] += time.process_time() - t

    def kkt(rx: np.ndarray, ry: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        rhs = np.empty(st.N)
        rhs[perm[:n]] = rx
        rhs[perm[n:]] = ry
        _ldl_solve(L, Dp, st.first, st.start, rhs, xp)
        norm = 1.0 + np.abs(rhs).max()
        last = np.inf
        for _ in range(refine_max):
            _sky_matvec(K, st.first, st.start, xp, res)
            res[:] = rhs - res
            r = np.abs(res).max()
            last_res[0] = r / norm
            if r <= 1e-13 * norm or r >= 0.5 * last:
                break
            last = r
            _ldl_solve(L, Dp, st.first, st.start, res, dxp)
            xp[:] += dxp
            refine_total[0] += 1
        return xp[perm[:n]].copy(), xp[perm[n:]].copy()

    # start: W = I (CVXOPT's coneqp), then both s and z shifted into the cones
    wq[cs] = 1.0
    factor()
    x, yq = kkt(-qs + GnT @ h[:nn], np.concatenate([be, h[nn:]]))
    y = yq[:zero]
    s = h - G @ x
    z = -s.copy()
    for v in (s, z):
        a = -_min_eig(v, nn, cs, cd)
        if a >= -1e-8:
            v += (1.0 + max(a, 0.0)) * e
    setup_s = time.process_time() - t_setup
    t_solve = time.process_time()

    Eg = Ev[zero:]
    Ee = Ev[:zero]
    nb_u = np.abs(b).max() if m else 0.0
    nq_u = np.abs(q).max() if n else 0.0
    status = "max_iter"
    it = 0
    pres = dres = gap = np.inf
    pobj = np.nan
    near = False
    Wtmp = np.empty(mg)
    Wtmp2 = np.empty(mg)
    for it in range(max_iter + 1):
        Px = Ps @ x
        rx = Px + qs + AeT @ y + GT @ z
        ry = Ae @ x - be
        rz = G @ x + s - h
        # the criteria on the unscaled data (Clarabel's)
        xu = Dv * x
        su = s / Eg
        zu = Eg * z / c
        yu = Ee * y / c
        xPx = float(x @ Px) / c
        pobj = 0.5 * xPx + float(qs @ x) / c
        dobj = -0.5 * xPx - (float(be @ y) + float(h @ z)) / c
        pres = max(np.abs(rz / Eg).max(initial=0.0), np.abs(ry / Ee).max(initial=0.0))
        dres = np.abs(rx / Dv).max(initial=0.0) / c
        gap = abs(pobj - dobj)
        nx = np.abs(xu).max(initial=0.0)
        pres_ok = pres <= tol_feas * max(1.0, nb_u + nx + np.abs(su).max(initial=0.0))
        dres_ok = dres <= tol_feas * max(
            1.0, nq_u + nx + max(np.abs(zu).max(initial=0.0), np.abs(yu).max(initial=0.0))
        )
        gap_ok = gap <= tol_gap_abs or gap <= tol_gap_rel * min(abs(pobj), abs(dobj))
        mu = float(s @ z) / nu if nu else 0.0
        if verbose:
            print(
                f"{it:3d} pobj {pobj:.10e} dobj {dobj:.10e} pres {pres:.2e} dres {dres:.2e}"
                f" gap {gap:.2e} mu {mu:.2e}"
            )
        if pres_ok and dres_ok and gap_ok:
            status = "optimal"
            break
        # Clarabel's reduced tolerances ("almost solved"), reported when the iterations stall
        near = (
            pres <= INACCURATE_FEAS * max(1.0, nb_u + nx + np.abs(su).max(initial=0.0))
            and dres
            <= INACCURATE_FEAS
            * max(1.0, nq_u + nx + max(np.abs(zu).max(initial=0.0), np.abs(yu).max(initial=0.0)))
            and (gap <= INACCURATE_GAP or gap <= INACCURATE_GAP * min(abs(pobj), abs(dobj)))
        )
        if it == max_iter:
            break
        _nt_scaling(s, z, nn, cs, cd, wn, wq, eta, lam)
        mn[:] = 1.0 / (wn * wn)
        factor()

        def solve4(b1, b2, b3, b4):
            """P dx + Ae'dy + G'dz = b1, Ae dx = b2, G dx + ds = b3, W dz + W^-1 ds = b4."""
            Wb = np.empty(mg)
            _apply_w(b4, nn, cs, cd, wn, wq, eta, Wb, False)
            Mt = mn * (Wb[:nn] - b3[:nn])
            dx, dyq = kkt(b1 - GnT @ Mt, np.concatenate([b2, b3[nn:] - Wb[nn:]]))
            dy = dyq[:zero]
            Gdx = G @ dx
            dz = np.empty(mg)
            dz[:nn] = mn * Gdx[:nn] + Mt
            dz[nn:] = dyq[zero:]
            # ds from the linear rows, not from W (b4 - W dz): the two are equal, but the second
            # cancels where s -> 0 and lost the primal residual near the end (measured)
            ds = b3 - Gdx
            return dx, dy, dz, ds

        def direction(u: np.ndarray, b1: np.ndarray, b2: np.ndarray, b3: np.ndarray):
            dx, dy, dz, ds = solve4(b1, b2, b3, u)
            # iterative refinement on the full Newton system: the reduced solve's small
            # residual leaves dz wrong where W^-2 is large (the complementarity row off by
            # more than |u| near the end on WLTC x 10, measured)
            a1 = np.empty(mg)
            a2 = np.empty(mg)
            best = np.inf
            prev = None
            for _ in range(refine_full + 1):
                e1 = b1 - (Ps @ dx + AeT @ dy + GT @ dz)
                e2 = b2 - Ae @ dx
                e3 = b3 - (G @ dx + ds)
                _apply_w(dz, nn, cs, cd, wn, wq, eta, a1, False)
                _apply_w(ds, nn, cs, cd, wn, wq, eta, a2, True)
                e4 = u - a1 - a2
                err = max(
                    np.abs(e1).max(),
                    np.abs(e2).max(initial=0.0),
                    np.abs(e3).max(),
                    np.abs(e4).max(),
                )
                if err >= best and prev is not None:
                    # the correction made it worse (the reduced solve is no longer a
                    # contraction): back to the best
                    dx, dy, dz, ds = prev
                    break
                best = err
                scale = 1.0 + max(np.abs(b1).max(), np.abs(b3).max(), np.abs(u).max())
                if err <= 1e-12 * scale or _ == refine_full:
                    break
                prev = (dx.copy(), dy.copy(), dz.copy(), ds.copy())
                cx, cy, cz, cs_ = solve4(e1, e2, e3, e4)
                dx += cx
                dy += cy
                dz += cz
                ds += cs_
            return dx, dy, dz, ds

        dx, dy, dz, ds = direction(-lam, -rx, -ry, -rz)
        a_aff = min(1.0, _max_step(s, ds, nn, cs, cd), _max_step(z, dz, nn, cs, cd))
        sigma = (1.0 - a_aff) ** 3
        _apply_w(ds, nn, cs, cd, wn, wq, eta, Wtmp, True)
        _apply_w(dz, nn, cs, cd, wn, wq, eta, Wtmp2, False)
        corr = np.empty(mg)
        _jordan_prod(Wtmp, Wtmp2, nn, cs, cd, corr)
        ll = np.empty(mg)
        _jordan_prod(lam, lam, nn, cs, cd, ll)
        rc = -ll + sigma * mu * e - corr
        u = np.empty(mg)
        _jordan_div(lam, rc, nn, cs, cd, u)
        dx, dy, dz, ds = direction(u, -rx, -ry, -rz)
        a = min(
            1.0,
            STEP_FRACTION * min(_max_step(s, ds, nn, cs, cd), _max_step(z, dz, nn, cs, cd)),
        )
        if verbose:
            print(
                f"    step {a:.3e} affine {a_aff:.3e} sigma {sigma:.3e} pivots replaced"
                f" {bad_piv[0]} kkt residual {last_res[0]:.1e}"
            )
        if not np.isfinite(a) or not (
            np.isfinite(dx).all() and np.isfinite(dz).all() and np.isfinite(ds).all()
        ):
            status = "numerical_error"
            break
        x = x + a * dx
        y = y + a * dy
        z = z + a * dz
        s = s + a * ds
        if a < 1e-10:
            status = "insufficient_progress"
            break
    solve_s = time.process_time() - t_solve
    if status != "optimal" and near:
        status = "optimal_inaccurate"
    s_full = np.concatenate([np.zeros(zero), s / Eg])
    y_full = np.concatenate([Ee * y, Eg * z]) / c
    return BandedResult(
        x=Dv * x,
        y=y_full,
        s=s_full,
        status=status,
        iterations=it,
        objective=float(pobj),
        primal_residual=float(pres),
        dual_residual=float(dres),
        gap=float(gap),
        setup_s=setup_s,
        solve_s=solve_s,
        factor_s=timing["factor"],
        assemble_s=timing["assemble"],
        refine_steps=refine_total[0],
    )
