"""``method: convex+dp`` and ``method: dp`` on studies written for the convex method (issue 11).

The gap's sign is the check: on the same model the DP frees the convex's heuristic engine
schedule and gears, so it can only be cheaper, up to its grid error (0.5 % allowed).
"""

from __future__ import annotations

import dataclasses
import json

import pytest
from conftest import ROOT

from hevstudy.errors import ConfigError
from hevstudy.planner.crosscheck import DEAREST_DP, dp_check, fixed_design
from hevstudy.results.solution import Solution
from hevstudy.schemas.load import load_study

PHEV = ROOT / "configs" / "phev_parallel.yaml"


def _sol(op: float, status: str = "optimal", **extra) -> Solution:
    return Solution(
        method="x",
        status=status,
        costs_eur_per_100km={"operational": op},
        fuel_l_per_100km=1.0,
        extra=extra,
    )


def test_gap_sign_and_flag():
    # hand values: convex 10.0, DP 9.0 -> gap 0.1, not flagged; DP 10.06 -> -0.6 %, flagged
    ok = dp_check(_sol(10.0), _sol(9.0, final_soc_battery=0.5), ["battery"])
    assert ok["relative_gap"] == pytest.approx(0.1) and not ok["flagged"]
    assert ok["final_soc_battery"] == 0.5
    at = dp_check(_sol(10.0), _sol(10.0 * (1 + DEAREST_DP * 0.99)), [])
    assert not at["flagged"]
    bad = dp_check(_sol(10.0), _sol(10.06), [])
    assert bad["flagged"] and "0.60%" in bad["flag"]
    failed = dp_check(_sol(10.0), _sol(0.0, status="infeasible"), [])
    assert failed["flagged"] and failed["relative_gap"] is None
    # a DP that burns more fuel than the convex says so, with both figures and its starts
    thirsty = dataclasses.replace(_sol(10.06, engine_starts=1), fuel_l_per_100km=1.454)
    burn = dp_check(_sol(10.0), thirsty, [])
    assert "burns 1.45 l/100 km against the convex's 1, 1 engine start(s)" in burn["flag"]
    assert "burns" not in bad["flag"]


def test_fixed_design_takes_the_convex_sizes_and_initial_soc():
    study = load_study(PHEV)
    sol = Solution(
        method="convex",
        status="optimal",
        sizes={
            "battery": {"scale": 2.05},
            "motor": {"scale": 0.62},
            "engine": {"scale": 1.04},
            "charger": {"scale": 1.0},
        },
        extra={"initial_soc_battery": 0.8000001},
    )
    fixed = fixed_design(study, sol)
    assert fixed.method == "dp"
    assert fixed.components["battery"].scale == 2.05
    assert fixed.components["motor"].scale == 0.62
    assert fixed.components["battery"].soc_initial == 0.8  # clipped into the window
    assert fixed.components["gearbox"].ratios == study.components["gearbox"].ratios


def test_dp_on_free_sizes_is_bad_input_naming_every_free_field(cli, tmp_path):
    code, out, err = cli("validate", str(PHEV), "--set", "method=dp")
    assert code == 2, (out, err)
    text = out + err
    for field in ("components.engine.scale", "components.motor.scale", "components.battery.scale"):
        assert field in text
    assert "Traceback" not in text


def test_convex_dp_refuses_a_paper_formulation(tmp_path):
    # the P2 report's formulation of its own was removed (issue 25): its study runs on the
    # parallel formulation built from the model, which convex+dp uses; the name is refused
    with pytest.raises(ConfigError, match="the p2 formulation was removed.*formulation: parallel"):
        load_study(PHEV, ["method=convex+dp", "solver.formulation=p2"])


SERIES = ROOT / "configs" / "series_phev.yaml"
#: the convex optimum of configs/series_phev.yaml (its comments), rounded up so the motor can
#: still follow WLTC 3b's peak at 1566 s
FIXED = [
    "components.motor.scale=1.19",
    "components.egu.scale=0.676",
    "components.battery.scale=1.758",
    # the threshold the shipped search ([10, 15, 20, 1000] kW, refined) picks on this design:
    # 15.1 kW after 10 solves, operational 3.184044532029531 EUR/100 km both ways (measured
    # 2026-12-24): the same convex answer in one solve; the DP job ignores the threshold
    "solver.engine_on_thresholds_kw=[15.1]",
]


def test_a_convex_series_study_solves_by_dp_once_its_sizes_are_fixed(cli, tmp_path):
    # issue 11, done when 1: written for the convex method (affine cell, quadratic losses), the
    # same study with its sizes fixed runs with both methods in one sweep; the DP's operational
    # cost lies within [-20 %, +0.5 %] of the convex one on the same design
    out = tmp_path / "out"
    sets = [a for s in FIXED for a in ("--set", s)]
    code, _, err = cli(
        "run",
        SERIES,
        "--out",
        out,
        "-q",
        "-j",
        "1",
        *sets,
        "--set",
        "sweep={methods: [convex, dp]}",
    )
    assert code == 0, err
    jobs = {j["method"]: j for j in json.loads((out / "results.json").read_text())["jobs"]}
    c = jobs["convex"]["costs_eur_per_100km"]["operational"]
    d = jobs["dp"]["costs_eur_per_100km"]["operational"]
    assert -0.20 <= (d - c) / c <= 0.005, (c, d)
    assert jobs["dp"]["sizes"]["battery"]["energy_kwh"] == pytest.approx(
        jobs["convex"]["sizes"]["battery"]["energy_kwh"]
    )
    code, text, _ = cli("report", out, "--format", "md")
    assert code == 0 and "Convex against DP on the same design" in text


def test_convex_dp_on_the_phev_gives_a_dp_no_dearer_than_the_convex(cli, tmp_path):
    # issue 11, done when 2, on one WLTC 3b trip and an hour's charge (the whole day is the
    # benchmark's phev case and docs/dp.md: gap +1.7 %): the DP frees the convex's threshold
    # schedule and shift rule on the same model, so it is no dearer than the convex + 0.5 %
    out = tmp_path / "out"
    code, _, err = cli(
        "run",
        PHEV,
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
        # 2026-12-24): the same convex design for the DP to check, in one solve
        "solver.engine_on_thresholds_kw=[18.1]",
    )
    assert code == 0, err
    rec = json.loads((out / "results.json").read_text())["jobs"][0]
    chk = rec["dp_check"]
    assert rec["method"] == "convex+dp" and chk["status"] == "optimal" and not chk["flagged"]
    c_op = rec["costs_eur_per_100km"]["operational"]
    assert chk["costs_eur_per_100km"]["operational"] <= c_op * (1 + DEAREST_DP)
    assert chk["relative_gap"] == pytest.approx(
        (c_op - chk["costs_eur_per_100km"]["operational"]) / c_op
    )
    # the DP starts where the convex starts and ends at or above it
    assert chk["initial_soc_battery"] == pytest.approx(rec["initial_soc_battery"], abs=1e-9)
    assert chk["final_soc_battery"] >= chk["initial_soc_battery"] - 1e-9
    code, text, _ = cli("report", out, "--format", "json")
    assert code == 0 and "Convex against DP on the same design" in text
