"""Efficiency maps with the operating points (issue 14): the figures of real convex and DP jobs,
and the map arrays against the component model evaluated by hand.

The jobs are the shipped parallel and series PHEVs (configs/phev_parallel.yaml,
configs/series_phev.yaml) on the first 600 s of WLTC 3b written as a cycle file next to the
study (so that ``plot`` must find it again through the store's ``base_dir``), with one parking
and one engine-on threshold: real solves of a few seconds each.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
import yaml
from conftest import ROOT

from hevstudy.cycles import load_cycle
from hevstudy.cycles.io import write_cycle_csv
from hevstudy.physics.losses import QuadraticLossMap
from hevstudy.planner import maps as PM
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import loss_map
from hevstudy.results.store import ResultStore
from hevstudy.schemas.load import load_study
from hevstudy.schemas.study import Study

PHEV = ROOT / "configs" / "phev_parallel.yaml"
SERIES = ROOT / "configs" / "series_phev.yaml"
DPM = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"
#: the parallel car's design near its convex optimum (tests/test_dp_parallel_model.py)
SIZES = {"motor": 0.57, "engine": 1.1, "battery": 1.88}
RPM = 2 * math.pi / 60


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Output folders of three real jobs: convex+dp and DP (the model's parallel formulation)
    on the parallel car, convex on the series car."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    tmp = tmp_path_factory.mktemp("maps")
    c = load_cycle("wltc_class3b")
    k = 601
    short = dataclasses.replace(
        c,
        time_s=c.time_s[:k],
        speed_mps=c.speed_mps[:k],
        grade=c.grade[:k],
        stop=c.stop[:k],
        charging=c.charging[:k],
        meta={},
    )
    write_cycle_csv(short, tmp / "short.csv")
    studies = {}
    for key, cfg in (("parallel", PHEV), ("series", SERIES)):
        d = yaml.safe_load(cfg.read_text())
        d["cycle"] = {
            "file": "short.csv",
            "parking": [{"at_s": 600, "duration_s": 1800, "charging": True, "dt_s": 600}],
        }
        d["solver"]["engine_on_thresholds_kw"] = [15]
        studies[key] = tmp / f"{key}.yaml"
        studies[key].write_text(yaml.safe_dump(d))
    dp_sets = [f"components.{n}.scale={s}" for n, s in SIZES.items()]
    dp_sets += ["method=dp", "solver.soc_points=41", "solver.control_points=11"]
    jobs = {
        "convex+dp": (studies["parallel"], ["method=convex+dp"]),
        "dp": (studies["parallel"], dp_sets),
        "series": (studies["series"], []),
    }
    outs = {}
    for name, (study, sets) in jobs.items():
        out = tmp / name.replace("+", "_")
        args = ["run", str(study), "--out", str(out), "-j", "1", "-q"]
        args += [a for s in sets for a in ("--set", s)]
        assert guarded(app, args) == 0, name
        outs[name] = out
    return outs


def _record(out):
    return json.loads((out / "results.json").read_text())["jobs"][0]


def test_plot_draws_the_maps_of_a_dp_job(cli, runs):
    # the whole path: plot --job rebuilds the model from the stored study (its cycle file
    # found through the store's base_dir) and writes each map as PNG, SVG and PDF
    out = runs["dp"]
    rec = _record(out)
    assert rec["status"] == "optimal"
    code, stdout, err = cli("plot", out, "--job", rec["name"], "--json")
    assert code == 0, err
    listed = json.loads(stdout)
    assert listed["notes"] == []
    names = {p.split("/")[-1] for p in listed["files"]}
    for comp in ("engine", "motor"):
        for ext in ("png", "svg", "pdf"):
            f = out / "plots" / f"map_{comp}_phev-parallel.{ext}"
            assert f.name in names and f.stat().st_size > 0
    # the engine's map replaces the bare operating-point figure
    assert not any(n.startswith("engine_points_") for n in names)
    svg = (out / "plots" / "map_motor_phev-parallel.svg").read_text()
    for words in ("motor speed [rpm]", "motor torque [N m]", "operating points", "torque limit"):
        assert words in svg


@pytest.mark.parametrize(
    ("job", "components", "axis"),
    [
        ("convex+dp", ("engine", "motor"), "engine torque [N m]"),
        ("series", ("egu", "motor"), "EGU electrical output power [kW]"),
    ],
)
def test_convex_jobs_get_their_maps(runs, tmp_path, job, components, axis):
    from hevstudy.report.maps import map_figure
    from hevstudy.report.plots import _save, paper_style

    rec, maps = _job_maps(runs[job])
    assert set(maps) == set(components)
    files = []
    with paper_style() as plt:
        for m in maps.values():
            assert m.point_x.size > 0 and np.all(m.point_time_s > 0)
            files += map_figure(plt, m, rec["name"], tmp_path, _save)
    assert {f.name for f in files} == {
        f"map_{c}_{rec['name']}.{e}" for c in components for e in ("png", "svg", "pdf")
    }
    assert axis in " ".join(f.read_text() for f in files if f.suffix == ".svg")


def _job_maps(out):
    """(study, record, maps by component) of a finished job, as ``plot`` builds them."""
    from hevstudy.report.plots import read_trajectory

    rec = _record(out)
    maps, notes = PM.output_maps(out, [rec], read_trajectory)
    assert notes == []
    return rec, {m.component: m for m in maps[rec["id"]]}


def test_engine_map_is_the_models_fuel_power_by_hand(runs):
    # configs/phev_parallel.yaml: c0 = 1 kW per 477.465 rpm (0.02 kW per rad/s), c1 = 1.5,
    # c2 = 1.5e-3 /kW, so at scale s the fuel power is P + 0.02 w s + 1.5 P + 1.5e-3 P^2 / s
    # [kW]; the torque limit is min(150 N m, 65 kW / w) x s
    rec, maps = _job_maps(runs["convex+dp"])
    m = maps["engine"]
    s = rec["sizes"]["engine"]["scale"]
    assert m.scale == s and m.kind == "speed_torque"
    assert m.speed_rpm is not None and m.torque_nm is not None and m.max_torque_nm is not None
    for i, j in ((10, 5), (40, 30), (25, 50)):
        w = m.speed_rpm[i] * RPM
        p_kw = m.torque_nm[j] * w / 1e3
        fuel_kw = p_kw + 0.02 * w * s + 1.5 * p_kw + 1.5e-3 * p_kw**2 / s
        t_lim = min(150.0, 65e3 / w) * s
        assert m.max_torque_nm[i] == pytest.approx(t_lim, rel=1e-12)
        if m.torque_nm[j] <= t_lim:
            # the table's speeds are 50 rad/s steps rounded to 0.001 rpm: c0 is 1e-6 off 0.02 w
            assert m.efficiency[i, j] == pytest.approx(p_kw / fuel_kw, rel=1e-5)
        else:
            assert np.isnan(m.efficiency[i, j])
    # the map's speeds run from the idle speed (811.7 rpm) to the top speed (6500 rpm)
    assert m.speed_rpm[0] == pytest.approx(811.7) and m.speed_rpm[-1] == pytest.approx(6500)


def test_motor_map_is_output_over_input_of_the_loss_model(runs):
    # efficiency = mechanical / electrical power motoring, electrical / mechanical generating,
    # the electrical power from physics.losses' QuadraticLossMap.loss_w of the study's motor
    rec, maps = _job_maps(runs["dp"])
    m = maps["motor"]
    s = SIZES["motor"]
    assert rec["sizes"]["motor"]["scale"] == pytest.approx(s)
    study = load_study(PHEV)
    lm: QuadraticLossMap = loss_map(study.components["motor"].loss, "motor")
    assert m.speed_rpm is not None and m.torque_nm is not None
    checked = 0
    for i, j in ((5, 20), (20, 140), (40, 100), (60, 30), (3, 80)):
        w = m.speed_rpm[i] * RPM
        p = m.torque_nm[j] * w
        if np.isfinite(m.efficiency[i, j]):  # inside the limits, not at zero torque
            loss = float(lm.loss_w(np.array([p]), np.array([w]), scale=s)[0])
            want = p / (p + loss) if p > 0 else (-p - loss) / -p
            assert m.efficiency[i, j] == pytest.approx(want, rel=1e-9)
            checked += 1
    assert checked >= 3
    # the torque limit at 3000 rpm: min(200 N m, 35 kW / w) x 0.57 = 63.5 N m
    w = 3000 * RPM
    limit = np.interp(3000, m.speed_rpm, m.max_torque_nm)
    assert limit == pytest.approx(35e3 / w * s, rel=2e-3)


def test_dp_points_sit_at_the_dp_gears_speeds(runs):
    # the DP chooses the gears: the motor's speed at each point is the vehicle speed x the
    # chosen gear's overall ratio (gear ratio x 3.7 / 0.3 m), and torque = power / speed
    from hevstudy.report.plots import read_trajectory

    out = runs["dp"]
    rec, maps = _job_maps(out)
    tr = read_trajectory(out / rec["trajectory_file"])
    ratios = np.array([3.6, 2.1, 1.4, 1.0, 0.8, 0.65]) * 3.7 / 0.3
    # rows are the model's intervals: speed the interval's mean, the interval's length from
    # the mission cycle rebuilt from the stored study
    with ResultStore(out) as store:
        study = Study.model_validate(store.inputs([rec["id"]])[rec["id"]])
    dt = mission_cycle(study, out.parent).intervals().dt_s
    assert tr["gear"].size == dt.size
    w = tr["speed_mps"] * ratios[tr["gear"].astype(int) - 1]
    p = tr["P_motor_mech_kw"] * 1e3
    run = (np.abs(p) > 1e-3) & (w > 0)
    m = maps["motor"]
    assert m.point_y is not None
    np.testing.assert_allclose(np.sort(m.point_x), np.sort(w[run] / RPM), rtol=1e-9)
    np.testing.assert_allclose(np.sort(m.point_y), np.sort(p[run] / w[run]), rtol=1e-9)
    # each point weighs its interval [s]
    assert m.point_time_s.sum() == pytest.approx(dt[run].sum(), rel=1e-12)


def test_egu_curve_is_output_over_fuel_power_by_hand(runs):
    # configs/series_phev.yaml's EGU: loss 2.6667 kW + 1.4 P + 0.00975 P^2 / kW at scale 1;
    # at scale s and output 20 s kW the loss is s (2.6667 + 28 + 3.9) kW, so the efficiency
    # 20 / (20 + 34.5667) = 0.366524 whatever the scale (the perspective, eq. 7)
    rec, maps = _job_maps(runs["series"])
    m = maps["egu"]
    s = rec["sizes"]["egu"]["scale"]
    assert m.kind == "power" and m.power_kw is not None
    assert np.interp(20 * s, m.power_kw, m.efficiency) == pytest.approx(
        20 / (20 + 2.6667 + 28 + 3.9), rel=2e-4
    )
    assert m.power_kw[-1] == pytest.approx(40 * s)  # max_power_kw x scale
    # its points are the trajectory's EGU output where it runs [kW]
    assert m.point_x.min() > 0 and m.point_x.max() <= 40 * s * (1 + 1e-6)


@pytest.mark.slow
def test_dpm_points_burn_the_fuel_the_dp_charged(cli, tmp_path):
    # DPM's parallel HEV (on the parallel model DP) at its coarse grid (61 x 21): the engine's
    # points are the trajectory's engine power over its speed, and hev.m's Willans line at
    # them, (T w + T_drag w) / e, with the crank's inertia torque J dw/dt (J 0.14 kg m^2,
    # dw/dt from the interval's end-to-end acceleration), gives the fuel power the DP charged
    from hevstudy.report.plots import read_trajectory

    out = tmp_path / "dpm"
    code, _o, err = cli(
        "run", DPM, "--out", out, "-j", "1", "-q", "--set", "solver.soc_points=61",
        "--set", "solver.control_points=21",
    )  # fmt: skip
    assert code == 0, err
    rec, maps = _job_maps(out)
    eng = maps["engine"]
    assert eng.point_y is not None
    study = load_study(DPM)
    loss = study.components["engine"].loss
    grid = np.asarray(loss.speed_rpm) * RPM
    w = eng.point_x * RPM
    tr = read_trajectory(out / rec["trajectory_file"])
    on = (tr["engine_on"][:-1] > 0.5) & (tr["P_engine_mech_kw"][:-1] > 1e-6)
    assert on.sum() == w.size > 50  # measured: 96 steps with the engine firing
    np.testing.assert_allclose(eng.point_y * w, tr["P_engine_mech_kw"][:-1][on] * 1e3, rtol=1e-9)
    v, t = tr["speed_mps"], tr["time_s"]
    v_mean, acc = ((v[:-1] + v[1:]) / 2)[on], (np.diff(v) / np.diff(t))[on]
    torque = eng.point_y + 0.14 * w * acc / v_mean
    fuel_w = (torque * w + np.interp(w, grid, loss.drag_torque_nm) * w) / np.interp(
        w, grid, loss.efficiency
    )
    rel = np.abs(fuel_w / (tr["P_fuel_kw"][:-1][on] * 1e3) - 1)
    # measured: median 0.08 %, at most 2.25 %: the model interpolates the Willans line's
    # coefficients between the map's eight speeds, this check the efficiency and the drag
    assert np.median(rel) < 0.002 and rel.max() < 0.03
    code, _o, err = cli("plot", out, "--format", "png")
    assert code == 0, err
    for comp in ("engine", "motor"):
        assert (out / "plots" / f"map_{comp}_{rec['name']}.png").is_file()


def test_a_cycle_file_gone_is_a_note_not_a_failure(runs, tmp_path):
    # the study's cycle file is read from the store's base_dir; when it is gone the job gets
    # no maps and a note naming the file, and the other figures are still drawn
    import shutil

    from hevstudy.report.plots import read_trajectory

    out = tmp_path / "moved"
    shutil.copytree(runs["series"], out)
    with ResultStore(out) as store:
        store.set_meta("base_dir", str(tmp_path / "elsewhere"))
    rec = _record(out)
    maps, notes = PM.output_maps(out, [rec], read_trajectory)
    assert maps == {rec["id"]: []}
    assert len(notes) == 1 and "short.csv" in notes[0] and "cycle file not found" in notes[0]


def test_a_study_with_cycles_gets_its_figures_and_maps_per_cycle(cli, tmp_path):
    """A convex job of the series car over two weighted cycles (JN1015 at 3 s, HWFET at 5 s:
    tests/test_multicycle.py's case): its trajectories are per cycle, and so are its figures
    (``<kind>_<job>.<cycle>``) and maps; each map's operating points are that cycle's EGU and
    motor operation, the time in them summing to the time the cycle's record says it ran."""
    d = yaml.safe_load(SERIES.read_text())
    d.pop("cycle")
    d["cycles"] = [
        {"name": "JN1015", "dt_s": 3, "weight": 0.5},
        {"name": "HWFET", "dt_s": 5, "weight": 0.5},
    ]
    d["solver"]["engine_on_thresholds_kw"] = [3]
    d["components"]["battery"]["soc_initial"] = None
    study = tmp_path / "two.yaml"
    study.write_text(yaml.safe_dump(d))
    out = tmp_path / "out"
    code, _, err = cli("run", study, "--out", out, "-j", "1", "-q")
    assert code == 0, err
    rec = _record(out)
    assert set(rec["trajectory_files"]) == {"JN1015", "HWFET"}
    code, stdout, err = cli("plot", out, "--format", "png", "--json")
    assert code == 0, err
    listed = json.loads(stdout)
    assert listed["notes"] == []
    names = {p.split("/")[-1] for p in listed["files"]}
    stem = rec["name"]
    for cycle in ("JN1015", "HWFET"):
        for kind in ("soc", "power", "map_egu", "map_motor"):
            assert f"{kind}_{stem}.{cycle}.png" in names, (kind, cycle)
    # the maps of one cycle: built from that cycle alone, the design's sizes
    from hevstudy.report.plots import read_trajectory

    maps, notes = PM.output_maps(out, [rec], read_trajectory)
    assert notes == []
    for cycle in ("JN1015", "HWFET"):
        egu = next(m for m in maps[f"{rec['id']}.{cycle}"] if m.role == "egu")
        traj = read_trajectory(out / rec["trajectory_files"][cycle])
        on = traj["P_engine_elec_kw"] > PM.IDLE
        dt = np.diff(traj["time_s"])[: on.size]
        assert egu.point_time_s.sum() == pytest.approx(float(np.sum(dt[on[: dt.size]])))
        assert egu.scale == pytest.approx(rec["sizes"]["egu"]["scale"])
        assert egu.model.endswith(f"; cycle {cycle}")  # in the figure's title


def test_series_racing_gets_its_egu_map(cli, tmp_path):
    """The racing car's DP (configs/series_racing_dp.yaml, a series study on the model's series
    DP): the EGU's map with the DP's points; its efficiency at 50 kW is the config's
    calibration, 50 / (50 + 23.734177 + 2.164557 x 50) = 0.2748 (the paper's highest table mean
    0.2708); the motor's constant 0.92 map beside it."""
    cfg = ROOT / "configs" / "series_racing_dp.yaml"
    out = tmp_path / "race"
    code, _, err = cli("run", cfg, "--out", out, "-j", "1", "-q")
    assert code == 0, err
    rec = _record(out)
    from hevstudy.report.plots import read_trajectory

    maps, notes = PM.output_maps(out, [rec], read_trajectory)
    assert notes == []
    by_role = {m.role: m for m in maps[rec["id"]]}
    egu = by_role["egu"]
    assert "the model" in egu.model and "motor" in by_role
    eta_50 = float(np.interp(50.0, egu.power_kw, egu.efficiency))
    assert eta_50 == pytest.approx(50.0 / (50.0 + 23.734177 + 2.164557 * 50.0), rel=1e-4)
    # every row is an interval of 1 s (the last one's end is not a row): the EGU's on-time
    traj = read_trajectory(out / rec["trajectory_file"])
    on = traj["P_engine_elec_kw"] > PM.IDLE
    assert egu.point_time_s.sum() == pytest.approx(float(on.sum())) == rec["engine_on_time_s"]
    code, stdout, err = cli("plot", out, "--format", "png", "--json")
    assert code == 0, err
    names = {p.split("/")[-1] for p in json.loads(stdout)["files"]}
    assert f"map_egu_{rec['name']}.png" in names
