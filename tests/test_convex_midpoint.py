"""The convex buffer loss at a step's mid-point energy where the OCV moves within the step.

The convex paper's discrete loss takes the energy at the step's start (eq. 18 with E_k): first
order in the step, which for a supercapacitor (2000 F at up to 400 A: its OCV moves by 15 % in a
1 s step) left the one-long-charge bus's supercapacitor 0.0083 kWh short of the model when its
powers were replayed in the cell (docs/validation.md). ``build.loss_energy_weight`` takes the
mid-point where the OCV can move by more than ``MIDPOINT_OCV_SHARE`` over a step. The reference
here is the cell itself: its ODE integrated at 50 sub-steps per step at the solution's terminal
powers (RK2), against the solution's energies.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_dp_buffers import BUS, _reduced

from hevstudy.convex import build
from hevstudy.convex.solve import clear_compiled_cache
from hevstudy.planner.execute import solve_job
from hevstudy.planner.jobs import expand
from hevstudy.powertrain.mission import mission_cycle
from hevstudy.powertrain.model import study_problem
from hevstudy.schemas.load import load_study


def _current(q, p, u0, C, R):
    """The cell's current at charge ``q`` [C] and terminal power ``p`` [W] (affine OCV) [A]."""
    u = u0 + q / C
    return 2.0 * p / (u + np.sqrt(u * u - 4.0 * R * p))


def _cell_drift(sol, buffers) -> dict[str, float]:
    """Largest |E_cell(ODE) - E_cell(solution)| over the trajectory per buffer, over its window."""
    tr = sol.trajectories
    dt = np.diff(np.asarray(tr["time_s"], float))
    out = {}
    for b in buffers:
        nm = b.name
        n = sol.sizes[nm]["scale"] * b.n_cells
        C, u0, R = b.cell_capacitance_f, b.cell_u0_v, b.cell_resistance_ohm
        E = np.asarray(tr[f"E_{nm}_kwh"], float) * 3.6e6 / n  # per cell [J]
        pt = np.asarray(tr[f"P_{nm}_terminal_kw"], float) * 1e3 / n  # per cell [W]
        q = (np.sqrt(u0**2 + 2.0 * E[0] / C) - u0) * C  # E = u0 q + q^2 / 2C (eq. 14)
        worst, m = 0.0, 50
        for k in range(dt.size):
            h = dt[k] / m
            for _ in range(m):
                q_mid = q - 0.5 * h * _current(q, pt[k], u0, C, R)
                q -= h * _current(q_mid, pt[k], u0, C, R)
            e = u0 * q + q * q / (2.0 * C)
            worst = max(worst, abs(e - E[k + 1]))
        out[nm] = worst / (b.cell_energy_max_j - b.cell_energy_min_j)
    return out


def _charge_before_route():
    data = _reduced("convex")
    data["sweep"] = {
        "scenarios": {
            "charge-before": {
                "charging.mode": "before_route",
                "charging.duration_s": 120,
                "components.charger.scale": {"min": 0.05, "max": 1.5},
                "components.charger.cost_eur_per_kw": 50,
            }
        }
    }
    (job,) = expand(data, base_dir=BUS.parent)
    return job


def test_which_steps_take_the_mid_point():
    # the bus's Saft cell moves 1.6e-4 of its OCV in a 1 s step at 150 A: the paper's start;
    # its supercapacitor 0.15 at 400 A: the mid-point on every step
    study = load_study(BUS, [])
    prob, _ = study_problem(study, mission_cycle(study, BUS.parent))
    battery, sc = prob.buffers
    assert build.ocv_step_share(battery, np.array([1.0]))[0] == pytest.approx(
        150 / (270000 * np.sqrt(3.4**2 + 2 * battery.cell_energy_min_j / 270000)), rel=1e-12
    )
    assert build.loss_energy_weight(prob, battery) is None
    w = build.loss_energy_weight(prob, sc)
    assert w is not None and np.all(w == 0.5)


def test_mid_point_loss_follows_the_cell(monkeypatch):
    # measured: the supercapacitor's energy 1.2e-5 of its window from the cell's ODE with the
    # mid-point, 4.5e-4 with the start (the battery 5e-7 either way)
    job = _charge_before_route()
    prob, _ = study_problem(job.study, mission_cycle(job.study, BUS.parent))
    drift = {}
    default = build.MIDPOINT_OCV_SHARE
    for share in (default, np.inf):
        monkeypatch.setattr(build, "MIDPOINT_OCV_SHARE", share)
        clear_compiled_cache()
        sol = solve_job(job)
        assert sol.status == "optimal"
        drift[share] = _cell_drift(sol, prob.buffers)
    clear_compiled_cache()
    mid, start = drift[default], drift[np.inf]
    assert mid["supercapacitor"] < 1e-4 < start["supercapacitor"]
    assert mid["battery"] < 1e-5 and start["battery"] < 1e-5
