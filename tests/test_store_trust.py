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
import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

import hevstudy
from hevstudy.errors import ConfigError
from tests.conftest import run_in_process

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
    # the files of a resumed folder draw (one format: saving the others is plot's own test,
    # tests/test_plot_formats.py)
    code, _, err = cli("plot", out, "--format", "svg")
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


# -- item 2: SIGTERM and SIGINT with 1 and 2 workers, then a resume -----------------------------


def _sweep(tmp_path: Path) -> Path:
    """series_cycles_min.yaml as 6 jobs, so that a signal sent when the first row is stored
    lands with jobs unfinished. One engine-on threshold a job (about 0.1 s a job here): the
    sweep at three thresholds took 7.1 s of CPU time against 2.6 s (2026-12-25, loaded), and
    what is checked is where the signal lands, not the search."""
    data = yaml.safe_load(CYCLES_MIN.read_text())
    data["solver"] = {"engine_on_thresholds_kw": [5]}
    data["sweep"] = {"grid": {"components.battery.soc_min": [0.2, 0.22, 0.24, 0.26, 0.28, 0.3]}}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _rows(out: Path) -> dict[str, tuple[str, float]]:
    """id -> (status, finished_at) of the stored jobs (read-only, beside a running writer)."""
    db = out / "results.sqlite"
    if not db.exists():
        return {}
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5) as con:
            rows = con.execute("SELECT id, status, finished_at FROM jobs").fetchall()
    except sqlite3.Error:  # created but no table yet
        return {}
    return {i: (s, t) for i, s, t in rows}


def _without_timings(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _without_timings(v) for k, v in obj.items() if k not in TIMINGS}
    if isinstance(obj, list):
        return [_without_timings(v) for v in obj]
    return obj


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[Path, Path]:
    """(study, output folder) of the 6-job sweep run to the end without a signal. In this
    process: the reference only has to be the same study's answers, and a fresh interpreter
    (its imports, about 2.5 s of CPU) is not what the signal tests check."""
    base = tmp_path_factory.mktemp("uninterrupted")
    study, out = _sweep(base), base / "out"
    code, _out, err = run_in_process("run", study, "--out", out, "-q", "-j", "1")
    assert code == 0, err
    return study, out


def _sigint_default() -> None:
    """In the child before exec: SIGINT at its default, as a shell starts a command. A test
    process may run with SIGINT ignored (an earlier test of the same xdist worker left it so:
    both SIGINT cases exited 0, untouched, in two whole-suite runs of 2026-12-24, and passed
    alone), and an ignored SIGINT is inherited across exec, so Python installs no handler."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.parametrize("workers", [1, pytest.param(2, marks=pytest.mark.slow)])
@pytest.mark.parametrize(
    ("sig", "code", "says"),
    [(signal.SIGTERM, 143, "terminated (SIGTERM)"), (signal.SIGINT, 130, "interrupted")],
    ids=["SIGTERM", "SIGINT"],
)
def test_signal_then_resume_is_byte_identical(uninterrupted, tmp_path, workers, sig, code, says):
    study, reference = uninterrupted
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*HEVSTUDY, "run", str(study), "--out", str(out), "-q", "-j", str(workers)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=_sigint_default,
    )
    try:
        end = time.monotonic() + HANG_GUARD_S
        while not _rows(out) and proc.poll() is None and time.monotonic() < end:
            time.sleep(0.02)
        assert proc.poll() is None, "the run ended before the first job was stored"
        os.kill(proc.pid, sig)
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code, err
    assert says in err and "internal error" not in err, err
    kept = _rows(out)
    # the interrupted job is not stored (failed or otherwise): every row is a finished answer,
    # and the sweep stopped (6 jobs in the study)
    assert kept and all(status == "optimal" for status, _ in kept.values()), kept
    assert len(kept) < 6, "the signal did not stop the sweep"
    assert set(json.loads((out / "results.json").read_text())["jobs"][0]) >= {"id", "status"}

    # the resume in this process (the signal is the subprocess's business; what the resume
    # reads is the folder the signal left)
    done, _out, err = run_in_process("run", study, "--out", out, "-q", "-j", str(workers))
    assert done == 0, err
    after = _rows(out)
    assert len(after) == 6
    # nothing redone: the jobs finished before the signal keep their row (its finish time)
    assert {i: after[i] for i in kept} == kept
    # results.json: the same records as the uninterrupted run's, but for the measured times;
    # every trajectory file the same bytes
    mine = json.loads((out / "results.json").read_text())
    theirs = json.loads((reference / "results.json").read_text())
    # as text, so that the order of the jobs and of their fields counts too
    assert json.dumps(_without_timings(mine), indent=1) == json.dumps(
        _without_timings(theirs), indent=1
    )
    assert _files(out) == _files(reference)
    assert len(_files(out)) == 12  # 6 jobs x 2 cycles


# -- item 3: readers never leave the results folder ---------------------------------------------


def _one_trajectory(out: Path, name: str) -> None:
    """results.json with its first record naming ``name`` as its one trajectory file."""
    data = json.loads((out / "results.json").read_text())
    rec = data["jobs"][0]
    rec.pop("trajectory_files", None)
    rec["trajectory_file"] = name
    (out / "results.json").write_text(json.dumps(data))


ESCAPES = ["../../../../../../../../etc/passwd", "/etc/passwd", "trajectories/../../../x.csv"]


@pytest.mark.parametrize("name", ESCAPES)
def test_plot_and_api_refuse_a_file_outside_the_folder(cli, solved, tmp_path, name):
    out = _copy(solved, tmp_path)
    _one_trajectory(out, name)
    code, stdout, err = cli("plot", out)
    assert code == 2, err
    assert "outside the results folder" in err and "Traceback" not in err
    assert "root:" not in stdout + err
    res = hevstudy.open_results(out)
    with pytest.raises(ConfigError, match="outside the results folder") as exc:
        res.trajectory(res.records[0]["name"])
    assert "root:" not in str(exc.value)


def test_a_symbolic_link_out_of_the_folder_is_refused(cli, solved, tmp_path):
    out = _copy(solved, tmp_path)
    for csv_file in (out / "trajectories").glob("*.csv"):
        csv_file.unlink()
        csv_file.symlink_to("/etc/passwd")
    code, stdout, err = cli("plot", out)
    assert code == 2, err
    assert "symbolic link" in err and "root:" not in stdout + err
    res = hevstudy.open_results(out)
    with pytest.raises(ConfigError, match="symbolic link"):
        res.trajectory(res.records[0]["name"], cycle="JN1015")


def test_a_named_file_that_is_no_trajectory_is_not_quoted(cli, solved, tmp_path):
    out = _copy(solved, tmp_path)
    # inside the folder, but not a CSV of numbers: its first line must not be printed
    (out / "trajectories" / "copied.csv").write_text("root:x:0:0:root:/root:/bin/bash\nsecret\n")
    _one_trajectory(out, "trajectories/copied.csv")
    code, stdout, err = cli("plot", out)
    assert code == 2, err
    assert "not a trajectory CSV" in err
    assert "root:" not in stdout + err and "secret" not in stdout + err


# -- item 4: foreign results.json and empty output paths ---------------------------------------


FOREIGN = {
    "a list": ("[]", "the top level is list"),
    "jobs a text": ('{"jobs": "x"}', "jobs: expected a list"),
    "jobs not objects": ('{"jobs": [1, 2]}', "jobs[0]: expected a job record"),
    "no id": ('{"jobs": [{"name": "a", "method": "dp", "status": "optimal"}]}', "jobs[0].id"),
    "invalid JSON": ('{"jobs": [', "not valid JSON"),
    "binary": (b"\x89PNG\r\n\x1a\n\x00\xff\xfe", "not UTF-8"),
    "costs a text": (
        '{"jobs": [{"id": "a", "name": "a", "method": "dp", "status": "optimal", '
        '"costs_eur_per_100km": "x"}]}',
        "jobs[0].costs_eur_per_100km",
    ),
}


@pytest.mark.parametrize("case", list(FOREIGN))
@pytest.mark.parametrize("command", ["report", "plot", "compare"])
def test_foreign_results_json_is_bad_input(cli, tmp_path, command, case):
    text, says = FOREIGN[case]
    out = tmp_path / "foreign"
    out.mkdir()
    results = out / "results.json"
    results.write_bytes(text if isinstance(text, bytes) else text.encode())
    args = [command, out] + ([out] if command == "compare" else [])
    code, stdout, err = cli(*args)
    assert code == 2, err
    assert str(results) in err and says in err, err
    assert "Traceback" not in stdout + err and "internal error" not in err


def test_empty_out_is_refused(cli, solved, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = cli("run", SERIES_MIN, "--out", "")
    assert code == 2 and "--out" in err and "current folder" in err, err
    code, _, err = cli("report", solved, "--format", "md", "--output", "")
    assert code == 2 and "--output" in err, err
    assert list(tmp_path.iterdir()) == []  # nothing written where the command ran
    with pytest.raises(ConfigError, match="out"):
        hevstudy.run(str(SERIES_MIN), out="")


# -- item 5: the Python API checks its arguments ----------------------------------------------


BAD_CALLS = [
    ("load_study(5)", lambda: hevstudy.load_study(5), "path"),
    ("load_study(None)", lambda: hevstudy.load_study(None), "path"),
    ("overrides=5", lambda: hevstudy.load_study(CYCLES_MIN, 5), "overrides"),
    ("overrides ['x']", lambda: hevstudy.load_study(CYCLES_MIN, ["x"]), "overrides"),
    ("run(5)", lambda: hevstudy.run(5), "study_or_path"),
    ("run(None)", lambda: hevstudy.run(None), "study_or_path"),
    ("out=3", lambda: hevstudy.run(CYCLES_MIN, out=3), "out"),
    ('jobs="two"', lambda: hevstudy.run(CYCLES_MIN, out="x", jobs="two"), "jobs"),
    ("only=5", lambda: hevstudy.run(CYCLES_MIN, out="x", only=5), "only"),
    ("filters=3", lambda: hevstudy.run(CYCLES_MIN, out="x", filters=3), "filters"),
    ('executor="thread"', lambda: hevstudy.run(CYCLES_MIN, out="x", executor="thread"), "executor"),
    ('force="yes"', lambda: hevstudy.run(CYCLES_MIN, out="x", force="yes"), "force"),
    ("open_results(None)", lambda: hevstudy.open_results(None), "out_dir"),
]


@pytest.mark.parametrize(
    ("call", "name"), [(f, n) for _, f, n in BAD_CALLS], ids=[c[0] for c in BAD_CALLS]
)
def test_api_arguments_of_the_wrong_type_are_config_errors(tmp_path, monkeypatch, call, name):
    monkeypatch.chdir(tmp_path)  # out="x" would be written here, were anything solved
    with pytest.raises(ConfigError) as exc:
        call()
    assert exc.value.path == name, str(exc.value)
    assert not (tmp_path / "x").exists()


def test_api_only_one_name_and_overrides_as_set_texts(tmp_path):
    res = hevstudy.run(
        str(CYCLES_MIN),
        out=tmp_path / "out",
        jobs=1,
        only="soc_min=0.25",  # one name, not its 12 letters
        overrides=["solver.engine_on_thresholds_kw=[5]"],  # the CLI's --set form
    )
    assert [r["name"] for r in res] == ["soc_min=0.25"]
    study = hevstudy.load_study(CYCLES_MIN, ["components.battery.soc_max=0.75"])
    assert study.components["battery"].soc_max == 0.75


def test_a_row_whose_record_does_not_parse_keeps_its_files(solved, tmp_path):
    from hevstudy.results.store import ResultStore

    out = _copy(solved, tmp_path)
    before = _files(out)
    with sqlite3.connect(out / ResultStore.FILE) as con:
        (job_id,) = con.execute("SELECT id FROM jobs LIMIT 1").fetchone()
        con.execute("UPDATE jobs SET record_json = '{not json' WHERE id = ?", (job_id,))
    from hevstudy.results.store import OutputUnusable

    # the run lock would let the store tidy the folder; a row that does not parse makes the
    # store damaged instead (exit 2, --force sets it aside), and nothing is deleted
    with pytest.raises(OutputUnusable, match="is not JSON"), ResultStore(out, lock=True):
        pass
    assert _files(out) == before


@pytest.mark.parametrize("record_json", ["{not json", "[1]"])
def test_a_store_without_results_json_is_checked_too(cli, solved, tmp_path, record_json):
    from hevstudy.results.store import ResultStore

    out = _copy(solved, tmp_path)
    (out / "results.json").unlink()
    with sqlite3.connect(out / ResultStore.FILE) as con:
        con.execute("UPDATE jobs SET record_json = ?", (record_json,))
    for command in ("report", "plot"):
        code, _, err = cli(command, out)
        assert code == 2, err
        assert str(out / ResultStore.FILE) in err and "internal error" not in err


def test_a_fifo_as_results_json_is_refused_not_read(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    os.mkfifo(out / "results.json")  # reading it would block until a writer comes
    done = subprocess.run(
        [*HEVSTUDY, "report", str(out)], capture_output=True, text=True, timeout=HANG_GUARD_S
    )
    assert done.returncode == 2, done.stderr
    assert "not a regular file" in done.stderr


@pytest.mark.parametrize("column", ["record_json", "params_json", "input_json", "versions_json"])
def test_a_stored_row_whose_json_does_not_parse_is_a_damaged_store(cli, solved, tmp_path, column):
    # on main a run on such a store ended "internal error (JSONDecodeError)", exit 70
    out = _copy(solved, tmp_path)
    with sqlite3.connect(out / "results.sqlite") as db:
        db.execute(f"UPDATE jobs SET {column} = 'not json'")
    code, _out, err = cli("run", str(CYCLES_MIN), "--out", str(out))
    assert code == 2, err
    assert "is not JSON" in err and "--force" in err
    assert "Traceback" not in err
