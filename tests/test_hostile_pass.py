"""Findings of an independent hostile-input pass over main at 7007714 (issue 22), each a case
that ended in exit 70, a hang or a raw Python exception there, through the real CLI and API."""

from __future__ import annotations

import copy
import json
import shutil
from pathlib import Path

import pytest
import yaml

import hevstudy
from hevstudy.errors import ConfigError
from tests.conftest import copy_results

MIN = Path(__file__).resolve().parent / "data" / "studies" / "series_min.yaml"
LONG = "1" * 5000  # a whole number of 5000 digits: Python's int() refuses more than 4300


@pytest.fixture(scope="module")
def solved(series_min_solved, tmp_path_factory) -> Path:
    """``hevstudy run`` of MIN (the session's run, tests/conftest.py), copied for this module."""
    return copy_results(series_min_solved, tmp_path_factory.mktemp("solved"))


def _bad(code: int, out: str, err: str, *fragments: str) -> None:
    assert code == 2, (code, err)
    assert "Traceback" not in out + err and "internal error" not in err
    for frag in fragments:
        assert frag in err, err


def test_a_5000_digit_number_in_results_json(cli, solved, tmp_path):
    folder = tmp_path / "x"
    folder.mkdir()
    text = '{"study":"s","jobs":[{"id":"a","name":"a","method":"convex","status":"optimal",'
    (folder / "results.json").write_text(text + f'"fuel_l_per_100km":{LONG}}}]}}')
    _bad(*cli("report", str(folder)), "results.json", "JSON cannot read")
    _bad(*cli("compare", str(solved), str(folder)), "results.json")
    with pytest.raises(ConfigError):
        hevstudy.open_results(folder)


def test_a_5000_digit_filter(cli):
    _bad(*cli("plan", str(MIN), "--filter", f"name={LONG}"), "--filter")


def test_a_cycles_folder_name_the_os_refuses(cli, monkeypatch):
    monkeypatch.setenv("HEVSTUDY_CYCLES_DIR", "a" * 300)
    _bad(*cli("cycles", "list"), "HEVSTUDY_CYCLES_DIR")


def test_plot_when_plots_is_a_file(cli, solved, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(solved, out)
    shutil.rmtree(out / "plots", ignore_errors=True)
    (out / "plots").write_text("")
    _bad(*cli("plot", str(out)), str(out / "plots"))


def test_api_overrides_that_contain_themselves_or_repeat_a_list():
    loop: dict = {}
    loop["x"] = loop
    with pytest.raises(ConfigError, match="contains itself"):
        hevstudy.load_study(MIN, {"cycle": loop})
    many: list = [1.0] * 100
    for _ in range(3):
        many = [many] * 100  # 1e8 values sharing one list of 100
    with pytest.raises(ConfigError, match="200000 values"):
        hevstudy.load_study(MIN, {"vehicle.mass_kg": many})


def test_api_nul_in_out_and_missing_jobs(solved):
    with pytest.raises(ConfigError, match="NUL"):
        hevstudy.run(MIN, out="/tmp/a\x00b")
    res = hevstudy.open_results(solved)
    for call in (lambda: res.trajectory("nope"), lambda: res.job("d6ac")):
        with pytest.raises(hevstudy.api.NoSuchJob) as info:
            call()
        assert isinstance(info.value, KeyError) and isinstance(info.value, ConfigError)
        assert "tiny-series" in str(info.value)


@pytest.mark.parametrize(
    ("rows", "column"),
    [
        ("0,0\n1e300,10\n2e300,0\n", "time_s"),  # on 7007714: validate 0, run a Clarabel failure
        ("0,0\n1e-300,10\n2e-300,0\n", "time_s"),  # a numpy overflow warning and 300 digits
        ("0,0,0\n1,10,1e300\n2,0,0\n", "gear"),  # a RuntimeWarning, a garbage gear
    ],
    ids=["huge-time", "tiny-step", "huge-gear"],
)
def test_cycle_clock_and_gear_out_of_range(cli, tmp_path, rows, column):
    header = "time_s,speed_kmh,gear\n" if column == "gear" else "time_s,speed_kmh\n"
    (tmp_path / "c.csv").write_text(header + rows)
    d = copy.deepcopy(yaml.safe_load(MIN.read_text()))
    d["cycle"] = {"file": "c.csv"}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(d))
    _bad(*cli("validate", str(tmp_path / "s.yaml")), "c.csv", f"column {column}")


def test_report_output_takes_its_format_from_the_suffix(cli, solved, tmp_path):
    # on 7007714 --output without --format printed the tables and wrote nothing (exit 0)
    code, _out, err = cli("report", str(solved), "--output", str(tmp_path / "r.tex"))
    assert code == 0, err
    assert "\\begin{table}" in (tmp_path / "r.tex").read_text()
    _bad(*cli("report", str(solved), "--output", "/proc/x"), "/proc/x", "--output file")


def test_an_extends_error_names_the_extending_file(cli, tmp_path):
    child = tmp_path / "child.yaml"
    child.write_text("extends: /etc/passwd\nname: x\n")
    _bad(*cli("validate", str(child)), "/etc/passwd (extended by", str(child))


def test_a_sweep_range_at_the_float_limits(cli):
    # on 7007714: two numpy RuntimeWarnings, then "scale: ... (got nan)"
    grid = "sweep={grid: {components.battery.scale: {start: -1e308, stop: 1e308, num: 3}}}"
    code, out, err = cli("plan", str(MIN), "--set", grid)
    _bad(code, out, err, "beyond what a number holds")
    assert "RuntimeWarning" not in err


def test_control_characters_of_a_foreign_name_do_not_reach_the_terminal(cli, solved, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(solved, out)
    data = json.loads((out / "results.json").read_text())
    data["jobs"][0]["name"] = "\x1b[31mRED\x07"
    (out / "results.json").write_text(json.dumps(data))
    code, text, err = cli("report", str(out))
    assert code == 0, err
    assert "\x1b" not in text and "\x07" not in text and "?[31mRED?" in text


def test_a_validator_message_on_a_list_is_not_suffixed(cli, tmp_path):
    # on 7007714: "... must sum to 1 (...), got 0.5 (got a list)"
    study = tmp_path / "w.yaml"
    cycles_min = MIN.parent / "series_cycles_min.yaml"
    study.write_text(
        f"extends: {cycles_min}\ncycles:\n  - {{name: JN1015, dt_s: 3, weight: 0.2}}\n"
        "  - {name: hwfet, dt_s: 5, weight: 0.3}\n"
    )
    code, out, err = cli("validate", str(study))
    _bad(code, out, err, "must sum to 1", "got 0.5")
    assert "(got a list)" not in err
