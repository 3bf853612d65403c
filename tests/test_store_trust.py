"""Results you can trust across runs (issue 22): a second run loses nothing, a signal stores
nothing for the job it interrupts, readers never leave the results folder, foreign results
folders and API arguments of the wrong type are bad input (exit 2 / ConfigError).

The study is tests/data/studies/series_cycles_min.yaml: series_min.yaml on two weighted cycles
(JN1015 at 3 s, HWFET at 5 s), so each job writes one trajectory per cycle,
``trajectories/<id>.<cycle>.csv``. Job ids are read from the run, never written here (their
digest is another change's business).
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import pytest

import hevstudy
from hevstudy.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
CYCLES_MIN = ROOT / "tests" / "data" / "studies" / "series_cycles_min.yaml"
SERIES_MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
HEVSTUDY = [sys.executable, "-m", "hevstudy.cli.app"]
#: a bound on waiting for a subprocess, far above the ~10 s these runs take; not a timing
HANG_GUARD_S = 180
#: the two cycles of series_cycles_min.yaml: the shipped JN1015's name and HWFET's label
CYCLES = ("JN1015", "highway")
#: record fields that hold a measured time: they differ between two runs of the same job
TIMINGS = {"solve_time_s", "solve_times_s", "wall_time_s"}


def _files(out: Path) -> dict[str, bytes]:
    """The trajectory files of an output folder, by name, with their bytes."""
    return {p.name: p.read_bytes() for p in sorted((out / "trajectories").glob("*.csv"))}


def _named(out: Path) -> set[str]:
    """Every trajectory file results.json names (relative to ``out``)."""
    names = set()
    for rec in json.loads((out / "results.json").read_text())["jobs"]:
        if rec.get("trajectory_file"):
            names.add(rec["trajectory_file"])
        names.update((rec.get("trajectory_files") or {}).values())
    return names


@pytest.fixture(scope="module")
def solved(tmp_path_factory) -> Path:
    """series_cycles_min.yaml solved once (2 jobs, -j 1), in a folder the tests copy."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = tmp_path_factory.mktemp("solved") / "out"
    assert guarded(app, ["run", str(CYCLES_MIN), "--out", str(out), "-q", "-j", "1"]) == 0
    return out


def _copy(solved: Path, tmp_path: Path) -> Path:
    out = tmp_path / "out"
    shutil.copytree(solved, out)
    return out


# -- item 1: a second run keeps the per-cycle trajectories ------------------------------------


def test_run_twice_loses_nothing_and_rewrites_identical_results(cli, solved, tmp_path):
    out = _copy(solved, tmp_path)
    before_json, before_files = (out / "results.json").read_bytes(), _files(out)
    # 2 jobs x 2 cycles, each file named by results.json
    assert len(before_files) == 4
    assert {f"trajectories/{n}" for n in before_files} == _named(out)
    # a plain resume, --retry-failed (a CI re-run) and the API's run: each a no-op
    for args in ([], ["--retry-failed"]):
        code, _, err = cli("run", CYCLES_MIN, "--out", out, "-q", "-j", "1", *args)
        assert code == 0, err
        assert (out / "results.json").read_bytes() == before_json
        assert _files(out) == before_files
    res = hevstudy.run(str(CYCLES_MIN), out=out)
    assert len(res) == 2
    assert (out / "results.json").read_bytes() == before_json
    assert _files(out) == before_files
    code, _, err = cli("plot", out)
    assert code == 0, err
    assert "internal error" not in err


def test_trajectory_of_a_cycles_job_by_cycle(solved):
    import pandas as pd

    res = hevstudy.open_results(solved)
    rec = res.records[0]
    for cycle in CYCLES:
        table = res.trajectory(rec["name"], cycle=cycle)
        expected = pd.read_csv(solved / rec["trajectory_files"][cycle])
        pd.testing.assert_frame_equal(table, expected)
        assert "time_s" in table.columns
    # the two cycles are different traces: JN1015 at 3 s steps, HWFET at 5 s
    assert len(res.trajectory(rec["id"], cycle="JN1015")) != len(
        res.trajectory(rec["id"], cycle="highway")
    )
    with pytest.raises(ConfigError, match="JN1015, highway"):
        res.trajectory(rec["name"])
    with pytest.raises(ConfigError, match="no cycle 'wltc'.*JN1015, highway"):
        res.trajectory(rec["name"], cycle="wltc")
