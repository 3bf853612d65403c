"""``cycles:``: one design over several weighted cycles (issue 13, "Several cycles at once").

The case is configs/series_phev.yaml made small: JN1015 at 3 s steps (221 intervals), no
parking (so no charging), the battery's end SOC free, one engine-on threshold (3 kW). Each
convex solve takes about 0.5 s once the solver is loaded; the DP cases fix the sizes and use a
31-point SOC grid.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
import yaml

from hevstudy.errors import ConfigError
from hevstudy.planner.execute import solve_job
from hevstudy.planner.jobs import expand
from hevstudy.planner.preflight import preflight
from hevstudy.schemas.load import build_study, load_study_data

SERIES = Path(__file__).resolve().parent.parent / "configs" / "series_phev.yaml"
CASE = [
    "solver.engine_on_thresholds_kw=[3]",
    "cycle.name=JN1015",
    "cycle.dt_s=3",
    "cycle.repeat=1",
    "cycle.parking=[]",
    "components.battery.soc_initial=null",
]
#: the second cycle of the two-cycle cases: HWFET at 5 s steps (153 intervals)
HIGHWAY = {"name": "HWFET", "dt_s": 5}
DP_CASE = [
    "method=dp",
    "components.battery.soc_initial=0.6",
    "components.motor.scale=1.2",
    "components.egu.scale=0.7",
    "components.battery.scale=1.0",
    "solver.soc_points=31",
    "solver.control_points=11",
]


def _data(*extra: str) -> dict:
    return load_study_data(SERIES, [*CASE, *extra])


def _with_cycles(data: dict, *weighted: tuple[dict, float]) -> dict:
    out = copy.deepcopy(data)
    out.pop("cycle")
    out["cycles"] = [dict(spec, weight=w) for spec, w in weighted]
    return out


def _solve(data: dict):
    (job,) = expand(data, file=str(SERIES), base_dir=SERIES.parent)
    return solve_job(job, file=str(SERIES))


def _jn(data: dict) -> dict:
    return copy.deepcopy(data["cycle"])


@pytest.fixture(scope="module")
def single():
    sol = _solve(_data())
    assert sol.status == "optimal", sol.message
    return sol


def _same_design(a, b, rel: float) -> None:
    for key in ("operational", "component", "total"):
        assert a.costs_eur_per_100km[key] == pytest.approx(b.costs_eur_per_100km[key], rel=rel)
    assert a.fuel_l_per_100km == pytest.approx(b.fuel_l_per_100km, rel=rel)
    for name, size in b.sizes.items():
        assert a.sizes[name]["scale"] == pytest.approx(size["scale"], rel=rel, abs=rel), name


# --- the study file ------------------------------------------------------------------------


def test_weights_must_sum_to_one():
    data = _data()
    bad = _with_cycles(data, (_jn(data), 0.5), (HIGHWAY, 0.4))
    with pytest.raises(ConfigError) as exc:
        build_study(bad)
    assert exc.value.path == "cycles"
    assert "sum to 1" in exc.value.detail
    # within 1e-9 is a sum of 1 (shares written with rounding)
    build_study(_with_cycles(data, (_jn(data), 0.3), (HIGHWAY, 0.7 + 5e-10)))


def test_exactly_one_of_cycle_and_cycles():
    data = _data()
    both = dict(_with_cycles(data, (_jn(data), 1.0)), cycle=_jn(data))
    with pytest.raises(ConfigError) as exc:
        build_study(both)
    assert exc.value.path == "cycles" and "exactly one" in exc.value.detail
    neither = copy.deepcopy(data)
    neither.pop("cycle")
    with pytest.raises(ConfigError) as exc:
        build_study(neither)
    assert exc.value.path == "cycle"


@pytest.mark.parametrize(
    ("change", "path"),
    [
        (lambda c: c[1].pop("weight"), "cycles[1].weight"),
        (lambda c: c[1].update(weight=-0.5), "cycles[1].weight"),
        (lambda c: c[1].update(label="a/b"), "cycles"),
        (lambda c: c[1].update(repeat=0), "cycles[1].repeat"),
        (lambda c: c[1].update(name=None), "cycles[1]"),
    ],
)
def test_bad_cycles_entries_name_their_field(change, path):
    data = _with_cycles(_data(), (_jn(_data()), 0.5), (dict(HIGHWAY), 0.5))
    change(data["cycles"])
    with pytest.raises(ConfigError) as exc:
        build_study(data)
    assert exc.value.path == path


def test_validate_reports_a_bad_cycle_by_its_path(tmp_path):
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    data = _with_cycles(_data(), (_jn(_data()), 0.5), ({"name": "no_such_cycle"}, 0.5))
    study = tmp_path / "s.yaml"
    study.write_text(yaml.safe_dump(data))
    (job,) = expand(data, file=str(study), base_dir=tmp_path)
    with pytest.raises(ConfigError) as exc:
        preflight([job], file=str(study))
    assert exc.value.path == "cycles[1].name"
    assert guarded(app, ["validate", str(study)]) == 2


def test_sweep_over_a_weight_sets_the_complement():
    data = _with_cycles(_data(), (_jn(_data()), 0.5), (HIGHWAY, 0.5))
    data["sweep"] = {"grid": {"cycles[0].weight": [0.2, 0.9]}}
    jobs = expand(data, file=str(SERIES), base_dir=SERIES.parent)
    got = [[c.weight for c in j.study.cycles] for j in jobs]
    assert got == [pytest.approx([0.2, 0.8]), pytest.approx([0.9, 0.1])]
    # three cycles: the unset two keep their ratio (1 : 3) in what is left
    three = _with_cycles(_data(), (_jn(_data()), 0.2), (HIGHWAY, 0.2), ({"name": "UDDS"}, 0.6))
    three["sweep"] = {"grid": {"cycles[0].weight": [0.6]}}
    (job,) = expand(three, file=str(SERIES), base_dir=SERIES.parent)
    assert [c.weight for c in job.study.cycles] == pytest.approx([0.6, 0.1, 0.3])
    # a weight above 1 leaves nothing to fill: the schema's error, path cycles
    data["sweep"] = {"grid": {"cycles[0].weight": [1.2]}}
    with pytest.raises(ConfigError) as exc:
        expand(data, file=str(SERIES), base_dir=SERIES.parent)
    assert exc.value.path == "cycles[0].weight"


# --- convex ---------------------------------------------------------------------------------


def test_one_cycle_of_weight_one_is_the_single_cycle_answer(single):
    data = _data()
    sol = _solve(_with_cycles(data, (_jn(data), 1.0)))
    assert sol.status == "optimal", sol.message
    # the same program (component cost + 1 x operating cost): equal to the solver's last digits
    _same_design(sol, single, rel=1e-9)
    (entry,) = sol.extra["cycles"]
    assert entry["name"] == "JN1015" and entry["weight"] == 1.0
    assert entry["fuel_l_per_100km"] == pytest.approx(single.fuel_l_per_100km, rel=1e-9)
    assert entry["soc_range_used_battery"] == pytest.approx(
        single.extra["soc_range_used_battery"], abs=1e-9
    )
    sens, ref = (
        sol.extra["sensitivities_eur_per_100km"],
        single.extra["sensitivities_eur_per_100km"],
    )
    assert sens.keys() == ref.keys()
    for k, v in ref.items():
        assert sens[k] == pytest.approx(v, rel=1e-6, abs=1e-12), k


def test_one_cycle_twice_at_half_weight_is_the_single_cycle_answer(single):
    data = _data()
    sol = _solve(_with_cycles(data, (_jn(data), 0.5), (_jn(data), 0.5)))
    assert sol.status == "optimal", sol.message
    # a different program with the same optimum: equal to the solver's tolerance (1e-7 gap)
    _same_design(sol, single, rel=1e-6)
    names = [c["name"] for c in sol.extra["cycles"]]
    assert names == ["JN1015", "JN1015-2"]
    for entry in sol.extra["cycles"]:
        assert entry["fuel_l_per_100km"] == pytest.approx(single.fuel_l_per_100km, rel=1e-6)
    # the shadow prices of the two halves add up to the single cycle's
    sens, ref = (
        sol.extra["sensitivities_eur_per_100km"],
        single.extra["sensitivities_eur_per_100km"],
    )
    for k in ("prices.fuel_eur_per_l", "components.battery.cost_eur_per_kwh"):
        assert sens[k] == pytest.approx(ref[k], rel=1e-5), k


def test_two_cycles_one_design_weighted_record(tmp_path):
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    data = _with_cycles(_data(), (_jn(_data()), 0.3), (HIGHWAY, 0.7))
    study = tmp_path / "two.yaml"
    study.write_text(yaml.safe_dump(data))
    assert guarded(app, ["run", str(study), "--out", str(tmp_path / "o"), "-q", "-j", "1"]) == 0
    (rec,) = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]
    assert rec["status"] == "optimal"
    city, highway = rec["cycles"]
    assert (city["name"], city["weight"], highway["name"], highway["weight"]) == (
        "JN1015",
        0.3,
        "HWFET",
        0.7,
    )
    # totals: the weighted sums of the cycles' own per-100-km figures, the design's cost once
    assert rec["fuel_l_per_100km"] == pytest.approx(
        0.3 * city["fuel_l_per_100km"] + 0.7 * highway["fuel_l_per_100km"], rel=1e-12
    )
    costs = rec["costs_eur_per_100km"]
    op = (
        0.3 * city["operational_cost_eur_per_100km"]
        + 0.7 * highway["operational_cost_eur_per_100km"]
    )
    assert costs["operational"] == pytest.approx(op, rel=1e-12)
    assert costs["total"] == pytest.approx(op + costs["component"], rel=1e-12)
    # the highway burns more fuel per km than the city at this 3 kW threshold (measured: the
    # engine is on nearly all the time there), and each cycle's SOC stays in the window
    assert highway["fuel_l_per_100km"] > city["fuel_l_per_100km"]
    for entry in (city, highway):
        lo, hi = entry["soc_range_used_battery"]
        assert 0.2 - 1e-6 <= lo <= hi <= 0.8 + 1e-6
        assert entry["forward_simulation"]["ok"]
    # one trajectory file per cycle, named with the cycle
    for entry in (city, highway):
        path = tmp_path / "o" / entry["trajectory_file"]
        assert path.name == f"{rec['id']}.{entry['name']}.csv" and path.is_file()
        header = path.read_text().splitlines()[0].split(",")
        assert "soc_battery" in header and "time_s" in header
    assert rec["threshold_kw"] == 3.0 and rec["threshold_shared_by_cycles"]
    assert "components.battery.cost_eur_per_kwh" in rec["sensitivities_eur_per_100km"]
    from hevstudy.report.tables import cycles_table

    table = cycles_table([rec])
    assert table is not None
    assert [(row[1], row[2]) for row in table.rows] == [("JN1015", 0.3), ("HWFET", 0.7)]
    assert guarded(app, ["validate", str(study)]) == 0


# --- DP -------------------------------------------------------------------------------------


def test_dp_weights_each_cycles_result():
    base = load_study_data(SERIES, [*CASE, *DP_CASE])
    city = _solve(base)
    hw = copy.deepcopy(base)
    hw["cycle"] = dict(HIGHWAY)
    highway = _solve(hw)
    assert city.ok and highway.ok, (city.message, highway.message)
    sol = _solve(_with_cycles(base, (_jn(base), 0.25), (HIGHWAY, 0.75)))
    assert sol.method == "dp" and sol.ok, sol.message
    # the DP solves each cycle as it solves it alone: the record is their weighted sum
    assert sol.fuel_l_per_100km == pytest.approx(
        0.25 * city.fuel_l_per_100km + 0.75 * highway.fuel_l_per_100km, rel=1e-12
    )
    assert sol.costs_eur_per_100km["operational"] == pytest.approx(
        0.25 * city.costs_eur_per_100km["operational"]
        + 0.75 * highway.costs_eur_per_100km["operational"],
        rel=1e-12,
    )
    assert sol.costs_eur_per_100km["component"] == city.costs_eur_per_100km["component"]
    assert [c["fuel_l_per_100km"] for c in sol.extra["cycles"]] == [
        city.fuel_l_per_100km,
        highway.fuel_l_per_100km,
    ]
    assert set(sol.trajectories) >= {"JN1015/soc_battery", "HWFET/soc_battery"}


def _fixed_at(data: dict, design) -> dict:
    """``data`` with motor, EGU and battery fixed at ``design``'s scales."""
    out = copy.deepcopy(data)
    for name in ("motor", "egu", "battery"):
        out["components"][name]["scale"] = float(design.sizes[name]["scale"])
    return out


def test_the_joint_design_beats_each_cycles_own_design(single):
    """Over JN1015 (0.3) and HWFET (0.7), the joint optimum costs no more than the highway's
    own optimum driven over both (the same joint program with the sizes fixed there); the
    city's own design cannot drive the highway at all, and the error names the cycle."""
    from hevstudy.errors import InfeasibleDesign

    data = _data()
    hw = copy.deepcopy(data)
    hw["cycle"] = dict(HIGHWAY)
    highway = _solve(hw)
    assert highway.status == "optimal", highway.message
    two = _with_cycles(data, (_jn(data), 0.3), (HIGHWAY, 0.7))
    joint = _solve(two)
    assert joint.status == "optimal", joint.message
    fixed = _solve(_fixed_at(two, highway))
    assert fixed.status == "optimal", fixed.message
    assert joint.costs_eur_per_100km["total"] <= fixed.costs_eur_per_100km["total"] * (1 + 1e-7)
    # and no less than the cycles' own optima weighted (each is the best for its cycle alone):
    # 7.172 >= 0.3 x 6.068 + 0.7 x 7.435 = 7.025 (measured)
    own = 0.3 * single.costs_eur_per_100km["total"] + 0.7 * highway.costs_eur_per_100km["total"]
    assert joint.costs_eur_per_100km["total"] >= own * (1 - 1e-7)
    # the city's motor (scale 0.5, 17.5 kW: its lower bound) is short of HWFET's 21.2 kW peak
    with pytest.raises(InfeasibleDesign, match="cycle 'HWFET': motor"):
        _solve(_fixed_at(two, single))
    # the motor: the joint design needs the highway's (its peak decides; 0.6096, measured);
    # EGU and battery lie strictly between the two cycles' own (EGU 0.29 / 0.47 -> 0.466,
    # battery 0.60 / 0.36 -> 0.381, measured): a design of its own
    assert joint.sizes["motor"]["scale"] == pytest.approx(highway.sizes["motor"]["scale"], rel=1e-3)
    for name in ("egu", "battery"):
        lo, hi = sorted(s.sizes[name]["scale"] for s in (single, highway))
        assert lo < joint.sizes[name]["scale"] < hi, name


def test_a_cycle_of_weight_zero_constrains_the_design():
    """Weight 0 on the highway: its cost does not count, but the design must drive it (the
    motor the highway needs, against 0.5 for the city alone), and its energy
    management is still an optimum (the forward simulation agrees: no free relaxation slack)."""
    data = _data()
    sol = _solve(_with_cycles(data, (_jn(data), 1.0), (HIGHWAY, 0.0)))
    assert sol.status == "optimal", sol.message
    city, highway = sol.extra["cycles"]
    assert highway["weight"] == 0.0 and highway["forward_simulation"]["ok"]
    assert sol.fuel_l_per_100km == pytest.approx(city["fuel_l_per_100km"], rel=1e-12)
    # HWFET needs 21.2 kW of the motor at t = 300 s (the pre-check's figure for scale 0.5)
    assert sol.sizes["motor"]["power_kw"] >= 21.2


@pytest.mark.slow
def test_shared_threshold_search_of_one_cycle_is_the_single_search():
    """The multi-cycle search (scan, then golden-section refinement) over one cycle of weight
    1 tries the same thresholds and picks the same one as ``solve_convex``'s."""
    data = _data("solver.engine_on_thresholds_kw=[1, 4, 8, 1000]")
    one = _solve(data)
    multi = _solve(_with_cycles(data, (_jn(data), 1.0)))
    assert multi.extra["threshold_kw"] == one.extra["threshold_kw"]
    assert [r["threshold_kw"] for r in multi.extra["threshold_curve"]] == [
        r["threshold_kw"] for r in one.extra["threshold_curve"]
    ]
    assert multi.extra["threshold_search_stop"] == one.extra["threshold_search_stop"]
    _same_design(multi, one, rel=1e-9)


def test_a_series_dp_cycles_record_weighs_its_start_penalties(cli, tmp_path):
    # the series DP records a start penalty per cycle [EUR] (start_penalty_eur_total on the
    # cycle's distance_m): the weighted record carries the year's rate, the sum of w_i times
    # each cycle's penalty per 100 km, which convex+dp's dp_check reads (it had none before
    # 2026-12-25; the power-split and parallel DPs' rates are weighted alike)
    study = Path(__file__).parent / "data" / "studies" / "series_cycles_min.yaml"
    sets = [
        "method=dp",
        "solver.soc_points=51",
        "solver.control_points=11",
        "components.egu.start_penalty_g=2",
        "sweep={}",
    ]
    args = [a for s in sets for a in ("--set", s)]
    code, _, err = cli("run", study, *args, "--out", tmp_path, "-q")
    assert code == 0, err
    job = json.loads((tmp_path / "results.json").read_text())["jobs"][0]
    rates = [e["start_penalty_eur_total"] * 1e5 / e["distance_m"] for e in job["cycles"]]
    assert all(r > 0 for r in rates)
    weights = [e["weight"] for e in job["cycles"]]
    assert job["penalty_eur_per_100km"] == pytest.approx(
        sum(w * r for w, r in zip(weights, rates)), rel=1e-12
    )
