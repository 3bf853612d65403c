"""``hevstudy import fastsim`` of a battery-electric vehicle: FASTSim 3.1.0's shipped 2022
Renault Zoe ZE50 R135 (tests/data/fastsim, origin and licence in its README.md) as a
``topology: electric`` study, through the real CLI (issue 24).

The values checked by hand are read from tests/data/fastsim/2022_Renault_Zoe_ZE50_R135.yaml, the
line quoted beside each. FASTSim's own consumption of the car (benchmarks/fastsim_bev_peer.py)
and what the import gives are in docs/import.md ("Battery-electric vehicles").
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.conftest import DATA, run_in_process
from tests.test_hostile_inputs import assert_bad_input

FASTSIM = DATA / "fastsim"
ZOE = FASTSIM / "2022_Renault_Zoe_ZE50_R135.yaml"
FUSION = FASTSIM / "2012_Ford_Fusion.yaml"
CYCLES = Path(__file__).resolve().parents[1] / "cycles"

#: the Zoe's em.eff_interp_achieved: "grid:" under "data:" (power fractions of its
#: "pwr_out_max_watts: 100000.0") and "values:" (efficiencies), as the file lists them
EM_GRID = [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
EM_ETA = [0.84, 0.86, 0.88, 0.9, 0.91, 0.92, 0.9400000000000001, 0.95, 0.95, 0.9400000000000001]
EM_ETA = [*EM_ETA, 0.93]
#: res "eff_interp: Constant: 0.9848857801796105" (one way; sqrt(0.97))
RES_ETA = 0.9848857801796105


@pytest.fixture(scope="module")
def zoe(tmp_path_factory) -> tuple[Path, str]:
    """The imported study (``hevstudy import fastsim ZOE --out X.yaml --json``, in this process:
    what is checked is the file and the summary, not a fresh interpreter's start) and the
    command's JSON summary."""
    out = tmp_path_factory.mktemp("zoe") / "zoe.yaml"
    code, stdout, err = run_in_process("import", "fastsim", ZOE, "--out", out, "--json")
    assert code == 0, err
    return out, stdout


@pytest.fixture(scope="module")
def zoe_run(zoe) -> dict:
    """``hevstudy run X.yaml`` of the imported study (UDDS, its --cycle default), in this
    process: the job's record."""
    study, _ = zoe
    out = study.parent / "run"
    code, _, err = run_in_process("run", study, "--out", out, "-q")
    assert code == 0, err
    return json.loads((out / "results.json").read_text())["jobs"][0]


def test_the_zoe_imports_to_an_electric_convex_study_that_validates(cli, zoe):
    study, summary = zoe
    s = json.loads(summary)
    assert (s["powertrain"], s["topology"], s["method"]) == ("BEV", "electric", "convex")
    assert set(s["fit_efficiency_error"]) == {"motor"}
    code, out, err = cli("validate", str(study), "--json")
    assert code == 0, err
    v = json.loads(out)
    assert (v["topology"], v["method"]) == ("electric", "convex")
    assert {c["type"] for c in v["components"]} == {
        "electric_machine",
        "final_drive",
        "battery",
        "charger",
    }
    doc = yaml.safe_load(study.read_text())
    assert doc["vehicle"]["mass_kg"] == 1600.0  # "mass_kilograms: 1600.0"
    assert doc["vehicle"]["auxiliary_power_w"] == 250.0  # "pwr_aux_base_watts: 250.0"
    comps = doc["components"]
    assert comps["motor"]["max_power_kw"] == 100.0  # em "pwr_out_max_watts: 100000.0"
    assert comps["final_drive"]["efficiency"] == 0.92  # transmission "eff_interp: 0.92"
    bat = comps["battery"]
    cell = bat["cell"]
    # res "energy_capacity_joules: 196776000.0" = 54.66 kWh = cells x u0 x capacity
    energy_kwh = bat["cells_series"] * cell["u0_v"] * cell["capacity_ah"] / 1e3
    assert energy_kwh == pytest.approx(196776000.0 / 3.6e6, rel=1e-9)
    assert (bat["soc_min"], bat["soc_max"]) == (0.029, 0.98)  # "min_soc: 0.029", "max_soc: 0.98"
    assert bat["soc_initial"] == 0.5  # res.state "soc: 0.5"
    # the assumed home charger, and a charge long enough to fill the battery from its start:
    # (0.98 - 0.5) x 54.66 kWh / (7.4 kW x 0.86) = 4.12 h, 14880 s in whole minutes
    assert (comps["charger"]["power_kw"], comps["charger"]["efficiency"]) == (7.4, 0.86)
    assert doc["charging"]["mode"] == "before_route"
    assert doc["charging"]["duration_s"] == 14880.0


def test_the_imported_zoe_runs_with_the_real_cli(zoe_run):
    rec = zoe_run
    assert rec["status"] == "optimal" and rec["method"] == "convex"
    # charged before the route and back at the start SOC: what it charged is what it used
    assert rec["initial_soc_battery"] == pytest.approx(0.5, abs=1e-9)
    assert rec["final_soc_battery"] == pytest.approx(0.5, abs=1e-7)
    assert rec["fuel_l_per_100km"] == 0.0
    # every braking power regenerated (electricity is priced): the friction brake idle
    assert rec["brake_energy_kwh"] < 1e-6
    # at the plug: what the battery stored over the charger's assumed 0.86 (its cell's token
    # resistance loses under 1e-4 W at the ~0.4 kW of a 4-hour charge)
    assert rec["electricity_kwh_per_100km"] * rec["distance_m"] / 1e5 == pytest.approx(
        rec["charged_energy_kwh_battery"] / 0.86, rel=1e-6
    )


def test_every_value_line_names_its_source(zoe):
    text = zoe[0].read_text()
    values = 0
    for line in text.splitlines():
        if line.lstrip().startswith("#"):
            continue  # a comment line
        # every key line, a value or a section header, names its source
        assert re.search(r"  # (fastsim: \S|assumed, because \S)", line), line
        body = line.split("  #", 1)[0]
        values += bool(re.match(r"^\s*[A-Za-z_0-9]+:\s*\S", body))
    assert values >= 35  # every field written, not a vacuous pass
    # every FASTSim path named exists in the file
    vehicle = yaml.safe_load(ZOE.read_text())
    paths = set(re.findall(r"fastsim: ((?:pt_type|chassis)[A-Za-z_.]*[A-Za-z_])", text))
    assert "pt_type.BEV.res.state.soc" in paths
    for path in paths:
        node = vehicle
        for key in path.split("."):
            assert isinstance(node, dict) and key in node, path
            node = node[key]


_FIT = re.compile(
    r"# fit: efficiency error over the power fractions weighed, (-?[\d.]+)\.\.([\d.]+): RMS "
    r"([\d.]+) points, at most ([\d.]+) below the data; at most ([\d.]+) above it anywhere"
)


def test_the_motor_fit_follows_fastsims_curve_within_its_stated_error(zoe):
    # the errors the study states beside the fit, recomputed from FASTSim's curve: the model's
    # efficiency P / (P + c1 P + c2 P^2) against FASTSim's eta(P / P_max) x the battery's
    # one-way efficiency (folded into the motor), on the fit's grid (fractions k / 400 and the
    # breakpoints); stated to 2 decimals, so within 0.005 points
    zoe_em = yaml.safe_load(ZOE.read_text())["pt_type"]["BEV"]["em"]["eff_interp_achieved"]
    assert zoe_em["data"]["grid"][0]["data"] == EM_GRID
    assert zoe_em["data"]["values"]["data"] == EM_ETA
    text = zoe[0].read_text()
    (stated,) = _FIT.findall(text)
    lo, hi, rms, under, over = map(float, stated)
    assert (lo, hi) == (-1.0, 0.2)
    loss = yaml.safe_load(text)["components"]["motor"]["loss"]
    assert loss["c0_kw"] == [0.0] and loss["c2_per_kw"][0] >= 0
    # P / (P + c1 P + c2 P^2) = 1 / (1 + c1 + c2 P), P = f x 100 kW
    c1, c2 = loss["c1"][0], loss["c2_per_kw"][0] * 100.0
    f = np.union1d(np.arange(1, 401) / 400, EM_GRID[1:])
    data = np.interp(f, EM_GRID, EM_ETA) * RES_ETA
    model = 1.0 / (1.0 + c1 + c2 * f)
    err = 100 * (model - data)
    window = f <= hi + 1e-12
    gen = f.size  # the generating branch, exact: its error is 0 at each fraction of -1..0
    assert np.sqrt(np.sum(err[window] ** 2) / (window.sum() + gen)) == pytest.approx(rms, abs=0.005)
    assert -np.min(err[window]) == pytest.approx(under, abs=0.005)
    assert np.max(err) == pytest.approx(over, abs=0.005)
    # and between the grid points, from 0.0025 of P_max up: never above the data by more than
    # stated, nor below it by more than stated where the fit weighs
    fine = np.linspace(0.0025, 1.0, 20001)
    e_fine = 100 * (1.0 / (1.0 + c1 + c2 * fine) - np.interp(fine, EM_GRID, EM_ETA) * RES_ETA)
    assert np.max(e_fine) <= over + 0.005
    assert -np.min(e_fine[fine <= hi]) <= under + 0.005
    # generating: FASTSim 3.1.0 converts every power at eta(0) = 0.84 ("- 0.0" -> "- 0.84"),
    # stored at the battery's one-way efficiency: a loss (1 - 0.84 x 0.98489) |P|, exactly
    assert loss["c1_generating"][0] == pytest.approx(-(1 - 0.84 * RES_ETA), rel=1e-9)
    assert loss["c2_generating_per_kw"] == [0.0]


def _cycle(name: str) -> tuple[np.ndarray, np.ndarray]:
    """time [s] and speed [m/s] of a shipped cycle file (cycles/NAME.csv)."""
    lines = [ln for ln in (CYCLES / f"{name}.csv").read_text().splitlines() if ln[:1] != "#"]
    assert lines[0] == "time_s,speed_mps,grade"
    rows = np.array([[float(x) for x in ln.split(",")] for ln in lines[1:]])
    assert np.all(rows[:, 2] == 0.0)  # flat
    return rows[:, 0], rows[:, 1]


def test_the_consumption_equals_a_hand_replay(zoe, zoe_run):
    # the record's battery energy (what the car charged for UDDS, back at its start SOC) is the
    # study's own model replayed by hand, one constant power per 1 s step of cycles/udds.csv:
    # wheel power F v with v the step's mean speed, a its speed change over dt (so m v a is the
    # change of kinetic energy), F = (m + I_wheels / r^2) a + c_r m g (moving) + rho c_d A v^2
    # / 2; the final drive's 0.92 (divided motoring, multiplied generating); the motor's fitted
    # loss max(c1 P + c2 P^2, c1_gen P), the battery's efficiency in it; the auxiliaries'
    # 250 W on the bus; the cell's u0 I - R I^2 = bus power, stored energy u0 I dt
    doc = yaml.safe_load(zoe[0].read_text())
    veh, comps = doc["vehicle"], doc["components"]
    m, r = veh["mass_kg"], veh["wheel_radius_m"]
    m_eff = m + veh["rotating_inertia"]["wheels_kgm2"] / r**2
    c_air = (
        0.5
        * veh["air_density_kg_per_m3"]
        * (veh["aero"]["drag_coefficient"] * veh["aero"]["frontal_area_m2"])
    )
    t, v_s = _cycle("udds")
    dt = np.diff(t)
    v = 0.5 * (v_s[1:] + v_s[:-1])
    a = np.diff(v_s) / dt
    rolling = np.where(v > 0, veh["rolling_resistance_coefficient"] * m * veh["gravity_mps2"], 0)
    p_wheel = (m_eff * a + rolling + c_air * v * v) * v
    eta_fd = comps["final_drive"]["efficiency"]
    p = np.where(p_wheel > 0, p_wheel / eta_fd, p_wheel * eta_fd)
    loss = comps["motor"]["loss"]
    p_loss = np.maximum(
        loss["c1"][0] * p + loss["c2_per_kw"][0] / 1e3 * p * p, loss["c1_generating"][0] * p
    )
    p_bus = p + p_loss + veh["auxiliary_power_w"]
    cell = comps["battery"]["cell"]
    u0, res = cell["u0_v"], cell["resistance_ohm"]
    i = (u0 - np.sqrt(u0 * u0 - 4 * res * p_bus)) / (2 * res)
    stored_kwh = float(dt @ (u0 * i)) / 3.6e6
    assert zoe_run["distance_m"] == pytest.approx(float(dt @ v), rel=1e-12)
    # measured 2.4e-9 apart (the solver's tolerance); without the cell's R I^2, 5.7e-5
    assert zoe_run["charged_energy_kwh_battery"] == pytest.approx(stored_kwh, rel=1e-6)
    # about 1.379 kWh: 11.50 kWh/100 km over UDDS's 11.99 km; FASTSim 3.1.0's own run of the
    # car uses 11.62 (its battery's chemical energy, benchmarks/fastsim_bev_peer.py), the
    # motor's fitted line -1.1 % from FASTSim's concave loss (docs/import.md)
    assert stored_kwh / (zoe_run["distance_m"] / 1e5) == pytest.approx(11.62, rel=0.02)


def test_a_conventional_vehicle_is_still_refused(cli, tmp_path):
    out = tmp_path / "x.yaml"
    code, stdout, err = cli("import", "fastsim", FUSION, "--out", out)
    # the refusal names the topologies hevstudy has, the electric one among them, and what
    # can be imported instead
    assert_bad_input(
        code,
        stdout,
        err,
        FUSION,
        "pt_type.Conv",
        "conventional",
        "no hevstudy topology",
        "electric (motor, battery)",
        "battery-electric vehicle (BEV)",
    )
    assert not out.exists()
