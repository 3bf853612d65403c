"""Speed of the DP formulations built from the study model: one JSON line per case.

    python benchmarks/dp_model_speed.py [--repeat 3] [--cases series_vs_fixed,phev,series_phev]
        (cases: series_vs_fixed, series_phev, series_phev_start_penalty, phev,
        series_phev_thermal)

Cases
-----
series_vs_fixed : the convex cross-check problem of tests/test_dp_vs_convex.py (series_min.yaml on
    NEDC, engine on above 10 kW of baseline power), solved on the same grid (401 SOC x 101 EGU
    powers) by the series topology formulation (``dp.formulations.series``, with its 20 brake
    columns) and by ``series_fixed``, the cross-check formulation it replaces; one line each
    and their ratio (issue 11: within 20 %).
series_phev : configs/series_phev.yaml at its convex optimum, engine free, default grid, the
    EGU's start penalty pinned to 0 (``NO_START_PENALTY``: the case as measured before the
    study shipped one).
series_phev_start_penalty : the same with the shipped 0.56 g start penalty (the engine state a
    mode of the DP: twice the modes).
phev : configs/phev_parallel.yaml at its convex optimum (the sizes of docs/convex.md), engine
    and gears free, default grid (issue 11: under 30 s on 2 cores).
series_phev_thermal : configs/series_phev_thermal.yaml by the two-state DP (SOC x pack
    temperature, the compiled ``engine_nd.PackThermalProblemND``) at ``--thermal-grid``
    SOC x temperature points (default 101 x 101: 99 temperature points up to the limit and the
    two above it), the start penalty pinned to 0 as in series_phev, one solve; with ``--thermal-callback`` the same problem on the callback
    path (``engine_nd.callback_view``, the numpy model the formulation used before) in the same
    process, and their ratio (issue 27: under 30 s at 101 x 101). With ``--thermal-old-kernels
    PATH`` (another checkout's ``hevstudy/dp/kernels_nd.py``, e.g. ``git show
    20ee88a:hevstudy/dp/kernels_nd.py > /tmp/kernels_nd_old.py``) the same problem solved by it
    and by this checkout's kernels, alternated ``--repeat`` times in this process (the engine's
    ``kernels_nd`` swapped per solve): CPU and wall time of each solve, ``ratio_cpu`` = old /
    new of the least CPU times, whether the policy and the cost are the same to the bit.

``wall_s`` is the fastest of ``--repeat`` solves after a warm-up solve (numba's cache load);
``cpu_s`` the process's CPU time (user + system) of the same solves.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _best(fn, repeat: int) -> tuple[float, object]:
    fn()  # warm-up: compiled kernels loaded
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def case_series_vs_fixed(repeat: int) -> list[dict]:
    from hevstudy.dp.engine import solve
    from hevstudy.dp.formulations.series import from_problem, solve_series
    from hevstudy.dp.formulations.series_fixed import build_problem, solve_series_fixed
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import series_problem
    from hevstudy.powertrain.schedule import engine_on_by_threshold
    from hevstudy.schemas.load import load_study

    data = ROOT / "tests" / "data" / "studies"
    study = load_study(data / "series_min.yaml")
    prob, _ = series_problem(study, mission_cycle(study, data))
    on = engine_on_by_threshold(prob.demand.baseline_power_w, 10e3)
    prob = replace(prob, engine=replace(prob.engine, on=on))
    t_new, s_new = _best(lambda: solve_series(prob, n_soc=401, n_u=101), repeat)
    t_old, s_old = _best(lambda: solve_series_fixed(prob, n_x=401, n_u=101), repeat)
    # the same terminal window (the start plus one grid step, series_fixed's) and grid mode
    # ("fixed"): the formulations' tables compared, not their terminal conditions
    dp = from_problem(prob, n_soc=401, n_u=101)
    old, _ = build_problem(prob, 401, 101)
    x0n, hn, x0o, ho = dp.side.x0, dp.side.grid.step, old.x0, old.grid.step
    t_new_w, _ = _best(lambda: solve(dp.problem, (x0n, x0n + hn), grid_mode="fixed"), repeat)
    t_old_w, _ = _best(lambda: solve(old, (x0o, x0o + ho), grid_mode="fixed"), repeat)
    out = []
    for name, t, s in (("series", t_new, s_new), ("series_fixed", t_old, s_old)):
        out.append(
            {
                "case": f"series_vs_fixed/{name}",
                "wall_s": round(t, 4),
                "grid": [401, 101],
                "operational_eur_per_100km": s.costs_eur_per_100km["operational"],
            }
        )
    out.append(
        {
            "case": "series_vs_fixed/ratio_as_shipped",
            "new_over_old": round(t_new / t_old, 3),
            "note": "series ends anywhere at or above the start (the convex's condition), "
            "series_fixed within one grid step of it",
        }
    )
    out.append(
        {
            "case": "series_vs_fixed/ratio_same_window",
            "new_s": round(t_new_w, 4),
            "old_s": round(t_old_w, 4),
            "new_over_old": round(t_new_w / t_old_w, 3),
        }
    )
    return out


def _study_case(name: str, path: Path, sets: list[str], repeat: int) -> list[dict]:
    from hevstudy.dp.from_study import solve_dp_study
    from hevstudy.planner.jobs import expand
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study_data

    data = load_study_data(path, ["method=dp", "sweep={}", *sets])
    job = expand(data, file=str(path), base_dir=path.parent)[0]
    cycle = mission_cycle(job.study, job.base_dir)
    t, sol = _best(lambda: solve_dp_study(job.study, cycle), repeat)
    return [
        {
            "case": name,
            "wall_s": round(t, 3),
            "status": sol.status,
            "grid": sol.extra.get("dp_grid"),
            "evals": sol.extra.get("dp_evals"),
            "operational_eur_per_100km": (sol.costs_eur_per_100km or {}).get("operational"),
        }
    ]


def _thermal_problem(grid):
    """The thermal case's PackThermalProblemND at ``grid`` (SOC x temperature points)."""
    from hevstudy.dp.formulations import series_thermal as stm
    from hevstudy.planner.jobs import expand
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.schemas.load import load_study_data

    path = ROOT / "configs" / "series_phev_thermal.yaml"
    sets = [
        "method=dp",
        f"solver.soc_points={grid[0]}",
        f"solver.options.temperature_points={grid[1] - stm.STEPS_ABOVE_LIMIT}",
        *NO_START_PENALTY,
    ]
    data = load_study_data(path, sets)
    job = expand(data, file=str(path), base_dir=path.parent)[0]
    cycle = mission_cycle(job.study, job.base_dir)
    return stm.prepare_series_thermal_study(job.study, cycle, str(path)).problem


def case_series_phev_thermal(repeat: int, grid=(101, 101), callback: bool = False) -> list[dict]:
    import numpy as np

    from hevstudy.dp.engine_nd import callback_view, solve_nd

    problem = _thermal_problem(grid)
    out = []
    runs = [("compiled", problem)]
    if callback:
        runs.append(("callback", callback_view(problem)))
    res = {}
    for name, problem in runs:
        if name == "compiled":
            solve_nd(problem, penalty=1e4)  # numba's cache load (or compile)
        best_w, best_c, r = float("inf"), float("inf"), None
        for _ in range(max(repeat, 1) if name == "compiled" else 1):
            t0, c0 = time.perf_counter(), time.process_time()
            r = solve_nd(problem, penalty=1e4)
            best_w = min(best_w, time.perf_counter() - t0)
            best_c = min(best_c, time.process_time() - c0)
        assert r is not None
        res[name] = r
        out.append(
            {
                "case": f"series_phev_thermal/{name}",
                "grid": [g.n for g in problem.grids] + [len(problem.controls[0])],
                "n_stages": problem.n_stages,
                "evals": int(r.evals),
                "wall_s": round(best_w, 3),
                "cpu_s": round(best_c, 3),
                "backward_s": round(r.backward_s, 3),
                "forward_s": round(r.forward_s, 3),
                "threads": r.threads,
                "status": r.status,
                "notes": list(r.notes),
                "total_cost_eur": r.total_cost,
                "final_x": [float(v) for v in r.x[-1]],
                "peak_temperature_c": float(np.max(r.x[:, 1])),
                "load_avg_1min": round(os.getloadavg()[0], 2),
            }
        )
    if callback:
        a, b = res["compiled"], res["callback"]
        out.append(
            {
                "case": "series_phev_thermal/ratio",
                "callback_over_compiled_cpu": round(out[1]["cpu_s"] / out[0]["cpu_s"], 2),
                "same_policy": bool(np.array_equal(a.policy, b.policy)),
                "cost_rel_diff": abs(a.total_cost / b.total_cost - 1.0),
            }
        )
    return out


def thermal_old_vs_new(repeat: int, grid, old_path: str, threads) -> dict:
    """``--thermal-old-kernels``: the thermal case by the kernels_nd module at ``old_path`` and
    by this checkout's, alternated (module docstring)."""
    import importlib.util
    import sys

    import numpy as np

    import hevstudy.dp as dp_pkg
    from hevstudy.dp import kernels_nd as new
    from hevstudy.dp.engine_nd import solve_nd

    spec = importlib.util.spec_from_file_location("hevstudy_old_kernels_nd", old_path)
    assert spec is not None and spec.loader is not None
    old = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = old  # numba's cache finds a kernel's module by name
    spec.loader.exec_module(old)
    problem = _thermal_problem(grid)
    mods = {"old": old, "new": new}
    times: dict[str, dict[str, list[float]]] = {k: {"cpu_s": [], "wall_s": []} for k in mods}
    res = {}
    try:
        for mod in mods.values():  # warm-up: numba's cache load (or compile)
            dp_pkg.kernels_nd = mod  # type: ignore[attr-defined]
            solve_nd(problem, penalty=1e4, threads=threads)
        for r in range(max(repeat, 1)):
            for name in ("old", "new") if r % 2 == 0 else ("new", "old"):
                dp_pkg.kernels_nd = mods[name]  # type: ignore[attr-defined]
                t0, c0 = time.perf_counter(), time.process_time()
                res[name] = solve_nd(problem, penalty=1e4, threads=threads)
                times[name]["wall_s"].append(round(time.perf_counter() - t0, 3))
                times[name]["cpu_s"].append(round(time.process_time() - c0, 3))
    finally:
        dp_pkg.kernels_nd = new  # type: ignore[attr-defined]
    a, b = res["old"], res["new"]
    return {
        "case": "series_phev_thermal/old_vs_new",
        "old_kernels": old_path,
        "grid": [g.n for g in problem.grids] + [len(problem.controls[0])],
        "threads": [a.threads, b.threads],
        **{f"{k}_{q}": v for k in mods for q, v in times[k].items()},
        "ratio_cpu": round(min(times["old"]["cpu_s"]) / min(times["new"]["cpu_s"]), 3),
        "same_policy": bool(np.array_equal(a.policy, b.policy)),
        "same_cost": a.total_cost == b.total_cost,
        "total_cost_eur": b.total_cost,
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


#: sizes at the shipped studies' convex optima (hevstudy run, 2026-12-17)
SERIES_PHEV = [
    "components.motor.scale=1.19",
    "components.egu.scale=0.676",
    "components.battery.scale=1.758",
]
#: configs/series_phev.yaml ships a 0.56 g start penalty on the EGU since 2026-12-25, which
#: makes the engine state a DP mode (2 modes in place of 1: twice the work); the series_phev
#: and thermal cases were measured without it, so they pin it to 0 to stay comparable
#: (series_phev_start_penalty measures the shipped study)
NO_START_PENALTY = ["components.egu.start_penalty_g=0"]
PHEV = [
    "components.motor.scale=0.6215",
    "components.engine.scale=1.0412",
    "components.battery.scale=2.0527",
]

CASES = {
    "series_vs_fixed": case_series_vs_fixed,
    "series_phev": lambda r: _study_case(
        "series_phev", ROOT / "configs" / "series_phev.yaml", SERIES_PHEV + NO_START_PENALTY, r
    ),
    "series_phev_start_penalty": lambda r: _study_case(
        "series_phev_start_penalty", ROOT / "configs" / "series_phev.yaml", SERIES_PHEV, r
    ),
    "phev": lambda r: _study_case("phev", ROOT / "configs" / "phev_parallel.yaml", PHEV, r),
    "series_phev_thermal": case_series_phev_thermal,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", default=",".join(c for c in CASES if c != "series_phev_thermal"))
    ap.add_argument("--thermal-grid", default="101x101", help="SOC x temperature points")
    ap.add_argument("--thermal-callback", action="store_true", help="also the callback path")
    ap.add_argument(
        "--thermal-old-kernels",
        default=None,
        help="series_phev_thermal: only the old-vs-new comparison with this kernels_nd.py",
    )
    ap.add_argument(
        "--threads", type=int, default=None, help="--thermal-old-kernels: threads (default auto)"
    )
    args = ap.parse_args()
    for name in args.cases.split(","):
        if name == "series_phev_thermal" and args.thermal_old_kernels:
            grid = tuple(int(v) for v in args.thermal_grid.split("x"))
            th = "auto" if args.threads is None else args.threads
            lines = [thermal_old_vs_new(args.repeat, grid, args.thermal_old_kernels, th)]
        elif name == "series_phev_thermal":
            grid = tuple(int(v) for v in args.thermal_grid.split("x"))
            lines = case_series_phev_thermal(args.repeat, grid, args.thermal_callback)
        else:
            lines = CASES[name](args.repeat)
        for line in lines:
            line["cpus"] = os.cpu_count()
            print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
