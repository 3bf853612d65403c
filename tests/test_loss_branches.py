"""Two-branch machine losses and fits that follow their maps (issue 23, item 1).

A machine's loss per speed is the larger of a motoring piece ``a0 + a1 P + a2 P^2`` and a
generating piece ``a0 + a1g P + a2g P^2``; an efficiency map is fitted per branch on the points
it covers, by a constrained least squares that never rates the machine more than
``FIT_TOLERANCE_POINTS`` above its map. The figures asserted are issue 23's done-when figures
(0.5 points) and hand calculations written out in each test.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.solve import solve_convex
from hevstudy.dp.formulations import parallel as dpp
from hevstudy.dp.formulations.series_fixed import solve_series_fixed
from hevstudy.physics.losses import FIT_TOLERANCE_POINTS, fit_quadratic_loss, quadrant_efficiency
from hevstudy.powertrain.checks import check_losses
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import loss_map, series_problem
from hevstudy.powertrain.schedule import engine_on_by_threshold
from hevstudy.schemas.load import load_study
from hevstudy.schemas.losses import EfficiencyMap, QuadraticLoss

DATA = Path(__file__).parent / "data" / "studies"
SERIES = DATA / "series_min.yaml"
RPM = np.pi / 30
#: series_min's motor (c0 0.5 kW, c1 0.05, c2 0.001 /kW) with its linear term as a loss
#: proportional to |P|: motoring slope 0 + 0.05, generating slope 0 - 0.05
ABS_MOTOR = ["components.motor.loss.c1=[0.0]", "components.motor.loss.c1_abs=[0.05]"]


def _model_eff(lm, w: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The efficiency the fitted model gives at the map's (speed, torque) points [-]."""
    p = w[:, None] * t[None, :]
    return quadrant_efficiency(p, *(c[:, None] for c in lm.coefficients(w)), **_gen(lm, w))


def _gen(lm, w):
    g = lm.generating_coefficients(w)
    return {} if g is None else {"a1_gen": g[0][:, None], "a2_gen_per_w": g[1][:, None]}


def test_flat_engine_map_fits_without_gaining_efficiency():
    # issue 23, done when 2: a flat 38 % engine map (0 rpm row and zero-torque column included,
    # as real maps have them) fits to a model whose best efficiency is within 0.5 points of
    # 38 %. Mirrored into "generating" torques and fitted as one quadratic it came out at 40.4 %.
    # The exact fit: loss = P (1/0.38 - 1) = 1.6316 P, a0 = 0, a2 = 0 at every speed.
    emap = EfficiencyMap(
        kind="efficiency_map",
        speed_rpm=[0, 1000, 2000, 3000, 4000],
        torque_nm=list(np.linspace(0, 200, 11)),
        efficiency=[[0.38] * 11] * 5,
    )
    lm = loss_map(emap, "components.engine.loss", engine=True)
    assert not lm.two_branch  # an engine has no generating branch
    w = np.array(emap.speed_rpm[1:]) * RPM
    t = np.linspace(1, 200, 50)
    eff = _model_eff(lm, w, t)
    assert abs(np.nanmax(eff) - 0.38) < 0.005
    assert np.allclose(lm.a1, 1 / 0.38 - 1) and np.all(lm.a0_w >= 0)


def test_constant_five_percent_motor_map_is_followed_in_both_directions():
    # issue 23, done when 2: eta = 0.95 everywhere. Motoring loss P (1/0.95 - 1) = 0.05263 P,
    # generating |P| (1 - 0.95) = 0.05 |P|: two straight branches, a1 = 0.05263, a1g = -0.05.
    # A single signed quadratic has to give both sides the same slope (and missed by points).
    w = np.array([500, 1500, 3000, 6000]) * RPM
    for torque in (np.linspace(-300, 300, 13), np.linspace(0, 300, 7)):  # 2nd: mirrored
        emap = EfficiencyMap(
            kind="efficiency_map",
            speed_rpm=list(w / RPM),
            torque_nm=list(torque),
            efficiency=[[0.95] * torque.size] * w.size,
        )
        lm = loss_map(emap, "components.motor.loss")
        assert lm.two_branch
        assert np.allclose(lm.a1, 1 / 0.95 - 1) and np.allclose(lm.a1_gen, -0.05)
        t = np.concatenate([-torque[::-1], torque])
        t = t[t != 0]
        eff = _model_eff(lm, w, t)
        assert np.nanmax(np.abs(eff - 0.95)) < 0.005


def test_fit_never_rates_the_machine_above_its_map_beyond_the_tolerance():
    # a map a convex quadratic cannot follow (efficiency dipping in mid-power, 0.90 / 0.85 /
    # 0.93 across the torques): least squares alone would pass above some points; the
    # constrained fit stays below the map + FIT_TOLERANCE_POINTS at every point it used
    w = np.array([1000.0, 3000.0]) * RPM
    t = np.array([-200, -100, -50, 50, 100, 150, 200.0])
    row = [0.93, 0.85, 0.90, 0.90, 0.85, 0.92, 0.93]
    fit = fit_quadratic_loss(w, t, np.array([row, row]))
    eff = _model_eff(fit, w, t)
    over = eff - np.array([row, row])
    assert np.max(over) <= FIT_TOLERANCE_POINTS / 100 + 1e-9
    assert np.all(fit.a2_per_w >= 0) and np.all(fit.a2_gen_per_w >= 0)


def test_zero_speed_row_holds_the_neighbouring_speed_instead_of_fitting_zero_loss():
    # at 0 rpm every point has P = 0: the map says nothing about the loss there. The row takes
    # the coefficients of the nearest speed with points (1000 rpm), not a0 = 0 (a machine that
    # loses nothing when it starts turning). At 1000 rpm the map is made from a0 = 400 W,
    # a1 = 0.03, a2 = 0: eta = P / (P + 400 + 0.03 P) motoring.
    w = np.array([0.0, 1000.0]) * RPM
    t = np.linspace(20, 200, 10)
    p = w[1] * t
    row = p / (p + 400.0 + 0.03 * p)
    fit = fit_quadratic_loss(w, t, np.array([row, row]), branches="motoring")
    assert fit.a0_w[1] == pytest.approx(400.0, rel=1e-6)
    assert fit.a0_w[0] == fit.a0_w[1] and fit.a1[0] == fit.a1[1]


def test_two_branch_loss_by_hand():
    # c0 0.5 kW, c1 0.01, c1_abs 0.04, c2 0.001 /kW = 1e-6 /W: motoring slope 0.05,
    # generating slope 0.01 - 0.04 = -0.03.
    #   P = +20 kW: 500 + 0.05 x 20000 + 1e-6 x 20000^2 = 500 + 1000 + 400 = 1900 W
    #   P = -20 kW: max(500 - 1000 + 400, 500 + 600 + 400) = 1500 W (generating piece)
    #   size 2 at +20 kW: 500 x 2 + 1000 + 400 / 2 = 2200 W (perspective, eq. 7)
    # with c2_generating 0.002 /kW the generating piece at -20 kW is 500 + 600 + 800 = 1900 W
    q = QuadraticLoss(kind="quadratic", c0_kw=[0.5], c1=[0.01], c2_per_kw=[0.001], c1_abs=[0.04])
    lm = loss_map(q, "components.motor.loss")
    w = np.array([100.0, 100.0])
    assert np.allclose(lm.loss_w(np.array([20e3, -20e3]), w), [1900.0, 1500.0])
    assert lm.loss_w(np.array([20e3]), w[:1], 2.0)[0] == pytest.approx(2200.0)
    q2 = q.model_copy(update={"c2_generating_per_kw": [0.002]})
    assert lm.loss_w(np.array([0.0]), w[:1])[0] == pytest.approx(500.0)  # continuous at P = 0
    assert loss_map(q2, "x").loss_w(np.array([-20e3]), w[:1])[0] == pytest.approx(1900.0)


def test_a_generating_slope_above_the_motoring_one_is_refused(cli, tmp_path):
    # c1 0.05 and c1_generating 0.08: the slope would drop at P = 0, not convex
    code, out, err = cli("validate", SERIES, "--set", "components.motor.loss.c1_generating=[0.08]")
    assert code == 2 and "slope drops at P = 0 is not convex" in out + err, (out, err)
    assert "Traceback" not in out + err


def test_an_engine_generator_refuses_a_generating_branch(cli):
    code, out, err = cli("validate", SERIES, "--set", "components.egu.loss.c1_abs=[0.01]")
    assert code == 2, (out, err)
    assert "no generating branch" in out + err and "components.egu.loss" in out + err


def test_absolute_term_removes_the_motor_asymmetry_warning():
    # series_min's motor with c1 = 0.05 is warned of (2 x 0.05 = 10 points between the
    # quadrants); written as c1_abs = 0.05 the linear terms' share a1 + a1g is 0.05 - 0.05 = 0
    study = load_study(SERIES, ABS_MOTOR)
    prob, _ = series_problem(study, mission_cycle(study, DATA))
    assert prob.motor.two_branch
    fig, warn = check_losses(prob)
    assert fig["motor"]["linear_term_share"] == [0.0, 0.0, 0.0]
    assert not [w for w in warn if "linear term" in w]
    # motoring and generating at equal |P| now lose the same watts: generating is the less
    # efficient quadrant ((P - L) / P < P / (P + L)), as an even loss makes it
    assert fig["motor"]["generating_minus_motoring_at_equal_power"][2] < 0


@pytest.fixture(scope="module")
def abs_problem():
    study = load_study(SERIES, ABS_MOTOR)
    prob, _ = series_problem(study, mission_cycle(study, DATA))
    on = engine_on_by_threshold(prob.demand.baseline_power_w, 10e3)
    return replace(prob, engine=replace(prob.engine, on=on))


def test_convex_and_dp_agree_on_a_two_branch_motor(abs_problem):
    # tests/test_dp_vs_convex.py's check on the same problem with the |P| motor. Measured:
    # one branch (series_min as shipped) DP / convex - 1 = +0.12 %, +0.081 %, +0.0068 % on the
    # 101x11, 401x41, 1601x161 grids; two branches +0.16 %, +0.068 %, +0.011 %.
    conv = solve_convex(abs_problem)
    assert conv.status == "optimal"
    assert conv.max_relative_slack < 1e-6  # both cones tight: the model is the larger piece
    c = conv.costs_eur_per_100km["operational"]
    errors = []
    for n_x, n_u in [(101, 11), (1601, 161)]:
        dp = solve_series_fixed(abs_problem, n_x=n_x, n_u=n_u)
        errors.append(dp.costs_eur_per_100km["operational"] / c - 1.0)
    assert min(errors) > -1e-4
    assert abs(errors[-1]) < 0.001
    assert errors[-1] < errors[0]


def test_convex_charges_the_two_branch_loss_exactly(abs_problem):
    # the record's motor loss is the model's: the larger piece at the solved power, by hand
    # per interval (P_Mm [kW] -> loss [kW])
    conv = solve_convex(abs_problem)
    tr = conv.trajectories
    p = np.asarray(tr["P_motor_mech_kw"]) * 1e3
    moving = np.asarray(tr["speed_mps"]) > 0
    a0, k, a2 = 500.0, 0.05, 1e-6
    by_hand = np.maximum(a0 + k * p + a2 * p * p, a0 - k * p + a2 * p * p)
    got = np.asarray(tr["P_motor_loss_kw"]) * 1e3
    assert np.allclose(got[moving], by_hand[moving], rtol=1e-6, atol=1.0)


def test_parallel_dp_inverse_follows_the_larger_piece():
    # the parallel DP's inverse (electrical -> mechanical power) of a two-branch motor:
    # a0 = 500 W, a1 = +0.05, a1g = -0.05, a2 = a2g = 1e-6 /W. Regenerating 10 kW of electric
    # power: the generating piece -P + 0.05 P ... root of 1e-6 P^2 + 0.95 P + 500 + 10000 = 0,
    # P = -11.18 kW (the motoring piece alone would give -10.05 kW, returning 10 kW more
    # cheaply than the model allows); forward again: P + loss = -10 kW.
    one = np.ones((1, 1))
    ga = dpp.GearArrays(
        a0=500.0 * one,
        a1=0.05 * one,
        a2=1e-6 * one,
        p_max=1e5 * one,
        p_min=-1e5 * one,
        inertia_w=0.0 * one,
        c0=one,
        c1=one,
        c2=one,
        e_max=one,
        motor_over=np.zeros((1, 1), bool),
        engine_over=np.zeros((1, 1), bool),
        a1g=-0.05 * one,
        a2g=1e-6 * one,
    )
    k = np.array([0])
    p = dpp._motor_power_for_elec(ga, k, 0, np.array([-10e3]))
    b, c = 0.95, 10500.0
    assert p[0] == pytest.approx((-b + np.sqrt(b * b - 4e-6 * c)) / 2e-6)
    out = dpp.motor_and_engine(ga, k, 0, np.array([False]), np.array([True]), p, np.zeros(1))
    assert out["motor_elec"][0] == pytest.approx(-10e3)


def test_convex_dp_cli_on_a_two_branch_motor(cli, tmp_path):
    # method convex+dp through the CLI: the DP on the convex design is not dearer than the
    # convex beyond DEAREST_DP. Measured: gap -0.166 % (one branch: -0.167 %).
    out = tmp_path / "out"
    sets = [a for s in ABS_MOTOR for a in ("--set", s)]
    code, _, err = cli(
        "run", SERIES, "--out", out, "-q", "-j", "1", "--set", "method=convex+dp", *sets
    )
    assert code == 0, err
    rec = json.loads((out / "results.json").read_text())["jobs"][0]
    chk = rec["dp_check"]
    assert chk["status"] == "optimal" and not chk["flagged"]
    assert abs(chk["relative_gap"]) < 0.005


def test_ecms_inverse_follows_the_larger_piece(abs_problem):
    # the ECMS's braking inverse on series_min's |P| motor (a0 = 500 W, slopes +-0.05,
    # a2 = 1e-6 /W, size 1, no inertia on a steady interval): returning 10 kW takes the root of
    # the generating piece, 1e-6 P^2 + 0.95 P + 500 + 10000 = 0, P = -11.18 kW; the electric
    # power at that P is -10 kW again
    from hevstudy.ecms.controller import _motor_elec_w, _motor_mech_for_elec

    mot = abs_problem.motor
    steady = np.flatnonzero((mot.speed_rad_s > 0) & (mot.kinetic_rate_rad2_s3 == 0))
    k = int(steady[0])
    p = _motor_mech_for_elec(abs_problem, 1.0, k, -10e3, -80e3, True)
    b, c = 0.95, 10500.0
    assert p == pytest.approx((-b + np.sqrt(b * b - 4e-6 * c)) / 2e-6)
    assert float(_motor_elec_w(abs_problem, 1.0, k, p, True)) == pytest.approx(-10e3)


@pytest.mark.slow
def test_parallel_convex_dp_on_a_two_branch_motor(cli, tmp_path):
    # configs/phev_parallel.yaml's motor, its "converter 2 %" written as the |P| loss it stands
    # for (c1 0, c1_abs 0.02: shipped so since issue 23), on tests/test_convex_dp.py's one-trip
    # setup. Measured: convex+dp gap +1.69 % (with the signed c1 = 0.02 shipped before:
    # +1.64 %), the DP no dearer than the convex; no quadrant-asymmetry warning.
    out = tmp_path / "out"
    code, _, err = cli(
        "run",
        Path(__file__).resolve().parent.parent / "configs" / "phev_parallel.yaml",
        "--out",
        out,
        "-q",
        "-j",
        "1",
        "--set",
        "method=convex+dp",
        "--set",
        "cycle.repeat=1",
        "--set",
        "cycle.parking=[{at_s: 1800, duration_s: 3600, charging: true, dt_s: 600}]",
        "--set",
        # the threshold [15, 20] kW searched picks (18.1 kW after 5 solves, measured
        # 2026-12-24; tests/test_convex_dp.py): the same design for the DP, in one solve
        "solver.engine_on_thresholds_kw=[18.1]",
    )
    assert code == 0, err
    rec = json.loads((out / "results.json").read_text())["jobs"][0]
    chk = rec["dp_check"]
    assert chk["status"] == "optimal" and not chk["flagged"]
    assert chk["costs_eur_per_100km"]["operational"] <= rec["costs_eur_per_100km"]["operational"]
    assert not [w for w in rec.get("warnings", []) if "linear term" in w]


def test_motor_map_figure_shows_the_two_branch_model():
    # the map figure's efficiency is the model's: for series_min's |P| motor (a0 500 W, slopes
    # +-0.05, a2 1e-6 /W) at scale 1, P = w T: motoring P / (P + 500 + 0.05 P + 1e-6 P^2),
    # generating (|P| - 500 - 0.05 |P| - 1e-6 P^2) / |P|; at 20 kW 20 / 21.9 = 91.3 % motoring
    # and 18.1 / 20 = 90.5 % generating (series_min's signed c1 = 0.05 gives a loss of
    # 500 - 1000 + 400 = -100 W there: 100.5 % generating)
    from hevstudy.planner.maps import motor_model_map

    study = load_study(SERIES, ABS_MOTOR)
    arrays = motor_model_map("motor", study.components["motor"], study, 1.0)
    w = np.asarray(arrays["speed_rpm"])[:, None] * RPM
    p = w * np.asarray(arrays["torque_nm"])[None, :]
    loss = 500.0 + 0.05 * np.abs(p) + 1e-6 * p * p
    with np.errstate(divide="ignore", invalid="ignore"):
        by_hand = np.where(p > 0, p / (p + loss), (np.abs(p) - loss) / np.abs(p))
    eff = np.asarray(arrays["efficiency"])
    ok = np.isfinite(eff)
    assert ok.sum() > 100 and np.allclose(eff[ok], by_hand[ok])
    assert 20e3 / 21.9e3 == pytest.approx(0.913, abs=1e-3)


def test_parallel_convex_charges_the_larger_piece_where_a_cone_is_implied():
    # configs/phev_parallel.yaml's motor has a loss in |P| (c1_abs 0.02, the same c2 on both
    # branches). Where the engine is off and the demand is traction for every size, P_Mm >= 0
    # and the motoring cone implies the generating one, which the program leaves out
    # (convex.build.define_motor_loss); the recorded loss must still be the larger piece at
    # the solved power on every interval the motor can turn, by hand from the problem's
    # per-interval coefficients and the solved motor scale
    from hevstudy.convex.from_study import prepare

    root = Path(__file__).resolve().parent.parent
    study = load_study(
        root / "configs" / "phev_parallel.yaml",
        ["cycle.name=wltc_class1", "cycle.repeat=1", "cycle.parking=[]"],
    )
    prob = prepare(study, mission_cycle(study, root / "configs"))
    mot = prob.motor
    assert mot.two_branch
    sol = solve_convex(prob, thresholds_w=[8e3], refine=False)
    assert sol.status == "optimal"
    tr = sol.trajectories
    n = prob.demand.n
    s = sol.sizes["motor"]["scale"]
    p = np.asarray(tr["P_motor_mech_kw"]) * 1e3
    coef = [
        np.broadcast_to(np.asarray(c, float), (n,))
        for c in (mot.loss_a0_w, mot.loss_a1, mot.loss_a2_per_w, mot.loss_a1_gen)
    ]
    a0, a1, a2, a1g = coef
    a2g = np.broadcast_to(np.asarray(mot.loss_a2_gen_per_w, float), (n,))
    by_hand = a0 * s + np.maximum(a1 * p + a2 * p * p / s, a1g * p + a2g * p * p / s)
    turning = (np.asarray(tr["speed_mps"]) > 0) | (np.abs(p) > 1.0)
    # the intervals whose generating cone the program leaves out (at the same schedule)
    from hevstudy.convex.build import build

    on = engine_on_by_threshold(prob.demand.baseline_power_w, 8e3, force_on=prob.demand.performance)
    left_out = np.asarray(build(prob, on).expr["motor-motoring"], bool)
    assert left_out.sum() > 100
    got = np.asarray(tr["P_motor_loss_kw"]) * 1e3
    assert np.allclose(got[turning], by_hand[turning], rtol=1e-5, atol=1.0)
