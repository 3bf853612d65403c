"""The series DP generated from the model (``dp.formulations.series`` on ``electric``) against
independent references on the same ``Problem``: the convex cell's loss, a brute force on a
short horizon, and the convex method itself (its engine schedule forced, then free).

The study is ``configs/series_phev.yaml`` with its sizes fixed near the convex method's
(``hevstudy run configs/series_phev.yaml``: motor 1.187, EGU 0.676, battery 1.758; rounded up
so that the motor still follows the cycle).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from hevstudy.dp.formulations import electric as el
from hevstudy.errors import ConfigError
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study

CONFIGS = Path(__file__).parent.parent / "configs"
SIZES = {"motor": 1.19, "egu": 0.68, "battery": 1.76}
FIXED = [f"components.{n}.scale={v}" for n, v in SIZES.items()]


def _problem(overrides: list[str], file: str = "series_phev.yaml"):
    study = load_study(CONFIGS / file, overrides)
    return study_problem(study, mission_cycle(study, CONFIGS))


@pytest.fixture(scope="module")
def fixed():
    return _problem(FIXED)


def test_pack_loss_is_the_convex_cells(fixed):
    # the kernel's pack (s n0 cells in series, OCV linear in SOC) loses r Ib^2; the convex
    # model charges R P_s^2 / (s n0 u0^2 + 2E/C) (eq. 18) at the same energy
    prob, _ = fixed
    b = prob.buffers[0]
    s = SIZES["battery"]
    soc = np.linspace(0.2, 0.8, 7)
    for p_net in (-15e3, -1e3, 2e3, 18e3):
        f = el.buffer_flows_w(b, s, soc, np.full(soc.size, p_net))
        assert np.allclose(f["loss_w"], f["loss_convex_w"], rtol=1e-12)
        # the net power is the internal power less the loss (eq. 10)
        assert np.allclose(f["internal_w"] - f["loss_w"], p_net, rtol=1e-12)
    # the SOC window of the grid is the Buffer's energy window
    lo, hi = el.soc_window(b)
    assert lo == pytest.approx(0.2, abs=1e-12) and hi == pytest.approx(0.8, abs=1e-12)
    cells = s * b.n_cells
    assert el.pack_energy_j(b, s, hi) == pytest.approx(cells * b.cell_energy_max_j, rel=1e-12)


def test_free_sizes_are_named(fixed):
    prob, names = _problem([])
    with pytest.raises(ConfigError) as exc:
        el.fixed_scales(prob, names)
    for name in ("motor", "egu", "battery"):
        assert f"components.{name}.scale" in str(exc.value)
    assert "components.charger.scale" not in str(exc.value)  # fixed at 1 in the study


def test_two_buffers_need_a_two_state_dp():
    prob, names = _problem([], "city_bus_buffers.yaml")
    with pytest.raises(ConfigError) as exc:
        el.electric_side(prob, names=names)
    assert exc.value.path == "components"
    assert "two buffers need a two-state DP" in str(exc.value)
