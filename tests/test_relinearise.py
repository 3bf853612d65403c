"""Relinearisation of the size models (issue 15; the convex paper, "Modeling" and "Extensions").

Checks: the tangent by hand; an affine model solves once (its own tangent); on a small bus
with an economies-of-scale battery cost (s^0.8) the iteration converges, never raises the true
total (a majorise-minimise iteration for a concave cost), and its fixed point is a minimum of
the true problem against brute force (the battery fixed a little smaller and larger).
"""

from __future__ import annotations

import numpy as np
import pytest

from hevstudy.convex import solve_convex
from hevstudy.convex.relinearise import solve_relinearised, true_totals
from hevstudy.powertrain.problem import Scale, Sizing, replace_sized

from convex_examples import city_bus_cycle, city_bus_problem

THRESHOLDS_W = [40e3]  # one engine schedule: the iteration then sees only the sizes move


def test_tangent_by_hand():
    # a s^k with a = 1000 EUR, k = 0.8 at s0 = 2: slope a k s0^(k-1) = 800 * 2^-0.2 = 696.44;
    # intercept a s0^k (1 - k) = 1000 * 2^0.8 * 0.2 = 348.22; value at s0 = 1741.10 = 1000 * 2^0.8
    s = Sizing(cost_eur_fixed=50.0, cost_eur_per_scale=1000.0, cost_exponent=0.8)
    t = s.tangent_at(2.0)
    assert t.cost_eur_per_scale == pytest.approx(696.44, abs=0.01)
    assert t.cost_eur_fixed == pytest.approx(50.0 + 348.22, abs=0.01)
    assert t.cost_eur(2.0) == pytest.approx(s.cost_eur(2.0), rel=1e-12)
    assert t.affine and not s.affine
    # concave: the tangent lies above elsewhere
    assert t.cost_eur(1.0) > s.cost_eur(1.0) and t.cost_eur(3.0) > s.cost_eur(3.0)
    assert Sizing(cost_eur_per_scale=5.0).tangent_at(3.0) == Sizing(cost_eur_per_scale=5.0)


def _bus(exponent: float, battery_scale: Scale | None = None):
    p = city_bus_problem("one-long-charge", city_bus_cycle("one-long-charge", n_stops=8))
    bufs = []
    for b in p.buffers:
        if b.name == "battery":
            b = replace_sized(b, cost_exponent=exponent)
            if battery_scale is not None:
                b = replace_sized(b, scale=battery_scale)
        bufs.append(b)
    return _with_buffers(p, tuple(bufs))


def _with_buffers(p, bufs):
    import dataclasses

    return dataclasses.replace(p, buffers=bufs)


def _solver(calls: list[int]):
    def solve(p):
        calls.append(1)
        return solve_convex(p, thresholds_w=THRESHOLDS_W, refine=False)

    return solve


def test_an_affine_size_model_is_solved_once():
    calls: list[int] = []
    p = _bus(1.0)
    sol = solve_relinearised(p, _solver(calls))
    assert sol.ok and len(calls) == 1 and "relinearisation" not in sol.extra


def test_economies_of_scale_converge_to_a_true_minimum():
    calls: list[int] = []
    p = _bus(0.8)
    sol = solve_relinearised(p, _solver(calls))
    rec = sol.extra["relinearisation"]
    assert sol.ok and rec["converged"], rec
    totals = [r["total_eur_per_100km"] for r in rec["iterations"]]
    assert all(b <= a * (1 + 1e-6) for a, b in zip(totals, totals[1:])), totals
    assert len(calls) == len(rec["iterations"]) >= 2
    s_star = sol.sizes["battery"]["scale"]
    t_star = true_totals(p, sol)[1]
    assert sol.costs_eur_per_100km["total"] == pytest.approx(t_star, rel=1e-12)
    # brute force: the battery fixed 5 % smaller and larger (its tangent is then exact), the
    # other sizes free: neither is cheaper on the true model than the fixed point
    for f in (0.95, 1.05):
        fixed = _bus(0.8, battery_scale=Scale.at(s_star * f))
        other = solve_relinearised(fixed, _solver([]))
        assert other.ok
        assert true_totals(fixed, other)[1] >= t_star * (1 - 1e-6), (f, t_star)
    # the first solve (tangent at scale 1) was off: a larger battery once it is cheaper per kWh
    first = rec["first_solve_vs_converged"]
    assert np.isfinite(first["true_total_relative"]) and first["true_total_relative"] >= -1e-9
