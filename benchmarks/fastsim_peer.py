"""FASTSim 3.1.0 beside an independent DP of FASTSim's own model (issue 23, item 4).

Runs FASTSim's shipped 2016 Toyota Prius Two on its shipped UDDS and HWFET cycles with its own
hybrid controller (RGWDB, SOC-balanced by FASTSim's iteration), then solves the same vehicle and
the same demand (FASTSim's own trace of the cycle) by a dynamic programme written here in plain
numpy: FASTSim's component curves and equations, no FASTSim controller and no hevstudy code.
One JSON line per case; docs/validation.md ("FASTSim peer (issue 23)") has the table.

FASTSim is an optional extra of hevstudy, never a dependency of the tool, and this script runs in
its own environment:
    python3 -m venv /work/peer-venv && /work/peer-venv/bin/pip install fastsim==3.1.0 numpy
    /work/peer-venv/bin/python benchmarks/fastsim_peer.py [--cycles udds hwfet] [--check]
        [--soc-points 401] [--engine-step-w 250] [--study STUDY.yaml --hevstudy PATH]
``--check`` adds the DP's own checks (brute force on short horizons, finer grids on the whole
cycle). ``--study STUDY --hevstudy PATH`` adds hevstudy's DP and convex on the study that
``hevstudy import fastsim`` writes from the same vehicle (``hevstudy_cases``), e.g.
    .venv/bin/hevstudy import fastsim tests/data/fastsim/2016_TOYOTA_Prius_Two.yaml --out prius.yaml
    /work/peer-venv/bin/python benchmarks/fastsim_peer.py --study prius.yaml \
        --hevstudy .venv/bin/hevstudy

Line fields: case, cycle, method, fuel_j, fuel_l, fuel_l_per_100km, fuel_l_per_100km_soc_corrected,
soc_initial, soc_final, dist_m, wall_s, date, machine, load_avg_1min, and per method its checks.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

try:
    import fastsim
except ImportError:  # an optional extra: say how to get it instead of a traceback
    fastsim = None

VEHICLE = "2016_TOYOTA_Prius_Two.yaml"
CYCLES = {"udds": "udds.csv", "hwfet": "hwfet.csv"}
#: FASTSim 3's gasoline (``simdrivelabel::FuelProperties::default``): 33.7 kWh per US gallon,
#: 0.75 kg/L; FASTSim itself reports fuel as energy (``fc.energy_fuel_joules``)
FUEL_J_PER_US_GAL = 33.7 * 3.6e6
US_GAL_L = 3.785411784
FUEL_J_PER_L = FUEL_J_PER_US_GAL / US_GAL_L  # 32.05 MJ/L
FUEL_KG_PER_L = 0.75  # FASTSim's density: the heating value it implies is 42.73 MJ/kg
#: a cost that marks an infeasible state; finite so that interpolation stays finite
BIG = 1e15


def _need_fastsim() -> None:
    if fastsim is None:
        sys.exit(
            "fastsim_peer.py needs FASTSim 3.1.0, which hevstudy does not depend on: install it "
            "in an environment of its own (python3 -m venv /work/peer-venv && "
            "/work/peer-venv/bin/pip install fastsim==3.1.0 numpy, or pip install '.[peer]') "
            "and run this script with that environment's python"
        )
    if fastsim.__version__ != "3.1.0":
        print(
            f"fastsim_peer.py: FASTSim {fastsim.__version__} found, the figures in "
            "docs/validation.md are for 3.1.0",
            file=sys.stderr,
        )


def _stamp() -> dict:
    return {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}, numpy {np.__version__}, fastsim "
        f"{getattr(fastsim, '__version__', None)}",
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def litres(fuel_j: float) -> float:
    return fuel_j / FUEL_J_PER_L


# ---------------------------------------------------------------------------------------------
# FASTSim's own model, read from the vehicle file
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HevModel:
    """The FASTSim 3.1.0 HEV equations the DP uses, with the vehicle's own numbers.

    Engine (``FuelConverter::solve``): fuel power = P / eta(P / P_max), eta linear in the power
    fraction from ``eff_interp_from_pwr_out``, at least ``pwr_idle_fuel`` when on; output only
    positive; transient limit max(P_init, P_prev + P_max / lag * dt), at most P_max.
    Motor (``ElectricMachine::solve``): motoring electric power = P / eta(P / P_max) from
    ``eff_interp_achieved``; generating: FASTSim 3.1.0 clamps the negative power fraction to 0
    for a table on [0, 1], so every generating power is converted at eta(0) (0.85 for the Prius;
    its trace shows 0.85 at every negative power); |P| <= P_max.
    Battery (``ReversibleEnergyStorage::solve``, constant efficiency): electric power = motor +
    auxiliaries; chemical power = P / eta if P > 0 else P * eta; SOC -= chemical * dt / E;
    min_soc <= SOC <= max_soc (at max_soc the rest of the regeneration goes to the brakes).
    Transmission: in = out / eta if out > 0 else out * eta, constant eta.
    """

    fc_x: np.ndarray
    fc_eta: np.ndarray
    fc_p_max_w: float
    fc_p_init_w: float
    fc_ramp_lag_s: float
    fc_idle_fuel_w: float
    em_x: np.ndarray
    em_eta: np.ndarray
    em_p_max_w: float
    res_eta: float
    res_energy_j: float
    soc_min: float
    soc_max: float
    trans_eta: float

    @classmethod
    def from_vehicle(cls, veh_dict: dict) -> HevModel:
        hev = veh_dict["pt_type"]["HEV"]
        fc, em, res, tr = hev["fc"], hev["em"], hev["res"], hev["transmission"]
        for name, interp in (
            ("fc", fc["eff_interp_from_pwr_out"]),
            ("em", em["eff_interp_achieved"]),
        ):
            if interp["strategy"] != "Linear":
                raise SystemExit(f"only linear {name} efficiency tables are modelled: {interp}")
        fci = fc["eff_interp_from_pwr_out"]["data"]
        emi = em["eff_interp_achieved"]["data"]
        if set(res["eff_interp"]) != {"Constant"}:
            raise SystemExit(f"only a constant battery efficiency is modelled: {res['eff_interp']}")
        tr_eta = tr["eff_interp"]
        if not isinstance(tr_eta, int | float):
            raise SystemExit(f"only a constant transmission efficiency is modelled: {tr_eta}")
        em_x = np.asarray(emi["grid"][0], dtype=float)
        if em_x[0] < 0:
            raise SystemExit("a motor table over [-1, 1] is not modelled here")
        return cls(
            fc_x=np.asarray(fci["grid"][0], dtype=float),
            fc_eta=np.asarray(fci["values"], dtype=float),
            fc_p_max_w=float(fc["pwr_out_max_watts"]),
            fc_p_init_w=float(fc["pwr_out_max_init_watts"]),
            fc_ramp_lag_s=float(fc["pwr_ramp_lag_seconds"]),
            fc_idle_fuel_w=float(fc["pwr_idle_fuel_watts"]),
            em_x=em_x,
            em_eta=np.asarray(emi["values"], dtype=float),
            em_p_max_w=float(em["pwr_out_max_watts"]),
            res_eta=float(res["eff_interp"]["Constant"]),
            res_energy_j=float(res["energy_capacity_joules"]),
            soc_min=float(res["min_soc"]),
            soc_max=float(res["max_soc"]),
            trans_eta=float(tr_eta),
        )

    def fuel_w(self, p_fc: np.ndarray) -> np.ndarray:
        """Fuel power [W] of engine output p_fc [W]; 0 is the engine off."""
        frac = np.clip(p_fc / self.fc_p_max_w, 0.0, 1.0)
        eta = np.interp(frac, self.fc_x, self.fc_eta)
        on = p_fc > 0
        return np.where(on, np.maximum(p_fc / np.where(on, eta, 1.0), self.fc_idle_fuel_w), 0.0)

    def motor_elec_w(self, p_mech: np.ndarray, generating: str = "fastsim") -> np.ndarray:
        """Motor electric input [W] for mechanical output p_mech [W] (negative: generating).

        ``generating="fastsim"``: FASTSim 3.1.0's eta(0) at every generating power;
        ``"table"``: the table read at |P| / P_max in both directions (a sensitivity, for
        comparing with an importer that reads the curve that way).
        """
        frac = np.clip(np.abs(p_mech) / self.em_p_max_w, 0.0, 1.0)
        eta_mot = np.interp(frac, self.em_x, self.em_eta)
        eta_gen = self.em_eta[0] if generating == "fastsim" else eta_mot
        return np.where(p_mech > 0, p_mech / eta_mot, p_mech * eta_gen)

    def chemical_w(self, p_elec: np.ndarray) -> np.ndarray:
        return np.where(p_elec > 0, p_elec / self.res_eta, p_elec * self.res_eta)

    def trans_in_w(self, p_out: np.ndarray) -> np.ndarray:
        return np.where(p_out > 0, p_out / self.trans_eta, p_out * self.trans_eta)


@dataclass(frozen=True)
class Demand:
    """What both FASTSim's controller and the DP must deliver, from FASTSim's own trace."""

    #: tractive power at the wheels [W] (``transmission.pwr_out``), rows 1..N-1 of the trace
    p_trans_out_w: np.ndarray
    #: the auxiliary load [W] (``veh.pwr_aux``), rows 1..N-1
    p_aux_w: np.ndarray
    dt_s: np.ndarray
    dist_m: float


# ---------------------------------------------------------------------------------------------
# FASTSim's controller
# ---------------------------------------------------------------------------------------------


def run_fastsim(cycle: str) -> tuple[dict, HevModel, Demand]:
    """FASTSim's own simulation (its RGWDB hybrid controller, SOC-balanced by its iteration)."""
    veh = fastsim.Vehicle.from_resource(VEHICLE)
    cyc = fastsim.Cycle.from_resource(CYCLES[cycle])
    model = HevModel.from_vehicle(veh.to_dict(data_fmt="yaml"))  # plain lists
    sd = fastsim.SimDrive(veh, cyc)
    t0 = time.perf_counter()
    sd.run()
    wall = time.perf_counter() - t0
    df = sd.to_dataframe()
    hev = "veh.pt_type.HEV."

    def col(name: str) -> np.ndarray:
        return np.asarray(df[name], dtype=float)

    if not bool(np.all(df["veh.history.cyc_met"])):
        raise SystemExit(f"FASTSim missed the {cycle} trace: the demand would not be shared")
    t = col("cyc.time_seconds")
    demand = Demand(
        p_trans_out_w=col(hev + "transmission.history.pwr_out_watts")[1:],
        p_aux_w=col("veh.history.pwr_aux_watts")[1:],
        dt_s=np.diff(t),
        dist_m=float(col("veh.history.dist_meters")[-1]),
    )
    soc = col(hev + "res.history.soc")
    fuel_j = float(col(hev + "fc.history.energy_fuel_joules")[-1])
    p_fc = col(hev + "fc.history.pwr_prop_watts")[1:]
    p_aux_fc = col(hev + "fc.history.pwr_aux_watts")[1:]
    # the model of this script fed FASTSim's own engine powers must give FASTSim's fuel and SOC
    rep = replay(model, demand, p_fc, p_aux_fc, float(soc[0]))
    if abs(rep["fuel_j"] / fuel_j - 1.0) > 1e-9 or np.max(np.abs(rep["soc"] - soc)) > 1e-9:
        # the DP would then solve another model than FASTSim's: say so beside the figures
        print(f"fastsim_peer.py: the replay of FASTSim's {cycle} run differs", file=sys.stderr)
    d = sd.to_dict()["veh"]["pt_type"]["HEV"]
    line = {
        "case": f"prius_{cycle}_fastsim_controller",
        "cycle": cycle,
        "method": "FASTSim 3.1.0 RGWDB controller (SimDrive.run, balance_soc)",
        "fuel_j": round(fuel_j, 1),
        "fuel_l": round(litres(fuel_j), 5),
        "fuel_l_per_100km": round(litres(fuel_j) / (demand.dist_m / 1e5), 4),
        "soc_initial": round(float(soc[0]), 6),
        "soc_final": round(float(soc[-1]), 6),
        "res_chemical_energy_out_j": round(
            float(col(hev + "res.history.energy_out_chemical_joules")[-1]), 1
        ),
        "soc_balance_iterations": d["soc_bal_iters"],
        "fuel_j_per_l": round(FUEL_J_PER_L, 1),
        "fuel_kg_per_l": FUEL_KG_PER_L,
        "engine_on_s": float(np.sum(df[hev + "fc.history.fc_on"])),
        "aux_on_engine_s": float(np.sum(p_aux_fc > 0)),
        "dist_m": round(demand.dist_m, 2),
        "replay_fuel_rel_err": rep["fuel_j"] / fuel_j - 1.0,
        "replay_soc_max_abs_err": float(np.max(np.abs(rep["soc"] - soc))),
        "wall_s": round(wall, 3),
    }
    return line, model, demand


def replay(
    model: HevModel, demand: Demand, p_fc_prop: np.ndarray, p_aux_fc: np.ndarray, soc0: float
) -> dict:
    """Fuel [J] and SOC of given engine powers through this script's model of FASTSim.

    ``p_fc_prop``: the engine's propulsion power, ``p_aux_fc``: the auxiliary power it carries
    (FASTSim's AuxOnResPriority puts the auxiliaries on the engine when the battery may not
    deliver them); the battery carries the rest of the auxiliaries.
    """
    p_in = model.trans_in_w(demand.p_trans_out_w)
    p_em = np.maximum(p_in - p_fc_prop, -model.em_p_max_w)
    chem = model.chemical_w(model.motor_elec_w(p_em) + demand.p_aux_w - p_aux_fc)
    soc = np.concatenate([[soc0], soc0 - np.cumsum(chem * demand.dt_s) / model.res_energy_j])
    fuel = model.fuel_w(p_fc_prop + p_aux_fc) * demand.dt_s
    return {"fuel_j": float(np.sum(fuel)), "soc": soc}


# ---------------------------------------------------------------------------------------------
# The independent DP of FASTSim's model
# ---------------------------------------------------------------------------------------------


def engine_controls(model: HevModel, step_w: float, top_w: float | None = None) -> np.ndarray:
    """Engine output powers [W]: 0 (off) and a grid of ``step_w`` up to P_max."""
    top = model.fc_p_max_w if top_w is None else top_w
    return np.concatenate([[0.0], np.arange(step_w, top + 1e-9, step_w)])


def transitions(
    model: HevModel, demand: Demand, u: np.ndarray, generating: str = "fastsim"
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SOC change, fuel [J] and feasibility of every (step, engine output u) pair.

    The battery has no SOC dependence in this vehicle, so neither depends on the SOC. The
    motor takes what the engine does not give the transmission. The auxiliaries go on the
    battery or, with the engine on, on the engine (FASTSim's two ``aux_cntrl`` variants; the
    engine then makes u - P_aux for the transmission): the one that leaves more charge.
    """
    p_in = model.trans_in_w(demand.p_trans_out_w)[:, None]
    aux = demand.p_aux_w[:, None]
    dt = demand.dt_s[:, None]

    def dsoc_and_ok(p_em: np.ndarray, p_aux_res: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ok = p_em <= model.em_p_max_w
        p_em = np.maximum(p_em, -model.em_p_max_w)  # beyond the motor's limit: friction brakes
        chem = model.chemical_w(model.motor_elec_w(p_em, generating) + p_aux_res)
        return -chem * dt / model.res_energy_j, ok

    d_res, ok_res = dsoc_and_ok(p_in - u[None, :], aux)
    d_fc, ok_fc = dsoc_and_ok(p_in - (u[None, :] - aux), np.zeros_like(aux))
    fc_ok = ok_fc & (u[None, :] > 0) & (u[None, :] >= aux)
    d_fc = np.where(fc_ok, d_fc, -np.inf)
    d_res = np.where(ok_res, d_res, -np.inf)
    dsoc = np.maximum(d_res, d_fc)
    ok = np.isfinite(dsoc)
    fuel = np.broadcast_to(model.fuel_w(u)[None, :] * dt, dsoc.shape)
    return np.where(ok, dsoc, 0.0), np.where(ok, fuel, BIG), ok


def soc_grid(model: HevModel, soc0: float, n: int) -> np.ndarray:
    """About n nodes from min_soc to max_soc, both ends and soc0 (the terminal bound) nodes.

    The ends must be nodes: np.interp holds the end value beyond the last node, so a sliver of
    SOC between min_soc and the lowest node would be charged nothing, and the DP would drain the
    battery through it for free at every step.
    """
    ds = (model.soc_max - model.soc_min) / (n - 1)
    lo = max(1, round((soc0 - model.soc_min) / ds))
    ds = (soc0 - model.soc_min) / lo
    hi = int(np.floor((model.soc_max - soc0) / ds + 1e-9))
    grid = model.soc_min + ds * np.arange(lo + hi + 1)
    return grid if grid[-1] >= model.soc_max - 1e-12 else np.append(grid, model.soc_max)


def dp_solve(
    model: HevModel,
    demand: Demand,
    soc0: float,
    *,
    soc_points: int = 401,
    engine_step_w: float = 250.0,
    generating: str = "fastsim",
    terminal: str = "sustain",
    terminal_j_per_soc: float = 0.0,
    controls_w: np.ndarray | None = None,
) -> dict:
    """Fuel-optimal engine powers over the cycle by backward DP on SOC, then a forward pass.

    State: battery SOC on a grid (linear interpolation of the cost-to-go between nodes); the
    forward pass simulates the exact SOC, so the fuel it reports is that of a feasible control
    sequence of the model. Control: engine output power, 0 (engine off) or a grid of
    ``engine_step_w`` up to P_max, and where the auxiliaries go (``transitions``). FASTSim's
    transient limit of the engine is not a state here (``ramp_violations`` counts the steps of
    the answer that break it; ``lagrangian(..., ramp=True)`` solves with it). Terminal:
    ``"sustain"`` SOC_N >= SOC_0 (SOC_0 a grid node), or ``"linear"`` a cost
    ``terminal_j_per_soc * (SOC_0 - SOC_N)`` (for the brute-force check).
    """
    u = engine_controls(model, engine_step_w) if controls_w is None else np.asarray(controls_w)
    grid = soc_grid(model, soc0, soc_points)
    n_steps = len(demand.dt_s)
    dsoc, stage, _ = transitions(model, demand, u, generating)

    def next_cost(j_next: np.ndarray, s: np.ndarray, k: int) -> np.ndarray:
        s_next = np.minimum(s + dsoc[k], model.soc_max)  # above max_soc: the brakes take it
        c = stage[k] + np.interp(s_next, grid, j_next)
        return np.where(s_next < model.soc_min - 1e-12, BIG, c)

    if terminal == "sustain":
        j = np.where(grid >= soc0 - 1e-12, 0.0, BIG)
    else:
        j = terminal_j_per_soc * (soc0 - grid)
    costs = np.empty((n_steps + 1, grid.size))
    costs[n_steps] = j
    t0 = time.perf_counter()
    for k in range(n_steps - 1, -1, -1):
        j = np.min(next_cost(j, grid[:, None], k), axis=1)
        costs[k] = j
    wall_back = time.perf_counter() - t0
    # forward: the exact SOC, the best control against the interpolated cost-to-go
    s = soc0
    soc = [s]
    chosen = np.empty(n_steps)
    for k in range(n_steps):
        c = next_cost(costs[k + 1], np.array([[s]]), k)[0]
        i = int(np.argmin(c))
        if c[i] >= BIG / 2:
            raise RuntimeError(f"DP: no feasible control at step {k} (SOC {s:.4f})")
        chosen[k] = u[i]
        s = min(s + dsoc[k, i], model.soc_max)
        soc.append(s)
    fuel_j = float(np.sum(model.fuel_w(chosen) * demand.dt_s))
    # the marginal fuel of SOC at the start, from the cost-to-go: to correct a final-SOC surplus
    i0 = int(np.argmin(np.abs(grid - soc0)))
    lam = float((costs[0][i0 - 1] - costs[0][i0 + 1]) / (grid[i0 + 1] - grid[i0 - 1]))
    return {
        "fuel_j": fuel_j,
        "value_j": float(costs[0][i0]),
        "soc": np.asarray(soc),
        "p_fc_w": chosen,
        "j_per_soc": lam,
        "soc_nodes": int(grid.size),
        "controls": int(u.size),
        "backward_wall_s": wall_back,
        "ramp_violations": ramp_violations(model, chosen, demand.dt_s),
    }


def lagrangian(
    model: HevModel,
    demand: Demand,
    soc0: float,
    *,
    engine_step_w: float = 250.0,
    generating: str = "fastsim",
    ramp: bool = False,
) -> dict:
    """A lower bound on the charge-sustaining fuel, and the control sequence that attains it.

    The SOC dynamics enter only through the sum of the SOC changes (no SOC dependence) and the
    SOC bounds: dropping the bounds and pricing the terminal constraint with a multiplier lam,
    min sum(fuel - lam * dsoc) splits per step (``ramp=False``) or is a DP over the engine
    power (``ramp=True``: FASTSim's transient limit u_k <= max(P_init, u_{k-1} + P_max / lag *
    dt), from the engine off at the start). For every lam that value is a lower bound on the
    optimum over the same engine-power grid (weak duality); lam is bisected until the sequence
    sustains the charge, and that sequence, if it keeps within the SOC bounds, is feasible: its
    fuel is an upper bound.
    """
    t0 = time.perf_counter()
    u = engine_controls(model, engine_step_w)
    dsoc, fuel, _ = transitions(model, demand, u, generating)
    rate = model.fc_p_max_w / model.fc_ramp_lag_s
    n_steps = len(demand.dt_s)
    cache: dict[float, np.ndarray] = {}

    def allowed(dt: float) -> np.ndarray:
        """[j_prev, j]: engine power u_j within the limit that u_prev leaves."""
        if dt not in cache:
            lim = np.clip(u + rate * dt, model.fc_p_init_w, model.fc_p_max_w)
            cache[dt] = u[None, :] <= lim[:, None] + 1e-9
        return cache[dt]

    def path(lam: float) -> tuple[float, np.ndarray]:
        c = fuel - lam * dsoc
        if not ramp:
            i = np.argmin(c, axis=1)
            return float(np.sum(c[np.arange(n_steps), i])), i
        lim0 = max(model.fc_p_init_w, min(model.fc_p_max_w, 0.0 + rate * demand.dt_s[0]))
        v = np.where(u <= lim0 + 1e-9, c[0], np.inf)
        back = np.empty((n_steps, u.size), dtype=np.intp)
        for k in range(1, n_steps):
            m = np.where(allowed(float(demand.dt_s[k])), v[:, None], np.inf)
            back[k] = np.argmin(m, axis=0)
            v = m[back[k], np.arange(u.size)] + c[k]
        i = np.empty(n_steps, dtype=np.intp)
        i[-1] = int(np.argmin(v))
        for k in range(n_steps - 1, 0, -1):
            i[k - 1] = back[k, i[k]]
        return float(np.min(v)), i

    lo, hi = 0.0, 3e7  # J of fuel per unit SOC (the DP's is about 7e6 for the Prius)
    best_dual, best_i = -np.inf, None
    for _ in range(30):
        lam = 0.5 * (lo + hi)
        val, i = path(lam)
        total = float(np.sum(dsoc[np.arange(n_steps), i]))
        best_dual = max(best_dual, val)
        if total < 0:
            lo = lam
        else:
            hi, best_i = lam, i
    if best_i is None:
        raise RuntimeError("Lagrangian: no multiplier sustains the charge")
    val, best_i = path(hi)
    best_dual = max(best_dual, val)
    k = np.arange(n_steps)
    soc = soc0 + np.concatenate([[0.0], np.cumsum(dsoc[k, best_i])])
    p_fc = u[best_i]
    return {
        "fuel_j": float(np.sum(fuel[k, best_i])),
        "dual_j": best_dual,
        "soc": soc,
        "p_fc_w": p_fc,
        "j_per_soc": hi,
        "within_soc_bounds": bool(soc.min() >= model.soc_min and soc.max() <= model.soc_max),
        "ramp_violations": ramp_violations(model, p_fc, demand.dt_s),
        "controls": int(u.size),
        "wall_s": time.perf_counter() - t0,
    }


def ramp_violations(model: HevModel, p_fc: np.ndarray, dt_s: np.ndarray) -> int:
    """Steps whose engine power exceeds FASTSim's transient limit given the step before."""
    prev = np.concatenate([[0.0], p_fc[:-1]])
    lim = np.clip(prev + model.fc_p_max_w / model.fc_ramp_lag_s * dt_s, model.fc_p_init_w, None)
    return int(np.sum(p_fc > np.minimum(lim, model.fc_p_max_w) + 1e-6))


def dp_line(cycle: str, name: str, method: str, res: dict, demand: Demand, soc0: float) -> dict:
    s_end = float(res["soc"][-1])
    corrected = res["fuel_j"] - res["j_per_soc"] * (s_end - soc0)
    return {
        "case": f"prius_{cycle}_{name}",
        "cycle": cycle,
        "method": method,
        "fuel_j": round(res["fuel_j"], 1),
        "fuel_l": round(litres(res["fuel_j"]), 5),
        "fuel_l_per_100km": round(litres(res["fuel_j"]) / (demand.dist_m / 1e5), 4),
        "fuel_l_per_100km_soc_corrected": round(litres(corrected) / (demand.dist_m / 1e5), 4),
        "soc_initial": round(soc0, 6),
        "soc_final": round(s_end, 6),
        "soc_range": [round(float(res["soc"].min()), 4), round(float(res["soc"].max()), 4)],
        "dp_value_j": round(res["value_j"], 1),
        "dp_grid": f"{res['soc_nodes']} SOC x {res['controls']} engine powers",
        "fuel_j_per_soc": round(res["j_per_soc"], 1),
        "engine_on_s": float(np.sum(res["p_fc_w"] > 0)),
        "engine_ramp_violations": res["ramp_violations"],
        "dist_m": round(demand.dist_m, 2),
        "wall_s": round(res["backward_wall_s"], 3),
    }


def lagrangian_line(cycle: str, res: dict, demand: Demand, soc0: float) -> dict:
    per_100km = demand.dist_m / 1e5
    return {
        "case": f"prius_{cycle}_independent_ramp_limited",
        "cycle": cycle,
        "method": "optimum with FASTSim's engine transient limit: Lagrangian over the SOC, "
        "DP over the engine power",
        "fuel_j": round(res["fuel_j"], 1),
        "fuel_l": round(litres(res["fuel_j"]), 5),
        "fuel_l_per_100km": round(litres(res["fuel_j"]) / per_100km, 4),
        "lower_bound_l_per_100km": round(litres(res["dual_j"]) / per_100km, 4),
        "gap_to_lower_bound": round(res["fuel_j"] / res["dual_j"] - 1.0, 5),
        "soc_initial": round(soc0, 6),
        "soc_final": round(float(res["soc"][-1]), 6),
        "soc_range": [round(float(res["soc"].min()), 4), round(float(res["soc"].max()), 4)],
        "within_soc_bounds": res["within_soc_bounds"],
        "fuel_j_per_soc": round(res["j_per_soc"], 1),
        "engine_powers": res["controls"],
        "engine_on_s": float(np.sum(res["p_fc_w"] > 0)),
        "engine_ramp_violations": res["ramp_violations"],
        "dist_m": round(demand.dist_m, 2),
        "wall_s": round(res["wall_s"], 3),
    }


# ---------------------------------------------------------------------------------------------
# Checks of the DP
# ---------------------------------------------------------------------------------------------


def brute_force(
    model: HevModel, demand: Demand, soc0: float, controls_w: np.ndarray, lam: float | None
) -> float:
    """min over every control sequence of fuel + lam * (soc0 - SOC_H), exact SOC.

    ``lam=None``: min fuel subject to SOC_H >= soc0 (the DP's charge-sustaining terminal).
    """
    h = len(demand.dt_s)
    u = np.asarray(controls_w, dtype=float)
    dsoc, fuel, ok = transitions(model, demand, u)
    idx = np.indices((u.size,) * h).reshape(h, -1)  # every sequence, one per column
    s = np.full(idx.shape[1], soc0)
    cost = np.zeros(idx.shape[1])
    feasible = np.ones(idx.shape[1], dtype=bool)
    for k in range(h):
        s = np.minimum(s + dsoc[k, idx[k]], model.soc_max)
        cost += fuel[k, idx[k]]
        feasible &= ok[k, idx[k]] & (s >= model.soc_min)
    if lam is None:
        return float(np.min(np.where(feasible & (s >= soc0 - 1e-12), cost, np.inf)))
    return float(np.min(np.where(feasible, cost + lam * (soc0 - s), np.inf)))


def brute_force_lines(cycle: str, model: HevModel, demand: Demand, lam: float) -> list:
    """The DP against brute force on short horizons (8 steps, 5 engine powers, from SOC 0.6)."""
    out = []
    controls = np.array([0.0, 4000.0, 9940.0, 14200.0, 20000.0])
    p_in = model.trans_in_w(demand.p_trans_out_w)
    # windows with driving, braking and standing in them
    starts = [int(np.argmax(p_in > 5000)), int(np.argmax(p_in < -5000)), len(p_in) // 2]
    h = 8
    for k0 in starts:
        sl = slice(k0, k0 + h)
        win = Demand(demand.p_trans_out_w[sl], demand.p_aux_w[sl], demand.dt_s[sl], 0.0)
        for terminal in ("linear", "sustain"):
            weight = lam if terminal == "linear" else None
            bf = brute_force(model, win, 0.6, controls, weight)
            row = {
                "window_start_s": k0,
                "steps": h,
                "terminal": terminal,
                "controls_w": controls.tolist(),
                "brute_force_j": bf,
            }
            for n in (401, 2001):
                r = dp_solve(
                    model, win, 0.6, soc_points=n, controls_w=controls, terminal=terminal,
                    terminal_j_per_soc=lam,
                )  # fmt: skip
                fwd = r["fuel_j"] + (weight or 0.0) * (0.6 - float(r["soc"][-1]))
                row[f"dp_{n}_forward_j"] = fwd
                row[f"dp_{n}_minus_brute_force_j"] = fwd - bf
            out.append({"case": f"prius_{cycle}_dp_check_brute_force", **row, **_stamp()})
    return out


def grid_lines(cycle: str, model: HevModel, demand: Demand, soc0: float) -> list:
    """The DP on a coarser and a finer grid than the default, and a finer lower bound."""
    out = []
    for n, step in ((201, 500.0), (801, 125.0)):
        r = dp_solve(model, demand, soc0, soc_points=n, engine_step_w=step)
        line = dp_line(cycle, f"dp_check_grid_{n}", "independent DP, grid check", r, demand, soc0)
        out.append({**line, **_stamp()})
    # the bound on a finer engine-power grid: what the 250 W grid itself costs
    fine = lagrangian(model, demand, soc0, engine_step_w=50.0)
    out.append(
        {
            "case": f"prius_{cycle}_dp_check_lower_bound_50w",
            "lower_bound_l_per_100km": round(litres(fine["dual_j"]) / (demand.dist_m / 1e5), 4),
            "primal_l_per_100km": round(litres(fine["fuel_j"]) / (demand.dist_m / 1e5), 4),
            "primal_soc_final": round(float(fine["soc"][-1]), 6),
            "within_soc_bounds": fine["within_soc_bounds"],
            **_stamp(),
        }
    )
    return out


# ---------------------------------------------------------------------------------------------
# hevstudy on the imported study: the hook for `hevstudy import fastsim`
# ---------------------------------------------------------------------------------------------


def hevstudy_cases(study_path: Path, hevstudy: str, cycles: list[str]) -> list[dict]:
    """hevstudy's DP and convex results on ``study_path``, a study that ``hevstudy import
    fastsim`` wrote from the same FASTSim vehicle, one line per (cycle, method).

    hevstudy runs in its own environment (``hevstudy``: its console script; FASTSim is not one
    of its dependencies, nor is hevstudy installed beside FASTSim): each case is ``hevstudy run
    STUDY --set cycle.name=CYCLE --set method=METHOD`` into a temporary folder, and the line is
    read from its results.json. The fuel is hevstudy's (its own litres: the imported fuel's
    heating value and density, 33.7 kWh per US gallon as FASTSim's).
    """
    import subprocess
    import tempfile

    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for cycle in cycles:
            for method in ("dp", "convex"):
                out = Path(tmp) / f"{cycle}_{method}"
                t0 = time.perf_counter()
                done = subprocess.run(
                    [
                        hevstudy,
                        "run",
                        str(study_path),
                        "--out",
                        str(out),
                        "-q",
                        "--set",
                        f"cycle.name={cycle}",
                        "--set",
                        f"method={method}",
                    ],
                    capture_output=True,
                    text=True,
                )
                wall = time.perf_counter() - t0
                if done.returncode != 0:
                    sys.exit(f"fastsim_peer.py: hevstudy {method} on {cycle}: {done.stderr[-500:]}")
                rec = json.loads((out / "results.json").read_text())["jobs"][0]
                lines.append(
                    {
                        "case": f"prius_{cycle}_hevstudy_{method}",
                        "cycle": cycle,
                        "method": f"hevstudy {method} on the imported study",
                        "status": rec["status"],
                        "fuel_l_per_100km": round(rec["fuel_l_per_100km"], 4),
                        "soc_initial": round(rec.get("initial_soc_battery", float("nan")), 6),
                        "soc_final": round(rec.get("final_soc_battery", float("nan")), 6),
                        "wall_s": round(wall, 2),
                    }
                )
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", nargs="+", default=list(CYCLES), choices=list(CYCLES))
    ap.add_argument("--soc-points", type=int, default=401)
    ap.add_argument("--engine-step-w", type=float, default=250.0)
    ap.add_argument("--check", action="store_true", help="brute-force and finer-grid checks")
    ap.add_argument("--study", type=Path, help="a study written by `hevstudy import fastsim`")
    ap.add_argument(
        "--hevstudy", default="hevstudy", help="hevstudy's console script (its own environment)"
    )
    args = ap.parse_args()
    _need_fastsim()
    for cycle in args.cycles:
        fs_line, model, demand = run_fastsim(cycle)
        soc0 = fs_line["soc_initial"]
        grid = {"soc_points": args.soc_points, "engine_step_w": args.engine_step_w}
        best = dp_solve(model, demand, soc0, **grid)
        lam = best["j_per_soc"]
        fs_line["fuel_l_per_100km_soc_corrected"] = round(
            litres(fs_line["fuel_j"] - lam * (fs_line["soc_final"] - soc0)) / (demand.dist_m / 1e5),
            4,
        )
        fs_line["fuel_j_per_soc_from_dp"] = round(lam, 1)
        print(json.dumps({**fs_line, **_stamp()}), flush=True)
        per_100km = demand.dist_m / 1e5
        bound = lagrangian(model, demand, soc0, engine_step_w=args.engine_step_w)
        line = dp_line(
            cycle, "independent_dp", "independent DP of FASTSim's model", best, demand, soc0
        )
        line["lower_bound_l_per_100km"] = round(litres(bound["dual_j"]) / per_100km, 4)
        line["gap_to_lower_bound"] = round(best["fuel_j"] / bound["dual_j"] - 1.0, 5)
        lines = [line]
        ramp = lagrangian(model, demand, soc0, engine_step_w=args.engine_step_w, ramp=True)
        lines.append(lagrangian_line(cycle, ramp, demand, soc0))
        table = dp_solve(model, demand, soc0, generating="table", **grid)
        lines.append(
            dp_line(
                cycle,
                "independent_dp_em_table_both_ways",
                "independent DP, motor table read for generating too (not FASTSim 3.1.0)",
                table,
                demand,
                soc0,
            )
        )
        for line in lines:
            line["gap_to_fastsim_controller"] = round(
                line["fuel_l_per_100km"] / fs_line["fuel_l_per_100km"] - 1.0, 5
            )
            print(json.dumps({**line, **_stamp()}), flush=True)
        if args.check:
            checks = brute_force_lines(cycle, model, demand, lam)
            for line in checks + grid_lines(cycle, model, demand, soc0):
                print(json.dumps(line), flush=True)
    if args.study is not None:
        for line in hevstudy_cases(args.study, args.hevstudy, args.cycles):
            print(json.dumps({**line, **_stamp()}), flush=True)


if __name__ == "__main__":
    main()
