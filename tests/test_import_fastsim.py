"""``hevstudy import fastsim``: FASTSim 3.1.0's shipped vehicle files (tests/data/fastsim, with
their origin and licence in its README.md) imported through the real CLI (issue 23, item 3).

The values checked by hand are read from tests/data/fastsim/2016_TOYOTA_Prius_Two.yaml, the
line quoted beside each. The fuel figures asserted are the optimum of FASTSim's own model of
that vehicle, from benchmarks/fastsim_peer.py's independent DP (docs/validation.md, "FASTSim
peer (issue 23)"); docs/import.md records what the import gives.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import DATA
from tests.test_hostile_inputs import assert_bad_input

FASTSIM = DATA / "fastsim"
PRIUS = FASTSIM / "2016_TOYOTA_Prius_Two.yaml"
FUSION = FASTSIM / "2012_Ford_Fusion.yaml"
ZOE = FASTSIM / "2022_Renault_Zoe_ZE50_R135.yaml"


def _import(cli, vehicle: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    return cli("import", "fastsim", str(vehicle), "--out", str(out), *extra)


@pytest.fixture
def prius_study(cli, tmp_path) -> Path:
    out = tmp_path / "prius.yaml"
    code, stdout, err = _import(cli, PRIUS, out)
    assert code == 0, err
    assert "FASTSim HEV" in stdout
    return out


def test_the_shipped_files_are_fastsims_own():
    # the sha256 of each file as stated in tests/data/fastsim/README.md (the wheel's bytes)
    import hashlib

    readme = (FASTSIM / "README.md").read_text()
    for f in (PRIUS, FUSION, ZOE):
        digest = hashlib.sha256(f.read_bytes()).hexdigest()
        assert f"{digest}  {f.name}" in readme
    assert "Apache License" in (FASTSIM / "LICENSE").read_text()
    assert (FASTSIM / "NOTICE").is_file()


def test_the_imported_prius_validates_as_a_parallel_dp_study(cli, prius_study):
    code, out, err = cli("validate", str(prius_study), "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["topology"] == "parallel"
    assert summary["method"] == "dp"
    assert {c["type"] for c in summary["components"]} == {
        "engine",
        "electric_machine",
        "gearbox",
        "battery",
    }
    assert summary["cycle"]["name"].lower() == "udds"


def test_mapped_values_match_the_fastsim_file(prius_study):
    s = yaml.safe_load(prius_study.read_text())
    veh = s["vehicle"]
    assert veh["mass_kg"] == 1635.0  # "mass_kilograms: 1635.0"
    # "drag_coef: 0.306", "frontal_area_square_meters: 2.22": drag area 0.67932 m^2
    drag_area = veh["aero"]["drag_coefficient"] * veh["aero"]["frontal_area_m2"]
    assert drag_area == pytest.approx(0.306 * 2.22, rel=1e-12)
    assert veh["rolling_resistance_coefficient"] == 0.0064  # "wheel_rr_coef: 0.0064"
    assert veh["wheel_radius_m"] == 0.3175  # "wheel_radius_meters: 0.3175"
    # "wheel_inertia_kilogram_square_meters: 0.815" x "num_wheels: 4"
    assert veh["rotating_inertia"]["wheels_kgm2"] == pytest.approx(3.26)
    assert veh["auxiliary_power_w"] == 1050.0  # "pwr_aux_base_watts: 1050.0"
    comps = s["components"]
    assert comps["engine"]["max_power_kw"] == 71.0  # fc "pwr_out_max_watts: 71000.0"
    assert comps["motor"]["max_power_kw"] == 53.0  # em "pwr_out_max_watts: 53000.0"
    assert comps["gearbox"]["efficiency"] == 0.98  # transmission "eff_interp: 0.98"
    bat = comps["battery"]
    # res "energy_capacity_joules: 2700000.0" = 0.75 kWh = cells x u0 x capacity
    cell = bat["cell"]
    energy_kwh = bat["cells_series"] * cell["u0_v"] * cell["capacity_ah"] / 1e3
    assert energy_kwh == pytest.approx(2.7e6 / 3.6e6, rel=1e-9)
    assert (bat["soc_min"], bat["soc_max"]) == (0.25, 0.95)  # "min_soc: 0.25", "max_soc: 0.95"


#: FASTSim's fuel-converter curve, fc.eff_interp_from_pwr_out of the Prius file: "grid:" under
#: "data:" (power fractions) and "values:" (efficiencies), as the file lists them
FC_GRID = [0.0, 0.005, 0.015, 0.04, 0.06, 0.1, 0.14, 0.2, 0.4, 0.6, 0.8, 1.0]
FC_ETA = [0.08, 0.1, 0.26, 0.33, 0.355, 0.37, 0.38, 0.38, 0.35, 0.34, 0.33, 0.32]
#: the Prius' em.eff_interp_achieved, the same way (grid 0.0 .. 1.0)
EM_GRID = [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
EM_ETA = [0.85, 0.85, 0.87, 0.89, 0.9, 0.91, 0.93, 0.94, 0.94, 0.93, 0.92]
#: res "eff_interp: Constant: 0.9848857801796105" (one way; sqrt(0.97))
RES_ETA = 0.9848857801796105


def _engine_eta(loss: dict, p_kw: float) -> float:
    return p_kw / (p_kw + loss["c0_kw"][0] + loss["c1"][0] * p_kw + loss["c2_per_kw"][0] * p_kw**2)


def test_the_engine_fit_never_over_rates_fastsims_curve(prius_study):
    # at every point of FASTSim's curve with output (fraction > 0) of 71 kW ("pwr_out_max_watts:
    # 71000.0"), the model's efficiency P / (P + c0 + c1 P + c2 P^2) is at most FASTSim's + 0.25
    # points (hevstudy.physics.losses.FIT_TOLERANCE_POINTS, the fit's stated bound; 1e-5 for the
    # file's 6 significant digits)
    fc = yaml.safe_load(PRIUS.read_text())["pt_type"]["HEV"]["fc"]["eff_interp_from_pwr_out"]
    assert (fc["data"]["grid"][0]["data"], fc["data"]["values"]["data"]) == (FC_GRID, FC_ETA)
    loss = yaml.safe_load(prius_study.read_text())["components"]["engine"]["loss"]
    assert loss["kind"] == "quadratic" and loss["c2_per_kw"][0] >= 0 and loss["c0_kw"][0] >= 0
    worst = -1.0
    for f, eta in zip(FC_GRID[1:], FC_ETA[1:], strict=True):
        over = _engine_eta(loss, f * 71.0) - eta
        assert over <= 0.0025 + 1e-5, (f, eta, over)
        worst = max(worst, over)
    # and between the breakpoints (FASTSim's eta is linear in the fraction there)
    for k in range(1, 1001):
        f = k / 1000
        eta = float(np.interp(f, FC_GRID, FC_ETA))
        assert _engine_eta(loss, f * 71.0) - eta <= 0.0025 + 1e-5, f
    # where FASTSim's optimum runs the engine (0.06..0.2 of 71 kW, docs/import.md) the fit is
    # within 1 point of the curve, below it (burning more) or at most the 0.25 above
    for f, eta in ((0.06, 0.355), (0.1, 0.37), (0.14, 0.38), (0.2, 0.38)):
        assert -0.01 <= _engine_eta(loss, f * 71.0) - eta <= 0.0025 + 1e-5, f


def test_the_motor_generates_by_fastsims_rule(prius_study):
    # FASTSim 3.1.0 converts every generating power at the table's value at fraction 0 ("- 0.0"
    # -> "- 0.85"), and the battery stores that at its one-way 0.98489 (folded into the motor):
    # stored = 0.85 x 0.98489 x |P|, a loss (1 - 0.837153) |P| = 0.162847 |P|
    hev = yaml.safe_load(PRIUS.read_text())["pt_type"]["HEV"]
    em = hev["em"]["eff_interp_achieved"]["data"]
    assert (em["grid"][0]["data"], em["values"]["data"]) == (EM_GRID, EM_ETA)
    assert hev["res"]["eff_interp"] == {"Constant": RES_ETA}
    loss = yaml.safe_load(prius_study.read_text())["components"]["motor"]["loss"]
    assert loss["c0_kw"] == [0.0]
    assert loss["c1_generating"][0] == pytest.approx(-(1 - 0.85 * RES_ETA), rel=1e-9)
    assert loss["c2_generating_per_kw"] == [0.0]
    assert "c1_abs" not in loss

    def model_kw(p_kw: float) -> float:
        c1, c2 = loss["c1"][0], loss["c2_per_kw"][0]
        return max(c1 * p_kw + c2 * p_kw**2, loss["c1_generating"][0] * p_kw)

    # generating 20 kW at the shaft: FASTSim stores 20 x 0.85 x 0.98489 = 16.7431 kW
    assert 20.0 - model_kw(-20.0) == pytest.approx(20 * 0.85 * RES_ETA, rel=1e-9)
    # motoring 5.3 kW (fraction 0.1, "- 0.1" -> "- 0.91"): FASTSim draws 5.3 / (0.91 x 0.98489)
    # = 5.9135 kW from storage; the motoring branch (a line: FASTSim's loss is concave there)
    # within 1 % of it. Its stated error over fractions up to 0.15: RMS 1.0 points, at most 1.5
    # below, and above by up to 5.4 points toward zero power (3.4 at 0.04)
    assert 5.3 + model_kw(5.3) == pytest.approx(5.3 / (0.91 * RES_ETA), rel=0.01)
    # the pack's own loss is a token: R (50 kW / u0)^2 below 10 W (its loss is the motor's)
    cell = yaml.safe_load(prius_study.read_text())["components"]["battery"]["cell"]
    assert cell["resistance_ohm"] * (50e3 / cell["u0_v"]) ** 2 < 10.0


@pytest.mark.parametrize(
    ("cycle", "optimum_l_per_100km"),
    # the optimum of FASTSim 3.1.0's own model of the Prius, charge-sustaining: the independent
    # DP of benchmarks/fastsim_peer.py (401 SOC x 285 engine powers), docs/validation.md
    [("udds", 3.0739), ("hwfet", 3.1248)],
)
def test_the_imported_prius_dp_lands_within_1pct_of_fastsims_optimum(
    cli, prius_study, tmp_path, cycle, optimum_l_per_100km
):
    # the study's own grid (1201 x 201): measured 3.0695 (UDDS) and 3.1427 (HWFET), -0.14 % and
    # +0.57 % (docs/import.md); hevstudy cannot put the auxiliaries on the engine as FASTSim's
    # model may, which alone is about +0.4 % / +0.5 %
    out = tmp_path / "run"
    code, _, err = cli("run", str(prius_study), "--out", str(out), "--set", f"cycle.name={cycle}")
    assert code == 0, err
    job = json.loads((out / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal" and job["method"] == "dp"
    assert job["fuel_l_per_100km"] == pytest.approx(optimum_l_per_100km, rel=0.01)


@pytest.mark.parametrize(
    ("cycle", "optimum_l_per_100km"),
    [
        ("udds", 3.0739),
        # slow: the power-split convex on HWFET took 10.7 s on the loaded machine (2026-12-25);
        # UDDS makes the same check in the fast lane, and the DP on HWFET above stays there
        pytest.param("hwfet", 3.1248, marks=pytest.mark.slow),
    ],
)
def test_the_imported_prius_convex_lands_within_1pct_of_the_optimum_and_the_dp(
    cli, prius_study, tmp_path, cycle, optimum_l_per_100km
):
    # the optimum as above (benchmarks/fastsim_peer.py, docs/validation.md); measured: convex
    # 3.0669 / 3.1409, 0.08 % / 0.06 % below the DP (its SOC grid)
    fuel = {}
    for method in ("dp", "convex"):
        out = tmp_path / method
        code, _, err = cli(
            "run",
            str(prius_study),
            "--out",
            str(out),
            "--set",
            f"cycle.name={cycle}",
            "--set",
            f"method={method}",
        )
        assert code == 0, err
        job = json.loads((out / "results.json").read_text())["jobs"][0]
        assert job["status"] == "optimal"
        fuel[method] = job["fuel_l_per_100km"]
    assert fuel["convex"] == pytest.approx(optimum_l_per_100km, rel=0.01)
    assert fuel["convex"] == pytest.approx(fuel["dp"], rel=0.01)


def test_every_value_line_names_its_source(prius_study):
    text = prius_study.read_text()
    values = 0
    for line in text.splitlines():
        if line.lstrip().startswith("#"):
            continue  # a comment line
        # every key line, a value or a section header, names its source
        assert re.search(r"  # (fastsim: \S|assumed, because \S)", line), line
        body = line.split("  #", 1)[0]
        values += bool(re.match(r"^\s*[A-Za-z_0-9]+:\s*\S", body))
    assert values >= 40  # every field written, not a vacuous pass
    # every FASTSim path named exists in the file
    vehicle = yaml.safe_load(PRIUS.read_text())
    for path in set(re.findall(r"fastsim: ((?:pt_type|chassis)[A-Za-z_.]*[A-Za-z_])", text)):
        node = vehicle
        for key in path.split("."):
            assert isinstance(node, dict) and key in node, path
            node = node[key]


def test_yaml_tags_read_as_fastsims_tagged_variants(cli, tmp_path):
    # serde_yaml writes an externally tagged enum as a YAML tag: "pt_type: !HEV" and
    # "eff_interp: !Constant 0.98..." read as the one-key mappings FASTSim writes otherwise
    text = PRIUS.read_text()
    tagged = text.replace("pt_type:\n  HEV:\n", "pt_type: !HEV\n", 1).replace(
        "eff_interp:\n        Constant: ", "eff_interp: !Constant ", 1
    )
    assert tagged.count("!") == 2
    src = tmp_path / "tagged.yaml"
    src.write_text(tagged)
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    assert _import(cli, PRIUS, a)[0] == 0
    code, _, err = _import(cli, src, b)
    assert code == 0, err
    strip = lambda t: [ln for ln in t.splitlines() if "sha256" not in ln and "tagged" not in ln]  # noqa: E731
    assert strip(a.read_text().replace(PRIUS.name, "X")) == strip(
        b.read_text().replace(src.name, "X")
    )


def test_a_conventional_vehicle_is_refused(cli, tmp_path):
    # a battery-electric vehicle is imported (tests/test_import_fastsim_bev.py)
    out = tmp_path / "x.yaml"
    code, stdout, err = cli("import", "fastsim", FUSION, "--out", out)
    assert_bad_input(
        code, stdout, err, FUSION, "pt_type.Conv", "conventional", "no hevstudy topology"
    )
    assert not out.exists()


_PRIUS_TEXT = PRIUS.read_text()
# the engine's power line, once in the file: "      pwr_out_max_watts: 71000.0"
_FC_POWER = "      pwr_out_max_watts: 71000.0\n"
# the engine's efficiency at 20 % ("- 0.38", its first of two) made 1.38
_FC_ETA = "              - 0.38\n"


@pytest.mark.parametrize(
    ("text", "fragments"),
    [
        ("pt_type: [unclosed\n", ("invalid YAML",)),
        ((DATA / "studies" / "series_min.yaml").read_text(), ("not a FASTSim 3 vehicle file",)),
        (
            _PRIUS_TEXT.replace(_FC_POWER, ""),
            ("pt_type.HEV.fc.pwr_out_max_watts", "missing field"),
        ),
        (
            _PRIUS_TEXT.replace("pt_type:\n  HEV:\n", "pt_type:\n  FCEV:\n", 1),
            ("pt_type.FCEV", "unknown FASTSim powertrain"),
        ),
        (
            _PRIUS_TEXT.replace(_FC_ETA, "              - 1.38\n", 1),
            ("pt_type.HEV.fc.eff_interp_from_pwr_out", "(0, 1]"),
        ),
        (
            _PRIUS_TEXT.replace("mass_kilograms: 1635.0", "mass_kilograms: ~"),
            ("mass_kilograms", "empty"),
        ),
        (
            # 1 cm: hevstudy's plausibility bound on a wheel radius is [0.05, 3] m
            _PRIUS_TEXT.replace("wheel_radius_meters: 0.3175", "wheel_radius_meters: 0.01"),
            ("chassis.wheel_radius_meters", "vehicle.wheel_radius_m", "[0.05, 3]"),
        ),
    ],
    ids=[
        "not_yaml",
        "a_study",
        "missing_field",
        "unknown_powertrain",
        "bad_curve",
        "no_mass",
        "implausible",
    ],
)
def test_bad_input_names_the_file_and_field(cli, tmp_path, text, fragments):
    assert _PRIUS_TEXT.count(_FC_POWER) == 1 and _PRIUS_TEXT.count(_FC_ETA) == 2
    src = tmp_path / "vehicle.yaml"
    src.write_text(text)
    out = tmp_path / "out.yaml"
    assert_bad_input(*_import(cli, src, out), src, *fragments)
    assert not out.exists()


def test_an_existing_out_is_kept_without_force(cli, tmp_path):
    out = tmp_path / "study.yaml"
    out.write_text("mine\n")
    code, stdout, err = cli("import", "fastsim", PRIUS, "--out", out)
    assert_bad_input(code, stdout, err, out, "--out", "--force")
    assert out.read_text() == "mine\n"
    code, _, err = _import(cli, PRIUS, out, "--force")
    assert code == 0, err
    assert out.read_text().startswith("# Imported from the FASTSim 3 vehicle file")


def test_the_imported_prius_runs_charge_sustaining_to_optimal(cli, prius_study, tmp_path):
    # a coarse grid (the study's own is 1201 x 201): about 1 s of DP once numba is compiled
    out = tmp_path / "run"
    code, _, err = cli(
        "run",
        str(prius_study),
        "--out",
        str(out),
        "--set",
        "solver.soc_points=201",
        "--set",
        "solver.control_points=51",
    )
    assert code == 0, err
    job = json.loads((out / "results.json").read_text())["jobs"][0]
    assert job["status"] == "optimal"
    # charge-sustaining: starts at FASTSim's res.state.soc ("soc: 0.5") and ends at or above
    # it, within one step of the 201-point grid over the 0.25..0.95 window (0.0035)
    assert job["initial_soc_battery"] == 0.5
    assert 0.5 <= job["final_soc_battery"] <= 0.5 + 0.7 / 200 + 1e-9
    assert job["fuel_l_per_100km"] > 0


def test_cycle_and_json_options(cli, tmp_path):
    out = tmp_path / "hwfet.yaml"
    code, stdout, err = _import(cli, PRIUS, out, "--cycle", "hwfet", "--json")
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["powertrain"] == "HEV" and summary["cycle"] == "hwfet"
    assert set(summary["fit_efficiency_error"]) == {"engine", "motor"}
    assert yaml.safe_load(out.read_text())["cycle"] == {"name": "hwfet"}
    code, stdout, err = _import(cli, PRIUS, tmp_path / "x.yaml", "--cycle", "nowhere")
    assert_bad_input(code, stdout, err, "--cycle", "nowhere", "cycles list")


@pytest.mark.parametrize(
    ("cycle", "fastsim_j"),
    # FASTSim 3.1.0's own run of this vehicle file (fastsim.SimDrive(Vehicle.from_resource(
    # "2016_TOYOTA_Prius_Two.yaml"), Cycle.from_resource("udds.csv")).walk(), 2026-12-24):
    # veh.state.energy_tractive_joules, the net wheel energy (drag + rolling; flat, no net
    # acceleration); its cycles are hevstudy's (same distance, 11990.433 / 16506.817 m)
    [("udds", 2276453.925037022), ("hwfet", 5094735.988114748)],
)
def test_the_road_load_is_fastsims(cli, prius_study, cycle, fastsim_j):
    code, out, err = cli("cycles", "show", cycle, "--vehicle", str(prius_study), "--json")
    assert code == 0, err
    s = json.loads(out)
    net_j = (s["traction_energy_kwh"] - s["braking_energy_kwh"]) * 3.6e6
    assert net_j == pytest.approx(fastsim_j, rel=1e-8)
