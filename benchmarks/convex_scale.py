"""Scale of the convex sizing problem: build, cvxpy canonicalisation, Clarabel solve, memory.

A series plug-in car that sizes its battery (benchmarks/studies/series_plugin_scale.yaml: battery
scale free in [0.1, 4] with its price and mass, Saft cells with an SOC-dependent OCV and current
limits, charging while parked for 10 min or more, engine on above 10 kW of baseline power) on
WLTC class 3b (1,800 steps), on WLTC 3b repeated 10 times (18,000 steps) and on the 83,042-step
long-haul cycle. Each case runs in its own process so that ``peak_mb``
(the process's peak resident memory) belongs to it. One JSON line per case:
  {"case", "refinement", "n_steps", "build_s", "compile_s", "solve_s", "wall_s", "peak_mb",
   "status", "objective"}
Clarabel's iterative refinement is measured on and off (off: solver.options.clarabel:
{iterative_refinement_enable: false} in a study).
Usage: python benchmarks/convex_scale.py [--cases wltc wltc10 long_haul]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "benchmarks" / "studies" / "series_plugin_scale.yaml"
CASES = {
    "wltc": ["cycle.name=wltc_class3b"],
    "wltc10": ["cycle.name=wltc_class3b", "cycle.repeat=10"],
    "long_haul": ["cycle.name=long_haul"],
}


def run_case(case: str, refinement: bool = True) -> dict:
    import cvxpy as cp
    import numpy as np

    from hevstudy.convex.build import build
    from hevstudy.powertrain.build import study_problem
    from hevstudy.powertrain.mission import mission_cycle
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
    t0 = time.perf_counter()
    m.cvx.solve(solver=cp.CLARABEL, tol_gap_rel=1e-7, tol_gap_abs=1e-7,
                iterative_refinement_enable=refinement)
    total = time.perf_counter() - t0
    compile_s = float(m.cvx.compilation_time or 0.0)  # cvxpy's canonicalisation
    solve_s = total - compile_s  # Clarabel (its own setup and iterations) and unpacking
    wall_s = time.perf_counter() - t_wall
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {
        "case": case, "refinement": refinement, "n_steps": int(problem.demand.n), "build_s": round(build_s, 3),
        "compile_s": round(compile_s, 3), "solve_s": round(solve_s, 3), "wall_s": round(wall_s, 3),
        "peak_mb": round(peak_mb, 1), "status": m.cvx.status,
        "objective": None if m.cvx.value is None else float(np.round(m.cvx.value, 6)),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--no-refinement", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_case(args.one, refinement=not args.no_refinement)), flush=True)
        return
    for case in args.cases:
        for extra in ([], ["--no-refinement"]):  # Clarabel's iterative refinement on and off
            cmd = [sys.executable, __file__, "--one", case, *extra]
            done = subprocess.run(cmd, capture_output=True, text=True)
            line = done.stdout.strip().splitlines()[-1] if done.stdout.strip() else json.dumps(
                {"case": case, "error": done.stderr.strip().splitlines()[-1:]})
            print(line, flush=True)


if __name__ == "__main__":
    main()
