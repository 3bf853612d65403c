"""docs/results.md matches results.json field by field (issue 14): the documented field index
against the records of a real convex run and a real DP run, both ways."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "results.md"


def _documented() -> list[tuple[str, str]]:
    """(field pattern, method column) of every row of the index table."""
    text = DOC.read_text()
    table = text[text.index("## Every field, by method") : text.index("## All-electric range")]
    rows = []
    for line in table.splitlines():
        if not line.startswith("| `"):
            continue
        first, method = line.split("|")[1], line.split("|")[2].strip()
        rows += [(name, method) for name in re.findall(r"`([^`]+)`", first)]
    return rows


def _matches(pattern: str, key: str) -> bool:
    return re.fullmatch(re.escape(pattern).replace(re.escape("<buffer>"), r"\w+"), key) is not None


pytestmark = pytest.mark.slow  # two real solves, about 15 s on a busy machine


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    """A convex record (the minimal series study on JN10-15) and a DP record (DPM's parallel
    HEV on JN10-15 at a coarse grid), each from a real run in this process."""
    from hevstudy.planner.run import plan_jobs, run_study

    tmp = tmp_path_factory.mktemp("doc")
    convex = yaml.safe_load((ROOT / "tests" / "data" / "studies" / "series_min.yaml").read_text())
    convex["cycle"] = {"name": "jn1015"}
    dp = yaml.safe_load((ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml").read_text())
    dp["solver"].update({"soc_points": 31, "control_points": 11})
    out = {}
    for name, data in (("convex", convex), ("dp", dp)):
        path = tmp / f"{name}.yaml"
        path.write_text(yaml.safe_dump(data))
        run = run_study(plan_jobs(path, None), tmp / name, executor="serial")
        written = json.loads((tmp / name / "results.json").read_text())["jobs"]
        assert written == run.records and written[0]["status"] == "optimal"
        out[name] = written[0]
        out[name]["_dir"] = str(tmp / name)
    return out


@pytest.mark.parametrize("method", ["convex", "dp"])
def test_every_field_of_a_real_record_is_documented(records, method):
    doc = [p for p, _m in _documented()]
    missing = [k for k in records[method] if k != "_dir" and not any(_matches(p, k) for p in doc)]
    assert missing == [], f"fields of a {method} record not in docs/results.md: {missing}"


@pytest.mark.parametrize("method", ["convex", "dp"])
def test_every_field_documented_for_all_is_in_the_record(records, method):
    common = [p for p, m in _documented() if m == "all"]
    absent = [p for p in common if p not in records[method]]
    assert absent == [], f"documented for every record, absent from a {method} one: {absent}"


def test_convex_only_fields_are_documented_as_convex(records):
    by_pattern = dict(_documented())
    for key in records["convex"]:
        if key not in records["dp"] and key != "_dir":
            methods = [m for p, m in by_pattern.items() if _matches(p, key)]
            assert any("convex" in m or m == "all" for m in methods), key


def test_convex_and_dp_trajectories_share_the_column_names(records):
    # issue 14: the same names from every method (docs/results.md, "Trajectories"); the DP
    # record here is DPM's study (on the parallel model DP since issue 25; the formulation of
    # its own it had then wrote `soc` and no speed)
    heads = {}
    for method in ("convex", "dp"):
        path = Path(records[method]["_dir"]) / records[method]["trajectory_file"]
        raw = path.read_bytes()
        assert b"\r\n" not in raw  # LF line endings
        heads[method] = set(raw.decode().splitlines()[0].split(","))
    for column in ("time_s", "speed_mps", "soc_battery"):
        assert column in heads["convex"] and column in heads["dp"], (column, heads)
