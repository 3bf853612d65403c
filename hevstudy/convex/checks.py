"""Pre-checks from the demand and the component limits, run before any model is built.

Each check is a necessary condition; a failure raises ``InfeasibleDesign`` naming the
requirement, the time and the numbers, instead of letting the solver report "infeasible".
"""

from __future__ import annotations

import numpy as np

from hevstudy.errors import InfeasibleDesign
from hevstudy.physics.buffers import voltage_from_cell_energy

# the loss check is method-neutral (the DP records carry it too): it lives beside the model
from hevstudy.powertrain.checks import QUADRANT_ASYMMETRY_WARN, check_losses
from hevstudy.powertrain.problem import Problem


def _infeasible(message: str, hint: str, shortfall_kw: float) -> InfeasibleDesign:
    """An ``InfeasibleDesign`` that carries its power shortfall [kW] (ranks threshold tries)."""
    return InfeasibleDesign(message, hint=hint, shortfall_kw=float(shortfall_kw))


def _first(mask: np.ndarray, score: np.ndarray) -> int:
    """Index of the worst violation among ``mask`` (largest ``score``)."""
    idx = np.flatnonzero(mask)
    return int(idx[np.argmax(score[idx])])


def check_problem(p: Problem, engine_on: np.ndarray) -> None:
    """Raise ``InfeasibleDesign`` when the cycle cannot be driven whatever the energy management."""
    d = p.demand
    t = d.time_s
    for b in p.buffers:
        if not b.cell_energy_min_j < b.cell_energy_max_j:
            raise InfeasibleDesign(
                f"{b.name}: empty SOC window (cell energy min {b.cell_energy_min_j:.4g} J >= "
                f"max {b.cell_energy_max_j:.4g} J)",
                hint="widen the SOC window of the buffer",
            )
        if b.initial_cell_energy_j is not None and not (
            b.cell_energy_min_j <= b.initial_cell_energy_j <= b.cell_energy_max_j
        ):
            raise InfeasibleDesign(
                f"{b.name}: the initial energy {b.initial_cell_energy_j:.4g} J per cell lies "
                f"outside "
                f"the window [{b.cell_energy_min_j:.4g}, {b.cell_energy_max_j:.4g}] J",
                hint="set the initial SOC inside the SOC window",
            )
    mot = p.motor
    eta = p.final_drive_efficiency
    wheel = d.wheel_power_w(p.mass_kg_at("lower"))
    need_mech = np.where(wheel > 0, wheel / eta, 0.0)
    cap = mot.power_max_w * mot.scale.upper
    ce = p.combustion
    if ce is not None:
        # parallel: the engine (where on) and the motor share the transmission input
        eng_cap = ce.power_max_w * ce.scale.upper * np.asarray(engine_on, float)
        bad = need_mech > (cap + eng_cap) * (1 + 1e-9)
        if np.any(bad):
            k = _first(bad, need_mech - cap - eng_cap)
            raise _infeasible(
                f"motor + engine: the cycle needs {need_mech[k] / 1e3:.1f} kW at t = {t[k]:.0f} s "
                f"but the motor ({cap[k] / 1e3:.1f} kW at {mot.speed_rad_s[k]:.0f} rad/s) and the "
                f"engine ({'on' if engine_on[k] else 'off'}, {eng_cap[k] / 1e3:.1f} kW) provide "
                f"{(cap[k] + eng_cap[k]) / 1e3:.1f} kW",
                "allow larger machines or a lower engine-on threshold",
                (need_mech[k] - cap[k] - eng_cap[k]) / 1e3,
            )
        need_mech = np.maximum(need_mech - eng_cap, 0.0)
    bad = need_mech > cap * (1 + 1e-9)
    if np.any(bad):
        k = _first(bad, need_mech - cap)
        raise _infeasible(
            f"motor: the cycle needs {need_mech[k] / 1e3:.1f} kW at t = {t[k]:.0f} s but the motor "
            f"provides at most {cap[k] / 1e3:.1f} kW at {mot.speed_rad_s[k]:.0f} rad/s",
            "allow a larger motor scale or a gentler cycle",
            (need_mech[k] - cap[k]) / 1e3,
        )
    # electric power the motor needs at its least lossy admissible size; the motoring piece
    # alone (a generating branch can only add to it: the loss is the larger piece), so this
    # stays a lower bound and the check never refuses a feasible design
    lo, hi = mot.scale.lower, mot.scale.upper
    a0, a1, a2 = mot.loss_a0_w, mot.loss_a1, mot.loss_a2_per_w
    with np.errstate(divide="ignore", invalid="ignore"):
        s_star = np.where(a0 > 0, np.abs(need_mech) * np.sqrt(a2 / np.where(a0 > 0, a0, 1.0)), hi)
    s_star = np.clip(s_star, lo, hi)
    losses = [a0 * s + a1 * need_mech + a2 * need_mech**2 / s for s in (lo, hi, s_star)]
    need_el = need_mech + np.minimum.reduce(losses)
    inertia_min = mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * lo
    need_el = (
        need_el + inertia_min * np.maximum(mot.kinetic_rate_rad2_s3, 0.0) + p.auxiliary_power_w
    )
    supply = np.zeros(d.n)
    parts = []
    if p.engine is not None:
        eng_max = p.engine.power_max_w * p.engine.scale.upper * np.asarray(engine_on, float)
        supply += eng_max
        parts.append("engine")
    for b in p.buffers:
        e_max = b.cell_energy_max_j
        u_max = float(voltage_from_cell_energy(e_max, b.cell_u0_v, b.cell_capacitance_f))
        n_max = b.n_cells * b.scale.upper
        R = b.cell_resistance_ohm
        p_max = n_max * u_max**2 / (4 * R) if R > 0 else np.inf
        if b.current_limit != "none":
            i = b.cell_i_max_a
            if b.current_limit == "symmetric":
                i = max(b.cell_i_max_a, -b.cell_i_min_a)
            p_max = min(p_max, n_max * u_max * i)
        supply += p_max
        parts.append(b.name)
    if p.charger is not None:
        supply += np.where(p.charger.available, p.charger.power_max_w * p.charger.scale.upper, 0.0)
        parts.append("charger")
    bad = need_el > supply * (1 + 1e-9) + 1e-6
    if np.any(bad):
        k = _first(bad, need_el - supply)
        state = ""
        if p.engine is not None:
            state = f" (engine {'on' if engine_on[k] else 'off'})"
        raise _infeasible(
            f"electric supply: the motor needs {need_el[k] / 1e3:.1f} kW at t = {t[k]:.0f} s but "
            f"{' + '.join(parts) or 'nothing'}{state} can deliver at most {supply[k] / 1e3:.1f} kW",
            "allow larger buffers, a lower engine-on threshold, or a larger engine",
            (need_el[k] - supply[k]) / 1e3,
        )


__all__ = ["QUADRANT_ASYMMETRY_WARN", "check_losses", "check_problem"]
