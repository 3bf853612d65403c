"""``method: alternate``: convex sizing and DP engine schedule in turn (issue 15, "engine on/off
beyond the threshold heuristic").

What must hold whatever the case: a convex solve on a given schedule is the threshold search's
answer when the schedule is the threshold search's own (the limiting case); the alternation
never ends dearer than the threshold search, and each adopted round is cheaper than the last.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import ROOT

from hevstudy.convex.from_study import solve_convex_study
from hevstudy.errors import ConfigError
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.schedule import schedule_on_intervals
from hevstudy.schemas.load import load_study

SERIES = ROOT / "configs" / "series_phev.yaml"
PHEV = ROOT / "configs" / "phev_parallel.yaml"
#: one WLTC 3b trip and an hour's charge: the shipped day in a few seconds per solve
SHORT = [
    "cycle.repeat=1",
    "cycle.parking=[{at_s: 1800, duration_s: 3600, charging: true, dt_s: 600}]",
    "solver.engine_on_thresholds_kw=[10, 20]",
]
#: SHORT at the one threshold its search picks (13.8 kW, after 7 solves: the scan's 10 and 20 kW
#: and 5 refinements; measured 2026-12-24): the same best schedule, and so the same convex
#: program and the same round 0 of an alternation (total 7.112737796771735 EUR/100 km both
#: ways), in one solve instead of seven. What the tests below check holds for any schedule the
#: search returns, not for how it found it.
SHORT_AT_BEST = [*SHORT[:-1], "solver.engine_on_thresholds_kw=[13.8]"]


def test_a_record_column_on_merged_intervals_takes_each_interval_start():
    # hand case: rows every second, intervals merged over [1, 3) and [3, 5)
    traj = {"time_s": np.arange(6.0), "engine_on": np.array([0, 1, 1, 0, 0, 1.0])}
    got = schedule_on_intervals(traj, np.array([0.0, 1.0, 3.0, 5.0]), "engine_on")
    assert got.tolist() == [0.0, 1.0, 0.0, 1.0]


def test_convex_on_its_own_threshold_schedule_gives_the_threshold_answer():
    # the limiting case: the schedule the threshold search chose, given back as a schedule,
    # is the same convex program (to the solver's tolerance)
    study = load_study(SERIES, SHORT_AT_BEST)
    cycle = mission_cycle(study, SERIES.parent)
    searched = solve_convex_study(study, cycle)
    assert searched.ok
    on = schedule_on_intervals(searched.trajectories, cycle.time_s[:-1], "engine_on") > 0.5
    given = solve_convex_study(study, cycle, engine_on=on)
    assert given.ok
    a = searched.costs_eur_per_100km["total"]
    b = given.costs_eur_per_100km["total"]
    assert b == pytest.approx(a, rel=1e-6)


def _check_rounds(rec: dict) -> dict:
    alt = rec["alternation"]
    rounds = alt["rounds"]
    assert rounds[0]["schedule"] == "threshold search" and len(rounds) >= 2
    best = rounds[0]["total_eur_per_100km"]
    for r in rounds[1:]:
        if r.get("gain", 0) > 0:  # an adopted round is cheaper than the best before it
            assert r["total_eur_per_100km"] < best
            best = r["total_eur_per_100km"]
    # the answer is the cheapest round, never dearer than the threshold search
    assert rec["costs_eur_per_100km"]["total"] == pytest.approx(best, rel=1e-12)
    assert alt["total_eur_per_100km"] <= alt["threshold_search_total_eur_per_100km"]
    assert alt["relative_gain"] >= 0 and alt["stop"]
    chk = rec["dp_check"]
    assert chk["status"] == "optimal"
    return alt


def test_alternation_on_a_series_car_never_raises_the_cost(cli, tmp_path):
    out = tmp_path / "out"
    sets = [a for s in ["method=alternate", *SHORT_AT_BEST] for a in ("--set", s)]
    code, _, err = cli("run", SERIES, "--out", out, "-q", "-j", "1", *sets)
    assert code == 0, err
    rec = json.loads((out / "results.json").read_text())["jobs"][0]
    assert rec["method"] == "alternate"
    _check_rounds(rec)
    # The EGU prices a start (start_penalty_g 0.56 g, configs/series_phev.yaml) in the DP and
    # not in the convex: the DP buys fewer starts with fuel (measured 2026-12-25: 21 against
    # the convex schedule's 48, operational cost +0.74 %), so its operational cost alone is
    # above the convex's by more than crosscheck.DEAREST_DP (0.5 %) and the check is flagged.
    # With every start priced at 0.56 g on both sides (0.56 g / 745 g/L x 1.6 EUR/L = 0.0012
    # EUR a start, over the record's distance) the DP is the cheaper schedule (measured -3.3 %),
    # so the flag is the unpriced starts, not the grid.
    from hevstudy.planner.crosscheck import DEAREST_DP

    chk = rec["dp_check"]
    assert chk["engine_starts"] < rec["engine_starts"]
    assert chk["flagged"] and chk["relative_gap"] < -DEAREST_DP
    eur_per_start_per_100km = 0.56 / 745.0 * 1.6 / (rec["distance_m"] / 1e5)
    dp_priced = chk["costs_eur_per_100km"]["operational"] + (
        chk["engine_starts"] * eur_per_start_per_100km
    )
    cvx_priced = rec["costs_eur_per_100km"]["operational"] + (
        rec["engine_starts"] * eur_per_start_per_100km
    )
    assert dp_priced <= cvx_priced * (1 + DEAREST_DP)


@pytest.mark.slow  # about 12 s: the parallel DP twice
def test_alternation_on_a_parallel_car_takes_the_dp_gears(cli, tmp_path):
    out = tmp_path / "out"
    # [15, 20] kW searched picks 18.1 kW (5 solves, total 8.188050975639376 EUR/100 km,
    # measured 2026-12-24): round 0 at that one threshold is the same program in one solve
    sets = [a for s in ["method=alternate", *SHORT] for a in ("--set", s)]
    sets += ["--set", "solver.engine_on_thresholds_kw=[18.1]"]
    code, _, err = cli("run", PHEV, "--out", out, "-q", "-j", "1", *sets)
    assert code == 0, err
    rec = json.loads((out / "results.json").read_text())["jobs"][0]
    alt = _check_rounds(rec)
    assert not rec["dp_check"]["flagged"]
    assert "dp_gear_shifts" in alt["rounds"][0]


def test_alternate_refuses_a_paper_formulation_and_bad_options():
    # the P2 report's formulation of its own was removed (issue 25): its study runs on the
    # parallel formulation built from the model, which alternate uses; the name is refused
    with pytest.raises(ConfigError, match="the p2 formulation was removed.*formulation: parallel"):
        load_study(PHEV, ["method=alternate", "solver.formulation=p2"])
    with pytest.raises(ConfigError, match="alternate_max_rounds"):
        load_study(PHEV, ["method=alternate", "solver.options={alternate_max_rounds: 0}"])
    # an alternation option is not a convex option
    with pytest.raises(ConfigError, match="unknown option"):
        load_study(PHEV, ["solver.options={alternate_rel_tol: 0.01}"])
