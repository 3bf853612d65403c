"""The report under a non-cost ``objective:``: the shadow-price table headed with the objective
the convex minimised (its name and unit), and the cost-versus-CO2 front of a sweep over a
weighted-sum objective's ``co2_per_kg`` (tests/test_co2.py tests the price and cap fronts)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data" / "studies"
PLUGIN = DATA / "series_plugin_min.yaml"
#: one engine-on threshold (30 kW, as series_plugin_co2_sweep.yaml): one convex solve per job
ONE_THRESHOLD = "solver: {engine_on_thresholds_kw: [30]}"


def _run(cli, tmp_path: Path, name: str, body: str) -> tuple[Path, list[dict]]:
    study = tmp_path / f"{name}.yaml"
    study.write_text(f"extends: {PLUGIN}\nname: {name}\n{ONE_THRESHOLD}\n{body}")
    out = tmp_path / f"{name}_out"
    code, _o, err = cli("run", study, "--out", out, "-q")
    assert code == 0, err
    return out, json.loads((out / "results.json").read_text())["jobs"]


def _tables(cli, out: Path) -> dict[str, dict]:
    code, text, err = cli("report", out, "--format", "json")
    assert code == 0, err
    return {t["key"]: t for t in json.loads(text)}


@pytest.fixture(scope="module")
def weighted(tmp_path_factory):
    """The plug-in study at the weighted sum {cost_per_eur: 1, co2_per_kg: w}, w = 0, 0.3, 1
    (as CO2 prices of 0, 300, 1000 EUR/t: docs/convex.md, "CO2")."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    tmp = tmp_path_factory.mktemp("weighted")
    study = tmp / "w.yaml"
    study.write_text(
        f"extends: {PLUGIN}\nname: w\n{ONE_THRESHOLD}\n"
        "objective: {cost_per_eur: 1, co2_per_kg: 0}\n"
        "sweep:\n  - grid: {objective.co2_per_kg: [0, 0.3, 1]}\n"
    )
    out = tmp / "o"
    assert guarded(app, ["run", str(study), "--out", str(out), "-q"]) == 0
    return out, json.loads((out / "results.json").read_text())["jobs"]


def test_a_weighted_sum_sweep_traces_a_co2_front(weighted, cli):
    out, jobs = weighted
    t = _tables(cli, out)["co2_front_co2_per_kg"]
    assert "weighted-sum" in t["title"]
    assert "co2_per_kg [1/kg]" in t["columns"]
    co2 = t["columns"].index("CO2 wtw [g/km]")
    cost = t["columns"].index("cost without CO2 price [EUR/100km]")
    by_name = {r["name"]: r for r in jobs}
    assert len(t["rows"]) == 3
    for row in t["rows"]:
        rec = by_name[row[1]]
        assert row[co2] == pytest.approx(rec["co2_wtw_g_per_km"])
        # no CO2 price in the study: the own cost is the total
        assert row[cost] == pytest.approx(rec["costs_eur_per_100km"]["total"])
        assert row[-1] is False  # every point of a front is non-dominated
    # a larger CO2 weight: less CO2 at more cost (measured 37.9, 37.1, 35.8 g/km; the w = 0
    # job is the free optimum of tests/test_co2.py's price sweep, 37.9 g/km)
    by_w = sorted(t["rows"], key=lambda row: row[2])
    assert [row[co2] for row in by_w] == sorted((row[co2] for row in by_w), reverse=True)
    assert [row[cost] for row in by_w] == sorted(row[cost] for row in by_w)


def test_the_weighted_front_figure_is_drawn(weighted, cli):
    out, _jobs = weighted
    code, _text, err = cli("plot", out, "--format", "png")
    assert code == 0, err
    assert (out / "plots" / "co2_front_co2_per_kg.png").stat().st_size > 5000


def test_the_shadow_prices_name_each_jobs_objective(weighted, cli):
    out, _jobs = weighted
    title = _tables(cli, out)["sensitivities"]["title"]
    assert "change of the total cost" not in title
    assert "cost_per_eur=1, co2_per_kg=0.3" in title and "EUR-equivalent" in title


def test_the_shadow_prices_name_a_co2_objective_and_its_unit(cli, tmp_path):
    out, jobs = _run(cli, tmp_path, "co2", "objective: co2\n")
    assert jobs[0]["objective_unit"] == "kg/100km"
    title = _tables(cli, out)["sensitivities"]["title"]
    assert "change of the objective co2 [kg/100km] per unit of each field" in title
    assert "change of the total cost" not in title
