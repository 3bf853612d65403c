"""A job's id stands for everything that makes its result (issue 22): the cycle however it is
found (``cycle.file``, a path in ``cycle.name``, ``$HEVSTUDY_CYCLES_DIR``, every ``cycles[i]``),
``extends`` parents, and the hevstudy that solves it; ``extends`` reads a parent's cycle files
from the parent's folder; a sweep keeps the method its grid or scenario sets; a range's ``num``
is a whole number. Every test ran against main at 60a53d4 and failed there (noted per test).

The cycles are written here: a 40 s trip, 10 s at 1 m/s^2 up to 36 km/h, 10 s at 36 km/h, 10 s
down, 10 s standing: 50 + 100 + 50 = 200 m; the "edited" cycle doubles the speeds: 400 m.
"""

from __future__ import annotations

import copy
import json
import shutil
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
GOOD = yaml.safe_load(MIN.read_text())

CYCLE_200_M = "time_s,speed_kmh\n0,0\n10,36\n20,36\n30,0\n40,0\n"
CYCLE_400_M = "time_s,speed_kmh\n0,0\n10,72\n20,72\n30,0\n40,0\n"


def study(tmp_path: Path, name: str = "study.yaml", **top) -> Path:
    d = copy.deepcopy(GOOD)
    d.update(top)
    p = tmp_path / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(yaml.safe_dump(d))
    return p


def plan_ids(cli, path: Path, *args: str) -> list[str]:
    code, out, err = cli("plan", path, "--json", *args)
    assert code == 0, err
    return [j["id"] for j in json.loads(out)["jobs"]]


def validated_km(cli, path: Path) -> float:
    code, out, err = cli("validate", path, "--json")
    assert code == 0, err
    return json.loads(out)["cycle"]["distance_km"]


# -------------------------------------------------------------------------------------------
# item 1: stale results
# -------------------------------------------------------------------------------------------


def test_a_cycle_read_by_name_is_solved_again_after_its_csv_is_edited(cli, tmp_path):
    # main: the second run reused the stored record (200 m) with 400 m on disk
    csv = tmp_path / "trip.csv"
    csv.write_text(CYCLE_200_M)
    s = study(tmp_path, cycle={"name": str(csv)})
    out = tmp_path / "out"
    code, _, err = cli("run", s, "--out", out, "-j", "1", "-q")
    assert code == 0, err
    first = json.loads((out / "results.json").read_text())["jobs"]
    assert first[0]["distance_m"] == 200.0
    csv.write_text(CYCLE_400_M)
    code, _, err = cli("run", s, "--out", out, "-j", "1", "-q")
    assert code == 0, err
    second = json.loads((out / "results.json").read_text())["jobs"]
    assert second[0]["id"] != first[0]["id"]
    assert second[0]["distance_m"] == 400.0


def test_a_shipped_name_found_in_hevstudy_cycles_dir_is_part_of_the_id(cli, tmp_path, monkeypatch):
    # main: the same id before and after the CSV in $HEVSTUDY_CYCLES_DIR changed
    lib = tmp_path / "lib"
    lib.mkdir()
    (lib / "trip.csv").write_text(CYCLE_200_M)
    monkeypatch.setenv("HEVSTUDY_CYCLES_DIR", str(lib))
    s = study(tmp_path, cycle={"name": "trip"})
    before = plan_ids(cli, s)
    assert validated_km(cli, s) == 0.2
    (lib / "trip.csv").write_text(CYCLE_400_M)
    assert plan_ids(cli, s) != before
    assert validated_km(cli, s) == 0.4
    # another library folder holding another trip.csv: another cycle, another id
    other = tmp_path / "lib2"
    other.mkdir()
    (other / "trip.csv").write_text(CYCLE_200_M)
    monkeypatch.setenv("HEVSTUDY_CYCLES_DIR", str(other))
    assert plan_ids(cli, s) == before


def test_every_cycle_of_cycles_is_part_of_the_id(cli, tmp_path):
    # main: editing the second cycle (read by name) left the id unchanged
    (tmp_path / "a.csv").write_text(CYCLE_200_M)
    b = tmp_path / "b.csv"
    b.write_text(CYCLE_200_M)
    s = study(
        tmp_path,
        cycle=None,
        cycles=[{"file": "a.csv", "weight": 0.5}, {"name": str(b), "weight": 0.5}],
    )
    before = plan_ids(cli, s)
    b.write_text(CYCLE_400_M)
    after = plan_ids(cli, s)
    assert after != before
    (tmp_path / "a.csv").write_text(CYCLE_400_M)
    assert plan_ids(cli, s) not in (before, after)


def _copy_package(dest: Path) -> Path:
    """hevstudy's package folder alone under ``dest``, as an installed (non-editable) package
    lies in site-packages: no repo, no pyproject around it."""
    pkg = dest / "hevstudy"
    shutil.copytree(ROOT / "hevstudy", pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return pkg


def _plan_with(site: Path, study_file: Path) -> list[str]:
    done = subprocess.run(
        [sys.executable, "-m", "hevstudy.cli.app", "plan", str(study_file), "--json"],
        capture_output=True,
        text=True,
        timeout=120,  # a hang guard: a plan takes about 2 s
        # the shipped cycles from this checkout for both (the copy has no cycles folder)
        env={
            "PYTHONPATH": str(site),
            "PATH": "/usr/bin:/bin",
            "HEVSTUDY_CYCLES_DIR": str(ROOT / "cycles"),
        },
        cwd=site,
    )
    assert done.returncode == 0, done.stderr
    return [j["id"] for j in json.loads(done.stdout)["jobs"]]


def test_the_id_names_the_code_that_solves_it_also_for_an_installed_package(tmp_path):
    # main: a record of an edited hevstudy had the same id and was reused
    s = study(tmp_path)
    site = tmp_path / "site"
    pkg = _copy_package(site)
    same_code = _plan_with(site, s)
    here = _plan_with(ROOT, s)
    assert same_code == here  # the same source in another folder: the same ids
    solve = pkg / "convex" / "solve.py"
    solve.write_text(solve.read_text() + "\n# an edit\n")
    edited = _plan_with(site, s)
    assert edited != here


# -------------------------------------------------------------------------------------------
# item 2: extends reads a parent's files from the parent's folder
# -------------------------------------------------------------------------------------------


def _parent_and_decoy(tmp_path: Path, **top) -> Path:
    """base/base.yaml with ``top`` and base/trip.csv (200 m); child/child.yaml extending it next
    to a decoy child/trip.csv (400 m)."""
    study(tmp_path / "base", "base.yaml", **top)
    (tmp_path / "base" / "trip.csv").write_text(CYCLE_200_M)
    (tmp_path / "child").mkdir()
    (tmp_path / "child" / "trip.csv").write_text(CYCLE_400_M)
    child = tmp_path / "child" / "child.yaml"
    child.write_text("extends: ../base/base.yaml\nname: child\n")
    return child


def test_extends_reads_cycles_files_from_the_parents_folder(cli, tmp_path):
    # main: the decoy next to the child was read (0.4 km)
    child = _parent_and_decoy(tmp_path, cycle=None, cycles=[{"file": "trip.csv", "weight": 1}])
    assert validated_km(cli, child) == 0.2
    # an edit of the parent's CSV changes the child's id, and so does one of the parent itself
    before = plan_ids(cli, child)
    (tmp_path / "base" / "trip.csv").write_text(CYCLE_400_M.replace("72", "54"))
    after_csv = plan_ids(cli, child)
    assert after_csv != before
    parent = tmp_path / "base" / "base.yaml"
    parent.write_text(parent.read_text().replace("mass_kg: 1500", "mass_kg: 1600"))
    assert plan_ids(cli, child) not in (before, after_csv)


def test_extends_reads_the_parents_cycle_file_and_sweep_files_from_its_folder(cli, tmp_path):
    # main: the parent's sweep value trip.csv was read next to the child (0.4 km)
    child = _parent_and_decoy(
        tmp_path,
        cycle={"file": "trip.csv"},
        sweep={"scenarios": {"one": {"cycle.file": "trip.csv"}}},
    )
    assert validated_km(cli, child) == 0.2
    grid = _parent_and_decoy(
        tmp_path / "g", cycle={"name": "nedc"}, sweep={"grid": {"cycle": [{"file": "trip.csv"}]}}
    )
    assert validated_km(cli, grid) == 0.2
    # a file the child names itself (here its own scenario's) stays relative to the child
    own = tmp_path / "child" / "own.yaml"
    own.write_text(
        "extends: ../base/base.yaml\nname: own\nsweep: {scenarios: {one: {cycle.file: trip.csv}}}\n"
    )
    assert validated_km(cli, own) == 0.4


# -------------------------------------------------------------------------------------------
# item 3: sweeps keep their jobs
# -------------------------------------------------------------------------------------------


def _plan(cli, path: Path) -> list[dict]:
    code, out, err = cli("plan", path, "--json")
    assert code == 0, err
    return json.loads(out)["jobs"]


def test_a_method_set_by_a_scenario_or_grid_is_kept(cli, tmp_path):
    # main: both scenarios ran convex and were merged into one job; so were the grid's
    s = study(tmp_path, sweep={"scenarios": {"a-dp": {"method": "dp"}, "b-convex": {}}})
    assert [(j["name"], j["method"]) for j in _plan(cli, s)] == [
        ("a-dp", "dp"),
        ("b-convex", "convex"),
    ]
    g = study(tmp_path, "grid.yaml", sweep={"grid": {"method": ["dp", "convex"]}})
    assert [j["method"] for j in _plan(cli, g)] == ["dp", "convex"]
    # the two ways at once are ambiguous: bad input naming the sweep's methods
    both = study(
        tmp_path, "both.yaml", sweep={"grid": {"method": ["dp"]}, "methods": ["convex", "dp"]}
    )
    code, _, err = cli("plan", both)
    assert code == 2, err
    assert "sweep.methods" in err and "method is set twice" in err


def test_a_range_with_a_fractional_num_is_refused(cli, tmp_path):
    # main: num 2.5 was cut to 2 values without a word
    grid = {"prices.fuel_eur_per_l": {"start": 1.0, "stop": 2.0, "num": 2.5}}
    s = study(tmp_path, sweep={"grid": grid})
    code, _, err = cli("validate", s)
    assert code == 2, err
    assert "sweep.grid.prices.fuel_eur_per_l.num" in err and "whole number" in err
    grid["prices.fuel_eur_per_l"]["num"] = 3.0  # a whole number written as a float is one
    s = study(tmp_path, sweep={"grid": grid})
    assert len(_plan(cli, s)) == 3
