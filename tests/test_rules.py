"""Rule-based series-HEV controllers: causal, batch = separate runs, limits, the paper's bands."""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.powertrain import rules

GRID = np.arange(0.0, 50e3 + 1, 5e3)  # the EGU operating line in 5 kW steps


def _battery(**kw) -> rules.SeriesBattery:
    args = dict(
        soc=np.array([0.0, 1.0]),
        voc_V=np.array([480.0, 530.0]),
        r_ohm=0.15,
        capacity_As=37.77 * 3600,
        soc_min=0.09,
        soc_max=0.9,
    )
    args.update(kw)
    return rules.SeriesBattery(**args)


def _request(n: int = 600, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(-60e3, 110e3, n)


CONTROLLERS = [
    rules.Thermostat(soc_low=0.45, soc_high=0.55, power_W=40e3),
    rules.PowerFollower(),
    rules.PowerFollower(k_soc_W=200e3, soc_ref=0.5),
]


@pytest.mark.parametrize("ctrl", CONTROLLERS, ids=lambda c: f"{c.name}")
def test_causal_the_future_does_not_change_the_past(ctrl):
    p = _request()
    k = 300
    q = p.copy()
    q[k:] = _request(seed=7)[k:]  # a different future from step k on
    a = rules.simulate_series(p, 1.0, 0.5, _battery(), ctrl, GRID)
    b = rules.simulate_series(q, 1.0, 0.5, _battery(), ctrl, GRID)
    assert np.array_equal(a.p_egu_W[:, :k], b.p_egu_W[:, :k])
    assert np.array_equal(a.soc[:, : k + 1], b.soc[:, : k + 1])
    assert not np.array_equal(a.p_egu_W[:, k:], b.p_egu_W[:, k:]) or ctrl.name == "thermostat"


@pytest.mark.parametrize("ctrl", CONTROLLERS, ids=lambda c: f"{c.name}")
def test_a_batch_equals_separate_runs(ctrl):
    p = _request(300)
    soc0 = np.array([0.3, 0.5, 0.7])
    batch = rules.simulate_series(p, 1.0, soc0, _battery(), ctrl, GRID)
    for i, s in enumerate(soc0):
        one = rules.simulate_series(p, 1.0, s, _battery(), ctrl, GRID)
        assert np.allclose(batch.soc[i], one.soc[0])
        assert np.array_equal(batch.p_egu_W[i], one.p_egu_W[0])


def test_thermostat_hysteresis():
    ctrl = rules.Thermostat(soc_low=0.5, soc_high=0.52, power_W=50e3)
    # constant 30 kW draw: the SOC falls to 0.5, the EGU charges at 50 kW up to 0.52, and so on
    p = np.full(3000, 30e3)
    run = rules.simulate_series(p, 1.0, 0.55, _battery(), ctrl, GRID)
    soc, on = run.soc[0], run.p_egu_W[0] > 0
    assert set(np.unique(run.p_egu_W[0])) == {0.0, 50e3}
    assert not on[0]
    first_on = int(np.argmax(on))
    assert soc[first_on] < 0.5 <= soc[first_on - 1]
    assert soc[first_on:].min() > 0.5 - 0.001 and soc[first_on:].max() < 0.52 + 0.001
    starts = np.count_nonzero(on[1:] & ~on[:-1])
    assert starts >= 2


def test_power_follower_bands_of_fig_9():
    ctrl = rules.PowerFollower(p_idle_W=20e3, p_full_W=60e3, p_high_W=40e3, p_regen_W=25e3)
    soc = np.array([0.5])
    state = ctrl.init(1)
    want = {80e3: 40e3, 60e3: 40e3, 40e3: 20e3, 20e3: 0.0, 0.0: 0.0, -20e3: 0.0, -30e3: 25e3}
    for preq, p_eg in want.items():
        got, _ = ctrl(preq, soc, state)
        assert float(got[0]) == pytest.approx(p_eg), preq
    # the simulated wish is rounded to the 5 kW operating line
    run = rules.simulate_series(np.array([47e3]), 1.0, 0.5, _battery(), ctrl, GRID)
    assert run.p_egu_W[0, 0] == 25e3  # 40 * 27/40 = 27 kW -> 25 kW


def test_power_follower_soc_correction_raises_power_when_low():
    ctrl = rules.PowerFollower(k_soc_W=200e3, soc_ref=0.5)
    low, _ = ctrl(0.0, np.array([0.4]), ctrl.init(1))
    high, _ = ctrl(0.0, np.array([0.6]), ctrl.init(1))
    assert float(low[0]) == pytest.approx(20e3) and float(high[0]) == 0.0


def test_limits_keep_soc_in_its_window():
    # a long heavy draw with the EGU off by rule: the protection must switch it on at soc_min
    ctrl = rules.PowerFollower(p_idle_W=200e3, p_full_W=300e3)  # never asks for power
    p = np.full(2000, 45e3)
    run = rules.simulate_series(p, 1.0, 0.2, _battery(), ctrl, GRID)
    assert run.feasible[0]
    assert run.soc[0].min() >= 0.09 - 1e-12
    assert run.p_egu_W[0, -1] > 0
    # full battery and a regeneration nothing can absorb (the request is fixed, as in the DP):
    # the run is flagged, not silently accepted
    p = np.full(2000, -40e3)
    run = rules.simulate_series(
        p, 1.0, 0.85, _battery(), rules.Thermostat(soc_low=0.95, soc_high=1.0), GRID
    )
    assert not run.feasible[0]
    # while the EGU can still be backed off, it is: a charging wish stops at soc_max
    p = np.full(2000, 10e3)
    run = rules.simulate_series(
        p, 1.0, 0.85, _battery(), rules.Thermostat(soc_low=0.95, soc_high=1.0, power_W=50e3), GRID
    )
    assert run.feasible[0] and run.soc[0].max() <= 0.9 + 1e-12


def test_make_controller_by_name():
    assert isinstance(rules.make_controller("thermostat", {"power_kw": 30}), rules.Thermostat)
    pf = rules.make_controller("power_follower", {"p_regen_kw": 15, "k_soc_kw": 100})
    assert pf.p_regen_W == 15e3 and pf.k_soc_W == 100e3
    with pytest.raises(ValueError, match="unknown rule-based controller"):
        rules.make_controller("fuzzy", {})
