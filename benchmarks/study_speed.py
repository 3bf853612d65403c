"""Jobs per second of a 100-job sweep through the real CLI path (planner, executor, store).

The study is tests/data/studies/series_min.yaml (a small series car on NEDC, 1179 steps, one
engine-on threshold) swept over 100 fuel prices: every job has the same structure, so with
compiled-structure reuse each worker process builds and canonicalises the convex problem once.
Cases: 1 and 2 workers, reuse on and off. Prints one JSON line per case:
  {"case", "jobs", "workers", "reuse", "wall_s", "jobs_per_s"}
Usage: python benchmarks/study_speed.py [--jobs 100]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "tests" / "data" / "studies" / "series_min.yaml"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--jobs", type=int, default=100)
    args = ap.parse_args()
    data = yaml.safe_load(STUDY.read_text())
    data["solver"] = {"engine_on_thresholds_kw": [10]}
    data["sweep"] = {
        "grid": {"prices.fuel_eur_per_l": {"start": 1.0, "stop": 2.0, "num": args.jobs}}
    }
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "sweep.yaml"
        study.write_text(yaml.safe_dump(data))
        for workers in (1, 2):
            for reuse in (True, False):
                out = Path(tmp) / f"out-{workers}-{reuse}"
                cmd = [
                    sys.executable,
                    "-m",
                    "hevstudy.cli.app",
                    "run",
                    str(study),
                    "--out",
                    str(out),
                    "-q",
                    "-j",
                    str(workers),
                    "--set",
                    f"solver.options.reuse_compiled={'true' if reuse else 'false'}",
                ]
                t0 = time.perf_counter()
                done = subprocess.run(cmd, capture_output=True, text=True)
                wall = time.perf_counter() - t0
                recs = json.loads((out / "results.json").read_text())["jobs"]
                ok = sum(r["status"] == "optimal" for r in recs)
                print(
                    json.dumps(
                        {
                            "case": "sweep_fuel_price_series_nedc",
                            "jobs": len(recs),
                            "optimal": ok,
                            "workers": workers,
                            "reuse": reuse,
                            "wall_s": round(wall, 2),
                            "jobs_per_s": round(len(recs) / wall, 2),
                            "exit_code": done.returncode,
                            "cpus": os.cpu_count(),
                            "python": platform.python_version(),
                        }
                    ),
                    flush=True,
                )


if __name__ == "__main__":
    main()
