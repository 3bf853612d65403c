"""Honest numbers from the convex method (issue 10, "The convex model"): the adaptive engine-on
threshold search, no silent approximations, infeasible designs that name the real cause, and
the loss check per quadrant. Every figure below is a hand calculation or a brute force over
all engine schedules of a short problem."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.convex import solve_convex
from hevstudy.convex.checks import check_losses
from hevstudy.errors import InfeasibleDesign
from hevstudy.physics.losses import minimum_loss, quadrant_efficiency
from hevstudy.powertrain.problem import EngineGenerator, Problem
from hevstudy.report.tables import summary
from hevstudy.results.solution import is_success, record_ok

from test_convex_small import ECO, cv_battery, fixed_demand, lossless_motor

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data" / "studies"

# ---- the threshold search ------------------------------------------------------------------

#: a 12-interval series problem whose cost is not monotone in the threshold: an EGU with 4 kW
#: of idle fuel and quadratic fuel, a lossy battery whose window holds less than the cycle's
#: swing, E(end) = E(start)
DEMANDS_KW = [2, 31, 8, 26, 14, 4, 36, 19, 11, 29, 6, 23]


def search_problem() -> Problem:
    n = len(DEMANDS_KW)
    return Problem(
        name="threshold search",
        demand=fixed_demand([d * 1e3 for d in DEMANDS_KW]),
        motor=lossless_motor(n),
        economy=ECO,
        buffers=(cv_battery(cell_energy_max_j=3e5),),
        engine=EngineGenerator(loss_a0_w=4e3, loss_a1=0.3, loss_a2_per_w=1e-5, power_max_w=6e4),
    )


def test_refinement_finds_the_brute_force_best_schedule_with_fewer_solves():
    p = search_problem()
    # brute force: every distinct schedule (a threshold just below each demand, and never on);
    # measured: 151.40, 150.47, 149.98 (engine on above 6 kW), 150.15, 151.33, 154.59, 161.64
    # EUR/100 km, then infeasible from 23 kW on (the 0.3 MJ window cannot carry the peaks)
    brute = {}
    for thr in sorted({d * 1e3 - 1.0 for d in DEMANDS_KW}) + [np.inf]:
        try:
            brute[thr] = solve_convex(p, thresholds_w=[thr]).costs_eur_per_100km["total"]
        except InfeasibleDesign:
            brute[thr] = np.inf
    best_thr = min(brute, key=brute.get)
    assert best_thr == 5999.0
    # the search from a coarse scan of three thresholds
    sol = solve_convex(p, thresholds_w=[0.0, 20e3, np.inf])
    assert sol.status == "optimal"
    assert sol.costs_eur_per_100km["total"] == pytest.approx(brute[best_thr], rel=1e-6)
    on = sol.trajectories["engine_on"].astype(bool)
    assert on.tolist() == (p.demand.baseline_power_w > best_thr).tolist()
    n = sol.extra["threshold_solves"]
    assert n < len(brute)  # 13 schedules; the search solves fewer
    curve = sol.extra["threshold_curve"]
    assert len(curve) == n and [r["stage"] for r in curve].count("scan") == 3
    assert {r["status"] for r in curve} == {"optimal", "infeasible"}
    ks = [r["threshold_kw"] for r in curve]
    assert ks == sorted(ks, key=lambda k: np.inf if k is None else k)  # sorted, never on last
    assert f"best of {n} engine-on thresholds" in sol.message


def test_thresholds_with_one_schedule_are_solved_once():
    # 0, 1 and -5 kW all lie below the smallest demand (2 kW): one schedule, engine always on
    p = search_problem()
    sol = solve_convex(p, thresholds_w=[0.0, 1e3, -5e3])
    assert sol.extra["threshold_solves"] == 1
    curve = sol.extra["threshold_curve"]
    assert [r["threshold_kw"] for r in curve] == [-5.0, 0.0, 1.0]
    assert [r.get("same_schedule_as_kw") for r in curve] == [0.0, None, 0.0]
    assert len({r["cost_eur_per_100km"] for r in curve}) == 1


def test_record_and_report_say_best_of_n():
    sol = solve_convex(search_problem(), thresholds_w=[0.0, 20e3, np.inf])
    rec = sol.record(job_id="a", name="a", params={})
    json.dumps(rec)
    t = summary([rec])
    row = dict(zip(t.columns, t.rows[0]))
    n = sol.extra["threshold_solves"]
    assert row["engine-on threshold"] == f"{sol.extra['threshold_kw']:.4g} kW, best of {n}"


# ---- no silent approximations --------------------------------------------------------------


def test_success_needs_optimal_or_an_opt_in():
    assert is_success("optimal") and not is_success("optimal_inaccurate")
    assert is_success("optimal_inaccurate", accept_inaccurate=True)
    assert not is_success("inexact", accept_inaccurate=True)
    assert record_ok({"status": "optimal_inaccurate", "accept_inaccurate": True})
    assert not record_ok({"status": "optimal_inaccurate"})


def test_forward_simulation_of_an_exact_solution_agrees():
    # engine on in both intervals, lossless battery: hand optimum of test_convex_small
    # (20 kW each); the forward simulation reproduces the solution to the solver's precision
    p = Problem(
        name="hand",
        demand=fixed_demand([30e3, 10e3]),
        motor=lossless_motor(2),
        economy=ECO,
        buffers=(cv_battery(cell_resistance_ohm=0.0),),
        engine=EngineGenerator(
            loss_a0_w=0.0,
            loss_a1=0.0,
            loss_a2_per_w=1e-5,
            power_max_w=1e5,
            on=np.array([True, True]),
        ),
    )
    sol = solve_convex(p)
    fw = sol.extra["forward_simulation"]
    assert sol.status == "optimal" and fw["ok"]
    assert fw["max_power_balance_error_kw"] < 1e-6
    assert fw["soc_drift"]["battery"] < 1e-9 and fw["max_limit_violation"] < 1e-9


def test_surplus_hidden_in_a_relaxed_loss_is_not_optimal():
    """At standstill an EGU forced on at its 5 kW minimum, with a battery that must end where
    it starts, has 5 kW x 20 s = 100 kJ nowhere to go but a relaxed loss (the brake cannot take
    it: the wheels stand still). The solver calls that optimal; the forward simulation puts the
    100 kJ into the battery (the cell stores 1 MJ at SOC 1: 0.1 of SOC), so the job is
    ``inexact``."""
    p = Problem(
        name="surplus",
        demand=fixed_demand([0.0, 0.0]),
        motor=lossless_motor(2),
        economy=ECO,
        buffers=(
            cv_battery(cell_resistance_ohm=0.0, cell_energy_min_j=2e5, cell_energy_max_j=9.5e5),
        ),
        engine=EngineGenerator(
            loss_a0_w=0.0,
            loss_a1=0.0,
            loss_a2_per_w=1e-5,
            power_max_w=1e5,
            power_min_w=5e3,
            on=np.array([True, True]),
        ),
    )
    sol = solve_convex(p)
    assert sol.status == "inexact" and not sol.ok
    fw = sol.extra["forward_simulation"]
    assert not fw["ok"]
    # the surplus shows either at the bus (5 kW) or as the battery's drift (0.1 SOC)
    assert fw["max_power_balance_error_kw"] == pytest.approx(5.0, rel=1e-4) or fw["soc_drift"][
        "battery"
    ] == pytest.approx(0.1, rel=1e-3)
    assert sol.message.startswith("forward simulation disagrees with the solution")


def _inaccurate_study(tmp_path: Path, accept: bool) -> Path:
    """The tiny series study stopped early: Clarabel after 12 iterations with loosened
    reduced tolerances reports AlmostSolved, which cvxpy calls optimal_inaccurate (measured:
    the total is 4.4237028 against 4.4237023 EUR/100 km fully converged)."""
    data = yaml.safe_load((DATA / "series_min.yaml").read_text())
    data["solver"] = {
        "engine_on_thresholds_kw": [10],
        "accept_inaccurate": accept,
        "options": {
            "clarabel": {
                "max_iter": 12,
                "reduced_tol_gap_abs": 1e-3,
                "reduced_tol_gap_rel": 1e-3,
                "reduced_tol_feas": 1e-4,
                "reduced_tol_ktratio": 1e-2,
            }
        },
    }
    f = tmp_path / f"inaccurate_{accept}.yaml"
    f.write_text(yaml.safe_dump(data))
    return f


@pytest.mark.parametrize("accept", [False, True])
def test_optimal_inaccurate_is_a_failure_unless_accepted(cli, tmp_path, accept):
    code, out, _err = cli(
        "run", _inaccurate_study(tmp_path, accept), "--out", tmp_path / "o", "-q", "-j", "1"
    )
    rec = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"][0]
    assert rec["status"] == "optimal_inaccurate"  # the status says what it is either way
    assert rec["accept_inaccurate"] is accept
    assert code == (0 if accept else 1)  # EXIT_FAILED_JOBS without the opt-in
    code, out, _ = cli("report", tmp_path / "o", "--format", "md")
    assert code == 0
    assert ("optimal_inaccurate (accepted)" in out) is accept
    assert ("not counted as a result" in out) is not accept


# ---- infeasible designs name the real cause ------------------------------------------------


def _drain_problem(engine: EngineGenerator | None = None, n: int = 1) -> Problem:
    """10 kW for n x 10 s from a lossless cell starting at 0.5 MJ (SOC 0.5 of its 1 MJ)."""
    return Problem(
        name="drain",
        demand=fixed_demand([10e3] * n),
        motor=lossless_motor(n),
        economy=ECO,
        buffers=(cv_battery(cell_resistance_ohm=0.0, initial_cell_energy_j=5e5),),
        engine=engine,
    )


def test_final_soc_below_the_initial_one_is_named():
    # 10 kW x 10 s = 100 kJ out of 0.5 MJ and nothing to put it back: the cycle ends at SOC 0.4
    # (0.1 MJ = 0.0278 kWh short of the initial 0.5); power and window are not the cause
    with pytest.raises(InfeasibleDesign) as exc:
        solve_convex(_drain_problem())
    msg = str(exc.value)
    assert "soc_initial is set, so the final SOC must be >= the initial 0.500" in msg
    assert "ends at 0.400 (0.0278 kWh short)" in msg
    assert "energy window" not in msg
    assert "soc_initial unset" in msg  # the hint


def test_infeasible_search_names_the_threshold_closest_to_feasible():
    # three intervals of 10 kW; a 2 kW EGU. Engine on throughout (threshold 5 kW): 3 x 8 kW x
    # 10 s = 240 kJ from the cell, final SOC 0.26, 0.0667 kWh short; never on: 300 kJ, SOC 0.20,
    # 0.0833 kWh short. The closest is 5 kW, whatever order the thresholds come in.
    egu = EngineGenerator(loss_a0_w=0.0, loss_a1=0.0, loss_a2_per_w=1e-6, power_max_w=2e3)
    with pytest.raises(InfeasibleDesign) as exc:
        solve_convex(_drain_problem(egu, n=3), thresholds_w=[5e3, np.inf])
    msg = str(exc.value)
    assert "no engine-on threshold of the 2 tried gives a feasible design; the closest, 5 kW" in msg
    assert "ends at 0.260 (0.0667 kWh short)" in msg
    assert "never on: 0 kWh unserved, 0.0833 kWh final-SOC shortfall" in msg


# ---- losses stay physical in both directions -----------------------------------------------


def test_quadrant_efficiency_by_hand():
    # a0 = 1 kW, a1 = 0.02, a2 = 1e-6 /W at 50 kW: loss 1 + 1 + 2.5 = 4.5 kW motoring
    # (50 / 54.5), 1 - 1 + 2.5 = 2.5 kW generating ((50 - 2.5) / 50)
    eta = quadrant_efficiency(np.array([50e3, -50e3]), 1e3, 0.02, 1e-6)
    assert eta == pytest.approx([50 / 54.5, 47.5 / 50])


def test_negative_loss_is_found_at_the_vertex():
    # a0 = 100 W, a1 = 0.05, a2 = 1e-6 /W: vertex -a1 / (2 a2) = -25 kW, loss there
    # 100 - 1250 + 625 = -525 W; inside [-40, 40] kW, clipped to -10 kW in [-10, 40] kW
    lmin, at = minimum_loss(np.array([-40e3, -10e3]), np.array([40e3, 40e3]), 100.0, 0.05, 1e-6)
    assert at == pytest.approx([-25e3, -10e3])
    assert lmin == pytest.approx([-525.0, 100 - 500 + 100])


def test_loss_check_warns_on_negative_and_asymmetric_losses():
    n = 3
    mot = dataclasses.replace(
        lossless_motor(n, p_max_w=40e3),
        loss_a0_w=np.full(n, 100.0),
        loss_a1=np.full(n, 0.05),
        loss_a2_per_w=np.full(n, 1e-6),
    )
    p = Problem(
        name="neg", demand=fixed_demand([1e3] * n), motor=mot, economy=ECO, buffers=(cv_battery(),)
    )
    figs, warns = check_losses(p)
    assert figs["motor"]["min_loss_kw"] == pytest.approx(-0.525)
    assert any("goes negative (-0.525 kW at -25 kW" in w for w in warns)
    # 2 a1 = 0.10 of efficiency between the quadrants comes from the linear term alone
    assert figs["motor"]["linear_term_share"] == pytest.approx([0.1, 0.1, 0.1])
    assert any("credits a1 |P| as a gain when generating, 10.0 points" in w for w in warns)


def test_city_bus_motor_figures_per_quadrant():
    """configs/city_bus_buffers.yaml's motor at 1909.86 rpm (200 rad/s, a grid speed):
    c0 = 0.5 + 0.02 x 200 = 4.5 kW, c1 = 0, c1_abs = 0.02 (its converter's 2 % of |P|),
    c2 = 1.5 / 200^2 = 3.75e-5 /kW. At 100 kW (half its 200 kW limit) the loss is
    4.5 + 2 + 0.375 = 6.875 kW in both quadrants: motoring 100 / 106.875 = 93.6 %, generating
    (100 - 6.875) / 100 = 93.1 %. Written as a signed c1 = 0.02 (as shipped before issue 23)
    the generating loss was 4.5 - 2 + 0.375 = 2.875 kW (97.1 %) and the run warned; the
    shipped model now runs without the warning."""
    from hevstudy.powertrain.model import loss_map
    from hevstudy.schemas.load import load_study

    study = load_study(ROOT / "configs" / "city_bus_buffers.yaml")
    lm = loss_map(study.components["motor"].loss, "components.motor.loss")
    w = np.array([200.0])
    a0, a1, a2 = lm.coefficients(w)
    gen = lm.generating_coefficients(w)
    assert gen is not None
    a1g, a2g = gen
    assert (a0[0], a1[0], a2[0]) == pytest.approx((4.5e3, 0.02, 3.75e-8), rel=1e-5)
    assert (a1g[0], a2g[0]) == pytest.approx((-0.02, 3.75e-8), rel=1e-5)
    eta = quadrant_efficiency(np.array([100e3, -100e3]), a0, a1, a2, a1_gen=a1g, a2_gen_per_w=a2g)
    assert eta == pytest.approx([100 / 106.875, 93.125 / 100], rel=1e-5)


def test_solver_settings_do_not_leak_into_the_next_solve():
    """cvxpy keeps a cached Clarabel solver and changes only the settings it is given: a solve
    with a retry's regularisation and a tighter tolerance must not leave them on the model for
    the next job (Clarabel's own defaults: tol_feas 1e-8, static regularisation 1e-8)."""
    import cvxpy as cp

    from hevstudy.convex.solve import solve_model

    x = cp.Variable(3)
    prob = cp.Problem(cp.Minimize(cp.sum_squares(x - 1) + cp.norm(x, 2)), [x >= 0])

    class M:
        cvx = prob

    assert (
        solve_model(
            M, "clarabel", options={"tol_feas": 1e-10, "static_regularization_constant": 1e-7}
        )
        == "optimal"
    )
    assert solve_model(M, "clarabel") == "optimal"
    settings = prob._solver_cache["CLARABEL"].get_settings()
    assert settings.tol_feas == 1e-8 and settings.static_regularization_constant == 1e-8
    assert settings.tol_gap_rel == 1e-7  # the tool's own gap (solve_model's comment)


@pytest.mark.parametrize(
    "config",
    ["city_bus_buffers.yaml", "phev_parallel.yaml", "series_phev.yaml", "series_phev_ecms.yaml"],
)
def test_shipped_motors_pass_the_loss_check(config):
    """Issue 23: the shipped motor loss models (a 2 % converter loss, now ``c1_abs``) lose in
    both quadrants: no negative loss and no quadrant-asymmetry warning on the shipped cycle.
    As shipped before (signed ``c1 = 0.02``) each of these warned ("credits a1 |P| as a gain
    when generating", 3.6-4 points at half the limit)."""
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.schemas.load import load_study

    path = ROOT / "configs" / config
    study = load_study(path)
    p, _ = study_problem(study, mission_cycle(study, path.parent))
    figs, warns = check_losses(p)
    assert figs["motor"]["min_loss_kw"] > 0
    assert not [w for w in warns if w.startswith("motor:")], warns
