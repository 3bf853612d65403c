"""Deterministic finite-horizon dynamic programming: one continuous state on a uniform grid,
optional discrete modes, gridded controls; the backward/forward passes run in numba kernels.

A formulation describes its problem as a :class:`TabulatedProblem`: the state-independent part
of every stage as arrays over (stage, next mode, control) (:class:`StageTables`), and a cheap
state-dependent transition (:class:`BatteryTransition` or :class:`AdditiveTransition`) that the
kernel evaluates for every grid state. :class:`CallbackProblem` is the flexible numpy path: one
vectorised model call per stage over (states, modes, controls). See docs/dp.md.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Literal

import numba
import numpy as np
import numpy.typing as npt

from hevstudy.dp import kernels as K
from hevstudy.errors import InfeasibleDesign

Method = Literal["line", "penalty"]
TerminalCost = Callable[[np.ndarray, int], np.ndarray]


# --------------------------------------------------------------------------------------------
# problem description
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class StateGrid:
    """Uniform grid of the continuous state: ``n`` points from ``lo`` to ``hi`` [state unit]."""

    lo: float
    hi: float
    n: int

    def __post_init__(self) -> None:
        if self.n < 2 or not self.hi > self.lo:
            raise ValueError(f"state grid needs n >= 2 and hi > lo, got {self}")

    @property
    def step(self) -> float:
        return (self.hi - self.lo) / (self.n - 1)

    @property
    def points(self) -> np.ndarray:
        return self.lo + self.step * np.arange(self.n)


@dataclass(frozen=True)
class Modes:
    """Discrete states (gear, engine on/off, ...): which switches are allowed and what they cost.

    ``allowed[m, mp]`` says whether mode ``mp`` may be chosen at a stage entered in mode ``m``;
    ``switch_cost[m, mp]`` is added to that stage's cost (e.g. fuel of an engine start).
    """

    names: tuple[str, ...] = ("only",)
    allowed: np.ndarray = field(default_factory=lambda: np.ones((1, 1), dtype=bool))
    switch_cost: np.ndarray = field(default_factory=lambda: np.zeros((1, 1)))

    @property
    def n(self) -> int:
        return len(self.names)

    @classmethod
    def free(cls, names: Sequence[str], switch_cost: np.ndarray | None = None) -> Modes:
        """Every switch allowed, with optional switching costs."""
        n = len(names)
        sw = np.zeros((n, n)) if switch_cost is None else np.asarray(switch_cost, float)
        return cls(tuple(names), np.ones((n, n), dtype=bool), sw)

    @classmethod
    def product(cls, a: Modes, b: Modes) -> Modes:
        """Modes (ma, mb) of two independent discrete states; switching costs add.

        Index of (ia, ib) is ``ia * b.n + ib`` (e.g. a = gears, b = engine off/on).
        """
        names = tuple(f"{x}|{y}" for x in a.names for y in b.names)
        allowed = np.kron(a.allowed.astype(int), b.allowed.astype(int)).astype(bool)
        sw = np.add.outer(a.switch_cost, b.switch_cost)  # [ia, ja, ib, jb]
        sw = sw.transpose(0, 2, 1, 3).reshape(a.n * b.n, a.n * b.n)
        return cls(names, allowed, sw)


@dataclass(frozen=True)
class AdditiveTransition:
    """``x' = x + drive``: the state increment is given per control (tests, simple stores)."""

    kind: int = K.KIND_ADDITIVE


@dataclass(frozen=True)
class BatteryTransition:
    """Battery equation evaluated per state inside the kernel (DPM's hev.m form).

    ``Ib = e*(Voc - sqrt(Voc^2 - 4 r P))/(2 r)`` [A] with ``P = drive`` the battery terminal
    power [W], ``r = r_dis`` and ``e = 1`` when P > 0, ``r = r_chg`` and ``e = eta_chg`` when
    P <= 0; ``SOC' = SOC - Ib*dt/capacity_As``. Voc [V] and the resistances [ohm] are linear in
    SOC over ``soc`` (clamped at the ends). Infeasible: Voc^2 < 4 r P, |Ib| above the limits.
    """

    soc: np.ndarray
    voc_V: np.ndarray
    r_dis_ohm: np.ndarray
    r_chg_ohm: np.ndarray
    capacity_As: float
    eta_chg: float = 1.0
    i_max_dis_A: float = np.inf
    i_max_chg_A: float = np.inf
    kind: int = K.KIND_BATTERY


Transition = AdditiveTransition | BatteryTransition


@dataclass(frozen=True)
class StageTables:
    """State-independent part of every stage, as arrays of shape (N, n_modes, n_u).

    drive : input of the transition per (stage, mode used in the stage, control): battery power
        [W] for :class:`BatteryTransition`, state increment for :class:`AdditiveTransition`.
    cost : stage cost (fuel [kg], ...), not depending on the state.
    reason : int8, 0 where feasible, else a code >= 8 named in ``reason_names``.
    dt_s : stage length [s], shape (N,).
    u : the control values of the grid (for trajectories), shape (n_u,).
    """

    drive: np.ndarray
    cost: np.ndarray
    reason: np.ndarray
    dt_s: np.ndarray
    u: np.ndarray
    reason_names: dict[int, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        shape = self.drive.shape
        if self.drive.ndim != 3 or self.cost.shape != shape or self.reason.shape != shape:
            raise ValueError("drive, cost and reason must all have shape (N, n_modes, n_u)")
        if self.dt_s.shape != (shape[0],) or self.u.shape != (shape[2],):
            raise ValueError("dt_s must have shape (N,) and u shape (n_u,)")
        if any(code < 8 for code in self.reason_names):
            raise ValueError("formulation reason codes start at 8 (1..7 are the engine's)")


@dataclass(frozen=True)
class TabulatedProblem:
    """The fast path: stage tables + a transition the kernel evaluates per state."""

    grid: StateGrid
    tables: StageTables
    transition: Transition
    x0: float
    modes: Modes = field(default_factory=Modes)
    mode0: int = 0

    @property
    def n_stages(self) -> int:
        return int(self.tables.drive.shape[0])


@dataclass(frozen=True)
class CallbackProblem:
    """The flexible numpy path.

    ``model(k, x)`` with x of shape (n_s,) returns ``(x_next, cost, reason)``, each of shape
    (n_s, n_modes, n_u): next state, stage cost, reason code (0 = feasible, >= 8 named in
    ``reason_names``) for the mode used in stage k and every control.
    """

    grid: StateGrid
    n_stages: int
    model: Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]
    x0: float
    u: np.ndarray
    modes: Modes = field(default_factory=Modes)
    mode0: int = 0
    reason_names: dict[int, str] = field(default_factory=dict)


@dataclass(frozen=True)
class DPResult:
    """Optimal trajectory and bookkeeping of one solve.

    x : continuous state at the stage boundaries, (N+1,). mode : mode at the start (index 0) and
    used during stage k (index k+1), (N+1,). u_index / u : control chosen per stage, (N,).
    stage_cost : cost of each stage including switching, (N,). total_cost : sum of stage costs
    plus terminal cost. cost_to_go_x0 : the backward pass's value at (x0, mode0).
    lines : (lower, upper) boundary lines, (N+1,) each (grid bounds in penalty mode).
    reach : (lower, upper) bounds of the states reachable from x0 (``kernels.forward_reach``:
    the hull over the modes, never narrower than the reachable set), (N+1,) each.
    evals : state-control
    evaluations of the backward pass (grid states x modes x controls, masked ones included);
    evals_computed : those actually computed (table-masked controls skipped).
    threads : numba threads the kernels ran with.
    backward_s, forward_s, setup_s : wall times [s].
    status : "optimal", or "terminal_violated" when the final state lies outside ``window``
        by more than rounding (``terminal_check``; possible with the penalty method only).
    terminal_violation : distance of the final state from ``window`` [state unit] (0 inside).
    notes : what the engine did that the caller should report (a widened window, a violated
        terminal condition), one sentence each.
    """

    method: str
    x: np.ndarray
    mode: np.ndarray
    u_index: np.ndarray
    u: np.ndarray
    stage_cost: np.ndarray
    total_cost: float
    cost_to_go_x0: float
    lines: tuple[np.ndarray, np.ndarray]
    reach: tuple[np.ndarray, np.ndarray]
    window: tuple[float, float]
    evals: int
    backward_s: float
    forward_s: float
    setup_s: float
    evals_computed: int = -1
    threads: int = 0
    status: str = "optimal"
    terminal_violation: float = 0.0
    notes: tuple[str, ...] = ()


# --------------------------------------------------------------------------------------------
# minimum on and off times: a counter of the stages since the last switch, as extra modes
# --------------------------------------------------------------------------------------------


def hold_stages(min_s: float, dt_s: np.ndarray) -> int:
    """Stages a run must last so that it lasts at least ``min_s`` [s] (at least 1).

    The mode counter counts stages, not seconds: on a cycle of variable step the count is taken
    at the shortest step, ``ceil(min_s / min(dt))``, so every run lasts at least ``min_s``
    (exactly on a uniform step, longer where the steps are longer). A stage-dependent counter
    would need stage-dependent switching rules, which the kernels do not have.
    """
    if min_s <= 0:
        return 1
    dt_min = float(np.min(np.asarray(dt_s, float)))
    return max(1, int(np.ceil(min_s / dt_min - 1e-9)))


@dataclass(frozen=True)
class HeldModes:
    """Modes augmented with a counter of the stages since the engine's last switch.

    Base mode ``m`` becomes the modes ``(m, j)``, j = 1 .. L (L = ``on_stages`` where the
    engine is on in ``m``, ``off_stages`` where it is off): j counts the stages the engine has
    been in its present state, saturating at L. A stage keeping the engine state moves j to
    ``min(j + 1, L)`` (a gear may change meanwhile); a stage switching it is allowed only from
    a saturated counter and enters ``j = 1``. So every on run lasts at least ``on_stages``
    stages and every off run ``off_stages`` (the first run counts as saturated before stage 0:
    the engine is taken to have been in its initial state long enough).

    modes : the augmented modes (switching costs those of the base switch);
    base : base mode of every augmented mode, (n,); level : its counter j, (n,).
    """

    modes: Modes
    base: np.ndarray
    level: np.ndarray

    def initial(self, mode0: int) -> int:
        """Augmented index of base mode ``mode0`` with a saturated counter."""
        idx = np.flatnonzero(self.base == mode0)
        return int(idx[-1])


def held_modes(modes: Modes, on: Sequence[bool], on_stages: int, off_stages: int) -> HeldModes:
    """``modes`` with the counter of :class:`HeldModes`; ``on[m]``: engine on in base mode m."""
    flags = np.asarray(on, bool)
    if flags.shape != (modes.n,):
        raise ValueError(f"on must give one flag per mode ({modes.n}), got {flags.shape}")
    if on_stages < 1 or off_stages < 1:
        raise ValueError("on_stages and off_stages must be >= 1")
    length = np.where(flags, on_stages, off_stages)
    base = np.repeat(np.arange(modes.n), length)
    level = np.concatenate([np.arange(1, n + 1) for n in length])
    sat = level == length[base]
    same = flags[base][:, None] == flags[base][None, :]
    nxt = np.minimum(level + 1, length[base])
    keep = same & (level[None, :] == nxt[:, None])
    switch = ~same & sat[:, None] & (level[None, :] == 1)
    allowed = modes.allowed[base][:, base] & (keep | switch)
    names = tuple(f"{modes.names[b]}#{j}" for b, j in zip(base, level, strict=True))
    cost = modes.switch_cost[base][:, base]
    return HeldModes(Modes(names, allowed, cost), base, level)


def hold_problem(
    problem: TabulatedProblem, on: Sequence[bool], min_on_s: float, min_off_s: float
) -> tuple[TabulatedProblem, HeldModes | None]:
    """``problem`` with least on and off times [s] of the engine (``on[m]``: on in mode m).

    Returns the problem unchanged and None when both are 0. The stage tables of every counter
    level are those of its base mode; solve the returned problem and map its result back with
    :func:`unhold`.
    """
    if min_on_s <= 0 and min_off_s <= 0:
        return problem, None
    dt = problem.tables.dt_s
    held = held_modes(problem.modes, on, hold_stages(min_on_s, dt), hold_stages(min_off_s, dt))
    t = problem.tables
    tab = StageTables(
        drive=np.ascontiguousarray(t.drive[:, held.base]),
        cost=np.ascontiguousarray(t.cost[:, held.base]),
        reason=np.ascontiguousarray(t.reason[:, held.base]),
        dt_s=t.dt_s,
        u=t.u,
        reason_names=t.reason_names,
    )
    out = TabulatedProblem(
        grid=problem.grid,
        tables=tab,
        transition=problem.transition,
        x0=problem.x0,
        modes=held.modes,
        mode0=held.initial(problem.mode0),
    )
    return out, held


def unhold(res: DPResult, held: HeldModes | None) -> DPResult:
    """A result of a :func:`hold_problem` problem with its modes mapped back to the base modes."""
    if held is None:
        return res
    from dataclasses import replace

    return replace(res, mode=held.base[np.asarray(res.mode, int)])


def held_terminal(f: TerminalCost | None, held: HeldModes | None) -> TerminalCost | None:
    """A terminal cost ``f(x, base mode)`` as one of the augmented modes of ``held``."""
    if f is None or held is None:
        return f
    base = held.base
    return lambda x, m: f(x, int(base[m]))


def runs_respect_min_times(
    on: np.ndarray, dt_s: np.ndarray, min_on_s: float, min_off_s: float, *, tol_s: float = 1e-9
) -> bool:
    """Whether every on run of ``on`` (engine on per stage) lasts at least ``min_on_s`` and every
    off run at least ``min_off_s`` [s], ``dt_s`` the stage lengths. The first run is exempt (it
    continues the state before stage 0) and so is the last (the cycle ends it, not a switch)."""
    on = np.asarray(on, bool)
    dt = np.broadcast_to(np.asarray(dt_s, float), on.shape)
    edges = np.flatnonzero(np.diff(on.astype(np.int8))) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [on.size]])
    for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
        if i == 0 or i == len(starts) - 1:
            continue
        need = min_on_s if on[a] else min_off_s
        if float(dt[a:b].sum()) < need - tol_s:
            return False
    return True


# --------------------------------------------------------------------------------------------
# fast path
# --------------------------------------------------------------------------------------------


AUTO_THREADS_MIN_EVALS = 2e7  # below this a solve takes ~0.1 s: not worth probing the CPUs


def _proc_stat() -> tuple[float, float] | None:
    """(idle + iowait, total) jiffies of all CPUs from /proc/stat (None where unavailable)."""
    try:
        with open("/proc/stat") as f:
            fields = [float(v) for v in f.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    return fields[3] + (fields[4] if len(fields) > 4 else 0.0), sum(fields)


@dataclass
class _LoadWindow:
    """Bookkeeping that lets ``idle_cpus`` measure over the time since the last solve ended.

    ``mark`` is the /proc/stat reading, the wall clock, the calling thread and its CPU time at
    the end of the last solve run under :func:`watching_load`; ``started`` counts the solves
    begun (a window that saw another solve start is not used); ``active`` those running now.
    """

    lock: threading.Lock = field(default_factory=threading.Lock)
    active: int = 0
    started: int = 0
    mark: tuple[tuple[float, float], float, int, float, int, float] | None = None


_LOAD = _LoadWindow()
#: a window older than this is stale for "idle right now": a fresh sample is taken instead
LOAD_WINDOW_MAX_AGE_S = 5.0


@contextmanager
def watching_load() -> Iterator[None]:
    """Register a solve for :func:`idle_cpus`: its end is where the next window starts."""
    with _LOAD.lock:
        _LOAD.active += 1
        _LOAD.started += 1
    try:
        yield
    finally:
        stat = _proc_stat()
        with _LOAD.lock:
            _LOAD.active -= 1
            _LOAD.mark = None
            if stat is not None and _LOAD.active == 0:
                _LOAD.mark = (
                    stat,
                    time.perf_counter(),
                    threading.get_ident(),
                    time.thread_time(),
                    _LOAD.started,
                    _children_cpu(),
                )


def _children_cpu() -> float:
    """CPU time [s] of this process's child processes that have ended and been waited for."""
    t = os.times()
    return t.children_user + t.children_system


def _window_since_last_solve(sample_s: float) -> float | None:
    """Idle CPUs since the last solve ended, when that window is clean: the same thread, no
    solve begun or running since, younger than ``LOAD_WINDOW_MAX_AGE_S``; topped up by a sleep
    to ``sample_s`` when shorter. The calling thread's own CPU time in the window and that of
    a child process that ended in it (the user's work between two solves, a CLI run or a
    benchmark's yardstick, done by now) count as idle: a subprocess run between two solves
    made the second take one thread on an idle 2-core machine (found in the fifth session's
    benchmarks). The children's CPU counts only when it is no more than the window's length
    (what one child could have spent inside it), up to the window's busy CPU time. None when
    the window is not clean."""
    with _LOAD.lock:
        mark, started, active = _LOAD.mark, _LOAD.started, _LOAD.active
    if mark is None or active > 1:  # the solve that asks is active itself
        return None
    stat0, wall0, thread, cpu0, started0, children0 = mark
    # the solve that asks has registered itself already, so one more start is its own
    if thread != threading.get_ident() or started > started0 + 1:
        return None
    age = time.perf_counter() - wall0
    if age > LOAD_WINDOW_MAX_AGE_S:
        return None
    if age < sample_s:
        time.sleep(sample_s - age)
    idle = _idle_between(stat0, _proc_stat())
    if idle is None:
        return None
    wall = time.perf_counter() - wall0
    n_cpu = float(os.cpu_count() or 1)
    idle_raw = idle
    idle += (time.thread_time() - cpu0) / wall
    # the children's CPU is counted when it is reaped, whole: only when it fits in the window
    # (a single-threaded child that ran inside it), and never more than the window's busy
    # time, so a child that ran before the window and was reaped in it (1 s of CPU, a 0.1 s
    # window: "2 idle CPUs" on a fully busy machine, found in review) counts for nothing
    children = _children_cpu() - children0
    if 0.0 < children <= wall:
        idle += min(children / wall, max(n_cpu - idle_raw, 0.0))
    return min(max(idle, 0.0), n_cpu)


def _idle_between(a: tuple[float, float] | None, b: tuple[float, float] | None) -> float | None:
    """CPUs idle between two ``_proc_stat`` readings (None where either is missing or no time
    passed)."""
    if a is None or b is None or b[1] <= a[1]:
        return None
    return (os.cpu_count() or 1) * (b[0] - a[0]) / (b[1] - a[1])


def idle_cpus(sample_s: float = 0.03) -> float | None:
    """Number of CPUs idle now, from /proc/stat (None where unavailable).

    Measured over the time since the previous solve ended when that window is clean (see
    ``_window_since_last_solve``: a sweep or a benchmark that calls ``solve`` repeatedly pays
    no sampling delay), else over a fresh sample of ``sample_s`` [s].
    """
    idle = _window_since_last_solve(sample_s)
    if idle is not None:
        return idle
    a = _proc_stat()
    if a is None:
        return None
    time.sleep(sample_s)
    return _idle_between(a, _proc_stat())


#: a transition as the kernels take it: SOC breakpoints [-], OCV [V], discharge and charge
#: resistance [Ohm] at them, charge efficiency [-], discharge and charge current limits [A]
TransitionArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, float]
#: what every kernel takes after its stage tables: the transition, then the state grid
#: (lowest state, step, number of points)
KernelCommon = tuple[
    np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, float, float, float, float, int
]


def _transition_arrays(tr: Transition, grid: StateGrid) -> TransitionArrays:
    if isinstance(tr, BatteryTransition):
        bp = np.asarray(tr.soc, float)
        voc = np.asarray(tr.voc_V, float)
        rd = np.asarray(tr.r_dis_ohm, float)
        rc = np.asarray(tr.r_chg_ohm, float)
        return bp, voc, rd, rc, float(tr.eta_chg), float(tr.i_max_dis_A), float(tr.i_max_chg_A)
    one = np.array([grid.lo, grid.hi])
    return one, np.ones(2), np.ones(2), np.ones(2), 1.0, np.inf, np.inf


def monotone_pack_note(tr: Transition) -> str:
    """ "" when the battery tables meet the premise of the reach pass and the boundary lines
    (docs/dp.md, "When the next state is monotone": Voc non-decreasing in SOC, R_dis
    non-increasing, the deliverable power Voc^2 / (4 R_dis) non-decreasing), else a sentence
    naming the first table that breaks it. A pack that breaks it may have feasible final states
    refused (found in review: R_dis = [1, 1, 0.1, 1, 1] ohm made a feasible 5 kW discharge
    "dead")."""
    if not isinstance(tr, BatteryTransition):
        return ""
    soc = np.asarray(tr.soc, float)
    voc = np.asarray(tr.voc_V, float)
    rd = np.asarray(tr.r_dis_ohm, float)
    tol = 1e-12
    checks = (
        ("the open-circuit voltage falls", np.diff(voc) < -tol * np.abs(voc[1:])),
        ("the discharge resistance rises", np.diff(rd) > tol * np.abs(rd[1:])),
        (
            "the deliverable power Voc^2 / (4 R_dis) falls",
            np.diff(voc**2 / (4.0 * rd)) < -tol * np.abs(voc[1:] ** 2 / rd[1:]),
        ),
    )
    for what, bad in checks:
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            return (
                f"{what} with SOC between {soc[k]:g} and {soc[k + 1]:g}: the reach pass and "
                "the boundary lines assume it does not (docs/dp.md), so a feasible final "
                "state may be refused as unreachable"
            )
    return ""


def _reason_text(hist: np.ndarray, names: dict[int, str]) -> str:
    allnames = {**K.ENGINE_REASONS, **names}
    total = int(hist.sum())
    parts = []
    for code in np.argsort(hist)[::-1]:
        if hist[code] == 0:
            break
        label = allnames.get(int(code), f"reason code {int(code)}")
        parts.append(f"{label} ({100.0 * hist[code] / total:.0f} %)")
    return "; ".join(parts) if parts else "no control defined"


def _check_window(window: tuple[float, float], grid: StateGrid) -> tuple[float, float]:
    lo, hi = float(window[0]), float(window[1])
    if hi < lo:
        raise InfeasibleDesign(f"final window [{lo}, {hi}] is empty")
    lo_c, hi_c = max(lo, grid.lo), min(hi, grid.hi)
    if lo_c > hi_c:
        raise InfeasibleDesign(
            f"final window [{lo}, {hi}] lies outside the state grid [{grid.lo}, {grid.hi}]",
            hint="widen the state grid or move the final window",
        )
    return lo_c, hi_c


def _penalty_window(
    window: tuple[float, float], grid: StateGrid
) -> tuple[tuple[float, float], str | None]:
    """The window the penalty method can use, and a note if it had to be widened.

    The penalty method's terminal cost is 0 only on grid points inside the window; a window
    between two grid points (narrower than a step) would make every final state cost the
    penalty. It is widened to the nearer of the two neighbouring grid points."""
    lo, hi = window
    h = grid.step
    tol = K.TOL_STEPS * h
    i_a = int(np.floor((hi + tol - grid.lo) / h))
    if grid.lo + i_a * h >= lo - tol:
        return window, None  # a grid point lies inside
    x_a = grid.lo + i_a * h
    x_b = min(x_a + h, grid.hi)
    new = (x_a, hi) if lo - x_a <= x_b - hi else (lo, x_b)
    return new, (
        f"final window [{lo:.6g}, {hi:.6g}] holds no point of the state grid (step {h:.3g}); "
        f"the penalty method needs one: widened to [{new[0]:.6g}, {new[1]:.6g}]"
    )


def terminal_check(
    x_final: float, window: tuple[float, float], grid: StateGrid
) -> tuple[str, float, str | None]:
    """(status, violation, note) of a final state against the final window.

    The window is the user's requirement and the grid a numerical choice, so the only slack is
    rounding (``K.TOL_STEPS`` grid steps, 1e-9): a final state outside the window by more is
    ``terminal_violated``, whatever the grid step. The penalty method can end there: its
    terminal cost is interpolated between grid points inside and outside the window, so a final
    state a few hundredths of a step outside costs a few hundredths of the penalty, which the
    optimiser may trade for fuel. The boundary-line method clamps to the window."""
    lo, hi = window
    v = max(lo - x_final, x_final - hi, 0.0)
    if v <= K.TOL_STEPS * grid.step:
        return "optimal", 0.0, None
    return (
        "terminal_violated",
        v,
        (
            f"final state {x_final:.6g} lies outside the final window [{lo:.6g}, {hi:.6g}] by "
            f"{v:.3g} ({v / grid.step:.3g} grid steps): not optimal for that window; use the "
            "boundary-line method (terminal: boundary_line) or a finer state grid"
        ),
    )


def _terminal_values(
    xg: np.ndarray,
    tol: float,
    n_m: int,
    window: tuple[float, float],
    method: Method,
    penalty: float,
    terminal_cost: TerminalCost | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo, hi = window
    JN = np.zeros((n_m, xg.size))
    Jlo = np.zeros(n_m)
    Jhi = np.zeros(n_m)
    for m in range(n_m):
        if terminal_cost is not None:
            JN[m] = np.asarray(terminal_cost(xg, m), float)
            Jlo[m], Jhi[m] = np.asarray(terminal_cost(np.array([lo, hi]), m), float)
        if method == "penalty":
            # DPM's plain penalty: 0 on grid points inside the window, MyInf elsewhere
            inside = (xg >= lo - tol) & (xg <= hi + tol)
            JN[m] = np.where(inside, JN[m], penalty)
    return np.minimum(JN, penalty), np.minimum(Jlo, penalty), np.minimum(Jhi, penalty)


def _store_dtype(n_stages: int, n_m: int, n_x: int, store_dtype) -> type:
    if store_dtype is not None:
        return np.dtype(store_dtype).type
    return np.float64 if (n_stages + 1) * n_m * n_x * 8 <= 512e6 else np.float32


def solve(
    problem: TabulatedProblem,
    window: tuple[float, float],
    *,
    method: Method = "line",
    penalty: float = 1e4,
    terminal_cost: TerminalCost | None = None,
    grid_mode: Literal["lines", "fixed"] = "lines",
    forward_margin_cells: int | None = None,
    line_samples: int = 33,
    store_dtype: npt.DTypeLike | None = None,
    threads: int | Literal["auto"] | None = "auto",
) -> DPResult:
    """Solve a tabulated problem; the final continuous state must lie in ``window``.

    method : "line" (boundary-line method: cost-to-go interpolated only between the lines, with
        the boundary states' exact costs) or "penalty" (DPM's plain penalty: terminal cost
        ``penalty`` on grid points outside the window).
    penalty : cost of an infeasible step and cap of the cost-to-go (DPM's MyInf), in cost units.
    terminal_cost : optional ``f(x, mode) -> cost`` added at the end.
    grid_mode : with the line method, "lines" spans the ``grid.n`` points of every stage
        between that stage's boundary lines (DPM's default, FixedGrid = 0: the grid is finest
        where the window is narrow); "fixed" keeps the uniform grid and interpolates between
        the lines and the neighbouring grid points. Ignored by the penalty method.
    forward_margin_cells : if set, grid points farther than this many cells outside the range
        reachable from x0 are not computed (per-stage feasible bounds; see docs/dp.md). With the
        line method the lines always bound the computed range.
    line_samples : states sampled per stage to locate the boundary lines before bisection.
    store_dtype : dtype of the stored cost-to-go (default float64 up to 512 MB, else float32).
    threads : numba threads for this solve; None keeps numba's setting; "auto" (default) keeps
        it for small problems and, for large ones, lowers it to the number of CPUs idle right
        now (``idle_cpus``): the backward pass synchronises its threads once per stage, and a
        thread that has to wait for a busy CPU stalls every stage (docs/dp.md, "Threads").

    A window narrower than a grid step is solved as given by the line method and widened to
    the nearer grid point by the penalty method (with a note in ``DPResult.notes``); a final
    state outside the window gives ``DPResult.status == "terminal_violated"``.

    Raises InfeasibleDesign naming the first stage without a feasible control and why.
    """
    with watching_load():
        if threads == "auto":
            threads = _auto_threads(problem)
        with numba_threads(threads):
            return _solve(
                problem,
                window,
                method=method,
                penalty=penalty,
                terminal_cost=terminal_cost,
                grid_mode=grid_mode,
                forward_margin_cells=forward_margin_cells,
                line_samples=line_samples,
                store_dtype=store_dtype,
            )


def _auto_threads(problem: TabulatedProblem) -> int | None:
    """``threads="auto"``: None (numba's setting) for a small problem; for a large one the
    number of CPUs idle now, at most numba's setting and at least 1."""
    n_stages, n_m, n_u = problem.tables.drive.shape
    if n_stages * n_m * n_u * problem.grid.n < AUTO_THREADS_MIN_EVALS:
        return None
    idle = idle_cpus()
    if idle is None:
        return None
    return max(1, min(numba.get_num_threads(), int(idle + 0.5)))


@contextmanager
def numba_threads(threads: int | None) -> Iterator[None]:
    """numba's thread count set to ``threads`` inside the block, restored after it (None:
    numba's setting is left as it is)."""
    if threads is None:
        yield
        return
    before = numba.get_num_threads()
    numba.set_num_threads(int(threads))
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _solve(
    problem: TabulatedProblem,
    window: tuple[float, float],
    *,
    method: Method,
    penalty: float,
    terminal_cost: TerminalCost | None,
    grid_mode: Literal["lines", "fixed"],
    forward_margin_cells: int | None,
    line_samples: int,
    store_dtype: npt.DTypeLike | None,
) -> DPResult:
    """:func:`solve` at numba's current thread count."""
    t0 = time.perf_counter()
    grid, tab, tr = problem.grid, problem.tables, problem.transition
    window = _check_window(window, grid)
    notes: list[str] = []
    if method == "penalty":
        window, note = _penalty_window(window, grid)
        notes += [note] if note else []
    n_stages, n_m, _ = tab.drive.shape
    if problem.modes.n != n_m:
        raise ValueError(f"{problem.modes.n} modes but stage tables have {n_m}")
    drive = np.ascontiguousarray(tab.drive, dtype=np.float64)
    cost = np.ascontiguousarray(tab.cost, dtype=np.float64)
    reason = np.ascontiguousarray(tab.reason, dtype=np.int8)
    cap = tr.capacity_As if isinstance(tr, BatteryTransition) else 1.0
    dt_over_q = np.ascontiguousarray(np.asarray(tab.dt_s, float) / cap)
    bp, voc_bp, rd_bp, rc_bp, eta, imd, imc = _transition_arrays(tr, grid)
    allowed = np.ascontiguousarray(problem.modes.allowed, dtype=np.bool_)
    switch = np.ascontiguousarray(problem.modes.switch_cost, dtype=np.float64)
    h = grid.step
    common: KernelCommon = (bp, voc_bp, rd_bp, rc_bp, eta, imd, imc, grid.lo, h, grid.n)

    # 1. forward-reachable range from x0 (and the diagnosis if it dies out)
    caveat = monotone_pack_note(tr)
    if caveat:
        notes.append(f"battery tables: {caveat}")
    reach_lo, reach_hi = _forward_reach(
        problem, drive, reason, dt_over_q, common, allowed, window, caveat
    )

    # 2. boundary lines (auxiliary backward pass)
    if method not in ("line", "penalty"):
        raise ValueError(f"method must be 'line' or 'penalty', not {method!r}")
    use_lines = method == "line"
    lines_lo, lines_hi = _boundary_lines(
        problem, drive, reason, dt_over_q, common, window, line_samples, use_lines
    )

    # 3. per-stage grids and feasible bounds: lines (exact), optionally forward reach + margin
    gx0, gh, i_first, i_last = _stage_grids(
        grid,
        n_stages,
        use_lines and grid_mode == "lines",
        grid_mode,
        (lines_lo, lines_hi),
        (reach_lo, reach_hi),
        forward_margin_cells,
    )

    # 4. backward pass
    dtype = _store_dtype(n_stages, n_m, grid.n, store_dtype)
    J = np.empty((n_stages + 1, n_m, grid.n), dtype=dtype)
    Jlo = np.empty((n_stages + 1, n_m))
    Jhi = np.empty((n_stages + 1, n_m))
    xg_end = gx0[-1] + gh[-1] * np.arange(grid.n)
    J[-1], Jlo[-1], Jhi[-1] = _terminal_values(
        xg_end, K.TOL_STEPS * h, n_m, window, method, penalty, terminal_cost
    )
    t1 = time.perf_counter()
    evals, computed = K.backward(
        tr.kind,
        drive,
        cost,
        reason,
        dt_over_q,
        bp,
        voc_bp,
        rd_bp,
        rc_bp,
        eta,
        imd,
        imc,
        grid.lo,
        h,
        grid.n,
        allowed,
        switch,
        lines_lo,
        lines_hi,
        use_lines,
        float(penalty),
        i_first,
        i_last,
        gx0,
        gh,
        bool(use_lines and grid_mode == "lines"),
        J,
        Jlo,
        Jhi,
        numba.get_num_threads(),
    )
    t2 = time.perf_counter()

    # 5. forward pass with the continuous state
    xs = np.empty(n_stages + 1)
    ms = np.empty(n_stages + 1, dtype=np.int64)
    js = np.empty(n_stages, dtype=np.int64)
    sc = np.empty(n_stages)
    fail = K.forward(
        tr.kind,
        drive,
        cost,
        reason,
        dt_over_q,
        *common,
        allowed,
        switch,
        lines_lo,
        lines_hi,
        use_lines,
        float(penalty),
        gx0,
        gh,
        J,
        Jlo,
        Jhi,
        float(problem.x0),
        int(problem.mode0),
        xs,
        ms,
        js,
        sc,
    )
    t3 = time.perf_counter()
    j0 = float(
        K.lookup(
            float(problem.x0),
            np.asarray(J[0, problem.mode0], float),
            float(Jlo[0, problem.mode0]),
            float(Jhi[0, problem.mode0]),
            float(lines_lo[0]),
            float(lines_hi[0]),
            float(gx0[0]),
            float(gh[0]),
            grid.n,
            use_lines,
        )
    )
    if fail >= 0 or j0 >= penalty:
        at = f"stage {fail}" if fail >= 0 else "stage 0"
        raise InfeasibleDesign(
            f"{at}: no feasible path to the final window [{window[0]}, {window[1]}] on this grid "
            f"(cost-to-go at x0 = {j0:.6g}, penalty {penalty:g})",
            hint="refine the state grid, use method='line', or relax the final window",
        )
    total = float(sc.sum())
    if terminal_cost is not None:
        total += float(np.asarray(terminal_cost(xs[-1:], int(ms[-1])), float)[0])
    status, violation, note = terminal_check(float(xs[-1]), window, grid)
    notes += [note] if note else []
    return DPResult(
        status=status,
        terminal_violation=violation,
        notes=tuple(notes),
        method=method,
        x=xs,
        mode=ms,
        u_index=js,
        u=np.asarray(tab.u, float)[js],
        stage_cost=sc,
        total_cost=total,
        cost_to_go_x0=float(j0),
        lines=(lines_lo, lines_hi),
        reach=(reach_lo, reach_hi),
        window=window,
        evals=int(evals),
        evals_computed=int(computed),
        threads=numba.get_num_threads(),
        backward_s=t2 - t1,
        forward_s=t3 - t2,
        setup_s=t1 - t0,
    )


def _forward_reach(
    problem: TabulatedProblem,
    drive: np.ndarray,
    reason: np.ndarray,
    dt_over_q: np.ndarray,
    common: KernelCommon,
    allowed: np.ndarray,
    window: tuple[float, float],
    caveat: str,
) -> tuple[np.ndarray, np.ndarray]:
    """(lowest, highest) state reachable from x0 at every stage; InfeasibleDesign if the
    reachable set dies out (naming the stage and why) or misses the final window."""
    tab, tr = problem.tables, problem.transition
    n_stages, n_m, _ = tab.drive.shape
    h = problem.grid.step
    reach_lo = np.empty(n_stages + 1)
    reach_hi = np.empty(n_stages + 1)
    mode_lo = np.empty((n_stages + 1, n_m))
    mode_hi = np.empty((n_stages + 1, n_m))
    hist = np.zeros(K.N_REASONS, dtype=np.int64)
    dead = K.forward_reach(
        tr.kind,
        drive,
        reason,
        dt_over_q,
        *common,
        float(problem.x0),
        int(problem.mode0),
        allowed,
        reach_lo,
        reach_hi,
        mode_lo,
        mode_hi,
        hist,
    )
    if dead >= 0:
        raise InfeasibleDesign(
            f"stage {dead}: no feasible control from any reachable state "
            f"(x in [{reach_lo[dead]:.6g}, {reach_hi[dead]:.6g}]): "
            f"{_reason_text(hist, tab.reason_names)}" + (f" (caveat: {caveat})" if caveat else ""),
            hint="the design cannot follow the cycle there; check component limits",
        )
    if reach_hi[-1] < window[0] - K.TOL_STEPS * h or reach_lo[-1] > window[1] + K.TOL_STEPS * h:
        raise InfeasibleDesign(
            f"final window [{window[0]}, {window[1]}] unreachable: the final state reachable "
            f"from x0 = {problem.x0} lies in [{reach_lo[-1]:.6g}, {reach_hi[-1]:.6g}]"
            + (f" (caveat: {caveat})" if caveat else ""),
            hint="move the final window or the initial state",
        )
    return reach_lo, reach_hi


def _boundary_lines(
    problem: TabulatedProblem,
    drive: np.ndarray,
    reason: np.ndarray,
    dt_over_q: np.ndarray,
    common: KernelCommon,
    window: tuple[float, float],
    line_samples: int,
    use_lines: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) boundary line at every stage: the states from which the final window can
    still be reached (the whole grid without ``use_lines``)."""
    grid = problem.grid
    n_stages = problem.tables.drive.shape[0]
    lines_lo = np.full(n_stages + 1, grid.lo)
    lines_hi = np.full(n_stages + 1, grid.hi)
    if not use_lines:
        return lines_lo, lines_hi
    empty = K.boundary_lines(
        problem.transition.kind,
        drive,
        reason,
        dt_over_q,
        *common,
        window[0],
        window[1],
        int(line_samples),
        lines_lo,
        lines_hi,
    )
    if empty >= 0:
        raise InfeasibleDesign(
            f"stage {empty}: {K.ENGINE_REASONS[K.REASON_FINAL_WINDOW]} from any state "
            f"of the grid (final window [{window[0]}, {window[1]}])",
            hint="move the final window",
        )
    return lines_lo, lines_hi


def _stage_grids(
    grid: StateGrid,
    n_stages: int,
    span_lines: bool,
    grid_mode: str,
    lines: tuple[np.ndarray, np.ndarray],
    reach: tuple[np.ndarray, np.ndarray],
    forward_margin_cells: int | None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(first grid state, grid step) of every stage, and the (first, last) grid index each
    stage computes: the grid spans the lines (``span_lines``), or stays uniform and is bounded
    by the lines and, with ``forward_margin_cells``, by the forward reach plus that margin."""
    lines_lo, lines_hi = lines
    h = grid.step
    if span_lines:
        gx0 = lines_lo.copy()
        gh = (lines_hi - lines_lo) / (grid.n - 1)
    elif grid_mode in ("fixed", "lines"):
        gx0 = np.full(n_stages + 1, grid.lo)
        gh = np.full(n_stages + 1, h)
    else:
        raise ValueError(f"grid_mode must be 'lines' or 'fixed', not {grid_mode!r}")
    lo_b, hi_b = lines_lo[:-1].copy(), lines_hi[:-1].copy()
    if forward_margin_cells is not None:
        lo_b = np.maximum(lo_b, reach[0][:-1] - forward_margin_cells * h)
        hi_b = np.minimum(hi_b, reach[1][:-1] + forward_margin_cells * h)
    # one grid point beyond each bound so the lookup between a line and the grid has its nodes
    if span_lines:
        i_first = np.zeros(n_stages, dtype=np.int64)
        i_last = np.full(n_stages, grid.n - 1, dtype=np.int64)
    else:
        i_first = np.clip(np.floor((lo_b - grid.lo) / h + K.TOL_STEPS) - 1, 0, grid.n - 1)
        i_last = np.clip(np.ceil((hi_b - grid.lo) / h - K.TOL_STEPS) + 1, 0, grid.n - 1)
        i_first, i_last = i_first.astype(np.int64), i_last.astype(np.int64)
    return gx0, gh, i_first, i_last


def diagnostics(res: DPResult) -> dict:
    """The engine's bookkeeping a formulation puts in ``Solution.extra`` (docs/dp.md)."""
    out = {
        "dp_method": res.method,
        "dp_evals": res.evals,
        "dp_backward_s": res.backward_s,
        "dp_forward_s": res.forward_s,
        "final_window": list(res.window),
        "dp_status": res.status,
        "reachable_final_state": [float(res.reach[0][-1]), float(res.reach[1][-1])],
    }
    if res.notes:
        out["dp_notes"] = list(res.notes)
    if res.status != "optimal":
        out["terminal_violation"] = res.terminal_violation
    return out


def with_notes(message: str, res: DPResult) -> str:
    """A solution message followed by the engine's notes (widened window, violation)."""
    return "; ".join([message, *res.notes])


def solve_family(
    problem: TabulatedProblem, windows: Sequence[tuple[float, float]], **kwargs
) -> list[DPResult]:
    """One solve per final window, sharing the stage tables and the compiled kernels.

    The cost-to-go depends on the final window through the terminal condition and, with the
    boundary-line method, through the lines at every stage, so the backward pass itself is
    re-run per window; what is reused is everything state-independent (the formulation's
    tables, built once by the caller) and the compiled code. See docs/dp.md.
    """
    return [solve(problem, w, **kwargs) for w in windows]


# --------------------------------------------------------------------------------------------
# generic numpy path (and the reference implementation of the kernels)
# --------------------------------------------------------------------------------------------


def _np_lookup(xn, J, jlo, jhi, xlo, xhi, grid: StateGrid, use_lines: bool):
    h = grid.step
    if use_lines:
        xn = np.clip(xn, xlo, xhi)
    i0 = np.clip(np.floor((xn - grid.lo) / h).astype(np.int64), 0, grid.n - 2)
    xa = grid.lo + i0 * h
    xb = xa + h
    ja = J[i0]
    jb = J[i0 + 1]
    if use_lines:
        left = xa < xlo
        right = xb > xhi
        xa = np.where(left, xlo, xa)
        ja = np.where(left, jlo, ja)
        xb = np.where(right, xhi, xb)
        jb = np.where(right, jhi, jb)
    span = xb - xa
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.clip(np.where(span > 0, (xn - xa) / np.where(span > 0, span, 1.0), 0.0), 0.0, 1.0)
    out = ja + (jb - ja) * t
    return np.where(span > 0, out, np.minimum(ja, jb))


def _np_feasible(xn, reason, grid: StateGrid, lo_n, hi_n, use_lines):
    tol = K.TOL_STEPS * grid.step
    ok = (reason == 0) & (xn >= grid.lo - tol) & (xn <= grid.hi + tol)
    if use_lines:
        ok &= (xn >= lo_n - tol) & (xn <= hi_n + tol)
    return ok


def _np_stage_values(
    problem: CallbackProblem, k, x, Jn, Jlo_n, Jhi_n, lo_n, hi_n, use_lines, penalty
):
    """Best value per next mode (n_s, n_m), capped at the penalty, and the raw values
    (n_s, n_m, n_u) with inf where infeasible; plus next states and stage costs."""
    xn, c, rs = problem.model(k, np.atleast_1d(np.asarray(x, float)))
    ok = _np_feasible(xn, rs, problem.grid, lo_n, hi_n, use_lines)
    raw = np.full(xn.shape, np.inf)
    for mp in range(xn.shape[1]):
        v = c[:, mp, :] + _np_lookup(
            xn[:, mp, :], Jn[mp], Jlo_n[mp], Jhi_n[mp], lo_n, hi_n, problem.grid, use_lines
        )
        raw[:, mp, :] = np.where(ok[:, mp, :], v, np.inf)
    q = np.minimum(raw.min(axis=2), penalty)
    return q, raw, xn, c


def _np_lines(problem: CallbackProblem, window, lines_lo, lines_hi, n_samples=33):
    """numpy twin of kernels.boundary_lines (same samples, same bisection)."""
    g = problem.grid
    tol = K.TOL_STEPS * g.step

    def extremes(k, x):
        xn, _, rs = problem.model(k, np.atleast_1d(np.asarray(x, float)))
        ok = _np_feasible(xn, rs, g, 0, 0, False)
        lo = np.where(ok, xn, np.inf).reshape(xn.shape[0], -1).min(axis=1)
        hi = np.where(ok, xn, -np.inf).reshape(xn.shape[0], -1).max(axis=1)
        return lo, hi

    def bisect(k, a, b, pred):
        for _ in range(200):
            c = 0.5 * (a + b)
            if c <= a or c >= b:
                break
            lo, hi = extremes(k, c)
            if pred(lo[0], hi[0]):
                b = c
            else:
                a = c
        return a, b

    n = problem.n_stages
    lines_lo[n], lines_hi[n] = window
    for k in range(n - 1, -1, -1):
        t_lo, t_hi = lines_lo[k + 1] - tol, lines_hi[k + 1] + tol
        for ns in (n_samples, g.n):
            xs = g.lo + (g.hi - g.lo) * np.arange(ns) / (ns - 1)
            lo, hi = extremes(k, xs)
            ok = (hi >= lo) & (hi >= t_lo) & (lo <= t_hi)
            if ok.any():
                break
        else:
            # narrower than a grid step: kernels._narrow_lines
            def reaches(lo, hi, t_lo=t_lo):
                return hi >= t_lo and hi >= lo

            def stays(lo, hi, t_hi=t_hi):
                return not (lo <= t_hi and hi >= lo)

            e_lo, e_hi = extremes(k, np.array([g.lo, g.hi]))
            if not reaches(e_lo[1], e_hi[1]):
                return k
            xl = g.lo if reaches(e_lo[0], e_hi[0]) else bisect(k, g.lo, g.hi, reaches)[1]
            xh = g.hi if not stays(e_lo[1], e_hi[1]) else bisect(k, xl, g.hi, stays)[0]
            m_lo, m_hi = extremes(k, np.array([0.5 * (xl + xh)]))
            if xh < xl or not (m_hi[0] >= m_lo[0] and m_hi[0] >= t_lo and m_lo[0] <= t_hi):
                return k
            lines_lo[k], lines_hi[k] = xl, xh
            continue
        first = int(np.argmax(ok))
        after = np.flatnonzero(~ok[first:])
        inside = xs[first]
        if first == 0:
            xl = g.lo
        else:
            xl = bisect(
                k, xs[first - 1], inside, lambda lo, hi, t_lo=t_lo: hi >= t_lo and hi >= lo
            )[1]
        if after.size == 0:
            xh = g.hi
        else:
            xh = bisect(
                k,
                inside,
                xs[first + after[0]],
                lambda lo, hi, t_hi=t_hi: not (lo <= t_hi and hi >= lo),
            )[0]
        lines_lo[k], lines_hi[k] = xl, xh
    return -1


def solve_numpy(
    problem: CallbackProblem,
    window: tuple[float, float],
    *,
    method: Method = "line",
    penalty: float = 1e4,
    terminal_cost: TerminalCost | None = None,
) -> DPResult:
    """Same algorithm as :func:`solve` (without the forward-reach restriction) in plain numpy,
    one vectorised model call per stage; for models the tabulated form cannot express."""
    t0 = time.perf_counter()
    g = problem.grid
    window = _check_window(window, g)
    notes: list[str] = []
    if method == "penalty":
        window, note = _penalty_window(window, g)
        notes += [note] if note else []
    n, n_m = problem.n_stages, problem.modes.n
    allowed, switch = problem.modes.allowed, problem.modes.switch_cost
    use_lines = method == "line"
    lines_lo = np.full(n + 1, g.lo)
    lines_hi = np.full(n + 1, g.hi)
    if use_lines:
        empty = _np_lines(problem, window, lines_lo, lines_hi)
        if empty >= 0:
            raise InfeasibleDesign(
                f"stage {empty}: {K.ENGINE_REASONS[K.REASON_FINAL_WINDOW]} from any state"
            )
    J = np.empty((n + 1, n_m, g.n))
    Jlo = np.empty((n + 1, n_m))
    Jhi = np.empty((n + 1, n_m))
    J[-1], Jlo[-1], Jhi[-1] = _terminal_values(
        g.points, K.TOL_STEPS * g.step, n_m, window, method, penalty, terminal_cost
    )
    sw = np.where(allowed, switch, np.inf)  # (m, mp)
    xg = g.points
    evals = 0
    t1 = time.perf_counter()
    for k in range(n - 1, -1, -1):
        args = (
            J[k + 1],
            Jlo[k + 1],
            Jhi[k + 1],
            lines_lo[k + 1],
            lines_hi[k + 1],
            use_lines,
            penalty,
        )
        q, raw, _, _ = _np_stage_values(problem, k, xg, *args)
        evals += raw.size
        J[k] = np.minimum((sw[None, :, :] + q[:, None, :]).min(axis=2), penalty).T
        if use_lines:
            qb, *_ = _np_stage_values(problem, k, np.array([lines_lo[k], lines_hi[k]]), *args)
            vb = np.minimum((sw[None, :, :] + qb[:, None, :]).min(axis=2), penalty)
            Jlo[k], Jhi[k] = vb[0], vb[1]
    t2 = time.perf_counter()
    xs = np.empty(n + 1)
    ms = np.empty(n + 1, dtype=np.int64)
    js = np.empty(n, dtype=np.int64)
    sc = np.empty(n)
    xs[0], ms[0] = problem.x0, problem.mode0
    for k in range(n):
        args = (
            J[k + 1],
            Jlo[k + 1],
            Jhi[k + 1],
            lines_lo[k + 1],
            lines_hi[k + 1],
            use_lines,
            penalty,
        )
        _, raw, xn, c = _np_stage_values(problem, k, np.array([xs[k]]), *args)
        tot = raw[0] + sw[ms[k]][:, None]
        flat = int(np.argmin(tot))
        if not np.isfinite(tot.flat[flat]):
            raise InfeasibleDesign(f"stage {k}: no feasible control in the forward pass")
        mp, j = divmod(flat, tot.shape[1])
        nx = float(np.clip(xn[0, mp, j], g.lo, g.hi))
        if use_lines:
            nx = min(max(nx, lines_lo[k + 1]), lines_hi[k + 1])
        xs[k + 1], ms[k + 1], js[k] = nx, mp, j
        sc[k] = switch[ms[k], mp] + c[0, mp, j]
    t3 = time.perf_counter()
    j0 = float(
        _np_lookup(
            np.array([problem.x0]),
            J[0, problem.mode0],
            Jlo[0, problem.mode0],
            Jhi[0, problem.mode0],
            lines_lo[0],
            lines_hi[0],
            g,
            use_lines,
        )[0]
    )
    if j0 >= penalty:
        raise InfeasibleDesign("no feasible path to the final window on this grid")
    total = float(sc.sum())
    if terminal_cost is not None:
        total += float(np.asarray(terminal_cost(xs[-1:], int(ms[-1])), float)[0])
    status, violation, note = terminal_check(float(xs[-1]), window, g)
    notes += [note] if note else []
    return DPResult(
        status=status,
        terminal_violation=violation,
        notes=tuple(notes),
        method=method,
        x=xs,
        mode=ms,
        u_index=js,
        u=np.asarray(problem.u, float)[js],
        stage_cost=sc,
        total_cost=total,
        cost_to_go_x0=j0,
        lines=(lines_lo, lines_hi),
        reach=(np.full(n + 1, np.nan), np.full(n + 1, np.nan)),
        window=window,
        evals=evals,
        backward_s=t2 - t1,
        forward_s=t3 - t2,
        setup_s=t1 - t0,
        evals_computed=evals,
    )


def as_callback(problem: TabulatedProblem) -> CallbackProblem:
    """The numpy-path view of a tabulated problem (reference implementation for the kernels)."""
    tab, tr, g = problem.tables, problem.transition, problem.grid

    def model(k: int, x: np.ndarray):
        p = tab.drive[k][None, :, :]  # (1, n_m, n_u)
        xx = x[:, None, None]
        reason = np.broadcast_to(tab.reason[k][None], (x.size,) + p.shape[1:]).astype(np.int16)
        cost = np.broadcast_to(tab.cost[k][None], reason.shape)
        if isinstance(tr, AdditiveTransition):
            return xx + p + 0 * xx, cost, reason
        voc = np.interp(x, tr.soc, tr.voc_V)[:, None, None]
        rd = np.interp(x, tr.soc, tr.r_dis_ohm)[:, None, None]
        rc = np.interp(x, tr.soc, tr.r_chg_ohm)[:, None, None]
        dis = p > 0
        r = np.where(dis, rd, rc)
        e = np.where(dis, 1.0, tr.eta_chg)
        disc = voc**2 - 4 * r * p
        ib = (voc - np.sqrt(np.maximum(disc, 0.0))) * (e / (2 * r))
        reason = reason.copy()
        code = np.where(
            disc < 0,
            K.REASON_BATTERY_POWER,
            np.where(
                dis & (np.abs(ib) > tr.i_max_dis_A),
                K.REASON_BATTERY_DISCHARGE_CURRENT,
                np.where(~dis & (np.abs(ib) > tr.i_max_chg_A), K.REASON_BATTERY_CHARGE_CURRENT, 0),
            ),
        )
        reason = np.where(reason == 0, code, reason)
        xn = xx - ib * (tab.dt_s[k] / tr.capacity_As)
        return xn, cost, reason

    return CallbackProblem(
        grid=g,
        n_stages=problem.n_stages,
        model=model,
        x0=problem.x0,
        u=tab.u,
        modes=problem.modes,
        mode0=problem.mode0,
        reason_names=tab.reason_names,
    )
