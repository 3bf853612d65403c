"""The battery thermal state (issue 12): the lumped pack model against its analytic solution,
the schema's checks, and the fixed-size series plug-in study of configs/series_phev_thermal.yaml
with a limit that cannot bind (200 C: the answer unchanged) and one that binds (27 C at 25 C
ambient: respected, never cheaper), by the convex method.

The study is reduced so that each solve takes about a second: one WLTC 3b trip and a 1 h
charging park (600 s steps) instead of the day's two trips, one engine-on threshold (7 kW,
the cheapest the threshold search finds with the 27 C limit: 6.9 kW; a threshold is needed at
which the engine runs enough for the limit to hold, at 15 kW it cannot).
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from hevstudy.convex.from_study import solve_convex_study
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.physics import thermal as th
from hevstudy.physics.buffers import dissipation_w
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.schemas.load import build_study, load_study_data

CONFIGS = Path(__file__).parent.parent / "configs"
THERMAL = CONFIGS / "series_phev_thermal.yaml"

# --------------------------------------------------------------------------------------------
# the physics: C dT/dt = P - (T - T_amb) / R
# --------------------------------------------------------------------------------------------

C_J_PER_K = 21400.0  # the shipped pack's
R_K_PER_W = 0.053
TAU_S = C_J_PER_K * R_K_PER_W  # 1134.2 s


def _analytic(t_s, loss_w, t_amb, t0):
    """Hand-integrated solution at constant loss: T_amb + R P (1 - e^-t/tau) + (T0 - T_amb)
    e^-t/tau (the homogeneous solution plus the particular one R P)."""
    e = np.exp(-np.asarray(t_s) / TAU_S)
    return t_amb + R_K_PER_W * loss_w * (1.0 - e) + (t0 - t_amb) * e


def test_exact_step_is_the_analytic_solution():
    # one step of any length from any start temperature, heating and cooling
    for dt in (1.0, 60.0, 600.0, 5000.0):
        for p, t0 in ((300.0, 25.0), (0.0, 40.0), (1500.0, 31.0)):
            got = th.temperature_step(t0, p, dt, C_J_PER_K, R_K_PER_W, 25.0)
            assert got == pytest.approx(_analytic(dt, p, 25.0, t0), abs=1e-12)
    # 300 W for one time constant from 25 C: 25 + 15.9 x (1 - 1/e) = 35.05 C (hand)
    T1 = th.temperature_step(25.0, 300.0, TAU_S, C_J_PER_K, R_K_PER_W, 25.0)
    assert T1 == pytest.approx(25.0 + 0.053 * 300.0 * (1.0 - np.exp(-1.0)), abs=1e-12)


def test_piecewise_trajectory_against_the_analytic_pieces_and_a_fine_integration():
    # a loss profile of 1 s driving steps, a 600 s park and a 37 s tail
    rng = np.random.default_rng(12)
    loss = np.concatenate([rng.uniform(0, 900, 200), [0.0], rng.uniform(0, 400, 3)])
    dt = np.concatenate([np.ones(200), [600.0], [10.0, 12.0, 15.0]])
    T = th.temperature_trajectory(loss, dt, C_J_PER_K, R_K_PER_W, 25.0, 26.0)
    # piece by piece by the analytic solution
    ref = [26.0]
    for p, h in zip(loss, dt):
        ref.append(float(_analytic(h, p, 25.0, ref[-1])))
    assert np.allclose(T, ref, rtol=0, atol=1e-10)
    # an independent integration: forward Euler at 1 ms (first order: error ~ dt/tau x rise)
    fine = [26.0]
    for p, h in zip(loss, dt):
        n = int(round(h / 1e-3))
        x = fine[-1]
        for _ in range(n):
            x = x + 1e-3 / C_J_PER_K * (p - (x - 25.0) / R_K_PER_W)
        fine.append(x)
    assert np.max(np.abs(T - np.asarray(fine))) < 1e-4  # measured 3e-6 K
    # the exact step composes: a merged step of 600 s equals 600 steps of 1 s at that loss
    one = th.temperature_step(30.0, 500.0, 600.0, C_J_PER_K, R_K_PER_W, 25.0)
    many = th.temperature_trajectory(np.full(600, 500.0), 1.0, C_J_PER_K, R_K_PER_W, 25.0, 30.0)
    assert one == pytest.approx(many[-1], abs=1e-10)
    # the explicit step is first order: at dt = 600 s it is off by about a degree here
    ex = th.temperature_step_explicit(30.0, 500.0, 600.0, C_J_PER_K, R_K_PER_W, 25.0)
    assert abs(ex - one) > 0.5


def test_pack_scaling_keeps_the_time_constant():
    C, R = th.pack_parameters(C_J_PER_K, R_K_PER_W, 1.76)
    assert C * R == pytest.approx(TAU_S, rel=1e-15)
    # s (T - T_amb) of the scaled pack follows the nominal pack driven by the whole loss
    T = th.temperature_step(27.0, 700.0, 30.0, C, R, 25.0)
    theta = th.temperature_step(1.76 * 2.0, 700.0, 30.0, C_J_PER_K, R_K_PER_W, 0.0)
    assert 1.76 * (T - 25.0) == pytest.approx(theta, rel=1e-13)


# --------------------------------------------------------------------------------------------
# the schema
# --------------------------------------------------------------------------------------------


def _data(**thermal) -> dict:
    d = load_study_data(THERMAL)
    d["components"]["battery"]["thermal"].update(thermal)
    return d


@pytest.mark.parametrize(
    "change, path, text",
    [
        (
            {"heat_capacity_j_per_k": -1.0},
            "components.battery.thermal.heat_capacity_j_per_k",
            "J/K",
        ),
        (
            {"thermal_resistance_k_per_w": 0.0},
            "components.battery.thermal.thermal_resistance_k_per_w",
            "K/W",
        ),
        ({"initial_c": 30.0}, "components.battery.thermal", "initial_c"),
        ({"ambient_c": 28.0}, "components.battery.thermal", "ambient_c"),
        ({"colour": "red"}, "components.battery.thermal.colour", ""),
        (
            {"resistance_temperature_coefficient_per_k": -0.5},
            "components.battery.thermal",
            "resistance <= 0",
        ),
    ],
)
def test_bad_thermal_values_name_the_field(change, path, text):
    with pytest.raises(ConfigError) as exc:
        build_study(_data(**change), file="x.yaml", base_dir=CONFIGS)
    assert exc.value.path == path
    assert text in str(exc.value)


def test_convex_rejects_a_temperature_dependent_resistance_at_validate(cli):
    code, _out, err = cli(
        "validate",
        THERMAL,
        "--set",
        "components.battery.thermal.resistance_temperature_coefficient_per_k=-0.005",
    )
    assert code == 2
    assert "components.battery.thermal.resistance_temperature_coefficient_per_k" in err
    assert "convex" in err
    code, _out, err = cli("validate", THERMAL)
    assert code == 0, err


# --------------------------------------------------------------------------------------------
# the fixed-size series plug-in study (convex)
# --------------------------------------------------------------------------------------------


def _reduced(tmax: float | None, merge: float = 0.0) -> dict:
    """configs/series_phev_thermal.yaml on one trip and a 1 h charging park, at one engine-on
    threshold; ``tmax`` None drops the thermal model."""
    d = copy.deepcopy(load_study_data(THERMAL))
    d["cycle"]["repeat"] = 1
    d["cycle"]["parking"] = [{"at_s": 1800, "duration_s": 3600, "charging": True, "dt_s": 600}]
    d["cycle"]["standstill_max_dt_s"] = merge
    d["solver"]["engine_on_thresholds_kw"] = [7]
    if tmax is None:
        del d["components"]["battery"]["thermal"]
    else:
        d["components"]["battery"]["thermal"]["max_temperature_c"] = tmax
    return d


def _solve(d: dict):
    study = build_study(d, file=str(THERMAL), base_dir=CONFIGS)
    sol = solve_convex_study(study, mission_cycle(study, CONFIGS))
    assert sol.status == "optimal", sol.message
    return sol


@pytest.fixture(scope="module")
def convex_runs():
    return {t: _solve(_reduced(t)) for t in (None, 200.0, 27.0)}


def _exact_temperature(sol, cycle_end_s: float) -> np.ndarray:
    """The pack temperature re-integrated from the exact dissipation of the solved internal
    power and energy (eq. 18; not the model's relaxed loss variable) [C]."""
    tr = sol.trajectories
    s = sol.sizes["battery"]["scale"]
    b = load_study_data(THERMAL)["components"]["battery"]
    cell = b["cell"]
    loss = dissipation_w(
        np.asarray(tr["P_battery_internal_kw"]) * 1e3,
        np.asarray(tr["E_battery_kwh"]) * 3.6e6,
        scale=s,
        n_cells=b["cells_series"],
        u0_v=cell["u0_v"],
        capacitance_f=cell["capacitance_f"],
        resistance_ohm=cell["resistance_ohm"],
    )
    t = np.asarray(tr["time_s"])
    dt = np.diff(np.append(t, cycle_end_s))
    C, R = th.pack_parameters(21400.0, 0.053, s)
    return th.temperature_trajectory(loss, dt, C, R, 25.0, 25.0)


def test_a_limit_that_cannot_bind_leaves_the_answer(convex_runs):
    free, loose = convex_runs[None], convex_runs[200.0]
    # the bound: 0.3 %; measured 5e-9 relative (the solver's tolerance)
    assert loose.fuel_l_per_100km == pytest.approx(free.fuel_l_per_100km, rel=3e-3)
    assert loose.costs_eur_per_100km["operational"] == pytest.approx(
        free.costs_eur_per_100km["operational"], rel=1e-6
    )
    # the record carries the temperature; unconstrained the pack reaches 33.6 C (measured)
    assert "max_temperature_c_battery" not in free.extra
    peak = loose.extra["max_temperature_c_battery"]
    assert 30.0 < peak < 200.0
    assert loose.extra["temperature_limit_c_battery"] == 200.0
    col = loose.trajectories["temperature_c_battery"]
    assert col.shape == loose.trajectories["time_s"].shape
    assert col[0] == 25.0  # initial_c
    assert np.max(col) <= peak


def test_a_binding_limit_is_respected_and_never_cheaper(convex_runs):
    free, tight = convex_runs[None], convex_runs[27.0]
    # binding: the unconstrained design reaches 33.6 C, this one rides 27 C
    assert tight.extra["max_temperature_c_battery"] == pytest.approx(27.0, abs=0.5)
    assert tight.extra["max_temperature_c_battery"] <= 27.0 + 1e-6
    # respected to 0.5 K by the exact dissipation too (the loss relaxation is tight under it)
    T = _exact_temperature(tight, 1800.0 + 3600.0)
    assert np.max(T) <= 27.0 + 0.5
    assert np.max(T) == pytest.approx(tight.extra["max_temperature_c_battery"], abs=1e-3)
    # never cheaper: the same problem with one more constraint. Measured: 0.871 -> 2.604 L/100 km,
    # operational 3.27 -> 5.25 EUR/100 km (the battery gives less, the engine makes up)
    assert tight.fuel_l_per_100km >= free.fuel_l_per_100km
    assert (
        tight.costs_eur_per_100km["operational"] >= free.costs_eur_per_100km["operational"] - 1e-9
    )


def test_an_infeasible_limit_is_named():
    # at a 15 kW engine-on threshold the engine is off where the battery alone would heat
    # past 27 C (measured: infeasible from t = 727 s); the diagnosis names the limit
    d = _reduced(27.0)
    d["solver"]["engine_on_thresholds_kw"] = [15]
    study = build_study(d, file=str(THERMAL), base_dir=CONFIGS)
    with pytest.raises(InfeasibleDesign) as exc:
        solve_convex_study(study, mission_cycle(study, CONFIGS))
    assert "components.battery.thermal.max_temperature_c = 27 C" in exc.value.message
    assert "engine_on_thresholds_kw" in (exc.value.hint or "")


@pytest.mark.slow
def test_merged_standstills_integrate_the_temperature():
    # merged 1 s standstill steps (120 s) against the cycle's own: the exact step composes, so
    # the binding case moves by the solver's tolerance only (measured 1.2e-9 relative)
    own, merged = _solve(_reduced(27.0, 0.0)), _solve(_reduced(27.0, 120.0))
    assert "standstill_merge" not in own.extra
    merge = merged.extra["standstill_merge"]
    assert merge["steps_solved"] < merge["steps"]  # measured 1589 of 1806
    assert merge["exact"] is False  # a thermal limit makes the merge the user's choice
    assert merged.costs_eur_per_100km["operational"] == pytest.approx(
        own.costs_eur_per_100km["operational"], rel=1e-6
    )
    assert merged.extra["max_temperature_c_battery"] <= 27.0 + 1e-6
    assert (
        merged.trajectories["temperature_c_battery"].shape
        == own.trajectories["temperature_c_battery"].shape
    )


# --------------------------------------------------------------------------------------------
# the same study by the two-state DP (SOC x temperature, dp/formulations/series_thermal.py)
# --------------------------------------------------------------------------------------------


def _dp_data(tmax: float, n_temp: int, alpha: float = 0.0) -> dict:
    d = _reduced(tmax)
    d["method"] = "dp"
    d["solver"] = {
        "soc_points": 61,
        "control_points": 31,
        "options": {"temperature_points": n_temp, "brake_points": 10},
    }
    d["components"]["battery"]["thermal"]["resistance_temperature_coefficient_per_k"] = alpha
    # without the shipped start penalty (0.56 g, configs/series_phev.yaml), which the convex
    # does not price: the DP and the convex then solve the same problem, and the figures below
    # were measured so (with it the DP buys fewer starts with fuel: measured +4.3 % over the
    # convex at 21 points instead of +3.2 %)
    d["components"]["egu"]["start_penalty_g"] = 0.0
    return d


def _dp_solve(d: dict):
    from hevstudy.dp.from_study import solve_dp_study

    study = build_study(d, file=str(THERMAL), base_dir=CONFIGS)
    sol = solve_dp_study(study, mission_cycle(study, CONFIGS))
    assert sol.status == "optimal", sol.message
    return sol


def test_the_dp_route_validates(cli):
    # a thermal battery routes a series DP study to the two-state formulation (validate builds
    # it, unsolved); the DP takes a temperature-dependent resistance, the convex does not
    args = ["validate", THERMAL, "--set", "method=dp", "--set", "solver.soc_points=61"]
    code, _out, err = cli(*args)
    assert code == 0, err
    code, _out, err = cli(
        *args, "--set", "components.battery.thermal.resistance_temperature_coefficient_per_k=0.01"
    )
    assert code == 0, err


@pytest.mark.slow
def test_dp_a_limit_that_cannot_bind_leaves_the_answer():
    # the thermal DP at 200 C against the one-state series DP of the same study without the
    # thermal model (its boundary line), at 241 SOC points: the n-state engine's level set
    # needs that many here (at 61 points it is 27 % dearer on the SOC problem alone,
    # docs/dp_model.md); 2 temperature points up to the limit (+ 2 above)
    d = _dp_data(200.0, 2)
    d["solver"]["soc_points"] = 241
    loose = _dp_solve(d)
    del d["components"]["battery"]["thermal"]
    free = _dp_solve(d)
    assert "max_temperature_c_battery" not in free.extra
    # the bound 0.3 %; measured 0.79693 L/100 km both, operational 3.136703 and
    # 3.136704 EUR/100 km
    assert loose.fuel_l_per_100km == pytest.approx(free.fuel_l_per_100km, rel=3e-3)
    assert loose.costs_eur_per_100km["operational"] == pytest.approx(
        free.costs_eur_per_100km["operational"], rel=3e-3
    )
    assert 30.0 < loose.extra["max_temperature_c_battery"] < 200.0  # measured 33.4 C
    assert loose.extra["temperature_penalty_eur"] == 0.0


def _reintegration_gap_k(sol) -> float:
    """Largest gap between the record's temperature and the one re-integrated from its loss
    column (per model interval: 1 s steps, and the park's 600 s steps of 60 s DP stages) [K]."""
    tr = sol.trajectories
    dt = np.diff(np.append(np.asarray(tr["time_s"]), 1800.0 + 3600.0))
    C, R = th.pack_parameters(21400.0, 0.053, sol.sizes["battery"]["scale"])
    T = th.temperature_trajectory(np.asarray(tr["P_battery_loss_kw"]) * 1e3, dt, C, R, 25.0, 25.0)
    return float(np.max(np.abs(T[:-1] - tr["temperature_c_battery"])))


@pytest.fixture(scope="module")
def dp_binding():
    return _dp_solve(_dp_data(27.0, 21))


@pytest.mark.slow
def test_dp_a_binding_limit_is_respected_and_never_cheaper(dp_binding, convex_runs):
    sol = dp_binding
    # the DP state itself and the record's column: at most 27 C + 0.5 K (measured 26.99998)
    assert sol.extra["max_temperature_c_battery"] <= 27.0 + 0.5
    assert np.max(sol.trajectories["temperature_c_battery"]) <= 27.0 + 0.5
    # binding: unconstrained the pack reaches 33.6 C
    assert sol.extra["max_temperature_c_battery"] > 26.5
    # the record's temperature re-integrated from its loss column (per interval: 1 s steps
    # and the park's 600 s steps of 60 s stages) agrees with the DP's state
    assert _reintegration_gap_k(sol) < 0.05  # measured 3e-4 K
    # never cheaper than without the limit: the convex optimum without it (the DP optimises
    # on/off, so it may undercut the convex's schedule, but not by the 38 % the limit costs)
    free = convex_runs[None]
    assert sol.fuel_l_per_100km > free.fuel_l_per_100km
    assert sol.costs_eur_per_100km["operational"] > free.costs_eur_per_100km["operational"]


@pytest.mark.slow
def test_convex_and_dp_on_the_same_thermal_problem(dp_binding, convex_runs):
    cv = convex_runs[27.0].costs_eur_per_100km["operational"]
    dp = dp_binding.costs_eur_per_100km["operational"]
    # measured (61 SOC x n temperature points up to the limit x 41 controls): DP - convex =
    # +8.1 / +3.2 / +1.2 % at 11 / 21 / 41 points (0.2 / 0.1 / 0.05 K): first order in the
    # temperature step, extrapolated to -0.9 % (the DP's free on/off against the convex's
    # 7 kW threshold). Here 21 points: within [-5 %, +4 %]
    assert -0.05 <= dp / cv - 1.0 <= 0.04


@pytest.mark.slow
def test_dp_takes_a_temperature_dependent_resistance():
    # R(T) = R (1 + 0.2 (T - 25 C)): from 25 C up every loss is larger than at alpha = 0
    # (x 1.4 at 27 C), so the same limit costs more; the record's loss is r(T) I^2 (its
    # re-integration gives the DP's temperature, measured within 2e-4 K). Measured at 11 points:
    # 2.98 -> 3.41 L/100 km
    base = _dp_solve(_dp_data(27.0, 11))
    hot = _dp_solve(_dp_data(27.0, 11, alpha=0.2))
    assert hot.fuel_l_per_100km > base.fuel_l_per_100km
    assert hot.extra["max_temperature_c_battery"] <= 27.5
    assert _reintegration_gap_k(hot) < 0.05


@pytest.mark.slow
def test_a_free_battery_size_grows_under_the_limit():
    # the scaled variable s (T - T_amb) keeps the sizing convex: a larger pack has more heat
    # capacity and less thermal resistance per watt of loss. Measured: battery scale 1.744
    # without the limit, 1.967 with 27 C (total 7.23 -> 9.19 EUR/100 km)
    free_d, hot_d = _reduced(None), _reduced(27.0)
    for d in (free_d, hot_d):
        d["components"]["battery"]["scale"] = {"min": 1.0, "max": 4.0}
    free, hot = _solve(free_d), _solve(hot_d)
    assert hot.sizes["battery"]["scale"] > free.sizes["battery"]["scale"] + 0.1
    # at the solved size (the exact dissipation, s C and R_th / s): within 0.5 K of 27 C
    assert np.max(_exact_temperature(hot, 1800.0 + 3600.0)) <= 27.0 + 0.5
    assert hot.costs_eur_per_100km["total"] >= free.costs_eur_per_100km["total"]


def test_dp_formulations_without_a_temperature_state_refuse_it(cli):
    block = (
        "components.battery.thermal={heat_capacity_j_per_k: 10000, "
        "thermal_resistance_k_per_w: 0.05, ambient_c: 25, initial_c: 25, max_temperature_c: 40}"
    )
    code, _out, err = cli("validate", CONFIGS / "p2_hev_nedc_dp.yaml", "--set", block)
    assert code == 2
    assert "components.battery.thermal" in err and "no temperature state" in err


@pytest.mark.parametrize(
    "config, extra, state",
    [
        ("series_phev_thermal.yaml", ["method=dp"], "the pack temperature"),
        ("cold_start.yaml", [], "the catalyst temperature"),
    ],
)
def test_a_tabulated_cell_is_refused_by_the_two_state_dps(cli, config, extra, state):
    # the thermal and catalyst kernels take the cell affine (OCV linear in SOC, one
    # resistance): a tabulated cell validated and ran there on its first segment and first
    # discharge resistance (found in review); validate now names the cell's kind, exit 2
    cell = (
        "components.battery.cell={kind: tabulated, soc: [0, 0.5, 1], ocv_v: [3.2, 3.6, 4.1], "
        "r_discharge_ohm: [0.003, 0.0018, 0.0018], r_charge_ohm: [0.002, 0.002, 0.004], "
        "capacity_ah: 5, coulombic_efficiency_charge: 0.95}"
    )
    sets = [a for x in [*extra, cell] for a in ("--set", x)]
    code, _, err = cli("validate", CONFIGS / config, *sets)
    assert code == 2
    assert "components.battery.cell.kind" in err and state in err
    assert "Traceback" not in err
