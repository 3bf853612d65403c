"""Case study 2 of the convex paper: prices move the free-size design the paper's way.

The paper (Figure 14): "a 30% reduction in battery price or 30% more expensive fuel price
increases the optimal AER about 50%". With free sizes, configs/phev_parallel.yaml must give a
larger battery and a longer range at 350 instead of 500 EUR/kWh, and not a smaller battery at
2.08 instead of 1.60 EUR/L. At one engine-on threshold (17.5 kW, the shipped search's best at
present prices) the design is found in one solve each; what sizes the battery is read from
the solution (``buffer_sizing``): the current limits, not the energy window, since the
day's two 23.6 km trips each start from a charged battery (docs/convex.md).
"""

from __future__ import annotations

import pytest

from tests.conftest import PHEV_DAY, solve_phev

#: one xdist worker with tests/test_parked.py: both read the same solve
pytestmark = PHEV_DAY


def _solve(*overrides: str):
    """configs/phev_parallel.yaml at one threshold (17.5 kW, ``solve_phev``) and ``overrides``."""
    sol = solve_phev(*overrides)
    assert sol.status == "optimal", sol.message
    return sol


@pytest.fixture(scope="module")
def designs(phev_one_threshold):
    present = phev_one_threshold
    assert present.status == "optimal", present.message
    return {
        "present": present,
        "cheaper batteries": _solve("components.battery.cost_eur_per_kwh=350"),
        "dearer fuel": _solve("prices.fuel_eur_per_l=2.08"),
    }


def test_cheaper_batteries_buy_a_larger_battery_and_range(designs):
    base, cheap = designs["present"], designs["cheaper batteries"]
    assert cheap.sizes["battery"]["energy_kwh"] > 1.1 * base.sizes["battery"]["energy_kwh"]
    assert cheap.extra["equivalent_aer_km"] > 1.1 * base.extra["equivalent_aer_km"]
    assert cheap.fuel_l_per_100km < base.fuel_l_per_100km


def test_dearer_fuel_does_not_buy_a_smaller_battery(designs):
    base, fuel = designs["present"], designs["dearer fuel"]
    assert fuel.sizes["battery"]["energy_kwh"] >= base.sizes["battery"]["energy_kwh"]
    assert fuel.fuel_l_per_100km <= base.fuel_l_per_100km
    # not merely "not smaller": measured 6.13 -> 6.88 kWh and a longer range at this threshold
    # (the paper: about +50 %); the identical designs the issue found would fail here
    assert fuel.extra["equivalent_aer_km"] > 1.05 * base.extra["equivalent_aer_km"]


def test_what_sizes_the_battery_is_named(designs):
    for sol in designs.values():
        sizing = sol.extra["buffer_sizing"]["battery"]
        assert "discharge current" in sizing["sized_by"]
        # the peak cell current is the limit (150 A) where it binds
        assert sizing["peak_discharge_current_a"] == pytest.approx(150.0, rel=5e-3)
        assert sizing["soc_used"][1] == pytest.approx(0.8, abs=1e-3)
