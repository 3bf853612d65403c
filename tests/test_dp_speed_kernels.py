"""Issue 27, item 2: the DP's faster kernels give the answers of the paths they replace.

* the one-state block kernel's shifted lookup tests its cell in floating point
  (``kernels._near_value``) and leaves the states it cannot take (the last grid point, the
  clamped edges, farther cells) to ``kernels._far``: the same bits as the per-state kernel;
* its runs of states with no per-state tests (``kernels._run_range``, ``_run``: a premise per
  block, bounds from the block's end states) give the bits of the per-state kernel, on
  battery packs that take the runs and on packs that break their premise;
* the two-state battery-with-temperature model runs compiled
  (``engine_nd.PackThermalProblemND``, ``kernels_nd.stage_backward_pack_thermal``) and gives
  the callback path's policy and cost (``engine_nd.callback_view``, the numpy model the
  thermal formulation used before);
* a final window whose edge is the initial state is met within a tolerance in state units
  (``window_tol``), not missed by a grid artefact of 1e-7;
* the two-buffer bus: why its one-long-charge DP check lands above the convex.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from conftest import ROOT

from hevstudy.dp import AdditiveTransition, StageTables, StateGrid, TabulatedProblem, solve
from hevstudy.dp.engine import as_callback, solve_numpy
from hevstudy.dp.engine_nd import CallbackProblemND, solve_nd

CONFIGS = ROOT / "configs"
THERMAL = CONFIGS / "series_phev_thermal.yaml"


# --------------------------------------------------------------------------------------------
# one state: the shifted lookup at the grid's last point
# --------------------------------------------------------------------------------------------


def _lattice_problem(n_x: int = 41, n_stages: int = 30) -> TabulatedProblem:
    """Moves that are whole multiples of the grid step: next states land on grid points, the
    top one included (the shifted lookup's ``sv == n_x - 1``, which ``_near_value`` leaves to
    ``_far``: the cell below the last point with t = 1, as ``lookup`` clamps it)."""
    g = StateGrid(0.0, 1.0, n_x)
    steps = np.arange(-3, 4) * g.step  # -3 .. +3 cells
    rng = np.random.default_rng(27)
    cost = rng.uniform(0.0, 1.0, (n_stages, 1, steps.size)) + 0.3 * np.abs(steps) / g.step
    tables = StageTables(
        drive=np.broadcast_to(steps, (n_stages, 1, steps.size)).copy(),
        cost=cost,
        reason=np.zeros((n_stages, 1, steps.size), np.int8),
        dt_s=np.ones(n_stages),
        u=np.arange(steps.size, dtype=float),
    )
    return TabulatedProblem(grid=g, tables=tables, transition=AdditiveTransition(), x0=0.9)


def test_shifted_lookup_at_the_top_of_the_grid_matches_numpy():
    # the final window at the top of the grid: every optimal path ends on the last grid point
    prob = _lattice_problem()
    window = (0.99, 1.0)  # holds one grid point: the top
    fast = solve(prob, window, method="penalty", penalty=1e3, threads=1)
    ref = solve_numpy(as_callback(prob), window, method="penalty", penalty=1e3)
    assert fast.status == ref.status == "optimal"
    # the numpy reference does the same arithmetic in another order: 1e-12 relative
    assert fast.total_cost == pytest.approx(ref.total_cost, rel=1e-12)
    assert np.array_equal(fast.u_index, ref.u_index)
    assert fast.x[-1] == pytest.approx(1.0, abs=1e-12)


# --------------------------------------------------------------------------------------------
# two states: the compiled pack-temperature model against the callback path
# --------------------------------------------------------------------------------------------


def _thermal_dp(n_soc: int, n_temp: int, n_u: int, alpha: float = 0.0, start_eur: float = 0.0):
    from hevstudy.dp.formulations import series
    from hevstudy.dp.formulations import series_thermal as stm
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import build_study, load_study_data

    # configs/series_phev_thermal.yaml on one trip and a 1 h charging park (tests/test_thermal.py)
    d = copy.deepcopy(load_study_data(THERMAL))
    d["cycle"]["repeat"] = 1
    d["cycle"]["parking"] = [{"at_s": 1800, "duration_s": 3600, "charging": True, "dt_s": 600}]
    d["method"] = "dp"
    d["components"]["battery"]["thermal"]["resistance_temperature_coefficient_per_k"] = alpha
    study = build_study(d, file=str(THERMAL), base_dir=CONFIGS)
    cycle = mission_cycle(study, CONFIGS)
    prob, names, _kw = series.study_arguments(study, cycle, str(THERMAL))
    return stm.from_problem(
        prob,
        names=names,
        n_soc=n_soc,
        n_temp=n_temp,
        n_u=n_u,
        n_brake=4,
        start_penalty_eur=start_eur,
    )


@pytest.mark.parametrize(
    ("alpha", "start_eur"),
    # the rows kernel (alpha 0); the per-point kernel (a resistance rising 20 % per kelvin, as
    # tests/test_thermal.py); two modes, engine off and on, with a start penalty
    [(0.0, 0.0), (0.2, 0.0), (0.0, 0.05)],
)
def test_compiled_thermal_model_equals_the_callback_path(alpha, start_eur):
    from hevstudy.dp.engine_nd import PackThermalProblemND, callback_view

    # 9 SOC x (3 + 2) temperature points: 108 of the 1860 stages have a dead grid point
    # (no feasible control) at the next stage, so the dead-corner rule is compared as well
    dp = _thermal_dp(9, 3, 9, alpha, start_eur)
    assert dp.problem.alpha_per_k == alpha
    assert dp.problem.modes.n == (2 if start_eur else 1)
    assert isinstance(dp.problem, PackThermalProblemND)  # the shipped formulation's path
    fast = solve_nd(dp.problem, penalty=1e4, threads=1)
    slow = solve_nd(callback_view(dp.problem), penalty=1e4)
    # the kernel does the numpy model's operations in its order, and the reduction keeps the
    # first minimum as numpy's argmin does: the same policy at every stage and grid point,
    # the same path; the cost to the last bit (measured), asserted to 1e-12
    assert np.array_equal(fast.policy, slow.policy)
    assert np.array_equal(fast.x, slow.x)
    assert fast.total_cost == pytest.approx(slow.total_cost, rel=1e-12)
    assert fast.cost_to_go_x0 == pytest.approx(slow.cost_to_go_x0, rel=1e-12)
    assert fast.status == slow.status


# --------------------------------------------------------------------------------------------
# the final window's edge at the initial state: a tolerance in state units
# --------------------------------------------------------------------------------------------


def _edge_problem(window_tol):
    """Two states, one stage: state 1 can only end 1e-7 below its start, which is its final
    window's lower edge (1e-6 of its 0.1 grid step), as the thermal DP's level set ends."""
    g = StateGrid(0.0, 1.0, 11)
    du = np.array([-1e-7, -0.2])

    def model(k, xs):
        x1 = np.asarray(xs[0], float)[..., None, None] + du
        x2 = np.asarray(xs[1], float)[..., None, None] + 0.0 * du
        return (x1, x2), 0.1 * np.abs(du) + 0.0 * x1, np.zeros(x1.shape, np.int8)

    kw = {} if window_tol is None else {"window_tol": window_tol}
    return CallbackProblemND(
        grids=(g, g),
        n_stages=1,
        controls=(np.arange(2.0),),
        model=model,
        x0=(0.5, 0.5),
        windows=((0.5, 1.0), (0.0, 1.0)),
        **kw,
    )


def test_a_window_edge_at_the_start_is_met_within_its_state_tolerance():
    # rounding only (1e-9 grid steps): 1e-7 below is a violation, as before
    assert solve_nd(_edge_problem(None)).status == "terminal_violated"
    res = solve_nd(_edge_problem((1e-6, 0.0)))
    assert res.status == "optimal"
    assert res.terminal_violation[0] == pytest.approx(1e-7, rel=1e-6)
    assert any("within the problem's tolerance" in n for n in res.notes)
    # beyond the tolerance it stays a violation
    assert solve_nd(_edge_problem((1e-8, 0.0))).status == "terminal_violated"


def test_the_thermal_formulation_states_its_soc_tolerance():
    from hevstudy.dp.formulations import series_thermal as stm

    dp = _thermal_dp(5, 2, 5)
    assert dp.problem.window_tol == (stm.SOC_WINDOW_TOL, 0.0)
    assert stm.SOC_WINDOW_TOL == 1e-6


# --------------------------------------------------------------------------------------------
# the two-buffer bus: the one-long-charge DP check's gap, documented
# --------------------------------------------------------------------------------------------


def test_the_bus_long_charge_columns_cannot_follow_the_batterys_charge_limit():
    # configs/city_bus_buffers.yaml's one-long-charge scenario (600 s at the depot) at fixed
    # sizes of its convex design's order (battery 1.55, supercapacitor 0.89, charger 0.5): the
    # convex charges the battery at its current limit, whose power changes with the SOC
    # (-70.0 to -63.7 kW over the window), while the charger runs at its maximum and the
    # supercapacitor takes the rest. In the separable two-state DP every buffer moves with its
    # own SOC and the control: the supercapacitor's power cannot depend on the battery's SOC,
    # so the battery's power is a column of the split grid, and between two of its band points
    # the battery charges below its limit (docs/dp.md, "The two-buffer series DP")
    from hevstudy.dp.formulations import buffers
    from hevstudy.dp.formulations import electric as el
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.schemas.load import load_study

    bus = CONFIGS / "city_bus_buffers.yaml"
    sets = [
        "sweep={}",
        "charging.mode=before_route",
        "charging.duration_s=600",
        "components.battery.scale=1.55",
        "components.supercapacitor.scale=0.89",
        "components.charger.scale=0.5",
    ]
    study = load_study(bus, sets)
    prob, _ = study_problem(study, mission_cycle(study, bus.parent))
    dp = buffers.from_problem(prob, buffer_soc_points=(101, 51))
    assert dp.split == 0  # the battery's power is the split axis
    k = int(np.flatnonzero(dp.side.charging)[0])
    bs = dp.states[0]
    x = bs.grid.points
    dt = float(dp.side.stages.dt_s[k])
    limit = el.terminal_power_limits_w(bs.transition, x, np.full(x.size, dt))[0]
    columns = dp.p_split_w[k][dp.reason[k] == 0]
    # per battery SOC point, the most charging column within the current limit
    best = np.array([columns[columns >= lim * (1 + 1e-12)].min() for lim in limit])
    short_kw = (best - limit) / 1e3
    assert short_kw.min() > -1e-9  # never beyond the limit
    # measured: up to 0.69 kW (mean 0.28 kW) of the battery's 64-70 kW: 0.115 kWh at most
    # over the 600 s charge, which the route then buys from the EGU
    assert 0.5 < short_kw.max() < 1.0
    assert 0.1 < short_kw.mean() < 0.5
    # and the structure that forbids an exact column: the supercapacitor's next state is a
    # table over its own SOC only
    st = dp.problem.stage(k)
    assert st.next_states[1].shape[0] == dp.states[1].grid.n


# --------------------------------------------------------------------------------------------
# one state: the runs of states with no per-state tests (``kernels._run_range``, ``_run``)
# --------------------------------------------------------------------------------------------

RUN_NX = 201
RUN_NU = 41
RUN_PENALTY = 1e6
RUN_DTQ = 2e-4  # dt / Q [1/A]: 60 kW moves the state by about 15 cells at 200 V


def _run_tables(kind: int, seed: int):
    """One stage, two modes, table-masked controls, compressed as ``kernels.backward`` does,
    with a zero battery power (a run of two cells): tests/test_dp_blocks.py's tables."""
    from tests.test_dp_blocks import N_U, _tables

    assert N_U == RUN_NU
    return _tables(kind, seed, zero_power=True)


def _run_stage(kind, bat, i_max, lines, n_threads, seed=3):
    """J of one stage by the block kernel (``_stage_blocks``) and by the per-state kernel
    (``best_per_mode``, every test per state and control), a fixed grid of the same step."""
    from hevstudy.dp import kernels as K

    drive_c, cost_c, reason, n_feasible = _run_tables(kind, seed)
    bp, voc_bp, rd_bp, rc_bp = bat
    n_m = drive_c.shape[1]
    x_min, h = 0.1, 0.8 / (RUN_NX - 1)
    x_max = x_min + (RUN_NX - 1) * h
    gx0 = np.array([x_min, x_min])
    gh = np.array([h, h])
    rng = np.random.default_rng(7)
    jnext = np.cumsum(rng.uniform(-1.0, 1.0, (n_m, RUN_NX)), axis=1) + 50.0
    jnext[:, :30] = RUN_PENALTY  # a penalty plateau, as the penalty method makes
    allowed = np.array([[True, True], [False, True]])
    switch = np.array([[0.0, 0.4], [0.0, 0.0]])
    if lines is None:
        lo_n, hi_n, jl, jh, fast = x_min, x_max, np.zeros(n_m), np.zeros(n_m), True
    else:
        lo_n, hi_n = lines
        jl, jh = np.array([70.0, 71.0]), np.array([40.0, 41.0])
        fast = K.line_rows(jnext, jl, jh, lo_n, hi_n, x_min, h, RUN_NX)
        assert fast
    a, b = 0, RUN_NX - 1
    ref = np.full((n_m, RUN_NX), RUN_PENALTY)
    out = np.empty(n_m)
    buf = np.empty(RUN_NU)
    ibuf = np.empty(RUN_NU, np.int64)
    for i in range(a, b + 1):
        x = x_min + i * h
        voc, rd, rc = K.battery_terms(x, bp, voc_bp, rd_bp, rc_bp)
        K.best_per_mode(
            0, x, voc, rd, rc, kind, drive_c, cost_c, reason, RUN_DTQ, 0.95, i_max, i_max,
            x_min, x_max, h, RUN_NX, jnext, jl, jh, lo_n, hi_n, lines is not None,
            RUN_PENALTY, out, x_min, h, buf, ibuf, n_feasible, fast,
        )  # fmt: skip
        for m in range(n_m):
            v = RUN_PENALTY
            for mp in range(n_m):
                if allowed[m, mp] and switch[m, mp] + out[mp] < v:
                    v = switch[m, mp] + out[mp]
            ref[m, i] = min(v, RUN_PENALTY)
    terms = np.empty((7, RUN_NX))
    K.state_terms(x_min, h, RUN_NX, bp, voc_bp, rd_bp, rc_bp, 0.95, terms)
    J = np.empty((2, n_m, RUN_NX))
    K._stage_blocks(
        0, a, b, kind, drive_c, cost_c, n_feasible, RUN_DTQ, terms, i_max, i_max, x_min, x_max,
        h, RUN_NX, allowed, switch, lo_n, hi_n, lines is not None, RUN_PENALTY, gx0, gh,
        jnext.copy(), np.zeros((n_m, 3 * RUN_NX)), J, n_threads, fast, jl, jh,
    )  # fmt: skip
    return J[0], ref, (drive_c, n_feasible, terms, x_min, h, lo_n, hi_n)


def _runs_taken(kind, stage, i_max):
    """(one-cell runs, two-cell runs, controls without a run) of the whole grid as one block,
    from ``_run_range`` with ``block_best``'s arguments (what the kernel does per control)."""
    from hevstudy.dp import kernels as K

    drive_c, n_feasible, terms, x_min, h, lo_n, hi_n = stage
    xs, voc, voc2, r4d, r4c, gd, gc = terms
    inv_h = 1.0 / h
    tol = K.TOL_STEPS * h
    x_max = x_min + (RUN_NX - 1) * h
    lo_ok, hi_ok = max(x_min - tol, lo_n - tol), min(x_max + tol, hi_n + tol)
    a_lo, a_hi, run_dis, run_chg = K._run_premise(
        xs, voc, voc2, r4d, r4c, gd, gc, RUN_NX, x_min, inv_h, 0
    )
    s_lo = (max(lo_ok, lo_n) - x_min) * inv_h
    s_hi = min((min(hi_ok, hi_n) - x_min) * inv_h, float(RUN_NX - 1))
    scale = RUN_NX + (abs(xs[0]) + abs(xs[-1]) + abs(x_min)) * inv_h + abs(a_lo) + abs(a_hi)
    if kind == K.KIND_BATTERY:
        scale += max(voc[0], voc[-1]) * max(gd[0], gd[-1], gc[0], gc[-1]) * RUN_DTQ * inv_h
    s_out = ((lo_ok - x_min) * inv_h, (hi_ok - x_min) * inv_h)
    counts = [0, 0, 0]
    ends = np.empty((2, RUN_NU))
    for mp in range(drive_c.shape[1]):
        n_u = n_feasible[0, mp]
        # the kernel's vectorised ends (``_run_ends``, ``_run_bounds``)
        K._run_ends(
            kind, drive_c[0, mp], n_u, voc, voc2, r4d, r4c, gd, gc, RUN_NX, i_max, i_max,
            RUN_DTQ, inv_h, ends,
        )  # fmt: skip
        for j, p in enumerate(drive_c[0, mp, :n_u]):
            pos = p > 0.0
            premise = kind == K.KIND_ADDITIVE or (run_dis if pos else run_chg)
            r4, g = (r4d, gd) if pos else (r4c, gc)
            run = K._run_range(
                kind, xs, voc, voc2, r4, g, i_max, p, RUN_NX, RUN_DTQ, inv_h, 0, a_lo, a_hi,
                s_lo, s_hi, *s_out, scale,
            )  # fmt: skip
            bounds = K._run_bounds(ends[0, j], ends[1, j], RUN_NX, 0, a_lo, a_hi, s_lo, s_hi,
                                   *s_out, scale)  # fmt: skip
            assert bounds == run  # one control at a time or all at once: the same run
            first, end, _, two, _, _ = run
            if premise and end - first >= K.RUN_MIN_STATES:
                counts[1 if two else 0] += 1
            else:
                counts[2] += 1
    return counts


# a mild OCV (runs: the cell offset drifts by well under a cell along the grid), constant
# resistances (the runs' premise), a steep one (offsets drifting by several cells: no run),
# a falling OCV (no run for the charge powers, whose resistance varies) and one with a dip
# (not monotone: no run)
_MILD = (
    np.array([0.0, 0.5, 1.0]),
    np.array([200.0, 205.0, 212.0]),
    np.full(3, 0.2),
    np.full(3, 0.25),
)
_STEEP = (
    np.array([0.0, 0.5, 1.0]),
    np.array([200.0, 300.0, 400.0]),
    np.full(3, 0.2),
    np.full(3, 0.25),
)
_FALLING = (
    np.array([0.0, 0.5, 1.0]),
    np.array([212.0, 205.0, 200.0]),
    np.full(3, 0.2),
    np.array([0.25, 0.25, 0.3]),
)
# DPM's way (configs/dpm_parallel_hev_jn1015.yaml's pack): the OCV and R_chg rising with the
# state, R_dis falling (runs for both signs); and R_dis rising with the OCV (the discharge
# current not monotone: runs for the charge powers only)
_DPM_LIKE = (
    np.array([0.0, 0.5, 1.0]),
    np.array([200.0, 205.0, 212.0]),
    np.array([0.3, 0.22, 0.2]),
    np.array([0.2, 0.25, 0.4]),
)
_WRONG_WAY = (
    np.array([0.0, 0.5, 1.0]),
    np.array([200.0, 205.0, 212.0]),
    np.array([0.2, 0.22, 0.3]),
    np.full(3, 0.25),
)
_DIP = (
    np.array([0.0, 0.4, 0.6, 1.0]),
    np.array([200.0, 210.0, 204.0, 212.0]),
    np.full(4, 0.2),
    np.full(4, 0.25),
)


@pytest.mark.parametrize(
    ("name", "bat", "i_max", "lines"),
    [
        ("mild", _MILD, np.inf, None),
        # a current limit met inside the grid by the largest powers (about 290 A): no run
        # for those, runs for the others
        ("mild, current limit", _MILD, 250.0, None),
        # the fixed grid with the lines inside it (``line_rows``): the feasible states end
        # between grid points, off the state bounds
        ("mild, lines", _MILD, np.inf, (0.1 + 20.4 * 0.004, 0.1 + 180.7 * 0.004)),
        ("dpm-like", _DPM_LIKE, np.inf, None),
        ("wrong way", _WRONG_WAY, np.inf, None),
        ("steep", _STEEP, np.inf, None),
        ("falling", _FALLING, np.inf, None),
        ("dip", _DIP, np.inf, None),
    ],
)
@pytest.mark.parametrize("n_threads", [1, 3])
def test_runs_give_the_bits_of_the_per_state_kernel(name, bat, i_max, lines, n_threads):
    from hevstudy.dp import kernels as K

    new, ref, stage = _run_stage(K.KIND_BATTERY, bat, i_max, lines, n_threads)
    assert (ref < RUN_PENALTY).any() and (ref == RUN_PENALTY).any()
    np.testing.assert_array_equal(new.view(np.int64), ref.view(np.int64))
    one, two, none = _runs_taken(K.KIND_BATTERY, stage, i_max)
    # which paths the case takes (counted with ``_run_range`` as the kernel calls it)
    if name.startswith("mild") or name == "dpm-like":
        assert one > 0 and two > 0  # runs of one cell and of two
        if i_max < np.inf:  # the limit takes some controls off the runs
            assert none > _runs_taken(K.KIND_BATTERY, stage, np.inf)[2]
    elif name == "dip":
        assert one == two == 0  # not monotone: the tested path only
    else:  # steep: runs for the small powers only; falling: for the discharge powers only;
        # wrong way: for the charge powers only
        assert one + two > 0 and none > 0


@pytest.mark.parametrize("n_threads", [1, 3])
def test_runs_of_the_additive_transition_give_the_same_bits(n_threads):
    from hevstudy.dp import kernels as K

    new, ref, stage = _run_stage(K.KIND_ADDITIVE, _MILD, np.inf, None, n_threads, seed=5)
    assert (ref < RUN_PENALTY).any()
    np.testing.assert_array_equal(new.view(np.int64), ref.view(np.int64))
    one, two, _ = _runs_taken(K.KIND_ADDITIVE, stage, np.inf)
    assert one + two > 0
