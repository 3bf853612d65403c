"""``solver.options`` typed per method and DP formulation: unknown keys are errors.

The consumers (``powertrain.model``, ``convex.from_study``, ``dp.from_study``) read the
options as a mapping with their own defaults; the models here name every key they read, with
the same defaults (tests/test_hostile_inputs.py compares them), so that a typo such as
``penalty_kgg`` is refused instead of silently ignored.
"""

from __future__ import annotations

import difflib
import math
import textwrap
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, ValidationError, model_validator

from hevstudy.errors import ConfigError
from hevstudy.schemas.base import Model

#: the DP formulations a study can name in ``solver.formulation``: the topology formulations
#: generated from the study's powertrain model (any study with fixed sizes)
DP_FORMULATIONS = ("series", "parallel", "power_split")
#: formulations of their own that were removed (issue 25, "one DP world";
#: docs/dp_formulations.md), and what their studies use instead
REMOVED_FORMULATIONS: dict[str, str] = {
    "dpm_parallel": "its studies run on the parallel formulation built from the model; write "
    "formulation: parallel or omit it (docs/dp_formulations.md)",
    "p2": "its studies run on the parallel formulation built from the model; write "
    "formulation: parallel or omit it (docs/dp_formulations.md)",
    "series_racing": "the series racing car is an ordinary series study now: omit "
    "solver.formulation (the series DP built from the model); its rule-based baselines, "
    "endurance run and energy balance are the series DP's (solver.rule_based, "
    "solver.options.target_laps; configs/series_racing_dp.yaml, docs/dp.md)",
}


def check_removed_formulation(value: Any) -> Any:
    """``solver.formulation``'s value, or a ValueError saying what replaced a removed one."""
    if isinstance(value, str) and value in REMOVED_FORMULATIONS:
        raise ValueError(f"the {value} formulation was removed; {REMOVED_FORMULATIONS[value]}")
    return value


Formulation = Annotated[
    Literal["series", "parallel", "power_split"],
    BeforeValidator(check_removed_formulation),
]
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
    if topology in ("parallel", "power_split"):
        return topology
    return "series"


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


#: what ``dp_losses`` takes: the fitted loss models, or the components' raw efficiency maps
DpLosses = Literal["model", "map"]
#: the formulations that read ``dp_losses`` (docs/dp.md, "Losses from the raw map")
DP_LOSSES_KINDS = ("series", "parallel")


def _dp_losses() -> Any:
    """``dp_losses``: the losses the DP solves on."""
    return Field(
        default="model",
        description="model: the fitted loss models (as the convex method); map: the "
        "components' efficiency maps, interpolated bilinearly (docs/dp.md).",
    )


def _check_dp_losses(options: dict[str, Any], kinds: list[str], file: str | None) -> None:
    """ConfigError at ``solver.options.dp_losses`` when nothing in ``kinds`` reads it: a
    method without a DP, or a DP formulation with a loss model of its own."""
    if "dp_losses" not in options or any(k in DP_LOSSES_KINDS for k in kinds):
        return
    dps = [k for k in kinds if k not in ("convex", "alternate")]
    if not dps:
        why = "this study's method runs no DP (method convex)"
        hint = "use method: dp (or convex+dp), or drop dp_losses"
    else:
        what = "two-buffer series" if dps[0] == "series_buffers" else dps[0]
        why = f"the {what} DP does not read it (only the one-buffer series and the parallel DP do)"
        hint = "drop dp_losses"
    raise ConfigError(
        f"dp_losses chooses the losses the DP solves on, but {why}",
        file=file,
        path="solver.options.dp_losses",
        hint=hint,
    )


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
    catalyst_temperature_points: int = _points(
        41,
        "Catalyst temperature grid points of the cold-start DP (emissions.catalyst) [-].",
        le=10_000,
    )
    dp_losses: DpLosses = _dp_losses()
    final_soc_tolerance: float = _final_soc_tolerance()
    # the rule-based baselines of solver.rule_based and the endurance run (docs/dp.md)
    rule_kind: Literal["power_follower", "thermostat"] = Field(
        default="power_follower",
        description="The rule-based baseline of solver.rule_based (powertrain/rules.py).",
    )
    rule: dict[str, Any] = Field(
        default={}, description="Settings of the baseline rule (by rule_kind) [kW, -]."
    )
    other_rules: dict[str, dict[str, Any]] = Field(
        default={}, description="More baselines: {rule kind: settings}."
    )
    laps: int | None = Field(
        default=None, ge=1, description="Laps in the cycle; omitted = cycle.repeat [-]."
    )
    target_laps: float | None = Field(
        default=None,
        gt=0,
        le=1e4,
        description="Endurance target; omitted = no endurance run [laps].",
    )
    endurance_soc_start: float | None = Field(
        default=None,
        ge=0,
        le=1,
        description="Endurance: the SOC the laps start from; omitted = the buffer's soc_max [-].",
    )
    endurance_soc_floor: float | None = Field(
        default=None,
        ge=0,
        le=1,
        description="Endurance: the SOC the laps end at; omitted = the buffer's soc_min [-].",
    )

    @model_validator(mode="after")
    def _rules(self) -> SeriesOptions:
        _rule_settings(self.rule_kind, self.rule, "rule")
        for kind, settings in self.other_rules.items():
            if kind not in RULES:
                raise ValueError(
                    f"other_rules: unknown rule {kind!r}; expected one of {', '.join(RULES)}"
                )
            _rule_settings(kind, settings, f"other_rules.{kind}")
        start, floor = self.endurance_soc_start, self.endurance_soc_floor
        if start is not None and floor is not None and not floor < start:
            raise ValueError(
                f"endurance_soc_floor {floor} must lie below endurance_soc_start {start}"
            )
        return self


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
    dp_losses: DpLosses = _dp_losses()
    final_soc_tolerance: float = _final_soc_tolerance()


class PowerSplitOptions(Model):
    """Options of the ``power_split`` topology formulation (``dp/formulations/power_split.py``)."""

    engine_speed_points: int = _points(24, "Engine speed grid points, idle to top speed [-].")
    engine_torque_points: int = _points(20, "Engine torque grid points, 0 to its limit [-].")
    penalty_eur: float = _penalty(1e4, _INFEASIBLE_STEP)
    soc_initial: float | None = Field(
        default=None,
        description="Initial SOC when the battery gives none [-] (default: the window's middle).",
    )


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
    "power_split": PowerSplitOptions,
}


def check_options(options: dict[str, Any], kinds: list[str], *, file: str | None) -> None:
    """ConfigError for a key of ``solver.options`` that no method or formulation in ``kinds``
    reads (naming it and listing the accepted keys), or a value of the wrong type or range."""
    accepted: dict[str, str] = {}
    for kind in kinds:
        for key in OPTIONS[kind].model_fields:
            accepted.setdefault(key, kind)
    _check_dp_losses(options, kinds, file)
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
    if "convex" in kinds:
        for backend in BACKENDS:
            if backend in options:
                check_solver_settings(backend, options[backend], file=file)


# -------------------------------------------------------------------------------------------
# settings of the convex solvers: solver.options.clarabel, .ecos, .osqp
# -------------------------------------------------------------------------------------------
#
# cvxpy hands these mappings to the solver unchecked (``Problem.solve(**settings)``), so a key
# or value the solver refuses used to pass ``validate`` and end the run in an internal error
# (``max_iter: abc``, ``max_iter: -1``, ``foo: 1``; issue 22). They are checked here instead,
# with the keys and types taken from the installed solvers wherever they expose them:
#
# * Clarabel: every attribute of ``clarabel.DefaultSettings()``, typed by its default value
#   (bool, float, str, a list of ints); its whole numbers are Rust ``u32`` (the binding refuses
#   -1 with an OverflowError, measured on 0.11.1). A string setting and then the settings as a
#   whole are put to Clarabel itself, which builds a one-variable solver with them: it refuses
#   what it does not know (``direct_solve_method: mkl`` where this build has no MKL).
# * ECOS: its C extension does not list its keywords; they are the documented ones of
#   ``ecos.solve`` (ecos-python README), without the mixed-integer ones (the tool's programs have
#   no integer variables). ECOS refuses a tolerance <= 0 ("must be a positive float") and a
#   negative count; the settings are then put to ECOS on a one-variable program.
# * OSQP: every attribute of ``osqp.ext_builtin.OSQPSettings`` (what ``OSQP.update_settings``
#   accepts), with the two enumerations spelt as the Python interface takes them
#   (``solver_type``, ``cg_preconditioner``); the ranges are those of OSQP 1.x's C
#   ``validate_settings`` (OSQP prints its refusal instead of raising a message, so it is not
#   asked here).
#
# ``verbose`` is the tool's to set (off; the API's ``verbose=True``): cvxpy passes it beside
# the settings, and a second one ends in a TypeError.

#: the settings the tool sets itself
TOOL_SET_SETTINGS = ("verbose",)
#: the convex solvers that take ``solver.options.<name>``
BACKENDS = ("clarabel", "ecos", "osqp")

_U32 = 2**32 - 1
_I32 = 2**31 - 1


class Setting:
    """One solver setting: its kind, default and range; ``problem`` says what is wrong with a
    value (None when it is right)."""

    def __init__(
        self,
        kind: str,
        default: Any,
        *,
        ge: float | None = None,
        gt: float | None = None,
        le: float | None = None,
        lt: float | None = None,
        choices: tuple[Any, ...] | None = None,
        length: int | None = None,
    ) -> None:
        self.kind, self.default = kind, default
        self.ge, self.gt, self.le, self.lt = ge, gt, le, lt
        self.choices, self.length = choices, length

    def expected(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join("null" if c is None else str(c) for c in self.choices)
        noun = {
            "bool": "true or false",
            "int": "a whole number",
            "float": "a number",
            "str": "a string",
            "ints": f"a list of {self.length} whole numbers",
        }[self.kind]
        fmt = "d" if self.kind in ("int", "ints") else "g"
        bounds = [
            f"{op} {bound:{fmt}}"
            for op, bound in ((">", self.gt), (">=", self.ge), ("<", self.lt), ("<=", self.le))
            if bound is not None
        ]
        return noun + (" " + " and ".join(bounds) if bounds else "")

    def _in_range(self, v: float) -> bool:
        return not (
            (self.ge is not None and v < self.ge)
            or (self.gt is not None and v <= self.gt)
            or (self.le is not None and v > self.le)
            or (self.lt is not None and v >= self.lt)
        )

    def problem(self, v: Any) -> str | None:
        if self.choices is not None:
            return None if v in self.choices else self.expected()
        ok: bool
        if self.kind == "bool":
            ok = isinstance(v, bool)
        elif self.kind == "int":
            ok = isinstance(v, int) and not isinstance(v, bool) and self._in_range(v)
        elif self.kind == "float":
            ok = (
                isinstance(v, (int, float))
                and not isinstance(v, bool)
                and math.isfinite(v)
                and self._in_range(float(v))
            )
        elif self.kind == "str":
            ok = isinstance(v, str)
        else:  # ints: a list of whole numbers of a fixed length
            ok = (
                isinstance(v, list)
                and len(v) == self.length
                and all(isinstance(x, int) and not isinstance(x, bool) for x in v)
                and all(self._in_range(x) for x in v)
            )
        return None if ok else self.expected()


# Ranges of Clarabel's settings. Clarabel checks no number (a negative tolerance ran to
# "AlmostSolved", a step fraction of 2 to "NumericalError", measured): these are the domains
# its documentation gives them (clarabel.org, "Settings": tolerances, regularisation
# constants, step lengths as fractions of the step to the boundary, a time limit in seconds).
_CLARABEL_RANGES: dict[str, dict[str, Any]] = {
    **{
        k: {"gt": 0.0}
        for k in (
            "tol_gap_abs",
            "tol_gap_rel",
            "tol_feas",
            "tol_infeas_abs",
            "tol_infeas_rel",
            "tol_ktratio",
            "reduced_tol_gap_abs",
            "reduced_tol_gap_rel",
            "reduced_tol_feas",
            "reduced_tol_infeas_abs",
            "reduced_tol_infeas_rel",
            "reduced_tol_ktratio",
            "equilibrate_min_scaling",
            "equilibrate_max_scaling",
            "iterative_refinement_stop_ratio",
            "time_limit",
        )
    },
    **{
        k: {"ge": 0.0}
        for k in (
            "static_regularization_constant",
            "static_regularization_proportional",
            "dynamic_regularization_eps",
            "dynamic_regularization_delta",
            "iterative_refinement_reltol",
            "iterative_refinement_abstol",
        )
    },
    **{
        k: {"gt": 0.0, "le": 1.0}
        for k in (
            "max_step_fraction",
            "linesearch_backtrack_step",
            "min_switch_step_length",
            "min_terminate_step_length",
        )
    },
}

#: the values Clarabel's documentation gives its string settings; ``_clarabel_choices`` keeps
#: those the installed build takes (faer, MKL and Panua Pardiso are build features)
_CLARABEL_STRINGS: dict[str, tuple[str, ...]] = {
    "direct_solve_method": ("auto", "qdldl", "faer", "mkl", "panua", "cudss"),
    "chordal_decomposition_merge_method": ("none", "parent_child", "clique_graph"),
}


def _clarabel_probe(settings: dict[str, Any]) -> str | None:
    """Clarabel's own refusal of ``settings`` (None if it builds a solver with them): a
    one-variable LP, min x s.t. x >= 0, which costs microseconds."""
    import clarabel
    import numpy as np
    import scipy.sparse as sp

    s = clarabel.DefaultSettings()
    s.verbose = False
    for k, v in settings.items():
        setattr(s, k, v)
    try:
        clarabel.DefaultSolver(
            sp.csc_matrix((1, 1)),
            np.array([1.0]),
            sp.csc_matrix(np.array([[-1.0]])),
            np.array([0.0]),
            [clarabel.NonnegativeConeT(1)],
            s,
        )
    except Exception as exc:  # Clarabel raises a bare Exception("Bad settings: ...")
        return str(exc)[:200]
    return None


_SPECS: dict[str, dict[str, Setting]] = {}


def _clarabel_specs() -> dict[str, Setting]:
    import clarabel

    defaults = clarabel.DefaultSettings()
    out: dict[str, Setting] = {}
    for name in dir(defaults):
        value = getattr(defaults, name)
        if name.startswith("_") or callable(value) or name in TOOL_SET_SETTINGS:
            continue
        rng = _CLARABEL_RANGES.get(name, {})
        if isinstance(value, bool):
            out[name] = Setting("bool", value)
        elif isinstance(value, int):
            out[name] = Setting("int", value, ge=0, le=_U32)
        elif isinstance(value, float):
            out[name] = Setting("float", value, **rng)
        elif isinstance(value, str):
            known = _CLARABEL_STRINGS.get(name)
            choices = (
                tuple(c for c in known if _clarabel_probe({name: c}) is None) if known else None
            )
            out[name] = Setting("str", value, choices=choices)
        elif isinstance(value, list):  # pardiso_iparm: Pardiso's 64 integer parameters (i32)
            out[name] = Setting("ints", value, ge=-(2**31), le=_I32, length=len(value))
    return out


def _ecos_specs() -> dict[str, Setting]:
    # ECOS's defaults (ecos.h); a count is a C int
    out = {
        k: Setting("float", d, gt=0.0)
        for k, d in (
            ("feastol", 1e-8),
            ("abstol", 1e-8),
            ("reltol", 1e-8),
            ("feastol_inacc", 1e-4),
            ("abstol_inacc", 5e-5),
            ("reltol_inacc", 5e-5),
        )
    }
    out["max_iters"] = Setting("int", 100, ge=0, le=_I32)
    out["nitref"] = Setting("int", 9, ge=0, le=_I32)
    return out


def _ecos_probe(settings: dict[str, Any]) -> str | None:
    """ECOS's own refusal of ``settings``: a one-variable LP solved with them."""
    import ecos
    import numpy as np
    import scipy.sparse as sp

    try:
        ecos.solve(
            np.array([1.0]),
            sp.csc_matrix(np.array([[-1.0]])),
            np.array([0.0]),
            {"l": 1, "q": [], "e": 0},
            verbose=False,
            **settings,
        )
    except (TypeError, ValueError) as exc:
        return str(exc)[:200]
    return None


#: OSQP 1.x ``validate_settings``: the settings it holds to 0/1 (typed true/false here), and the
#: bounds of the others
_OSQP_FLAGS = (
    "polishing",
    "warm_starting",
    "rho_is_vec",
    "scaled_termination",
    "check_dualgap",
    "allocate_solution",
)
_OSQP_RANGES: dict[str, dict[str, Any]] = {
    "rho": {"gt": 0.0},
    "sigma": {"gt": 0.0},
    "alpha": {"gt": 0.0, "lt": 2.0},
    "cg_tol_fraction": {"gt": 0.0, "lt": 1.0},
    "adaptive_rho_fraction": {"gt": 0.0},
    "adaptive_rho_tolerance": {"ge": 1.0},
    "eps_abs": {"ge": 0.0},
    "eps_rel": {"ge": 0.0},
    "eps_prim_inf": {"gt": 0.0},
    "eps_dual_inf": {"gt": 0.0},
    "time_limit": {"gt": 0.0},
    "delta": {"gt": 0.0},
    "max_iter": {"gt": 0},
    "cg_max_iter": {"gt": 0},
    "cg_tol_reduction": {"gt": 0},
    "scaling": {"ge": 0},
    "adaptive_rho_interval": {"ge": 0},
    "check_termination": {"ge": 0},
    "polish_refine_iter": {"ge": 0},
    "device": {"ge": 0},
    # 0 off, 1 every adaptive_rho_interval iterations, 2 by time, 3 by KKT error; OSQP refused
    # 4 ("adaptive_rho not a valid choice", measured on 1.1.3)
    "adaptive_rho": {"ge": 0, "le": 3},
    "profiler_level": {"ge": 0, "le": 2},
}
#: OSQPSettings' enumerations: the Python interface takes them by these names instead
_OSQP_ENUMS = ("linsys_solver", "cg_precond")


def _osqp_specs() -> dict[str, Setting]:
    import osqp
    from osqp import ext_builtin

    defaults = ext_builtin.OSQPSettings()
    ext_builtin.osqp_set_default_settings(defaults)
    out: dict[str, Setting] = {}
    for name in dir(defaults):
        if name.startswith("_") or name in TOOL_SET_SETTINGS or name in _OSQP_ENUMS:
            continue
        value = getattr(defaults, name)
        if callable(value):
            continue
        rng = _OSQP_RANGES.get(name, {})
        if name in _OSQP_FLAGS:
            out[name] = Setting("bool", bool(value))
        elif isinstance(value, int):
            rng = {"ge": -(2**31), "le": _I32, **rng}
            out[name] = Setting("int", value, **rng)
        elif isinstance(value, float):
            out[name] = Setting("float", value, **rng)
    # the indirect (conjugate gradient) solver only where the algebra has one (the builtin
    # algebra of the osqp wheel has not: "linsys_solver not recognized", measured)
    solver = osqp.OSQP()
    types = ["direct"]
    if solver.has_capability("OSQP_CAPABILITY_INDIRECT_SOLVER"):
        types.append("indirect")
    out["solver_type"] = Setting("str", "direct", choices=tuple(types))
    out["cg_preconditioner"] = Setting("str", "diagonal", choices=("diagonal", None))
    return out


def solver_settings(backend: str) -> dict[str, Setting]:
    """The settings ``solver.options.<backend>`` may give, by name, from the installed solver
    (read once per process)."""
    if backend not in _SPECS:
        maker = {"clarabel": _clarabel_specs, "ecos": _ecos_specs, "osqp": _osqp_specs}[backend]
        _SPECS[backend] = maker()
    return _SPECS[backend]


def check_solver_settings(
    backend: str, settings: Any, *, file: str | None, at: str | None = None
) -> None:
    """ConfigError for a setting of ``backend`` that the solver does not have (naming it and
    listing the valid ones) or a value of the wrong type or range (saying what it expects).
    ``at`` is the field path of the mapping (default ``solver.options.<backend>``)."""
    at = at or f"solver.options.{backend}"
    if not isinstance(settings, dict):
        raise ConfigError(f"expected a mapping of {backend} settings", file=file, path=at)
    specs = solver_settings(backend)
    for key, value in settings.items():
        spec = specs.get(key) if isinstance(key, str) else None
        if spec is None:
            if key in TOOL_SET_SETTINGS:
                raise ConfigError(
                    f"{key} is not a setting a study gives: the tool passes it to {backend} "
                    "itself (solver output off)",
                    file=file,
                    path=f"{at}.{key}",
                )
            near = difflib.get_close_matches(str(key), list(specs), n=1)
            raise ConfigError(
                f"unknown {backend} setting"
                + (f" (did you mean {near[0]}?)" if near else "")
                + f"; the {len(specs)} valid ones are listed below",
                file=file,
                path=f"{at}.{str(key)[:60]}",
                hint="valid: " + "\n    ".join(textwrap.wrap(", ".join(sorted(specs)), 96)),
            )
        bad = spec.problem(value)
        if bad is not None:
            got = repr(value) if not isinstance(value, (dict, list)) else type(value).__name__
            raise ConfigError(
                f"expected {bad} (got {got[:40]}; {backend}'s default: {spec.default!r:.40})",
                file=file,
                path=f"{at}.{key}",
            )
    probe = {"clarabel": _clarabel_probe, "ecos": _ecos_probe}.get(backend)
    refused = probe(dict(settings)) if probe is not None and settings else None
    if refused is not None:
        raise ConfigError(f"{backend} refuses these settings: {refused}", file=file, path=at)


def power_split_options(study: Any) -> dict[str, Any]:
    """The power_split formulation's options (``PowerSplitOptions``) of a study, defaults
    filled in (the DP and ECMS read the same grid)."""
    given = dict(study.solver.options or {})
    fields = PowerSplitOptions.model_fields
    return PowerSplitOptions(**{k: v for k, v in given.items() if k in fields}).model_dump()
