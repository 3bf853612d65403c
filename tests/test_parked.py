"""A parked vehicle consumes nothing, and the AER is the paper's (issue: honest numbers).

Sources of the figures asserted here:
- parking-length independence: the cost per 100 km, the consumption and the AER of a design
  are per distance driven; a vehicle that is switched off while parked, charged at a lossy
  but constant-efficiency charger, draws the same energy however long it stands (as long as
  the charger has time to fill it).
- hand calculations below for the no-load loss and the auxiliary load.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hevstudy.powertrain.mission import mission_cycle, parked_intervals
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study
from tests.conftest import PHEV_DAY, solve_phev

ROOT = Path(__file__).resolve().parent.parent
PHEV = ROOT / "configs" / "phev_parallel.yaml"

#: one xdist worker with tests/test_price_direction.py: both read the same solve
pytestmark = PHEV_DAY


def _solve(overrides: list[str]):
    """The shipped day at one threshold (``solve_phev``, a few seconds) with ``overrides``."""
    return solve_phev(*overrides)


def test_machine_loses_nothing_standing_still():
    """The motor's no-load loss a0 (0.15 kW at 0 rpm in the shipped map) is charged only on
    intervals where it turns: zero on every standstill interval, the map's value elsewhere."""
    st = load_study(PHEV)
    cyc = mission_cycle(st, PHEV.parent)
    prob, _ = study_problem(st, cyc)
    mot = prob.motor
    iv = cyc.intervals()
    still = (iv.v_start_mps == 0) & (iv.v_end_mps == 0)
    assert still.sum() > 100
    assert np.all(mot.loss_a0_w[still] == 0.0)
    # 0.15 kW + 3 W per rad/s (configs/phev_parallel.yaml's comment), where it turns
    turning = ~still & (mot.speed_rad_s > 10)
    expect = 150.0 + 3.0 * mot.speed_rad_s[turning]
    assert mot.loss_a0_w[turning] == pytest.approx(expect, rel=2e-3)


def test_parked_intervals_cover_the_inserted_parking():
    """2 h at work and 12 h overnight (configs/phev_parallel.yaml): 50,400 s of parking, plus the
    WLTC's own standstill seconds adjacent to it, which the parking-mode charger joins."""
    st = load_study(PHEV)
    cyc = mission_cycle(st, PHEV.parent)
    parked = parked_intervals(cyc)
    dt = np.diff(cyc.time_s)
    assert 50_400 <= float(dt[parked].sum()) <= 50_400 + 60
    iv = cyc.intervals()
    assert np.all(iv.speed_mps[parked] == 0)


@pytest.fixture(scope="module")
def overnight(phev_one_threshold):
    """The same day with 12 h (the shipped day, solved once for the session) and with 6 h of
    overnight parking."""
    short = _solve(["cycle.parking[1].duration_s=21600"])
    return phev_one_threshold, short


def test_parking_length_does_not_change_the_answer(overnight):
    """Same design, consumption, AER and cost with 12 h or 6 h overnight.

    What remains is physics, not a parked loss: the optimum spreads the night's charge over
    the night, and the battery's resistive loss of a charge E at constant power over t is
    R E^2 / (u^2 t). Hand calculation: 36.8 cells x 1.2 mOhm = 44 mOhm, u about 36.8 x 3.9 V
    = 143 V, E about 2.5 kWh (9.0e6 J): R E^2 / u^2 = 1.7e8 J s, so halving the night from
    43,200 s to 21,600 s costs 1.7e8 / 43,200 = 4.0 kJ = 1.1 Wh at the vehicle (measured:
    1.09 Wh at the plug, 2e-4 of the 5.0 kWh a day).
    """
    long_, short = overnight
    assert long_.status == short.status == "optimal"
    d_plug_wh = (short.extra["plug_kwh"] - long_.extra["plug_kwh"]) * 1e3
    assert 0.0 < d_plug_wh < 2.0
    for key in ("operational", "component", "total"):
        assert short.costs_eur_per_100km[key] == pytest.approx(
            long_.costs_eur_per_100km[key], rel=5e-4
        )
    assert short.electricity_kwh_per_100km == pytest.approx(
        long_.electricity_kwh_per_100km, rel=5e-4
    )
    assert short.fuel_l_per_100km == pytest.approx(long_.fuel_l_per_100km, rel=1e-4, abs=1e-6)
    assert short.extra["equivalent_aer_km"] == pytest.approx(
        long_.extra["equivalent_aer_km"], rel=1e-5
    )
    assert short.sizes["battery"]["energy_kwh"] == pytest.approx(
        long_.sizes["battery"]["energy_kwh"], rel=1e-5
    )
    # the figure: about 11.1 kWh/100 km once the parked motor no longer loses energy
    # (13.99 before, 1.32 of 6.62 kWh per day being motor loss while parked)
    assert long_.electricity_kwh_per_100km < 12.0


def test_auxiliary_load_while_parked_is_a_choice():
    """A 1 kW auxiliary load: while parked for 14 h it costs 14 kWh at the vehicle, i.e.
    14 / 0.95 kWh at the plug (charger efficiency 95 %), per 47.3 km day; off by default."""
    base = ["vehicle.auxiliary_power_w=1000"]
    off = _solve(base)
    on = _solve(base + ["charging.auxiliary_while_parked=true"])
    assert off.status == on.status == "optimal"
    plug_off = off.extra["plug_kwh"]
    plug_on = on.extra["plug_kwh"]
    parked_h = 50_400 / 3600.0
    assert plug_on - plug_off == pytest.approx(parked_h * 1.0 / 0.95, rel=2e-3)
    assert on.fuel_l_per_100km == pytest.approx(off.fuel_l_per_100km, rel=1e-4, abs=1e-6)
    assert on.sizes["battery"]["energy_kwh"] == pytest.approx(
        off.sizes["battery"]["energy_kwh"], rel=1e-4
    )


def test_parking_listed_out_of_time_order_is_still_parked():
    """Two parkings given latest first (the second inserted before the first): both are parked,
    7,200 + 43,200 s (found in review: the first's recorded start did not move)."""
    st = load_study(
        PHEV,
        [
            "charging.mode=none",
            "cycle.parking=[{at_s: 3600, duration_s: 43200}, {at_s: 1800, duration_s: 7200}]",
        ],
    )
    cyc = mission_cycle(st, PHEV.parent)
    parked = parked_intervals(cyc)
    assert float(np.diff(cyc.time_s)[parked].sum()) == pytest.approx(50_400)
