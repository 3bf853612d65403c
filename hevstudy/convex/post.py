"""Read a solved model back: sizes, costs, trajectories, relaxation slack, exact re-evaluation."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hevstudy.convex.build import J_PER_KWH, KW, Model, loss_energy_weight
from hevstudy.physics.buffers import (
    cell_current_a,
    charge_from_cell_energy,
    dissipation_w,
    replay_constant_power,
)
from hevstudy.physics.losses import quadratic_loss
from hevstudy.powertrain.problem import Buffer


def _val(x: Any) -> Any:
    if hasattr(x, "value"):
        v = x.value
        return np.asarray(v, dtype=float) if np.ndim(v) else float(v)
    return np.asarray(x, dtype=float) if np.ndim(x) else float(x)


def _rel(gap: np.ndarray, scale: float) -> float:
    return float(np.max(np.abs(gap)) / max(scale, 1e-9)) if gap.size else 0.0


def simulate_buffer(
    b,
    scale: float,
    p_net_kw: np.ndarray,
    e0_kwh: float,
    dt_s: np.ndarray,
    theta: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate a buffer exactly (eq. 11, 18) given its net terminal power from storage.

    ``p_net_kw = P_s - P_d`` per interval [kW]; returns (E [kWh] at the N + 1 samples,
    P_s [kW] per interval). The loss uses the energy where the convex model evaluates it: the
    start of each interval, or ``E_k + theta_k (E_k+1 - E_k)`` (``build.loss_energy_weight``,
    merged standstill steps), found by fixed-point iteration. A sequential integration: the
    post-processing, not the model build.
    """
    n = p_net_kw.size
    E = np.empty(n + 1)
    Ps = np.empty(n)
    E[0] = e0_kwh
    inv_c = 0.0 if math.isinf(b.cell_capacitance_f) else 1.0 / b.cell_capacitance_f
    R = b.cell_resistance_ohm
    base = scale * b.n_cells * b.cell_u0_v**2

    def internal(e_kwh: float, pt: float) -> float:  # scalar internal_from_terminal_power
        d = base + 2.0 * e_kwh * J_PER_KWH * inv_c
        disc = 1.0 - 4.0 * R * pt / d if R > 0 else 1.0
        return 2.0 * pt / (1.0 + math.sqrt(disc)) if disc >= 0 else float("nan")

    for k in range(n):
        pt = p_net_kw[k] * KW
        ps = internal(E[k], pt)
        w = 0.0 if theta is None else float(theta[k])
        if w > 0.0 and inv_c > 0.0:
            for _ in range(MIDPOINT_ITERATIONS):
                ps = internal(E[k] - w * dt_s[k] / 3600.0 * ps / KW, pt)
        Ps[k] = ps / KW
        E[k + 1] = E[k] - dt_s[k] / 3600.0 * Ps[k]
    return E, Ps


#: fixed-point iterations for the mid-point energy of a step (a merged one, or one whose OCV
#: moves, ``build.loss_energy_weight``): each gains about the loss's share of the power times
#: the OCV's relative move over the step (a supercapacitor at 400 A: ~0.07 x 0.15 = 1e-2; a
#: merged step of minutes below that), so 8 are far below 1e-12
MIDPOINT_ITERATIONS = 8


@dataclass(frozen=True)
class BufferTrace:
    """One buffer of a solved model: energy and SOC at the n + 1 samples, powers on the n
    intervals."""

    E_kwh: np.ndarray  # stored energy [kWh]
    soc: np.ndarray  # state of charge [-]
    P_s_kw: np.ndarray  # internal power, positive discharging [kW]
    P_grid_kw: np.ndarray  # grid power into this buffer's port [kW]
    window_kwh: float  # usable energy at the solved size [kWh]
    final_soc: float
    initial_soc: float
    soc_min_used: float
    soc_max_used: float


@dataclass(frozen=True)
class Costs:
    """Costs of a solved model [EUR/100 km]."""

    operational: float  # fuel + electricity
    component: float  # sizes, annualised
    total: float
    fuel: float
    electricity: float


@dataclass(frozen=True)
class EnergyBalance:
    """Energy-balance errors of the exact re-simulation against the solution [-]."""

    buffer_state_rel_error: float  # buffer energy drift over its throughput (or window)
    bus_rel_error: float  # bus supply minus exact motor demand over that demand
    buffer_state_error_over_window: float  # buffer energy drift over its window

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Postprocessed:
    """Everything a ``Solution`` needs from a solved model (plain floats and arrays)."""

    scales: dict[str, float]  # size scale of each component [-]
    trajectories: dict[str, np.ndarray]  # per-interval signals [kW, -, kWh], keyed as Solution's
    buffers: dict[str, BufferTrace]
    slack: dict[str, float]  # relaxation slack of each loss, relative [-]
    energy_balance: EnergyBalance
    costs: Costs
    component_costs: dict[str, float]  # per component [EUR/100 km]
    mass_kg: float  # vehicle mass at the solved sizes [kg]
    fuel_kwh: float  # fuel energy over the cycle [kWh]
    plug_kwh: float  # energy from the plug over the cycle [kWh]
    fuel_l_per_100km: float
    electricity_kwh_per_100km: float
    brake_energy_kwh: float  # friction-brake energy over the cycle [kWh]

    @property
    def max_relative_slack(self) -> float:
        return max(self.slack.values()) if self.slack else 0.0

    @property
    def energy_balance_rel_error(self) -> float:
        eb = self.energy_balance
        return max(eb.buffer_state_rel_error, eb.bus_rel_error)


def postprocess(m: Model) -> Postprocessed:
    """Read a solved model back: exact losses and re-simulation at the solved powers, costs."""
    p = m.problem
    n = p.demand.n
    scales = {k: _val(v) for k, v in m.expr["scales"].items()}
    traj, motor_slack, P_in, P_Ge = _drivetrain(m, scales)
    slack = {"motor": motor_slack}
    fuel_kwh = _fuel_kwh(m, scales, P_Ge, traj)
    supply_exact = P_Ge.copy()
    if "charger-P_bus" in m.expr:
        traj["P_grid_to_bus_kw"] = _val(m.expr["charger-P_bus"]) * np.ones(n)
        supply_exact = supply_exact + traj["P_grid_to_bus_kw"]
    buffers, supply_exact, buf_err, window_err = _buffer_traces(
        m, scales, traj, slack, supply_exact
    )
    bus_err = _bus_rel_error(m, scales["motor"], P_in, supply_exact)
    plug_kwh = 0.0
    if "charger-P_plug" in m.expr:
        plug = _val(m.expr["charger-P_plug"]) * np.ones(n)
        traj["P_charger_plug_kw"] = plug
        plug_kwh = float(m.dt_h @ plug)
    costs, comp, fuel_l = _costs(m, fuel_kwh, plug_kwh)
    return Postprocessed(
        scales=scales,
        trajectories=traj,
        buffers=buffers,
        slack=slack,
        energy_balance=EnergyBalance(
            buffer_state_rel_error=buf_err,
            bus_rel_error=bus_err,
            buffer_state_error_over_window=window_err,
        ),
        costs=costs,
        component_costs=comp,
        mass_kg=_val(m.expr["vehicle-mass_kg"]),
        fuel_kwh=fuel_kwh,
        plug_kwh=plug_kwh,
        fuel_l_per_100km=fuel_l * m.per_100km,
        electricity_kwh_per_100km=plug_kwh * m.per_100km,
        brake_energy_kwh=float(m.dt_h @ traj["P_brake_kw"]),
    )


def _drivetrain(
    m: Model, scales: dict[str, float]
) -> tuple[dict[str, np.ndarray], float, np.ndarray, np.ndarray]:
    """(trajectories of the wheel, final drive and motor [kW], the motor loss slack [-],
    final-drive input [kW], engine-generator electric power [kW])."""
    p = m.problem
    d = p.demand
    n = d.n
    demand = _val(m.expr["vehicle-demand_kw"]) * np.ones(n)
    P_in = _val(m.expr["drive-P_in"]) * np.ones(n)
    P_Mm = _val(m.expr["motor-P_Mm"]) * np.ones(n)
    L_M = _val(m.expr["motor-loss"]) * np.ones(n)
    P_Me = _val(m.expr["motor-P_Me"]) * np.ones(n)
    P_Ge = _val(m.expr["engine-P_Ge"]) if p.engine is not None else np.zeros(n)
    eta = p.final_drive_efficiency
    # the wheel power from the final-drive input, exactly (the gear loss is not relaxed)
    P_T2 = np.where(P_in >= 0, eta * P_in, P_in / eta)
    L_T = P_in - P_T2

    # exact losses at the solved powers
    sM = scales["motor"]
    fM = motor_loss_exact_kw(m, P_Mm, sM)
    motor_slack = _rel(L_M - fM, p.motor.rated_power_w / KW * sM)
    traj: dict[str, np.ndarray] = {
        "time_s": d.time_s.copy(),
        "speed_mps": d.speed_mps.copy(),
        "P_wheel_demand_kw": demand * np.ones(n),
        "P_wheel_kw": P_T2,
        "P_brake_kw": np.maximum(P_T2 - demand, 0.0),
        "P_final_drive_loss_kw": L_T,
        "P_motor_mech_kw": P_Mm,
        "P_motor_loss_kw": L_M,
        "P_motor_elec_kw": P_Me,
    }
    return traj, motor_slack, P_in, P_Ge


def _fuel_kwh(
    m: Model, scales: dict[str, float], P_Ge: np.ndarray, traj: dict[str, np.ndarray]
) -> float:
    """Fuel energy over the cycle [kWh] at the exact engine loss; adds the engine's
    trajectories to ``traj``."""
    p = m.problem
    n = p.demand.n
    eng = p.engine
    if eng is not None:
        sG = scales["engine"]
        on = m.engine_on
        fuel_kw = np.where(
            on,
            P_Ge
            + quadratic_loss(P_Ge * KW, eng.loss_a0_w, eng.loss_a1, eng.loss_a2_per_w, scale=sG)
            / KW,
            0.0,
        )
        traj["engine_on"] = on.astype(float)
        traj["P_engine_elec_kw"] = P_Ge
        traj["P_fuel_kw"] = fuel_kw
        return float(m.dt_h @ fuel_kw)
    if p.cvt is not None:  # the engine's own map at the solved speeds (convex/cvt.py)
        from hevstudy.convex.cvt import cvt_fuel_kwh

        return cvt_fuel_kwh(m, scales, traj)
    if p.combustion is not None:
        ce = p.combustion
        sE = scales["combustion"]
        on = m.engine_on
        P_Em = _val(m.expr["combustion-P_Em"]) * np.ones(n)
        fuel_kw = np.where(
            on,
            (ce.fuel_c0_w * sE + ce.fuel_c1 * P_Em * KW + ce.fuel_c2_per_w * (P_Em * KW) ** 2 / sE)
            / KW,
            0.0,
        )
        traj["engine_on"] = on.astype(float)
        # the shaft speed the fuel is priced at: the gear's, idle where the clutch slips (the
        # crank then gives P_engine_mech_kw x shaft / gearbox-input speed, docs/results.md), as
        # the CVT and power-split records write it; 0 while off
        traj["engine_speed_rpm"] = np.where(on, ce.speed_rad_s * 60.0 / (2.0 * np.pi), 0.0)
        traj["P_engine_mech_kw"] = P_Em
        traj["P_fuel_kw"] = fuel_kw
        return float(m.dt_h @ fuel_kw)
    return 0.0


def _buffer_traces(
    m: Model,
    scales: dict[str, float],
    traj: dict[str, np.ndarray],
    slack: dict[str, float],
    supply_exact: np.ndarray,
) -> tuple[dict[str, BufferTrace], np.ndarray, float, float]:
    """(each buffer's trace, the bus supply with the buffers' exact re-simulated terminal power
    added [kW], the largest buffer drift over its throughput or window [-], over its window
    [-]); adds the buffers' trajectories to ``traj`` and their loss slack to ``slack``."""
    p = m.problem
    d = p.demand
    n = d.n
    buf_err = 0.0
    window_err = 0.0
    buffers: dict[str, BufferTrace] = {}
    for b in p.buffers:
        nm = b.name
        theta = loss_energy_weight(p, b)
        sB = scales[nm]
        E = _val(m.vars[f"{nm}-E"]) * (m.expr[f"{nm}-e_unit_j"] / J_PER_KWH)  # [kWh]
        Ps = _val(m.expr[f"{nm}-P_s"])
        L = _val(m.vars[f"{nm}-loss"])
        Pg = _val(m.expr[f"{nm}-P_grid"]) * np.ones(n)
        kw = dict(
            scale=sB,
            n_cells=b.n_cells,
            u0_v=b.cell_u0_v,
            capacitance_f=b.cell_capacitance_f,
            resistance_ohm=b.cell_resistance_ohm,
        )
        E_at = E[:-1] if theta is None else E[:-1] + theta * np.diff(E)  # as the model
        fB = dissipation_w(Ps * KW, E_at * J_PER_KWH, **kw) / KW
        slack[nm] = _rel(L - fB, max(float(np.max(np.abs(Ps))), 1e-3))
        # exact re-simulation from the solved net terminal power P_s - L
        E_sim, Ps_sim = simulate_buffer(b, sB, Ps - L, float(E[0]), d.dt_s, theta)
        # drift of the exact re-simulation relative to the energy that passed through the
        # buffer (sum |P_s| dt), or its window if that is larger: an energy-balance error
        window = sB * b.n_cells * (b.cell_energy_max_j - b.cell_energy_min_j) / J_PER_KWH
        throughput = float(np.sum(np.abs(Ps) * d.dt_s)) / 3600.0
        drift = float(np.nanmax(np.abs(E_sim - E)))
        buf_err = max(buf_err, drift / max(window, throughput))
        window_err = max(window_err, drift / window)
        E_sim_at = E_sim[:-1] if theta is None else E_sim[:-1] + theta * np.diff(E_sim)
        fB_sim = dissipation_w(Ps_sim * KW, E_sim_at * J_PER_KWH, **kw) / KW
        supply_exact = supply_exact + Ps_sim - fB_sim + Pg
        soc = _soc_of_energy(b, sB * b.n_cells, E)
        traj[f"E_{nm}_kwh"] = E[:-1]
        traj[f"soc_{nm}"] = soc[:-1]
        traj[f"P_{nm}_internal_kw"] = Ps
        traj[f"P_{nm}_loss_kw"] = L
        traj[f"P_{nm}_grid_kw"] = Pg
        traj[f"P_{nm}_terminal_kw"] = Ps - L + Pg
        buffers[nm] = BufferTrace(
            E_kwh=E,
            soc=soc,
            P_s_kw=Ps,
            P_grid_kw=Pg,
            window_kwh=window,
            final_soc=float(soc[-1]),
            initial_soc=float(soc[0]),
            soc_min_used=float(np.min(soc)),
            soc_max_used=float(np.max(soc)),
        )
    return buffers, supply_exact, buf_err, window_err


def _bus_rel_error(m: Model, sM: float, P_in: np.ndarray, supply_exact: np.ndarray) -> float:
    """Energy mismatch on the electric bus [-]: the exact supply against the motor's exact
    electrical demand from the solved wheel power (plus inertia and auxiliaries), over that
    demand."""
    p = m.problem
    d = p.demand
    mot = p.motor
    inertia = mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * sM
    P_Mm_exact = P_in.copy()
    if p.combustion is not None:
        P_Mm_exact = P_Mm_exact - _val(m.expr["combustion-P_Em"]) * np.ones(d.n)
    P_Me_exact = (
        P_Mm_exact
        + motor_loss_exact_kw(m, P_Mm_exact, sM)
        + mot.kinetic_rate_rad2_s3 * inertia / KW
        + p.auxiliary_power_w / KW
    )
    return float(np.sum(d.dt_s * np.abs(supply_exact - P_Me_exact))) / max(
        float(np.sum(d.dt_s * np.abs(P_Me_exact))), 1e-9
    )


def _costs(m: Model, fuel_kwh: float, plug_kwh: float) -> tuple[Costs, dict[str, float], float]:
    """(costs [EUR/100 km], cost of each component [EUR/100 km], fuel over the cycle [L])."""
    p = m.problem
    per100 = m.per_100km
    eco = p.economy
    fuel_l = fuel_kwh * J_PER_KWH / eco.fuel_energy_j_per_l
    fuel_eur = fuel_l * eco.fuel_eur_per_l
    elec_eur = plug_kwh * eco.electricity_eur_per_kwh
    comp = {}
    for name in ["motor", "engine", "combustion", "charger"] + [b.name for b in p.buffers]:
        key = f"{name}-cost_per_100km"
        if key in m.expr:
            comp[name] = _val(m.expr[key])
    op = (fuel_eur + elec_eur) * per100
    comp_total = float(sum(comp.values()))
    costs = Costs(
        operational=op,
        component=comp_total,
        total=op + comp_total,
        fuel=fuel_eur * per100,
        electricity=elec_eur * per100,
    )
    return costs, comp, fuel_l


#: A solved job is ``optimal`` only if the forward simulation of its powers agrees with the
#: solution within these bounds (else its status is ``inexact``), each relative to the size of
#: the quantity: ``power_balance`` the largest bus or wheel power mismatch over the peak
#: electric power the motor draws; ``limit`` the largest excess over any component limit over
#: that limit; ``soc`` the largest SOC difference between the forward simulation and the
#: solution [-] (0.001 = 0.1 SOC points). Measured (power balance / limit / SOC drift):
#: configs/phev_parallel.yaml 1.2e-4 / 2.2e-4 / 2.0e-5 (its motor relaxation slack is 1.2e-4),
#: configs/city_bus_buffers.yaml 2.7e-9 / 1.4e-7 / 6.5e-7 (seven short charges) and
#: 2.6e-8 / 7.2e-6 / 8.3e-6 (one long charge), the PHEV car on NEDC without charging
#: (tests/test_review_fixes.py) 6.8e-4 / 6.1e-4 / 1.3e-5: the bounds sit above what Clarabel's
#: 1e-7 gap leaves on these, and far below a hidden waste (the 5 kW of
#: tests/test_convex_honest.py).
FORWARD_TOLERANCES = {"power_balance": 1e-3, "limit": 1e-3, "soc": 1e-3}


def motor_loss_exact_kw(m: Model, p_mech_kw: np.ndarray, scale: float) -> np.ndarray:
    """The unrelaxed motor loss at mechanical power ``p_mech_kw`` [kW], as the model defines it.

    Where the machine can turn (``build.motor_active``) the perspective quadratic (eq. 7, 45);
    where it cannot (standstill with no engine driving it) the loss the model charges there
    (``build.define_motor_loss``'s standstill rows). One place, so that the re-evaluation and
    the forward simulation follow the model's definition.
    """
    mot = m.problem.motor
    full = (
        quadratic_loss(
            p_mech_kw * KW,
            mot.loss_a0_w,
            mot.loss_a1,
            mot.loss_a2_per_w,
            scale=scale,
            **mot.generating_kw(),
        )
        / KW
    )
    act = np.zeros(m.problem.demand.n, bool)
    act[np.asarray(m.expr.get("motor-active", np.arange(m.problem.demand.n)), int)] = True
    rest = np.broadcast_to(mot.loss_a0_w / KW, full.shape) * scale
    return np.where(act, full, rest)


def _excess(value: np.ndarray, lo: Any, hi: Any, ref: Any) -> tuple[float, int]:
    """Largest relative excess of ``value`` outside [lo, hi] (ref: the size of the limit)."""
    v = np.asarray(value, float)
    over = np.maximum(v - hi, 0.0) + np.maximum(lo - v, 0.0)
    rel = over / np.maximum(np.abs(np.broadcast_to(ref, v.shape)), 1e-9)
    rel = np.where(np.isnan(v), np.inf, rel)
    if rel.size == 0:
        return 0.0, -1
    k = int(np.argmax(rel))
    return float(rel[k]), k


def _excess_pair(hi_v: np.ndarray, lo_v: np.ndarray, lo: float, hi: float) -> tuple[float, int]:
    """Largest relative excess of a per-step range [``lo_v``, ``hi_v``] outside [lo, hi]."""
    ref = max(abs(hi), abs(lo))
    a, ka = _excess(hi_v, -np.inf, hi, ref)
    b, kb = _excess(lo_v, lo, np.inf, ref)
    return (a, ka) if a >= b else (b, kb)


def exact_replay(
    b: Buffer, cells: float, p_net_kw: np.ndarray, e0_kwh: float, dt_s: np.ndarray
) -> dict[str, Any]:
    """Buffer ``b`` (``cells`` cells) replayed from ``e0_kwh`` at the net terminal power
    ``p_net_kw`` [kW] held constant over each step of ``dt_s`` through the exact cell
    (``physics.buffers.replay_constant_power``): ``soc`` at the n + 1 samples [-], the
    largest and smallest current per step [A], and ``figures`` for the record (the extreme
    currents [A], the lowest, highest and final SOC [-]; NaN from a step the cell cannot
    deliver)."""
    q0 = float(
        charge_from_cell_energy(e0_kwh * J_PER_KWH / cells, b.cell_u0_v, b.cell_capacitance_f)
    )
    rp = replay_constant_power(
        q0,
        np.asarray(p_net_kw, float) * KW / cells,
        dt_s,
        u0_v=b.cell_u0_v,
        capacitance_f=b.cell_capacitance_f,
        resistance_ohm=b.cell_resistance_ohm,
    )
    soc = rp["charge_c"] / b.cell_charge_max_c
    done = bool(np.all(np.isfinite(soc)))

    def pick(f, a: np.ndarray) -> float | None:
        return float(f(a)) if done and a.size else None

    return {
        "soc": soc,
        "current_max_a": rp["current_max_a"],
        "current_min_a": rp["current_min_a"],
        "figures": {
            "max_current_a": pick(np.max, rp["current_max_a"]),
            "min_current_a": pick(np.min, rp["current_min_a"]),
            "soc_min": pick(np.min, soc),
            "soc_max": pick(np.max, soc),
            "final_soc": pick(lambda a: a[-1], soc),
            "delivered": done,
        },
    }


def _soc_of_energy(b: Buffer, cells: float, e_kwh: np.ndarray) -> np.ndarray:
    """State of charge [-] of buffer ``b`` (``cells`` cells at its scale) holding ``e_kwh`` [kWh]."""
    q_c = charge_from_cell_energy(e_kwh * J_PER_KWH / cells, b.cell_u0_v, b.cell_capacitance_f)
    return q_c / b.cell_charge_max_c


def forward_simulation(m: Model, res: Postprocessed) -> dict[str, Any]:
    """Drive the cycle forward through the unrelaxed component models with the solved powers.

    From the cycle's wheel demand at the solved mass and the solution's decisions (final-drive
    input, engine power, grid power, each buffer's terminal power), every component is
    evaluated exactly: the final drive's loss, the motor's loss (``motor_loss_exact_kw``), the
    buffers' internal power from their terminal power (eq. 10, 18) and their energy by
    integration (eq. 11). The first buffer closes the electric bus (a DC bus is held by its
    battery): it takes whatever the others do not supply, so every relaxation slack shows up
    as SOC drift; only a surplus while the motor regenerates goes to the friction brake (less
    regeneration). Returns:

    - ``max_power_balance_error_kw``: the largest per-interval mismatch of the bus balance at
      the solved powers (supply minus motor, inertia and auxiliary demand) or of the wheel
      balance (demand not delivered) [kW]; ``power_balance_rel_error`` over the peak electric
      power of the motor [-];
    - ``max_limit_violation``: the largest relative excess over a limit (machine powers at
      their speed and size, engine on/off, grid power, cell current, SOC window, final SOC
      >= initial when ``soc_initial`` is set), ``worst_limit`` what and when;
    - ``soc_drift`` per buffer: the largest |SOC forward - SOC solved| [-], and
      ``final_soc_drift`` at the end of the cycle;
    - ``exact_replay``: the same net terminal powers held constant over each step through the
      exact cell (``exact_replay``, none of the model's conventions of where in a step the
      energy is taken): per buffer its extreme currents [A], the steps over its current limit
      by more than the limit tolerance and its lowest, highest and final SOC [-]; its own ``max_limit_violation``,
      ``worst_limit`` and ``ok`` (cell current, SOC window, final SOC, at the limit tolerance).
      It does not decide ``ok`` (the model's own agreement, which sets the status): where it
      fails, the record carries a warning (``exact_replay_warning``);
    - ``ok``: every figure within ``FORWARD_TOLERANCES``.
    """
    p = m.problem
    d = p.demand
    n = d.n
    t = d.time_s
    sc = res.scales
    sM = sc["motor"]
    mot = p.motor
    mass = float(res.mass_kg)
    demand_kw = d.wheel_power_w(mass) / KW
    P_in = _val(m.expr["drive-P_in"]) * np.ones(n)
    eta = p.final_drive_efficiency
    wheel = np.where(P_in >= 0, eta * P_in, P_in / eta)
    # the wheel gets at least what the cycle asks (more is friction braking)
    wheel_short = np.maximum(demand_kw - wheel, 0.0)
    P_Em = (
        (_val(m.expr["combustion-P_Em"]) * np.ones(n)) if p.combustion is not None else np.zeros(n)
    )
    P_Mm = P_in - P_Em
    inertia = mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * sM
    required = (
        P_Mm
        + motor_loss_exact_kw(m, P_Mm, sM)
        + mot.kinetic_rate_rad2_s3 * inertia / KW
        + np.broadcast_to(np.asarray(p.auxiliary_power_w, float), (n,)) / KW
    )
    P_Ge = _val(m.expr["engine-P_Ge"]) * np.ones(n) if p.engine is not None else np.zeros(n)
    supply = P_Ge.copy()
    grid_bus = np.zeros(n)
    if "charger-P_bus" in m.expr:
        grid_bus = _val(m.expr["charger-P_bus"]) * np.ones(n)
        supply = supply + grid_bus
    terminal = {}
    grids = {}
    for b in p.buffers:
        Ps = _val(m.expr[f"{b.name}-P_s"])
        L = _val(m.vars[f"{b.name}-loss"])
        grids[b.name] = _val(m.expr[f"{b.name}-P_grid"]) * np.ones(n)
        terminal[b.name] = Ps - L  # from storage to the bus, grid power excluded
        supply = supply + terminal[b.name] + grids[b.name]
    residual = supply - required
    # surplus at the solved powers while the motor regenerates is braked by friction instead
    # (a controller regenerates that much less); anything else goes to the first buffer
    regen = np.where(P_Mm < 0, np.maximum(-(P_Mm + motor_loss_exact_kw(m, P_Mm, sM)), 0.0), 0.0)
    to_buffer = residual - np.clip(residual, 0.0, regen)
    peak = max(float(np.max(np.abs(required))), 1.0)
    mismatch = np.maximum(np.abs(residual), wheel_short)
    kb = int(np.argmax(mismatch)) if n else 0
    out: dict[str, Any] = {
        "max_power_balance_error_kw": float(mismatch[kb]) if n else 0.0,
        "power_balance_rel_error": float(mismatch[kb]) / peak if n else 0.0,
        "power_balance_worst_t_s": float(t[kb]) if n else None,
    }

    limits: list[tuple[float, int, str]] = []  # (relative excess, interval, what)
    act = np.zeros(n, bool)
    act[np.asarray(m.expr.get("motor-active", []), int)] = True
    hi = np.where(act, mot.power_max_w * sM / KW, 0.0)
    lo = np.where(act, mot.power_min_w * sM / KW, 0.0)
    limits.append((*_excess(P_Mm, lo, hi, mot.rated_power_w * sM / KW), "motor power"))
    on = m.engine_on
    if p.engine is not None:
        e = p.engine
        s = sc["engine"]
        limits.append(
            (
                *_excess(
                    P_Ge,
                    np.where(on, e.power_min_w * s / KW, 0.0),
                    np.where(on, e.power_max_w * s / KW, 0.0),
                    e.power_max_w * s / KW,
                ),
                "engine-generator power",
            )
        )
    if p.combustion is not None:
        c = p.combustion
        s = sc["combustion"]
        cap = np.where(on, c.power_max_w * s / KW, 0.0)
        # behind a CVT the limit is on the crank power (the CVT input adds the flywheel's)
        P_eng = _val(m.expr["combustion-P_crank"]) * np.ones(n) if p.cvt is not None else P_Em
        limits.append((*_excess(P_eng, 0.0, cap, c.rated_power_w * s / KW), "engine power"))
    if p.charger is not None:
        ch = p.charger
        s = sc["charger"]
        total = grid_bus + sum(grids.values(), np.zeros(n))
        avail = np.asarray(ch.available, bool)
        limits.append(
            (
                *_excess(
                    total,
                    np.where(avail, ch.power_min_w * s / KW, 0.0),
                    np.where(avail, ch.power_max_w * s / KW, 0.0),
                    max(ch.power_max_w, 1.0) * s / KW,
                ),
                "charger power",
            )
        )
    drift: dict[str, float] = {}
    final_drift: dict[str, float] = {}
    replay: dict[str, dict[str, Any]] = {}
    replay_limits: list[tuple[float, int, str]] = []  # (relative excess, interval, what)
    for i, b in enumerate(p.buffers):
        nm = b.name
        theta = loss_energy_weight(p, b)
        sB = sc[nm]
        cells = sB * b.n_cells
        E_sol = res.buffers[nm].E_kwh
        p_net = terminal[nm] - (to_buffer if i == 0 else 0.0)  # the first buffer closes the bus
        E_fw, Ps_fw = simulate_buffer(b, sB, p_net, float(E_sol[0]), d.dt_s, theta)
        soc_fw = _soc_of_energy(b, cells, E_fw)
        soc_sol = res.buffers[nm].soc
        gap = np.abs(soc_fw - soc_sol)
        drift[nm] = float(np.nanmax(gap)) if np.all(np.isfinite(gap)) else float("inf")
        final_drift[nm] = float(soc_fw[-1] - soc_sol[-1])
        s_lo, s_hi = _soc_of_energy(
            b,
            cells,
            np.array([cells * b.cell_energy_min_j, cells * b.cell_energy_max_j]) / J_PER_KWH,
        )
        v, k = _excess(soc_fw[1:], s_lo, s_hi, s_hi - s_lo)  # SOC at the end of interval k
        limits.append((v, k, f"{nm} SOC window"))
        if b.initial_cell_energy_j is not None:
            short = max(float(soc_fw[0] - soc_fw[-1]), 0.0) / max(s_hi - s_lo, 1e-9)
            limits.append((short, n - 1, f"{nm} final SOC >= initial (soc_initial)"))
        i_hi, i_lo = b.cell_i_max_a, b.cell_i_min_a
        if b.current_limit == "symmetric":
            i_hi = max(b.cell_i_max_a, -b.cell_i_min_a)
            i_lo = -i_hi
        if b.current_limit != "none":
            E_at = E_fw[:-1] if theta is None else E_fw[:-1] + theta * np.diff(E_fw)
            i_cell = cell_current_a(
                Ps_fw * KW,
                E_at * J_PER_KWH,
                scale=sB,
                n_cells=b.n_cells,
                u0_v=b.cell_u0_v,
                capacitance_f=b.cell_capacitance_f,
            )
            limits.append(
                (*_excess(i_cell, i_lo, i_hi, max(abs(i_hi), abs(i_lo))), f"{nm} cell current")
            )
        # the cell itself at the same powers, none of the model's conventions: the energy at a
        # step's mid-point (``theta``) met the bus's 400 A supercapacitor's limit on average
        # over a 1 s step while its current at constant power rose to 421.7 A by the step's
        # end, and its SOC ended 0.0015 below the floor (docs/validation.md)
        ex = exact_replay(b, cells, p_net, float(E_sol[0]), d.dt_s)
        replay[nm] = ex.pop("figures")
        v, k = _excess(ex["soc"][1:], s_lo, s_hi, s_hi - s_lo)
        replay_limits.append((v, k, f"{nm} SOC window"))
        if b.initial_cell_energy_j is not None:
            short = max(float(ex["soc"][0] - ex["soc"][-1]), 0.0) / max(s_hi - s_lo, 1e-9)
            replay_limits.append((short, n - 1, f"{nm} final SOC >= initial (soc_initial)"))
        if b.current_limit != "none":
            v, k = _excess_pair(ex["current_max_a"], ex["current_min_a"], i_lo, i_hi)
            # beyond the tolerance (the battery's 1 s steps at its limit come out 1.7e-4 over)
            slack = FORWARD_TOLERANCES["limit"] * max(abs(i_hi), abs(i_lo))
            replay[nm]["steps_over_current_limit"] = int(
                np.sum(
                    ~(ex["current_max_a"] <= i_hi + slack) | ~(ex["current_min_a"] >= i_lo - slack)
                )
            )
            replay_limits.append((v, k, f"{nm} cell current"))
    rworst = max(replay_limits, key=lambda x: x[0]) if replay_limits else (0.0, -1, "")
    out["exact_replay"] = {
        "buffers": replay,
        "max_limit_violation": rworst[0],
        "worst_limit": (
            f"{rworst[2]} at t = {t[rworst[1]]:.0f} s"
            if rworst[0] > 0 and 0 <= rworst[1] < n
            else None
        ),
        "ok": bool(rworst[0] <= FORWARD_TOLERANCES["limit"]),
    }
    worst = max(limits, key=lambda x: x[0]) if limits else (0.0, -1, "")
    out["max_limit_violation"] = worst[0]
    out["worst_limit"] = (
        f"{worst[2]} at t = {t[worst[1]]:.0f} s" if worst[0] > 0 and 0 <= worst[1] < n else None
    )
    out["soc_drift"] = drift
    out["final_soc_drift"] = final_drift
    tol = FORWARD_TOLERANCES
    out["tolerances"] = dict(tol)
    out["ok"] = bool(
        out["power_balance_rel_error"] <= tol["power_balance"]
        and worst[0] <= tol["limit"]
        and all(v <= tol["soc"] for v in drift.values())
    )
    return out


def exact_replay_warning(fw: dict[str, Any]) -> str:
    """The warning of a forward simulation whose exact replay fails its limits, else ""."""
    ex = fw.get("exact_replay")
    if not ex or ex.get("ok", True):
        return ""
    parts = []
    for nm, f in ex["buffers"].items():
        if not f.get("delivered", True):
            parts.append(f"the {nm} cannot deliver the solved powers")
            continue
        parts.append(
            f"{nm} current {f['min_current_a']:.1f} to {f['max_current_a']:.1f} A"
            + (
                f" ({f['steps_over_current_limit']} steps over its limit)"
                if f.get("steps_over_current_limit")
                else ""
            )
            + f", SOC {f['soc_min']:.4f} to {f['soc_max']:.4f}, final {f['final_soc']:.4f}"
        )
    return (
        "exact replay: the solved powers held constant over each step in the exact cell "
        f"(not the model's energy at a step's start or mid-point) exceed {ex['worst_limit']} "
        f"by {ex['max_limit_violation']:.2g} of the limit: "
        + "; ".join(parts)
        + " (docs/validation.md)"
    )


def forward_message(fw: dict[str, Any]) -> str:
    """Why a forward simulation disagrees with the solution (the figures beyond tolerance)."""
    tol = fw["tolerances"]
    parts = []
    if fw["power_balance_rel_error"] > tol["power_balance"]:
        parts.append(
            f"power balance off by {fw['max_power_balance_error_kw']:.3g} kW at "
            f"t = {fw['power_balance_worst_t_s']:.0f} s "
            f"({fw['power_balance_rel_error']:.2g} of the peak, tolerance "
            f"{tol['power_balance']:g})"
        )
    if fw["max_limit_violation"] > tol["limit"]:
        parts.append(
            f"{fw['worst_limit']} exceeded by {fw['max_limit_violation']:.2g} of the "
            f"limit (tolerance {tol['limit']:g})"
        )
    for nm, v in fw["soc_drift"].items():
        if v > tol["soc"]:
            parts.append(f"{nm} SOC drifts {v:.3g} from the solution (tolerance {tol['soc']:g})")
    return "forward simulation disagrees with the solution: " + "; ".join(parts)
