"""Backend osqp's work is bounded before it starts (limits.osqp_intervals) and its cut loop's
program has a fixed size.

The loop of OSQP solves with tangent cuts (convex.solve._solve_cuts) is a cross-check for small
problems. Measured on 2026-12-25 (docs/convex.md, "OSQP"): 10 intervals end optimal in 4 s, 30
optimal_inaccurate 8e-5 above Clarabel, 100 still 0.75 % above after 60 rounds and 220 s;
tests/data/studies/series_min.yaml on NEDC (914 intervals) ran 336 s and ended 7.4 % above
Clarabel, and before its program had a fixed size, WLTC's asked cvxpy for 31.8 GiB. The
figures: ``python benchmarks/convex_osqp.py``."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SERIES_MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"


def test_validate_refuses_osqp_on_a_whole_cycle_and_names_the_limit(cli):
    code, out, err = cli("validate", SERIES_MIN, "--set", "solver.backend=osqp")
    assert code == 2, out + err
    assert "Traceback" not in out + err
    assert str(SERIES_MIN) in err and "solver.backend" in err
    # the count is the prepared program's (NEDC after the standstill merge), above the default
    assert re.search(r"would solve [\d,]+ intervals, more than limits\.osqp_intervals = 50", err)
    assert "clarabel" in err


def test_the_limit_is_osqp_s_only_objection_to_that_study(cli):
    # raised, the same study validates: nothing else about it stops OSQP (every size fixed,
    # constant OCV), so the refusal above is the bound and not a wrong diagnosis
    code, out, err = cli(
        "validate",
        SERIES_MIN,
        "--set",
        "solver.backend=osqp",
        "--set",
        "limits.osqp_intervals=100000",
    )
    assert code == 0, out + err


def test_a_bad_limit_is_refused(cli):
    code, out, err = cli("validate", SERIES_MIN, "--set", "limits.osqp_intervals=0")
    assert code == 2, out + err
    assert "limits.osqp_intervals" in err and "Traceback" not in out + err


def test_cut_rounds_beyond_the_slots_keep_one_program_and_repeat_bit_for_bit():
    """More rounds than slots (the hand problem of tests/test_convex_small.py takes 27, the
    program has CUT_SLOTS = 16): one program, the latest iterates replacing the oldest,
    and the warm-started rounds give the same bits on a second run (each loop starts cold)."""
    from hevstudy.convex.solve import CUT_SLOTS, solve_fixed_schedule
    from tests.test_convex_small import battery_and_charger_problem

    p = battery_and_charger_problem()
    off = np.zeros(p.demand.n, bool)
    a, status_a, _ = solve_fixed_schedule(p, off, solver="osqp")
    b, status_b, _ = solve_fixed_schedule(p, off, solver="osqp")
    assert status_a == status_b == "optimal"
    assert a.expr["cut_rounds"] > CUT_SLOTS
    # one program of fixed size: the base rows and CUT_SLOTS cuts per loss after 27 rounds
    for m in (a, b):
        assert len(m.cvx.constraints) == len(m.constraints) + CUT_SLOTS * len(m.quads)
    assert float(a.cvx.value) == float(b.cvx.value)
    for x, y in zip(a.cvx.variables(), b.cvx.variables()):
        assert np.array_equal(np.asarray(x.value), np.asarray(y.value))


def test_the_python_api_is_bounded_too():
    """``solve_convex(problem, solver="osqp")`` refuses 60 intervals before any solve (its
    ``osqp_max_intervals`` defaults to limits.osqp_intervals' 50), naming the argument."""
    from hevstudy.convex import solve_convex
    from hevstudy.errors import ConfigError
    from hevstudy.powertrain.problem import Charger, Problem
    from tests.test_convex_small import ECO, cv_battery, fixed_demand, lossless_motor, sized

    n = 60
    p = Problem(
        name="sixty",
        demand=fixed_demand(np.full(n, 1e3)),
        motor=lossless_motor(n),
        economy=ECO,
        buffers=(cv_battery(),),
        charger=sized(Charger, available=np.ones(n, bool), power_max_w=1e5, efficiency=0.9),
    )
    with pytest.raises(ConfigError, match=r"60 intervals, more than osqp_max_intervals = 50"):
        solve_convex(p, solver="osqp")
    with pytest.raises(ConfigError, match=r"more than osqp_max_intervals = 10"):
        solve_convex(p, solver="osqp", osqp_max_intervals=10)
    # one schedule's solve, public too (found in review: it went straight into the loop)
    from hevstudy.convex import solve_fixed_schedule

    with pytest.raises(ConfigError, match=r"60 intervals, more than osqp_max_intervals = 50"):
        solve_fixed_schedule(p, np.zeros(n, bool), solver="osqp")


def test_an_ecms_comparison_with_osqp_is_refused_at_validate(cli):
    """compare_dp solves the convex beside the DP: its backend's refusal comes at validate
    (exit 2), as the DP's does, instead of a bad_input comparison row at run time (found in
    review: validate prepared the convex only for ``equivalence: convex``). The shipped ECMS
    study's battery has a varying OCV, which the QP sub-case refuses first."""
    config = ROOT / "configs" / "series_phev_ecms.yaml"
    code, out, err = cli(
        "validate",
        config,
        "--set",
        "solver.ecms.equivalence=bisection",
        "--set",
        "solver.backend=osqp",
    )
    assert code == 2, out + err
    assert "solver.backend" in err and "QP sub-case" in err and "Traceback" not in out + err
