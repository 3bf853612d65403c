"""The validation page's fast subset as tests: every reference case the project ships, through
the same functions as ``python benchmarks/references.py --fast`` (imported from benchmarks/ by
path), ours beside the published figure.

What each row compares and where its published figure comes from is in the script's PUBLISHED
table (paper, table, section; DPM's figures are read from tests/data/dpm_parallel_hev_jn1015.json).
Rows of kind ``value`` and ``direction`` must pass; ``info`` rows (figures that depend on inputs
the papers do not publish) must produce a number. Checks known to fail on main are marked
``xfail(strict=True)`` with the issue item that fixes them: when the fix lands the test XPASSes
and fails, and the mark must go.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "references.py"


def _load():
    spec = importlib.util.spec_from_file_location("hevstudy_benchmark_references", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


ref = _load()

#: known broken on main, with the item that fixes each (issue 10's are fixed: none left)
KNOWN_BROKEN: dict[str, str] = {}

#: rows with a criterion (kind value or direction) in the fast subset
CHECKED = [
    "dpm.fuel_coarse",
    "dpm.aux",
    "p2.trend",
    "p2.engine_eudc",
    "p2.reach",
    "p2.penalty",
    "racing.t2.sum_req",
    "racing.t2.dp_saving",
    "racing.t2.eta_sys_gain",
    "racing.t2.end_extra",
    "racing.t2.end_laps",
    "racing.t3.sum_req",
    "racing.t3.opt_fuel",
    "racing.t3.max_soc",
    "racing.t3.dp_saving",
    "convex.t2.short.charger",
    "convex.t2.long.fuel",
    "convex.t2.cost_ratio",
    "convex.t2.bat_ratio",
    "convex.t2.sc_ratio",
    "convex.t2.sc_share",
    "convex.cs2.cheap_battery",
    "convex.cs2.cheap_aer",
    "convex.cs2.dear_battery",
    "convex.cs2.dear_aer",
    "crosscheck.dp_fine",
    "crosscheck.dp_not_below",
]

#: rows reported beside the paper without pass/fail in the fast subset
INFO = [
    "p2.fuel_cs",
    "p2.fuel_low",
    "p2.fuel_high",
    "racing.t2.rb_fuel",
    "racing.t2.rb_soc",
    "racing.t2.rb_laps",
    "racing.t2.dp_fuel",
    "racing.t2.dp_eta_eg",
    "racing.t2.dp_eta_sys",
    "racing.t2.end_fuel",
    "racing.t3.max_fuel",
    "racing.t3.rb_soc",
    "convex.t2.short.sc",
    "convex.t2.short.bat",
    "convex.t2.short.cost",
    "convex.t2.short.fuel",
    "convex.t2.long.sc",
    "convex.t2.long.bat",
    "convex.t2.long.cost",
    "convex.t2.long.charger",
    "convex.cs2.battery",
    "convex.cs2.aer",
    "crosscheck.dp_101x11",
    "crosscheck.dp_401x41",
]


#: every test of this module on one xdist worker (``--dist loadgroup`` in the README's commands):
#: the module fixture ``groups`` solves the fast subset of the papers' cases (about 30 s), and
#: with the tests spread over both workers each solved it once (measured 2 x 30 s)
pytestmark = pytest.mark.xdist_group("validation_refs")

#: case groups (``ref.CASES``' prefixes) whose checks run in the slow lane only, with the why
SLOW_GROUPS = {
    # the shipped city_bus_buffers.yaml (battery and supercapacitor sized on the bus line,
    # both charging infrastructures, two engine-on thresholds each): 55 of the fast subset's
    # 88 s on the loaded machine (2026-12-25). The fast lane keeps the convex paper's Table II
    # trends on a bus line (tests/test_convex_citybus.py) and the shipped bus's records
    # (tests/test_records_truth.py)
    "convex.t2": "the shipped city bus, both scenarios: 55 s",
    # configs/phev_parallel.yaml with free sizes at present prices, cheaper batteries and
    # dearer fuel (15.3 s with this module alone, 5.9 s in a whole -n 0 run where
    # test_price_direction compiled the program first; 2026-12-25, loaded): the same three
    # solves at the same threshold and the same directions, stricter, stay fast in
    # tests/test_price_direction.py
    "convex.cs2": "the parallel plug-in car's three price designs: 15 s",
    # the shipped series racing DP on both laps (16.4 s with this module alone, 4.2 s in a
    # whole -n 0 run after tests/test_dp_racing.py; loaded): the paper's requested energy,
    # the DP against the rule-based controller and the endurance answer stay fast in
    # tests/test_dp_racing.py (its ``shipped`` fixture, the same shipped study)
    "racing": "the shipped racing DP on the normal and the aggressive lap: 16 s",
}


def _group(case: str) -> str:
    """The ``ref.CASES`` prefix a case id belongs to."""
    return next(p for p, _ in ref.CASES if case.startswith(p))


@pytest.fixture(scope="module")
def groups():
    """group(prefix) -> (rows by case, rows, context) of that group of the fast subset, solved
    on first use (``ref.collect(fast=True, only=prefix)``): the fast lane solves its groups
    only. The groups' runs have keys of their own (no run is shared between two groups)."""
    done: dict[str, tuple] = {}

    def group(prefix: str):
        if prefix not in done:
            rows, ctx = ref.collect(fast=True, only=prefix)
            done[prefix] = ({r["case"]: r for r in rows}, rows, ctx)
        return done[prefix]

    return group


@pytest.fixture(scope="module")
def fast(groups):
    """The whole fast subset, as ``ref.collect(fast=True)`` gives it: every group's rows in
    ``ref.CASES`` order, one context holding every run."""
    rows: list = []
    ctx = ref.Context(fast=True)
    for prefix, _ in ref.CASES:
        _, got, c = groups(prefix)
        rows += got
        ctx.runs.update(c.runs)
    return {r["case"]: r for r in rows}, rows, ctx


def _marked(cases):
    out = []
    for c in cases:
        marks = [pytest.mark.slow] if _group(c) in SLOW_GROUPS else []
        if c in KNOWN_BROKEN:
            marks.append(pytest.mark.xfail(strict=True, reason=KNOWN_BROKEN[c]))
        out.append(pytest.param(c, marks=marks, id=c))
    return out


def _slow_if(prefixes):
    return [
        pytest.param(p, marks=[pytest.mark.slow] if p in SLOW_GROUPS else [], id=p)
        for p in prefixes
    ]


PREFIXES = [p for p, _ in ref.CASES]


def test_every_listed_case_has_a_group():
    assert set(SLOW_GROUPS) <= set(PREFIXES)
    for case in CHECKED + INFO:
        assert any(case.startswith(p) for p in PREFIXES), case


@pytest.mark.parametrize("prefix", _slow_if(PREFIXES))
def test_the_fast_subset_is_the_listed_cases(groups, prefix):
    # per group: together (the groups' ids are disjoint by their prefixes, and every listed
    # case has a group) the fast subset is exactly CHECKED and INFO
    by_case, rows, _ = groups(prefix)
    assert len(by_case) == len(rows)  # ids are unique
    listed = {c for c in set(CHECKED) | set(INFO) if _group(c) == prefix}
    assert set(by_case) == listed
    assert set(KNOWN_BROKEN) <= set(CHECKED)


@pytest.mark.parametrize("case", _marked(CHECKED))
def test_check_holds(groups, case):
    row = groups(_group(case))[0][case]
    assert row["kind"] in ("value", "direction")
    assert row["pass"] is True, f"{case}: {row['reason']}"


@pytest.mark.parametrize("case", _marked(INFO))
def test_info_row_has_both_figures(groups, case):
    row = groups(_group(case))[0][case]
    assert row["kind"] == "info" and row["pass"] is None
    assert row["ours"] is not None and math.isfinite(row["ours"]), row["explanation"]
    assert row["published"] is not None
    assert row["difference_abs"] == pytest.approx(row["ours"] - row["published"])


@pytest.mark.parametrize("prefix", _slow_if(PREFIXES))
def test_rows_are_json_with_source_unit_and_time(groups, prefix):
    for row in groups(prefix)[1]:
        line = json.dumps(row, allow_nan=False)
        back = json.loads(line)
        for key in (
            "case",
            "quantity",
            "ours",
            "published",
            "unit",
            "difference_abs",
            "difference_rel",
            "source",
            "seconds",
            "pass",
            "explanation",
            "runs",
        ):
            assert key in back, (row["case"], key)
        assert row["source"] and row["explanation"], row["case"]
        assert row["seconds"] >= 0 and row["runs"], row["case"]
        assert row["mode"] == "fast"
        if row["pass"] is False:
            assert row["reason"], row["case"]


def test_published_figures_come_from_their_sources():
    # DPM's figures straight from the reference file (reference_results, boundary line)
    data = json.loads((ROOT / "tests" / "data" / "dpm_parallel_hev_jn1015.json").read_text())
    assert data["reference_results"]["Line"]["61x21"] == 120.31
    # derived figures by hand from the racing paper's Table 2/3 and the convex paper's Table II
    assert ref.PUBLISHED["racing.t2.dp_saving"][0] == pytest.approx(
        9.666, abs=1e-3
    )  # (1.914 - 1.729) / 1.914
    assert ref.PUBLISHED["racing.t3.dp_saving"][0] == pytest.approx(
        8.424, abs=1e-3
    )  # (1.650 - 1.511) / 1.650
    assert ref.PUBLISHED["convex.t2.cost_ratio"][0] == pytest.approx(
        0.5142, abs=1e-4
    )  # 16.3 / 31.7
    # every quote is in the paper's text when the text is at hand
    d = ref.papers_dir()
    if d is None:
        pytest.skip("the papers' texts are not on this machine")
    rows = [ref.make_row(k, k, None, pub_key=k) for k in ref.PUBLISHED]
    ref.check_sources(rows)
    missing = [r["case"] for r in rows if r["source_quote"] and r["source_checked"] is False]
    assert not missing


@pytest.mark.slow  # every group, the city bus's too (SLOW_GROUPS)
def test_the_page_has_a_table_per_paper_and_every_case(fast, tmp_path):
    by_case, rows, ctx = fast
    out = tmp_path / "validation.md"
    ref.write_markdown(rows, ctx, out, ["--fast"])
    text = out.read_text()
    for heading in (
        "## DPM's parallel-HEV example",
        "## The P2 report",
        "## The racing paper",
        "## The convex paper",
        "## DP against the convex program",
        "## Runs",
    ):
        assert heading in text
    for case in by_case:
        assert f"`{case}`" in text
    n_fail = sum(r["pass"] is False for r in rows)
    assert (n_fail > 0) == ("## Failing checks" in text)


def test_main_prints_one_json_line_per_case(tmp_path, capsys):
    assert ref.main(["--fast", "--only", "crosscheck", "--out", str(tmp_path / "v.md")]) == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.strip()]
    assert [r["case"] for r in lines] == [
        "crosscheck.dp_101x11",
        "crosscheck.dp_401x41",
        "crosscheck.dp_fine",
        "crosscheck.dp_not_below",
    ]
    assert (tmp_path / "v.md").exists()


def test_a_failed_run_is_a_failing_row_with_its_cause():
    run = ref.Run(
        "broken", "x.yaml", [], 0.1, error="ConfigError: x.yaml: solver.foo: unknown field"
    )
    row = ref.make_row(
        "dpm.fuel",
        "fuel",
        None,
        published=120.1,
        unit="g",
        source="s",
        kind="value",
        ok=True,
        runs=[run],
    )
    assert row["pass"] is False and "run broken failed: ConfigError" in row["reason"]
    info = ref.make_row("p2.fuel_cs", "fuel", None, pub_key="p2.fuel_cs", runs=[run])
    assert info["pass"] is None and "run broken failed" in info["explanation"]


def test_a_fast_override_the_study_rejects_is_dropped_with_a_note():
    ctx = ref.Context(fast=True)
    run = ctx.run(
        "probe",
        "dpm_parallel_hev_jn1015.yaml",
        ["solver.soc_points=61", "solver.control_points=21"],
        fast_overrides=["solver.no_such_field=1"],
    )
    assert run.error is None and "not accepted" in run.note
    assert len(run.solutions) == 1 and run.overrides == [
        "solver.soc_points=61",
        "solver.control_points=21",
    ]


def test_the_page_keeps_its_hand_written_blocks():
    # findings measured outside the generator (the racing study on the series DP and the
    # SHEV reference as a study, issue 25; the double-buffer bus, issue 12; the shipped
    # motors' converter loss before and after, issue 23; the bus's current limits, issue 27;
    # switching costs, cold start, objectives and the power-split car, issue 25) survive a
    # regeneration of docs/validation.md: write_markdown re-inserts every kept block, in order
    page = (ROOT / "docs" / "validation.md").read_text(encoding="utf-8")
    blocks = ref.kept_blocks(page)
    assert len(blocks) == 9
    assert "the racing study is an ordinary series study" in blocks[0]
    assert "Current limits (hand-written" in blocks[1]
    assert "the SHEV reference as a study" in blocks[2]
    assert "double-buffer bus" in blocks[3]
    assert "converter loss as a loss in |P|" in blocks[4]
    assert "## Switching costs" in blocks[5]
    assert "## Cold start" in blocks[6]
    assert "## Objectives" in blocks[7]
    assert "## Power-split car" in blocks[8]
    text = f"a\n{ref.KEPT_START}\nx\n{ref.KEPT_END}\nb\n{ref.KEPT_START}\ny\n{ref.KEPT_END}\n"
    assert ref.kept_blocks(text) == [
        f"{ref.KEPT_START}\nx\n{ref.KEPT_END}",
        f"{ref.KEPT_START}\ny\n{ref.KEPT_END}",
    ]
    assert ref.kept_blocks(f"{ref.KEPT_START} unterminated") == []


def test_a_regeneration_keeps_every_hand_written_section(tmp_path):
    # write_markdown over a copy of the page with no rows and no runs: every block a person
    # wrote (inside the kept markers) is still there, and no section heading lies outside the
    # markers but the generated ones (the per-paper tables, "Failing checks", "Runs"). Before
    # the four trailing sections had markers, a regeneration deleted them (found in review)
    page = (ROOT / "docs" / "validation.md").read_text(encoding="utf-8")
    out = tmp_path / "validation.md"
    out.write_text(page, encoding="utf-8")
    ref.write_markdown([], ref.Context(fast=True), out, ["--fast"])
    text = out.read_text(encoding="utf-8")
    assert ref.kept_blocks(text) == ref.kept_blocks(page)
    generated = ("## Runs", "## Failing checks") + tuple(
        f"## {t.split(':')[0].split(' (')[0]}" for t in ref.PAPERS.values()
    )
    outside = page
    for block in ref.kept_blocks(page):
        outside = outside.replace(block, "")
    lost = [
        line
        for line in outside.splitlines()
        if line.startswith("## ") and not line.startswith(generated)
    ]
    assert lost == [], f"hand-written sections outside the kept markers: {lost}"
