"""Every bad input gets a short error naming the file and field path, exit code 2, no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

DATA = Path(__file__).parent / "data" / "studies"
GOOD = yaml.safe_load((DATA / "series_min.yaml").read_text())


def write(tmp_path: Path, name: str, content: bytes | str | dict) -> Path:
    p = tmp_path / name
    if isinstance(content, dict):
        p.write_text(yaml.safe_dump(content))
    elif isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content)
    return p


def edited(**changes) -> dict:
    """GOOD with dotted-path changes applied (value None deletes the key)."""
    import copy

    d = copy.deepcopy(GOOD)
    for path, value in changes.items():
        keys = path.split("__")
        node = d
        for k in keys[:-1]:
            node = node[k]
        if value is None:
            node.pop(keys[-1])
        else:
            node[keys[-1]] = value
    return d


CASES = [
    # (id, file content or None for special cases, expected fragments in stderr)
    ("empty file", "", ["empty file"]),
    ("only a comment", "# nothing\n", ["empty"]),
    ("binary junk", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", ["binary"]),
    ("not utf-8", b"name: \xff\xfe caf\xe9\n", ["UTF-8"]),
    ("invalid yaml", "name: x\ntopology: [series\n", ["invalid YAML", "line"]),
    ("list at top", "- name: x\n- topology: series\n", ["top level is a list", "mapping"]),
    ("scalar at top", "just a string\n", ["top level is a string"]),
    ("unknown key", edited(colour="red"), ["colour", "unknown field"]),
    ("unknown nested key", edited(vehicle__mass_kgs=1), ["vehicle.mass_kgs", "unknown field"]),
    ("wrong type", edited(vehicle__mass_kg="heavy"), ["vehicle.mass_kg", "number"]),
    (
        "negative mass",
        edited(vehicle__mass_kg=-1500),
        ["vehicle.mass_kg", "expected a value in (0, 100000] kg"],
    ),
    ("missing field", edited(topology=None), ["topology", "required"]),
    ("bad topology", edited(topology="diagonal"), ["topology", "series"]),
    ("list where mapping", edited(vehicle=[1, 2]), ["vehicle", "dictionary"]),
    (
        "unknown component type",
        edited(components__motor={"type": "warp_drive"}),
        ["components.motor", "type"],
    ),
    (
        "soc window outside [0,1]",
        edited(components__battery__soc_max=1.4),
        ["components.battery", "outside [0, 1]"],
    ),
    ("soc window empty", edited(components__battery__soc_min=0.8), ["soc_min", "below soc_max"]),
    (
        "negative cells",
        edited(components__battery__cells_series=-3),
        ["components.battery.cells_series"],
    ),
    (
        "concave loss",
        edited(
            components__motor__loss={
                "kind": "quadratic",
                "c0_kw": [0],
                "c1": [0],
                "c2_per_kw": [-1],
            }
        ),
        ["components.motor.loss", "convex"],
    ),
    ("missing egu for series", edited(components__egu=None), ["components", "egu"]),
    ("unknown cycle", edited(cycle={"name": "moon_cycle"}), ["cycle", "moon_cycle"]),
    (
        "two cycle sources",
        edited(cycle={"name": "nedc", "file": "x.csv"}),
        ["cycle", "exactly one"],
    ),
    ("missing cycle file", edited(cycle={"file": "nowhere.csv"}), ["cycle.file", "not found"]),
    (
        "charger at a stop the route lacks",
        edited(
            cycle={"bus_line": {"stop_positions_m": [0, 400, 900], "cruise_speed_kmh": 40}},
            charging={"mode": "stops", "stops": [5], "duration_s": 10},
            components__charger={"type": "charger", "power_kw": 200, "efficiency": 0.92},
        ),
        ["charging.stops", "stop 5", "0..2"],
    ),
    (
        "charging without a charger",
        edited(charging={"mode": "parking"}),
        ["charging.charger", "charger"],
    ),
    (
        "final soc outside battery window",
        edited(solver={"final_soc_min": 0.1, "final_soc_max": 0.5}),
        ["solver.final_soc_min", "SOC window"],
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_study_file(cli, tmp_path, case):
    _, content, fragments = case
    f = write(tmp_path, "study.yaml", content)
    code, out, err = cli("validate", f)
    assert code == 2, err
    assert "Traceback" not in err + out
    assert str(f) in err or "study.yaml" in err
    for frag in fragments:
        assert frag in err, f"{frag!r} not in {err!r}"
    assert len(err.splitlines()) <= 8  # short


def test_missing_file(cli, tmp_path):
    code, _out, err = cli("validate", tmp_path / "nope.yaml")
    assert code == 2 and "file not found" in err and "Traceback" not in err


def test_directory(cli, tmp_path):
    code, _out, err = cli("validate", tmp_path)
    assert code == 2 and "is a directory" in err


def test_bad_override(cli):
    code, _out, err = cli("validate", DATA / "series_min.yaml", "--set", "vehicle.mass_kg=-5")
    assert code == 2 and "vehicle.mass_kg" in err and "(0, 100000] kg" in err
    code, _out, err = cli("validate", DATA / "series_min.yaml", "--set", "novalue")
    assert code == 2 and "PATH=VALUE" in err
    code, _out, err = cli("validate", DATA / "series_min.yaml", "--set", "solver.sop_points=61")
    assert code == 2 and "solver.sop_points" in err and "unknown field" in err


def test_good_override_is_validated_like_the_file(cli):
    code, out, err = cli(
        "validate", DATA / "series_min.yaml", "--set", "vehicle.mass_kg=1600", "--json"
    )
    assert code == 0, err
    assert '"valid": true' in out


def test_bad_cycle_file_in_cycles_show(cli, tmp_path):
    f = write(tmp_path, "c.csv", "time_s,speed_kmh\n0,0\n1,-5\n2,3\n")
    code, _out, err = cli("cycles", "show", f)
    assert code == 2 and "negative" in err.lower() and "Traceback" not in err
    f = write(tmp_path, "d.csv", "time_s,speed_kmh\n0,0\n1,5\n1,3\n")
    code, _out, err = cli("cycles", "show", f)
    assert code == 2 and "increas" in err.lower()
    f = write(tmp_path, "e.csv", "time_s,speed_kmh\n")
    code, _out, err = cli("cycles", "show", f)
    assert code == 2


def test_unknown_cycle_name(cli):
    code, _out, err = cli("cycles", "show", "no_such_cycle")
    assert code == 2 and "no_such_cycle" in err


def test_usage_errors_exit_2(cli):
    code, _out, err = cli("run")
    assert code == 2 and "Missing argument" in err
    code, _out, err = cli("run", DATA / "series_min.yaml", "--bogus")
    assert code == 2 and "No such option" in err
    code, _out, err = cli("report", DATA)  # a folder without results
    assert code == 2 and "results" in err
