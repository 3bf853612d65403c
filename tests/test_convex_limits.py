"""The asymmetric current limit without a cone per interval (hevstudy.convex.limits).

The reference is the same program with the hypograph cone on every interval (the formulation
before the cone-free rows): the optimum must be the same to the solver's tolerance (gap 1e-7
of the objective), whether the check passes at once or has to give intervals their cone back.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hevstudy.convex import build as build_module
from hevstudy.convex import limits
from hevstudy.convex.build import build
from hevstudy.convex.solve import solve_model
from hevstudy.powertrain.problem import Scale
from tests.convex_examples import battery, city_bus_cycle, city_bus_problem, supercap


def _bus(scale: Scale):
    """The city bus (case study 1, seven short charges) with only its battery, 8 stops, the
    engine on where the baseline power exceeds 60 kW."""
    cyc = city_bus_cycle("seven-short-charges", n_stops=8)
    p = city_bus_problem("seven-short-charges", cyc, buffers=(battery(scale=scale),))
    on = np.asarray(p.demand.baseline_power_w) > 60e3
    return p, on


def _solve(p, on):
    m = build(p, on)
    status = solve_model(m, "clarabel")
    assert m.cvx is not None
    cones = sum(c.num_cones() for c in m.cvx.constraints if isinstance(c, cp.SOC))
    return status, float(m.cvx.value), m, cones


def _every_cone(monkeypatch):
    monkeypatch.setattr(limits, "keep_cone", lambda m: np.ones(m.problem.demand.n, bool))


def test_the_engine_on_cones_switch_keeps_them(monkeypatch):
    """``RELAXED_ROW_WHERE_ENGINE_ON`` False (the benchmark's A/B reference) keeps the cone
    where the engine is on, with the same optimum."""
    p, on = _bus(Scale(0.05, 4.0))
    _, value, _, cones = _solve(p, on)
    with monkeypatch.context() as mp:
        mp.setattr(limits, "RELAXED_ROW_WHERE_ENGINE_ON", False)
        _, ref, m_ref, cones_ref = _solve(p, on)
    assert np.array_equal(m_ref.expr["battery-current_limit"].cone, on)
    assert cones_ref - cones == on.sum()
    assert value == pytest.approx(ref, rel=1e-6)


@pytest.mark.parametrize("scale", [Scale(0.05, 4.0), Scale.at(3.0)])
def test_cone_free_rows_give_the_optimum_of_every_cone(monkeypatch, scale):
    """Free size (the optimum, 2.75 nominal packs, has both current limits binding: measured)
    and a fixed 3 packs: the cone-free rows pass their check in one solve with fewer cones."""
    p, on = _bus(scale)
    status, value, m, cones = _solve(p, on)
    assert status == "optimal"
    assert m.expr["limit_solves"] == 1
    assert limits.limit_rows(m.cvx)  # the rows are there
    with monkeypatch.context() as mp:
        _every_cone(mp)
        status_ref, ref, m_ref, cones_ref = _solve(p, on)
    assert status_ref == "optimal"
    assert not limits.limit_rows(m_ref.cvx)
    assert cones < cones_ref
    assert value == pytest.approx(ref, rel=1e-6)


def test_a_failed_check_gives_the_cones_back(monkeypatch):
    """Every interval with the restricted row (the charge current, 112.5 A, for discharge
    too): at the free size's optimum the discharge limit (150 A) binds, the check fails there,
    those intervals get their cone back and the next solve has the optimum of every cone."""
    p, on = _bus(Scale(0.05, 4.0))
    with monkeypatch.context() as mp:
        _every_cone(mp)
        _, ref, _, _ = _solve(p, on)
    with monkeypatch.context() as mp:
        mp.setattr(limits, "keep_cone", lambda m: np.zeros(m.problem.demand.n, bool))
        mp.setattr(
            limits,
            "row_current",
            lambda m, n, b: np.full(n, min(b.cell_i_max_a, -b.cell_i_min_a)),
        )
        status, value, m, _ = _solve(p, on)
    assert status == "optimal"
    assert m.expr["limit_solves"] >= 2
    assert value == pytest.approx(ref, rel=1e-6)


def test_an_exceeded_relaxed_row_gives_the_cone_back(monkeypatch):
    """Every interval with the relaxed row (the discharge current, 150 A, for charging too):
    the bus charges at its 112.5 A limit, the relaxed solve charges beyond it, the check's
    true limits fail there, those intervals get their cone back and the next solve has the
    optimum of every cone (the relaxation the engine-on intervals get by default)."""
    p, on = _bus(Scale(0.05, 4.0))
    with monkeypatch.context() as mp:
        _every_cone(mp)
        _, ref, _, _ = _solve(p, on)
    with monkeypatch.context() as mp:
        mp.setattr(
            limits,
            "row_current",
            lambda m, n, b: np.full(n, max(b.cell_i_max_a, -b.cell_i_min_a)),
        )
        status, value, m, _ = _solve(p, on)
    assert status == "optimal"
    assert m.expr["limit_solves"] >= 2
    assert value == pytest.approx(ref, rel=1e-6)


def test_engine_on_intervals_get_the_relaxed_row():
    """By default no interval keeps its cone; the engine-on intervals' row has the larger
    current (a relaxation of both limits), the discharge-only intervals' the discharge one,
    the others the smaller one (``limits.row_current``)."""
    p, on = _bus(Scale(0.05, 4.0))
    m = build(p, on)
    lim = m.expr["battery-current_limit"]
    b = p.buffers[0]
    assert not lim.cone.any()
    assert on.any()
    assert np.all(lim.current_a[on] == max(b.cell_i_max_a, -b.cell_i_min_a))
    sure = limits.discharge_only(m, p.demand.n)
    assert np.all(lim.current_a[sure] == b.cell_i_max_a)
    rest = ~on & ~sure
    assert np.all(lim.current_a[rest] == min(b.cell_i_max_a, -b.cell_i_min_a))


def test_discharge_only_on_the_bus():
    """Where the engine is off, no charger is connected and the bus drives (or stands), the
    battery can only discharge: checked on the solved bus, and none of those intervals is a
    charging or engine interval."""
    p, on = _bus(Scale(0.05, 4.0))
    m = build(p, on)
    solve_model(m, "clarabel")
    sure = limits.discharge_only(m, p.demand.n)
    assert sure.any()
    assert not np.any(sure & on) and not np.any(sure & np.asarray(p.charger.available))
    P_s = np.asarray(m.vars["battery-P_s"].value)
    assert np.all(P_s[sure] >= -1e-6)


def test_implied_window_rows_are_left_out_with_the_same_optimum(monkeypatch):
    """Where the battery can only discharge the energy cannot rise, so the window rows that
    ``limits.window_rows`` leaves out are implied: at the solved bus the energy is inside the
    window everywhere and does not rise on those intervals, and the optimum is the one with
    every window row (reference: the same program with ``PRUNE_IMPLIED_WINDOW`` False)."""
    p, on = _bus(Scale(0.05, 4.0))
    status, value, m, _ = _solve(p, on)
    assert status == "optimal"
    n = p.demand.n
    keep_lo, keep_hi = limits.window_rows(m, n)
    down = limits.discharge_only(m, n)
    assert down.any()
    assert (~keep_lo).sum() == down.sum() and (~keep_hi).sum() == down.sum()
    assert keep_lo[n] and keep_hi[0]
    E = np.asarray(m.vars["battery-E"].value)
    s = float(m.vars["battery-scale"].value) / build_module.SCALE_VARIABLE_UNITS
    k = build_module._buffer_consts(p.buffers[0])
    width = (k["e_per_scale_max"] - k["e_per_scale_min"]) * s
    assert np.all(E >= k["e_per_scale_min"] * s - 1e-7 * width)
    assert np.all(E <= k["e_per_scale_max"] * s + 1e-7 * width)
    assert np.all(np.diff(E)[down] <= 1e-9 * width)
    with monkeypatch.context() as mp:
        mp.setattr(limits, "PRUNE_IMPLIED_WINDOW", False)
        status_ref, ref, m_ref, _ = _solve(p, on)
        assert all(x.all() for x in limits.window_rows(m_ref, n))
    assert status_ref == "optimal"
    assert value == pytest.approx(ref, rel=1e-6)


def test_no_window_row_is_left_out_in_a_diagnosis_model():
    """A diagnosis model's unserved power can feed the bus, so no interval is sure to
    discharge: every window row stays."""
    p, on = _bus(Scale(0.05, 4.0))
    m = build(p, on, diagnose=True)
    assert all(x.all() for x in limits.window_rows(m, p.demand.n))


def test_a_two_buffer_model_keeps_every_cone():
    """The relaxed row where the engine is on is for a series car with one buffer; a bus
    with battery and supercapacitor keeps every cone (``limits.keep_cone``: there the
    restricted rows' answer passed the check and stood 6.2e-4 above the optimum with every
    cone, docs/validation.md "Current limits")."""
    cyc = city_bus_cycle("seven-short-charges", n_stops=8)
    p = city_bus_problem("seven-short-charges", cyc, buffers=(battery(), supercap()))
    on = np.asarray(p.demand.baseline_power_w) > 60e3
    m = build(p, on)
    assert on.any()
    assert m.expr["battery-current_limit"].cone.all()
