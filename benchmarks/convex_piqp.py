"""PIQP on the convex QP sub-case (issue 27, item 1): Clarabel, OSQP's cut loop, PIQP's cut loop.

The problem: benchmarks/studies/series_plugin_scale.yaml made the QP sub-case
(``hevstudy.convex.solve.is_qp_subcase``): a constant OCV and the 150 A charge limit of
benchmarks/convex_scale.py (``CONSTANT_OCV``) and the battery size fixed at scale 1 (96 cells,
15.6 kWh), the engine on above 10 kW of baseline power; on WLTC class 3b (``wltc``), WLTC 3b
x 10 (``wltc10``) and the 83,042-step long haul (``long_haul``; with a constant OCV the tool
merges standstills into steps of at most 120 s, docs/cycles.md: 33,916 intervals;
``long_haul_every_step``, not in the default run, keeps all 83,042).

Even there the tool's model is not a QP: the battery loss ``L >= k P_s^2 / D`` and the motor
loss ``L_M - a0 - a1 P >= a2 P^2`` are quadratic *constraints* (``build.quad_over_lin_epigraph``
writes each as a rotated cone per interval, ``cp.SOC``, even for a constant D), and cvxpy's
PIQP path refuses the model (``cvxpy.error.SolverError``; the ``piqp_on_cone_model`` line).
A QP solver can serve it only through the tool's tangent-cut loop (``solve._solve_cuts``: a
proximal cutting-plane method, one QP per round, ``_CutProgram`` compiled once). Solvers:

- ``clarabel``: the cone model, cvxpy's Clarabel data solved by Clarabel with the tool's
  settings (tol_feas 1e-8, tol_gap_abs/rel 1e-7, static regularisation 1e-8, iterative
  refinement off and a second, refined solve if the first is short of optimal, as
  ``solve._solve_settings`` does); the reference objective.
- ``osqp_cuts``: the tool's OSQP path (``solve_fixed_schedule(..., solver="osqp")``: eps 1e-8,
  polishing, at most 60 rounds).
- ``piqp_cuts``: the same loop (same cuts, proximal term, stopping test) with each round's QP
  solved by PIQP's sparse interface, default KKT backend (``sparse_ldlt``).
- ``piqp_multistage_cuts``: the same with ``kkt_solver = sparse_multistage``. That backend
  needs the variables ordered by stage (``x = (x_0, ..., x_N, g)``, global variables last):
  cvxpy orders them variable by variable, so ``stage_permutation`` gives each column of cvxpy's
  QP data its interval (the energies E_k seed it, the other columns take the interval of the
  rows they share) and puts the columns of rows spanning more than two stages (the periodic
  ``E_N = E_0``) last, as the arrow.

PIQP's tolerances: eps_abs = eps_rel = 1e-8 and eps_duality_gap_abs = eps_duality_gap_rel =
1e-8 (its defaults: 1e-8, 1e-9, 1e-8, 1e-9), at most 250 iterations (its default).

One JSON line per case and solver:
  {"case", "round", "solver", "n_steps", "n_vars", "n_eq", "n_ineq", "status", "iterations",
   "rounds", "cpu_s", "wall_s", "solver_cpu_s", "objective", "objective_rel_diff",
   "load_avg_1min"}
``cpu_s``/``wall_s``: the whole solve of the solver's path in this process (build,
canonicalisation, every round; ``time.process_time`` and ``time.perf_counter``);
``solver_cpu_s``: CPU of the solver calls alone (set-up and solve; None for OSQP, whose calls
run inside the tool's loop); ``iterations``: summed over rounds; ``objective_rel_diff``:
(objective - Clarabel's) / |Clarabel's| of the same case; n_vars/n_eq/n_ineq: the QP's (for
Clarabel its conic data's columns, zero-cone and other rows). The solvers alternate within a
round (``--rounds``, default 2), in one process.

Usage: python benchmarks/convex_piqp.py [--cases wltc wltc10 long_haul] [--rounds 2]
       [--solvers clarabel osqp_cuts piqp_cuts piqp_multistage_cuts] [--max-cut-rounds 60]
(default solvers: all but osqp_cuts, whose first round alone on WLTC ran for over 120 s of
CPU; ``--max-cut-rounds 1`` times the first QP of the loop only, a lower bound on the loop).
piqp is not a dependency of hevstudy: ``pip install piqp==0.6.4`` first (without it the
script prints one line saying so and exits 0).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import types
import warnings
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "benchmarks" / "studies" / "series_plugin_scale.yaml"
#: benchmarks/convex_scale.py's constant-OCV overrides plus a fixed battery size
QP_SUBCASE = [
    "components.battery.cell.capacitance_f=null",
    "components.battery.max_charge_current_a=150",
    "components.battery.scale=1",
]
CASES = {
    "wltc": ["cycle.name=wltc_class3b"],
    "wltc10": ["cycle.name=wltc_class3b", "cycle.repeat=10"],
    "long_haul": ["cycle.name=long_haul"],
    # every 1 s step of the long haul, no standstill merge (83,042 intervals)
    "long_haul_every_step": ["cycle.name=long_haul", "cycle.standstill_max_dt_s=0"],
}
DEFAULT_CASES = ["wltc", "wltc10", "long_haul"]
SOLVERS = ["clarabel", "osqp_cuts", "piqp_cuts", "piqp_multistage_cuts"]
#: the default run leaves out the tool's OSQP path: its first round on WLTC ran for more than
#: 120 s of CPU without finishing (ADMM at eps 1e-8; faulthandler, 2026-12-25)
DEFAULT_SOLVERS = ["clarabel", "piqp_cuts", "piqp_multistage_cuts"]
#: PIQP settings (module docstring)
PIQP_SETTINGS = {
    "eps_abs": 1e-8,
    "eps_rel": 1e-8,
    "eps_duality_gap_abs": 1e-8,
    "eps_duality_gap_rel": 1e-8,
    "max_iter": 250,
}


def load_case(case: str):
    """The case's solver-ready problem and engine schedule (on above 10 kW of baseline)."""
    from hevstudy.convex.solve import is_qp_subcase
    from hevstudy.powertrain.mission import mission_cycle
    from hevstudy.powertrain.model import study_problem
    from hevstudy.powertrain.schedule import engine_on_by_threshold
    from hevstudy.schemas.load import load_study

    study = load_study(STUDY, [*QP_SUBCASE, *CASES[case]])
    cycle = mission_cycle(study, STUDY.parent)
    problem, _ = study_problem(study, cycle)
    why = is_qp_subcase(problem)
    if why:
        raise SystemExit(f"{case} is not the QP sub-case: {why}")
    on = engine_on_by_threshold(problem.demand.baseline_power_w, 10e3)
    return problem, on


def cone_model_report(problem, on) -> dict[str, Any]:
    """What of the tool's cone model is a cone, and whether cvxpy's PIQP path takes it."""
    import cvxpy as cp

    from hevstudy.convex.build import build

    m = build(problem, on)
    assert m.cvx is not None
    socs = [c for c in m.cvx.constraints if isinstance(c, cp.SOC)]
    try:
        m.cvx.get_problem_data(cp.PIQP)
        accepted, error = True, None
    except cp.error.SolverError as exc:
        accepted, error = False, str(exc).splitlines()[0][:200]
    return {
        "case": "piqp_on_cone_model",
        "n_steps": int(problem.demand.n),
        "soc_constraints": len(socs),
        "soc_cones": int(sum(c.num_cones() for c in socs)),
        "quadratic_constraints": [(q["key"], int(q["T"].shape[0])) for q in m.quads],
        "piqp_accepts": accepted,
        "error": error,
    }


def solve_clarabel(problem, on) -> dict[str, Any]:
    """The cone model by Clarabel with the tool's settings (refined solve only if needed)."""
    import clarabel
    import cvxpy as cp
    import scipy.sparse as sp

    from hevstudy.convex.build import build
    from hevstudy.convex.solve import CANON_BACKEND

    m = build(problem, on)
    assert m.cvx is not None
    data, _chain, inv = m.cvx.get_problem_data(cp.CLARABEL, canon_backend=CANON_BACKEND)
    d = data["dims"]
    cones = [clarabel.ZeroConeT(d.zero), clarabel.NonnegativeConeT(d.nonneg)]
    cones += [clarabel.SecondOrderConeT(k) for k in d.soc]
    P, A = sp.triu(data["P"]).tocsc(), data["A"].tocsc()
    solver_cpu = 0.0
    iterations = 0
    sol = None
    for refine in (False, True):
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_feas, st.static_regularization_constant, st.max_iter = 1e-8, 1e-8, 200
        st.tol_gap_abs = st.tol_gap_rel = 1e-7
        st.iterative_refinement_enable = refine
        t0 = time.process_time()
        sol = clarabel.DefaultSolver(P, data["c"], A, data["b"], cones, st).solve()
        solver_cpu += time.process_time() - t0
        iterations += int(sol.iterations)
        if str(sol.status) == "Solved":
            break
    assert sol is not None
    return {
        "status": str(sol.status),
        "iterations": iterations,
        "rounds": 1,
        "solver_cpu_s": solver_cpu,
        # with the constant cvxpy keeps apart (the fixed sizes' component cost)
        "objective": float(sol.obj_val) + float(inv[-1][cp.settings.OFFSET]),
        "n_vars": int(A.shape[1]),
        "n_eq": int(d.zero),
        "n_ineq": int(A.shape[0] - d.zero),
    }


def solve_osqp_cuts(problem, on) -> dict[str, Any]:
    """The tool's OSQP path: build with cuts, ``_solve_cuts``."""
    from hevstudy.convex.solve import solve_fixed_schedule

    m, status, _ = solve_fixed_schedule(problem, on, solver="osqp", reuse=False)
    assert m.cvx is not None
    return {
        "status": status,
        "iterations": None,
        "rounds": int(m.expr.get("cut_rounds", 0)),
        "solver_cpu_s": None,
        "objective": float(m.cvx.value),
    }


def stage_permutation(A, F, offsets: dict, m) -> tuple[np.ndarray, int]:
    """Column order of cvxpy's QP data by interval, the arrow last (module docstring).

    ``A``, ``F``: the QP's equality and inequality rows (with the cut rows: in the cut model
    the bus balance and the losses appear only in those); ``offsets``: cvxpy's column offset
    of each variable id. Each buffer's energies E_k seed stage k; every other column takes
    the smallest stage of the rows it shares with staged columns (a row: the smallest stage
    of its columns), until all are staged. Columns of a row whose columns span more than two
    consecutive stages go last. Returns (perm, arrow width): the permuted problem's column j
    is cvxpy's perm[j]."""
    import scipy.sparse as sp

    n_x = A.shape[1]
    big = np.iinfo(np.int64).max
    stage = np.full(n_x, big, np.int64)
    for b in m.problem.buffers:
        v = m.vars[f"{b.name}-E"]
        stage[offsets[v.id] + np.arange(v.size)] = np.arange(v.size)
    M = sp.vstack([A, F]).tocsr()
    M.data[:] = 1.0
    Mc = M.tocsc()

    def row_min(col_stage: np.ndarray) -> np.ndarray:
        vals = col_stage[M.indices]
        out = np.full(M.shape[0], big, np.int64)
        nz = np.diff(M.indptr) > 0
        out[nz] = np.minimum.reduceat(vals, M.indptr[:-1][nz])
        return out

    for _ in range(50):
        if not np.any(stage == big):
            break
        rs = row_min(stage)
        vals = rs[Mc.indices]
        col = np.full(n_x, big, np.int64)
        nz = np.diff(Mc.indptr) > 0
        col[nz] = np.minimum.reduceat(vals, Mc.indptr[:-1][nz])
        stage = np.where(stage == big, col, stage)
    arrow = stage == big  # columns in no row with a staged column (none expected)
    s_cols = np.where(arrow, 0, stage)
    lo = row_min(s_cols)
    hi = -row_min(-s_cols)
    wide = np.flatnonzero(hi - lo > 1)
    for r in wide:
        arrow[M.indices[M.indptr[r] : M.indptr[r + 1]]] = True
    key = np.where(arrow, big, stage)
    perm = np.lexsort((np.arange(n_x), key))
    return perm, int(arrow.sum())


def _piqp_solve(data: dict, perm: np.ndarray | None, multistage: bool):
    """One QP by PIQP's sparse interface (columns in ``perm`` order when given); the result
    in cvxpy's column order, as cvxpy's PIQP interface would return it, and its CPU."""
    import piqp
    import scipy.sparse as sp

    P, q, A, b, F, g = (data[k] for k in ("P", "q", "A", "b", "F", "G"))
    x_l, x_u = data.get("lower_bounds"), data.get("upper_bounds")
    if perm is not None:
        P = P[perm][:, perm]
        q, A, F = q[perm], A[:, perm], F[:, perm]
        x_l = None if x_l is None else x_l[perm]
        x_u = None if x_u is None else x_u[perm]
    t0 = time.process_time()
    solver = piqp.SparseSolver()
    for k, v in PIQP_SETTINGS.items():
        setattr(solver.settings, k, v)
    if multistage:
        solver.settings.kkt_solver = piqp.KKTSolver.sparse_multistage
    kwargs: dict[str, Any] = {"P": sp.csc_matrix(P), "c": q, "A": sp.csc_matrix(A), "b": b}
    kwargs.update(G=sp.csc_matrix(F), h_u=g)
    if x_l is not None:
        kwargs["x_l"] = x_l
    if x_u is not None:
        kwargs["x_u"] = x_u
    solver.setup(**kwargs)
    solver.solve()
    cpu = time.process_time() - t0
    r = solver.result
    x = np.asarray(r.x)
    if perm is not None:
        x = np.empty_like(x)
        x[perm] = np.asarray(r.x)
    res = types.SimpleNamespace(x=x, y=np.asarray(r.y), z_u=np.asarray(r.z_u), info=r.info)
    return res, cpu


def _stuffing_inverse(inv: list, n_x: int):
    """cvxpy's matrix-stuffing InverseData (variable offsets) of a QP with ``n_x`` columns."""
    for item in inv:
        if getattr(item, "var_offsets", None) is not None and getattr(item, "x_length", 0) == n_x:
            return item
    raise RuntimeError("no variable offsets of the QP's size in cvxpy's inverse data")


def affine_maps(m, exprs: list, n_eq: int) -> list[tuple[Any, np.ndarray]]:
    """(M, c) per expression, ``expr == M x + c`` in the columns of the cut model's QP data
    (its ``n_eq`` equality rows), read from cvxpy's data of the same program with
    ``expr == 0`` appended: cvxpy keeps the columns (no new variable) and writes the added
    rows last among the equalities as ``M x = -c``. (cvxpy's CoeffExtractor builds a
    tensor of (rows x (columns + 1)) rows: 40 s for one loss on WLTC x 10, measured.)"""
    import cvxpy as cp
    import scipy.sparse as sp

    from hevstudy.convex.solve import CANON_BACKEND

    assert m.cvx is not None
    probe = cp.Problem(m.cvx.objective, [*m.cvx.constraints, *[e == 0 for e in exprs]])
    data, _chain, _inv = probe.get_problem_data(cp.PIQP, canon_backend=CANON_BACKEND)
    A = sp.csr_matrix(data["A"])
    b = np.asarray(data["b"], float)
    out = []
    row = n_eq
    for e in exprs:
        out.append((A[row : row + e.size], -b[row : row + e.size]))
        row += e.size
    if row != A.shape[0]:
        raise RuntimeError("cvxpy did not put the probe rows last")
    return out


def solve_piqp_cuts(problem, on, multistage: bool, max_rounds: int = 60, tol: float = 1e-7):
    """``solve._solve_cuts``'s method with PIQP as the QP solver: the same start (tangents at
    -1, -0.5, -0.25, 0, 0.25, 0.5, 1 times the reference power), a new tangent per loss and
    round at the last solution, the proximal term ``mu/2 ||x - x_prev||^2`` (mu = 1e-2) on
    every variable, the same stop (relative cut violation <= tol, step <= 1e3 tol), at most
    60 rounds.

    Not through cvxpy's Parameters as ``_CutProgram`` is: with a quadratic objective cvxpy
    1.9.4 builds a dense (objective columns x parameter entries) array (coeff_extractor's
    ``extract_quadratic_coeffs``), 4.5 GB at 16 slots on WLTC and 31.8 GiB at 128 (measured),
    beyond memory on the long haul. So the cut model without cuts is canonicalised once
    (its QP data: P0, q0, A, b, F0, g0), each loss's ``T`` and ``P`` are mapped to the same
    columns (``affine_maps``), and each round appends the cut rows ``a P(x) - T(x) <= b`` and
    the proximal term in numpy before handing PIQP the data."""
    import cvxpy as cp
    import scipy.sparse as sp

    from hevstudy.convex.build import build
    from hevstudy.convex.solve import CANON_BACKEND

    m = build(problem, on, quad_mode="cuts")
    assert m.cvx is not None
    data, _chain, inv = m.cvx.get_problem_data(cp.PIQP, canon_backend=CANON_BACKEND)
    n_x = data["P"].shape[0]
    stuffing = _stuffing_inverse(inv, n_x)
    if n_x != sum(v.size for v in m.cvx.variables()):
        raise RuntimeError("cvxpy added columns: the proximal term would differ from the tool's")
    offset = float(inv[-1][cp.settings.OFFSET])
    flat = affine_maps(m, [e for q in m.quads for e in (q["P"], q["T"])], data["A"].shape[0])
    maps = [(flat[2 * k], flat[2 * k + 1]) for k in range(len(m.quads))]
    perm: np.ndarray | None = None
    arrow = 0
    P0 = sp.csc_matrix(data["P"])
    q0 = np.asarray(data["q"], float)
    F0 = sp.csr_matrix(data["F"])
    g0 = np.asarray(data["G"], float)
    mu = 1e-2
    cuts = [[f * q["p_ref"] for f in (-1.0, -0.5, -0.25, 0.0, 0.25, 0.5, 1.0)] for q in m.quads]
    centre = np.zeros(n_x)
    rounds = iterations = 0
    solver_cpu = 0.0
    status = "unknown"
    converged = False
    x = None
    worst = np.inf
    dims: dict[str, int] = {}
    for _ in range(max_rounds):
        rows, rhs = [F0], [g0]
        for q, pts, ((MP, cP), (MT, cT)) in zip(m.quads, cuts, maps):
            c = q["coef"]
            for p in pts:
                a, b = 2 * c * p, c * p**2  # T >= a P - b
                rows.append(sp.diags(a) @ MP - MT)
                rhs.append(b - a * cP + cT)
        round_data = {
            "P": (P0 + mu * sp.identity(n_x, format="csc")).tocsc(),
            "q": q0 - mu * centre,
            "A": data["A"],
            "b": data["b"],
            "F": sp.vstack(rows).tocsc(),
            "G": np.concatenate(rhs),
            "lower_bounds": data.get("lower_bounds"),
            "upper_bounds": data.get("upper_bounds"),
        }
        dims.update(n_vars=n_x, n_eq=int(data["A"].shape[0]), n_ineq=int(round_data["G"].size))
        if multistage and perm is None:  # the structure is the same every round
            perm, arrow = stage_permutation(
                round_data["A"], round_data["F"], stuffing.var_offsets, m
            )
        res, cpu = _piqp_solve(round_data, perm, multistage)
        rounds += 1
        solver_cpu += cpu
        iterations += int(res.info.iter)
        status = res.info.status.name
        if status != "PIQP_SOLVED":
            break
        x = res.x
        worst = 0.0
        for q, pts, ((MP, cP), (MT, cT)) in zip(m.quads, cuts, maps):
            P = MP @ x + cP
            T = MT @ x + cT
            ref = np.maximum(q["coef"] * q["p_ref"] ** 2, 1e-9)
            worst = max(worst, float(np.max((q["coef"] * P * P - T) / ref)))
            pts.append(P.copy())
        step = float(np.max(np.abs(x - centre)))
        centre = x.copy()
        if worst <= tol and step <= 1e3 * tol:
            converged = True
            break
    objective = None
    if x is not None:
        objective = float(0.5 * x @ (P0 @ x) + q0 @ x + offset)
    if multistage:
        dims["arrow_width"] = arrow
    return {
        "status": ("optimal" if converged else "not_converged")
        if status == "PIQP_SOLVED"
        else status,
        "iterations": iterations,
        "rounds": rounds,
        "solver_cpu_s": solver_cpu,
        "objective": objective,
        "last_violation": worst,
        **dims,
    }


def run(case: str, solver: str, problem, on, max_cut_rounds: int = 60) -> dict[str, Any]:
    """One solver on one case, timed in this process."""
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Solution may be inaccurate")
        if solver == "clarabel":
            row = solve_clarabel(problem, on)
        elif solver == "osqp_cuts":
            row = solve_osqp_cuts(problem, on)
        else:
            row = solve_piqp_cuts(
                problem, on, solver == "piqp_multistage_cuts", max_rounds=max_cut_rounds
            )
    row["cpu_s"] = time.process_time() - t_cpu
    row["wall_s"] = time.perf_counter() - t_wall
    return {"case": case, "solver": solver, "n_steps": int(problem.demand.n), **row}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cases", nargs="*", default=DEFAULT_CASES, choices=list(CASES))
    ap.add_argument("--solvers", nargs="*", default=DEFAULT_SOLVERS, choices=SOLVERS)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument(
        "--max-cut-rounds",
        type=int,
        default=60,
        help="cap on the PIQP cut loop's QPs (the tool's OSQP loop: 60); 1 times one QP",
    )
    args = ap.parse_args()
    try:
        import piqp
    except ImportError:
        print(
            json.dumps(
                {"skipped": "piqp is not installed (not a dependency): pip install piqp==0.6.4"}
            )
        )
        return
    sys.path.insert(0, str(ROOT))
    for case in args.cases:
        problem, on = load_case(case)
        line = cone_model_report(problem, on)
        line["piqp_version"] = piqp.__version__
        print(json.dumps(line), flush=True)
        ref: float | None = None
        for r in range(args.rounds):
            for solver in args.solvers:
                row = run(case, solver, problem, on, args.max_cut_rounds)
                row["max_cut_rounds"] = args.max_cut_rounds
                if solver == "clarabel":
                    ref = row["objective"]
                obj = row.get("objective")
                row["objective_rel_diff"] = (
                    None if ref is None or obj is None else (obj - ref) / abs(ref)
                )
                row["round"] = r
                row["load_avg_1min"] = round(os.getloadavg()[0], 2)
                for k in ("cpu_s", "wall_s", "solver_cpu_s"):
                    if row.get(k) is not None:
                        row[k] = round(row[k], 3)
                print(json.dumps(row), flush=True)


if __name__ == "__main__":
    main()
