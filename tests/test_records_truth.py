"""Records that tell the truth (issue 22): every figure a record gives is the design's.

- the two-buffer DP's sizes and component costs count both buffers;
- the loss check and its warnings in the DP records as in the convex's, and the motor-asymmetry
  warning only in the suspicious direction (generating more efficient than motoring);
- ``convex+dp`` saves the DP's trajectory beside the convex's (``dp_`` columns);
- the convex's schedule replayed at constant power per step in the exact cell, with none of the
  model's conventions, and a warning where it breaks a limit the model's own check passes.

The studies: tests/data/studies/series_min.yaml and configs/city_bus_buffers.yaml cut to four
stops (tests/test_dp_buffers.py's ``_reduced``), run through the real CLI and store.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ROOT
from test_dp_buffers import COARSE, _reduced

from hevstudy.cli.app import app
from hevstudy.cli.output import guarded
from hevstudy.convex.checks import check_losses
from hevstudy.physics.losses import quadrant_efficiency
from hevstudy.powertrain.problem import Problem

from test_convex_small import ECO, cv_battery, fixed_demand, lossless_motor

SERIES_MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
BUS = ROOT / "configs" / "city_bus_buffers.yaml"


def _run(study: Path, out: Path, *sets: str, only: str | None = None) -> list[dict]:
    args = ["run", str(study), "--out", str(out), "-q", "-j", "1"]
    for s in sets:
        args += ["--set", s]
    if only is not None:
        args += ["--only", only]
    code = guarded(app, args)
    assert code == 0, code
    return json.loads((out / "results.json").read_text())["jobs"]


def _csv(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return {
        c: np.array([float(r[i]) if r[i] != "" else np.nan for r in rows[1:]])
        for i, c in enumerate(rows[0])
    }


def _write(tmp: Path, data: dict, name: str) -> Path:
    path = tmp / name
    path.write_text(yaml.safe_dump(data))
    return path


# ---- 1. the two-buffer DP's record counts both buffers ---------------------------------------


def test_two_buffer_dp_record_costs_both_buffers(tmp_path: Path):
    """The reduced bus with every size fixed at scale 1. Eq. 31 per component, from the
    config's prices: cost per 100 km = price x (1 + i (n + 1) / 2) / (n x 70,000 km) x 100 km
    with i = 0.05.

    - supercapacitor: 200 cells x (5400 C)^2 / (2 x 2000 F) = 200 x 7290 J = 0.405 kWh at
      10,000 EUR/kWh = 4050 EUR over 10 years: 4050 x 1.275 / 7000 = 0.737679 EUR/100 km;
    - battery: 100 cells x (3.4 V x 162,000 C + 162,000^2 / (2 x 270,000 F)) = 100 x 599,400 J
      = 16.65 kWh at 500 EUR/kWh = 8325 EUR over 5 years: 8325 x 1.15 / 3500 = 2.735357;
    - motor, EGU and charger have no price in the config (the charger at 0 EUR/kW): 0.
    """
    data = _reduced("dp", options=COARSE)
    for name in ("battery", "supercapacitor", "charger", "egu"):
        data["components"][name]["scale"] = 1.0
    data["sweep"] = {}
    (rec,) = _run(_write(tmp_path, data, "bus.yaml"), tmp_path / "o")
    assert rec["status"] == "optimal", rec["message"]
    assert set(rec["sizes"]) >= {"battery", "supercapacitor"}
    assert rec["sizes"]["supercapacitor"]["scale"] == pytest.approx(1.0)
    comp = rec["component_costs_eur_per_100km"]
    assert comp["supercapacitor"] == pytest.approx(4050 * 1.275 / 7000, rel=1e-9)
    assert comp["battery"] == pytest.approx(8325 * 1.15 / 3500, rel=1e-9)
    assert sum(v for k, v in comp.items() if k not in ("battery", "supercapacitor")) == 0.0
    costs = rec["costs_eur_per_100km"]
    assert costs["component"] == pytest.approx(sum(comp.values()), rel=1e-12)
    assert costs["total"] == pytest.approx(costs["operational"] + costs["component"], rel=1e-12)


# ---- 2. the loss check in every record, the asymmetry warning's direction --------------------


def _motor_problem(a1: float) -> Problem:
    n = 3
    mot = dataclasses.replace(
        lossless_motor(n, p_max_w=40e3),
        loss_a0_w=np.full(n, 100.0),
        loss_a1=np.full(n, a1),
        loss_a2_per_w=np.full(n, 1e-6),
    )
    return Problem(
        name="asym", demand=fixed_demand([1e3] * n), motor=mot, economy=ECO, buffers=(cv_battery(),)
    )


def test_asymmetry_warning_only_where_generating_beats_motoring():
    """At half the 40 kW limit, 20 kW, with a0 = 100 W, a2 = 1e-6 /W (a2 P^2 = 400 W):
    a1 = +0.05: motoring loss 100 + 1000 + 400 = 1500 W (20 / 21.5 = 93.0 %), generating
    100 - 1000 + 400 = -500 W ((20 + 0.5) / 20 = 102.5 %): generating ahead, suspicious;
    a1 = -0.05: motoring -500 W (20 / 19.5 = 102.6 %), generating 1500 W (18.5 / 20 = 92.5 %):
    the linear term overcounts the generating loss, no asymmetry warning (its negative
    motoring loss is the negative-loss warning's). Before: both warned "generating losses are
    undercounted by 2 a1 |P|"."""
    for a1, gen, mot in ((0.05, 20.5 / 20, 20 / 21.5), (-0.05, 18.5 / 20, 20 / 19.5)):
        assert quadrant_efficiency(np.array([-20e3, 20e3]), 100.0, a1, 1e-6) == pytest.approx(
            [gen, mot]
        )
    _, warns = check_losses(_motor_problem(0.05))
    assert any("credits a1 |P| as a gain when generating, 10.0 points" in w for w in warns)
    figs, warns = check_losses(_motor_problem(-0.05))
    assert figs["motor"]["generating_minus_motoring_at_equal_power"][1] == pytest.approx(
        18.5 / 20 - 20 / 19.5
    )
    assert not any("linear term" in w or "quadrants" in w for w in warns), warns
    assert any("goes negative" in w for w in warns)  # at +25 kW: 100 - 1250 + 625 = -525 W


@pytest.fixture(scope="module")
def series_min_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp("records")
    dp = _run(SERIES_MIN, out / "dp", "method=dp", "solver.soc_points=41")
    both = _run(SERIES_MIN, out / "both", "method=convex+dp", "solver.soc_points=41")
    return out, dp[0], both[0]


def test_dp_record_carries_the_loss_check(series_min_runs):
    """series_min's motor: c0 = 0.5 kW, c1 = 0.05, c2 = 0.001 /kW: the vertex -c1 / (2 c2) =
    -25 kW, loss there 0.5 - 1.25 + 0.625 = -0.125 kW. The DP record flags it as the convex's
    does, with the same figures (one check of the model); its cycle efficiency is its own."""
    _, dp, both = series_min_runs
    assert dp["method"] == "dp" and dp["status"] == "optimal"
    assert any("goes negative (-0.125 kW at -25 kW" in w for w in dp["warnings"]), dp["warnings"]
    lc_dp, lc_cx = dp["loss_check"], both["loss_check"]
    ce = lc_dp["motor"].pop("cycle_efficiency")
    lc_cx["motor"].pop("cycle_efficiency")
    assert lc_dp == lc_cx
    assert 0 < ce["motoring"] < 1 and 0 < ce["generating"]
    assert set(both["warnings"]) <= set(dp["warnings"])


# ---- 3. convex+dp saves the DP's trajectory ----------------------------------------------------


def test_convex_dp_saves_the_dp_trajectory(series_min_runs):
    out, _dp, both = series_min_runs
    tr = _csv(out / "both" / both["trajectory_file"])
    check = both["dp_check"]
    cols = check["trajectory_columns"]
    assert cols == [c for c in tr if c.startswith("dp_")]
    assert {"dp_soc_battery", "dp_P_fuel_kw", "dp_P_engine_elec_kw", "dp_engine_on"} <= set(cols)
    assert "dp_time_s" not in tr and "dp_speed_mps" not in tr  # the same cycle's
    # the DP's own trajectory: it starts at the check's initial SOC (to the CSV's 10 digits)
    assert tr["dp_soc_battery"][0] == pytest.approx(check["initial_soc_battery"], abs=1e-9)
    # its fuel over the cycle is the check's: sum P dt in the same ratio as the fuel per 100 km
    dt = np.append(np.diff(tr["time_s"]), 1.0)  # NEDC: 1 s steps
    ratio = (dt @ tr["dp_P_fuel_kw"]) / (dt @ tr["P_fuel_kw"])
    assert ratio == pytest.approx(check["fuel_l_per_100km"] / both["fuel_l_per_100km"], rel=1e-9)


# ---- 4. the exact replay -----------------------------------------------------------------------


def test_exact_replay_of_a_constant_power_step_by_hand():
    """A supercapacitor cell (u0 = 0, 2000 F, 0.35 mOhm) at 600 W for 1 s from 0.75 x 5400 C.
    At constant p the current obeys p = u i - R i^2 with du/dt = -i / C, so
    dt = -C (R / i - p / i^3) di: t = -C [R ln(i1 / i0) + p / 2 (1 / i1^2 - 1 / i0^2)] holds
    between any two instants; and u1 = p / i1 + R i1 gives the charge at the end."""
    from hevstudy.physics.buffers import replay_constant_power

    C, R, p = 2000.0, 0.35e-3, 600.0
    q0 = 0.75 * 5400.0
    u0 = q0 / C
    i0 = (u0 - math.sqrt(u0 * u0 - 4 * R * p)) / (2 * R)
    rp = replay_constant_power(q0, [p], [1.0], u0_v=0.0, capacitance_f=C, resistance_ohm=R)
    i1 = float(rp["current_max_a"][0])  # discharging: the current rises as the OCV falls
    assert float(rp["current_min_a"][0]) == pytest.approx(i0, rel=1e-12)
    t = -C * (R * math.log(i1 / i0) + p / 2 * (1 / i1**2 - 1 / i0**2))
    assert t == pytest.approx(1.0, rel=1e-9)
    assert float(rp["charge_c"][1]) == pytest.approx(C * (p / i1 + R * i1), rel=1e-9)
    assert i1 > i0 * 1.05  # the OCV moves 7 % (296 A x 1 s / (2000 F x 2.025 V))


def _independent_peak_current(tr: dict, name: str, n_cells: float, cell: dict) -> float:
    """The largest cell current over the route at the record's terminal powers held constant
    per step, by the test's own integrator (RK2, 200 sub-steps; E = u0 q + q^2 / 2C)."""
    C, u0, R = cell["capacitance_f"], cell["u0_v"], cell["resistance_ohm"]
    E = tr[f"E_{name}_kwh"] * 3.6e6 / n_cells
    pt = tr[f"P_{name}_terminal_kw"] * 1e3 / n_cells
    dt = np.diff(tr["time_s"])
    q = (math.sqrt(u0**2 + 2 * E[0] / C) - u0) * C

    def cur(q: float, p: float) -> float:
        u = u0 + q / C
        return 2 * p / (u + math.sqrt(u * u - 4 * R * p))

    peak = -math.inf
    for k in range(dt.size):
        h = dt[k] / 200
        for _ in range(200):
            peak = max(peak, cur(q, pt[k]))
            q -= h * cur(q - 0.5 * h * cur(q, pt[k]), pt[k])
        peak = max(peak, cur(q, pt[k]))
    return peak


def test_convex_answer_at_a_current_limit_is_replayed_and_warned(tmp_path: Path):
    """The reduced bus charged 120 s before the route with the supercapacitor's discharge
    current limited to 150 A: the convex rides that limit with the current taken at a step's
    mid-point energy; held at constant power over the 1 s step the cell's current rises above
    it (its OCV moves by i dt / (C u), about 4 % at 150 A from 1.8 V, the current by about half
    of that). The model's own check passes; the exact replay says otherwise, and the record
    warns. Before: no replay, no warning."""
    data = _reduced("convex")
    data["charging"].update({"mode": "before_route", "duration_s": 120})
    data["components"]["charger"].update({"scale": {"min": 0.05, "max": 1.5}})
    data["components"]["charger"]["cost_eur_per_kw"] = 50
    data["components"]["supercapacitor"]["max_discharge_current_a"] = 150
    data["sweep"] = {}
    out = tmp_path / "o"
    (rec,) = _run(_write(tmp_path, data, "bus.yaml"), out)
    fw = rec["forward_simulation"]
    assert fw["ok"]  # the model's check, at its own mid-point convention
    ex = fw["exact_replay"]
    sc = ex["buffers"]["supercapacitor"]
    assert not ex["ok"]
    assert ex["worst_limit"].startswith("supercapacitor cell current")
    assert sc["max_current_a"] > 150 * (1 + 1e-3)
    assert sc["steps_over_current_limit"] >= 1
    # the replay is the cell's: the test's own integration of the record's powers agrees
    tr = _csv(out / rec["trajectory_file"])
    n_cells = rec["sizes"]["supercapacitor"]["scale"] * 200
    cell = data["components"]["supercapacitor"]["cell"]
    cell = {**cell, "capacitance_f": float(cell["capacitance_f"])}
    peak = _independent_peak_current(
        {k: v[:-1] if k != "time_s" else v for k, v in tr.items()}, "supercapacitor", n_cells, cell
    )
    assert sc["max_current_a"] == pytest.approx(peak, rel=1e-4)
    warns = [w for w in rec["warnings"] if w.startswith("exact replay")]
    assert len(warns) == 1 and "supercapacitor cell current" in warns[0], rec["warnings"]
    assert f"{sc['max_current_a']:.1f} A" in warns[0]


def test_the_one_long_charge_bus_draws_428_a_in_the_exact_cell(tmp_path: Path):
    """The shipped bus, one long charge: 427.6 A from the 400 A supercapacitor at t = 1819 s
    (six steps over the limit), and the SOC ends 0.0015 below its 0.5 floor (measured
    2026-12-25 with `hevstudy run`; the model's own check says 400 A and 0.5: the limit holds
    at a step's mid-point energy, and the OCV of this supercapacitor moves by up to 14 % over
    a step at its limit, so the current at one end is up to about 7 % above, docs/convex.md).

    Before 2026-12-25 (seventh session) this test said 402.2 A and one step: that record came
    from the restricted current-limit rows of ``convex.limits``, whose answer passed the check
    while standing 6.2e-4 above the optimum with every cone (17.1402 against 17.1295
    EUR/100 km); a model with several buffers now keeps every cone (``limits.keep_cone``).
    With the signed motor c1 shipped before issue 23: 421.7 A at the same step.

    At the threshold the shipped search picks for this scenario, 1000 kW ("never on"): the
    same program as the search's, in 2 s of CPU instead of 17."""
    (rec,) = _run(
        BUS, tmp_path / "o", "solver.engine_on_thresholds_kw=[1000]", only="one-long-charge"
    )
    assert rec["name"] == "one-long-charge"
    ex = rec["forward_simulation"]["exact_replay"]
    sc = ex["buffers"]["supercapacitor"]
    assert sc["max_current_a"] == pytest.approx(427.6, abs=0.05)
    assert sc["steps_over_current_limit"] == 6
    assert sc["soc_min"] == pytest.approx(0.49855, abs=5e-6)
    assert rec["costs_eur_per_100km"]["total"] == pytest.approx(17.1295, abs=5e-5)
    assert not ex["ok"] and ex["worst_limit"] == "supercapacitor cell current at t = 1819 s"
    assert rec["forward_simulation"]["ok"] and rec["status"] == "optimal"
    assert any(w.startswith("exact replay") for w in rec["warnings"])
