"""A buffer's asymmetric current limit (eq. 22) without a cone per interval, verified after the solve.

With an SOC-dependent OCV the limits ``i_min sqrt(s D) <= P_s / (n0 u_ref) <= i_max sqrt(s D)``
need a hypograph cone ``G <= sqrt(s D)`` per interval (``build.define_buffer``). Together with
the loss epigraph ``L >= k P_s^2 / D`` (eq. 18) a limit for one current ``c`` is a linear row
in the loss, as in the symmetric case (eq. 19):

    L <= beta_c s,  beta_c = n0 R c^2  [kW per unit of s]

because ``k P_s^2 / D <= L <= beta_c s`` gives ``|P_s| <= n0 u_ref c sqrt(s D)``. Write
``c_hi = max(i_max, -i_min)`` and ``c_lo = min(i_max, -i_min)``: the row with ``c_hi`` is a
relaxation of the pair of limits, the row with ``c_lo`` a restriction. Every interval gets one
of them instead of its cone (``row_current``): the current of the direction the buffer can only
take there (discharge where the engine is off, no charger is connected and the wheels cannot
give power back: the bus has no other source), ``c_hi`` where the engine is on (either limit
can bind there, and a relaxation only fails its check where a true limit is exceeded), ``c_lo``
elsewhere. That choice only decides speed; exactness comes from the check after the solve
(``verify``). A diagnosis model and one with several buffers keep every cone (with two
buffers an answer passed the check 6.2e-4 above the optimum, ``keep_cone``); a parallel car
keeps the cones where the engine is on (``keep_cone``, measured).

Why the check makes the answer exact. Let F be the program with every cone, R the one solved.

1. *Normalising the loss.* In F and R the loss ``L_k`` enters only its cone, the row above, the
   bus balance through ``P_t = P_s - L`` (whose surplus is the motor-loss epigraph
   ``L_M``, bounded only from below, ``build.define_bus``), the loss penalty (the same price
   per kWh as ``L_M``) and the pack temperature (a larger loss only heats the pack,
   ``convex/thermal.py``). So lowering ``L_k`` to ``k P_k^2 / D_k`` and raising ``L_M,k`` by the
   same amount keeps every constraint of F and the objective. Call that point ``x'``.
2. Let ``x*`` be R's optimum, and suppose that at ``x*``, for every interval k without a cone:
   (a) the true limits hold (``x*`` lies in F, with ``G = sqrt(s D)``), and (b) either the row
   is strictly inactive, ``L_k < beta_c s``, or ``P_s,k`` is strictly of one sign whose limit
   current is at most ``c``. For x in F near ``x*``, its ``x'`` lies in R: where (b) holds by
   inactivity, ``L'_k <= L_k < beta_c s`` by continuity; where by the sign, F's limit of that
   direction gives ``L'_k = k P_k^2 / D_k <= n0 R i_dir^2 s <= beta_c s``. So
   ``f(x) = f(x') >= f(x*)`` near ``x*``: a local, hence (convexity) global, minimum of F.
   With ``c = c_hi`` (b) always holds (both directions' currents are at most ``c_hi``).

Where the check fails, those intervals get their cone back and R is solved again
(``solve.solve_model``): the answer is always F's optimum, at the cost of a second solve when
a restricted interval needs more than ``c_lo``. A restriction can make R infeasible where F is
not, and a limit met through the loss row left Clarabel at "optimal_inaccurate" on a parallel
PHEV where the cone did not: a status short of optimal is solved again with every cone.

The rows are found on the solved problem by an attribute on the constraint (``ROWS_ATTR``), so
that a joint program of several models (``convex/multicycle.py``) is checked too.

The same sign argument (``discharge_only``) also proves energy-window rows implied
(``window_rows``): those are left out a priori, with no check needed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cvxpy as cp
import numpy as np

KW = 1e3  # W per kW
#: the attribute that marks a constraint as a buffer's cone-free current-limit row
ROWS_ATTR = "_hevstudy_current_limit"
#: relative tolerance of the check: a true limit may be exceeded by this share (the solver's
#: feasibility tolerance is 1e-8), and a row counts as inactive below ``1 - INACTIVE_MARGIN``
#: of its bound
LIMIT_TOLERANCE = 1e-6
INACTIVE_MARGIN = 1e-6


@dataclass
class CurrentLimit:
    """One buffer's current-limit rows and what is needed to rebuild them.

    ``cone`` marks the intervals that keep the hypograph cone; elsewhere ``current_a`` is the
    current of the linear row ``L <= n0 R c^2 / KW * s`` [A]. ``constraints`` are the rows of
    the present partition (as in ``owner.constraints``).
    """

    owner: Any  # the build.Model holding the rows
    name: str
    n0: float
    resistance_ohm: float
    u_ref: float  # reference voltage [V]
    i_max_a: float
    i_min_a: float
    s_B: Any  # size factor (expression or constant)
    D: Any  # per-unit loss denominator, length N (expression or constant)
    L: cp.Variable
    P_s: cp.Variable
    current_a: np.ndarray  # row current per interval where no cone [A]
    cone: np.ndarray  # bool, length N
    constraints: list = field(default_factory=list)

    def rows(self) -> list:
        """The constraints of the present partition (new objects)."""
        n = self.cone.size
        out: list = []
        j = np.flatnonzero(self.cone)
        if j.size:
            G = cp.Variable(j.size, name=f"{self.name}-sqrt_sD")
            self.owner.vars[f"{self.name}-sqrt_sD"] = G
            s, D = self.s_B, self.D
            x = s * np.ones(j.size) if isinstance(s, cp.Expression) else np.full(j.size, s)
            y = D[j] if isinstance(D, cp.Expression) and D.shape == (n,) else D * np.ones(j.size)
            # hypograph G <= sqrt(x y): ||(2G, x - y)|| <= x + y (hand-written; no geo_mean)
            out.append(cp.SOC(x + y, cp.vstack([2 * G, x - y]), axis=0))
            out += [
                self.P_s[j] <= self.n0 * self.u_ref * self.i_max_a / KW * G,
                self.P_s[j] >= self.n0 * self.u_ref * self.i_min_a / KW * G,
            ]
        else:
            self.owner.vars.pop(f"{self.name}-sqrt_sD", None)
        k = np.flatnonzero(~self.cone)
        if k.size:
            beta = self.n0 * self.resistance_ohm * self.current_a[k] ** 2 / KW
            row = self.L[k] <= cp.multiply(beta, self.s_B * np.ones(k.size))
            setattr(row, ROWS_ATTR, self)
            out.append(row)
        return out

    def verify(self) -> np.ndarray:
        """Intervals where the check of the module docstring fails at the present values
        (empty when the solved point is F's optimum)."""
        k = np.flatnonzero(~self.cone)
        if k.size == 0:
            return k
        s = float(np.asarray(self.s_B.value if isinstance(self.s_B, cp.Expression) else self.s_B))
        D = self.D.value if isinstance(self.D, cp.Expression) else self.D
        D = np.broadcast_to(np.asarray(D, float), self.cone.shape)[k]
        P, L = np.asarray(self.P_s.value)[k], np.asarray(self.L.value)[k]
        root = self.n0 * self.u_ref / KW * np.sqrt(np.maximum(s * D, 0.0))
        hi, lo = self.i_max_a * root, self.i_min_a * root
        tol = LIMIT_TOLERANCE * np.maximum(hi, -lo)
        inside = (P <= hi + tol) & (P >= lo - tol)  # (a): F's limits
        c = self.current_a[k]
        bound = self.n0 * self.resistance_ohm * c**2 / KW * s
        inactive = L < (1.0 - INACTIVE_MARGIN) * bound
        # (b) by the sign: P strictly of a sign whose limit current is at most c
        eps = LIMIT_TOLERANCE * np.maximum(hi, -lo)
        by_sign = ((P > eps) & (self.i_max_a <= c)) | ((P < -eps) & (-self.i_min_a <= c))
        return k[~(inside & (inactive | by_sign))]

    def restore(self, intervals: np.ndarray) -> tuple[list, list]:
        """Give ``intervals`` their cone back; returns (old rows, new rows) and updates the
        owner's constraint list."""
        old = list(self.constraints)
        self.cone = self.cone.copy()
        self.cone[intervals] = True
        new = self.rows()
        ids = {id(c) for c in old}
        self.owner.constraints[:] = [c for c in self.owner.constraints if id(c) not in ids] + new
        self.constraints = new
        return old, new


def discharge_only(m: Any, n: int) -> np.ndarray:
    """Intervals where a buffer can only discharge: the engine off, no charger connected, and
    the wheels asking power for every size (or standing still), the motor's loss coefficients
    nonnegative, in a single-buffer model without an unserved-power variable.

    There the bus balance ``P_s = L + L_M + P_Mm + J w dw + P_aux`` has no negative term
    except possibly the machine's kinetic power, which is taken at its worst over the motor
    size bounds, so ``P_s >= 0``. A heuristic for the choice of row only: ``verify`` decides.
    """
    p = m.problem
    out = np.zeros(n, bool)
    if len(p.buffers) != 1 or m.diagnose:
        return out
    out = ~np.asarray(m.engine_on, bool)
    if p.charger is not None:
        out &= ~np.asarray(p.charger.available, bool)
    d = p.demand
    ends = [
        (d.wheel_power_fixed_w + d.wheel_power_per_kg_w * p.mass_kg_at(bd)) / KW
        for bd in ("lower", "upper")
    ]
    d_min = np.minimum(*ends)
    mot = p.motor
    eta = p.final_drive_efficiency
    rate = np.broadcast_to(np.asarray(mot.kinetic_rate_rad2_s3, float), (n,))
    kin = np.minimum(
        *[
            rate * (mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * s) / KW
            for s in (mot.scale.lower, mot.scale.upper)
        ]
    )
    aux = np.broadcast_to(np.asarray(p.auxiliary_power_w, float), (n,)) / KW
    a0 = np.broadcast_to(np.asarray(mot.loss_a0_w, float), (n,))
    a1 = np.broadcast_to(np.asarray(mot.loss_a1, float), (n,))
    need = np.where(d_min > 0, d_min / eta, 0.0) + kin + aux
    out &= (d_min >= 0) & (need >= 0) & (a0 >= 0) & (a1 >= 0)
    return out


#: intervals with the engine on get the relaxed row (``c_hi``) instead of their hypograph cone
#: (in a series car with one buffer, ``keep_cone``);
#: False keeps the cone there (the formulation before 2026-12-21, third session; kept for the
#: benchmark's A/B and the tests' reference)
RELAXED_ROW_WHERE_ENGINE_ON = True


#: leave out the energy-window rows that ``window_rows`` proves implied (False: every row, the
#: formulation before 2026-12-21, third session; for the benchmark's A/B)
PRUNE_IMPLIED_WINDOW = True


def window_rows(m: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Energies ``E[0..n]`` whose lower / upper window row (eq. 20) is not implied by others.

    Proof. On an interval k where ``discharge_only`` holds, every feasible point of the
    program has ``P_s,k >= 0`` (its docstring: the bus balance there has no negative term,
    the loss epigraph's cone gives ``L >= 0``, the motor-loss cone ``L_M >= a0 s + a1 P >= 0``,
    the drive row ``P_Mm >= demand / eta >= 0``), hence ``E[k+1] = E[k] - dt P_s,k <= E[k]``.
    These inequalities use no window row. So on a run of such intervals ``a..b-1`` the energy
    does not rise, and ``E[a] <= e_max s`` implies the upper rows of ``E[a+1..b]``, ``E[b] >=
    e_min s`` the lower rows of ``E[a..b-1]``: the upper row of ``E[k+1]`` and the lower row
    of ``E[k]`` are left out for each such k. The feasible set is the same, so is the
    optimum; no check after the solve is needed. Returns two boolean masks of length n + 1.
    On the OSQP path (``quad_mode == "cuts"``) every row stays: its tangent planes do not give
    ``L >= 0`` before the cuts have converged.
    """
    keep_lo = np.ones(n + 1, bool)
    keep_hi = np.ones(n + 1, bool)
    if not PRUNE_IMPLIED_WINDOW or getattr(m, "quad_mode", "cone") == "cuts":
        return keep_lo, keep_hi
    down = discharge_only(m, n)
    keep_hi[1:][down] = False
    keep_lo[:-1][down] = False
    return keep_lo, keep_hi


def keep_cone(m: Any) -> np.ndarray:
    """Intervals that keep the hypograph cone: every one in a diagnosis model (its answer is
    not verified) and in a model with several buffers, none in a series car with one buffer
    (``RELAXED_ROW_WHERE_ENGINE_ON``), those with an engine on otherwise.

    Several buffers keep every cone because the check was fooled there: on the city bus
    (configs/city_bus_buffers.yaml, one long charge, never on) the restricted rows' answer
    passed ``verify`` at Clarabel's tolerances while 117 of its rows were binding at a 1e-10
    solve of the same program (an interior point keeps a binding row's slack above
    ``INACTIVE_MARGIN`` where its dual is small), and the record stood 6.2e-4 above the
    optimum with every cone (17.1402 against 17.1295 EUR/100 km); with every cone it is one
    solve instead of three (measured, docs/validation.md "Current limits").

    A speed choice, measured on the shipped studies (``hevstudy run``, docs/benchmarks.md):
    with the relaxed row where the engine is on, ``configs/phev_parallel.yaml`` needed a
    second solve in each of its 11 schedules (11 -> 22 solves, 20.8 -> 31.2 s of CPU: the
    engine charges the battery past its limit while driving the wheels) and
    ``configs/city_bus_buffers.yaml`` (battery and supercapacitor) in 9 more of its 24
    (42 -> 51 solves, 25.7 -> 31.0 s); the series cars with one battery solved as often as
    with the cone (series_phev 8, series_phev_wear 71 solves) and the long haul in one."""
    n = m.problem.demand.n
    p = m.problem
    if m.diagnose or len(p.buffers) > 1:
        return np.ones(n, bool)
    if RELAXED_ROW_WHERE_ENGINE_ON and p.combustion is None:  # one buffer here
        return np.zeros(n, bool)
    return np.asarray(m.engine_on, bool).copy()


def row_current(m: Any, n: int, b: Any) -> np.ndarray:
    """The current of each interval's linear row [A] (a guess: ``verify`` decides).

    ``i_max`` where the buffer can only discharge (``discharge_only``: the row is then exact);
    ``c_hi = max(i_max, -i_min)`` where the engine is on, a relaxation of both limits, since
    an engine that is on can charge the buffer at its full power while the motor may drain
    it, so either limit can bind there (with the restricted row ``c_lo`` there instead, the
    long haul's optimum moved from 10.534 to 11.503 EUR/100 km: the discharge limit binds at
    t = 28,700 s with the engine on, and each round of restoring found further intervals: 5
    solves, measured); ``c_lo`` elsewhere (engine off, a charger connected or the wheels
    giving power back: the charge current is the one that can bind there).
    """
    c_lo = min(b.cell_i_max_a, -b.cell_i_min_a)
    c_hi = max(b.cell_i_max_a, -b.cell_i_min_a)
    on = np.asarray(m.engine_on, bool)
    current = np.where(on, c_hi, c_lo)
    return np.where(discharge_only(m, n), b.cell_i_max_a, current).astype(float)


def define_current_limit(
    m: Any, nm: str, b: Any, s_B: Any, D: Any, L: cp.Variable, P_s: cp.Variable, u_ref: float
) -> None:
    """Buffer ``b``'s asymmetric current limit (eq. 22) with an SOC-dependent OCV: linear rows
    where the module docstring allows it, the hypograph cone where ``keep_cone`` says."""
    n = m.problem.demand.n
    current = row_current(m, n, b)
    cone = keep_cone(m)
    lim = CurrentLimit(
        owner=m,
        name=nm,
        n0=b.n_cells,
        resistance_ohm=b.cell_resistance_ohm,
        u_ref=u_ref,
        i_max_a=b.cell_i_max_a,
        i_min_a=b.cell_i_min_a,
        s_B=s_B,
        D=D,
        L=L,
        P_s=P_s,
        current_a=current,
        cone=cone,
    )
    lim.constraints = lim.rows()
    m.constraints += lim.constraints
    m.expr[f"{nm}-current_limit"] = lim


def limit_rows(problem: cp.Problem) -> list[CurrentLimit]:
    """The cone-free current-limit rows of a cvxpy problem, one entry per buffer."""
    out: list[CurrentLimit] = []
    for c in problem.constraints:
        lim = getattr(c, ROWS_ATTR, None)
        if lim is not None and all(lim is not x for x in out):
            out.append(lim)
    return out


def verify_and_restore(problem: cp.Problem, everywhere: bool = False) -> cp.Problem | None:
    """Check each buffer's cone-free rows at the solved point (``CurrentLimit.verify``).
    None when every check passes; else the problem again with a cone on each failing
    interval (on every interval with ``everywhere``)."""
    lims = limit_rows(problem)
    if not lims:
        return None
    removed: set[int] = set()
    added: list = []
    for lim in lims:
        bad = np.flatnonzero(~lim.cone) if everywhere else lim.verify()
        if bad.size == 0:
            continue
        old, new = lim.restore(bad)
        removed |= {id(c) for c in old}
        added += new
    if not removed:
        return None
    keep = [c for c in problem.constraints if id(c) not in removed]
    return cp.Problem(problem.objective, keep + added)
