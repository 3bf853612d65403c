"""Executors: run jobs serially, in local processes, or on a Dask cluster; yield as they finish.

They take jobs and return Solutions; they never touch physics (DESIGN.md).
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from hevstudy.errors import ConfigError
from hevstudy.planner.execute import run_job
from hevstudy.planner.jobs import Job
from hevstudy.results.solution import Solution

Finished = tuple[Job, Solution, float]


def single_threaded() -> None:
    """Keep a worker process to one thread: parallel jobs already use every core, and the DP
    kernel synchronises its threads once per stage, so oversubscription stalls it (docs/dp.md)."""
    for var in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    if "numba" in sys.modules:
        import numba

        numba.set_num_threads(1)


def timed_run(job: Job, file: str | None, one_thread: bool = False) -> tuple[Solution, float]:
    """Worker entry point: solve one job, return the Solution and the wall time [s]."""
    if one_thread:
        single_threaded()
    t0 = time.perf_counter()
    sol = run_job(job, file=file)
    return sol, time.perf_counter() - t0


def default_workers() -> int:
    return max(os.cpu_count() or 1, 1)


def execute(
    jobs: list[Job],
    *,
    executor: str = "process",
    workers: int | None = None,
    address: str | None = None,
    file: str | None = None,
    on_start: Callable[[Job], None] | None = None,
) -> Iterator[Finished]:
    """Run ``jobs``; yield (job, solution, wall_s) in completion order.

    executor: ``serial`` (in this process), ``process`` (a pool of ``workers`` local processes;
    one worker runs in this process), ``dask`` (``address`` of a running scheduler, or a local
    cluster of ``workers`` processes when no address is given).
    """
    if not jobs:
        return
    workers = workers or default_workers()
    if executor == "serial" or (executor == "process" and (workers == 1 or len(jobs) == 1)):
        for job in jobs:
            if on_start:
                on_start(job)
            sol, wall = timed_run(job, file)
            yield job, sol, wall
        return
    if executor == "process":
        yield from _process_pool(jobs, workers, file, on_start)
    elif executor == "dask":
        yield from _dask(jobs, workers, address, file, on_start)
    else:
        raise ConfigError(
            f"unknown executor {executor!r}; expected serial, process or dask", path="--executor"
        )


def _process_pool(jobs, workers, file, on_start) -> Iterator[Finished]:
    ctx = multiprocessing.get_context("spawn")  # no forked solver/numba thread state
    with ProcessPoolExecutor(
        max_workers=min(workers, len(jobs)), mp_context=ctx, initializer=single_threaded
    ) as pool:
        pending: dict[Any, Job] = {}
        queue = list(jobs)
        # keep exactly `workers` jobs in flight so "running" is truthful
        while queue or pending:
            while queue and len(pending) < workers:
                job = queue.pop(0)
                if on_start:
                    on_start(job)
                pending[pool.submit(timed_run, job, file, True)] = job
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                job = pending.pop(fut)
                sol, wall = fut.result()
                yield job, sol, wall


def _dask(jobs, workers, address, file, on_start) -> Iterator[Finished]:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError(
            "the dask executor needs the 'distributed' package",
            path="--executor",
            hint="pip install 'hevstudy[dask]'",
        ) from None
    cluster = None
    if address is None:
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            host="127.0.0.1",
        )
        client = Client(cluster)
    else:
        client = Client(address, timeout=30)
    try:
        futures = {}
        for job in jobs:
            if on_start:
                on_start(job)
            fut = client.submit(timed_run, job, file, True, key=f"hevstudy-{job.id}", pure=False)
            futures[fut] = job
        for fut in as_completed(futures):
            job = futures[fut]
            sol, wall = fut.result()
            yield job, sol, wall
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
