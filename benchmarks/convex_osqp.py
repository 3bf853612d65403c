"""Backend osqp's cut loop against Clarabel by problem size: where limits.osqp_intervals comes from.

Cases: ``n`` intervals of 10 s of tests/test_convex_small.py's constant-voltage cell (u0 100 V,
R 0.1 Ohm) behind a motor with a quadratic loss (a2 = 1e-5 1/W): a random demand of -5..15 kW
scaled by 10 / n in the first half, a 100 kW, 90 % charger in the second (seed 0, the engine
off: the QP sub-case); ``--nedc``: tests/data/studies/series_min.yaml on NEDC at a 10 kW
engine-on threshold (914 intervals after the standstill merge). Each case is solved by Clarabel
(the reference) and by ``solve_fixed_schedule(..., solver="osqp")`` in this process.

One JSON line per case:
  {"case", "n_intervals", "clarabel_status", "osqp_status", "objective_rel_diff",
   "clarabel_cpu_s", "osqp_cpu_s", "cut_rounds", "load_avg_1min"}

    python benchmarks/convex_osqp.py --sizes 10 30 100 [--nedc]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def synthetic(n: int):
    from hevstudy.powertrain.problem import Charger, Problem
    from tests.test_convex_small import ECO, cv_battery, fixed_demand, lossless_motor, sized

    rng = np.random.default_rng(0)
    d = rng.uniform(-5e3, 15e3, n) * 10 / n
    d[n // 2 :] = 0.0
    motor = dataclasses.replace(lossless_motor(n), loss_a2_per_w=np.full(n, 1e-5))
    p = Problem(
        name=f"synthetic-{n}",
        demand=fixed_demand(d),
        motor=motor,
        economy=ECO,
        buffers=(cv_battery(),),
        charger=sized(Charger, available=np.arange(n) >= n // 2, power_max_w=1e5, efficiency=0.9),
    )
    return p, np.zeros(n, bool)


def nedc():
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.powertrain.schedule import engine_on_by_threshold
    from hevstudy.schemas.load import load_study

    path = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
    study = load_study(path, [])
    prob, _ = study_problem(study, mission_cycle(study, path.parent))
    return prob, engine_on_by_threshold(np.asarray(prob.demand.baseline_power_w), 10e3)


def run_case(name: str, prob, on) -> dict:
    from hevstudy.convex.solve import solve_fixed_schedule

    t = time.process_time()
    ref, ref_status, _ = solve_fixed_schedule(prob, on, solver="clarabel", reuse=False)
    t_ref = time.process_time() - t
    t = time.process_time()
    m, status, _ = solve_fixed_schedule(prob, on, solver="osqp")
    t_osqp = time.process_time() - t
    r, v = float(ref.cvx.value), m.cvx.value
    return {
        "case": name,
        "n_intervals": int(prob.demand.n),
        "clarabel_status": ref_status,
        "osqp_status": status,
        "objective_rel_diff": None if v is None else (float(v) - r) / abs(r),
        "clarabel_cpu_s": round(t_ref, 3),
        "osqp_cpu_s": round(t_osqp, 3),
        "cut_rounds": m.expr.get("cut_rounds"),
        "load_avg_1min": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[10, 30, 100])
    ap.add_argument("--nedc", action="store_true", help="also series_min.yaml on NEDC (~6 min)")
    args = ap.parse_args()
    for n in args.sizes:
        print(json.dumps(run_case(f"synthetic-{n}", *synthetic(n))), flush=True)
    if args.nedc:
        print(json.dumps(run_case("series_min_nedc", *nedc())), flush=True)


if __name__ == "__main__":
    main()
