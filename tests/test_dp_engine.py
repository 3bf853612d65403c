"""DP engine on small problems whose optimum is known by hand or by brute-force enumeration."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hevstudy.dp import (
    AdditiveTransition,
    BatteryTransition,
    Modes,
    StageTables,
    StateGrid,
    TabulatedProblem,
    solve,
    solve_family,
)
from hevstudy.errors import InfeasibleDesign


def additive_problem(cost, drive, x0, grid=StateGrid(0.0, 1.0, 11), reason=None, modes=None):
    """Tables of shape (N, n_m, n_u) for x' = x + drive."""
    cost = np.asarray(cost, float)
    drive = np.asarray(drive, float)
    if cost.ndim == 2:
        cost, drive = cost[:, None, :], drive[:, None, :]
    n, _n_m, n_u = cost.shape
    reason = np.zeros(cost.shape, np.int8) if reason is None else reason
    tables = StageTables(
        drive=drive,
        cost=cost,
        reason=reason,
        dt_s=np.ones(n),
        u=np.arange(n_u, dtype=float),
        reason_names={8: "pump overheated"},
    )
    return TabulatedProblem(
        grid=grid, tables=tables, transition=AdditiveTransition(), x0=x0, modes=modes or Modes()
    )


def brute_force(problem: TabulatedProblem, window, terminal=None):
    """Cheapest control (and mode) sequence with the continuous state, by enumeration."""
    tab, g = problem.tables, problem.grid
    n, n_m, n_u = tab.drive.shape
    allowed, sw = problem.modes.allowed, problem.modes.switch_cost
    best = np.inf
    for seq in itertools.product(range(n_m * n_u), repeat=n):
        x, m, c = problem.x0, problem.mode0, 0.0
        ok = True
        for k, a in enumerate(seq):
            mp, j = divmod(a, n_u)
            if not allowed[m, mp] or tab.reason[k, mp, j] != 0:
                ok = False
                break
            x = x + tab.drive[k, mp, j]
            c += sw[m, mp] + tab.cost[k, mp, j]
            m = mp
            if x < g.lo - 1e-12 or x > g.hi + 1e-12:
                ok = False
                break
        if ok and window[0] - 1e-12 <= x <= window[1] + 1e-12:
            best = min(best, c + (terminal(np.array([x]), m)[0] if terminal else 0.0))
    return best


STEPS = np.array([-0.2, -0.1, 0.0, 0.1, 0.2])


def test_hand_computed_optimum_three_stages():
    # cost u^2 per stage, x: 0.3 -> [0.5, 0.5] in 3 stages with steps of 0.1: two steps of +0.1
    # and one of 0 is the cheapest way to gain 0.2, cost 2 * 0.1^2 = 0.02 (by hand)
    # (grid_mode="lines" is left out: its stage grids fall off the lattice of reachable states,
    # and from most of their nodes the single-point window is unreachable; docs/dp.md)
    drive = np.tile(STEPS, (3, 1))
    problem = additive_problem(drive**2, drive, x0=0.3)
    for method, grid_mode in [("line", "fixed"), ("penalty", "fixed")]:
        res = solve(problem, (0.5, 0.5), method=method, grid_mode=grid_mode)
        assert res.total_cost == pytest.approx(0.02, abs=1e-12)
        assert res.x[-1] == pytest.approx(0.5, abs=1e-12)
        assert sorted(res.u_index.tolist()) == [2, 3, 3]


def test_matches_brute_force_with_stage_prices_and_terminal_cost():
    rng = np.random.default_rng(1)
    n = 5
    drive = np.tile(STEPS, (n, 1))
    price = rng.normal(size=(n, 1))
    cost = 0.5 * drive**2 + 0.1 * price * drive
    problem = additive_problem(cost, drive, x0=0.4)

    def terminal(x, m):
        return 0.3 * (x - 0.55) ** 2

    ref = brute_force(problem, (0.3, 0.8), terminal)
    res = solve(problem, (0.3, 0.8), method="line", grid_mode="fixed", terminal_cost=terminal)
    assert res.total_cost == pytest.approx(ref, abs=1e-12)
    res = solve(problem, (0.3, 0.8), method="line", grid_mode="lines", terminal_cost=terminal)
    assert res.total_cost >= ref - 1e-12
    assert res.total_cost == pytest.approx(ref, abs=1e-3)


def test_modes_with_switching_costs_match_brute_force():
    # two modes: mode 1 makes charging cheaper but entering it costs 0.05 and 1 -> 0 is forbidden
    n = 4
    drive = np.tile(STEPS, (n, 2, 1))
    cost = np.stack([drive[:, 0] ** 2 + 0.1 * drive[:, 0], 0.5 * drive[:, 1] ** 2], axis=1)
    modes = Modes(
        ("a", "b"), np.array([[True, True], [False, True]]), np.array([[0.0, 0.05], [0.0, 0.0]])
    )
    problem = additive_problem(cost, drive, x0=0.2, modes=modes)
    ref = brute_force(problem, (0.5, 0.6))
    res = solve(problem, (0.5, 0.6), method="line", grid_mode="fixed")
    assert res.total_cost == pytest.approx(ref, abs=1e-12)
    assert not np.any((res.mode[:-1] == 1) & (res.mode[1:] == 0))


def test_boundary_line_beats_penalty_off_the_lattice():
    # steps that are not multiples of the grid step: the penalty method interpolates the
    # penalty into the cost-to-go near the window; the lines do not. Reference: enumeration.
    n = 6
    steps = np.array([-0.13, -0.07, 0.0, 0.06, 0.11])
    drive = np.tile(steps, (n, 1))
    price = np.array([[1.0], [0.2], [1.5], [0.1], [0.8], [1.2]])
    cost = drive**2 + 0.05 * price * np.abs(drive)
    problem = additive_problem(cost, drive, x0=0.35, grid=StateGrid(0.0, 1.0, 11))
    window = (0.5, 0.55)
    ref = brute_force(problem, window)
    line = solve(problem, window, method="line")
    pen = solve(problem, window, method="penalty", penalty=10.0)
    assert window[0] - 1e-9 <= line.x[-1] <= window[1] + 1e-9
    assert line.total_cost == pytest.approx(ref, rel=1e-9)
    # the penalty method on this grid: J_N(0.47) = J_N(0.53) = 0.3 * 10 (the penalty of the
    # grid points 0.4 and 0.6 interpolated in), so it stops paying for the window and misses it
    assert not (window[0] - 1e-9 <= pen.x[-1] <= window[1] + 1e-9)
    assert pen.x[-1] == pytest.approx(0.47, abs=1e-12)


def test_infeasible_stage_is_named_with_its_reason():
    n = 6
    drive = np.tile(STEPS, (n, 1))
    reason = np.zeros((n, 1, STEPS.size), np.int8)
    reason[3] = 8  # formulation code 8: "pump overheated"
    problem = additive_problem(drive**2, drive, x0=0.5, reason=reason)
    with pytest.raises(InfeasibleDesign, match=r"stage 3: .*pump overheated \(100 %\)"):
        solve(problem, (0.4, 0.6))


def test_unreachable_window_is_diagnosed():
    drive = np.tile(STEPS, (2, 1))
    problem = additive_problem(drive**2, drive, x0=0.1)
    # at most +0.4 in two stages: 0.9 is out of reach
    with pytest.raises(InfeasibleDesign, match="unreachable"):
        solve(problem, (0.9, 1.0))


def battery_problem(p_w, i_max_dis=np.inf):
    """One-cell toy battery: Voc 10 V, R 1 ohm, 100 As; P per stage and control [W]."""
    p_w = np.asarray(p_w, float)[:, None, :]
    n, _, n_u = p_w.shape
    tables = StageTables(
        drive=p_w,
        cost=np.zeros_like(p_w) + np.arange(n_u) * 0.0,
        reason=np.zeros(p_w.shape, np.int8),
        dt_s=np.ones(n),
        u=np.arange(n_u, dtype=float),
    )
    tr = BatteryTransition(
        soc=np.array([0.0, 1.0]),
        voc_V=np.array([10.0, 10.0]),
        r_dis_ohm=np.array([1.0, 1.0]),
        r_chg_ohm=np.array([1.0, 1.0]),
        capacity_As=100.0,
        i_max_dis_A=i_max_dis,
    )
    return TabulatedProblem(grid=StateGrid(0.0, 1.0, 21), tables=tables, transition=tr, x0=0.5)


def test_state_dependent_reason_is_named():
    # 16 W from Voc 10 V, R 1 ohm: Ib = (10 - sqrt(100 - 64))/2 = 2 A > limit 1.5 A at stage 2
    p = np.zeros((4, 3))
    p[2] = [16.0, 16.0, 16.0]
    problem = battery_problem(p, i_max_dis=1.5)
    with pytest.raises(InfeasibleDesign, match=r"stage 2: .*discharge current above its limit"):
        solve(problem, (0.0, 1.0))


def test_battery_transition_by_hand():
    # Ib = (10 - sqrt(100 - 4*1*16))/(2*1) = 2 A; SOC' = 0.5 - 2*1/100 = 0.48 (by hand)
    p = np.array([[16.0]])
    res = solve(battery_problem(p), (0.0, 1.0))
    assert res.x[-1] == pytest.approx(0.48, abs=1e-14)


def test_family_equals_separate_solves():
    drive = np.tile(STEPS, (5, 1))
    problem = additive_problem(drive**2 + 0.01 * drive, drive, x0=0.4)
    windows = [(0.4, 0.45), (0.6, 0.6), (0.2, 0.3)]
    fam = solve_family(problem, windows)
    for w, r in zip(windows, fam):
        assert r.total_cost == solve(problem, w).total_cost
        assert w[0] - 1e-9 <= r.x[-1] <= w[1] + 1e-9


def test_modes_product_indexing_and_costs():
    gears = Modes(("g1", "g2"), np.array([[True, True], [True, True]]), np.zeros((2, 2)))
    engine = Modes(("off", "on"), np.ones((2, 2), bool), np.array([[0.0, 0.3], [0.0, 0.0]]))
    both = Modes.product(gears, engine)
    assert both.names == ("g1|off", "g1|on", "g2|off", "g2|on")
    # (g1, off) -> (g2, on): gear switch free, engine start 0.3 (by construction)
    assert both.switch_cost[0, 3] == 0.3 and both.switch_cost[1, 2] == 0.0
    one_step = Modes(("a", "b"), np.array([[True, True], [False, True]]), np.zeros((2, 2)))
    prod = Modes.product(one_step, engine)
    assert not prod.allowed[2, 0] and prod.allowed[0, 3]


def test_callback_path_with_state_dependent_cost():
    # x' = x + d, cost d^2 + (x - 0.5)^2: the state-dependent term needs the numpy path
    from hevstudy.dp import CallbackProblem, solve_numpy

    d = STEPS
    n = 4

    def model(k, x):
        xn = x[:, None, None] + d[None, None, :]
        cost = d[None, None, :] ** 2 + (x[:, None, None] - 0.5) ** 2 + 0 * xn
        return xn, cost, np.zeros(xn.shape, np.int8)

    problem = CallbackProblem(grid=StateGrid(0.0, 1.0, 11), n_stages=n, model=model, x0=0.2, u=d)
    best = np.inf  # enumeration
    for seq in itertools.product(d, repeat=n):
        x, c = 0.2, 0.0
        for step in seq:
            c += step**2 + (x - 0.5) ** 2
            x += step
        if 0.4 - 1e-12 <= x <= 0.6 + 1e-12:
            best = min(best, c)
    res = solve_numpy(problem, (0.4, 0.6), method="line")
    assert res.total_cost == pytest.approx(best, abs=1e-12)


def test_single_thread_gives_the_same_answer():
    drive = np.tile(STEPS, (5, 1))
    problem = additive_problem(drive**2 + 0.01 * drive, drive, x0=0.4)
    a = solve(problem, (0.5, 0.6))
    b = solve(problem, (0.5, 0.6), threads=1)
    assert a.total_cost == b.total_cost
    np.testing.assert_array_equal(a.u_index, b.u_index)


def test_threads_are_set_for_the_solve_and_restored_after_it():
    import numba

    from hevstudy.dp.engine import numba_threads

    drive = np.tile(STEPS, (5, 1))
    problem = additive_problem(drive**2 + 0.01 * drive, drive, x0=0.4)
    before = numba.get_num_threads()
    assert solve(problem, (0.5, 0.6), threads=1).threads == 1
    assert numba.get_num_threads() == before
    # restored when the block raises too; None leaves numba's setting alone
    with pytest.raises(InfeasibleDesign), numba_threads(1):
        assert numba.get_num_threads() == 1
        solve(problem, (5.0, 6.0), threads=None)  # a final window outside the state grid
    assert numba.get_num_threads() == before
    with numba_threads(None):
        assert numba.get_num_threads() == before
