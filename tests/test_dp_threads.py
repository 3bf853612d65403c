"""threads="auto": the idle-CPU measurement of the DP engines (hevstudy.dp.engine.idle_cpus).

A solve run under ``watching_load`` marks its end; the next solve in the same thread measures
the idle CPUs over the time since then instead of sleeping for a fresh sample, and counts its
own thread's work in between (done by then) as idle.
"""

from __future__ import annotations

import os
import threading
import time

import pytest

from hevstudy.dp import engine as E


@pytest.fixture
def fresh_load(monkeypatch):
    monkeypatch.setattr(E, "_LOAD", E._LoadWindow())
    return E._LOAD


def test_fresh_sample_is_a_cpu_count(fresh_load):
    idle = E.idle_cpus(0.02)
    if idle is None:
        pytest.skip("no /proc/stat here")
    assert 0.0 <= idle <= (os.cpu_count() or 1)


def test_window_after_a_solve_in_the_same_thread(fresh_load):
    if E._proc_stat() is None:
        pytest.skip("no /proc/stat here")
    with E.watching_load():
        pass
    with E.watching_load():  # the next solve: its own start is the one allowed
        idle = E._window_since_last_solve(0.02)
    assert idle is not None and 0.0 <= idle <= (os.cpu_count() or 1)


def test_window_is_not_used_across_threads_or_overlaps(fresh_load):
    if E._proc_stat() is None:
        pytest.skip("no /proc/stat here")
    with E.watching_load():
        pass
    seen = []

    def other() -> None:
        with E.watching_load():
            seen.append(E._window_since_last_solve(0.02))

    t = threading.Thread(target=other)
    t.start()
    t.join()
    assert seen == [None]  # another thread: a fresh sample
    with E.watching_load():
        pass
    with E.watching_load(), E.watching_load():  # two solves at once
        assert E._window_since_last_solve(0.02) is None


def test_stale_window_is_not_used(fresh_load, monkeypatch):
    if E._proc_stat() is None:
        pytest.skip("no /proc/stat here")
    with E.watching_load():
        pass
    monkeypatch.setattr(E, "LOAD_WINDOW_MAX_AGE_S", -1.0)
    with E.watching_load():
        assert E._window_since_last_solve(0.02) is None


def test_window_arithmetic(fresh_load, monkeypatch):
    """By hand: of 200 jiffies over all CPUs since the mark 50 were idle (n_cpu/4 idle), the
    calling thread worked 0.3 s of the 0.6 s window (0.5 CPU more idle) and a child process
    that ended in it 0.12 s (0.2 CPU more)."""
    n_cpu = os.cpu_count() or 1
    # the last solve ended at t = 10 s, the thread's CPU clock at 1 s, the ended children's at
    # 4 s; one solve has begun since (the one asking) and it is the only one running
    fresh_load.mark = ((100.0, 1000.0), 10.0, threading.get_ident(), 1.0, 1, 4.0)
    fresh_load.started, fresh_load.active = 2, 1
    monkeypatch.setattr(E, "_proc_stat", lambda: (150.0, 1200.0))
    monkeypatch.setattr(E.time, "perf_counter", lambda: 10.6)
    monkeypatch.setattr(E.time, "thread_time", lambda: 1.3)
    monkeypatch.setattr(E, "_children_cpu", lambda: 4.12)
    idle = E._window_since_last_solve(0.03)
    assert idle == pytest.approx(min(n_cpu * 50.0 / 200.0 + 0.3 / 0.6 + 0.12 / 0.6, n_cpu))


def test_children_that_ran_before_the_window_do_not_count(fresh_load, monkeypatch):
    """Found in review: a child that burnt 1 s of CPU before the window and was reaped inside
    a 0.1 s one made a fully busy machine (no idle jiffy) look all idle. By hand: children's
    CPU more than the window's length is not one child's work inside it, so it counts for
    nothing; less, it counts up to the window's busy time (here 0.05 s of a busy 0.1 s)."""
    n_cpu = os.cpu_count() or 1
    fresh_load.mark = ((100.0, 1000.0), 10.0, threading.get_ident(), 1.0, 1, 4.0)
    fresh_load.started, fresh_load.active = 2, 1
    monkeypatch.setattr(E, "_proc_stat", lambda: (100.0, 1200.0))  # no idle jiffy
    monkeypatch.setattr(E.time, "perf_counter", lambda: 10.1)
    monkeypatch.setattr(E.time, "thread_time", lambda: 1.0)
    monkeypatch.setattr(E, "_children_cpu", lambda: 5.0)  # 1 s reaped in a 0.1 s window
    assert E._window_since_last_solve(0.03) == 0.0
    monkeypatch.setattr(E, "_children_cpu", lambda: 4.05)  # 0.05 s: half a CPU of the window
    assert E._window_since_last_solve(0.03) == pytest.approx(min(0.5, n_cpu))


def test_a_subprocess_between_two_solves_counts_as_done_work(fresh_load):
    """A CPU-bound child process run and waited for between two solves (the DP benchmark's
    yardstick did that) is this process's finished work, not another's load: the window
    counts its CPU time as idle, so the measurement exceeds the window's /proc/stat figure by
    about the child's share. Compared with /proc/stat read at the same two moments, so the
    machine's other load cancels out."""
    import subprocess
    import sys

    if E._proc_stat() is None:
        pytest.skip("no /proc/stat here")
    with E.watching_load():
        pass
    t0, a = time.perf_counter(), E._proc_stat()  # the window's start, as the mark has it
    before = E._children_cpu()
    subprocess.run(
        [
            sys.executable,
            "-c",
            "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.4: pass",
        ],
        check=True,
    )
    child = E._children_cpu() - before
    assert child >= 0.35  # the child's own CPU, as the OS accounts it
    # idle time after it, so that the window is longer than the child's CPU: the window
    # counts a child only when its CPU fits in the window's length (a child reaped late must
    # not make a busy machine look idle), and right after a 0.4 s child the CI's fresh clone
    # measured 0.420 s of its CPU in a 0.417 s window (2026-12-25)
    time.sleep(0.3)
    with E.watching_load():
        idle = E._window_since_last_solve(0.0)
        b, wall = E._proc_stat(), time.perf_counter() - t0
    raw = E._idle_between(a, b)
    assert idle is not None and raw is not None
    n_cpu = os.cpu_count() or 1
    # the child's share of the window (its CPU over the window's length) added, up to n_cpu
    assert idle >= min(raw + 0.5 * child / wall, n_cpu - 0.05)
