"""One convex design over several cycles (``cycles:``) against each cycle solved alone.

benchmarks/studies/series_plugin_scale.yaml (battery scale free, Saft cells with an
SOC-dependent OCV) at one engine-on threshold (10 kW, the study's), over K cycles of equal
weight drawn from WLTC 3b, UDDS, HWFET and NEDC. For each K the joint program is solved once
(``joint_s``) and each of its cycles alone (``alone_s``, the sum): the joint program has the
K programs' rows and cones plus K - 1 size equalities, so its interior-point iterations cost
about K times one cycle's. One JSON line per case:
  {"case", "cycles", "n_steps", "joint_s", "alone_s", "joint_status", "joint_total_eur_per_100km",
   "alone_totals_eur_per_100km", "battery_scale", "load_avg_1min"}
Usage: python benchmarks/convex_multicycle.py [--cases 1 2 4]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "benchmarks" / "studies" / "series_plugin_scale.yaml"
CYCLES = ["wltc_class3b", "UDDS", "HWFET", "NEDC"]


def _solve(data: dict):
    from hevstudy.planner.execute import solve_job
    from hevstudy.planner.jobs import expand

    (job,) = expand(data, file=str(STUDY), base_dir=STUDY.parent)
    t0 = time.perf_counter()
    sol = solve_job(job, file=str(STUDY))
    return sol, time.perf_counter() - t0


def run_case(k: int) -> dict:
    from hevstudy.schemas.load import load_study_data

    base = load_study_data(STUDY, ["solver.engine_on_thresholds_kw=[10]"])
    spec = base.pop("cycle")
    specs = [dict(spec, name=name) for name in CYCLES[:k]]
    alone_s, alone_totals, steps = 0.0, [], 0
    for s in specs:
        one = dict(copy.deepcopy(base), cycle=s)
        sol, dt = _solve(one)
        alone_s += dt
        alone_totals.append((sol.costs_eur_per_100km or {}).get("total"))
        steps += len(next(iter(sol.trajectories.values()), []))
    joint = dict(copy.deepcopy(base), cycles=[dict(s, weight=1.0 / k) for s in specs])
    sol, joint_s = _solve(joint)
    return {
        "case": f"{k}_cycles",
        "cycles": CYCLES[:k],
        "n_steps": steps,
        "joint_s": round(joint_s, 3),
        "alone_s": round(alone_s, 3),
        "joint_status": sol.status,
        "joint_total_eur_per_100km": (sol.costs_eur_per_100km or {}).get("total"),
        "alone_totals_eur_per_100km": alone_totals,
        "battery_scale": sol.sizes.get("battery", {}).get("scale"),
        "load_avg_1min": os.getloadavg()[0],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", type=int, default=[1, 2, 4])
    args = ap.parse_args()
    for k in args.cases:
        print(json.dumps(run_case(k)), flush=True)


if __name__ == "__main__":
    main()
