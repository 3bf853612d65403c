"""The shipped power-split study's jobs, each alone in its own process: wall and CPU time, peak
memory and the figures, one JSON line per job (docs/benchmarks.md, "Power split").

configs/prius_power_split.yaml has four jobs (dp, ecms, convex, convex+dp) on three cycles; the
convex, the convex+dp and the ECMS (its ``compare_dp`` solves the convex of each cycle beside
the controller) each run the convex threshold search of every cycle. ``--code DIR`` solves with
the hevstudy package under DIR (an export of an older commit, ``git archive REV | tar -x -C
DIR``) instead of this checkout's, to measure before and after in the same hour; several
``--code`` run in turn, job by job.

Usage: python benchmarks/power_split_speed.py [--jobs convex ecms ...] [--code DIR ...]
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
CONFIG = ROOT / "configs" / "prius_power_split.yaml"


def one(job_name: str) -> dict:
    """Solve the job ``job_name`` of the study in this process: its timings and figures."""
    from hevstudy.planner.execute import solve_job
    from hevstudy.planner.jobs import expand
    from hevstudy.schemas.load import load_study_data

    data = load_study_data(CONFIG, [])
    jobs = list(expand(data, file=str(CONFIG), base_dir=CONFIG.parent))
    job = next(j for j in jobs if j.name == job_name)
    t0 = time.perf_counter()
    sol = solve_job(job)
    wall = time.perf_counter() - t0
    ru = resource.getrusage(resource.RUSAGE_SELF)
    out = {
        "job": job_name,
        "status": sol.status,
        "wall_s": round(wall, 2),
        "user_s": round(ru.ru_utime, 2),
        "sys_s": round(ru.ru_stime, 2),
        "peak_mb": round(ru.ru_maxrss / 1024.0),
        "fuel_l_per_100km": sol.fuel_l_per_100km,
        "total_eur_per_100km": (sol.costs_eur_per_100km or {}).get("total"),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }
    for entry in sol.extra.get("cycles", []):
        out[f"fuel_{entry['name']}"] = entry.get("fuel_l_per_100km")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", nargs="*", default=["convex", "ecms", "convex+dp", "dp"])
    ap.add_argument("--code", nargs="*", default=[str(ROOT)])
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(one(args.one)), flush=True)
        return
    for job in args.jobs:
        for code in args.code:
            env = dict(os.environ, PYTHONPATH=str(Path(code).resolve()))
            res = subprocess.run(
                [sys.executable, __file__, "--one", job],
                env=env,
                capture_output=True,
                text=True,
                check=False,
            )
            line = res.stdout.strip().splitlines()[-1] if res.stdout.strip() else "{}"
            rec = json.loads(line)
            rec["code"] = str(code)
            if res.returncode != 0:
                rec["error"] = res.stderr.strip().splitlines()[-1:]
            print(json.dumps(rec), flush=True)


if __name__ == "__main__":
    main()
