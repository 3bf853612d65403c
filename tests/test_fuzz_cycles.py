"""A fuzz pass over cycle CSV files through the real ``hevstudy validate``.

Every file here is a mutation of a real cycle (NEDC's first 120 s in the shipped format) or a
hand-written hostile file. Whatever it holds, ``validate`` must answer with exit 0 (a cycle it
can drive) or exit 2 (bad input, the CSV named), never an internal error, a traceback, a line
of the file quoted at length, or a hang. The mutations are drawn from a seeded generator so a
failure reproduces; each case's id names its seed and kind.
"""

from __future__ import annotations

import copy
import random
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
GOOD = yaml.safe_load((ROOT / "tests" / "data" / "studies" / "series_min.yaml").read_text())
NEDC = (ROOT / "cycles" / "nedc.csv").read_text().splitlines()


def _base_lines() -> list[str]:
    """The comment lines, the header and the first 120 s of the shipped NEDC."""
    head = [ln for ln in NEDC if ln.startswith("#")]
    body = [ln for ln in NEDC if not ln.startswith("#")]
    return head + body[:122]  # header, (unit line if any) and about 120 samples


BASE = _base_lines()

HANDWRITTEN: dict[str, str | bytes] = {
    "empty": "",
    "only_bom": "\ufeff",
    "binary": "\x00\x01\x02\xff\xfe" * 50,
    "header_only": "time_s,speed_kmh\n",
    "one_row": "time_s,speed_kmh\n0,0\n",
    "nan_speed": "time_s,speed_kmh\n0,0\n1,nan\n2,0\n",
    "inf_time": "time_s,speed_kmh\n0,0\ninf,10\n",
    "negative_time": "time_s,speed_kmh\n-5,0\n-4,10\n-3,0\n",
    "time_backwards": "time_s,speed_kmh\n0,0\n2,10\n1,20\n3,0\n",
    "repeated_time": "time_s,speed_kmh\n0,0\n1,10\n1,10\n2,0\n",
    "huge_time_step": "time_s,speed_kmh\n0,0\n1e12,10\n2e12,0\n",
    "tiny_time_step": "time_s,speed_kmh\n0,0\n1e-12,10\n2e-12,0\n",
    "negative_speed": "time_s,speed_kmh\n0,0\n1,-50\n2,0\n",
    "huge_speed": "time_s,speed_kmh\n0,0\n1,1e300\n2,0\n",
    "two_speed_columns": "time_s,speed_kmh,speed_mps\n0,0,0\n1,10,9\n2,0,0\n",
    "no_time_column": "speed_kmh\n0\n10\n0\n",
    "semicolons": "time_s;speed_kmh\n0;0\n1;10,5\n2;0\n",
    "ragged": "time_s,speed_kmh\n0,0\n1,10,5,7\n2\n",
    "quoted": 'time_s,speed_kmh\n"0","0"\n"1","1""0"\n',
    "crlf_mixed": "time_s,speed_kmh\r\n0,0\n1,10\r2,0\r\n",
    "nul_in_number": "time_s,speed_kmh\n0,0\n1,1\x000\n2,0\n",
    "long_field": "time_s,speed_kmh\n0," + "9" * 200_000 + "\n",
    "long_header": "t" * 300_000 + ",speed_kmh\n0,0\n",
    "unicode_digits": "time_s,speed_kmh\n0,0\n1,\u0663\u0660\n2,0\n",
    "underscore_digits": "time_s,speed_kmh\n0,0\n1,1_0\n2,0\n",
    "grade_absurd": "time_s,speed_kmh,grade\n0,0,0\n1,10,50\n2,20,0\n3,0,0\n",
    "altitude_nan": "time_s,speed_kmh,altitude_m\n0,0,0\n1,10,nan\n2,0,0\n",
    "charging_text": "time_s,speed_kmh,charging\n0,0,maybe\n1,10,0\n2,0,0\n",
    "latin1": "time_s,speed_km/h \xb5\n0,0\n1,10\n2,0\n".encode("latin-1"),
    "utf16": "time_s,speed_kmh\n0,0\n1,10\n2,0\n".encode("utf-16"),
}


def _mutate(lines: list[str], rng: random.Random) -> tuple[str, str]:
    """One random mutation of ``lines``: (kind, text)."""
    lines = list(lines)
    kind = rng.choice(
        [
            "delete_char",
            "insert_char",
            "swap_lines",
            "drop_line",
            "duplicate_line",
            "replace_number",
            "truncate",
            "insert_junk_line",
            "flip_sign",
        ]
    )
    data_idx = [i for i, ln in enumerate(lines) if ln and ln[0].isdigit()]
    i = rng.choice(data_idx)
    if kind == "delete_char" and lines[i]:
        j = rng.randrange(len(lines[i]))
        lines[i] = lines[i][:j] + lines[i][j + 1 :]
    elif kind == "insert_char":
        j = rng.randrange(len(lines[i]) + 1)
        lines[i] = lines[i][:j] + rng.choice(",;\t\"'e.-+x \x00\u00a0") + lines[i][j:]
    elif kind == "swap_lines":
        k = rng.choice(data_idx)
        lines[i], lines[k] = lines[k], lines[i]
    elif kind == "drop_line":
        del lines[i]
    elif kind == "duplicate_line":
        lines.insert(i, lines[i])
    elif kind == "replace_number":
        cells = lines[i].split(",")
        c = rng.randrange(len(cells))
        cells[c] = rng.choice(
            ["1e308", "-1e308", "nan", "inf", "-0", "0x10", "", "1e-400", "9" * 40]
        )
        lines[i] = ",".join(cells)
    elif kind == "truncate":
        cut = rng.randrange(1, len("\n".join(lines)))
        return kind, "\n".join(lines)[:cut]
    elif kind == "insert_junk_line":
        lines.insert(i, rng.choice(["#", ",,,", "time_s,speed_kmh", "\ufeff0,0", "   "]))
    elif kind == "flip_sign":
        cells = lines[i].split(",")
        c = rng.randrange(len(cells))
        cells[c] = "-" + cells[c]
        lines[i] = ",".join(cells)
    return kind, "\n".join(lines) + "\n"


MUTATIONS = [(seed, *_mutate(BASE, random.Random(seed))) for seed in range(200)]


def _validate(cli, tmp_path: Path, text: str | bytes) -> tuple[int, str, str, Path]:
    csv_file = tmp_path / "trace.csv"
    csv_file.write_bytes(text if isinstance(text, bytes) else text.encode())
    study = copy.deepcopy(GOOD)
    study["cycle"] = {"file": "trace.csv"}
    study_file = tmp_path / "study.yaml"
    study_file.write_text(yaml.safe_dump(study))
    code, out, err = cli("validate", str(study_file))
    return code, out, err, csv_file


def _assert_clean(code: int, out: str, err: str, csv_file: Path) -> None:
    assert code in (0, 2), (code, err[-2000:])
    assert "Traceback" not in out + err
    assert "internal error" not in out + err
    if code == 2:
        assert csv_file.name in err, err
    assert max((len(line) for line in err.splitlines()), default=0) < 600


@pytest.mark.parametrize("name", sorted(HANDWRITTEN))
def test_handwritten_hostile_csv(cli, tmp_path, name):
    code, out, err, csv_file = _validate(cli, tmp_path, HANDWRITTEN[name])
    _assert_clean(code, out, err, csv_file)


@pytest.mark.parametrize(
    ("seed", "kind", "text"), MUTATIONS, ids=[f"{s}-{k}" for s, k, _ in MUTATIONS]
)
def test_mutated_cycle_csv(cli, tmp_path, seed, kind, text):
    code, out, err, csv_file = _validate(cli, tmp_path, text)
    _assert_clean(code, out, err, csv_file)


def test_unmutated_base_validates(cli, tmp_path):
    """The fuzz's starting point is a good cycle: its mutations test refusals, not a broken base."""
    code, _out, err, _ = _validate(cli, tmp_path, "\n".join(BASE) + "\n")
    assert code == 0, err
