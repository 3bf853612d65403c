"""The study loader reads what was written or says why not (issue 22): a duplicate key, a YAML
1.1 form that reads as something else, a tag building another type, and any hostile input in a
file, an ``extends`` or a ``--set`` end in exit 2 with the file and the field or line, never in
exit 70 or a traceback. Every test ran against main at 60a53d4 and failed there (noted per
test)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
GOOD = yaml.safe_load(MIN.read_text())
TEXT = MIN.read_text()


def write(tmp_path: Path, text: str, name: str = "study.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def bad_input(cli, *args) -> str:
    code, out, err = cli(*args)
    assert code == 2, (code, err)
    assert "Traceback" not in out + err and "internal error" not in err
    return err


def line_of(text: str, fragment: str) -> int:
    return next(i + 1 for i, line in enumerate(text.splitlines()) if fragment in line)


# -------------------------------------------------------------------------------------------
# duplicate keys
# -------------------------------------------------------------------------------------------


def test_a_duplicate_key_names_both_lines(cli, tmp_path):
    # main: the last mass_kg (1600) won silently
    text = TEXT.replace("  mass_kg: 1500\n", "  mass_kg: 1500\n  mass_kg: 1600\n")
    f = write(tmp_path, text)
    err = bad_input(cli, "validate", f)
    first, second = line_of(text, "mass_kg: 1500"), line_of(text, "mass_kg: 1600")
    assert str(f) in err and "'mass_kg' is given twice" in err
    assert f"line {first}," in err and f"line {second}," in err
    # YAML's merge key (<<) with a merged key given again is an override, not a duplicate:
    # the motor's loss merges the EGU's and gives all its numbers again (the same study)
    egu_loss = "loss: {kind: quadratic, c0_kw: [2.0], c1: [1.5], c2_per_kw: [0.002]}"
    motor_loss = "loss: {kind: quadratic, c0_kw: [0.5], c1: [0.05], c2_per_kw: [0.001]}"
    assert egu_loss in TEXT and motor_loss in TEXT
    merged = TEXT.replace(egu_loss, "loss: &egu " + egu_loss[6:]).replace(
        motor_loss, "loss: {<<: *egu, c0_kw: [0.5], c1: [0.05], c2_per_kw: [0.001]}"
    )
    code, _, err = cli("plan", write(tmp_path, merged, "merged.yaml"))
    assert code == 0, err


def test_a_duplicate_grid_no_longer_drops_jobs(cli, tmp_path):
    # main: the second grid replaced the first: 2 jobs planned of the 2 x 3 = 6 written
    text = TEXT + (
        "sweep:\n"
        "  grid:\n"
        "    components.battery.soc_min: [0.1, 0.2]\n"
        "  grid:\n"
        "    prices.fuel_eur_per_l: [1.5, 2.0, 2.5]\n"
    )
    f = write(tmp_path, text)
    err = bad_input(cli, "plan", f)
    assert "'grid' is given twice" in err
    # written once, the grid is the product: 6 jobs
    ok = write(tmp_path, text.replace("  grid:\n    prices", "    prices"), "ok.yaml")
    code, out, err = cli("plan", ok, "--json")
    assert code == 0, err
    assert len(json.loads(out)["jobs"]) == 6


def test_duplicates_in_a_parent_and_in_a_set_value(cli, tmp_path):
    # main: both were read, the last key winning
    write(tmp_path, TEXT.replace("name: tiny-series", "name: a\nname: b"), "base.yaml")
    child = write(tmp_path, "extends: base.yaml\n", "child.yaml")
    err = bad_input(cli, "validate", child)
    assert "base.yaml" in err and "'name' is given twice" in err
    err = bad_input(cli, "validate", MIN, "--set", "vehicle={mass_kg: 1500, mass_kg: 1}")
    assert "--set vehicle" in err and "'mass_kg' is given twice" in err


# -------------------------------------------------------------------------------------------
# YAML 1.1 forms
# -------------------------------------------------------------------------------------------

YAML11 = [
    # (written, what main read, words of the message)
    ("mass_kg: 23:20", "1400 (base 60)", ["base-60 number 1400", "quote it"]),
    ("mass_kg: 1_500", "1500", ["digits joined by '_'", "write 1500"]),
    ("mass_kg: 01500", "832 (octal)", ["octal number 832", "decimal"]),
    ("mass_kg: 0x5dc", "1500 (hex)", ["hexadecimal number 1500"]),
    ("mass_kg: yes", "1.0 (true)", ["boolean true", "quote it"]),
]


@pytest.mark.parametrize("case", YAML11, ids=[c[0] for c in YAML11])
def test_yaml_11_numbers_and_booleans_are_refused_with_a_hint(cli, tmp_path, case):
    # main: each was read as the number in the middle column, and the study validated
    written, _, words = case
    text = TEXT.replace("mass_kg: 1500", written)
    f = write(tmp_path, text)
    err = bad_input(cli, "validate", f)
    assert str(f) in err and f"line {line_of(text, written)}, column" in err
    for w in words:
        assert w in err, err
    assert "hint:" in err


def test_a_boolean_is_no_number(cli, tmp_path):
    # main: mass_kg: true validated as a 1 kg vehicle, c0_kw: [true] as a 1 kW loss
    text = TEXT.replace("mass_kg: 1500", "mass_kg: true")
    err = bad_input(cli, "validate", write(tmp_path, text))
    assert "vehicle: mass_kg: true/false where a number is expected" in err
    err = bad_input(cli, "validate", MIN, "--set", "components.egu.loss.c0_kw=[true]")
    assert "components.egu.loss: c0_kw: true/false where a number" in err
    # a yes/no field takes them
    code, _, err = cli("validate", MIN, "--set", "solver.accept_inaccurate=true")
    assert code == 0, err


def test_dates_stay_text_and_1e3_is_a_number(cli, tmp_path):
    # main: a plain date became a datetime.date, refused as a description ("valid string")
    text = TEXT.replace("name: tiny-series", "name: tiny-series\ndescription: 2024-05-01")
    text = text.replace("mass_kg: 1500", "mass_kg: 1.5e3")
    code, _, err = cli("validate", write(tmp_path, text))
    assert code == 0, err


def test_non_ascii_digits_in_set_are_not_a_number(cli):
    # main: "١٥e2" (Arabic-Indic digits) matched the --set number pattern: mass 1500, valid
    err = bad_input(cli, "validate", MIN, "--set", "vehicle.mass_kg=١٥e2")
    assert "vehicle.mass_kg" in err and "valid number" in err


# -------------------------------------------------------------------------------------------
# hostile inputs: a fuzz pass through the real CLI
# -------------------------------------------------------------------------------------------

HOSTILE_YAML = [
    TEXT + "description: !!timestamp 99999-12-14\n",
    TEXT + "description: !!timestamp 2001-12-14\n",
    TEXT + "description: !!binary aGVsbG8=\n",
    TEXT + "description: !!set {a, b}\n",
    TEXT + "description: !!omap [a: 1]\n",
    TEXT + "description: !!python/object:os.system ls\n",
    TEXT + 'description: "a\\0b"\n',
    TEXT.replace("cycle: {name: nedc}", 'cycle: {file: "a\\0b.csv"}'),
    TEXT.replace("cycle: {name: nedc}", 'cycle: {name: "nedc\\0"}'),
    TEXT + '"a\\0b": 1\n',
    'extends: "a\\0b.yaml"\n',
    "extends: " + "a" * 5000 + "\n",
    "extends: " + "a/" * 2500 + "x.yaml\n",
    "extends: [a, b]\n",
    "extends: 12\n",
    "extends: /dev/zero\n",
    "extends: .\n",
    "extends: loop.yaml\n",
    TEXT + "sweep: {grid: {prices.fuel_eur_per_l: {start: 1, stop: 2, num: 2.5}}}\n",
    TEXT + "sweep: {grid: {prices.fuel_eur_per_l: {start: 1, stop: 2, num: true}}}\n",
    TEXT + "sweep: {grid: {prices.fuel_eur_per_l: {start: 1, stop: 2, num: .inf}}}\n",
    TEXT + "sweep: {grid: {'a..b': [1]}}\n",
    TEXT + "sweep: {grid: {'cycle.parking[9999999999].at_s': [1]}}\n",
    TEXT + "sweep: {grid: {" + "a" * 5000 + ": [1]}}\n",
    TEXT + "sweep: {scenarios: {s: {'[0]': 1}}}\n",
    TEXT + "sweep: {grid: {method: [dp, dp]}, methods: [dp]}\n",
    TEXT + "on: 1\n",
    TEXT + "? [a, b]\n: 1\n",
    TEXT + "description: *nowhere\n",
    TEXT.replace("mass_kg: 1500", "mass_kg: 1500\n  mass_kg: 1500"),
    TEXT.replace("mass_kg: 1500", "mass_kg: 1:2:3:4:5:6:7:8:9"),
    TEXT.replace("mass_kg: 1500", "mass_kg: ١٥٠٠"),
    TEXT.replace("mass_kg: 1500", "mass_kg: '1500\\x00'"),
    "\ufeff" + TEXT,
    TEXT + "\x85",
]

HOSTILE_SET = [
    "description=a\x00b",
    "cycle.file=a\x00b.csv",
    "cycle={file: a\x00b.csv}",
    "name=" + "x" * 200_000,
    "description=" + "x" * 2_000_000,
    "vehicle.mass_kg=" + "[" * 100,
    "vehicle.mass_kg=" + "{a: " * 100 + "1" + "}" * 100,
    "a..b=1",
    "..=1",
    "components.x[9999999999]=1",
    "cycle.parking[9999999999].at_s=1",
    "cycle.parking[-9999999999999999999999]=1",
    "[0]=1",
    "x=" + "1" * 5000,
    "a" * 5000 + "=1",
    "a\x00b=1",
    "vehicle={mass_kg: 1, mass_kg: 2}",
    "description=!!timestamp 99999-12-14",
    "description=!!python/name:os.system",
    "=",
    "noequals",
    "name=\x01",
    "cycle.name=" + "a" * 5000,
    "cycle={file: /dev/zero}",
    "extends=loop.yaml",
    "method=yes",
    "vehicle.mass_kg=23:20",
    "vehicle.mass_kg=.nan",
    "vehicle.mass_kg=1e999",
    "sweep.grid.x={start: 1, stop: 2, num: 2.5}",
    "cycles=[]",
    "cycles[0].weight=1",
    "description=&a [*a]",
]


def _loop(tmp_path: Path) -> None:
    loop = tmp_path / "loop.yaml"
    if not loop.is_symlink():
        os.symlink("loop.yaml", loop)


def _never_internal(code: int, out: str, err: str, what: str) -> None:
    assert code in (0, 2), (what[:80], code, err[-2000:])
    assert "Traceback" not in out + err, what[:80]
    assert "internal error" not in err, (what[:80], err)
    assert max((len(line) for line in err.splitlines()), default=0) < 600, what[:80]


def test_fuzz_hostile_yaml_files(cli, tmp_path):
    # main: exit 70 (an internal error) on !!timestamp 99999-12-14, a NUL or 5000 characters
    # in extends, an extends symlink loop
    _loop(tmp_path)
    for i, text in enumerate(HOSTILE_YAML):
        f = tmp_path / f"h{i}.yaml"
        f.write_text(text, encoding="utf-8")
        code, out, err = cli("validate", f)
        _never_internal(code, out, err, text[-120:])
        if code == 2:
            assert str(f) in err, (text[-120:], err)


def test_fuzz_hostile_set_values(cli, tmp_path):
    # main: exit 70 on --set description=!!timestamp 99999-12-14
    _loop(tmp_path)
    study = write(tmp_path, TEXT)
    for text in HOSTILE_SET:
        code, out, err = cli("validate", study, "--set", text)
        _never_internal(code, out, err, text)
        if code == 2:
            assert "--set" in err or str(study) in err or "field path" in err, (text[:80], err)


@pytest.mark.parametrize(
    "text,words",
    [
        ("extends: loop.yaml\n", ["extends", "cannot be read"]),
        ('extends: "a\\0b.yaml"\n', ["extends", "NUL"]),
        ("extends: " + "a" * 5000 + "\n", ["extends", "5000 characters"]),
        (TEXT + "description: !!timestamp 99999-12-14\n", ["!!timestamp"]),
    ],
    ids=["symlink loop", "NUL", "5000 characters", "timestamp"],
)
def test_the_exit_70_cases_name_the_file_and_field(cli, tmp_path, text, words):
    # main: exit 70 for each
    _loop(tmp_path)
    f = write(tmp_path, text, "child.yaml")
    err = bad_input(cli, "validate", f)
    assert str(f) in err
    for w in words:
        assert w in err, err
