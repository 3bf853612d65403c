"""Cycles no vehicle can drive, CSV text Python reads too eagerly, and a measured logger trace:
refused at ``validate`` (exit 2, the file, the field or line, a hint), and the cleaning options
a logger's user needs (issue 22). Every case passed ``validate`` on main (60a53d4) and then
failed at run time, ran on wrong numbers, or ended in exit 70; measured there.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.cycles import clean, read_cycle_csv
from hevstudy.errors import ConfigError

ROOT = Path(__file__).resolve().parent.parent
GOOD = yaml.safe_load((ROOT / "tests" / "data" / "studies" / "series_min.yaml").read_text())
HEADER = "time_s,speed_kmh,grade\n"


def study(tmp_path: Path, **cycle) -> Path:
    """series_min.yaml with ``cycle:`` replaced, written next to the cycle files."""
    d = copy.deepcopy(GOOD)
    d["cycle"] = cycle
    p = tmp_path / "study.yaml"
    p.write_text(yaml.safe_dump(d))
    return p


def csv_file(tmp_path: Path, text: str, name: str = "c.csv") -> Path:
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


def assert_refused(code: int, err: str, *fragments: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err and "internal error" not in err, err
    assert "hint:" in err, err
    for frag in fragments:
        assert frag in err, f"{frag!r} not in {err!r}"


# -------------------------------------------------------------------------------------------
# item 1: validate passed, run failed internally
# -------------------------------------------------------------------------------------------


def test_cycle_that_never_moves_is_refused_at_validate(cli, tmp_path):
    csv_file(tmp_path, HEADER + "".join(f"{k},0,0\n" for k in range(20)))
    code, _out, err = cli("validate", study(tmp_path, file="c.csv"))
    assert_refused(code, err, "study.yaml", "cycle.file", "never moves")


def test_dt_s_that_leaves_no_motion_is_refused_at_validate(cli, tmp_path):
    # NEDC lasts 1180 s (cycles/nedc.csv) and starts and ends at rest: a 100000 s step keeps
    # only its two end samples, both at 0 km/h
    code, _out, err = cli("validate", study(tmp_path, name="nedc", dt_s=100000))
    assert_refused(code, err, "study.yaml", "cycle.dt_s", "no motion")


# -------------------------------------------------------------------------------------------
# item 2: CSV text that float() accepts, and the csv module's field size limit
# -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cell", "what"),
    [
        ("7_5", "'_' in a number"),  # float("7_5") == 75.0
        ("\u0663\u0660", "non-ASCII"),  # Arabic-Indic 3 0: float() reads 30.0
        ("\uff15", "non-ASCII"),  # full-width 5: float() reads 5.0
    ],
)
def test_number_python_reads_but_no_csv_writes_is_refused(cli, tmp_path, cell, what):
    csv_file(tmp_path, HEADER + f"0,0,0\n1,{cell},0\n2,0,0\n")
    code, _out, err = cli("validate", study(tmp_path, file="c.csv"))
    assert_refused(code, err, "c.csv", what, "line 3, column speed_kmh")


@pytest.mark.parametrize("where", ["header", "unit line"])
def test_field_over_the_csv_size_limit_is_refused_with_its_line(cli, tmp_path, where):
    big = "x" * (131072 + 10)  # csv.field_size_limit() is 131072 by default
    if where == "header":
        text = f'time_s,speed_kmh,"{big}"\n0,0,1\n1,5,1\n2,0,1\n'
        at = "line 1, column 3"
    else:  # the line below the header holds text only: read as the units
        text = f'time,speed\ns,"{big}"\n0,0\n1,5\n2,0\n'
        at = "line 2, column 2"
    csv_file(tmp_path, text)
    code, _out, err = cli("validate", study(tmp_path, file="c.csv"))
    assert_refused(code, err, "c.csv", at, "field larger than field limit")
    assert big not in err


# -------------------------------------------------------------------------------------------
# item 3: impossible cycles
# -------------------------------------------------------------------------------------------


def test_charging_on_a_moving_sample_is_refused(cli, tmp_path):
    # line 4 is the first sample marked charging while driving (45 km/h)
    text = "time_s,speed_kmh,grade,charging\n0,0,0,1\n1,0,0,1\n2,45,0,1\n3,20,0,0\n4,0,0,0\n"
    csv_file(tmp_path, text)
    code, _out, err = cli("validate", study(tmp_path, file="c.csv"))
    assert_refused(
        code, err, "c.csv", "line 4, column charging", "charging marked on a moving sample"
    )


def test_speed_above_the_bound_is_refused(cli, tmp_path):
    csv_file(tmp_path, HEADER + "0,0,0\n1,1e6,0\n2,0,0\n")
    code, _out, err = cli("validate", study(tmp_path, file="c.csv"))
    assert_refused(code, err, "c.csv", "line 3, column speed_kmh", "above 500 km/h", "unit")


def test_acceleration_above_the_bound_is_refused_and_the_race_laps_pass(cli, tmp_path):
    # 0 -> 100 km/h in one 1 s step: 27.8 m/s^2, beyond the 15 m/s^2 bound, and no reversal
    # (it stays at 100 km/h): a unit or time-column mistake, not noise
    csv_file(tmp_path, HEADER + "0,0,0\n1,100,0\n2,100,0\n3,100,0\n")
    code, _out, err = cli("validate", study(tmp_path, file="c.csv"))
    assert_refused(code, err, "c.csv", "line 3, column speed_kmh", "+27.8 m/s^2", "units")
    assert "noisy" not in err
    # the shipped race laps brake at 10.2 and 10.7 m/s^2 (measured): below the bound
    for lap in ("magny_cours_lap", "magny_cours_lap_aggressive"):
        c = read_cycle_csv(ROOT / "cycles" / f"{lap}.csv")
        peak = np.max(np.abs(np.diff(c.speed_mps) / np.diff(c.time_s)))
        assert 10.0 < peak < clean.MAX_ACCEL_MPS2


# -------------------------------------------------------------------------------------------
# item 4: a real logger trace (10 Hz, speed noise 0.4 km/h, altitude noise 1.5 m)
# -------------------------------------------------------------------------------------------

DT_S = 0.1  # 10 Hz, the logger
SPEED_NOISE_KMH = 0.4  # the issue's
ALTITUDE_NOISE_M = 1.5  # the issue's


def logger_trace(path: Path, *, negative: bool = True, altitude: bool = True) -> Path:
    """One urban trip at 10 Hz: 10 s at rest, a raised-cosine acceleration to 50 km/h (peak
    1.5 m/s^2), 40 s cruise, the mirror braking, 10 s at rest (97 s); a 5 m hill of 1 km
    wavelength; Gaussian noise of SPEED_NOISE_KMH and ALTITUDE_NOISE_M (seeded). ``negative``:
    the logger reports the noise's negative speeds at rest, else their magnitude (a GPS);
    ``altitude``: with the altitude column."""
    v_top, a_peak = 50 / 3.6, 1.5
    t_acc = 2 * v_top / a_peak  # a raised cosine's mean is half its peak: 18.5 s
    tt = np.arange(round(t_acc / DT_S)) * DT_S
    ramp = v_top * (1 - np.cos(np.pi * tt / t_acc)) / 2
    rest = np.zeros(round(10 / DT_S))
    v = np.concatenate([rest, ramp, np.full(round(40 / DT_S), v_top), ramp[::-1], rest, [0.0]])
    t = np.arange(v.size) * DT_S
    s = np.concatenate(([0.0], np.cumsum(np.diff(t) * 0.5 * (v[1:] + v[:-1]))))
    rng = np.random.default_rng(22)
    v_kmh = v * 3.6 + rng.normal(0.0, SPEED_NOISE_KMH, v.size)
    if not negative:
        v_kmh = np.abs(v_kmh)
    h = 100 + 5 * np.sin(2 * np.pi * s / 1000) + rng.normal(0.0, ALTITUDE_NOISE_M, v.size)
    if altitude:
        rows = "".join(f"{a:.1f},{b:.2f},{c:.2f}\n" for a, b, c in zip(t, v_kmh, h))
        path.write_text("time_s,speed_kmh,altitude_m\n" + rows)
    else:
        path.write_text(
            "time_s,speed_kmh\n" + "".join(f"{a:.1f},{b:.2f}\n" for a, b in zip(t, v_kmh))
        )
    return path


def test_logger_trace_names_the_noise_and_the_options_that_fix_it(cli, tmp_path):
    logger_trace(tmp_path / "log.csv")
    # as logged: negative speeds at rest, named as sensor noise with the clip option
    code, _out, err = cli("validate", study(tmp_path, file="log.csv"))
    assert_refused(code, err, "log.csv", "negative speed", "cycle.clip_negative_speed_kmh")
    # clipped: the speed noise, differentiated over 0.1 s steps, is sqrt(2) * 0.4 / 3.6 / 0.1
    # = 1.57 m/s^2 rms; its reversals beyond +-2 m/s^2 are named, with the smoothing option
    code, _out, err = cli("validate", study(tmp_path, file="log.csv", clip_negative_speed_kmh=2))
    assert_refused(code, err, "log.csv", "noisy measurements", "reverses", "cycle.smooth_speed_s")
    # the speed smoothed over 2 s (21 samples: its step noise drops to about 0.08 m/s^2): the
    # altitude noise of 1.5 m over the 1.4 m a 10 Hz sample covers at 50 km/h is next
    code, _out, err = cli(
        "validate",
        study(tmp_path, file="log.csv", clip_negative_speed_kmh=2, smooth_speed_s=2),
    )
    assert_refused(code, err, "log.csv", "altitude", "cycle.smooth_altitude_m")


def test_gps_trace_without_negative_speeds_names_the_noise_not_the_machines(cli, tmp_path):
    # on main this validated and the run ended infeasible ("the cycle needs ... kW"), with a
    # hint about machine sizes
    logger_trace(tmp_path / "log.csv", negative=False, altitude=False)
    code, _out, err = cli("validate", study(tmp_path, file="log.csv"))
    assert_refused(code, err, "log.csv", "noisy measurements", "cycle.smooth_speed_s")
    assert "kW" not in err


def test_logger_trace_with_the_cleaning_options_runs(cli, tmp_path):
    logger_trace(tmp_path / "log.csv")
    # 2 km/h clips the noise's negatives (5 sigma of 0.4 km/h); 200 m of distance leave a
    # grade noise of about sqrt(2) * 1.5 / 200 = 1 % (clean.distance_mean)
    opts = dict(clip_negative_speed_kmh=2, smooth_speed_s=2, smooth_altitude_m=200)
    f = study(tmp_path, file="log.csv", **opts)
    code, out, err = cli("validate", f, "--json")
    assert code == 0, err
    summary = json.loads(out)
    # the trip is 2 x 18.5 s of ramps at a mean 25 km/h plus 40 s at 50 km/h: 812.5 m;
    # smoothing leaves the distance within 2 % (noise at rest clipped to >= 0 adds creep)
    assert summary["cycle"]["distance_km"] == pytest.approx(0.8125, rel=0.02)
    code, out, err = cli("run", f, "--out", tmp_path / "out", "--quiet", "--json")
    assert code == 0, err
    (rec,) = json.loads(out)["jobs"]
    assert rec["status"] == "optimal"


def test_cleaning_is_refused_where_it_cannot_apply(cli, tmp_path):
    csv_file(tmp_path, HEADER + "0,0,0\n1,5,0\n2,0,0\n")
    code, _out, err = cli("validate", study(tmp_path, file="c.csv", smooth_altitude_m=100))
    assert_refused(code, err, "c.csv", "altitude smoothing asked for")
    bus = {"stop_positions_m": [0, 500], "cruise_speed_kmh": 30}
    code, _out, err = cli("validate", study(tmp_path, bus_line=bus, smooth_speed_s=2))
    assert code == 2 and "smooth_speed_s" in err, err


def test_smoothing_never_moves_a_charging_sample(tmp_path):
    # 10 s charging at rest, then 1 m/s^2 from 0 for 10 s at 10 Hz: a window reaching into
    # the charging run would set its last samples moving (0.25 m/s at a 2 s window)
    t = np.arange(0, 20.01, 0.1)
    v_kmh = np.where(t > 10, (t - 10) * 3.6, 0.0)
    rows = "".join(f"{a:.1f},{b:.3f},0,{int(a <= 10)}\n" for a, b in zip(t, v_kmh))
    p = csv_file(tmp_path, "time_s,speed_kmh,grade,charging\n" + rows)
    c = read_cycle_csv(p, smooth_speed_s=2.0)
    assert np.all(c.speed_mps[c.charging] == 0.0)
    # the ramp itself is unchanged: a centred window on a straight line (to the 3 decimals)
    np.testing.assert_allclose(c.speed_mps, v_kmh / 3.6, atol=1e-3)


def test_moving_average_keeps_a_ramp_and_the_ends():
    # a centred window on a ramp averages to the ramp itself (symmetric about each sample)
    t = np.arange(0.0, 10.01, 0.1)
    x = 3.0 * t
    np.testing.assert_allclose(clean.moving_average(x, t, 2.0), x, atol=1e-12)
    # white noise of sigma 1 over a 2 s window at 10 Hz (21 samples): sigma / sqrt(21) = 0.22
    noise = np.random.default_rng(1).normal(0.0, 1.0, 100_001)
    tn = np.arange(noise.size) * 0.1
    assert np.std(clean.moving_average(noise, tn, 2.0)) == pytest.approx(
        1 / math.sqrt(21), rel=0.05
    )


def test_distance_mean_slope_is_bounded_when_creeping():
    # 10 samples at rest then creeping 1 mm per sample: a mean over samples or time would
    # divide the 1.5 m noise by 1 mm; over distance the slope stays below range / window
    s = np.concatenate([np.zeros(10), np.arange(1, 2001) * 1e-3, 2.0 + np.arange(1, 501) * 1.4])
    h = np.random.default_rng(2).normal(0.0, 1.5, s.size)
    m = clean.distance_mean(h, s, 200.0)
    s_u, first = np.unique(s, return_index=True)
    slope = np.diff(m[first]) / np.diff(s_u)
    assert np.max(np.abs(slope)) <= (h.max() - h.min()) / 100.0  # the half window at the start
    # a linear altitude keeps its slope where the window fits inside the route
    lin = clean.distance_mean(0.05 * s, s, 200.0)
    inside = (s > 100.0) & (s < s[-1] - 100.0)
    np.testing.assert_allclose(lin[inside], 0.05 * s[inside], atol=1e-9)


# -------------------------------------------------------------------------------------------
# item 5: a file that is not a cycle is not quoted
# -------------------------------------------------------------------------------------------


def test_a_file_that_is_not_a_cycle_is_not_quoted(cli, tmp_path):
    # a line in the shape of /etc/passwd's (on main the error quoted its first line)
    secret = "alice:x:1000:1000:Alice Secret:/home/alice:/bin/zsh"
    other = tmp_path / "passwd"
    other.write_text(secret + "\nbob:x:1001:1001:Bob Secret:/home/bob:/bin/sh\n")
    code, _out, err = cli("validate", study(tmp_path, name=str(other)))
    assert_refused(code, err, "cycle.name", "not a drive-cycle CSV", "time_s,speed_kmh")
    assert "Secret" not in err and "alice" not in err
    with pytest.raises(ConfigError) as exc:
        read_cycle_csv(other)
    assert "Secret" not in str(exc.value)
