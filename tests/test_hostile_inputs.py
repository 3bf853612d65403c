"""Hostile input through the real CLI: exit 2 with the file named, no traceback, bounded work.

Inputs that could hang or exhaust memory (devices, a "billion laughs", 5000-deep nesting, a grid
of a billion values, a billion repeats) run in a subprocess whose timeout is a hang guard of
generous size, not a timing assertion: before the fixes they ran until killed or ended in
exit 70 (measured on main). The others run in-process through the same ``guarded`` entry point
as the console script (the ``cli`` fixture).
"""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "studies"
MIN = DATA / "series_min.yaml"
GOOD = yaml.safe_load(MIN.read_text())
HANG_GUARD_S = 120  # far above the ~2 s these take; only there to turn a hang into a failure


def write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def study_with(**top) -> str:
    d = copy.deepcopy(GOOD)
    d.update(top)
    return yaml.safe_dump(d)


def run_cli(*args, cwd: Path | None = None) -> tuple[int, str, str]:
    """``hevstudy ARGS`` in a fresh interpreter, killed after HANG_GUARD_S."""
    done = subprocess.run(
        [sys.executable, "-m", "hevstudy.cli.app", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
        cwd=cwd,
    )
    return done.returncode, done.stdout, done.stderr


def assert_bad_input(code: int, out: str, err: str, file: Path | str, *fragments: str) -> None:
    assert code == 2, (code, err)
    assert "Traceback" not in out + err
    assert "internal error" not in err
    assert str(file) in err, err
    for frag in fragments:
        assert frag in err, f"{frag!r} not in {err!r}"
    assert max(len(line) for line in err.splitlines()) < 600  # no file or value quoted at length


# -------------------------------------------------------------------------------------------
# inputs that could hang: a subprocess with a hang guard
# -------------------------------------------------------------------------------------------


def billion_laughs() -> str:
    # 9 levels of 9 aliases each: 9^9 = 387 million strings once expanded
    lines = ["lol0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for i in range(1, 10):
        refs = ", ".join([f"*a{i - 1}"] * 9)
        lines.append(f"lol{i}: &a{i} [{refs}]")
    return yaml.safe_dump(GOOD) + "\n".join(lines) + "\ndescription: *a9\n"


HANGS = [
    ("extends /dev/zero", "extends: /dev/zero\n", ["extends", "not a regular file"]),
    (
        "cycle file /dev/urandom",
        study_with(cycle={"file": "/dev/urandom"}),
        ["cycle.file", "not a regular file"],
    ),
    ("billion laughs", billion_laughs(), ["200000 values", "aliases expanded"]),
    (
        "5000-deep lists",
        "name: x\nvehicle: " + "[" * 5000 + "]" * 5000 + "\n",
        ["nested more than 40"],
    ),
    (
        "5000-deep mappings",
        "name: x\nvehicle: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n",
        ["nested more than 40"],
    ),
    (
        "a grid of 1e9 values",
        study_with(
            sweep={"grid": {"prices.fuel_eur_per_l": {"start": 1, "stop": 2, "num": 10**9}}}
        ),
        ["sweep.grid.prices.fuel_eur_per_l.num", "limits.jobs = 1,000"],
    ),
    (
        "a billion repeats",
        study_with(cycle={"name": "nedc", "repeat": 10**9}),
        ["cycle.repeat", "limits.cycle_samples = 200,000"],
    ),
]


@pytest.mark.parametrize("case", HANGS, ids=[c[0] for c in HANGS])
def test_hostile_input_that_could_hang(tmp_path, case):
    _, text, fragments = case
    f = write(tmp_path, "study.yaml", text)
    code, out, err = run_cli("validate", f)
    assert_bad_input(code, out, err, f, *fragments)


def test_run_refuses_the_same_without_writing(tmp_path):
    f = write(tmp_path, "study.yaml", HANGS[1][1])  # the /dev/urandom cycle
    code, out, err = run_cli("run", f, cwd=tmp_path)
    assert_bad_input(code, out, err, f, "cycle.file")
    assert not (tmp_path / "out").exists()


# -------------------------------------------------------------------------------------------
# malformed values: in-process
# -------------------------------------------------------------------------------------------


def edited(**changes) -> str:
    """GOOD with ``a__b=value`` changes applied, as YAML."""
    d = copy.deepcopy(GOOD)
    for path, value in changes.items():
        *keys, last = path.split("__")
        node = d
        for k in keys:
            node = node.setdefault(k, {})
        node[last] = value
    return yaml.safe_dump(d)


BASE_TEXT = MIN.read_text()

CASES = [
    (
        "NaN mass",
        BASE_TEXT.replace("mass_kg: 1500", "mass_kg: .nan"),
        ["vehicle.mass_kg", "not a finite number"],
    ),
    (
        "inf in a list",
        BASE_TEXT.replace("c0_kw: [2.0]", "c0_kw: [.inf]"),
        ["components.egu.loss.c0_kw[0]", "not a finite number"],
    ),
    (
        "-inf in solver options",
        edited(solver={"options": {"reuse_compiled": float("-inf")}}),
        ["solver.options.reuse_compiled", "not a finite number"],
    ),
    (
        "NaN in a sweep value",
        edited(sweep={"grid": {"prices.fuel_eur_per_l": [1.0, float("nan")]}}),
        ["sweep.grid.prices.fuel_eur_per_l[1]", "not a finite number"],
    ),
    ("self-referencing alias", "name: &n [*n]\n", ["self-referencing alias", "line 1"]),
    (
        "5000-digit integer",
        BASE_TEXT.replace("mass_kg: 1500", "mass_kg: " + "9" * 5000),
        ["5000 characters", "line 6"],
    ),
    (
        "30-digit integer",
        BASE_TEXT.replace("mass_kg: 1500", "mass_kg: " + "9" * 30),
        ["vehicle.mass_kg", "too large"],
    ),
    ("empty list of sweeps", BASE_TEXT + "sweep: []\n", ["sweep", "no job"]),
    (
        "5000-character name",
        BASE_TEXT.replace("name: tiny-series", "name: " + "x" * 5000),
        ["name", "at most 120 characters", "(5000 characters)"],
    ),
    ("study named ..", BASE_TEXT.replace("name: tiny-series", "name: '..'"), ["name", "'..'"]),
    (
        "study name with /",
        BASE_TEXT.replace("name: tiny-series", "name: ../../etc/x"),
        ["name", "'/'"],
    ),
    (
        "heating value in kJ/kg",
        edited(prices={"fuel_lhv_mj_per_kg": 42800}),
        ["prices.fuel_lhv_mj_per_kg", "[10, 150] MJ/kg"],
    ),
    (
        "efficiency in percent",
        edited(components__final_drive__efficiency=97),
        ["components.final_drive.efficiency", "(0, 1]"],
    ),
    (
        "fuel density in kg/m^3",
        edited(prices={"fuel_density_kg_per_l": 832}),
        ["prices.fuel_density_kg_per_l", "[0.02, 2] kg/L"],
    ),
    (
        "wheel radius in mm",
        edited(vehicle__wheel_radius_m=300),
        ["vehicle.wheel_radius_m", "[0.05, 3] m"],
    ),
    ("mass in g", edited(vehicle__mass_kg=1.5e6), ["vehicle.mass_kg", "(0, 100000] kg"]),
    (
        "unknown convex option",
        edited(solver={"options": {"reuse_compile": False}}),
        ["solver.options.reuse_compile", "unknown option", "reuse_compiled"],
    ),
    (
        "unknown DP formulation",
        edited(method="dp", solver={"formulation": "serial"}),
        [
            "solver.formulation",
            "'series', 'parallel' or 'power_split'",
        ],
    ),
    (
        "cycle grid too long",
        edited(cycle={"name": "nedc", "repeat": 2}, limits={"cycle_samples": 2000}),
        ["cycle.repeat", "2,359", "limits.cycle_samples = 2,000"],
    ),
    (
        "too many jobs",
        edited(
            sweep={
                "grid": {
                    "prices.fuel_eur_per_l": [1.0, 1.5, 2.0],
                    "prices.electricity_eur_per_kwh": [0.1, 0.2],
                }
            },
            limits={"jobs": 5},
        ),
        ["sweep", "number of jobs would be 6", "limits.jobs = 5"],
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_hostile_input(cli, tmp_path, case):
    _, text, fragments = case
    f = write(tmp_path, "study.yaml", text)
    code, out, err = cli("validate", f)
    assert_bad_input(code, out, err, f, *fragments)


def test_nan_in_an_override(cli):
    code, _out, err = cli("validate", MIN, "--set", "prices.fuel_eur_per_l=.nan")
    assert code == 2 and "prices.fuel_eur_per_l" in err and "not a finite number" in err
    code, _out, err = cli(
        "validate", MIN, "--set", "solver.options=" + "{a: " * 100 + "1" + "}" * 100
    )
    assert code == 2 and "nested more than 40" in err and "Traceback" not in err


def test_a_limit_can_be_raised(cli):
    # 2 x NEDC = 2 x 1179 + 1 = 2359 samples (concatenate shares the joint sample)
    code, _, err = cli(
        "validate", MIN, "--set", "cycle.repeat=2", "--set", "limits.cycle_samples=2000"
    )
    assert code == 2 and "2,359" in err
    code, _, err = cli(
        "validate", MIN, "--set", "cycle.repeat=2", "--set", "limits.cycle_samples=2359"
    )
    assert code == 0, err


def test_a_study_named_dotdot_writes_nothing(cli, tmp_path, monkeypatch):
    f = write(tmp_path / "", "study.yaml", BASE_TEXT.replace("name: tiny-series", "name: '..'"))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    code, out, err = cli("run", f)
    assert_bad_input(code, out, err, f, "name")
    assert list(work.iterdir()) == [] and sorted(p.name for p in tmp_path.iterdir()) == [
        "study.yaml",
        "work",
    ]


def test_cycle_file_error_names_the_study_and_quotes_little(cli, tmp_path):
    long_value = "x" * 5000
    csv = write(tmp_path, "bad.csv", f"time_s,speed_kmh\n0,0\n1,{long_value}\n2,3\n")
    f = write(tmp_path, "study.yaml", study_with(cycle={"file": "bad.csv"}))
    code, out, err = cli("validate", f)
    assert_bad_input(code, out, err, f, "cycle.file", str(csv), "line 3", "not a number")
    assert "x" * 41 not in err  # at most a 40-character excerpt (cycles.io.EXCERPT_CHARS)


# -------------------------------------------------------------------------------------------
# validate checks what run checks before solving
# -------------------------------------------------------------------------------------------


def test_validate_builds_the_solver_input_of_every_job(cli, tmp_path):
    # the second job's downshift speed passes the gearbox schema (below the 2500 rpm upshift)
    # but breaks the hysteresis of the first gear pair, found only when its gear schedule is
    # built: the vehicle speed to shift down from 2nd, 2000 rpm / 2.1, lies above the speed to
    # shift up from 1st, 2500 rpm / 3.6 (configs/phev_parallel.yaml's ratios). validate must
    # build every job's Problem, not only the first's.
    cfg = ROOT / "configs" / "phev_parallel.yaml"
    study = {
        "extends": str(cfg),
        "sweep": {"grid": {"components.gearbox.downshift_speed_rpm": [1200.0, 2000.0]}},
    }
    f = write(tmp_path, "study.yaml", yaml.safe_dump(study))
    code, out, err = cli("validate", f)
    assert_bad_input(
        code,
        out,
        err,
        f,
        "components.gearbox.downshift_speed_rpm",
        "[job downshift_speed_rpm=2000, method convex]",
    )


def test_validate_refuses_what_run_would(cli, tmp_path):
    cfg = ROOT / "configs" / "phev_parallel.yaml"
    # missing shift speeds: the convex gear schedule needs them
    code, out, err = cli("validate", cfg, "--set", "components.gearbox.upshift_speed_rpm=null")
    assert_bad_input(code, out, err, cfg, "components.gearbox", "upshift_speed_rpm")
    # a two-row cycle ending at speed, before the performance run (from standstill)
    two = write(tmp_path, "two.csv", "time_s,speed_kmh\n0,0\n1,3\n")
    code, out, err = cli("validate", cfg, "--set", f"cycle={{file: {two}}}")
    assert_bad_input(code, out, err, cfg, "performance segment starts from standstill")
    # DPM's study (gears: schedule, the gear from the cycle) on a cycle without a gear column
    dpm = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"
    code, out, err = cli("validate", dpm, "--set", f"cycle={{file: {two}}}")
    assert_bad_input(code, out, err, dpm, "needs a gear column")


def test_dp_grid_is_bounded_and_the_bound_can_be_raised(cli):
    dpm = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"
    # JN 10-15 has 661 stages here; the parallel model DP (engine off/on: 2 modes) has 201
    # control points + 3 x 10 battery-limit columns + 20 brake columns = 251 columns
    # (parallel.STUDY_OPTIONS): 1e5 x 2 x 251 x 661 = 3.32e10 > 1e10
    code, out, err = cli("validate", dpm, "--set", "solver.soc_points=100000")
    assert_bad_input(
        code, out, err, dpm, "solver.soc_points", "33,182,200,000", "limits.dp_grid_points"
    )
    # memory: (661 + 1) x 1e5 x 2 modes x 8 B = 1059 MB of cost-to-go, plus the stage tables:
    # 1102 MB as the DP's own estimate says
    code, out, err = cli(
        "validate",
        dpm,
        "--set",
        "solver.soc_points=100000",
        "--set",
        "limits.dp_grid_points=4e10",
        "--set",
        "limits.dp_memory_mb=500",
    )
    assert_bad_input(code, out, err, dpm, "limits.dp_memory_mb = 500", "1,102")
    code, out, err = cli(
        "validate", dpm, "--set", "solver.soc_points=100000", "--set", "limits.dp_grid_points=4e10"
    )
    assert code == 0, err


# -------------------------------------------------------------------------------------------
# solver.options: the typed defaults are the adapters' own
# -------------------------------------------------------------------------------------------


def _study_and_cycle(cfg: str, drop_options: bool = True):
    from hevstudy.planner.jobs import expand
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study_data

    path = ROOT / "configs" / cfg
    data = load_study_data(path)
    if drop_options:
        data["solver"].pop("options", None)
    job = expand(data, file=str(path), base_dir=path.parent)[0]
    return job.study, mission_cycle(job.study, job.base_dir)


def test_typed_option_defaults_are_what_the_adapters_use():
    # (DPM's and the P2 study run on the parallel formulation: its defaults are
    # test_parallel_option_defaults_are_the_formulations_own's)
    from hevstudy.dp.formulations.series import study_extras
    from hevstudy.powertrain import rules
    from hevstudy.schemas.solver_options import (
        PowerFollowerRule,
        SeriesOptions,
        ThermostatRule,
    )

    # the series DP's baselines and endurance run (the racing study without its options)
    study, _cycle = _study_and_cycle("series_racing_dp.yaml")
    ex, d2 = study_extras(study), SeriesOptions()
    assert (ex.final_soc_tolerance, ex.rule_kind) == (d2.final_soc_tolerance, d2.rule_kind)
    assert (
        ex.laps == study.cycle.repeat and ex.target_laps is None
    )  # the documented 'omitted' meanings
    bat = study.components["battery"]
    assert (ex.endurance_soc_floor, ex.endurance_soc_start) == (bat.soc_min, bat.soc_max)
    pf, r = rules.make_controller("power_follower", {}), PowerFollowerRule()
    assert (pf.p_idle_W, pf.p_full_W, pf.p_high_W, pf.p_regen_W, pf.k_soc_W, pf.soc_ref) == (
        r.p_idle_kw * 1e3,
        r.p_full_kw * 1e3,
        r.p_high_kw * 1e3,
        r.p_regen_kw * 1e3,
        r.k_soc_kw * 1e3,
        r.soc_ref,
    )
    th, t = rules.make_controller("thermostat", {}), ThermostatRule()
    assert (th.soc_low, th.soc_high, th.power_W) == (t.soc_low, t.soc_high, t.power_kw * 1e3)


def test_series_option_defaults_are_the_formulations_own():
    from hevstudy.dp.formulations.series import STUDY_OPTIONS
    from hevstudy.schemas.solver_options import SeriesOptions

    assert SeriesOptions().model_dump() == STUDY_OPTIONS


@pytest.mark.parametrize(
    "cfg, key, fragment",
    [
        # the papers' parallel studies run on the parallel model DP (docs/dp_formulations.md)
        (
            "dpm_parallel_hev_jn1015.yaml",
            "penalty_kgg",
            "unknown option of the parallel formulation; accepted: gears, shifts",
        ),
        (
            "p2_hev_nedc_dp.yaml",
            "penalty_kg",
            "unknown option of the parallel formulation; accepted: gears, shifts",
        ),
        (  # the racing study runs on the series model DP, whose baselines read this
            "series_racing_dp.yaml",
            "rule.p_idel_kw",
            "unknown setting 'p_idel_kw' of the power_follower rule",
        ),
    ],
)
def test_unknown_dp_option(cli, cfg, key, fragment):
    path = ROOT / "configs" / cfg
    code, out, err = cli("validate", path, "--set", f"solver.options.{key}=5")
    assert_bad_input(code, out, err, path, "solver.options", fragment)


@pytest.mark.parametrize("key", ["max_stage_s", "final_soc_tolerance", "penalty_eur"])
def test_null_option_is_not_the_default(cli, key):
    # found by fuzzing every field with null: the adapter read None and ended in exit 70
    path = ROOT / "configs" / "series_racing_dp.yaml"
    code, out, err = cli("validate", path, "--set", f"solver.options.{key}=null")
    assert_bad_input(code, out, err, path, f"solver.options.{key}", "Input should be a valid")


def test_parallel_option_defaults_are_the_formulations_own():
    from hevstudy.dp.formulations.parallel import STUDY_OPTIONS
    from hevstudy.schemas.solver_options import ParallelOptions

    assert ParallelOptions().model_dump() == STUDY_OPTIONS


@pytest.mark.parametrize(
    "cfg, removed",
    [("dpm_parallel_hev_jn1015.yaml", "dpm_parallel"), ("p2_hev_nedc_dp.yaml", "p2")],
)
def test_a_removed_formulation_is_refused_with_the_one_to_use(cli, cfg, removed):
    # issue 25, "one DP world": DPM's and the P2 report's formulations of their own were
    # removed; their studies run on the parallel formulation built from the model
    path = ROOT / "configs" / cfg
    code, out, err = cli("validate", path, "--set", f"solver.formulation={removed}")
    assert_bad_input(
        code,
        out,
        err,
        path,
        "solver.formulation",
        f"the {removed} formulation was removed",
        "write formulation: parallel or omit it",
    )
    # the same study with the formulation it names is valid
    code, _out, err = cli("validate", path, "--set", "solver.formulation=parallel")
    assert code == 0, err
