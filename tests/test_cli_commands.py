"""A walk through every command on real input: validate, schema, cycles, plan, run, report, plot."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).parent / "data" / "studies"
DPM = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"


def test_validate_summary(cli):
    code, out, err = cli("validate", DATA / "series_min.yaml")
    assert code == 0, err
    assert "tiny-series" in out and "valid" in out and "NEDC" in out


def test_schema_is_json_schema(cli):
    code, out, _err = cli("schema")
    assert code == 0
    s = json.loads(out)
    assert s["title"] == "Study" and "components" in s["properties"]


def test_cycles_list_json(cli):
    code, out, err = cli("cycles", "list", "--json")
    assert code == 0, err
    rows = json.loads(out)
    names = {r["name"] for r in rows}
    assert {"NEDC", "UDDS", "HWFET"} <= names


def test_cycles_show_json_with_vehicle(cli):
    code, out, err = cli("cycles", "show", "nedc", "--json", "--vehicle", DATA / "series_min.yaml")
    assert code == 0, err
    s = json.loads(out)
    assert s["duration_s"] == 1179  # shipped trace: 1180 s regulation, last idle sample absent
    assert s["distance_km"] == pytest.approx(11.01, abs=0.01)  # UN ECE R83: 11.007 km
    assert s["max_speed_kmh"] == pytest.approx(120.0)
    assert s["traction_energy_kwh"] > s["braking_energy_kwh"] > 0
    # Wh/km is the energy over the distance
    assert s["traction_energy_wh_per_km"] == pytest.approx(
        s["traction_energy_kwh"] * 1000 / s["distance_km"], rel=1e-3
    )


def test_cycles_show_table(cli):
    code, out, _err = cli("cycles", "show", "udds")
    assert code == 0 and "distance_km" in out


@pytest.fixture(scope="module")
def small_sweep_out(tmp_path_factory):
    """Three DP jobs at DPM's coarse grid: a sweep over the fuel price and the initial SOC."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    tmp = tmp_path_factory.mktemp("sweep")
    data = yaml.safe_load(DPM.read_text())
    data["solver"].update({"soc_points": 61, "control_points": 21})
    data["sweep"] = {"grid": {"components.battery.soc_initial": [0.5, 0.55, 0.6]}}
    study = tmp / "s.yaml"
    study.write_text(yaml.safe_dump(data))
    out = tmp / "out"
    assert guarded(app, ["run", str(study), "--out", str(out), "-j", "1", "-q"]) == 0
    return out


@pytest.mark.parametrize("fmt", ["md", "csv", "latex", "json"])
def test_report_formats(cli, small_sweep_out, fmt):
    code, out, err = cli("report", small_sweep_out, "--format", fmt)
    assert code == 0, err
    assert ("soc\\_initial=0.55" if fmt == "latex" else "soc_initial=0.55") in out
    if fmt == "json":
        tables = json.loads(out)
        assert tables[0]["key"] == "summary" and len(tables[0]["rows"]) == 3
    if fmt == "latex":
        assert r"\begin{tabular}" in out and r"soc\_initial" in out


def test_report_csv_folder(cli, small_sweep_out, tmp_path):
    code, _out, err = cli("report", small_sweep_out, "--format", "csv", "--output", tmp_path / "t")
    assert code == 0, err
    assert (tmp_path / "t" / "summary.csv").read_text().startswith("job,method,status")


def test_plot_writes_png_and_svg(cli, small_sweep_out):
    # one job's figures (its SOC and power, each in both formats) are what is checked: the
    # sweep's other two jobs and its study figures drawn too took about half the test's CPU.
    # The whole folder's drawing is tests/test_store_trust.py's resumed two-job folder and
    # tests/test_plot_formats.py's; the study figures tests/test_report_plots.py's.
    job = json.loads((small_sweep_out / "results.json").read_text())["jobs"][1]["name"]
    code, _out, err = cli(
        "plot", small_sweep_out, "--job", job, "--format", "png", "--format", "svg"
    )
    assert code == 0, err
    pngs = list((small_sweep_out / "plots").glob("*.png"))
    svgs = list((small_sweep_out / "plots").glob("*.svg"))
    assert pngs and len(pngs) == len(svgs)
    assert any(p.name.startswith("soc_") for p in pngs)
    assert any(p.name.startswith("power_") for p in pngs)
    # PNG signature
    assert pngs[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_unknown_job(cli, small_sweep_out):
    code, _out, err = cli("plot", small_sweep_out, "--job", "nope")
    assert code == 2 and "nope" in err
