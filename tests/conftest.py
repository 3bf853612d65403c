"""Shared test helpers: run the real CLI in-process and capture its output and exit code."""

from __future__ import annotations

import contextlib
import io
import os
import sys
from pathlib import Path

import pytest

# numba's OpenMP threads wait for each other at every DP stage; libgomp's default wait spins.
# The suite runs one process per core (README: -n 2 on 2 cores), so a DP's second thread
# shares a core with the other worker and the spinning burns it: measured 2026-12-25 at load
# 12, a 12-job DP sweep (tests/test_studies.py) took 10.9 s of CPU spinning, 4.3 s passive,
# 4.1 s on one thread. Passive waiting keeps the threads (and the code paths) the same; set
# here, before numba's thread pool starts, and inherited by every CLI subprocess. A user's
# own setting wins. (The engine does not set it: idle, a passive wait is slower per stage,
# docs/benchmarks.md.)
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

# pytest rewrites the asserts of every test module it imports and caches the result as
# bytecode in tests/__pycache__ (gitignored), unless bytecode writing is off: this machine's
# environment sets PYTHONDONTWRITEBYTECODE=1, so each xdist worker parsed, rewrote and
# compiled all 110 test modules again, measured 2026-12-25: collection 9.0 s of CPU per
# worker, 3.3 s from the cache. Set here, after pytest's own imports and before the test
# modules'; only this process (and the workers, which load this file) writes: the CLI
# subprocesses of the tests inherit the environment unchanged.
sys.dont_write_bytecode = False

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"


def pytest_configure(config: pytest.Config) -> None:
    """The package's bytecode written once before the tests (the controller process only;
    up-to-date files are skipped): the CLI, process-pool and Dask subprocesses of the tests
    inherit PYTHONDONTWRITEBYTECODE=1 on this machine and would otherwise each compile the
    package from source until the workers happen to have written it. A fresh clone's first
    fast lane, measured 2026-12-25: 247 s wall, 441 s user CPU, against 175 s and 310 s for
    its second run."""
    if hasattr(config, "workerinput"):
        return
    import compileall

    compileall.compile_dir(str(ROOT / "hevstudy"), quiet=1, workers=1)


@pytest.fixture
def cli(capsys):
    """cli(*args) -> (exit_code, stdout, stderr) of ``hevstudy ARGS``."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    def run(*args: str) -> tuple[int, str, str]:
        code = guarded(app, [str(a) for a in args])
        out = capsys.readouterr()
        return code, out.out, out.err

    return run


def run_in_process(*args: object) -> tuple[int, str, str]:
    """(exit_code, stdout, stderr) of ``hevstudy ARGS`` run in this process, for fixtures wider
    than a test (capsys is a test's): the CLI's consoles write to ``sys.stdout``/``stderr``."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = guarded(app, [str(a) for a in args])
    return code, out.getvalue(), err.getvalue()


#: the xdist group of the tests that read ``prius_validate`` (one worker validates it once)
PRIUS_VALIDATE = pytest.mark.xdist_group("prius-validate")


@pytest.fixture(scope="session")
def prius_validate() -> tuple[int, str, str]:
    """``hevstudy validate configs/prius_power_split.yaml``, once: its four jobs (dp, ecms,
    convex, convex+dp) each prepared on its three cycles, about 5 s of CPU. Tests that read
    it are marked ``PRIUS_VALIDATE``."""
    return run_in_process("validate", ROOT / "configs" / "prius_power_split.yaml")


#: one engine-on threshold (the shipped search's best region at present prices) keeps a solve of
#: configs/phev_parallel.yaml (the commuter day) to one convex program
PHEV_ONE_THRESHOLD = "solver.engine_on_thresholds_kw=[17.5]"
#: the xdist group of the modules that read ``phev_one_threshold`` (one worker solves it once)
PHEV_DAY = pytest.mark.xdist_group("phev-parallel-17.5")


def solve_phev(*overrides: str):
    """configs/phev_parallel.yaml at ``PHEV_ONE_THRESHOLD`` and ``overrides``, solved in this
    process (the planner's ``solve_job``): its Solution."""
    from hevstudy.planner.execute import solve_job
    from hevstudy.planner.jobs import expand
    from hevstudy.schemas.load import load_study_data

    phev = ROOT / "configs" / "phev_parallel.yaml"
    data = load_study_data(phev, [PHEV_ONE_THRESHOLD, *overrides])
    (job,) = expand(data, file=str(phev), base_dir=phev.parent)
    return solve_job(job)


@pytest.fixture(scope="session")
def phev_one_threshold():
    """``solve_phev()``: the shipped PHEV's day at 17.5 kW with nothing else changed, once for
    tests/test_parked.py and tests/test_price_direction.py (both marked ``PHEV_DAY``)."""
    return solve_phev()


def pytest_collection_modifyitems(config, items):
    """Keep each module that shares a solve between its tests on one xdist worker.

    Under ``--dist loadgroup`` (the README's command) tests without an ``xdist_group`` are
    spread one by one over the workers, so a module-scoped fixture (a shared solve) ran once
    per worker that got one of its tests: measured 2026-12-24 on the whole suite, 13 such
    modules solved theirs twice, about 45 s of CPU time of 560. A module whose tests use a
    fixture of module (or class, package, session) scope defined in the module itself goes
    to one worker as a group named after the module; an explicit ``xdist_group`` mark wins.
    """
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        module = item.nodeid.split("::", 1)[0]
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        if any(d[-1].scope != "function" and d[-1].baseid == module for d in defs if d):
            item.add_marker(pytest.mark.xdist_group(module))


#: a minimal series car on NEDC (numbers assumed, for tests only): one convex job
SERIES_MIN = DATA / "studies" / "series_min.yaml"


def _solved_once(tmp_path_factory, name: str, *args: str) -> Path:
    """``hevstudy run SERIES_MIN ARGS --out DIR -q`` in this process: the results folder."""
    out = tmp_path_factory.mktemp(name) / "out"
    code, _out, err = run_in_process("run", SERIES_MIN, *args, "--out", out, "-q")
    assert code == 0, err
    return out


@pytest.fixture(scope="session")
def series_min_solved(tmp_path_factory) -> Path:
    """``hevstudy run tests/data/studies/series_min.yaml -q``, once per xdist worker: its
    results folder. Four modules read this same run (about 0.7 s of CPU once warm):
    tests/test_hostile_pass.py, test_maps_merged.py, test_plot_formats.py and
    test_report_fixes.py. A test that writes into a results folder (``plot``, a resumed run)
    copies it first (``copy_results``), so each test starts from the folder the run left."""
    return _solved_once(tmp_path_factory, "series-min")


@pytest.fixture(scope="session")
def series_min_convex_dp_solved(tmp_path_factory) -> Path:
    """``series_min_solved`` by ``--set method=convex+dp``: the convex design checked by the
    DP, once per xdist worker (tests/test_co2.py and tests/test_report_fixes.py read it)."""
    return _solved_once(tmp_path_factory, "series-min-convex-dp", "--set", "method=convex+dp")


def copy_results(solved: Path, into: Path) -> Path:
    """A copy of the results folder ``solved`` as ``into/out``, for a test that writes to it."""
    import shutil

    out = into / "out"
    shutil.copytree(solved, out)
    return out


#: the xdist group of tests/test_dp_buffers.py and tests/test_switching.py: one worker solves
#: the reduced bus (``reduced_bus_checked``) once for both
REDUCED_BUS = pytest.mark.xdist_group("city-bus-reduced")
BUS = ROOT / "configs" / "city_bus_buffers.yaml"
#: the two-buffer DP's coarse grid of the reduced bus
BUS_COARSE = {
    "buffer_soc_points": [31, 21],
    "source_points": 9,
    "split_points": 9,
    "brake_points": 4,
}


def reduced_bus(method: str, **solver) -> dict:
    """configs/city_bus_buffers.yaml cut to its first four stops (1.3 km) with one 10 s charge
    at the third, two engine-on thresholds and the seven-short-charges scenario, by ``method``
    with ``solver`` fields: the study's data."""
    import yaml

    data = yaml.safe_load(BUS.read_text())
    bl = data["cycle"]["bus_line"]
    bl["stop_positions_m"] = bl["stop_positions_m"][:4]
    bl["altitude_distance_m"] = [0, 650, 1300]
    bl["altitude_m"] = [10, 20, 18]
    data["charging"]["stops"] = [2]
    data["method"] = method
    data["solver"]["engine_on_thresholds_kw"] = [60, 1000]
    data["solver"].update(solver)
    data["sweep"] = {
        "scenarios": {"seven-short-charges": data["sweep"]["scenarios"]["seven-short-charges"]}
    }
    return data


@pytest.fixture(scope="session")
def reduced_bus_checked():
    """``reduced_bus("convex+dp", options=BUS_COARSE)`` solved once: (job, Solution), the convex
    design and its DP check. tests/test_switching.py fixes its design from the same convex
    record (the convex does not read the DP's options: the same program as ``method: convex``);
    both modules are marked ``REDUCED_BUS``."""
    from hevstudy.planner.execute import solve_job
    from hevstudy.planner.jobs import expand

    (job,) = expand(reduced_bus("convex+dp", options=BUS_COARSE), base_dir=BUS.parent)
    return job, solve_job(job)
