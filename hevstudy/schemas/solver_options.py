"""``solver.options`` typed per method and DP formulation: unknown keys are errors.

The consumers (``powertrain.model``, ``convex.from_study``, ``dp.from_study``) read the
options as a mapping with their own defaults; the models here name every key they read, with
the same defaults (tests/test_hostile_inputs.py compares them), so that a typo such as
``penalty_kgg`` is refused instead of silently ignored.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Field, ValidationError, model_validator

from hevstudy.errors import ConfigError
from hevstudy.schemas.base import Model

#: the DP formulations a study can name in ``solver.formulation``: the topology formulations
#: generated from the study's powertrain model (``series``, ``parallel``: any study with fixed
#: sizes) and the papers' own (``dpm_parallel``, ``p2``, ``series_racing``)
DP_FORMULATIONS = ("series", "parallel", "dpm_parallel", "p2", "series_racing")
Formulation = Literal["series", "parallel", "dpm_parallel", "p2", "series_racing"]
#: the formulations built from the method-neutral model (the ones ``convex+dp`` can use)
MODEL_FORMULATIONS = ("series", "parallel")

#: the methods a job can use: ``convex+dp`` sizes by convex, then runs the DP on that design;
#: ``alternate`` goes on from there, re-sizing by convex on the DP's engine schedule (and gears)
#: and scheduling by DP on the new sizes until the cost stops falling; ``ecms`` a causal
#: controller tuned from the convex solution
Method = Literal["convex", "dp", "convex+dp", "alternate", "ecms"]
METHODS = ("convex", "dp", "convex+dp", "alternate", "ecms")
#: the methods that run both the convex program and the DP on the model
BOTH_METHODS = ("convex+dp", "alternate")


def default_formulation(topology: str) -> str:
    """The DP formulation of a topology when ``solver.formulation`` is omitted: the topology
    formulation built from the study's model."""
    return "parallel" if topology == "parallel" else "series"


def uses_dp(method: str) -> bool:
    """True for the methods that run a DP (``dp``, ``convex+dp``, ``alternate``; ``ecms`` for
    compare_dp)."""
    return method in ("dp", *BOTH_METHODS, "ecms")


def uses_convex(method: str) -> bool:
    """True for the methods that run the convex program (``convex``, ``convex+dp``,
    ``alternate``; ``ecms`` for its equivalence factor)."""
    return method in ("convex", *BOTH_METHODS, "ecms")


#: the description of the topology formulations' ``penalty_eur`` and the papers' ``penalty_g``
_INFEASIBLE_STEP = "Cost of an infeasible step, cap of the cost-to-go [EUR]."
_DP_INFINITY_G = "Finite 'infinity' of the DP [g]."


# The options that several methods and formulations read are declared once here, each a
# function of what differs between them (the default, the wording): same bounds, same schema.
def _points(default: int, description: str, *, le: int = 100_000) -> Any:
    """A grid or control-set size option: a whole number from 2 to ``le`` [-]."""
    return Field(default=default, ge=2, le=le, description=description)


def _brake_points(
    default: int, description: str = "Friction-brake columns on braking stages [-]."
) -> Any:
    """``brake_points``: friction-brake columns on braking stages, 1 to 1000 [-]."""
    return Field(default=default, ge=1, le=1000, description=description)


def _max_stage_s() -> Any:
    """``max_stage_s``: the longest DP stage of a standstill step [s]."""
    return Field(
        default=60.0,
        gt=0,
        le=86_400,
        description="Standstill steps longer than this are split into DP stages [s].",
    )


def _penalty(default: float, description: str) -> Any:
    """A DP's finite 'infinity' (``penalty_eur``, ``penalty_kg``, ``penalty_g``): positive."""
    return Field(default=default, gt=0, description=description)


def _final_soc_tolerance() -> Any:
    """``final_soc_tolerance`` of the papers' formulations: 0 to 0.1 [-]."""
    return Field(default=5e-4, ge=0, le=0.1, description="Tolerance on the final SOC window [-].")


class ConvexOptions(Model):
    """Options of the convex method."""

    reuse_compiled: bool = Field(
        default=True, description="Compile the problem structure once per worker and reuse it [-]."
    )
    clarabel: dict[str, Any] = Field(default={}, description="Settings passed to Clarabel.")
    ecos: dict[str, Any] = Field(default={}, description="Settings passed to ECOS.")
    osqp: dict[str, Any] = Field(default={}, description="Settings passed to OSQP.")


class AlternateOptions(Model):
    """Options of ``method: alternate`` (planner.alternate)."""

    alternate_max_rounds: int = Field(
        default=4,
        ge=1,
        le=20,
        description="Most DP-then-convex rounds after the threshold search [-].",
    )
    alternate_rel_tol: float = Field(
        default=1e-3,
        ge=0,
        le=0.1,
        description="Stop when a round lowers the total cost by less than this share [-].",
    )


class SeriesOptions(Model):
    """Options of the ``series`` topology formulation (built from the study's model)."""

    brake_points: int = _brake_points(
        20,
        "Friction-brake columns on braking stages (shares of the braking power "
        "the motor regenerates) [-].",
    )
    max_stage_s: float = _max_stage_s()
    penalty_eur: float = _penalty(1e4, _INFEASIBLE_STEP)
    soc_initial: float | None = Field(
        default=None,
        ge=0,
        le=1,
        description="Initial SOC when the buffer gives none; omitted = the window's middle [-].",
    )
    temperature_points: int = _points(
        21, "Pack temperature grid points when the battery has a thermal model [-].", le=10_000
    )


class EcmsOptions(Model):
    """Options of ``method: ecms`` (``solver.ecms``; docs/ecms.md)."""

    equivalence: Literal["convex", "bisection"] | float = Field(
        default="convex",
        description="Equivalence factor s0: convex (the convex solution's co-state of the "
        "buffer energy balance), bisection (charge-sustaining on the design cycle), or a "
        "number [J fuel per J stored].",
    )
    soc_feedback: float = Field(
        default=150.0,
        ge=0,
        le=1000,
        description="k of s = s0 + k (soc_ref - soc), soc_ref the initial SOC [per unit SOC].",
    )
    compare_dp: bool = Field(
        default=False, description="Also solve the DP optimum on the same study, and the gap [-]."
    )
    test_cycles: list[Annotated[str, Field(min_length=1, max_length=120)]] = Field(
        default=[],
        max_length=20,
        description="Shipped cycles to run the controller on with the same factor [-].",
    )
    min_on_s: float = Field(
        default=2.0,
        ge=0,
        le=3600,
        description="Least time the EGU stays on once started (against chattering) [s].",
    )
    control_points: int = _points(201, "EGU power points per step while on [-].")


class SeriesBuffersOptions(Model):
    """Options of the ``series`` formulation on a study with two buffers (the two-state DP,
    ``dp/formulations/buffers.py``)."""

    buffer_soc_points: tuple[
        Annotated[int, Field(ge=3, le=100_000)], Annotated[int, Field(ge=3, le=100_000)]
    ] = Field(default=(101, 51), description="SOC points of the first and the second buffer [-].")
    source_points: int = _points(21, "EGU (charging: charger) power points [-].")
    split_points: int = _points(
        21, "Power points of the buffer with the narrower power range (the split) [-]."
    )
    brake_points: int = _brake_points(10)
    max_stage_s: float = _max_stage_s()
    penalty_eur: float = _penalty(
        1e4, "Cost-to-go of a grid point without a feasible control [EUR]."
    )


class ParallelOptions(Model):
    """Options of the ``parallel`` topology formulation (built from the study's model)."""

    gears: Literal["free", "schedule"] = Field(
        default="free", description="free: gears chosen by the DP; schedule: the convex's sequence."
    )
    shifts: Literal["adjacent", "free"] = Field(
        default="adjacent", description="adjacent: one gear up or down per stage; free: any gear."
    )
    performance_engine: Literal["on", "free"] = Field(
        default="on", description="Engine over the performance run: on (as the convex) or free."
    )
    penalty_eur: float = _penalty(1e4, _INFEASIBLE_STEP)
    soc_initial: float | Literal["search", "middle"] = Field(
        default="search",
        description="Initial SOC when the battery gives none: a number [-], middle of the window, "
        "or search (the level of least cost, from coarse solves).",
    )
    brake_points: int = _brake_points(20)
    limit_levels: int = Field(
        default=10,
        ge=0,
        le=1000,
        description="SOC levels of the columns at the battery's current limits [-].",
    )
    max_stage_s: float = _max_stage_s()
    initial_gear: int = Field(
        default=1, ge=1, le=50, description="Gear before the first stage [-]."
    )
    parked_control_points: int = _points(26, "Charger power points on charging stages [-].")


class DpmParallelOptions(Model):
    """Options of the ``dpm_parallel`` formulation."""

    penalty_kg: float = _penalty(
        1000.0, "Finite 'infinity' of an infeasible step (DPM's MyInf) [kg]."
    )


class P2Options(Model):
    """Options of the ``p2`` formulation."""

    split_min: float = Field(
        default=-1.0,
        ge=-10.0,
        lt=1.0,
        description="Lowest torque-split factor u (u = 1: motor only) [-].",
    )
    penalty_g: float = _penalty(1e5, _DP_INFINITY_G)
    final_soc_tolerance: float = _final_soc_tolerance()


class PowerFollowerRule(Model):
    """Settings of the power-follower rule (``powertrain.rules.PowerFollower``)."""

    p_idle_kw: float = Field(default=20.0, description="EGU off for |P_req| up to this [kW].")
    p_full_kw: float = Field(default=60.0, description="EGU at p_high_kw above this request [kW].")
    p_high_kw: float = Field(default=40.0, description="EGU power at high requests [kW].")
    p_regen_kw: float = Field(default=25.0, description="EGU power while braking [kW].")
    k_soc_kw: float = Field(
        default=0.0, description="SOC correction k (soc_ref - SOC) [kW per unit SOC]."
    )
    soc_ref: float = Field(
        default=0.5, ge=0, le=1, description="SOC reference of the correction [-]."
    )


class ThermostatRule(Model):
    """Settings of the thermostat rule (``powertrain.rules.Thermostat``)."""

    soc_low: float = Field(default=0.3, ge=0, le=1, description="EGU on below this SOC [-].")
    soc_high: float = Field(default=0.5, ge=0, le=1, description="EGU off above this SOC [-].")
    power_kw: float = Field(default=40.0, ge=0, description="EGU power while on [kW].")


RULES: dict[str, type[Model]] = {"power_follower": PowerFollowerRule, "thermostat": ThermostatRule}


class SeriesRacingOptions(Model):
    """Options of the ``series_racing`` formulation."""

    ocv_exp_term: tuple[float, float] | None = Field(
        default=None,
        description="[a, b]: the OCV gets + a exp(b SOC), eq. (5)'s exponential [V], [-].",
    )
    ocv_table_points: int = _points(201, "Points of the OCV table over SOC [-].")
    # omitted means the default named; an explicit null is an error (the adapter reads a number)
    max_regen_kw: float = Field(  # type: ignore[assignment]  # omitted: the default named
        default=None, ge=0, description="Cap on regeneration; omitted = the motor's power [kW]."
    )
    penalty_g: float = _penalty(1e6, _DP_INFINITY_G)
    laps: int = Field(
        default=None,  # type: ignore[assignment]  # omitted: cycle.repeat
        ge=1,
        description="Laps in the cycle; omitted = cycle.repeat [-].",
    )
    target_laps: float | None = Field(default=None, gt=0, description="Endurance target [laps].")
    endurance_soc_floor: float = Field(  # type: ignore[assignment]  # omitted: soc_min
        default=None,
        ge=0,
        le=1,
        description="Endurance: lowest SOC; omitted = the battery's soc_min [-].",
    )
    endurance_soc_start: float = Field(  # type: ignore[assignment]  # omitted: soc_max
        default=None,
        ge=0,
        le=1,
        description="Endurance: starting SOC; omitted = the battery's soc_max [-].",
    )
    rule_kind: Literal["power_follower", "thermostat"] = Field(
        default="power_follower", description="The rule-based baseline."
    )
    rule: dict[str, Any] = Field(
        default={}, description="Settings of the baseline rule (by rule_kind)."
    )
    other_rules: dict[str, dict[str, Any]] = Field(
        default={}, description="More baselines: {rule kind: settings}."
    )
    final_soc_tolerance: float = _final_soc_tolerance()

    @model_validator(mode="after")
    def _rules(self) -> SeriesRacingOptions:
        _rule_settings(self.rule_kind, self.rule, "rule")
        for kind, settings in self.other_rules.items():
            if kind not in RULES:
                raise ValueError(
                    f"other_rules: unknown rule {kind!r}; expected one of {', '.join(RULES)}"
                )
            _rule_settings(kind, settings, f"other_rules.{kind}")
        return self


def _rule_settings(kind: str, settings: dict[str, Any], where: str) -> None:
    model = RULES[kind]
    unknown = sorted(set(settings) - set(model.model_fields))
    if unknown:
        raise ValueError(
            f"{where}: unknown setting {unknown[0]!r} of the {kind} rule; accepted: "
            + ", ".join(model.model_fields)
        )
    try:
        model.model_validate(settings)
    except ValidationError as exc:
        e = exc.errors(include_url=False)[0]
        loc = ".".join(str(x) for x in e["loc"])
        raise ValueError(f"{where}.{loc}: {e['msg']}") from None


#: the options model of each method / DP formulation
OPTIONS: dict[str, type[Model]] = {
    "convex": ConvexOptions,
    "alternate": AlternateOptions,
    "series": SeriesOptions,
    "series_buffers": SeriesBuffersOptions,
    "parallel": ParallelOptions,
    "dpm_parallel": DpmParallelOptions,
    "p2": P2Options,
    "series_racing": SeriesRacingOptions,
}


def check_options(options: dict[str, Any], kinds: list[str], *, file: str | None) -> None:
    """ConfigError for a key of ``solver.options`` that no method or formulation in ``kinds``
    reads (naming it and listing the accepted keys), or a value of the wrong type or range."""
    accepted: dict[str, str] = {}
    for kind in kinds:
        for key in OPTIONS[kind].model_fields:
            accepted.setdefault(key, kind)
    what = " and ".join(k if k == "convex" else f"the {k} formulation" for k in kinds)
    what = f"the {what} method" if kinds == ["convex"] else what
    for key in options:
        if key not in accepted:
            raise ConfigError(
                f"unknown option of {what}; accepted: {', '.join(accepted) or '(none)'}",
                file=file,
                path=f"solver.options.{str(key)[:60]}",
            )
    for kind in kinds:
        model = OPTIONS[kind]
        mine = {k: v for k, v in options.items() if k in model.model_fields}
        try:
            model.model_validate(mine)
        except ValidationError as exc:
            e = exc.errors(include_url=False)[0]
            loc = ".".join(str(x) for x in e["loc"])
            msg = str(e["msg"]).removeprefix("Value error, ")
            inp = e.get("input")
            got = (
                f" (got {str(inp)[:40]!r})"
                if inp is not None and not isinstance(inp, (dict, list))
                else ""
            )
            raise ConfigError(
                f"{msg}{got}", file=file, path="solver.options" + (f".{loc}" if loc else "")
            ) from None
