"""Pre-checks from the demand and the component limits, run before any model is built.

Each check is a necessary condition; a failure raises ``InfeasibleDesign`` naming the
requirement, the time and the numbers, instead of letting the solver report "infeasible".
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hevstudy.errors import InfeasibleDesign
from hevstudy.physics.buffers import voltage_from_cell_energy
from hevstudy.physics.losses import minimum_loss, quadrant_efficiency
from hevstudy.powertrain.problem import Problem

#: the loss check warns when, at equal |P|, the generating and motoring efficiencies a
#: machine's quadratic loss implies differ by more than this [-] (2 percentage points)
QUADRANT_ASYMMETRY_WARN = 0.02


def _infeasible(message: str, hint: str, shortfall_kw: float) -> InfeasibleDesign:
    """An ``InfeasibleDesign`` that carries its power shortfall [kW] (ranks threshold tries)."""
    return InfeasibleDesign(message, hint=hint, shortfall_kw=float(shortfall_kw))


def _spread(x: np.ndarray) -> list[float] | None:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return None
    return [float(np.min(x)), float(np.median(x)), float(np.max(x))]


def check_losses(p: Problem) -> tuple[dict[str, Any], list[str]]:
    """The fit check of the machines' loss models over the cycle's operating range.

    For the traction motor, at every interval where it turns (speed > 0), the efficiency its
    quadratic loss implies per quadrant at the limit power and at half of it (motoring
    ``P / (P + L)``, generating ``(|P| - L) / |P|``, ``physics.losses.quadrant_efficiency``), as
    [min, median, max] over the cycle; and at equal |P| (half the smaller of the two limits)
    the generating-minus-motoring difference, of which ``2 a1`` comes from the linear term
    alone (a signed ``a1 P`` credits energy when generating). For every machine, the smallest
    loss anywhere in its operating range (``physics.losses.minimum_loss``; for the parallel
    engine the fuel power minus the shaft power).

    Returns (figures for the record, warnings): a warning where a loss goes negative, and
    where the linear term alone makes the two quadrants differ by more than
    ``QUADRANT_ASYMMETRY_WARN`` at equal |P| (``2 |a1|``; the even terms a0 and a2 P^2 cost
    both quadrants alike).
    """
    out: dict[str, Any] = {}
    warn: list[str] = []
    t = p.demand.time_s
    mot = p.motor
    n = p.demand.n
    turning = np.abs(np.asarray(mot.speed_rad_s, float)) > 0
    a0 = np.broadcast_to(np.asarray(mot.loss_a0_w, float), (n,))
    a1 = np.broadcast_to(np.asarray(mot.loss_a1, float), (n,))
    a2 = np.broadcast_to(np.asarray(mot.loss_a2_per_w, float), (n,))
    hi = np.broadcast_to(np.asarray(mot.power_max_w, float), (n,))
    lo = np.broadcast_to(np.asarray(mot.power_min_w, float), (n,))
    fig: dict[str, Any] = {}
    if np.any(turning):
        i = turning
        fig["motoring_efficiency_at_limit"] = _spread(
            quadrant_efficiency(hi[i], a0[i], a1[i], a2[i])
        )
        fig["motoring_efficiency_at_half_limit"] = _spread(
            quadrant_efficiency(hi[i] / 2, a0[i], a1[i], a2[i])
        )
        gen = i & (lo < 0)
        if np.any(gen):
            fig["generating_efficiency_at_limit"] = _spread(
                quadrant_efficiency(lo[gen], a0[gen], a1[gen], a2[gen])
            )
            fig["generating_efficiency_at_half_limit"] = _spread(
                quadrant_efficiency(lo[gen] / 2, a0[gen], a1[gen], a2[gen])
            )
            same = np.minimum(hi[gen], -lo[gen]) / 2
            ok = same > 0
            if np.any(ok):
                g = quadrant_efficiency(-same[ok], a0[gen][ok], a1[gen][ok], a2[gen][ok])
                mo = quadrant_efficiency(same[ok], a0[gen][ok], a1[gen][ok], a2[gen][ok])
                diff = g - mo
                fig["generating_minus_motoring_at_equal_power"] = _spread(diff)
                fig["linear_term_share"] = _spread(2 * a1[gen][ok])
                lin = 2 * np.abs(a1[gen][ok])
                if np.max(lin) > QUADRANT_ASYMMETRY_WARN:
                    k = int(np.argmax(lin))
                    warn.append(
                        f"motor: the loss model's linear term a1 P (a1 up to {lin[k] / 2:.3g}) "
                        f"{'credits' if a1[gen][ok][k] > 0 else 'charges'} a1 |P| "
                        f"{'as a gain' if a1[gen][ok][k] > 0 else 'as a loss'} when generating, "
                        f"{100 * lin[k]:.1f} points of efficiency between the quadrants at equal "
                        f"|P|: at half the power limit (median over the cycle) it gives "
                        f"{100 * np.nanmedian(g):.1f} % generating against "
                        f"{100 * np.nanmedian(mo):.1f} % motoring. If a1 stands for a loss "
                        f"proportional to |P| (a converter), generating losses are undercounted "
                        f"by 2 a1 |P|"
                    )
        lmin, at = minimum_loss(lo[i], hi[i], a0[i], a1[i], a2[i])
        fig["min_loss_kw"] = float(np.min(lmin)) / 1e3
        neg = lmin < -1e-9 * np.maximum(np.abs(hi[i]), 1.0)
        if np.any(neg):
            k = int(np.argmin(lmin))
            kk = np.flatnonzero(i)[k]
            warn.append(
                f"motor: the loss model goes negative ({lmin[k] / 1e3:.3g} kW at "
                f"{at[k] / 1e3:.3g} kW, {mot.speed_rad_s[kk]:.0f} rad/s, t = {t[kk]:.0f} s; "
                f"{int(np.sum(neg))} intervals): it creates energy there"
            )
    out["motor"] = fig
    if p.engine is not None:
        e = p.engine
        lmin, at = minimum_loss(
            e.power_min_w, e.power_max_w, e.loss_a0_w, e.loss_a1, e.loss_a2_per_w
        )
        out["engine"] = {
            "efficiency_at_limit": float(
                quadrant_efficiency(e.power_max_w, e.loss_a0_w, e.loss_a1, e.loss_a2_per_w)
            ),
            "min_loss_kw": float(lmin) / 1e3,
        }
        if lmin < 0:
            warn.append(
                f"engine-generator: the loss model goes negative ({float(lmin) / 1e3:.3g} kW "
                f"at {float(at) / 1e3:.3g} kW): it creates energy there"
            )
    if p.combustion is not None:
        c = p.combustion
        # the loss of the parallel engine is fuel power minus shaft power: c0 + (c1 - 1) P + c2 P^2
        lmin, at = minimum_loss(
            np.zeros(n), c.power_max_w, c.fuel_c0_w, c.fuel_c1 - 1.0, c.fuel_c2_per_w
        )
        eff = np.where(
            c.power_max_w > 0,
            c.power_max_w
            / np.maximum(
                c.fuel_c0_w + c.fuel_c1 * c.power_max_w + c.fuel_c2_per_w * c.power_max_w**2, 1e-9
            ),
            np.nan,
        )
        out["combustion"] = {
            "efficiency_at_limit": _spread(eff),
            "min_loss_kw": float(np.min(lmin)) / 1e3,
        }
        if np.any(lmin < -1e-9 * np.maximum(c.power_max_w, 1.0)):
            k = int(np.argmin(lmin))
            warn.append(
                f"engine: fuel power below shaft power ({lmin[k] / 1e3:.3g} kW at "
                f"{at[k] / 1e3:.3g} kW, t = {t[k]:.0f} s): the fuel map creates energy there"
            )
    return out, warn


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
    # electric power the motor needs at its least lossy admissible size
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
