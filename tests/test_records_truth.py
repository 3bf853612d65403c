"""Records that tell the truth (issue 22): every figure a record gives is the design's.

- the two-buffer DP's sizes and component costs count both buffers.

The studies: tests/data/studies/series_min.yaml and configs/city_bus_buffers.yaml cut to four
stops (tests/test_dp_buffers.py's ``_reduced``), run through the real CLI and store.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import ROOT
from test_dp_buffers import COARSE, _reduced

from hevstudy.cli.app import app
from hevstudy.cli.output import guarded

SERIES_MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
BUS = ROOT / "configs" / "city_bus_buffers.yaml"


def _run(study: Path, out: Path, *sets: str, only: str | None = None) -> list[dict]:
    args = ["run", str(study), "--out", str(out), "-q", "-j", "1"]
    for s in sets:
        args += ["--set", s]
    if only is not None:
        args += ["--only", only]
    code = guarded(app, args)
    assert code == 0, code
    return json.loads((out / "results.json").read_text())["jobs"]


def _csv(path: Path) -> dict[str, np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return {
        c: np.array([float(r[i]) if r[i] != "" else np.nan for r in rows[1:]])
        for i, c in enumerate(rows[0])
    }


def _write(tmp: Path, data: dict, name: str) -> Path:
    path = tmp / name
    path.write_text(yaml.safe_dump(data))
    return path


# ---- 1. the two-buffer DP's record counts both buffers ---------------------------------------


def test_two_buffer_dp_record_costs_both_buffers(tmp_path: Path):
    """The reduced bus with every size fixed at scale 1. Eq. 31 per component, from the
    config's prices: cost per 100 km = price x (1 + i (n + 1) / 2) / (n x 70,000 km) x 100 km
    with i = 0.05.

    - supercapacitor: 200 cells x (5400 C)^2 / (2 x 2000 F) = 200 x 7290 J = 0.405 kWh at
      10,000 EUR/kWh = 4050 EUR over 10 years: 4050 x 1.275 / 7000 = 0.737679 EUR/100 km;
    - battery: 100 cells x (3.4 V x 162,000 C + 162,000^2 / (2 x 270,000 F)) = 100 x 599,400 J
      = 16.65 kWh at 500 EUR/kWh = 8325 EUR over 5 years: 8325 x 1.15 / 3500 = 2.735357;
    - motor, EGU and charger have no price in the config (the charger at 0 EUR/kW): 0.
    """
    data = _reduced("dp", options=COARSE)
    for name in ("battery", "supercapacitor", "charger", "egu"):
        data["components"][name]["scale"] = 1.0
    data["sweep"] = {}
    (rec,) = _run(_write(tmp_path, data, "bus.yaml"), tmp_path / "o")
    assert rec["status"] == "optimal", rec["message"]
    assert set(rec["sizes"]) >= {"battery", "supercapacitor"}
    assert rec["sizes"]["supercapacitor"]["scale"] == pytest.approx(1.0)
    comp = rec["component_costs_eur_per_100km"]
    assert comp["supercapacitor"] == pytest.approx(4050 * 1.275 / 7000, rel=1e-9)
    assert comp["battery"] == pytest.approx(8325 * 1.15 / 3500, rel=1e-9)
    assert sum(v for k, v in comp.items() if k not in ("battery", "supercapacitor")) == 0.0
    costs = rec["costs_eur_per_100km"]
    assert costs["component"] == pytest.approx(sum(comp.values()), rel=1e-12)
    assert costs["total"] == pytest.approx(costs["operational"] + costs["component"], rel=1e-12)
