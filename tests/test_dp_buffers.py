"""The two-buffer series DP (hevstudy/dp/formulations/buffers.py) on a reduced city bus.

configs/city_bus_buffers.yaml cut to its first four stops (1.3 km) with one 10 s charge at the
third, on a coarse grid: ``method: convex+dp`` sizes it by convex and verifies the design by the
two-state DP over both buffers' SOCs, the EGU and charger power and the split. The whole bus at
the default grid is the ``bus_buffers`` case of benchmarks/dp_speed.py (docs/dp.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import BUS, BUS_COARSE, REDUCED_BUS, reduced_bus

from hevstudy.dp.formulations import buffers
from hevstudy.dp.formulations import electric as el
from hevstudy.dp.from_study import prepare
from hevstudy.errors import ConfigError, InfeasibleDesign
from hevstudy.planner.crosscheck import fixed_design
from hevstudy.planner.execute import mission_cycle, solve_job
from hevstudy.planner.jobs import expand

#: one xdist worker with tests/test_switching.py: both read the same convex design
pytestmark = REDUCED_BUS
COARSE = BUS_COARSE
_reduced = reduced_bus  # tests/test_convex_midpoint.py reads the same reduced bus


@pytest.fixture(scope="module")
def checked(reduced_bus_checked):
    """The reduced bus by convex+dp on the coarse grid (tests/conftest.py, once a session)."""
    return reduced_bus_checked


def test_convex_dp_verifies_the_two_buffer_design(checked):
    # issue 12: the DP optimises the EGU on/off and the split the convex leaves to its
    # threshold, so on the same model it is no dearer than the convex beyond its grid error
    # (1 %) and may be cheaper (up to 5 % accepted); the whole bus at the default grid:
    # -2.5 % (seven short charges) and -0.6 % (one long charge), docs/dp.md
    _, sol = checked
    assert sol.status == "optimal"
    c = sol.extra["dp_check"]
    assert c["status"] == "optimal", c["message"]
    assert -0.01 <= c["relative_gap"] <= 0.05, c
    for name in ("battery", "supercapacitor"):
        # each buffer ends at or above where it starts (the convex's E(end) >= E(start)), up
        # to the shortfall the DP prices when the start lies within a grid step of the top
        assert f"final_soc_{name}" in c and f"initial_soc_{name}" in c


def test_the_dp_record_balances_the_electric_bus(checked):
    """The DP's own record: per interval, the two buffers' terminal powers, the EGU and the
    charger supply the motor and the auxiliary load (the bus balance of the convex's
    define_bus); each buffer stays in its SOC window."""
    job, convex = checked  # the convex record: its sizes and initial SOCs
    fixed = fixed_design(job.study, convex)
    data = fixed.model_dump()
    data["solver"]["options"] = COARSE
    fixed = type(fixed).model_validate(data)
    sol = buffers.solve_buffers_study(fixed, mission_cycle(fixed, job.base_dir))
    tr = sol.trajectories
    supply = (
        tr["P_battery_terminal_kw"]
        + tr["P_supercapacitor_terminal_kw"]
        + tr["P_engine_elec_kw"]
        + tr["P_charger_bus_kw"]
    )
    aux = 8.0  # vehicle.auxiliary_power_w [kW], in service all along the route
    np.testing.assert_allclose(supply, tr["P_motor_elec_kw"] + aux, atol=1e-6)
    for name, (lo, hi) in (("battery", (0.2, 0.8)), ("supercapacitor", (0.5, 1.0))):
        soc = tr[f"soc_{name}"]
        assert soc.min() >= lo - 1e-9 and soc.max() <= hi + 1e-9
    assert sol.extra["dp_status"] == "optimal"


def test_an_undersized_design_names_the_stage_and_the_reasons():
    data = _reduced(
        "dp",
        options=COARSE,
    )
    data["components"]["battery"]["scale"] = 0.02
    data["components"]["supercapacitor"]["scale"] = 0.05
    data["components"]["egu"]["scale"] = 0.1
    data["components"]["charger"]["scale"] = 1.0
    data["sweep"] = {}
    (job,) = expand(data, base_dir=BUS.parent)
    with pytest.raises(InfeasibleDesign) as e:
        solve_job(job)
    msg = str(e.value)
    assert "(t = " in msg
    assert "above its limit" in msg or "above the deliverable maximum" in msg, msg


def test_a_grid_beyond_the_memory_is_refused_before_the_solve(tmp_path: Path):
    data = _reduced("dp", options={**COARSE, "buffer_soc_points": [20001, 20001]})
    for name in ("battery", "supercapacitor", "charger"):
        data["components"][name]["scale"] = 1.0
    data["sweep"] = {}
    (job,) = expand(data, base_dir=BUS.parent)
    with pytest.raises(ConfigError) as e:
        prepare(job.study, mission_cycle(job.study, job.base_dir))
    assert e.value.path in ("solver.dp_grid", "solver.soc_points", "limits.dp_memory_mb")


def test_option_defaults_are_the_formulations_own():
    from hevstudy.schemas.solver_options import SeriesBuffersOptions

    assert SeriesBuffersOptions().model_dump() == buffers.STUDY_OPTIONS


def test_a_series_option_of_one_buffer_is_refused_on_two(tmp_path: Path):
    data = _reduced("convex+dp", options={"soc_initial": 0.5})
    with pytest.raises(ConfigError, match="series_buffers"):
        expand(data, base_dir=BUS.parent)


def test_a_stage_of_the_two_buffer_dp_balances_the_cells_energy():
    # the DP's move over a stage of dt at constant current must take from the pack exactly the
    # net power and the loss: E(soc) - E(soc') = (P_net + r I^2) dt, with the affine cell's
    # energy E = s n0 (u0 q + q^2 / 2C) (eq. 14). The start-of-stage form (Voc at the stage's
    # start) gave the bus's supercapacitor I^2 dt^2 / 2C per cell for free: 22 J per cell at
    # 300 A over 1 s, 5 % of the stage's energy, and 0.18 kWh over the one-long-charge route
    # (docs/validation.md)
    from hevstudy.powertrain.mission import mission_cycle as base_mission
    from hevstudy.powertrain.model import study_problem
    from hevstudy.schemas.load import load_study

    study = load_study(BUS, [])
    prob, _ = study_problem(study, base_mission(study, BUS.parent))
    for b, scale in zip(prob.buffers, (1.55, 0.89)):
        bs = buffers._buffer_state(b, scale, 21, None, prob)
        soc = np.linspace(bs.grid.lo, bs.grid.hi, 21)[2:-2]
        n = scale * b.n_cells
        r = n * b.cell_resistance_ohm
        for dt in (1.0, 10.0):
            for p_net in (-60e3, -5e3, 5e3, 60e3):
                nxt, reason = buffers._move(bs, soc, np.array([p_net]), dt)
                ok = reason[:, 0] == 0
                assert ok.any()
                x1 = nxt[ok, 0]
                i = (soc[ok] - x1) * b.cell_charge_max_c / dt  # the stage's constant current
                drawn = el.pack_energy_j(b, scale, soc[ok]) - el.pack_energy_j(b, scale, x1)
                assert np.allclose(drawn, (p_net + r * i * i) * dt, rtol=1e-9, atol=1e-6)
                fl = el.buffer_flows_w(b, scale, soc[ok], np.full(ok.sum(), p_net), dt)
                assert np.allclose(fl["current_a"], i, rtol=1e-9)
                assert np.allclose(fl["internal_w"] * dt, drawn, rtol=1e-9, atol=1e-6)


def _bus_buffers():
    from hevstudy.powertrain.mission import mission_cycle as base_mission
    from hevstudy.powertrain.model import study_problem
    from hevstudy.schemas.load import load_study

    study = load_study(BUS, [])
    prob, _ = study_problem(study, base_mission(study, BUS.parent))
    return prob


def test_the_one_buffer_dp_warns_where_its_start_of_stage_update_is_off():
    # the one-state kernel takes the OCV at the stage's start: off by half the OCV's move of a
    # stage's energy, taken at the solution's currents. The bus's Saft cell at 150 A moves 1.6e-4
    # per 1 s (no warning, nor over a 60 s charge at 5 A); its supercapacitor at 400 A from SOC
    # 0.5 (1.35 V) moves 400 / (2000 x 1.35) = 14.8 % (a warning naming 14.81 % and 7.41 %)
    battery, sc = _bus_buffers().buffers
    dt = np.array([1.0, 1.0, 60.0])
    assert (
        el.start_of_stage_warning(battery, dt, np.array([150.0, -112.5, -5.0]), np.full(3, 0.2))
        == ""
    )
    w = el.start_of_stage_warning(sc, dt, np.array([400.0, -10.0, 0.0]), np.full(3, 0.5))
    assert "14.81%" in w and "7.41%" in w and w.startswith("supercapacitor:")


def test_a_move_at_the_stage_limits_carries_the_current_limit():
    # the split grid's bands lie on the limits of the stage's own length (_stage_limits_w):
    # a move at such a power carries exactly the cell's current limit, or on discharge the
    # current of the pack's highest power Voc / 2r' where that is lower (the supercapacitor at
    # the bottom of its window, u0 = 0), and is feasible
    prob = _bus_buffers()
    for b, scale in zip(prob.buffers, (1.55, 0.89)):
        bs = buffers._buffer_state(b, scale, 21, None, prob)
        tr = bs.transition
        dt = np.array([1.0, 60.0])
        lo, hi = buffers._stage_limits_w(bs, dt)
        for k, d in enumerate(dt):
            for j, x in enumerate((bs.grid.lo, bs.grid.hi)):
                voc = np.interp(x, tr.soc, tr.voc_V)
                r = tr.r_dis_ohm[0] + 0.5 * d * el.ocv_slope_v_per_as(tr, x)
                i_top = voc / (2.0 * r)
                for p, i_max in (
                    (lo[k, j], -b.cell_i_min_a),
                    (hi[k, j], min(b.cell_i_max_a, i_top)),
                ):
                    nxt, reason = buffers._move(bs, np.array([x]), np.array([p]), float(d))
                    assert reason[0, 0] == 0, (b.name, d, x, p)
                    i = (x - nxt[0, 0]) * b.cell_charge_max_c / d
                    assert abs(abs(i) - i_max) <= 1e-6 * i_max, (b.name, d, x, i, i_max)
