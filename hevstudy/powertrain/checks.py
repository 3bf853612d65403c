"""The loss check of a method-neutral model: the same figures and warnings in every record.

The convex record and the DP records alike carry ``extra["loss_check"]`` and its
``warnings`` (docs/results.md, "Checks"): a loss model that goes negative or credits energy
when generating is a property of the study's model, not of the method that solved it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hevstudy.physics.losses import minimum_loss, quadrant_efficiency
from hevstudy.powertrain.problem import Problem

#: the loss check warns when a machine's linear loss term moves more than this much efficiency
#: [-] (2 percentage points, ``2 a1``) from motoring to generating at equal |P|
QUADRANT_ASYMMETRY_WARN = 0.02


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
    where the linear term alone makes generating more efficient than motoring by more than
    ``QUADRANT_ASYMMETRY_WARN`` at equal |P| (``2 a1`` with ``a1 > 0``). That is the suspicious
    direction: an even loss (a0, a2 P^2) costs both quadrants the same watts, which leaves motoring ``P / (P + L)`` slightly ahead of
    generating ``(P - L) / P``; only a positive linear term ``a1 P`` (a loss proportional to
    |P|, a converter's, written as signed) takes ``a1 |P|`` off the generating loss. The
    city bus's motor at 200 rad/s and 100 kW (a0 = 4.5 kW, a2 = 3.75e-8 /W): with a1 = 0
    motoring 100 / 104.875 = 95.35 % against generating 95.125 %; with a1 = 0.02 motoring
    93.57 % against generating 97.13 %, 3.6 points ahead (warned); with a1 = -0.02 motoring
    97.21 % against generating 93.13 % (no asymmetry warning: the generating loss is not
    undercounted; a motoring loss below zero is the negative-loss warning's).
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
    # the generating branch (the motoring one for a one-branch model): its slope a1g takes
    # a1g |P| off the generating loss, so the linear terms' share at equal |P| is a1 + a1g
    two = mot.two_branch
    a1g = np.broadcast_to(np.asarray(mot.loss_a1_gen if two else mot.loss_a1, float), (n,))
    a2g = np.broadcast_to(
        np.asarray(mot.loss_a2_gen_per_w if two else mot.loss_a2_per_w, float), (n,)
    )

    def motor_eff(p_w: np.ndarray, m: np.ndarray) -> np.ndarray:
        branch = {"a1_gen": a1g[m], "a2_gen_per_w": a2g[m]} if two else {}
        return quadrant_efficiency(p_w, a0[m], a1[m], a2[m], **branch)

    fig: dict[str, Any] = {}
    if np.any(turning):
        i = turning
        fig["motoring_efficiency_at_limit"] = _spread(motor_eff(hi[i], i))
        fig["motoring_efficiency_at_half_limit"] = _spread(motor_eff(hi[i] / 2, i))
        gen = i & (lo < 0)
        if np.any(gen):
            fig["generating_efficiency_at_limit"] = _spread(motor_eff(lo[gen], gen))
            fig["generating_efficiency_at_half_limit"] = _spread(motor_eff(lo[gen] / 2, gen))
            same = np.minimum(hi[gen], -lo[gen]) / 2
            ok = same > 0
            if np.any(ok):
                both = np.flatnonzero(gen)[ok]
                g = motor_eff(-same[ok], both)
                mo = motor_eff(same[ok], both)
                diff = g - mo
                fig["generating_minus_motoring_at_equal_power"] = _spread(diff)
                # signed: only a1 + a1g > 0 moves efficiency from motoring to generating (the
                # suspicious direction, docstring); 2 |a1| warned of a1 < 0 as well, with the
                # claim that it undercounts generating losses, which it overcounts
                lin = a1[both] + a1g[both]
                fig["linear_term_share"] = _spread(lin)
                if np.max(lin) > QUADRANT_ASYMMETRY_WARN:
                    k = int(np.argmax(lin))
                    warn.append(
                        f"motor: the loss model's linear term a1 P (a1 up to {lin[k] / 2:.3g}) "
                        f"credits a1 |P| as a gain when generating, {100 * lin[k]:.1f} points of "
                        f"efficiency between the quadrants at equal |P|: at half the power limit "
                        f"(median over the cycle) it gives {100 * np.nanmedian(g):.1f} % "
                        f"generating against {100 * np.nanmedian(mo):.1f} % motoring. If a1 "
                        f"stands for a loss proportional to |P| (a converter), generating losses "
                        f"are undercounted by 2 a1 |P|"
                    )
        branch = {"a1_gen": a1g[i], "a2_gen_per_w": a2g[i]} if two else {}
        lmin, at = minimum_loss(lo[i], hi[i], a0[i], a1[i], a2[i], **branch)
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


def motor_cycle_efficiency(
    dt_s: np.ndarray, p_mech_w: np.ndarray, p_loss_w: np.ndarray
) -> dict[str, float | None]:
    """The motor's energy-weighted efficiency on a solved cycle per quadrant [-] (None where
    it never runs in that quadrant): motoring ``sum P dt / sum (P + L) dt`` over P > 0,
    generating ``sum (|P| - L) dt / sum |P| dt`` over P < 0, from the mechanical power
    ``p_mech_w`` and the loss ``p_loss_w`` per interval of ``dt_s`` (any one unit of power)."""
    dt = np.asarray(dt_s, float)
    pm = np.asarray(p_mech_w, float)
    lm = np.asarray(p_loss_w, float)
    mot_in = float(dt @ np.where(pm > 0, pm + lm, 0.0))
    gen_in = float(dt @ np.where(pm < 0, -pm, 0.0))
    return {
        "motoring": float(dt @ np.maximum(pm, 0.0)) / mot_in if mot_in > 0 else None,
        "generating": float(dt @ np.where(pm < 0, -pm - lm, 0.0)) / gen_in if gen_in > 0 else None,
    }


def loss_record(
    p: Problem, trajectories: dict[str, np.ndarray]
) -> tuple[dict[str, Any], list[str]]:
    """``extra["loss_check"]`` and its warnings for a solved record of ``p``: the model's
    ``check_losses`` with the motor's ``cycle_efficiency`` from the record's own
    ``P_motor_mech_kw`` and ``P_motor_loss_kw`` per model interval (omitted without them)."""
    check, warns = check_losses(p)
    pm = trajectories.get("P_motor_mech_kw")
    lm = trajectories.get("P_motor_loss_kw")
    dt = np.asarray(p.demand.dt_s, float)
    if pm is not None and lm is not None and np.size(pm) == dt.size == np.size(lm):
        check["motor"]["cycle_efficiency"] = motor_cycle_efficiency(dt, pm, lm)
    return check, warns


__all__ = [
    "QUADRANT_ASYMMETRY_WARN",
    "check_losses",
    "loss_record",
    "motor_cycle_efficiency",
]
