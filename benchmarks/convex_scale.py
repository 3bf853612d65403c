"""Scale of the convex sizing problem: build, cvxpy canonicalisation, Clarabel solve, memory.

A series plug-in car that sizes its battery (benchmarks/studies/series_plugin_scale.yaml: battery
scale free in [0.1, 4] with its price and mass, Saft cells with an SOC-dependent OCV and current
limits, charging while parked for 10 min or more, engine on above 10 kW of baseline power) on
WLTC class 3b (1,800 steps), on WLTC 3b repeated 10 times (18,000 steps) and on the 83,042-step
long-haul cycle. Each case runs in its own process so that ``peak_mb``
(the process's peak resident memory) belongs to it. One JSON line per case:
  {"case", "refinement", "n_steps", "cycle_samples", "build_s", "compile_s", "solve_s",
   "wall_s", "peak_mb", "status", "iterations", "n_soc", "objective", "load_avg_1min"}
(``n_soc``: second-order cones in the problem.) Two further cases take the issue's reference
problem class, a constant-OCV battery with a symmetric current limit, on the long haul.
Clarabel's iterative refinement: "auto" (the tool's default: off, and a second solve with it
when the first is short of optimal) and "on" from the start.
Usage: python benchmarks/convex_scale.py [--cases wltc wltc10 long_haul ...] [--refinement auto]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "benchmarks" / "studies" / "series_plugin_scale.yaml"
CONSTANT_OCV = [
    "components.battery.cell.capacitance_f=null",
    "components.battery.max_charge_current_a=150",
]
CASES = {
    "wltc": ["cycle.name=wltc_class3b"],
    "wltc10": ["cycle.name=wltc_class3b", "cycle.repeat=10"],
    "long_haul": ["cycle.name=long_haul"],
    # the same study with every standstill merged into steps of at most 60 s
    # (cycle.standstill_max_dt_s): 34,328 steps instead of 83,042
    "long_haul_merged": ["cycle.name=long_haul", "cycle.standstill_max_dt_s=60"],
    # the problem class of the reference figures: a constant-OCV battery with a
    # symmetric current limit (one cone per interval for the battery instead of two)
    # (standstill_max_dt_s=0: every 1 s step, no merge)
    "long_haul_constant_ocv": [
        "cycle.name=long_haul",
        *CONSTANT_OCV,
        "cycle.standstill_max_dt_s=0",
    ],
    # ... as the tool runs it: standstills merged into steps of at most 120 s without being
    # asked, because with a constant OCV the merge is exact (docs/cycles.md)
    "long_haul_constant_ocv_auto": ["cycle.name=long_haul", *CONSTANT_OCV],
}


def run_case(case: str, refinement: str = "auto") -> dict:
    """One case in this process. ``refinement``: "auto" is the tool's default (Clarabel without
    iterative refinement, solved again with it when the status is short of optimal); "on"
    keeps it on from the start."""
    import cvxpy as cp
    import numpy as np

    from hevstudy.convex.build import build
    from hevstudy.convex.solve import solve_model
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.powertrain.schedule import engine_on_by_threshold
    from hevstudy.schemas.load import load_study

    t_wall = time.perf_counter()
    study = load_study(STUDY, CASES[case])
    cycle = mission_cycle(study, STUDY.parent)
    problem, _ = study_problem(study, cycle)
    on = engine_on_by_threshold(problem.demand.baseline_power_w, 10e3)
    t0 = time.perf_counter()
    m = build(problem, on)
    build_s = time.perf_counter() - t0
    options = {} if refinement == "auto" else {"iterative_refinement_enable": True}
    t0 = time.perf_counter()
    status = solve_model(m, "clarabel", options=options)
    total = time.perf_counter() - t0
    compile_s = float(m.cvx.compilation_time or 0.0)  # cvxpy's canonicalisation (first solve)
    solve_s = total - compile_s  # Clarabel (setup, iterations, a second solve if any), unpacking
    wall_s = time.perf_counter() - t_wall
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    stats = m.cvx.solver_stats
    return {
        "case": case,
        "refinement": refinement,
        "n_steps": int(problem.demand.n),
        "cycle_samples": int(cycle.n_samples),
        "build_s": round(build_s, 3),
        "compile_s": round(compile_s, 3),
        "solve_s": round(solve_s, 3),
        "wall_s": round(wall_s, 3),
        "peak_mb": round(peak_mb, 1),
        "status": status,
        "iterations": None if stats is None else stats.num_iters,
        "n_soc": int(sum(c.num_cones() for c in m.cvx.constraints if isinstance(c, cp.SOC))),
        "objective": None if m.cvx.value is None else float(np.round(m.cvx.value, 6)),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument(
        "--refinement",
        choices=["auto", "on", "both"],
        default="both",
        help="Clarabel's iterative refinement: the tool's default, on, or both runs",
    )
    args = ap.parse_args()
    if args.one:
        refinement = "auto" if args.refinement == "both" else args.refinement
        print(json.dumps(run_case(args.one, refinement=refinement)), flush=True)
        return
    for case in args.cases:
        for refinement in ("auto", "on") if args.refinement == "both" else (args.refinement,):
            cmd = [sys.executable, __file__, "--one", case, "--refinement", refinement]
            done = subprocess.run(cmd, capture_output=True, text=True)
            line = (
                done.stdout.strip().splitlines()[-1]
                if done.stdout.strip()
                else json.dumps({"case": case, "error": done.stderr.strip().splitlines()[-1:]})
            )
            print(line, flush=True)


if __name__ == "__main__":
    main()
