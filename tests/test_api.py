"""The Python API (docs/api.md): load, run, open, tables; ``import hevstudy`` stays light."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from conftest import DATA

import hevstudy
from hevstudy.errors import ConfigError

MIN = DATA / "studies" / "series_min.yaml"


def test_import_loads_no_solver():
    code = (
        "import sys, hevstudy; heavy = [m for m in ('cvxpy', 'numba', 'clarabel', 'pandas', "
        "'hevstudy.convex', 'hevstudy.dp') if m in sys.modules]; print(heavy)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_load_study_with_overrides_as_a_mapping():
    s = hevstudy.load_study(
        MIN, {"components.battery.cells_series": 48, "prices.fuel_eur_per_l": 2.0}
    )
    assert s.components["battery"].cells_series == 48
    assert s.prices.fuel_eur_per_l == 2.0
    with pytest.raises(ConfigError, match="components.battery.cells_series"):
        hevstudy.load_study(MIN, {"components.battery.cells_series": -1})


def test_run_then_open_results_and_tables(tmp_path):
    res = hevstudy.run(MIN, tmp_path / "out", jobs=1, executor="serial")
    assert len(res) == 1 and not res.bad_input
    df = res.to_dataframe()
    row = df.iloc[0]
    assert row["status"] == "optimal" and row["method"] == "convex"
    # the columns come from the record: the same numbers as results.json
    rec = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    assert row["cost_total_eur_per_100km"] == rec["costs_eur_per_100km"]["total"]
    assert row["fuel_l_per_100km"] == rec["fuel_l_per_100km"]
    assert row["sizes.battery.energy_kwh"] == rec["sizes"]["battery"]["energy_kwh"]
    assert row["forward_simulation.ok"] == rec["forward_simulation"]["ok"]
    again = hevstudy.open_results(tmp_path / "out")
    assert again.to_dataframe().equals(df)
    traj = again.trajectory(rec["name"])
    assert {"time_s", "soc_battery"} <= set(traj.columns)
    assert len(traj) == len(again.trajectory(rec["id"]))
    with pytest.raises(KeyError, match="tiny-series"):
        again.job("no-such-job")


def test_open_results_of_a_folder_without_results(tmp_path):
    with pytest.raises(ConfigError, match="no results.json"):
        hevstudy.open_results(tmp_path)
