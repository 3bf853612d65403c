"""DPM's parallel-HEV example: the model and the reference results of
tests/data/dpm_parallel_hev_jn1015.json (DPM v1.1.2 under GNU Octave, `reference_results`)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hevstudy.dp.formulations.dpm_parallel import (
    FUEL_DENSITY_KG_PER_L,
    DpmParallelParams,
    solve_dpm_parallel,
    stage_signals,
)

DATA = Path(__file__).parent / "data" / "dpm_parallel_hev_jn1015.json"
REF = json.loads(DATA.read_text())["reference_results"]


@pytest.fixture(scope="module")
def params():
    return DpmParallelParams.from_reference_json(DATA)


def test_model_by_hand(params):
    u = np.array([-1.0, 0.0, 1.0])
    sig = stage_signals(params, u)
    # step 0: standing still (v = 0): nothing moves, nothing is spent, every u feasible
    assert params.speed_mps[0] == 0.0
    assert np.all(sig["reason"][0] == 0) and np.all(sig["fuel_kg"][0] == 0)
    assert np.all(sig["Pm"][0] == 0)
    # step 46 by hand from model_equations: gear 1 (ratio 17), v = 1.18999 m/s, a = 0.79333
    k = 46
    v, a, rg = params.speed_mps[k], params.accel_mps2[k], 17.0
    assert params.gear[k] == 1
    wg = rg * v / 0.3
    Tv = (144 + 0.48 * v**2 + 1800 * a) * 0.3
    Tg = Tv / rg / 0.95
    dwg = rg * a / 0.3
    drag = np.interp(max(wg, 112.0), params.engine_speed_rad_s, params.engine_drag_Nm)
    Ttot_on = Tg + 0.03 * dwg + 0.14 * dwg + drag
    assert sig["Ttot"][k, 0] == pytest.approx(Ttot_on, rel=1e-14)
    assert sig["Ttot"][k, 2] == pytest.approx(Tg + 0.03 * dwg, rel=1e-14)
    # wg = 67 rad/s < 100: the engine cannot fire, so only u = 1 (electric) is feasible
    assert wg < 100
    # (u = -1 also asks 2 * Ttot of the engine, above its extrapolated maximum: reason 8 wins)
    assert sig["reason"][k].tolist() == [8, 9, 0]


def test_line_61x21_within_dpm(params):
    # DPM's boundary line gets 120.31 g on 61 x 21; converged optimum 120.1 g (reference file):
    # the target is |fuel - 120.1| <= |120.31 - 120.1|
    sol = solve_dpm_parallel(params, 61, 21, method="line")
    fuel = sol.extra["fuel_g"]
    assert abs(fuel - 120.1) <= abs(REF["Line"]["61x21"] - 120.1)
    assert 0.55 - 1e-9 <= sol.extra["final_soc"] <= 0.56 + 1e-9
    assert sol.method == "dp" and sol.status == "optimal"
    dist_km = float(np.sum(params.speed_mps)) / 1000.0  # 1 s steps of interval-mean speed
    assert dist_km == pytest.approx(4.164, abs=1e-3)  # JN1015 is 4.164 km (reference README)
    assert sol.fuel_l_per_100km == pytest.approx(
        fuel / 1000 / FUEL_DENSITY_KG_PER_L / dist_km * 100, rel=1e-12
    )
    tr = sol.trajectories
    assert {
        "time_s",
        "speed_mps",
        "soc_battery",
        "u",
        "fuel_g_per_s",
        "T_engine_Nm",
        "T_motor_Nm",
    } <= set(tr)
    assert len({v.size for v in tr.values()}) == 1
    assert np.sum(tr["fuel_g_per_s"]) == pytest.approx(fuel, rel=1e-12)  # 1 s steps
    assert sol.extra["gear_shifts"] == 0
    on = tr["T_engine_Nm"][:-1] > 0
    assert sol.extra["engine_starts"] == int(on[0]) + int(np.sum(on[1:] & ~on[:-1]))


def test_penalty_61x21_matches_reminimising_reference(params):
    # DPM's plain penalty ('none') backward pass with a re-minimising forward pass: 133.79 g
    # (reference_results.none_with_reminimising_forward_pass["61x21"], given to 0.01 g)
    sol = solve_dpm_parallel(params, 61, 21, method="penalty")
    assert sol.extra["fuel_g"] == pytest.approx(
        REF["none_with_reminimising_forward_pass"]["61x21"], abs=0.006
    )


@pytest.mark.slow
def test_line_601x201_converged(params):
    # within 0.5 % of the converged optimum 120.1 g (reference README)
    sol = solve_dpm_parallel(params, 601, 201, method="line")
    assert sol.extra["fuel_g"] == pytest.approx(120.1, rel=0.005)
    # and the plain penalty on the same grid: 122.1 g (penalty_only_grid_convergence["601x201"])
    pen = solve_dpm_parallel(params, 601, 201, method="penalty")
    assert pen.extra["fuel_g"] == pytest.approx(
        REF["penalty_only_grid_convergence"]["601x201"], abs=0.05
    )


def test_solution_record_is_json(params):
    sol = solve_dpm_parallel(params, 61, 21, method="line")
    rec = sol.record(job_id="j1", name="dpm", params={})
    text = json.dumps(rec)
    assert '"fuel_g"' in text and '"engine_starts"' in text


def test_diagnosis_names_first_stage_and_reason(params):
    from dataclasses import replace

    from hevstudy.errors import InfeasibleDesign

    weak = replace(params, battery_i_max_dis_A=5.0)
    sig = stage_signals(weak, np.array([-1.0, 0.0, 1.0]))
    # the crank turns below the 100 rad/s firing speed at steps 45 and 46 (gear 1), so only
    # u = 1 (electric) is possible; by the battery equation near SOC 0.55 (Voc 248.75 V,
    # R_dis 0.325 ohm, linear in the tables) 5 A carry P = Voc I - R I^2 = 1.236 kW at most:
    # enough for step 45, not for step 46
    assert sig["wg"][45, 0] < 100 and sig["wg"][46, 0] < 100
    voc, r = 248.75, 0.325
    p_max = voc * 5.0 - r * 5.0**2
    assert sig["Pm"][45, 2] < p_max < sig["Pm"][46, 2]
    with pytest.raises(InfeasibleDesign, match=r"stage 46: .*battery discharge current"):
        solve_dpm_parallel(weak, 61, 21)
