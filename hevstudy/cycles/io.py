"""Reading and writing drive-cycle CSV files: our format, FASTSim 2 and 3 layouts, and user files
whose column names say the unit.

Every problem with the input is raised as :class:`hevstudy.errors.ConfigError` naming the file,
the column or row, and a hint; no raw Python exception escapes for bad input.
"""

from __future__ import annotations

import csv
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hevstudy.cycles import clean as cl
from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.files import read_regular_file

MPH_TO_MPS = 0.44704  # exact, international mile / 3600 s
FT_TO_M = 0.3048  # exact, international foot

# Base names (after normalisation, see ``_normalise``) for each quantity.
# "test_time", "target_speed": the EPA dynamometer schedules ("Test Time, secs", "Target Speed, mph")
_TIME_BASES = ("time", "t", "elapsed_time", "test_time")
_SPEED_BASES = ("speed", "v", "velocity", "vehicle_speed", "veh_speed", "target_speed")
_GRADE_BASES = ("grade", "road_grade", "slope")
_ALT_BASES = ("altitude", "elevation", "alt", "elev", "height")

_TIME_UNITS = {
    **dict.fromkeys(("s", "sec", "secs", "second", "seconds"), 1.0),
    **dict.fromkeys(("min", "mins", "minute", "minutes"), 60.0),
    **dict.fromkeys(("h", "hr", "hrs", "hour", "hours"), 3600.0),
}
_SPEED_UNITS = {
    **dict.fromkeys(
        ("mps", "m_s", "m/s", "m_per_s", "meters_per_second", "metres_per_second"), 1.0
    ),
    **dict.fromkeys(
        (
            "kmh",
            "km_h",
            "km/h",
            "kph",
            "kmph",
            "km_per_h",
            "kilometers_per_hour",
            "kilometres_per_hour",
        ),
        1.0 / 3.6,
    ),
    **dict.fromkeys(("mph", "mi_h", "mi/h", "miles_per_hour"), MPH_TO_MPS),
}
# Grade as rise over run; percent is divided by 100; an angle becomes its tangent.
_GRADE_UNITS = {
    **dict.fromkeys(("", "m_m", "m/m", "m_per_m", "fraction", "frac"), "ratio"),
    **dict.fromkeys(("percent", "pct", "%"), "percent"),
    **dict.fromkeys(("deg", "degree", "degrees"), "deg"),
    **dict.fromkeys(("rad", "radian", "radians"), "rad"),
}
_ALT_UNITS = {
    **dict.fromkeys(("", "m", "meter", "meters", "metre", "metres"), 1.0),
    **dict.fromkeys(("ft", "feet", "foot"), FT_TO_M),
}
# Whole column names of known layouts that do not follow the base_unit pattern.
_SPECIAL = {
    "cycsecs": ("time", 1.0),
    "cycmps": ("speed", 1.0),
    "cycgrade": ("grade", "ratio"),
}
# Headers that are a unit alone (``mph``, ``km/h``, ``s``: spreadsheet and logger exports, FASTSim-
# like files). Only units that can name nothing but a speed or a time in seconds: ``h``
# (hours or height), ``min`` and ``m`` (metres or minutes) are not taken alone.
_SPEED_ALONE = {
    **dict.fromkeys(("mps", "m/s"), 1.0),
    **dict.fromkeys(("kph", "kmh", "km/h", "kmph"), 1.0 / 3.6),
    **dict.fromkeys(("mph", "mi/h"), MPH_TO_MPS),
}
_TIME_ALONE = ("s", "sec", "secs", "second", "seconds")
# A grade column must say its unit unless the layout defines it: bare ``grade``/``road_grade``
# is m/m (our format, FASTSim 3); a bare ``slope`` is percent as often as m/m, so it is refused.
_GRADE_NEEDS_UNIT = ("slope",)
#: steepest grade a grade column may hold [m/m] (45 degrees); a percent column read as m/m
#: (named ``grade`` instead of ``grade_percent``) exceeds it on any real hill
MAX_GRADE = 1.0
_MARKS = ("stop", "charging", "gear")
_TRUE = {"1", "true", "yes", "y", "t"}
_FALSE = {"0", "false", "no", "n", "f", ""}

#: Speeds below this count as standstill [m/s]; used by the stats and the operations.
STANDSTILL_MPS = 1e-3
#: a negative speed down to this [km/h] is named as a sensor's noise around standstill in the
#: refusal's hint (a logger's speed noise is a few tenths of a km/h; assumed)
NOISE_NEGATIVE_KMH = 5.0


#: shortest time step a cycle CSV may have [s]: a 10 kHz logger; shorter is a unit error
MIN_STEP_S = 1e-4
#: latest time a cycle CSV may reach [s]: about three years of driving and parking
MAX_TIME_S = 1e8
#: highest gear number a cycle CSV may give [-]: gearboxes have at most a few dozen
MAX_GEAR = 100


def _normalise(name: str) -> str:
    """``'Speed [km/h]'`` -> ``'speed_km/h'``; ``'Grade (%)'`` -> ``'grade_%'``."""
    s = name.strip().strip('"').strip("'").strip().lower()
    s = re.sub(r"[\[\(\{]", " ", s)
    s = re.sub(r"[\]\)\}]", " ", s)
    s = re.sub(r"[\s\-\.,]+", "_", s.strip())  # "Test Time, secs" -> "test_time_secs"
    return re.sub(r"_+", "_", s).strip("_")


def _split_base(norm: str, bases: tuple[str, ...]) -> str | None:
    """The unit part of ``norm`` when it starts with one of ``bases`` (``''`` for none)."""
    for base in sorted(bases, key=len, reverse=True):
        if norm == base:
            return ""
        if norm.startswith(base + "_"):
            return norm[len(base) + 1 :]
    return None


def classify_column(name: str) -> tuple[str, object] | tuple[str, None] | None:
    """What a header names: ``(quantity, unit factor or kind)``, or None if not recognised.

    ``quantity`` is one of ``time``, ``speed``, ``grade``, ``altitude``, ``stop``,
    ``charging``, ``gear``. A recognised quantity with an unrecognised unit gives
    ``(quantity + "?", unit_text)`` so the caller can say what is wrong.
    """
    norm = _normalise(name)
    if norm in _SPECIAL:
        return _SPECIAL[norm]
    if norm in _MARKS:
        return (norm, None)
    if norm in _SPEED_ALONE:
        return ("speed", _SPEED_ALONE[norm])
    if norm in _TIME_ALONE:
        return ("time", 1.0)
    if norm in _GRADE_NEEDS_UNIT:
        return ("grade?", "")
    for qty, bases, units in (
        ("time", _TIME_BASES, _TIME_UNITS),
        ("speed", _SPEED_BASES, _SPEED_UNITS),
        ("grade", _GRADE_BASES, _GRADE_UNITS),
        ("altitude", _ALT_BASES, _ALT_UNITS),
    ):
        unit = _split_base(norm, bases)
        if unit is None:
            continue
        if qty == "time" and unit == "":
            return ("time", 1.0)  # a bare "time" column is taken as seconds (documented)
        if unit in units:
            return (qty, units[unit])
        return (qty + "?", unit)
    return None


def _err(message: str, file: Path, path: str | None = None, hint: str | None = None):
    return ConfigError(message, file=str(file), path=path, hint=hint)


#: the largest cycle file read [bytes]: 64 MB is about 2.7 million rows of our format (the
#: 83,042-step long-haul cycle is 2 MB); a longer cycle is refused by ``limits.cycle_samples``
MAX_CYCLE_FILE_BYTES = 64_000_000
#: longest excerpt of a file's text an error message quotes [characters]
EXCERPT_CHARS = 40


def _excerpt(text: str) -> str:
    """``text`` stripped, cut to ``EXCERPT_CHARS`` (with an ellipsis), quoted."""
    t = text.strip()
    return repr(t if len(t) <= EXCERPT_CHARS else t[:EXCERPT_CHARS] + "...")


def _col(name: str) -> str:
    """A column name for a field path, cut to ``EXCERPT_CHARS``."""
    return name if len(name) <= EXCERPT_CHARS else name[:EXCERPT_CHARS] + "..."


def _read_text(path: Path) -> str:
    if not path.exists() and not path.is_symlink():
        raise _err("cycle file not found", path, hint="check the path, or use a shipped cycle name")
    if path.is_dir():
        raise _err("is a directory, not a cycle file", path, hint="give the path of a .csv file")
    data = read_regular_file(path, max_bytes=MAX_CYCLE_FILE_BYTES, what="a cycle file")
    if not data.strip():
        raise _err("file is empty", path, hint="a cycle file needs a header and >= 2 data rows")
    if b"\x00" in data:
        raise _err("not a text file (contains NUL bytes)", path, hint="give a CSV text file")
    try:
        return data.decode("utf-8-sig")  # the FASTSim 2 files may start with a byte-order mark
    except UnicodeDecodeError as exc:
        raise _err(
            f"not UTF-8 text (bad byte at offset {exc.start})",
            path,
            hint="save the file as UTF-8 CSV",
        ) from None


def _plain_number_text(raw: list[str], col: str, line_no: list[int], path: Path) -> None:
    """ConfigError at the first cell holding a character a number in a CSV never has, although
    Python and numpy parse it: ``_`` (``7_5`` is 75), or any non-ASCII one (Arabic-Indic or
    full-width digits, a no-break space)."""
    joined = "".join(raw)
    if joined.isascii() and "_" not in joined:
        return
    for i, s in enumerate(raw):
        if "_" in s:
            what, hint = "'_' in a number", "write the number without '_' (7_5 would be read as 75)"
        elif not s.isascii():
            what = "a non-ASCII character in a number"
            hint = "write numbers with the ASCII digits 0-9, '.', '-', '+' and 'e' only"
        else:
            continue
        raise _err(what, path, f"line {line_no[i]}, column {_col(col)}", hint=hint)


def _parse_float_column(raw: list[str], col: str, first_line: list[int], path: Path) -> np.ndarray:
    _plain_number_text(raw, col, first_line, path)
    try:
        arr = np.array(raw, dtype=float)
    except ValueError:
        for i, s in enumerate(raw):
            if s.strip() == "":
                raise _err(
                    "missing value (gap in the data)",
                    path,
                    f"line {first_line[i]}, column {_col(col)}",
                    hint="fill the gap or remove the row",
                ) from None
            try:
                float(s)
            except ValueError:
                raise _err(
                    f"not a number: {_excerpt(s)}",
                    path,
                    f"line {first_line[i]}, column {_col(col)}",
                ) from None
        arr = np.array([float(s) for s in raw])
    bad = ~np.isfinite(arr)
    if bad.any():
        i = int(np.argmax(bad))
        raise _err(
            f"non-finite value {_excerpt(raw[i])}",
            path,
            f"line {first_line[i]}, column {_col(col)}",
            hint="NaN/inf are not allowed; fill the gap or remove the row",
        )
    return arr


def _parse_mark_column(raw: list[str], col: str, lines: list[int], path: Path) -> np.ndarray:
    out = np.zeros(len(raw), dtype=bool)
    for i, s in enumerate(raw):
        v = s.strip().lower()
        if v in _TRUE:
            out[i] = True
        elif v not in _FALSE:
            raise _err(
                f"mark must be 0/1 (or true/false), got {_excerpt(s)}",
                path,
                f"line {lines[i]}, column {_col(col)}",
            )
    return out


def grade_from_altitude(distance_m: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
    """Road grade at each sample from altitude over distance travelled.

    Parameters
    ----------
    distance_m : cumulative distance along the road at each sample, non-decreasing [m].
    altitude_m : altitude at each sample [m].

    Returns
    -------
    grade : rise over run at each sample [m/m].

    Notes
    -----
    Samples at the same position (standstill) share one point. The slope ``r = dh/ds`` at each
    distinct position is the second-order finite difference of ``numpy.gradient``; since ``s`` is
    distance along the road, ``r`` is the sine of the road angle and the grade is
    ``r / sqrt(1 - r**2)``. A route that never moves has grade 0.
    Raises ``ValueError`` when ``|r| >= 1`` (altitude changing faster than the distance).
    """
    s = np.asarray(distance_m, dtype=float)
    h = np.asarray(altitude_m, dtype=float)
    s_u, first, inverse = np.unique(s, return_index=True, return_inverse=True)
    if s_u.size < 2:
        return np.zeros_like(s)
    r_u = np.gradient(h[first], s_u)
    if np.any(np.abs(r_u) >= 1.0):
        raise ValueError("altitude changes faster than the distance driven (|dh/ds| >= 1)")
    g_u = r_u / np.sqrt(1.0 - r_u**2)
    return g_u[inverse.ravel()]


def cumulative_distance(time_s: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """Distance travelled at each sample by the trapezoidal rule [m] (0 at the first sample)."""
    d = np.diff(time_s) * 0.5 * (speed_mps[1:] + speed_mps[:-1])
    return np.concatenate(([0.0], np.cumsum(d)))


def read_cycle_csv(
    path: str | os.PathLike,
    *,
    name: str | None = None,
    clip_negative_speed_mps: float = 0.0,
    smooth_speed_s: float | None = None,
    smooth_altitude_m: float | None = None,
) -> Cycle:
    """Read a drive cycle from a CSV file whose header names the columns and their units.

    Recognised layouts: our format (``time_s,speed_kmh|speed_mps,grade`` plus optional
    ``altitude_m, stop, charging, gear`` and ``# key: value`` comment lines on top), FASTSim 2
    (``cycSecs,cycMps,cycGrade,cycRoadType``, with or without a byte-order mark), FASTSim 3
    (``time_seconds,speed_meters_per_second,grade``), any CSV whose column names follow
    ``<quantity>_<unit>`` or are a unit alone (``s,mph``, ``kph;grade_percent``), or with a
    second header line holding only the units (``time,speed`` over ``s,km/h``), separated by
    ``,``, ``;`` or tab, with a decimal comma in ``;`` and tab files (see docs/cycles.md).
    Without a time column, and only when every column is a known one, the samples are 1 s
    apart. Time is shifted to start at 0 [s].

    A measured trace is cleaned when asked, in this order: speeds down to
    ``-clip_negative_speed_mps`` become 0, the speed is smoothed over ``smooth_speed_s``
    (``clean.smooth_segments``: a centred moving average in time, never across charging
    samples), the altitude over ``smooth_altitude_m`` of distance before the grade is derived
    from it. Then a cycle no vehicle can drive is refused, naming the line: a speed above
    ``clean.MAX_SPEED_KMH``, charging marked on a moving sample, an acceleration beyond
    ``clean.MAX_ACCEL_MPS2``, or accelerations that reverse like differentiated noise
    (``clean.noise_reversals``); see docs/cycles.md, "What is refused".

    Parameters
    ----------
    path : the CSV file.
    name : cycle name; default the ``# name:`` comment, else the file stem.
    clip_negative_speed_mps : speeds in [-this, 0) are set to 0 [m/s]; 0 = none.
    smooth_speed_s : width of the speed's moving average [s]; None = no smoothing.
    smooth_altitude_m : width of the altitude's moving average over distance [m]; None = none.

    Returns
    -------
    Cycle with speed [m/s], grade [m/m], time [s]. ``meta`` holds the comment keys, the
    ``file``, the ``layout``, the ``columns`` used and any ``ignored_columns``, and
    ``altitude_m`` when the file has altitude, ``grade_unit`` (the grade column's unit as
    written), ``decimal_mark`` (``","`` when used), ``time_assumed`` (1 Hz samples) and
    ``unit_line`` (the line number of a unit line).
    """
    p = Path(path)
    text = _read_text(p)
    lines = text.splitlines()
    comments, header_idx = _comments_and_header(lines, p)
    title = None
    below = _header_below_title(lines, header_idx)
    if below is not None:
        title, header_idx = lines[header_idx].strip(), below
    header_line = lines[header_idx]
    delim = _delimiter(header_line, header_idx, p)
    header = [h.strip() for h in _csv_row(header_line, delim, p, header_idx)]
    quoted = '"' in text  # spreadsheet exports may quote every field; numbers hold no delimiter
    unit_idx = _unit_line(lines, header_idx, delim)
    named = header
    if unit_idx is not None:
        named = _with_units(header, lines[unit_idx], unit_idx, delim, p)
    cols = _classify_header(named)
    _check_columns(cols, header_line, header_idx, p)
    first_row = header_idx + 1 if unit_idx is None else unit_idx + 1
    table = _read_rows(lines, first_row - 1, delim, quoted, header, cols, p)

    t, v_raw = _time_and_speed(table, cols, clip_negative_speed_mps)
    marks = {
        mark: (table.marks(mark) if mark in cols.used else np.zeros(table.n_rows, dtype=bool))
        for mark in ("stop", "charging")
    }
    v = v_raw
    if smooth_speed_s is not None:
        v = cl.smooth_segments(v_raw, t, smooth_speed_s, keep=marks["charging"])
    _check_plausible(table, t, v_raw, v, marks["charging"])
    meta: dict = dict(comments)
    if title is not None:
        meta["title"] = title
    if "time" not in cols.used:
        meta["time_assumed"] = "1 Hz: no time column, sample k at k s"
    if unit_idx is not None:
        meta["unit_line"] = unit_idx + 1
    if table.decimal_comma:
        meta["decimal_mark"] = ","
    if "grade" in cols.used:
        meta["grade_unit"] = _GRADE_KIND_TEXT[str(cols.used["grade"].unit)]
    if smooth_altitude_m is not None and ("altitude" not in cols.used or "grade" in cols.used):
        raise _err(
            "altitude smoothing asked for, but the grade is not derived from an altitude column"
            + (" (the file's grade column gives it)" if "grade" in cols.used else ""),
            p,
            hint="smooth_altitude_m applies to a file with an altitude column and no grade "
            "column; leave it out for this file",
        )
    alt = None
    if "altitude" in cols.used:
        alt = table.floats("altitude") * cols.factor("altitude")
        if smooth_altitude_m is not None:
            alt = cl.distance_mean(alt, cumulative_distance(t, v), smooth_altitude_m)
        meta["altitude_m"] = alt
    g = _grade(table, cols, t, v, alt)
    cleaning = {
        k: x
        for k, x in (
            ("clip_negative_speed_mps", clip_negative_speed_mps),
            ("smooth_speed_s", smooth_speed_s),
            ("smooth_altitude_m", smooth_altitude_m),
        )
        if x
    }
    if cleaning:
        meta["cleaning"] = cleaning
    gear = _gear(table, cols) if "gear" in cols.used else None

    if t[0] != 0.0:
        meta["time_offset_s"] = float(t[0])
        t = t - t[0]
    meta.update(
        file=str(p),
        layout=_layout(header),
        columns={q: header[c.index] for q, c in cols.used.items()},
    )
    if cols.ignored:
        meta["ignored_columns"] = cols.ignored
    return Cycle(
        name=name or comments.get("name") or p.stem,
        time_s=t,
        speed_mps=v,
        grade=g,
        stop=marks["stop"],
        charging=marks["charging"],
        gear=gear,
        source=comments.get("source", str(p)),
        meta=meta,
    )


_GRADE_KIND_TEXT = {
    "ratio": "m/m",
    "percent": "percent",
    "deg": "degrees",
    "rad": "radians",
}
_DELIM_NAME = {",": "','", ";": "';'", "\t": "tab"}


def _cells(line: str, delim: str) -> list[str]:
    """``line`` split into its CSV fields; split at ``delim`` alone when the csv module refuses
    it (a field over its size limit): for guessing what a line is, never for reading it."""
    try:
        return next(csv.reader([line], delimiter=delim), [])
    except csv.Error:
        return line.split(delim)


def _csv_row(line: str, delim: str, p: Path, idx: int) -> list[str]:
    """``line`` (line ``idx``, 0-based) split into its CSV fields; ConfigError naming the line
    and the column when the csv module refuses it (a field over ``csv.field_size_limit()``)."""
    try:
        return next(csv.reader([line], delimiter=delim), [])
    except csv.Error as exc:
        limit = csv.field_size_limit()
        naive = line.split(delim)
        j = next((j for j, f in enumerate(naive) if len(f) > limit), None)
        where = f"line {idx + 1}" + ("" if j is None else f", column {j + 1}")
        raise _err(
            f"not readable as CSV ({exc})",
            p,
            where,
            hint=f"a cycle file's field is a number or a column name, far below {limit} characters",
        ) from None


def _delimiter(header_line: str, header_idx: int, p: Path) -> str:
    """The field separator the header uses: tab, ``;`` or ``,``.

    Outside quotes, a header with ``;`` and another separator is refused (which one is meant
    cannot be told); tab with ``,`` is tab (names such as ``Test Time, secs``).
    """
    bare = re.sub(r'"[^"]*"', "", header_line)
    found = [d for d in ("\t", ";", ",") if d in bare]
    if ";" in found and len(found) > 1:
        names = " and ".join(_DELIM_NAME[d] for d in found)
        raise _err(
            f"header mixes separators {names}",
            p,
            f"line {header_idx + 1} (header)",
            hint="separate every field by the same character (',', ';' or tab)",
        )
    return found[0] if found else ","


def _names_time_or_speed(line: str) -> bool:
    """Whether ``line``, split at its likeliest separator, names a time or a speed column."""
    bare = re.sub(r'"[^"]*"', "", line)
    delim = next((d for d in ("\t", ";", ",") if d in bare), ",")
    for name in _cells(line, delim):
        c = classify_column(name)
        if c is not None and c[0] in ("time", "speed"):
            return True
    return False


def _header_below_title(lines: list[str], idx: int) -> int | None:
    """The header's index when line ``idx`` is a title above it, else None.

    A title (``FTPCOL.TXT<TAB>Federal Test Procedure`` in the EPA schedules) is one line that
    names no time or speed column, directly above (blank lines aside) one that does.
    """
    if _names_time_or_speed(lines[idx]):
        return None
    nxt = next((i for i in range(idx + 1, len(lines)) if lines[i].strip()), None)
    if nxt is None or lines[nxt].lstrip().startswith("#") or not _names_time_or_speed(lines[nxt]):
        return None
    return nxt


def _is_number(text: str) -> bool:
    """Whether a cell reads as a number (with a decimal point or comma)."""
    try:
        float(text.strip().strip('"').replace(",", "."))
    except ValueError:
        return False
    return True


def _unit_line(lines: list[str], header_idx: int, delim: str) -> int | None:
    """The index of the line after the header when it holds units only (``s,km/h``), else None.

    A unit line is the first non-blank, non-comment line below the header whose cells are all
    text or empty (none a number) and not all empty.
    """
    nxt = next(
        (
            i
            for i in range(header_idx + 1, len(lines))
            if lines[i].strip() and not lines[i].lstrip().startswith("#")
        ),
        None,
    )
    if nxt is None:
        return None
    cells = [c.strip() for c in _cells(lines[nxt], delim)]
    if not any(cells) or any(c and _is_number(c) for c in cells):
        return None
    return nxt


#: what a mark column's (``stop``, ``charging``, ``gear``) unit may be on a unit line
_MARK_UNITS = ("", "-", "1", "0/1", "0_1", "bool", "boolean", "flag")
_BASES = {"time": _TIME_BASES, "speed": _SPEED_BASES, "grade": _GRADE_BASES, "altitude": _ALT_BASES}


def _base_and_unit(name: str, qty: str) -> tuple[str, str | None]:
    """(the quantity's base name in ``name``, the unit ``name`` states or None): ``speed_kmh``
    -> ("speed", "kmh"), ``mph`` -> ("speed", "mph"), a bare ``time`` -> ("time", None)."""
    norm = _normalise(name)
    if norm in _SPECIAL or norm in _SPEED_ALONE or norm in _TIME_ALONE:
        return qty, norm
    unit = _split_base(norm, _BASES[qty])
    base = norm if not unit else norm[: -len(unit) - 1]
    return base, (unit or None)


def _with_units(header: list[str], line: str, idx: int, delim: str, p: Path) -> list[str]:
    """The header's names with the unit line's units put in (``time`` + ``s`` -> ``time_s``).

    A column the reader does not take keeps its name whatever its unit. ConfigError naming the
    file and the line when the unit line has more cells than the header, when a unit is
    unknown for its quantity, or when it contradicts the unit in the column's name.
    """
    units = [c.strip() for c in _csv_row(line, delim, p, idx)]
    at = f"line {idx + 1} (units)"
    if len(units) > len(header) and any(units[len(header) :]):
        raise _err(
            f"unit line has {len(units)} fields, header has {len(header)}",
            p,
            at,
            hint="give one unit per header column (empty where a column has none)",
        )
    units += [""] * (len(header) - len(units))
    out = []
    for name, unit in zip(header, units):
        c = classify_column(name)
        if not unit or c is None:
            out.append(name)
            continue
        qty = c[0].rstrip("?")
        where = f"line {idx + 1}, column {_col(name)}"
        if qty in _MARKS:
            if _normalise(unit) not in _MARK_UNITS:
                raise _err(
                    f"unit {_excerpt(unit)} for the mark column {_excerpt(name)}",
                    p,
                    where,
                    hint="a stop, charging or gear column has no unit: leave it empty or '-'",
                )
            out.append(name)
            continue
        base, stated = _base_and_unit(name, qty)
        combined = f"{base}_{unit}"
        got = classify_column(combined)
        if got is None or got[0] != qty:
            hints = {
                "time": "s, min or h",
                "speed": "m/s, km/h (kph, kmh) or mph",
                "grade": "m/m, %, deg or rad",
                "altitude": "m or ft",
            }
            raise _err(
                f"unknown {qty} unit {_excerpt(unit)} on the unit line",
                p,
                where,
                hint=f"write the {qty} unit as {hints[qty]}",
            )
        if stated is not None and got != c:
            raise _err(
                f"the unit line says {_excerpt(unit)}, the column name says {_excerpt(stated)}",
                p,
                where,
                hint="keep one unit: fix the name or the unit line",
            )
        out.append(name if stated is not None else combined)
    return out


def _comments_and_header(lines: list[str], p: Path) -> tuple[dict[str, str], int]:
    """(the ``# key: value`` comments above the header, the header's line index)."""
    comments: dict[str, str] = {}
    for i, line in enumerate(lines):
        s = line.strip()
        if not s:
            continue
        if s.startswith("#"):
            m = re.match(r"#\s*([A-Za-z_][\w\- ]*?)\s*:\s*(.*)$", s)
            if m:
                comments[m.group(1).strip().lower()] = m.group(2).strip()
            continue
        return comments, i
    raise _err(
        "file has no header line (only comments)",
        p,
        hint="add a header such as time_s,speed_kmh,grade",
    )


@dataclass(frozen=True)
class _Column:
    """A header column a quantity is read from."""

    index: int
    unit: object  # the factor to SI (time, speed, altitude), the grade's kind, None (marks)


@dataclass
class _Columns:
    """What the header's columns are."""

    used: dict[str, _Column] = field(default_factory=dict)  # by quantity, the first column
    extra_speed: list[tuple[int, float]] = field(default_factory=list)  # (index, factor)
    ignored: list[str] = field(default_factory=list)  # names of the columns not read
    unknown_unit: dict[str, tuple[str, object]] = field(default_factory=dict)  # (name, unit)
    unnamed: int = 0  # columns with an empty name

    def factor(self, qty: str) -> float:
        """The factor from the file's unit of ``qty`` to SI."""
        unit = self.used[qty].unit
        assert isinstance(unit, (int, float)), unit  # classify_column gives their factors
        return float(unit)


def _classify_header(header: list[str]) -> _Columns:
    cols = _Columns()
    for j, h in enumerate(header):
        c = classify_column(h)
        if c is None:
            if h:
                cols.ignored.append(h)
            else:
                cols.unnamed += 1
            continue
        qty, unit = c
        if qty.endswith("?"):
            cols.unknown_unit.setdefault(qty[:-1], (h, unit))
            continue
        if qty in cols.used:
            if qty == "speed":
                assert isinstance(unit, (int, float)), unit  # speed units are factors
                cols.extra_speed.append((j, float(unit)))
            cols.ignored.append(h)
            continue
        cols.used[qty] = _Column(j, unit)
    return cols


def _check_columns(cols: _Columns, header_line: str, header_idx: int, p: Path) -> None:
    """ConfigError unless the header has a speed column, a time column (or no column that could
    be one: then the samples are 1 s apart), and every recognised grade or altitude column a
    unit we know."""
    used, unknown_unit = cols.used, cols.unknown_unit
    at_header = f"line {header_idx + 1} (header)"
    if not used and not unknown_unit:
        # nothing on the line names a cycle's column: not a cycle file (perhaps not a CSV at
        # all), so none of its text is quoted back
        raise _err(
            "not a drive-cycle CSV: its first line names no column of a cycle",
            p,
            at_header,
            hint="a cycle file starts (after '# key: value' comments) with a header such as "
            "time_s,speed_kmh,grade (docs/cycles.md); check that the path names a cycle file",
        )
    one_hz = "speed" in used and not cols.ignored and not cols.unnamed
    if "time" not in used and not (one_hz and "time" not in unknown_unit):
        if "time" in unknown_unit:
            h, u = unknown_unit["time"]
            hint = "use time_s, time_min or time_h"
            raise _err(
                f"unknown time unit {_excerpt(str(u))}", p, f"column {_excerpt(h)}", hint=hint
            )
        raise _err(
            "no time column recognised",
            p,
            at_header,
            hint=f"header is {_excerpt(header_line)}; "
            "name the time column time_s (or s, time_min, time_h); without a time column the "
            "samples are taken 1 s apart only when every column is a known one",
        )
    if "speed" not in used:
        if "speed" in unknown_unit:
            h, u = unknown_unit["speed"]
            raise _err(
                f"unknown speed unit {_excerpt(str(u))}" if u else "speed column has no unit",
                p,
                f"column {_excerpt(h)}",
                hint="name the speed column speed_kmh, speed_mps or speed_mph",
            )
        raise _err(
            "no speed column recognised",
            p,
            at_header,
            hint=f"header is {_excerpt(header_line)}; name the speed column speed_kmh, "
            "speed_mps or speed_mph, or by its unit alone: mps, m/s, kph, kmh, km/h, mph",
        )
    for qty in ("grade", "altitude"):
        if qty in unknown_unit and qty not in used:
            h, u = unknown_unit[qty]
            hints = {
                "grade": "grade (m/m), grade_percent, grade_deg or grade_rad",
                "altitude": "altitude_m or altitude_ft",
            }
            raise _err(
                f"unknown {qty} unit {_excerpt(str(u))}" if u else f"{qty} column has no unit",
                p,
                f"column {_excerpt(h)}",
                hint=f"use {hints[qty]}",
            )


@dataclass(frozen=True)
class _Table:
    """The raw text of the columns read, by column index, and each row's line number."""

    path: Path
    header: list[str]
    cols: _Columns
    raw: dict[int, list[str]]
    line_no: list[int]
    decimal_comma: bool = False  # numbers written 1,5 (a ';' or tab separated file)

    @property
    def n_rows(self) -> int:
        return len(self.line_no)

    def column(self, j: int) -> np.ndarray:
        raw = self.raw[j]
        if self.decimal_comma:
            raw = [s.replace(",", ".") for s in raw]
        return _parse_float_column(raw, self.header[j], self.line_no, self.path)

    def floats(self, qty: str) -> np.ndarray:
        return self.column(self.cols.used[qty].index)

    def marks(self, qty: str) -> np.ndarray:
        j = self.cols.used[qty].index
        return _parse_mark_column(self.raw[j], self.header[j], self.line_no, self.path)

    def where(self, qty: str) -> str:
        """``column <name>`` of ``qty`` for an error's path."""
        return f"column {_col(self.header[self.cols.used[qty].index])}"


def _read_rows(
    lines: list[str],
    header_idx: int,
    delim: str,
    quoted: bool,
    header: list[str],
    cols: _Columns,
    p: Path,
) -> _Table:
    """The data rows after the header (blank and comment lines skipped): at least 2."""
    ncol = len(header)
    want = sorted({c.index for c in cols.used.values()} | {j for j, _ in cols.extra_speed})
    raw: dict[int, list[str]] = {j: [] for j in want}
    line_no: list[int] = []
    for i in range(header_idx + 1, len(lines)):
        line = lines[i]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        _check_separator(line, i, delim, ncol, p)
        fields = line.split(delim)
        if quoted:
            fields = [f.strip().strip('"') for f in fields]
        if len(fields) != ncol:
            # Tolerated: a trailing delimiter, and short rows that still hold every used column
            # (ignored trailing columns left empty).
            if len(fields) == ncol + 1 and fields[-1].strip() == "":
                fields = fields[:-1]
            elif len(fields) < ncol and max(want) < len(fields):
                pass
            else:
                raise _err(
                    f"row has {len(fields)} fields, header has {ncol}",
                    p,
                    f"line {i + 1}",
                    hint="every row needs one value per header column",
                )
        for j in want:
            raw[j].append(fields[j])
        line_no.append(i + 1)
    n = len(line_no)
    if n == 0:
        raise _err("no data rows after the header", p, hint="a cycle needs >= 2 samples")
    if n == 1:
        raise _err("a cycle needs at least 2 samples, file has 1", p, f"line {line_no[0]}")
    decimal_comma = delim != "," and _decimal_comma(raw, line_no, header, p)
    return _Table(p, header, cols, raw, line_no, decimal_comma)


def _check_separator(line: str, i: int, delim: str, ncol: int, p: Path) -> None:
    """ConfigError when data line ``i`` (0-based) is separated otherwise than the header."""
    bare = re.sub(r'"[^"]*"', "", line)
    others = [d for d in ("\t", ";", ",") if d != delim and d in bare]
    if delim == ",":
        wrong = others  # a ',' file holds no ';' or tab
    else:
        # ',' is the decimal mark of a ';' or tab file; it separates only when the row has
        # no header separator and splits into as many fields as the header has
        wrong = [d for d in others if d != "," or (delim not in bare and ncol > 1)]
        wrong = [d for d in wrong if d != "," or len(bare.split(",")) == ncol]
    if wrong:
        raise _err(
            f"row separated by {_DELIM_NAME[wrong[0]]}, header by {_DELIM_NAME[delim]}",
            p,
            f"line {i + 1}",
            hint="separate every field by the same character (',', ';' or tab)",
        )


def _decimal_comma(
    raw: dict[int, list[str]], line_no: list[int], header: list[str], p: Path
) -> bool:
    """Whether the numbers of a ``;`` or tab separated file are written with a decimal comma.

    ConfigError when one file uses both marks (``1,5`` and ``1.5``, or ``1.234,5``): whether
    ``1.500`` is 1.5 or 1500 cannot be told.
    """
    comma = dot = None
    for j, cells in raw.items():
        for k, s in enumerate(cells):
            if comma is None and "," in s:
                comma = (k, j)
            if dot is None and "." in s:
                dot = (k, j)
    if comma is None:
        return False
    if dot is not None:
        (kc, jc), (kd, jd) = comma, dot
        raise _err(
            "mixed decimal marks: "
            f"{_excerpt(raw[jc][kc])} at line {line_no[kc]}, "
            f"{_excerpt(raw[jd][kd])} at line {line_no[kd]}",
            p,
            f"line {line_no[max(kc, kd)]}, column {_col(header[jc if kc > kd else jd])}",
            hint="write every number with the same decimal mark, without thousands separators",
        )
    return True


def _time_and_speed(
    table: _Table, cols: _Columns, clip_mps: float
) -> tuple[np.ndarray, np.ndarray]:
    """(time [s], strictly increasing; speed [m/s], >= 0, agreeing with any second speed
    column; speeds down to ``-clip_mps`` set to 0)."""
    p, line_no, where = table.path, table.line_no, table.where("speed")
    if "time" not in cols.used:  # unambiguous: every column is known, none is a time
        t = np.arange(table.n_rows, dtype=float)
    else:
        t = table.floats("time") * cols.factor("time")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise _err(
            f"time does not increase ({t[k]:g} s then {t[k + 1]:g} s)",
            p,
            f"line {line_no[k + 1]}, {table.where('time')}",
            hint="time must be strictly increasing; remove duplicated rows",
        )
    # bounds on the clock, not on the driving: no logger samples faster than MIN_STEP_S, and a
    # cycle past MAX_TIME_S (about 3 years) is a unit or a column error; either would reach the
    # solvers as numbers they cannot scale (a 1e300 s step ended in a Clarabel failure)
    off = (np.abs(t) > MAX_TIME_S) | np.append(False, dt < MIN_STEP_S)
    if off.any():
        k = int(np.argmax(off))
        raise _err(
            f"time {t[k]:.6g} s is outside what a drive cycle spans (steps of at least "
            f"{MIN_STEP_S:g} s, times within {MAX_TIME_S:.3g} s)",
            p,
            f"line {line_no[k]}, {table.where('time')}",
            hint="check the time column's unit (its header names it) and the value there",
        )
    v = table.floats("speed") * cols.factor("speed")
    speed_col = _col(table.header[cols.used["speed"].index])
    for j, f in cols.extra_speed:
        v2 = table.column(j) * f
        if np.max(np.abs(v2 - v)) > 0.01:  # 0.01 m/s covers rounding of a second unit column
            k = int(np.argmax(np.abs(v2 - v)))
            raise _err(
                f"two speed columns disagree ({speed_col} vs {_col(table.header[j])})",
                p,
                f"line {line_no[k]}",
                hint="keep one speed column",
            )
    if np.any(v < -clip_mps):
        k = int(np.argmax(v < -clip_mps))
        hint = "speeds must be >= 0 (a cycle has no reversing)"
        if v[k] >= -NOISE_NEGATIVE_KMH / 3.6:
            hint += (
                "; small negative speeds are a sensor's noise around standstill: "
                "cycle.clip_negative_speed_kmh sets those down to minus its value to 0"
            )
        raise _err(f"negative speed {v[k]:g} m/s", p, f"line {line_no[k]}, {where}", hint=hint)
    return t, np.maximum(v, 0.0)


def _check_plausible(
    table: _Table, t: np.ndarray, v_raw: np.ndarray, v: np.ndarray, charging: np.ndarray
) -> None:
    """ConfigError, naming the line, at the first sample a vehicle cannot drive (docs/cycles.md,
    "What is refused"): ``v_raw`` is the file's speed (negatives clipped), ``v`` the speed the
    cycle keeps (smoothed when asked) [m/s]."""
    p, line_no, where = table.path, table.line_no, table.where("speed")
    fast = v_raw > cl.MAX_SPEED_KMH / 3.6
    if fast.any():
        k = int(np.argmax(fast))
        raise _err(
            f"speed {v_raw[k] * 3.6:g} km/h is above {cl.MAX_SPEED_KMH:g} km/h",
            p,
            f"line {line_no[k]}, {where}",
            hint="no road vehicle drives that fast: check the speed column's unit "
            "(speed_kmh, speed_mps, speed_mph) and the value on that line",
        )
    moving = charging & (v_raw > STANDSTILL_MPS)
    if moving.any():
        k = int(np.argmax(moving))
        j = table.cols.used["charging"].index
        raise _err(
            f"charging marked on a moving sample ({v_raw[k] * 3.6:g} km/h)",
            p,
            f"line {line_no[k]}, column {_col(table.header[j])}",
            hint="a charger is connected only at standstill: mark charging on samples "
            "whose speed is 0",
        )
    dt = np.diff(t)
    a = np.diff(v) / dt
    flips = cl.noise_reversals(t, v)
    noisy = smooth_hint = ""
    first = int(flips[0]) if flips.size else 0
    if flips.size:
        noisy = (
            f"the speed looks like noisy measurements: its acceleration reverses from "
            f"{a[first]:+.2f} to {a[first + 1]:+.2f} m/s^2 from one {dt[first]:g} s step to "
            f"the next at line {line_no[first + 1]} ({flips.size} such reversals; "
            "sample-to-sample noise "
            f"about {cl.step_noise_kmh(v):.2g} km/h)"
        )
        smooth_hint = (
            "smooth the trace: cycle.smooth_speed_s (a centred moving average over that many "
            "seconds; 1-3 s for a 10 Hz logger), with cycle.clip_negative_speed_kmh and "
            "cycle.smooth_altitude_m for the rest of a logger's noise (docs/cycles.md)"
        )
    steep = np.abs(a) > cl.MAX_ACCEL_MPS2
    if steep.any():
        k = int(np.argmax(steep))
        raise _err(
            f"acceleration {a[k]:+.3g} m/s^2 between lines {line_no[k]} and {line_no[k + 1]} "
            f"is beyond the {cl.MAX_ACCEL_MPS2:g} m/s^2 a tyre transmits"
            + (f"; {noisy}" if noisy else ""),
            p,
            f"line {line_no[k + 1]}, {where}",
            hint=smooth_hint
            if noisy
            else "check the time and speed columns' units, and the samples on those lines",
        )
    if noisy:
        peak = int(np.argmax(np.abs(a)))
        raise _err(
            f"{noisy}; differentiated, the noise makes accelerations of up to "
            f"{abs(a[peak]):.3g} m/s^2 (line {line_no[peak + 1]}), which the solvers would "
            "have to power and brake",
            p,
            f"line {line_no[first + 1]}, {where}",
            hint=smooth_hint,
        )


def _grade(
    table: _Table, cols: _Columns, t: np.ndarray, v: np.ndarray, alt: np.ndarray | None
) -> np.ndarray:
    """Grade [m/m]: from a grade column in its unit, else from the altitude, else 0."""
    if "grade" in cols.used:
        g = table.floats("grade")
        kind = cols.used["grade"].unit
        if kind == "percent":
            g = g / 100.0
        elif kind == "deg":
            g = np.tan(np.deg2rad(g))
        elif kind == "rad":
            g = np.tan(g)
        steep = np.abs(g) > MAX_GRADE
        if steep.any():
            k = int(np.argmax(steep))
            raise _err(
                f"grade {g[k]:g} m/m is steeper than 45 degrees",
                table.path,
                f"line {table.line_no[k]}, {table.where('grade')}",
                hint="a grade in percent needs a column named grade_percent (degrees: "
                "grade_deg, radians: grade_rad); a bare grade column is m/m",
            )
        return g
    if alt is not None:
        try:
            return grade_from_altitude(cumulative_distance(t, v), alt)
        except ValueError as exc:
            raise _err(
                str(exc),
                table.path,
                table.where("altitude"),
                hint="smooth the altitude (cycle.smooth_altitude_m in a study), or give a "
                "grade column",
            ) from None
    return np.zeros_like(t)


def _gear(table: _Table, cols: _Columns) -> np.ndarray:
    """The gear column as whole numbers >= 0."""
    j = cols.used["gear"].index
    gf = table.column(j)
    bad = (gf < 0) | (gf != np.round(gf)) | (gf > MAX_GEAR)
    if np.any(bad):
        k = int(np.argmax(bad))
        raise _err(
            f"gear must be a whole number from 0 to {MAX_GEAR}, got {_excerpt(table.raw[j][k])}",
            table.path,
            f"line {table.line_no[k]}, column {_col(table.header[j])}",
        )
    return gf.astype(int)


def _layout(header: list[str]) -> str:
    """Which known layout the header is: fastsim2, fastsim3, epa, hevstudy or generic."""
    norm_header = {_normalise(h) for h in header}
    if "cycsecs" in norm_header:
        return "fastsim2"
    if "time_seconds" in norm_header:
        return "fastsim3"
    if "test_time_secs" in norm_header:
        return "epa"
    if "time_s" in norm_header and ({"speed_kmh", "speed_mps"} & norm_header):
        return "hevstudy"
    return "generic"


def _fmt(x: float) -> str:
    """Shortest text that reads back to the same float; whole numbers without '.0'."""
    if math.isfinite(x) and x == int(x) and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))


def write_cycle_csv(
    cycle: Cycle,
    path: str | os.PathLike,
    *,
    speed_unit: str = "kmh",
    comments: Mapping[str, str] | None = None,
) -> Path:
    """Write ``cycle`` in our CSV format; reads back with :func:`read_cycle_csv` unchanged.

    Parameters
    ----------
    cycle : the cycle.
    path : target file.
    speed_unit : ``"kmh"`` or ``"mps"``; the speed column is ``speed_kmh`` or ``speed_mps``.
    comments : ``# key: value`` lines written above the header; default name and source.

    Columns ``stop``, ``charging`` are written when any mark is set, ``gear`` when present.
    """
    if speed_unit not in ("kmh", "mps"):
        raise ConfigError(
            f"speed_unit must be 'kmh' or 'mps', got {speed_unit!r}", path="speed_unit"
        )
    factor = 3.6 if speed_unit == "kmh" else 1.0
    head = {"name": cycle.name, "source": cycle.source}
    if comments:
        head.update(comments)
    out = [f"# {k}: {v}" for k, v in head.items() if v]
    names = ["time_s", f"speed_{speed_unit}", "grade"]
    cols: list[list[str]] = [
        [_fmt(x) for x in cycle.time_s],
        [_fmt(x * factor) for x in cycle.speed_mps],
        [_fmt(x) for x in cycle.grade],
    ]
    for m in ("stop", "charging"):
        arr = getattr(cycle, m)
        if np.any(arr):
            names.append(m)
            cols.append(["1" if b else "0" for b in arr])
    if cycle.gear is not None:
        names.append("gear")
        cols.append([str(int(g)) for g in cycle.gear])
    out.append(",".join(names))
    out.extend(",".join(row) for row in zip(*cols))
    p = Path(path)
    p.write_text("\n".join(out) + "\n", encoding="utf-8")
    return p
