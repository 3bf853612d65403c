"""The loss check of a method-neutral model: the same figures and warnings in every record.

The convex record and the DP records alike carry ``extra["loss_check"]`` and its
``warnings`` (docs/results.md, "Checks"): a loss model that goes negative or credits energy
when generating is a property of the study's model, not of the method that solved it. So is
the fit of an ``efficiency_map`` (``extra["model_fit"]``, :func:`model_fit`): how far the
fitted model departs from the map it was fitted to.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from hevstudy.physics.fit_report import OVERRATE_TOLERANCE, FitReport, fit_report
from hevstudy.physics.losses import minimum_loss, quadrant_efficiency
from hevstudy.powertrain.model import loss_map
from hevstudy.powertrain.problem import Problem
from hevstudy.powertrain.select import RPM
from hevstudy.results.solution import Solution
from hevstudy.schemas.losses import EfficiencyMap
from hevstudy.schemas.solver_options import MODEL_FORMULATIONS, default_formulation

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


#: the record lists at most this many map points over the tolerance (the worst first; the
#: map figure marks them), beside their count
MAX_LISTED_POINTS = 100


def _rpm(w_rad_s: float) -> float:
    # back to the map's own rpm figures (6000, not 6000.000000000001)
    return float(np.round(w_rad_s / RPM, 6))


def _at(rep: FitReport, k: tuple[int, int] | None) -> dict[str, float] | None:
    if k is None:
        return None
    return {
        "speed_rpm": _rpm(rep.speed_rad_s[k[0]]),
        "torque_nm": float(rep.torque_nm[k[1]]),
    }


def _finite(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def fit_figures(rep: FitReport) -> dict[str, Any]:
    """The record's ``model_fit.<component>`` of a fit report (speeds in rpm, efficiencies
    [-], the over-estimate in percentage points)."""
    k = rep.overestimate_at
    over = rep.over_tolerance
    idx = np.argwhere(over)
    worst = idx[np.argsort(-rep.overestimate[over], kind="stable")][:MAX_LISTED_POINTS]
    zero = np.argwhere(rep.zero_power)
    return {
        "points": int(np.sum(np.isfinite(rep.model_efficiency))),
        "rms_error_w": rep.rms_error_w,
        "max_error_w": rep.max_error_w,
        "max_error_at": _at(rep, rep.max_error_at),
        "max_overestimate_points": _finite(100 * rep.max_overestimate),
        "overestimate_at": None
        if k is None
        else {
            **(_at(rep, k) or {}),
            "model_efficiency": float(rep.model_efficiency[k]),
            "map_efficiency": float(rep.map_efficiency[k]),
        },
        "tolerance_points": 100 * rep.tolerance,
        "points_over_tolerance": int(np.sum(over)),
        # [speed rpm, torque N m, model - map in points], the worst first
        "over_tolerance_points": [
            [
                _rpm(rep.speed_rad_s[i]),
                float(rep.torque_nm[j]),
                float(100 * rep.overestimate[i, j]),
            ]
            for i, j in worst
        ],
        "best_efficiency": {
            "model": _finite(rep.best_model),
            "model_at": _at(rep, rep.best_model_at),
            "map": _finite(rep.best_map),
            "map_at": _at(rep, rep.best_map_at),
            # the model between the map's points (mid-points of speeds and torques)
            "model_between_points": _finite(rep.best_between),
            "model_between_points_at": None
            if rep.best_between_at is None
            else {
                "speed_rpm": _rpm(rep.best_between_at[0]),
                "torque_nm": rep.best_between_at[1],
            },
        },
        # the map's efficiency at zero mechanical power gives no loss: not scored, listed
        "zero_power_points": [
            {
                "speed_rpm": _rpm(rep.speed_rad_s[i]),
                "torque_nm": float(rep.torque_nm[j]),
                "model_loss_w": float(rep.model_loss_w[i, j]),
            }
            for i, j in zero
        ],
        "standstill_zero_loss": bool(rep.standstill_zero_loss),
    }


def fit_warnings(name: str, rep: FitReport) -> list[str]:
    """The warnings of a fit report: a model that rates the machine better than its map
    beyond the tolerance, at the worst point; a model whose best efficiency between the map's
    points passes the map's best by more than the tolerance; a 0 rpm row that fits as zero
    loss."""
    warn: list[str] = []
    if rep.overrates and rep.overestimate_at is not None:
        k = rep.overestimate_at
        at = _at(rep, k) or {}
        warn.append(
            f"{name}: the loss model fitted to its efficiency_map rates it better than the map "
            f"by {100 * rep.max_overestimate:.2f} points at {at['speed_rpm']:.0f} rpm, "
            f"{at['torque_nm']:.4g} N m (model {100 * rep.model_efficiency[k]:.2f} % against "
            f"map {100 * rep.map_efficiency[k]:.2f} %; {int(np.sum(rep.over_tolerance))} of "
            f"{int(np.sum(np.isfinite(rep.model_efficiency)))} map points beyond the tolerance "
            f"of {100 * rep.tolerance:.2g} points): its results are better than its data"
        )
    gain = rep.best_between - rep.best_map
    if rep.best_between_at is not None and np.isfinite(gain) and gain > rep.tolerance:
        w, t = rep.best_between_at
        warn.append(
            f"{name}: between its efficiency_map's points the fitted loss model reaches "
            f"{100 * rep.best_between:.2f} % (at {_rpm(w):.0f} rpm, {t:.4g} N m), "
            f"{100 * gain:.2f} points above the map's best ({100 * rep.best_map:.2f} %)"
        )
    if rep.standstill_zero_loss:  # one row at most: the speeds increase strictly
        nxt = rep.speed_rad_s[rep.speed_rad_s > 0]
        below = (
            f", and the losses interpolated towards that row fall towards zero below "
            f"{_rpm(nxt[0]):.0f} rpm"
            if nxt.size
            else ""
        )
        warn.append(
            f"{name}: its efficiency_map's 0 rpm row fits as zero loss (no mechanical power "
            f"there, so the map's efficiencies give no loss): torque at standstill costs "
            f"nothing in the model{below}"
        )
    return warn


def fitted_components(study: Any) -> dict[str, Any]:
    """The study's components whose loss model is fitted (an ``efficiency_map``), by name;
    none when a DP formulation the model does not fit solves the maps as tables instead
    (``power_split`` named explicitly)."""
    if study.method == "dp":
        form = study.solver.formulation or default_formulation(study.topology)
        if form not in MODEL_FORMULATIONS:
            return {}
    return {
        n: c
        for n, c in study.components.items()
        if isinstance(getattr(c, "loss", None), EfficiencyMap)
    }


def model_fit(
    study: Any, *, tolerance: float = OVERRATE_TOLERANCE
) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """``extra["model_fit"]`` and its warnings: per fitted component (:func:`fitted_components`)
    the fit report (``physics.fit_report.fit_report``) of the model ``powertrain.model.loss_map``
    fits, at the map's points as written (:func:`fit_figures`, :func:`fit_warnings`)."""
    out: dict[str, dict[str, Any]] = {}
    warn: list[str] = []
    for name, comp in fitted_components(study).items():
        loss: EfficiencyMap = comp.loss
        rep = fit_report(
            np.asarray(loss.speed_rpm, float) * RPM,
            np.asarray(loss.torque_nm, float),
            np.asarray(loss.efficiency, float),
            loss_map(loss, f"components.{name}.loss"),
            tolerance=tolerance,
        )
        out[name] = fit_figures(rep)
        warn += fit_warnings(name, rep)
    return out, warn


def with_model_fit(sol: Solution, study: Any) -> Solution:
    """``sol`` with ``extra["model_fit"]`` and its warnings (after the record's own) when the
    study has a fitted component; ``sol`` itself otherwise, and when it has them already (the
    planner adds them to every method's record, some adapters before it)."""
    if "model_fit" in sol.extra:
        return sol
    fit, warns = model_fit(study)
    if not fit:
        return sol
    extra = dict(sol.extra)
    extra["model_fit"] = fit
    extra["warnings"] = [*extra.get("warnings", []), *warns]
    return replace(sol, extra=extra)


__all__ = [
    "MAX_LISTED_POINTS",
    "QUADRANT_ASYMMETRY_WARN",
    "check_losses",
    "fit_figures",
    "fit_warnings",
    "fitted_components",
    "loss_record",
    "model_fit",
    "motor_cycle_efficiency",
    "with_model_fit",
]
