"""What several DP formulations compute alike, written once: the series formulations'
engine-off motor need, final-shortfall fuel price and the time in an infeasible stage's
message (``series``, ``series_thermal``, ``buffers``), and the raw efficiency maps of
``dp_losses: map``."""

from __future__ import annotations

import re
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from hevstudy.dp.formulations import electric as el
from hevstudy.errors import ConfigError
from hevstudy.physics.losses import InterpolatedEfficiencyMap
from hevstudy.powertrain.problem import Problem
from hevstudy.powertrain.select import RPM
from hevstudy.results.solution import Solution
from hevstudy.schemas.losses import EfficiencyMap
from hevstudy.schemas.study import Study


def egu_refuel_price_eur_per_j(prob: Problem) -> float:
    """The price of electrical energy [EUR/J] made by the EGU at its best fuel per electrical
    energy, 1 + a1 + 2 sqrt(a0 a2) (at P = s sqrt(a0 / a2), eq. 46): what a final shortfall
    of a buffer costs to buy back without a charger."""
    e = prob.engine
    assert e is not None
    return float(
        prob.economy.fuel_price_eur_per_l
        / prob.economy.fuel_energy_j_per_l
        * (1.0 + e.loss_a1 + 2.0 * np.sqrt(max(e.loss_a0_w * e.loss_a2_per_w, 0.0)))
    )


class MotorNeed(NamedTuple):
    """Per stage, what the drive asks of a series powertrain's electric bus with the motor at
    full regeneration: motor mechanical and electrical power [W], whether the motor can give
    it, the bus draw (motor + auxiliaries) [W] and the wheel power [W]."""

    mech_w: np.ndarray
    ok: np.ndarray
    elec_w: np.ndarray
    need_w: np.ndarray
    wheel_w: np.ndarray


def motor_need(side: el.ElectricSide) -> MotorNeed:
    """The series motor's need per stage (``MotorNeed``, unpacked in its field order): the
    final-drive input the wheels ask for, braking regenerated down to the motor's lower bound
    (the rest is friction)."""
    p_lo, p_hi = side.motor_bounds_w()
    moving = side.moving
    p_in = side.p_in_w
    # a fixed brake blending (``vehicle.regen_share``): the motor takes that share at most
    p_lo = np.maximum(p_lo, side.prob.regen_share * np.minimum(p_in, 0.0))
    p_mm = np.where(p_in >= 0, p_in, np.maximum(p_in, np.minimum(p_lo, 0.0)))
    p_mm = np.where(moving, p_mm, 0.0)
    motor_ok = ~moving | (p_mm <= p_hi * (1 + 1e-9) + 1e-6)
    p_me = el.motor_electric_w(side, p_mm, moving)
    # dp_losses: map: a torque off the motor's map has no loss, the stage's drive none
    off_map = np.isnan(p_me)
    motor_ok = motor_ok & ~off_map
    p_me = np.where(off_map, 0.0, p_me)
    p_need = p_me + side.aux_w
    wheel = np.where(moving, np.maximum(el.wheel_power_w(side, p_mm), side.demand_w), 0.0)
    return MotorNeed(p_mm, motor_ok, p_me, p_need, wheel)


def with_stage_time(message: str, side: el.ElectricSide) -> str:
    """The engine's "stage k: ..." with the model's time of that stage added [s]."""
    m = re.match(r"stage (\d+):", message)
    if not m or int(m.group(1)) >= side.n:
        return message
    k = int(m.group(1))
    t = side.prob.demand.time_s[side.stages.interval[k]]
    return f"stage {k} (t = {t:.0f} s):" + message[m.end() :]


def own_up_shortfall(sol: Solution, side: el.ElectricSide) -> Solution:
    """``sol`` telling the truth about a final SOC below the start (``electric``: a start
    within a grid step of the top of the window, whose shortfall is bought back in the
    operational cost): the terminal note says where the SOC ended and how far short, and the
    record gets the consumption corrected for the shortfall, valued as in the operational
    cost. Without a charger the price is fuel's (the engine's best fuel per stored joule),
    so the shortfall's cost over the fuel price is its equivalent fuel [L]; with one, the
    cost over the electricity price is the plug energy [kWh]. ``sol`` unchanged otherwise."""
    short_soc = float(sol.extra.get("final_shortfall_soc", 0.0) or 0.0)
    if short_soc <= 0:
        return sol
    eur = float(sol.extra["final_shortfall_eur"])
    eco = side.prob.economy
    per100 = 1e5 / side.prob.demand.distance_m
    nm = side.buffer.name
    final = float(sol.extra[f"final_soc_{nm}"])
    truth = (
        f"it ends at SOC {final:.4g}, {short_soc:.2g} below its start {side.x0:.4g} (within the "
        f"top grid step), the shortfall bought back at {eur:.3g} EUR in the operational cost"
    )
    extra = dict(sol.extra)
    fuel, elec = sol.fuel_l_per_100km, sol.electricity_kwh_per_100km
    # ``final_shortfall_eur`` is in EUR at the real prices (``electric.shortfall_eur``)
    if side.prob.charger is None and fuel is not None:
        corr = fuel + (eur / eco.fuel_eur_per_l * per100 if eco.fuel_eur_per_l > 0 else 0.0)
        extra["fuel_l_per_100km_soc_corrected"] = corr
        truth += (
            f"; fuel {fuel:.4g} L/100km as burnt, {corr:.4g} with the shortfall's equivalent "
            "fuel (at the engine's best fuel per stored joule)"
        )
    elif elec is not None:
        price = eco.electricity_eur_per_kwh
        corr = elec + (eur / price * per100 if price > 0 else 0.0)
        extra["electricity_kwh_per_100km_soc_corrected"] = corr
        truth += (
            f"; electricity {elec:.4g} kWh/100km as drawn, {corr:.4g} with the shortfall "
            "bought back through the charger"
        )
    # the note ``electric`` wrote promised an end at or above the start
    said = side.terminal_note.replace(" and ends at or above it", ", to end at or above it")
    extra["terminal"] = f"{said}; {truth}"
    message = sol.message.replace(side.terminal_note, extra["terminal"])
    if extra["terminal"] not in message:
        message = f"{message}; {truth}"
    return replace(sol, message=message, extra=extra)


# ---- solver.options.dp_losses: the raw efficiency maps instead of the fitted models ----


def dp_losses(study: Study) -> str:
    """``solver.options.dp_losses`` of the study: "model" (the fitted loss models, the
    default) or "map" (the components' raw efficiency maps, interpolated; docs/dp.md)."""
    return str(dict(study.solver.options or {}).get("dp_losses", "model"))


def loss_maps(
    study: Study, kinds: tuple[str, ...], file: str | None = None
) -> dict[str, InterpolatedEfficiencyMap]:
    """The components of types ``kinds`` whose loss is an ``efficiency_map``, as the maps the
    DP interpolates (rpm -> rad/s here, once), by component name; ConfigError at
    ``solver.options.dp_losses`` when none has a map (``dp_losses: map`` would change
    nothing)."""
    out: dict[str, InterpolatedEfficiencyMap] = {}
    given: list[str] = []
    for name, comp in study.components.items():
        if comp.type not in kinds:
            continue
        loss = getattr(comp, "loss", None)
        given.append(f"{name}: {getattr(loss, 'kind', 'none')}")
        if isinstance(loss, EfficiencyMap):
            if comp.type == "egu" and loss.speed_rpm[-1] <= 0:
                raise ConfigError(
                    "an EGU's efficiency map at 0 rpm has no power (P = w T = 0): the DP "
                    "cannot read a loss from it",
                    file=file,
                    path=f"components.{name}.loss.speed_rpm",
                    hint="give the speed the unit runs at on its optimal line",
                )
            out[name] = InterpolatedEfficiencyMap(
                np.asarray(loss.speed_rpm, float) * RPM,
                np.asarray(loss.torque_nm, float),
                np.asarray(loss.efficiency, float),
                engine=comp.type in ("engine", "egu"),
            )
    if not out:
        raise ConfigError(
            "dp_losses: map solves on the components' efficiency maps, but no component the "
            f"DP models has one ({', '.join(given) or 'none'}): there is no map to interpolate",
            file=file,
            path="solver.options.dp_losses",
            hint="give an engine's or a motor's loss as kind: efficiency_map, or drop "
            "dp_losses (the fitted models, dp_losses: model)",
        )
    return out
