"""``run --sizes-from DIR[:JOB]`` and ``convex+dp`` on a ``cycles:`` study (issue 26, item 2).

A convex job of tests/data/studies/series_min.yaml with the battery and motor sizes left free
sizes the design the DP jobs then take; every figure compared is read from the records the
real CLI writes (no hand-made numbers but the few sizes of the hand-made results folders).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.conftest import run_in_process
from tests.test_hostile_inputs import DATA, MIN, ROOT

CYCLES = DATA / "series_cycles_min.yaml"
PARALLEL = ROOT / "configs" / "phev_parallel.yaml"
#: sizes left to the convex: the battery between 0.3 and 3 times its 96 cells, the motor
#: between 0.5 and 2 times its 80 kW (the egu stays at 1: fixed in series_min.yaml)
FREE = ["--set", "components.battery.scale={min: 0.3, max: 3}"]
FREE += ["--set", "components.motor.scale={min: 0.5, max: 2}"]
DP = ["--set", "method=dp"]


@pytest.fixture(scope="module")
def convex_dir(tmp_path_factory) -> Path:
    """The output folder of one convex job of series_min.yaml with free battery and motor."""
    out = tmp_path_factory.mktemp("convex")
    code, _, err = run_in_process("run", MIN, *FREE, "--out", out, "-q", "--executor", "serial")
    assert code == 0, err
    return out


def _records(path: Path) -> list[dict]:
    return json.loads((path / "results.json").read_text())["jobs"]


def _plan_ids(cli, *args) -> dict[str, str]:
    code, out, err = cli("plan", *args, "--json")
    assert code == 0, err
    return {j["method"]: j["id"] for j in json.loads(out)["jobs"]}


def _folder(tmp_path: Path, name: str, *records: dict) -> Path:
    """A results folder with only a results.json of ``records`` (no store)."""
    out = tmp_path / name
    out.mkdir()
    (out / "results.json").write_text(json.dumps({"study": "hand-made", "jobs": list(records)}))
    return out


def _record(name: str, status: str = "optimal", sizes: dict | None = None) -> dict:
    sizes = {"battery": {"scale": 2.0}, "motor": {"scale": 1.0}} if sizes is None else sizes
    return {"id": f"id-{name}", "name": name, "method": "convex", "status": status, "sizes": sizes}


def test_dp_ecms_and_convex_dp_take_the_convex_sizes(convex_dir, tmp_path, cli):
    (src,) = _records(convex_dir)
    # the design is not the study's own: battery at its upper bound 3, motor at its lower 0.5
    # (series_min prices no component, so more battery and less motor only save fuel)
    assert src["sizes"]["battery"]["scale"] == pytest.approx(3.0, rel=1e-5)
    assert src["sizes"]["motor"]["scale"] == pytest.approx(0.5, rel=1e-5)
    # ECMS at a given equivalence factor (a number is one of solver.ecms.equivalence's forms):
    # the convex co-state it would otherwise take costs a convex solve more
    methods = ["--set", "sweep={methods: [dp, ecms, convex+dp]}"]
    methods += ["--set", "solver.ecms.equivalence=2.6"]
    # the sizes and ids are checked, not the DP's cost: a coarse grid (default 401 x 101)
    methods += ["--set", "solver.soc_points=101", "--set", "solver.control_points=21"]
    spec = f"{convex_dir}:{src['name']}"
    code, out, err = cli(
        "run", MIN, *methods, "--sizes-from", spec, "--out", tmp_path, "-q", "--json",
        "--executor", "serial",
    )  # fmt: skip
    assert code == 0, err
    recs = {r["method"]: r for r in json.loads(out)["jobs"]}
    for method in ("dp", "ecms", "convex+dp"):
        got = recs[method]["sizes"]
        assert set(got) == set(src["sizes"])
        for comp, sizes in src["sizes"].items():  # scale and the physical sizes it gives
            assert got[comp] == pytest.approx(sizes, rel=1e-12), (method, comp)
    assert "dp_check" in recs["convex+dp"]
    # the ids: the fixed sizes are part of the dp, ecms and convex+dp jobs' ids
    with_sizes = _plan_ids(cli, MIN, *methods, "--sizes-from", spec)
    without = _plan_ids(cli, MIN, *methods)
    assert {m: r["id"] for m, r in recs.items()} == with_sizes
    for method in ("dp", "ecms", "convex+dp"):
        assert with_sizes[method] != without[method]
    # a convex job, which chooses the sizes, is left as it is (planned, not solved)
    sized = ["--set", "sweep={methods: [convex, dp]}", *FREE]
    assert _plan_ids(cli, MIN, *sized, "--sizes-from", spec)["convex"] == src["id"]
    # the folder holds one job with sizes: DIR alone names it, and so does its id
    assert _plan_ids(cli, MIN, *methods, "--sizes-from", convex_dir) == with_sizes
    assert _plan_ids(cli, MIN, *methods, "--sizes-from", f"{convex_dir}:{src['id']}") == with_sizes


def test_other_sizes_give_another_job_id(convex_dir, tmp_path, cli):
    """A run at other sizes never takes the records of these: the ids differ."""
    (src,) = _records(convex_dir)
    other = dict(src, sizes={**src["sizes"], "battery": {"scale": 2.0}})
    folder = _folder(tmp_path, "other", other)
    a = _plan_ids(cli, MIN, *DP, "--sizes-from", convex_dir)
    b = _plan_ids(cli, MIN, *DP, "--sizes-from", folder)
    assert a["dp"] != b["dp"]


def test_python_api_takes_sizes_from(convex_dir, tmp_path, cli):
    import hevstudy
    from hevstudy.api import BadArgument
    from hevstudy.errors import ConfigError

    (src,) = _records(convex_dir)
    study = hevstudy.load_study(MIN, {"method": "dp"})
    res = hevstudy.run(study, tmp_path, executor="serial", sizes_from=f"{convex_dir}:{src['id']}")
    (rec,) = res.records
    assert rec["status"] == "optimal"
    assert rec["sizes"]["battery"] == pytest.approx(src["sizes"]["battery"], rel=1e-12)
    assert rec["id"] == _plan_ids(cli, MIN, *DP, "--sizes-from", convex_dir)["dp"]
    with pytest.raises(BadArgument) as exc:
        hevstudy.run(study, tmp_path, sizes_from=3)
    assert exc.value.path == "sizes_from"
    with pytest.raises(ConfigError) as cexc:
        hevstudy.run(study, tmp_path, sizes_from=tmp_path / "none")
    assert cexc.value.path == "sizes_from" and "no folder" in cexc.value.detail


def _bad_cases(tmp: Path, convex: Path) -> list[tuple[str, list[str], list[str]]]:
    """(case, run arguments after the study, fragments of the message)."""
    (tmp / "file.txt").write_text("x")
    (tmp / "empty").mkdir()
    failed = _folder(tmp, "failed", _record("broken", "infeasible"))
    nosizes = _folder(tmp, "nosizes", _record("bare", sizes={}))
    several = _folder(tmp, "several", _record("a"), _record("b"))
    flywheel = _folder(tmp, "flywheel", _record("fw", sizes={"flywheel": {"scale": 1.0}}))
    part = _folder(tmp, "part", _record("part", sizes={"battery": {"scale": 2.0}}))
    free_motor = ["--set", "components.motor.scale={min: 0.5, max: 2}"]
    return [
        ("missing", [*DP, str(tmp / "none")], ["no folder", "none", "expected the output"]),
        ("file", [*DP, str(tmp / "file.txt")], ["file.txt is not a folder"]),
        ("not results", [*DP, str(tmp / "empty")], ["not a results folder (no results.json)"]),
        ("unknown job", [*DP, f"{convex}:nojob"], ["no job 'nojob'", "tiny-series ("]),
        ("failed job", [*DP, f"{failed}:broken"], ["'broken'", "did not solve (status infe"]),
        ("failed only", [*DP, str(failed)], ["holds no finished job with sizes"]),
        ("no sizes", [*DP, f"{nosizes}:bare"], ["'bare'", "has no sizes"]),
        ("several", [*DP, str(several)], ["2 jobs with sizes", "candidates: a (id-a", "b (id-b"]),
        ("component", [*DP, str(flywheel)], ["flywheel", "this study does not have"]),
        ("free left", [*DP, *free_motor, str(part)], ["no size for motor", "leaves free"]),
        (
            "sweep",
            [*DP, "--set", "sweep={grid: {components.battery.scale: [1, 2]}}", str(convex)],
            ["sets components.battery.scale", "expected the sweep to vary something else"],
        ),
        ("no dp job", [*free_motor, str(part)], ["would fix no job", "are convex"]),
    ]


CASES = [
    "missing",
    "file",
    "not results",
    "unknown job",
    "failed job",
    "failed only",
    "no sizes",
    "several",
    "component",
    "free left",
    "sweep",
    "no dp job",
]


@pytest.mark.parametrize("case", CASES)
def test_bad_sizes_from_is_exit_2_naming_the_option(case, convex_dir, tmp_path, cli):
    cases = {c: (a, f) for c, a, f in _bad_cases(tmp_path, convex_dir)}
    args, fragments = cases[case]
    *rest, spec = args
    code, _, err = cli("run", MIN, *rest, "--sizes-from", spec, "--out", tmp_path / "out")
    assert code == 2, err
    assert "--sizes-from" in err and "Traceback" not in err
    for frag in fragments:
        assert frag in err, (frag, err)
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_sizes_of_another_topology_are_refused(convex_dir, cli):
    """The folder's store says the job was a series design; configs/phev_parallel.yaml is not."""
    code, _, err = cli("plan", PARALLEL, *DP, "--sizes-from", convex_dir)
    assert code == 2, err
    assert "--sizes-from" in err and "is a series design" in err and "(parallel)" in err


def test_convex_dp_on_several_cycles(tmp_path, cli):
    """The convex sizes one design over JN1015 (weight 0.6) and HWFET (0.4), the DP runs on each
    cycle at it; the weighted gap is recomputed here from the record's own figures."""
    one = ["--set", "method=convex+dp", "--set", "sweep={}"]
    assert cli("validate", CYCLES, *one)[0] == 0  # no longer refused
    code, out, err = cli(
        "run", CYCLES, *one, "--out", tmp_path, "-q", "--json", "--executor", "serial"
    )
    assert code == 0, err
    (rec,) = json.loads(out)["jobs"]
    assert rec["method"] == "convex+dp" and rec["status"] == "optimal"
    check = rec["dp_check"]
    per = check["cycles"]
    assert [(c["name"], c["weight"]) for c in per] == [("JN1015", 0.6), ("highway", 0.4)]
    convex_cycles = {c["name"]: c for c in rec["cycles"]}
    for c in per:  # each cycle's DP cost and its gap to that cycle's convex cost
        assert c["status"] == "optimal"
        d_i = c["costs_eur_per_100km"]["operational"]
        c_i = convex_cycles[c["name"]]["operational_cost_eur_per_100km"]
        assert c["relative_gap"] == pytest.approx((c_i - d_i) / c_i, rel=1e-12)
    c_op = rec["costs_eur_per_100km"]["operational"]
    assert c_op == pytest.approx(
        sum(c["weight"] * convex_cycles[c["name"]]["operational_cost_eur_per_100km"] for c in per),
        rel=1e-12,
    )
    d_op = sum(c["weight"] * c["costs_eur_per_100km"]["operational"] for c in per)
    assert check["costs_eur_per_100km"]["operational"] == pytest.approx(d_op, rel=1e-12)
    # the sign of the one-cycle check: (convex - DP) / convex, >= 0 up to the DP's grid error
    assert check["relative_gap"] == pytest.approx((c_op - d_op) / c_op, rel=1e-12)
    # each cycle's trajectory file has the DP's columns beside the convex's
    import hevstudy

    res = hevstudy.open_results(tmp_path)
    for c in per:
        traj = res.trajectory(rec["name"], cycle=c["name"])
        assert {"soc_battery", "dp_soc_battery"} <= set(traj.columns)
        assert traj["dp_soc_battery"].iloc[0] == pytest.approx(c["initial_soc_battery"], abs=1e-9)
    assert "dp_soc_battery" in check["trajectory_columns"]
