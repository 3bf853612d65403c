"""Speed of the DP engine: one JSON line per case (wall time after a warm-up, evaluations/s).

    python benchmarks/dp_speed.py [--repeat 3] [--cases shev,dpm,p2] [--threads N]

Cases
-----
shev : DynaProg's series HEV on WLTC3, configs/shev_wltc3_dp.yaml, as the study's series DP
    builds it (``dp.from_study.prepare``: the model's tables, 101 EGU powers + 20 brake columns),
    1001 SOC x 1800 stages, boundary line. Figures to beat (docs/dp.md, measured on the former
    formulation of its own, 101 columns): plain numpy 3.1 s, DynaProg ~3 s, numba 0.25 s.
dpm : DPM's parallel HEV on JN1015, configs/dpm_parallel_hev_jn1015.yaml as the study's parallel
    DP builds it, 601 SOC x 201 motor powers (+ the battery-limit and brake columns) x engine
    off/on, boundary line (DPM under Octave: 74 s).
p2 : a synthetic 3-state problem (SOC x 6 gears x engine off/on) on NEDC (cycles/nedc.csv,
    1179 stages), 1001 SOC x 101 split levels.
shev_penalty, shev_numpy (not run by default) : the shev case with the plain penalty, in the
    numba kernels and in the plain-numpy path (``solve_numpy``, one run, no warm-up needed).
nd2 (not run by default) : the n-state engine (``engine_nd``, separable numba path) on a
    synthetic two-store problem, 101 x 101 states x 21 x 21 controls x 1800 stages (1.65e10
    evaluations; target under 30 s on 2 cores, issue 12). ``nd2_small``: 41 x 41 x 11 x 11 x 300.
nd2_vs_cells (not run by default) : nd2's backward pass with the row kernel
    (``kernels_nd.stage_backward_2d_rows``, the default) and with the per-point kernel it
    replaced (``stage_backward_2d``), alternated ``--repeat`` times in this process; ``ratio`` =
    cells / rows, ``identical`` = cost-to-go, level and policy equal to the last bit.
shev801_vs_numpy (not run by default) : the shev case at 801 x 81 with the plain penalty, the
    engine against the yardstick ../shared/reference/yardsticks/shev_dp_reference.py (a plain
    vectorised numpy DP of the same problem read from ../shared/reference/shev_wltc3.json,
    ``--motor-convention physical``), run in a subprocess, alternated ``--repeat`` times;
    ``ratio`` = yardstick's backward pass / engine's backward + forward (issue 12: at least 10).
    The engine runs with 1 and 2 threads fixed (``--threads N``: N only), each with its own
    figures (``engine_s_1t``, ``ratio_1t``, ...). The fuels differ by 0.15 %: the reference
    takes stage k at sample k (v_k, central-difference acceleration), the study's model at
    interval k (mean speed, end-to-end acceleration); ``yardstick_fuel_g_intervals`` is the
    yardstick once more (untimed) on its data file with the intervals' speeds and
    accelerations, like with like (the engine's to 1e-12; tests/test_shev_yardstick.py).
shev801_old_vs_new (not run by default) : the shev801_vs_numpy problem solved by this
    checkout's kernels and by another checkout's ``hevstudy/dp/kernels.py`` (``--old-kernels
    PATH``, e.g. main's), loaded as a second module, the engine's ``K`` swapped per solve,
    alternated ``--repeat`` times in this process; CPU time (user + system) and wall time of
    the whole ``solve`` each, ``ratio_cpu`` = old / new of the least CPU times, ``same_cost``:
    the fuel equal to the last bit (issue 27: at least 2x).
bus_buffers (not run by default) : ``method: convex+dp`` on both scenarios of
    configs/city_bus_buffers.yaml, the DP over both buffers at the default grid (101 x 51 SOC,
    31 source x 21 split controls; target under 60 s and 2 GB): one line per scenario with the
    convex and DP operational costs, the gap, the DP's times, its memory estimate and the
    process's peak resident memory (run the case alone for that figure).

``wall_s`` is backward + forward pass of the fastest of ``--repeat`` runs after the first run,
whose whole wall time (numba compilation or cache load included) is ``compile_s``; run with
``NUMBA_CACHE_DIR=$(mktemp -d)`` for a cold compile. ``setup_s`` is the forward-reach and
boundary-line passes, ``solve_s`` the whole solve (setup + wall).
``evals`` counts grid states x modes x controls (masked ones included, as DPM and DynaProg
count them); ``evals_computed`` skips the controls the stage tables mask.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hevstudy.dp import (  # noqa: E402
    Modes,
    StageTables,
    StateGrid,
    TabulatedProblem,
    as_callback,
    solve,
    solve_numpy,
)
from hevstudy.dp.engine import BatteryTransition  # noqa: E402

DATA = ROOT / "tests" / "data"
SHEV = ROOT / "configs" / "shev_wltc3_dp.yaml"
DPM = ROOT / "configs" / "dpm_parallel_hev_jn1015.yaml"
YARDSTICK = ROOT.parent / "shared" / "reference" / "yardsticks" / "shev_dp_reference.py"


def study_problem(config: Path, n_soc: int, n_u: int):
    """A shipped study's DP problem as its own DP builds it (``dp.from_study.prepare``), its
    final window, its cost of an infeasible step [EUR] and grams of fuel per EUR of stage cost
    (the stage cost of these studies is their fuel at the fuel's price)."""
    from hevstudy.api import load_study
    from hevstudy.dp.from_study import prepare
    from hevstudy.powertrain.mission import mission_cycle

    loaded = load_study(config, [f"solver.soc_points={n_soc}", f"solver.control_points={n_u}"])
    study = loaded.study
    built = prepare(study, mission_cycle(study, loaded.base_dir))
    sol, (lo, hi) = study.solver, built.side.window
    window = (
        lo if sol.final_soc_min is None else float(sol.final_soc_min),
        hi if sol.final_soc_max is None else float(sol.final_soc_max),
    )
    penalty = float(dict(sol.options or {}).get("penalty_eur", 1e4))
    pr = study.prices
    g_per_eur = pr.fuel_density_kg_per_l * 1e3 / pr.fuel_eur_per_l
    return built.problem, window, penalty, g_per_eur


def case_shev():
    problem, window, penalty, g_per_eur = study_problem(SHEV, 1001, 101)
    return problem, window, {"penalty": penalty}, "fuel_g", g_per_eur


def case_dpm():
    problem, window, penalty, g_per_eur = study_problem(DPM, 601, 201)
    return problem, window, {"penalty": penalty}, "fuel_g", g_per_eur


def nedc_intervals():
    """NEDC speed per 1 s interval (mean of the ends) and acceleration, from cycles/nedc.csv."""
    rows = [
        ln
        for ln in (ROOT / "cycles" / "nedc.csv").read_text().splitlines()
        if ln and not ln.startswith("#")
    ]
    data = np.array([[float(x) for x in ln.split(",")[:2]] for ln in rows[1:]])
    t, v = data[:, 0], data[:, 1] / 3.6
    dt = np.diff(t)
    return 0.5 * (v[1:] + v[:-1]), np.diff(v) / dt, dt


def case_p2(n_soc: int = 1001, n_u: int = 101):
    """Synthetic P2-like problem: modes (gear g, engine e) with index 2*g + e.

    Crank torque demand from a 1500 kg car; engine on: u in [-1, 1] splits it (motor u, engine
    1 - u), fuel from a Willans line; engine off: only u = 1 (electric). A gear is infeasible
    where the crank would turn faster than 600 rad/s, or (engine on) slower than 90 rad/s.
    Shifts of one gear per stage are allowed; an engine start costs 0.3 g.
    """
    v, a, dt = nedc_intervals()
    n = v.size
    ratios = np.array([13.5, 8.4, 5.9, 4.5, 3.6, 3.0])
    F = 150.0 + 0.4 * v**2 + 1500.0 * a
    u = np.linspace(-1.0, 1.0, n_u)
    u[-1] = 1.0
    n_g = ratios.size
    drive = np.zeros((n, 2 * n_g, n_u))
    cost = np.zeros_like(drive)
    reason = np.zeros(drive.shape, np.int8)
    for g, rg in enumerate(ratios):
        w = (rg * v / 0.3)[:, None]
        Tc = np.where(F > 0, F * 0.3 / rg / 0.95, F * 0.3 / rg * 0.95)[:, None]
        moving = (v > 0)[:, None]
        too_fast = w > 600.0
        for e in (0, 1):
            m = 2 * g + e
            uu = u[None, :] if e else np.ones((1, n_u))
            Tm = uu * Tc
            Te = np.where(Tc > 0, (1 - uu) * Tc, 0.0)
            Pm = np.where(Tm >= 0, Tm * w / 0.9, Tm * w * 0.9)
            fuel = e * (Te * w / 0.38 + 25.0 * w) / 42.5e6 * dt[:, None] * moving
            bad = too_fast | (np.abs(Tm) > 200.0) | (Te > 180.0) | ((Tc < 0) & (Tm > 0))
            if e:
                bad = bad | (w < 90.0)
            else:
                bad = bad | (u[None, :] != 1.0)
            bad = bad & moving
            drive[:, m] = np.where(moving, Pm, 0.0)
            cost[:, m] = np.where(moving, fuel, 0.0)
            reason[:, m] = np.where(bad, 8, 0)
    gears = Modes(
        tuple(f"g{i + 1}" for i in range(n_g)),
        np.abs(np.subtract.outer(np.arange(n_g), np.arange(n_g))) <= 1,
        np.zeros((n_g, n_g)),
    )
    engine = Modes(("off", "on"), np.ones((2, 2), bool), np.array([[0.0, 3e-4], [0.0, 0.0]]))
    tables = StageTables(
        drive=drive, cost=cost, reason=reason, dt_s=dt, u=u, reason_names={8: "synthetic limit"}
    )
    bat = json.loads((DATA / "dpm_parallel_hev_jn1015.json").read_text())["battery"]  # hev.m's
    tr = BatteryTransition(
        soc=np.asarray(bat["soc"], float),
        voc_V=np.asarray(bat["Voc_V"], float),
        r_dis_ohm=np.asarray(bat["R_dis_ohm"], float),
        r_chg_ohm=np.asarray(bat["R_chg_ohm"], float),
        capacity_As=6.5 * 3600.0,
        eta_chg=0.95,
    )
    problem = TabulatedProblem(
        grid=StateGrid(0.3, 0.8, n_soc),
        tables=tables,
        transition=tr,
        x0=0.55,
        modes=Modes.product(gears, engine),
        mode0=0,
    )
    return problem, (0.55, 0.56), {"penalty": 1000.0}, "fuel_g", 1000.0


def case_shev_penalty():
    problem, window, kw, label, to_unit = case_shev()
    return problem, window, {**kw, "method": "penalty"}, label, to_unit


CASES = {
    "shev": case_shev,
    "dpm": case_dpm,
    "p2": case_p2,
    "shev_penalty": case_shev_penalty,
    "shev_numpy": case_shev_penalty,
}


def run_yardstick(n_x: int, n_u: int, data: Path | None = None) -> dict:
    """The yardstick ``shev_dp_reference.py --motor-convention physical`` in a subprocess (on
    its own data file, or ``data``): its JSON line (fuel_g, backward_s, total_s, ...)."""
    import subprocess

    if not YARDSTICK.is_file():
        raise SystemExit(f"the yardstick is not on this machine: {YARDSTICK}")
    args = [str(YARDSTICK), "--nx", str(n_x), "--nu", str(n_u), "--motor-convention", "physical"]
    if data is not None:
        args += ["--data", str(data)]
    done = subprocess.run([sys.executable, *args], capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def yardstick_on_intervals(n_x: int, n_u: int) -> float:
    """The yardstick's fuel [g] on the study's stages: its data file with stage k's speed the
    interval's mean (v_k + v_k+1) / 2 and its acceleration v_k+1 - v_k (the model's cycle, as
    every study's), the last sample (no stage) 0."""
    import tempfile

    ref = json.loads((YARDSTICK.parent.parent / "shev_wltc3.json").read_text())
    v = np.asarray(ref["cycle"]["speed_mps"], float)
    dt = float(ref["problem"]["dt_s"])
    ref["cycle"]["speed_mps"] = [*(0.5 * (v[1:] + v[:-1])), 0.0]
    ref["cycle"]["accel_mps2"] = [*(np.diff(v) / dt), 0.0]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "shev_wltc3_intervals.json"
        path.write_text(json.dumps(ref))
        return float(run_yardstick(n_x, n_u, path)["fuel_g"])


def run_shev_vs_numpy(repeat: int, threads: int | None) -> dict:
    """The engine on the shev study's problem and the yardstick at 801 x 81, alternated.

    The engine runs at each thread count of ``--threads`` (default: 1 and 2, at most numba's
    setting), fixed per solve: with ``threads="auto"`` the engine would measure the idle CPUs
    over the time since its last solve, and that window holds the yardstick's subprocess, so
    it picked one thread every time. ``engine_s``/``ratio`` are those of the fastest thread
    count; ``engine_s_<n>t``/``ratio_<n>t`` those of each."""
    problem, window, penalty, g_per_eur = study_problem(SHEV, 801, 81)
    counts = [threads] if threads else sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)})
    kws = {n: {"method": "penalty", "penalty": penalty, "threads": n} for n in counts}
    for kw in kws.values():
        solve(problem, window, **kw)  # compile or load the cache
    eng: dict[int, list[float]] = {n: [] for n in counts}
    yard: list[float] = []
    res, ys = None, {}
    for _ in range(max(repeat, 1)):
        for n, kw in kws.items():
            res = solve(problem, window, **kw)
            assert res.threads == n
            eng[n].append(res.backward_s + res.forward_s)
        ys = run_yardstick(801, 81)
        yard.append(float(ys["backward_s"]))
    assert res is not None
    fastest = min(counts, key=lambda n: min(eng[n]))
    out = {
        "case": "shev801_vs_numpy",
        "n_x": 801,
        "n_u": 81,
        "n_cols": int(problem.tables.drive.shape[2]),
        "n_stages": int(problem.n_stages),
        "engine_s": round(min(eng[fastest]), 4),
        "yardstick_backward_s": round(min(yard), 4),
        "ratio": round(min(yard) / min(eng[fastest]), 2),
        "threads": fastest,
    }
    for n in counts:
        out[f"engine_s_{n}t"] = round(min(eng[n]), 4)
        out[f"ratio_{n}t"] = round(min(yard) / min(eng[n]), 2)
        out[f"engine_s_{n}t_all"] = [round(t, 4) for t in eng[n]]
    out.update(
        {
            "yardstick_s_all": [round(t, 4) for t in yard],
            "engine_fuel_g": round(res.total_cost * g_per_eur, 3),
            "yardstick_fuel_g": round(float(ys["fuel_g"]), 3),
            "yardstick_fuel_g_intervals": round(yardstick_on_intervals(801, 81), 3),
            "fuel_note": "yardstick_fuel_g: stage k at sample k (the reference's); "
            "engine_fuel_g and yardstick_fuel_g_intervals: at interval k (the study's model)",
            "load_avg_1min": round(os.getloadavg()[0], 2),
        }
    )
    return out


def run_shev_old_vs_new(repeat: int, threads: int | None, old_path: str) -> dict:
    """The shev problem at 801 x 81 (penalty) by two kernel modules, alternated."""
    import importlib.util

    from hevstudy.dp import engine as E

    spec = importlib.util.spec_from_file_location("hevstudy_old_kernels", old_path)
    assert spec is not None and spec.loader is not None
    old = importlib.util.module_from_spec(spec)
    # numba's cache finds a kernel's module by name (sys.modules): without the entry a warm
    # cache raises ModuleNotFoundError '<dynamic>'
    sys.modules[spec.name] = old
    spec.loader.exec_module(old)
    new = E.K
    problem, window, penalty, g_per_eur = study_problem(SHEV, 801, 81)
    kw: dict = {"method": "penalty", "penalty": penalty}
    if threads:
        kw["threads"] = threads
    out: dict = {"case": "shev801_old_vs_new", "old_kernels": str(old_path)}
    times: dict[str, dict[str, list[float]]] = {}
    costs = {}
    try:
        for mod in (old, new):
            E.K = mod
            solve(problem, window, **kw)  # compile or load the cache
        for _ in range(max(repeat, 1)):
            for name, mod in (("old", old), ("new", new)):
                E.K = mod
                t0, c0 = time.perf_counter(), time.process_time()
                res = solve(problem, window, **kw)
                t = times.setdefault(name, {"wall": [], "cpu": []})
                t["wall"].append(time.perf_counter() - t0)
                t["cpu"].append(time.process_time() - c0)
                costs[name] = res.total_cost
                out["threads"] = res.threads
    finally:
        E.K = new
    for name, t in times.items():
        out[f"{name}_cpu_s"] = round(min(t["cpu"]), 4)
        out[f"{name}_wall_s"] = round(min(t["wall"]), 4)
        out[f"{name}_cpu_s_all"] = [round(v, 4) for v in t["cpu"]]
    out["ratio_cpu"] = round(min(times["old"]["cpu"]) / min(times["new"]["cpu"]), 3)
    out["ratio_wall"] = round(min(times["old"]["wall"]) / min(times["new"]["wall"]), 3)
    out["fuel_g"] = round(costs["new"] * g_per_eur, 6)
    out["same_cost"] = costs["old"] == costs["new"]
    out["load_avg_1min"] = round(os.getloadavg()[0], 2)
    return out


def case_nd2(n_x: int = 101, n_u: int = 21, n_stages: int = 1800):
    """Two stores moved by a source power P = u1 P_max and a split u2 of the rest of a
    sinusoidal demand d_k: x1' = x1 - c1 (1 - u2) (d - P), x2' = x2 - c2 u2 (d - P) (each
    store with its own share: separable), fuel a0 + a1 P + a2 P^2 while P > 0 [kg], P up to
    100 kW."""
    from hevstudy.dp.engine_nd import SeparableProblemND, SeparableStage

    g = StateGrid(0.0, 1.0, n_x)
    u1 = np.linspace(0.0, 1.0, n_u)
    u2 = np.linspace(-0.5, 1.5, n_u)
    k_ = np.arange(n_stages)
    d = 40e3 * (0.6 + np.sin(2 * np.pi * k_ / 97.0) + 0.5 * np.sin(2 * np.pi * k_ / 13.0))
    # the source covers the largest demand (84 kW): with 60 kW the forward pass reached a state
    # with both stores empty at stage 1666 (the dead-corner rule of docs/dp.md is optimistic)
    p_src = (u1 * 100e3)[:, None] + 0 * u2[None, :]  # (n_u, n_u) [W]
    fuel = np.where(p_src > 0, 2e3 + 1.4 * p_src + 2e-6 * p_src**2, 0.0) / 42.5e6
    c1, c2 = 1.0 / 5e7, 1.0 / 4e6  # [1/J]: two stores of 50 MJ and 4 MJ
    zero_r = np.zeros((1, n_u * n_u), np.int8)

    def moves(k: int, x: np.ndarray):
        rest = (d[k] - p_src).reshape(1, -1)
        share = np.broadcast_to(u2[None, :], (n_u, n_u)).reshape(1, -1)
        x1 = x[:, None] - c1 * (1.0 - share) * rest
        x2 = x[:, None] - c2 * share * rest
        return x1[:, None, :], x2[:, None, :]

    def stage(k: int) -> SeparableStage:
        x1, x2 = moves(k, g.points)
        r = np.zeros(x1.shape, np.int8)
        return SeparableStage((x1, x2), (r, r), fuel.reshape(1, -1), zero_r)

    def next_point(k: int, i: int, x: float):
        nx = moves(k, np.array([x]))[i][0]
        return nx, np.zeros(nx.shape, np.int8), 0.0

    return SeparableProblemND(
        grids=(g, g),
        n_stages=n_stages,
        controls=(u1, u2),
        stage=stage,
        next_point=next_point,
        x0=(0.5, 0.5),
        windows=((0.5, 1.0), (0.5, 1.0)),
    )


def run_nd(name: str, repeat: int, threads: int | None) -> dict:
    from hevstudy.dp.engine_nd import solve_nd

    problem = case_nd2() if name == "nd2" else case_nd2(41, 11, 300)
    kw = {} if threads is None else {"threads": threads}
    t0 = time.perf_counter()
    res = solve_nd(problem, **kw)
    compile_s = time.perf_counter() - t0
    runs = [solve_nd(problem, **kw) for _ in range(max(repeat - 1, 0))] or [res]
    best = min(runs, key=lambda r: r.backward_s + r.forward_s)
    wall = best.backward_s + best.forward_s
    return {
        "case": name,
        "n_x": [g.n for g in problem.grids],
        "n_u": [len(c) for c in problem.controls],
        "n_stages": problem.n_stages,
        "compile_s": round(compile_s, 3),
        "wall_s": round(wall, 4),
        "backward_s": round(best.backward_s, 4),
        "forward_s": round(best.forward_s, 4),
        "setup_s": round(best.setup_s, 4),
        "evals": best.evals,
        "evals_per_s": float(f"{best.evals / best.backward_s:.3g}"),
        "fuel_kg": round(best.total_cost, 6),
        "final_x": [round(float(v), 6) for v in best.x[-1]],
        "status": best.status,
        "notes": list(best.notes),
        "memory_estimate_mb": round(best.memory_bytes / 2**20, 1),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "threads": best.threads,
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def run_nd2_vs_cells(repeat: int, threads: int | None) -> dict:
    """nd2's backward pass, row kernel against the per-point kernel, alternated."""
    from hevstudy.dp import engine_nd as ND
    from hevstudy.dp import kernels_nd as KN

    problem = case_nd2()
    windows = ND._check_problem(problem)
    _, n_m, n_u, n = ND._sizes(problem)
    shape = (n_m,) + tuple(g.n for g in problem.grids)
    pts = np.meshgrid(*[g.points for g in problem.grids], indexing="ij")
    n_thr = threads if threads is not None else ND._auto_threads(int(np.prod(shape)) * n_u)

    def backward(rows: bool):
        J = np.empty((n + 1,) + shape)
        L = np.empty_like(J)
        P = np.empty((n,) + shape, ND.policy_dtype(n_m * n_u))
        L[n] = ND.level_exact(tuple(pts), problem.grids, windows)
        J[n] = 0.0
        t0, c0 = time.perf_counter(), time.process_time()
        used = KN.backward(problem, windows, J, L, P, 1e10, n_thr, rows=rows)
        return time.perf_counter() - t0, time.process_time() - c0, used, (J, L, P)

    backward(True)  # compile or load the cache
    rows_s, cells_s, rows_cpu, cells_cpu = [], [], [], []
    same = True
    for _ in range(max(repeat, 1)):
        w, c, used, a = backward(True)
        rows_s.append(w)
        rows_cpu.append(c)
        w, c, _, b = backward(False)
        cells_s.append(w)
        cells_cpu.append(c)
        same = same and all(np.array_equal(x, y) for x, y in zip(a, b))
        del a, b
    return {
        "case": "nd2_vs_cells",
        "rows_backward_s": round(min(rows_s), 3),
        "cells_backward_s": round(min(cells_s), 3),
        "ratio": round(min(cells_s) / min(rows_s), 2),
        "rows_s_all": [round(t, 3) for t in rows_s],
        "cells_s_all": [round(t, 3) for t in cells_s],
        "rows_cpu_s_all": [round(t, 3) for t in rows_cpu],
        "cells_cpu_s_all": [round(t, 3) for t in cells_cpu],
        "identical": bool(same),
        "threads": int(used),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MiB] (Linux: ru_maxrss in KiB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_bus_buffers(threads: int | None) -> list[dict]:
    """``method: convex+dp`` on configs/city_bus_buffers.yaml: one line per scenario."""
    import yaml

    from hevstudy.planner.execute import solve_job
    from hevstudy.planner.jobs import expand

    data = yaml.safe_load((ROOT / "configs" / "city_bus_buffers.yaml").read_text())
    data["method"] = "convex+dp"
    out = []
    for job in expand(data, base_dir=ROOT / "configs"):
        t0 = time.perf_counter()
        sol = solve_job(job)
        c = sol.extra.get("dp_check", {})
        out.append(
            {
                "case": "bus_buffers",
                "scenario": job.name,
                "convex_operational_eur_per_100km": round(
                    sol.costs_eur_per_100km["operational"], 4
                ),
                "dp_operational_eur_per_100km": (c.get("costs_eur_per_100km") or {}).get(
                    "operational"
                ),
                "relative_gap": c.get("relative_gap"),
                "dp_status": c.get("status"),
                "dp_grid": c.get("dp_grid"),
                "dp_solve_s": round(c.get("solve_time_s") or 0.0, 2),
                "dp_backward_s": c.get("dp_backward_s"),
                "dp_forward_s": c.get("dp_forward_s"),
                "dp_memory_estimate_mb": round((c.get("dp_memory_bytes") or 0) / 2**20, 1),
                "peak_rss_mb": round(peak_rss_mb(), 1),
                "job_s": round(time.perf_counter() - t0, 2),
                "load_avg_1min": round(os.getloadavg()[0], 2),
            }
        )
    return out


def run(name: str, repeat: int, threads: int | None = None) -> dict:
    problem, window, kw, label, to_unit = CASES[name]()
    if threads and not name.endswith("_numpy"):
        kw = {**kw, "threads": threads}
    if name.endswith("_numpy"):  # the plain-numpy path on the same problem, one run
        view = as_callback(problem)
        res = solve_numpy(view, window, **kw)
        runs = [res]
        compile_s = 0.0
    else:
        t0 = time.perf_counter()
        res = solve(problem, window, **kw)
        compile_s = time.perf_counter() - t0
        runs = [solve(problem, window, **kw) for _ in range(repeat)]
    best = min(runs, key=lambda r: r.backward_s + r.forward_s)
    wall = best.backward_s + best.forward_s
    n_stages, n_m, n_u = problem.tables.drive.shape
    return {
        "case": name,
        "n_x": problem.grid.n,
        "n_u": n_u,
        "n_modes": n_m,
        "n_stages": n_stages,
        "compile_s": round(compile_s, 3),
        "wall_s": round(wall, 4),
        "backward_s": round(best.backward_s, 4),
        "forward_s": round(best.forward_s, 4),
        "setup_s": round(best.setup_s, 4),
        "solve_s": round(best.setup_s + wall, 4),
        "wall_s_all": [round(r.backward_s + r.forward_s, 4) for r in runs],
        "evals": best.evals,
        "evals_computed": best.evals_computed,
        "evals_per_s": float(f"{best.evals / wall:.3g}"),
        "evals_computed_per_s": float(f"{best.evals_computed / wall:.3g}"),
        label: round(res.total_cost * to_unit, 4),
        "final_soc": round(float(res.x[-1]), 6),
        "threads": best.threads or numba.get_num_threads(),
        "threading_layer": numba.threading_layer(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument(
        "--cases",
        nargs="+",
        default=["shev,dpm,p2"],
        help="case names, separated by commas or spaces",
    )
    ap.add_argument(
        "--threads",
        type=int,
        default=None,
        help="fix the numba threads (default: the engine's 'auto')",
    )
    ap.add_argument(
        "--old-kernels",
        default=str(ROOT.parent / "main" / "hevstudy" / "dp" / "kernels.py"),
        help="shev801_old_vs_new: the kernels.py to compare with",
    )
    args = ap.parse_args()
    names = [v.strip() for arg in args.cases for v in arg.split(",") if v.strip()]
    for name in names:
        if name in ("nd2", "nd2_small"):
            print(json.dumps(run_nd(name, args.repeat, args.threads)), flush=True)
        elif name == "nd2_vs_cells":
            print(json.dumps(run_nd2_vs_cells(args.repeat, args.threads)), flush=True)
        elif name == "shev801_vs_numpy":
            print(json.dumps(run_shev_vs_numpy(args.repeat, args.threads)), flush=True)
        elif name == "shev801_old_vs_new":
            line = run_shev_old_vs_new(args.repeat, args.threads, args.old_kernels)
            print(json.dumps(line), flush=True)
        elif name == "bus_buffers":
            for line in run_bus_buffers(args.threads):
                print(json.dumps(line), flush=True)
        else:
            print(json.dumps(run(name, args.repeat, args.threads)), flush=True)


if __name__ == "__main__":
    main()
