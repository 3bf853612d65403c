"""Read a solved model back: sizes, costs, trajectories, relaxation slack, exact re-evaluation."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hevstudy.convex.build import J_PER_KWH, KW, Model, loss_energy_weight
from hevstudy.physics.buffers import (
    charge_from_cell_energy,
    dissipation_w,
)
from hevstudy.physics.losses import quadratic_loss


def _val(x: Any) -> Any:
    if hasattr(x, "value"):
        v = x.value
        return np.asarray(v, dtype=float) if np.ndim(v) else float(v)
    return np.asarray(x, dtype=float) if np.ndim(x) else float(x)


def _rel(gap: np.ndarray, scale: float) -> float:
    return float(np.max(np.abs(gap)) / max(scale, 1e-9)) if gap.size else 0.0


def simulate_buffer(
    b, scale: float, p_net_kw: np.ndarray, e0_kwh: float, dt_s: np.ndarray,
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


#: fixed-point iterations for the mid-point energy of a merged step: each gains the relative
#: change of the OCV over the step (< 1e-2 for steps of minutes), so 8 are far below 1e-12
MIDPOINT_ITERATIONS = 8


def postprocess(m: Model) -> dict[str, Any]:
    """Everything a ``Solution`` needs from a solved model (plain floats and arrays)."""
    p = m.problem
    d = p.demand
    n = d.n
    dt_h = m.dt_h
    per100 = m.per_100km
    scales = {k: _val(v) for k, v in m.expr["scales"].items()}
    out: dict[str, Any] = {"scales": scales}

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
    mot = p.motor
    sM = scales["motor"]
    fM = quadratic_loss(P_Mm * KW, mot.loss_a0_w, mot.loss_a1, mot.loss_a2_per_w, scale=sM) / KW
    slack: dict[str, float] = {}
    slack["motor"] = _rel(L_M - fM, mot.rated_power_w / KW * sM)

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
    eng = p.engine
    if eng is not None:
        sG = scales["engine"]
        on = m.engine_on
        fuel_kw = np.where(
            on, P_Ge + quadratic_loss(P_Ge * KW, eng.loss_a0_w, eng.loss_a1, eng.loss_a2_per_w,
                                      scale=sG) / KW, 0.0)
        traj["engine_on"] = on.astype(float)
        traj["P_engine_elec_kw"] = P_Ge
        traj["P_fuel_kw"] = fuel_kw
        fuel_kwh = float(dt_h @ fuel_kw)
    elif p.combustion is not None:
        ce = p.combustion
        sE = scales["combustion"]
        on = m.engine_on
        P_Em = _val(m.expr["combustion-P_Em"]) * np.ones(n)
        fuel_kw = np.where(on, (ce.fuel_c0_w * sE + ce.fuel_c1 * P_Em * KW
                                + ce.fuel_c2_per_w * (P_Em * KW) ** 2 / sE) / KW, 0.0)
        traj["engine_on"] = on.astype(float)
        traj["P_engine_mech_kw"] = P_Em
        traj["P_fuel_kw"] = fuel_kw
        fuel_kwh = float(dt_h @ fuel_kw)
    else:
        fuel_kwh = 0.0

    supply_exact = P_Ge.copy()
    if "charger-P_bus" in m.expr:
        traj["P_grid_to_bus_kw"] = _val(m.expr["charger-P_bus"]) * np.ones(n)
        supply_exact = supply_exact + traj["P_grid_to_bus_kw"]
    buf_err = 0.0
    theta = loss_energy_weight(p)
    window_err = 0.0
    buffers_out = {}
    for b in p.buffers:
        nm = b.name
        sB = scales[nm]
        E = _val(m.vars[f"{nm}-E"]) * (m.expr[f"{nm}-e_unit_j"] / J_PER_KWH)  # [kWh]
        Ps = _val(m.expr[f"{nm}-P_s"])
        L = _val(m.vars[f"{nm}-loss"])
        Pg = _val(m.expr[f"{nm}-P_grid"]) * np.ones(n)
        kw = dict(scale=sB, n_cells=b.n_cells, u0_v=b.cell_u0_v,
                  capacitance_f=b.cell_capacitance_f, resistance_ohm=b.cell_resistance_ohm)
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
        cells = sB * b.n_cells
        q = charge_from_cell_energy(E * J_PER_KWH / cells, b.cell_u0_v, b.cell_capacitance_f)
        soc = q / b.cell_charge_max_c
        traj[f"E_{nm}_kwh"] = E[:-1]
        traj[f"soc_{nm}"] = soc[:-1]
        traj[f"P_{nm}_internal_kw"] = Ps
        traj[f"P_{nm}_loss_kw"] = L
        traj[f"P_{nm}_grid_kw"] = Pg
        traj[f"P_{nm}_terminal_kw"] = Ps - L + Pg
        buffers_out[nm] = {
            "E_kwh": E, "soc": soc, "P_s_kw": Ps, "P_grid_kw": Pg,
            "window_kwh": window, "final_soc": float(soc[-1]), "initial_soc": float(soc[0]),
            "soc_min_used": float(np.min(soc)), "soc_max_used": float(np.max(soc)),
        }
    # exact motor electrical demand from the solved wheel power
    inertia = mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * sM
    P_Mm_exact = P_in.copy()
    if p.combustion is not None:
        P_Mm_exact = P_Mm_exact - _val(m.expr["combustion-P_Em"]) * np.ones(n)
    P_Me_exact = P_Mm_exact + quadratic_loss(
        P_Mm_exact * KW, mot.loss_a0_w, mot.loss_a1, mot.loss_a2_per_w, scale=sM
    ) / KW + mot.kinetic_rate_rad2_s3 * inertia / KW + p.auxiliary_power_w / KW
    bus_err = float(np.sum(d.dt_s * np.abs(supply_exact - P_Me_exact))) / max(
        float(np.sum(d.dt_s * np.abs(P_Me_exact))), 1e-9
    )
    out["energy_balance_rel_error"] = max(buf_err, bus_err)
    out["energy_balance"] = {"buffer_state_rel_error": buf_err, "bus_rel_error": bus_err,
                             "buffer_state_error_over_window": window_err}

    plug_kwh = 0.0
    if "charger-P_plug" in m.expr:
        plug = _val(m.expr["charger-P_plug"]) * np.ones(n)
        traj["P_charger_plug_kw"] = plug
        plug_kwh = float(dt_h @ plug)
    eco = p.economy
    fuel_l = fuel_kwh * J_PER_KWH / eco.fuel_energy_j_per_l
    fuel_eur = fuel_l * eco.fuel_price_eur_per_l
    elec_eur = plug_kwh * eco.electricity_price_eur_per_kwh
    comp = {}
    for name in ["motor", "engine", "combustion", "charger"] + [b.name for b in p.buffers]:
        key = f"{name}-cost_per_100km"
        if key in m.expr:
            comp[name] = _val(m.expr[key])
    op = (fuel_eur + elec_eur) * per100
    comp_total = float(sum(comp.values()))
    out["costs"] = {"operational": op, "component": comp_total, "total": op + comp_total,
                    "fuel": fuel_eur * per100, "electricity": elec_eur * per100}
    out["component_costs"] = comp
    out["fuel_l_per_100km"] = fuel_l * per100
    out["electricity_kwh_per_100km"] = plug_kwh * per100
    out["brake_energy_kwh"] = float(dt_h @ traj["P_brake_kw"])
    out["slack"] = slack
    out["max_relative_slack"] = max(slack.values()) if slack else 0.0
    out["trajectories"] = traj
    out["buffers"] = buffers_out
    out["mass_kg"] = _val(m.expr["vehicle-mass_kg"])
    out["fuel_kwh"] = fuel_kwh
    out["plug_kwh"] = plug_kwh
    return out
