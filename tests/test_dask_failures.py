"""Dask failures with a real distributed cluster (issue 14): a worker lost mid-job, every worker
gone, a scheduler that is not there. Each says so, keeps what finished, and never hangs."""

from __future__ import annotations

import os
import signal
import socket
import threading
import time
from pathlib import Path

import pytest
import yaml

distributed = pytest.importorskip("distributed")

from hevstudy.planner.executors import ExecutorUnavailable, execute  # noqa: E402
from hevstudy.planner.run import plan_jobs  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SERIES_MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"


def _jobs(tmp_path: Path, n: int = 1):
    data = yaml.safe_load(SERIES_MIN.read_text())
    data["cycle"] = {"name": "jn1015"}
    if n > 1:
        data["sweep"] = {"grid": {"components.battery.soc_min": [0.2 + 0.05 * i for i in range(n)]}}
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(data))
    return plan_jobs(path, None)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    with pytest.raises(ExecutorUnavailable) as info:
        list(execute(_jobs(tmp_path), executor="dask", address=address, connect_timeout_s=1.0))
    assert address in str(info.value) and "dask scheduler" in str(info.value)
    assert info.value.exit_code == 6


def test_unreachable_scheduler_exit_code_in_the_cli(cli, tmp_path):
    """A malformed address fails at once (no connection attempt): exit 6, no traceback."""
    study = tmp_path / "s.yaml"
    study.write_text(SERIES_MIN.read_text())
    code, _out, err = cli(
        "run", study, "--out", tmp_path / "o", "--executor", "dask", "--address", "nowhere:x"
    )
    assert code == 6, err
    assert "cannot reach the Dask scheduler at nowhere:x" in err and "Traceback" not in err


def test_no_worker_stops_the_run_and_says_so(tmp_path):
    events: list[str] = []
    with (
        distributed.LocalCluster(
            n_workers=0, processes=True, dashboard_address=None, host="127.0.0.1"
        ) as cluster,
        pytest.raises(ExecutorUnavailable) as info,
    ):
        list(
            execute(
                _jobs(tmp_path, 2),
                executor="dask",
                address=cluster.scheduler_address,
                on_event=events.append,
                no_worker_timeout_s=1.0,
            )
        )
    assert "every Dask worker is gone; 2 job(s) not solved, 0 finished and kept" in str(info.value)
    assert any("no Dask worker left" in e for e in events)


@pytest.mark.slow
def test_lost_worker_is_reported_and_its_job_solved_elsewhere(tmp_path):
    """Two workers, one job: the worker that runs it is killed (SIGKILL) while solving; the
    scheduler hands the job to the other, the run reports the loss and the job is optimal."""
    jobs = _jobs(tmp_path)
    key = f"hevstudy-{jobs[0].id}"
    events: list[str] = []
    killed: list[str] = []
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    ) as cluster:
        watcher = distributed.Client(cluster)
        pids = watcher.run(os.getpid)

        def kill_the_runner() -> None:
            end = time.monotonic() + 120
            while time.monotonic() < end and not killed:
                for worker, keys in watcher.processing().items():
                    if key in keys:
                        time.sleep(0.5)  # it has started: importing or solving
                        os.kill(pids[worker], signal.SIGKILL)
                        killed.append(worker)
                        return
                time.sleep(0.05)

        thread = threading.Thread(target=kill_the_runner, daemon=True)
        thread.start()
        out = list(
            execute(
                jobs, executor="dask", address=cluster.scheduler_address, on_event=events.append
            )
        )
        thread.join()
        watcher.close()
    assert killed, "the job was never seen running"
    assert [sol.status for _job, sol, _wall in out] == ["optimal"]
    assert any(killed[0] in e and "lost" in e for e in events), events
