"""Switching costs, what issue 25 item 1 left (tests/test_switching.py has the rest): the work
bound of the DPs with least on/off times counts the counter modes the solver builds, and a
study with ``cycles:`` carries the starts, shifts and engine-on time of its year.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.dp.from_study import dp_grid, prepare
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.schemas.load import load_study

ROOT = Path(__file__).resolve().parent.parent
CONFIGS = ROOT / "configs"
#: the series plug-in car at the convex method's sizes (tests/test_dp_series_model.py), one
#: NEDC at 1 s steps without parking: 1179 stages of 1 s (1180 samples, 0 to 1179 s)
SERIES_SHORT = [
    "method=dp",
    "components.motor.scale=1.19",
    "components.egu.scale=0.68",
    "components.battery.scale=1.76",
    "cycle.name=nedc",
    "cycle.repeat=1",
    "cycle.parking=[]",
    "solver.soc_points=21",
    "solver.control_points=5",
]


def _built_modes(prepared) -> int:
    """The modes of the problem the DP solves, read from what ``prepare`` built (the
    one-state series DP, the two-buffer DP and the two-state DPs each hold a ``problem``;
    the parallel DP a ``Built`` with its ``problem``)."""
    return int(prepared.problem.modes.n)


# (file, overrides, modes by hand): on 1 s stages a least time of T s is T counter levels of
# its engine state and no least time one level (dp.engine.hold_stages), so off + on levels
CASES = {
    # the shipped 0.56 g start penalty and 5 s on, 3 s off: 5 on levels + 3 off levels
    "series, penalty and both times": (
        "series_phev.yaml",
        ["components.egu.min_on_s=5", "components.egu.min_off_s=3"],
        8,
    ),
    # no start penalty, 4 s on: the engine state is still a mode; 4 on levels + 1 off
    "series, least on-time only": (
        "series_phev.yaml",
        ["components.egu.start_penalty_g=0", "components.egu.min_on_s=4"],
        5,
    ),
    # the two-state DP (SOC x pack temperature) takes series.from_problem's modes: 3 + 2
    "thermal series": (
        "series_phev_thermal.yaml",
        [
            "components.egu.min_on_s=3",
            "components.egu.min_off_s=2",
            "solver.options={temperature_points: 4, brake_points: 5}",
        ],
        5,
    ),
    # the two-state DP (SOC x catalyst temperature, configs/cold_start.yaml at its own sizes)
    # takes them too: 2 on + 4 off levels
    "catalyst series": (
        "cold_start.yaml",
        [
            "components.egu.min_on_s=2",
            "components.egu.min_off_s=4",
            "solver.options={brake_points: 5, catalyst_temperature_points: 5}",
        ],
        6,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_work_bound_counts_the_counter_modes_the_dp_builds(case):
    file, extra, by_hand = CASES[case]
    sizes = [] if file == "cold_start.yaml" else SERIES_SHORT[1:4]
    short = [o for o in SERIES_SHORT if o not in SERIES_SHORT[1:4]]
    study = load_study(CONFIGS / file, [*short, *sizes, *extra])
    cycle = mission_cycle(study, CONFIGS)
    g = dp_grid(study, cycle)
    assert g.n_modes == by_hand
    assert _built_modes(prepare(study, cycle)) == by_hand


def test_the_two_buffer_bound_counts_the_counter_modes():
    # the city bus's two-buffer DP (battery and supercapacitor at scale 1, the route at 1 s):
    # the EGU's 0 g start penalty and 4 s on, 2 s off, so 4 + 2 counter levels
    study = load_study(
        CONFIGS / "city_bus_buffers.yaml",
        [
            "method=dp",
            "components.battery.scale=1.0",
            "components.supercapacitor.scale=1.0",
            "components.egu.min_on_s=4",
            "components.egu.min_off_s=2",
            "solver.options={buffer_soc_points: [5, 5], source_points: 3, split_points: 3, "
            "brake_points: 2}",
        ],
    )
    cycle = mission_cycle(study, CONFIGS)
    g = dp_grid(study, cycle)
    assert g.n_modes == 6
    assert _built_modes(prepare(study, cycle)) == 6


def test_the_parallel_bound_counts_the_counter_modes():
    # a guard beside the series cases (the parallel count, parallel_dp_grid, was already
    # exact). The parallel mission's NEDC has steps of 2/3 s (samples added where the speed
    # crosses a shift speed), and the counter counts stages of the shortest step
    # (dp.engine.hold_stages): ceil(5 / (2/3)) = 8 on and ceil(3 / (2/3)) = 5 off levels per
    # gear, x 6 gears (configs/phev_parallel.yaml) = 78 modes
    study = load_study(
        CONFIGS / "phev_parallel.yaml",
        [
            "method=dp",
            "components.motor.scale=0.566",  # tests/test_dp_parallel_model.py's sizes
            "components.engine.scale=1.099",
            "components.battery.scale=1.871",
            "cycle.name=nedc",
            "cycle.repeat=1",
            "cycle.parking=[]",
            "solver.soc_points=11",
            "solver.control_points=5",
            "components.engine.min_on_s=5",
            "components.engine.min_off_s=3",
        ],
    )
    cycle = mission_cycle(study, CONFIGS)
    assert float(np.min(np.diff(cycle.time_s))) == pytest.approx(2 / 3, rel=1e-9)
    assert dp_grid(study, cycle).n_modes == 78
    assert _built_modes(prepare(study, cycle)) == 78


def test_validate_refuses_a_grid_whose_counter_modes_exceed_the_limit(cli):
    # 1179 stages x 21 SOC points x (5 controls + 20 friction-brake columns,
    # series.STUDY_OPTIONS) x 8 modes (5 s on, 3 s off: above) = 4.952e6 points; a limit of
    # 4e6 lets the 2 modes the bound counted before through (1.238e6) and must stop the 8
    sets = [*SERIES_SHORT, "components.egu.min_on_s=5", "components.egu.min_off_s=3"]
    study = load_study(CONFIGS / "series_phev.yaml", sets)
    g = dp_grid(study, mission_cycle(study, CONFIGS))
    assert (g.n_stages, g.n_soc, g.n_u, g.n_modes) == (1179, 21, 25, 8)
    args = [a for s in [*sets, "limits.dp_grid_points=4e6"] for a in ("--set", s)]
    code, out, err = cli("validate", CONFIGS / "series_phev.yaml", *args)
    assert code == 2, out + err
    assert "dp_grid_points" in out + err and "8 modes" in out + err
    # and at the default limit it validates
    code, out, err = cli("validate", CONFIGS / "series_phev.yaml", *args[:-2])
    assert code == 0, out + err


# --------------------------------------------------------------------------------------------
# cycles: the year's starts, shifts and engine-on time
# --------------------------------------------------------------------------------------------


def _per_100km(rec: dict, key: str) -> float:
    """The weighted sum of each cycle's count per 100 km of its own distance, read from the
    record's ``cycles`` entries: the convention of the fuel, the weights being shares of the
    yearly distance (powertrain/multicycle.py)."""
    return sum(c["weight"] * c[key] / c["distance_m"] * 1e5 for c in rec["cycles"])


def _run(cli, tmp_path, data: dict) -> dict:
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(data, sort_keys=False))
    code, _out, err = cli("run", study, "-o", tmp_path / "out", "-j", "1", "-q")
    assert code == 0, err
    return json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]


def _check_counts(rec: dict, keys: tuple[str, ...]) -> None:
    assert len(rec["cycles"]) == 2
    for key in keys:
        # each cycle's count stays in its entry (a count on that cycle's distance) ...
        assert all(isinstance(c[key], (int, float)) for c in rec["cycles"])
        assert key not in rec
        # ... and the record carries the year's rate, weighted as the fuel is
        assert rec[f"{key}_per_100km"] == pytest.approx(_per_100km(rec, key), rel=1e-12)
    assert rec["engine_starts_per_100km"] > 0 and rec["engine_on_time_s_per_100km"] > 0


def test_dp_over_cycles_carries_the_years_starts_and_engine_on_time(cli, tmp_path):
    # tests/data/studies/series_min.yaml on JN1015 (3 s steps, weight 0.6) and HWFET (5 s,
    # 0.4) at its fixed sizes by the series DP; a series car has no gears, so no shift count
    data = yaml.safe_load((ROOT / "tests/data/studies/series_cycles_min.yaml").read_text())
    data.pop("sweep")
    data["method"] = "dp"
    data["solver"] = {"soc_points": 41, "control_points": 11}
    rec = _run(cli, tmp_path, data)
    assert rec["method"] == "dp" and rec["status"] == "optimal"
    _check_counts(rec, ("engine_starts", "engine_on_time_s"))
    assert "gear_shifts_per_100km" not in rec


def test_ecms_over_cycles_carries_the_years_starts_and_engine_on_time(cli, tmp_path):
    # configs/series_phev_ecms.yaml's controller at a given factor on JN1015 (weight 0.7) and
    # WLTC class 1 (0.3), as tests/test_ecms_cycles.py
    data = yaml.safe_load((CONFIGS / "series_phev_ecms.yaml").read_text())
    data.pop("cycle")
    data["cycles"] = [{"name": "jn1015", "weight": 0.7}, {"name": "wltc_class1", "weight": 0.3}]
    data["solver"]["ecms"].update({"equivalence": 3.0, "compare_dp": False, "test_cycles": []})
    rec = _run(cli, tmp_path, data)
    assert rec["method"] == "ecms" and rec["status"] == "optimal"
    _check_counts(rec, ("engine_starts", "engine_on_time_s"))


@pytest.mark.slow  # about 35 s wall on the shared machine: the parallel DP on two cycles
def test_parallel_dp_over_cycles_carries_the_years_shifts(cli, tmp_path):
    # configs/phev_parallel.yaml at tests/test_dp_parallel_model.py's sizes on HWFET (weight
    # 0.6) and WLTC class 1 (0.4), a coarse grid: the gear shifts too (measured 50 and 164)
    data = yaml.safe_load((CONFIGS / "phev_parallel.yaml").read_text())
    data.pop("cycle")
    data.pop("sweep", None)
    data["method"] = "dp"
    for name, scale in (("motor", 0.566), ("engine", 1.099), ("battery", 1.871)):
        data["components"][name]["scale"] = scale
    data["cycles"] = [{"name": "hwfet", "weight": 0.6}, {"name": "wltc_class1", "weight": 0.4}]
    data["solver"] = {"soc_points": 21, "control_points": 5}
    rec = _run(cli, tmp_path, data)
    assert rec["method"] == "dp" and rec["status"] == "optimal"
    _check_counts(rec, ("engine_starts", "gear_shifts", "engine_on_time_s"))
