"""Design studies: sweep expansion, job ids, the store, resume (also after SIGKILL), failure
isolation, and the process and Dask executors — on real DP solves of DPM's example at a coarse
grid (about 0.3 s per job)."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from hevstudy.planner.jobs import expand
from hevstudy.schemas.load import load_study_data
from tests.conftest import run_in_process

ROOT = Path(__file__).resolve().parent.parent
DPM = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"


def sweep_study(tmp_path: Path, sweep: dict, **solver) -> Path:
    data = yaml.safe_load(DPM.read_text())
    data["solver"].update({"soc_points": 61, "control_points": 21, **solver})
    data["sweep"] = sweep
    p = tmp_path / "sweep.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_grid_product_zip_and_range():
    data = load_study_data(DPM)
    data["sweep"] = {
        "grid": {
            "components.battery.soc_initial": [0.5, 0.55, 0.6],
            "prices.fuel_eur_per_l": {"start": 1.0, "stop": 2.0, "num": 3},
        }
    }
    jobs = expand(data)
    assert len(jobs) == 9  # 3 x 3 cartesian product
    assert {j.params["prices.fuel_eur_per_l"] for j in jobs} == {1.0, 1.5, 2.0}
    data["sweep"]["combine"] = "zip"
    jobs = expand(data)
    assert [
        (j.params["components.battery.soc_initial"], j.params["prices.fuel_eur_per_l"])
        for j in jobs
    ] == [(0.5, 1.0), (0.55, 1.5), (0.6, 2.0)]


def test_scenarios_and_methods_and_validation():
    data = load_study_data(DPM)
    data["sweep"] = {
        "scenarios": {
            "cheap": {"prices.fuel_eur_per_l": 1.0},
            "dear": {"prices.fuel_eur_per_l": 2.0},
        },
        "grid": {"components.battery.soc_initial": [0.5, 0.6]},
    }
    jobs = expand(data)
    assert [j.name for j in jobs] == [
        "cheap/soc_initial=0.5",
        "cheap/soc_initial=0.6",
        "dear/soc_initial=0.5",
        "dear/soc_initial=0.6",
    ]
    assert jobs[0].study.prices.fuel_eur_per_l == 1.0
    # a sweep value is validated like the file
    data["sweep"] = {"grid": {"components.battery.soc_initial": [0.5, 1.5]}}
    from hevstudy.errors import ConfigError

    with pytest.raises(ConfigError, match="soc_initial"):
        expand(data)


def test_job_ids_are_deterministic_and_content_based():
    data = load_study_data(DPM)
    data["sweep"] = {"grid": {"components.battery.soc_initial": [0.5, 0.6]}}
    a = [j.id for j in expand(data)]
    b = [j.id for j in expand(json.loads(json.dumps(data)))]
    assert a == b and len(set(a)) == 2
    data["prices"]["fuel_eur_per_l"] = 1.234  # a change to the study changes every id
    assert not set(a) & {j.id for j in expand(data)}
    # the id does not depend on the sweep that produced the job
    one = load_study_data(DPM)
    one["components"]["battery"]["soc_initial"] = 0.5
    assert expand(one)[0].id == a[0]


def test_plan_json_ids_match_results(cli, tmp_path):
    study = sweep_study(tmp_path, {"grid": {"components.battery.soc_initial": [0.5, 0.6]}})
    code, out, err = cli("plan", study, "--json")
    assert code == 0, err
    planned = json.loads(out)["jobs"]
    assert [set(j) >= {"id", "name", "params"} for j in planned] == [True, True]
    code, out, err = cli("run", study, "--out", tmp_path / "o", "-j", "1", "-q")
    assert code == 0, err
    ran = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]
    assert [j["id"] for j in planned] == [r["id"] for r in ran]
    assert ran[0]["params"] == {"components.battery.soc_initial": 0.5}


def _finished_at(out: Path) -> dict[str, float]:
    with sqlite3.connect(out / "results.sqlite") as db:
        return dict(db.execute("SELECT id, finished_at FROM jobs").fetchall())


def test_resume_and_change_and_force(cli, tmp_path):
    study = sweep_study(tmp_path, {"grid": {"components.battery.soc_initial": [0.5, 0.55, 0.6]}})
    out = tmp_path / "o"
    assert cli("run", study, "--out", out, "-j", "1", "-q")[0] == 0
    first = _finished_at(out)
    assert len(first) == 3
    assert cli("run", study, "--out", out, "-j", "1", "-q")[0] == 0
    assert _finished_at(out) == first  # nothing solved again
    # change one value of the sweep: only that job runs
    data = yaml.safe_load(study.read_text())
    data["sweep"]["grid"]["components.battery.soc_initial"] = [0.5, 0.55, 0.58]
    study.write_text(yaml.safe_dump(data))
    assert cli("run", study, "--out", out, "-j", "1", "-q")[0] == 0
    now = _finished_at(out)
    assert len(now) == 4 and sum(now.get(k) == v for k, v in first.items()) == 3
    results = json.loads((out / "results.json").read_text())["jobs"]
    assert [r["params"]["components.battery.soc_initial"] for r in results] == [0.5, 0.55, 0.58]
    assert cli("run", study, "--out", out, "-j", "1", "-q", "--force")[0] == 0
    assert all(_finished_at(out)[k] > now[k] for k in [r["id"] for r in results])


def test_failure_is_recorded_and_the_study_goes_on(cli, tmp_path):
    weak = [5.0] * 8  # an engine of 5 N m cannot drive JN1015 with this battery window
    study = sweep_study(
        tmp_path,
        {
            "scenarios": {
                "ok": {},
                "weak": {"components.engine.limits.max_torque_nm": weak},
                "also-ok": {"prices.fuel_eur_per_l": 2.0},
            }
        },
    )
    code, out, err = cli("run", study, "--out", tmp_path / "o", "-j", "1")
    assert code == 1  # documented: some job failed or was infeasible
    assert "Traceback" not in out + err
    recs = {r["name"]: r for r in json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]}
    assert recs["ok"]["status"] == "optimal" and recs["also-ok"]["status"] == "optimal"
    assert recs["weak"]["status"] == "infeasible"
    assert "stage" in recs["weak"]["message"].lower()


def test_process_pool_two_workers(cli, tmp_path):
    study = sweep_study(tmp_path, {"grid": {"components.battery.soc_initial": [0.5, 0.55, 0.6]}})
    code, _out, err = cli("run", study, "--out", tmp_path / "o", "-j", "2")
    assert code == 0, err
    recs = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]
    assert [r["status"] for r in recs] == ["optimal"] * 3
    # plain log lines without a terminal: no control characters
    assert "\x1b" not in err and "[3/3]" in err


def test_dask_local_cluster(cli, tmp_path):
    pytest.importorskip("distributed")
    study = sweep_study(tmp_path, {"grid": {"components.battery.soc_initial": [0.5, 0.6]}})
    code, _out, err = cli(
        "run", study, "--out", tmp_path / "o", "--executor", "dask", "-j", "2", "-q"
    )
    assert code == 0, err
    recs = json.loads((tmp_path / "o" / "results.json").read_text())["jobs"]
    assert [r["status"] for r in recs] == ["optimal"] * 2
    # the same answers as in-process
    code, _out, err = cli("run", study, "--out", tmp_path / "s", "--executor", "serial", "-q")
    serial = json.loads((tmp_path / "s" / "results.json").read_text())["jobs"]
    assert [r["fuel_g"] for r in recs] == pytest.approx([r["fuel_g"] for r in serial], rel=1e-12)


def test_sigkill_loses_no_finished_job(tmp_path):
    values = [0.45 + 0.01 * i for i in range(12)]
    study = sweep_study(tmp_path, {"grid": {"components.battery.soc_initial": values}})
    out = tmp_path / "o"
    cmd = [
        sys.executable,
        "-m",
        "hevstudy.cli.app",
        "run",
        str(study),
        "--out",
        str(out),
        "-j",
        "1",
        "-q",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    db = out / "results.sqlite"
    deadline = time.monotonic() + 120
    n = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists():
            try:
                with sqlite3.connect(db) as c:
                    n = c.execute("SELECT COUNT(*) FROM jobs").fetchone()[0]
            except sqlite3.OperationalError:
                n = 0
            if n >= 2:
                break
        time.sleep(0.05)
    assert proc.poll() is None, "the run finished before it could be killed; make the sweep longer"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    with sqlite3.connect(db) as c:
        kept = dict(c.execute("SELECT id, finished_at FROM jobs").fetchall())
    assert len(kept) >= 2
    for job_id in kept:  # every stored job has its trajectory file
        assert (out / "trajectories" / f"{job_id}.csv").exists()
    # the resume in this process: the kill is the subprocess's business, the resume reads only
    # the folder it left (a fresh interpreter, about 2.5 s of CPU, is not what is checked)
    code, _out, err = run_in_process(*cmd[3:])
    assert code == 0, err
    with sqlite3.connect(db) as c:
        after = dict(c.execute("SELECT id, finished_at FROM jobs").fetchall())
    assert len(after) == 12
    assert all(after[k] == v for k, v in kept.items())  # finished jobs were not solved again


def test_labels_do_not_change_ids_but_content_does():
    data = load_study_data(DPM)
    a = expand(data)[0].id
    data["description"] = "another description"
    data["name"] = "renamed"
    data["components"]["engine"]["source"] = "a better citation"
    assert expand(data)[0].id == a
    data["components"]["engine"]["inertia_kgm2"] = 0.15
    assert expand(data)[0].id != a


def test_extends_merges_over_the_base(tmp_path):
    base = yaml.safe_load(DPM.read_text())
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    (tmp_path / "child.yaml").write_text(
        yaml.safe_dump(
            {
                "extends": "base.yaml",
                "name": "child",
                "solver": {"soc_points": 61},
                "sweep": {"grid": {"components.battery.soc_initial": [0.5, 0.6]}},
            }
        )
    )
    data = load_study_data(tmp_path / "child.yaml")
    assert data["name"] == "child" and data["solver"]["soc_points"] == 61
    assert (
        data["solver"]["control_points"] == base["solver"]["control_points"]
    )  # merged, not replaced
    assert len(expand(data)) == 2


def test_extends_errors(cli, tmp_path):
    (tmp_path / "a.yaml").write_text("extends: b.yaml\nname: a\n")
    (tmp_path / "b.yaml").write_text("extends: a.yaml\nname: b\n")
    code, _out, err = cli("validate", tmp_path / "a.yaml")
    assert code == 2 and "cycle" in err and "extends" in err
    (tmp_path / "c.yaml").write_text("extends: nowhere.yaml\n")
    code, _out, err = cli("validate", tmp_path / "c.yaml")
    assert code == 2 and "not found" in err


def test_a_second_run_on_the_same_folder_stops_with_a_clear_error(cli, tmp_path):
    # a run in progress holds OUT/.hevstudy-run.lock (here: the store opened as `run` opens it);
    # a second `hevstudy run` on OUT must stop before solving anything, with exit code 5
    from hevstudy.results.store import ResultStore

    out = tmp_path / "out"
    study = Path(__file__).parent / "data" / "studies" / "series_min.yaml"
    with ResultStore(out, lock=True):
        code, _, err = cli("run", study, "--out", out, "-q", "--executor", "serial")
        assert code == 5
        assert "another hevstudy run is writing to" in err and "Traceback" not in err
        assert not (out / "results.json").exists()
    # the lock goes with the first run: now the same command runs
    code, _, err = cli("run", study, "--out", out, "-q", "--executor", "serial")
    assert code == 0, err
    assert (out / "results.json").exists()
