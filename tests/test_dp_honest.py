"""Issue 10, "The DP engine": no wrong answer labelled optimal.

* the forward reach is exact: checked against an enumeration of every control sequence;
* a final state outside the window is ``terminal_violated``, never ``optimal``;
* windows narrower than a grid step are solved by the engine (boundary lines) or widened by it
  with a note (penalty method);
* the auxiliary load reaches the battery in every formulation.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path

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
)
from hevstudy.errors import InfeasibleDesign
from hevstudy.powertrain import rules

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"

# --------------------------------------------------------------------------------------------
# a toy battery and its enumeration
# --------------------------------------------------------------------------------------------

TOY = BatteryTransition(
    soc=np.array([0.0, 0.5, 1.0]),
    voc_V=np.array([9.0, 10.0, 11.0]),
    r_dis_ohm=np.array([1.5, 1.0, 0.8]),
    r_chg_ohm=np.array([0.8, 1.0, 1.6]),
    capacity_As=100.0,
    eta_chg=0.95,
    i_max_dis_A=2.0,
    i_max_chg_A=1.5,
)


def toy_problem(p_w, x0, grid, modes=None, cost=None):
    """Battery terminal power per (stage, mode, control) [W] on the toy battery (1 s stages)."""
    p_w = np.asarray(p_w, float)
    n, _, n_u = p_w.shape
    tab = StageTables(
        drive=p_w,
        cost=np.zeros_like(p_w) if cost is None else cost,
        reason=np.zeros(p_w.shape, np.int8),
        dt_s=np.ones(n),
        u=np.arange(n_u, dtype=float),
    )
    return TabulatedProblem(grid=grid, tables=tab, transition=TOY, x0=x0, modes=modes or Modes())


def toy_step(x: float, p: float) -> float | None:
    """The battery equation written out (engine.BatteryTransition's docstring); None if the
    power or current limit is exceeded."""
    tr = TOY
    voc = np.interp(x, tr.soc, tr.voc_V)
    if p > 0:
        r, e, limit = np.interp(x, tr.soc, tr.r_dis_ohm), 1.0, tr.i_max_dis_A
    else:
        r, e, limit = np.interp(x, tr.soc, tr.r_chg_ohm), tr.eta_chg, tr.i_max_chg_A
    disc = voc * voc - 4.0 * r * p
    if disc < 0:
        return None
    ib = e * (voc - np.sqrt(disc)) / (2.0 * r)
    return None if abs(ib) > limit else x - ib / tr.capacity_As


def enumerate_reach(problem: TabulatedProblem) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest state reachable at every stage, from every (state, mode) reached."""
    tab, g = problem.tables, problem.grid
    n, n_m, n_u = tab.drive.shape
    lo, hi = np.empty(n + 1), np.empty(n + 1)
    lo[0] = hi[0] = problem.x0
    frontier = {(problem.x0, problem.mode0)}
    for k in range(n):
        nxt = set()
        for (x, m), mp, j in itertools.product(frontier, range(n_m), range(n_u)):
            if not problem.modes.allowed[m, mp]:
                continue
            y = toy_step(x, tab.drive[k, mp, j])
            if y is not None and g.lo - 1e-12 <= y <= g.hi + 1e-12:
                nxt.add((y, mp))
        frontier = nxt
        lo[k + 1] = min(y for y, _ in nxt)
        hi[k + 1] = max(y for y, _ in nxt)
    return lo, hi


def random_powers(seed: int, n: int = 6) -> np.ndarray:
    """Powers from -14 to 24 W (the toy's current limits bind at both ends: 2 A discharging
    is about 18 W, 1.5 A charging about 15 W) for 2 modes x 4 controls; stage 3 draws 6 W
    whatever the control (a standstill with only the auxiliaries)."""
    p = np.random.default_rng(seed).uniform(-14.0, 24.0, size=(n, 2, 4))
    p[3] = 6.0
    return p


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reach_equals_enumeration_away_from_the_grid_bounds(seed):
    # the grid bounds do not bind (the enumeration stays in [0.36, 0.49]): the reachable range
    # is the exact min and max of the enumerated states at every stage
    modes = Modes(("a", "b"), np.array([[True, True], [False, True]]), np.zeros((2, 2)))
    problem = toy_problem(random_powers(seed), 0.45, StateGrid(0.3, 0.9, 13), modes)
    lo, hi = enumerate_reach(problem)
    assert lo.min() > 0.3 and hi.max() < 0.9
    res = solve(problem, (0.3, 0.9))
    np.testing.assert_allclose(res.reach[0], lo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.reach[1], hi, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_reach_contains_every_enumerated_state_at_the_grid_bound(seed):
    # x0 = 0.40 just above the bound 0.36: many controls leave the grid (infeasible there), as
    # at the bottom of P2's SOC window. The range is never narrower than the enumerated one
    # (no reachable target refused) and is at most one control step wider (it bounds the
    # interval hull of a finite set of points; with 4 controls a step is <= 0.005 here)
    problem = toy_problem(
        random_powers(seed), 0.40, StateGrid(0.36, 0.9, 13), Modes.free(("a", "b"))
    )
    lo, hi = enumerate_reach(problem)
    res = solve(problem, (0.36, 0.9))
    assert np.all(res.reach[0] <= lo + 1e-12) and np.all(res.reach[1] >= hi - 1e-12)
    assert np.all(lo - res.reach[0] <= 0.005) and np.all(res.reach[1] - hi <= 0.005)


def test_reach_at_the_grid_bound_is_not_stuck_above_it():
    # even stages: -15, 2 or 15 W (SOC steps of about -0.015 to +0.015); odd stages: 2 W
    # whatever the control (a standstill with the auxiliaries only). Near the grid bound 0.36 a
    # discharge leaves the grid from the lowest states of the hull; nine samples per stage then
    # found the lowest next state only from sampled states above them and stalled at 0.369.
    # Witness that lower final states are reachable: the line method ends in [0.36, 0.3625].
    n = 40
    p = np.empty((n, 1, 3))
    p[0::2, 0] = [-15.0, 2.0, 15.0]
    p[1::2, 0] = [2.0, 2.0, 2.0]
    problem = toy_problem(p, 0.40, StateGrid(0.36, 0.9, 55), cost=np.abs(p))
    res = solve(problem, (0.36, 0.3625), method="line")
    assert res.status == "optimal" and 0.36 - 1e-9 <= res.x[-1] <= 0.3625 + 1e-9
    assert res.reach[0][-1] <= res.x[-1]


# --------------------------------------------------------------------------------------------
# terminal condition: never "optimal" outside the window
# --------------------------------------------------------------------------------------------


GRID_0_1 = StateGrid(0.0, 1.0, 11)


def additive(cost, drive, x0, grid=GRID_0_1):
    cost, drive = np.asarray(cost, float)[:, None, :], np.asarray(drive, float)[:, None, :]
    n, _, n_u = cost.shape
    tab = StageTables(
        drive=drive,
        cost=cost,
        reason=np.zeros(cost.shape, np.int8),
        dt_s=np.ones(n),
        u=np.arange(n_u, dtype=float),
    )
    return TabulatedProblem(grid=grid, tables=tab, transition=AdditiveTransition(), x0=x0)


def enumerate_best(problem: TabulatedProblem, window) -> tuple[float, float]:
    """(cheapest cost, its final state) over every control sequence ending in the window."""
    tab = problem.tables
    n, _, n_u = tab.drive.shape
    best = (np.inf, np.nan)
    for seq in itertools.product(range(n_u), repeat=n):
        x = problem.x0 + sum(tab.drive[k, 0, j] for k, j in enumerate(seq))
        c = sum(tab.cost[k, 0, j] for k, j in enumerate(seq))
        if window[0] - 1e-12 <= x <= window[1] + 1e-12 and c < best[0]:
            best = (c, x)
    return best


def off_lattice_problem():
    """test_dp_engine's off-lattice case: steps that are not multiples of the 0.1 grid step."""
    steps = np.array([-0.13, -0.07, 0.0, 0.06, 0.11])
    drive = np.tile(steps, (6, 1))
    price = np.array([[1.0], [0.2], [1.5], [0.1], [0.8], [1.2]])
    return additive(drive**2 + 0.05 * price * np.abs(drive), drive, x0=0.35)


def test_penalty_outside_the_window_is_terminal_violated():
    # test_dp_engine pins this penalty solution at 0.47 for the window [0.5, 0.55]: it pays
    # 0.3 of the penalty rather than meet the window. It must not be called optimal.
    problem = off_lattice_problem()
    pen = solve(problem, (0.5, 0.55), method="penalty", penalty=10.0)
    assert pen.x[-1] == pytest.approx(0.47, abs=1e-12)
    assert pen.status == "terminal_violated"
    assert pen.terminal_violation == pytest.approx(0.03, abs=1e-12)
    assert any("0.47" in n and "[0.5, 0.55]" in n for n in pen.notes)
    line = solve(problem, (0.5, 0.55), method="line")
    assert line.status == "optimal" and line.terminal_violation == 0.0 and not line.notes


def test_narrow_window_is_solved_by_the_boundary_lines():
    # the last stage draws a fixed 0.013 (a standstill): the states that reach the window
    # [0.587, 0.5875] form [0.600, 0.6005], which no 0.1 grid point lies in; the line search
    # used to report "final window not reachable from any state of the grid". Reference:
    # enumeration of the 5^4 sequences (0.4 + 0.2 - 0.013 = 0.587 by hand).
    steps = np.array([-0.1, 0.0, 0.1, 0.2, 0.3])
    drive = np.vstack([np.tile(steps, (4, 1)), np.full((1, steps.size), -0.013)])
    cost = drive**2 * np.array([[1.0], [2.0], [0.5], [1.5], [1.0]])
    problem = additive(cost, drive, x0=0.4)
    window = (0.587, 0.5875)
    ref_cost, ref_x = enumerate_best(problem, window)
    assert ref_x == pytest.approx(0.587, abs=1e-12)
    # grid_mode="fixed": on a lattice the stage grids of "lines" fall off the lattice of
    # reachable states (docs/dp.md); the P2 tests below solve narrow windows with "lines"
    res = solve(problem, window, method="line", grid_mode="fixed")
    assert res.status == "optimal"
    assert window[0] - 1e-9 <= res.x[-1] <= window[1] + 1e-9
    assert res.total_cost == pytest.approx(ref_cost, abs=1e-12)
    assert res.lines[0][-2] == pytest.approx(0.6, abs=1e-9)  # minus the 1e-9-step tolerance
    assert res.lines[1][-2] == pytest.approx(0.6005, abs=1e-9)


def test_narrow_window_is_widened_for_the_penalty_method_with_a_note():
    # the window [0.587, 0.5875] holds no grid point (step 0.1): the penalty method's terminal
    # cost would be the penalty everywhere. The engine widens it to the nearer grid point 0.6
    # and says so; the status is judged against the widened window.
    steps = np.array([-0.1, 0.0, 0.1, 0.2, 0.3])
    drive = np.vstack([np.tile(steps, (4, 1)), np.full((1, steps.size), -0.013)])
    problem = additive(drive**2, drive, x0=0.4)
    res = solve(problem, (0.587, 0.5875), method="penalty")
    assert res.window == pytest.approx((0.587, 0.6))
    assert any("widened to [0.587, 0.6]" in n for n in res.notes)
    inside = 0.587 - 1e-9 <= res.x[-1] <= 0.6 + 1e-9
    assert res.status == ("optimal" if inside else "terminal_violated")


# --------------------------------------------------------------------------------------------
# the shipped configs (issue 10's measurements)
# --------------------------------------------------------------------------------------------


def run_record(cli, tmp_path, config, *sets):
    out = tmp_path / "out"
    args = [
        "run",
        str(CONFIGS / config),
        "--out",
        str(out),
        "-q",
        "-j",
        "1",
        "--executor",
        "serial",
    ]
    for s in sets:
        args += ["--set", s]
    code, _, _ = cli(*args)
    rec = json.loads((out / "results.json").read_text())
    jobs = rec["jobs"] if isinstance(rec, dict) else rec
    return code, jobs[0]


def test_p2_penalty_outside_the_window_is_not_optimal(cli, tmp_path):
    # issue 10: "P2 ends at 0.49987 for the window [0.5, 0.503] and is labelled optimal"
    code, job = run_record(
        cli,
        tmp_path,
        "p2_hev_nedc_dp.yaml",
        "solver.terminal=penalty",
        "solver.final_soc_min=0.5",
        "solver.final_soc_max=0.503",
        "solver.final_soc_targets=[]",
    )
    assert job["status"] == "terminal_violated"
    assert code == 1  # not a success: the failed-jobs exit code (docs/cli.md)
    assert job["final_soc"] == pytest.approx(0.49987, abs=1e-5)
    # 0.499878 on the parallel model DP (0.499874 on the P2 report's former formulation)
    assert "0.499878" in job["message"] and "[0.5, 0.503]" in job["message"]


def test_p2_reaches_0_31_and_solves_it(cli, tmp_path):
    # issue 10: the reach pre-pass said 0.374 and refused 0.31, "which solves at about 253 g".
    # The lowest reachable final SOC is the window's bound 0.3 (a line solve to [0.3, 0.303]
    # ends at 0.300003), and the target window [0.31, 0.3105], narrower than the 0.003 grid
    # step, is solved without widening.
    code, job = run_record(
        cli,
        tmp_path,
        "p2_hev_nedc_dp.yaml",
        "solver.final_soc_min=0.31",
        "solver.final_soc_max=0.3105",
        "solver.final_soc_targets=[]",
    )
    assert code == 0 and job["status"] == "optimal"
    assert job["final_window"] == [0.31, 0.3105]
    assert 0.31 - 1e-9 <= job["final_soc"] <= 0.3105 + 1e-9
    assert job["fuel_g"] == pytest.approx(253.0, abs=1.0)
    assert job["reachable_final_state"][0] == pytest.approx(0.3, abs=1e-12)


def test_racing_aggressive_lap_reaches_the_soc_floor(cli, tmp_path):
    # issue 10: "the racing car's aggressive lap reaches 0.090" (the SOC floor), which
    # docs/dp_formulations.md said it could not
    code, job = run_record(
        cli,
        tmp_path,
        "series_racing_dp.yaml",
        "cycle.file=../cycles/magny_cours_lap_aggressive.csv",
        "components.battery.soc_initial=0.38",
        "solver.final_soc_min=0.09",
        "solver.final_soc_max=0.0905",
        "solver.rule_based=false",
    )
    assert code == 0 and job["status"] == "optimal"
    assert job["lowest_reachable_final_soc"] == pytest.approx(0.09, abs=1e-12)
    assert 0.09 - 1e-9 <= job["final_soc"] <= 0.0905 + 1e-9


# --------------------------------------------------------------------------------------------
# auxiliary load
# --------------------------------------------------------------------------------------------


def _dpm_study(*sets: str):
    """DPM's example (configs/dpm_parallel_hev_jn1015.yaml) on DPM's coarse 61 x 21 grid, on
    the parallel model DP, and its mission cycle."""
    from hevstudy.api import load_study
    from hevstudy.powertrain.mission import mission_cycle

    grid = ["solver.soc_points=61", "solver.control_points=21"]
    loaded = load_study(CONFIGS / "dpm_parallel_hev_jn1015.yaml", [*grid, *sets])
    return loaded.study, mission_cycle(loaded.study, loaded.base_dir)


def test_dpm_fuel_rises_with_the_auxiliary_load_by_hand_estimate():
    # E_aux = 2 kW x 661 s = 1.322 MJ must come from fuel: through the engine (DPM's map:
    # indicated efficiency about 0.40 where it runs, 0.446 at best) and the motor as generator
    # (about 0.85, 0.89 at best): 1.322e6 / (42.5e6 x 0.40 x 0.85) = 91.5 g more fuel (hand
    # estimate), and at least 1.322e6 / (42.5e6 x 0.446) = 69.7 g (the engine's best alone).
    # Every run ends in the final window [0.55, 0.56]. The parallel model DP on DPM's coarse
    # grid measured 120.50, 143.54 and 213.48 g at 0, 0.5 and 2 kW: a rise of 93.0 g.
    from hevstudy.dp.from_study import solve_dp_study

    fuel = {}
    for a in (0.0, 500.0, 2000.0):
        study, cycle = _dpm_study(f"vehicle.auxiliary_power_w={a}")
        sol = solve_dp_study(study, cycle)
        assert sol.status == "optimal" and 0.55 - 1e-9 <= sol.extra["final_soc"] <= 0.56 + 1e-9
        fuel[a] = sol.extra["fuel_g"]
    e_aux = 2000.0 * float(np.sum(cycle.intervals().dt_s))
    assert e_aux == pytest.approx(1.322e6)
    lhv = study.prices.fuel_lhv_mj_per_kg * 1e6
    rise = fuel[2000.0] - fuel[0.0]
    assert rise >= e_aux / (lhv * max(study.components["engine"].loss.efficiency)) * 1e3
    assert rise == pytest.approx(e_aux / (lhv * 0.40 * 0.85) * 1e3, rel=0.05)
    # linear in the load: a quarter of the load costs a quarter of the fuel (within 2 %)
    assert fuel[500.0] - fuel[0.0] == pytest.approx(rise / 4, rel=0.02)


def test_dpm_absurd_auxiliary_load_is_infeasible():
    # 1e12 W is far above what the pack can deliver (Voc^2 / 4R = 250^2 / 1.2 = 52 kW); the
    # schema refuses it (at most 1 MW), so it is set past the schema, on the loaded study
    from hevstudy.dp.from_study import solve_dp_study

    study, cycle = _dpm_study()
    absurd = study.vehicle.model_copy(update={"auxiliary_power_w": 1e12})
    with pytest.raises(InfeasibleDesign, match="battery power above the deliverable maximum"):
        solve_dp_study(study.model_copy(update={"vehicle": absurd}), cycle)


@pytest.mark.parametrize(
    "config", ["dpm_parallel_hev_jn1015.yaml", "p2_hev_nedc_dp.yaml", "series_racing_dp.yaml"]
)
def test_absurd_auxiliary_load_is_infeasible_in_every_study_formulation(cli, tmp_path, config):
    # 900 kW: inside the schema's plausibility range (at most 1 MW; 1e12 W is bad input now,
    # exit 2) and far beyond what any of the three packs delivers
    code, job = run_record(
        cli,
        tmp_path,
        config,
        "vehicle.auxiliary_power_w=9e5",
        "solver.soc_points=41",
        "solver.control_points=5",
        "solver.final_soc_targets=[]",
    )
    assert code == 1 and job["status"] == "infeasible"
    assert "battery power above the deliverable maximum" in job["message"]


def test_rule_based_run_carries_the_auxiliary_load():
    # the causal simulation with no power request and the EGU off: the battery carries only
    # the 1 kW of auxiliaries, I = (Voc - sqrt(Voc^2 - 4 R P)) / 2R = 2.5016 A at Voc 400 V,
    # R 0.1 ohm (by hand), for 100 s of a 3600 As pack
    bat = rules.SeriesBattery(
        soc=np.array([0.0, 1.0]),
        voc_V=np.array([400.0, 400.0]),
        r_ohm=0.1,
        capacity_As=3600.0,
        soc_min=0.0,
        soc_max=1.0,
    )
    ctrl = rules.Thermostat(soc_low=0.0, soc_high=0.0, power_W=0.0)
    grid = np.array([0.0, 10e3])
    run = rules.simulate_series(np.zeros(100), 1.0, 0.5, bat, ctrl, grid, aux_W=1e3)
    i = (400.0 - np.sqrt(400.0**2 - 4 * 0.1 * 1e3)) / (2 * 0.1)
    assert run.soc[0, -1] == pytest.approx(0.5 - 100 * i / 3600.0, rel=1e-12)
    absurd = rules.simulate_series(np.zeros(3), 1.0, 0.5, bat, ctrl, grid, aux_W=1e12)
    assert not absurd.feasible[0]


def test_a_pack_that_breaks_the_monotone_premise_is_named():
    """The reach pass and the boundary lines assume the next SOC rises with the SOC (docs/dp.md):
    Voc not falling, R_dis not rising, Voc^2 / 4 R_dis not falling. A U-shaped R_dis (1, 1, 0.1,
    1, 1 ohm over SOC 0, 0.4, 0.5, 0.6, 1; found in review) breaks it: the note names the first
    interval where R_dis rises (0.5 to 0.6). DPM's shipped pack meets it."""
    from hevstudy.dp.engine import monotone_pack_note

    def pack(r_dis):
        return BatteryTransition(
            soc=np.array([0.0, 0.4, 0.5, 0.6, 1.0]),
            voc_V=np.full(5, 100.0),
            r_dis_ohm=np.asarray(r_dis, float),
            r_chg_ohm=np.full(5, 0.1),
            capacity_As=3600.0,
        )

    note = monotone_pack_note(pack([1.0, 1.0, 0.1, 1.0, 1.0]))
    assert "discharge resistance rises with SOC between 0.5 and 0.6" in note
    assert monotone_pack_note(pack([1.0, 0.8, 0.5, 0.5, 0.4])) == ""
