"""The study file: what a user writes, validated. Units converted by the consumers, once."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from hevstudy.errors import ConfigError
from hevstudy.schemas.base import Model, NonNegFloat, PositiveFloat
from hevstudy.schemas.components import Component
from hevstudy.schemas.economy import Charging, Emissions, Objective, Performance, Prices
from hevstudy.schemas.limits import Limits
from hevstudy.schemas.solver_options import EcmsOptions, Formulation, Method
from hevstudy.schemas.vehicle import Vehicle

#: longest study, scenario or component name [characters]
MAX_NAME_CHARS = 120
#: longest path of a file a study names [characters]
MAX_PATH_CHARS = 1000
Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME_CHARS)]


class BusLine(Model):
    """A bus route made by the bus-line builder: stops, cruise, accelerations, altitude, chargers."""

    stop_positions_m: list[Annotated[float, Field(ge=0, le=1e6)]] = Field(
        min_length=2,
        max_length=10_000,
        description="Distance of each stop from the start; the first is 0 [m].",
    )
    dwell_s: NonNegFloat | list[NonNegFloat] = Field(
        default=15.0, description="Standstill at each stop (a list: one per stop) [s]."
    )
    cruise_speed_kmh: float = Field(gt=0, le=500, description="Cruise speed between stops [km/h].")
    accel_mps2: float = Field(
        default=1.0, ge=0.01, le=20, description="Acceleration from a stop [m/s^2]."
    )
    decel_mps2: float = Field(
        default=1.0, ge=0.01, le=20, description="Deceleration into a stop [m/s^2]."
    )
    altitude_distance_m: list[NonNegFloat] = Field(
        default=[], description="Altitude profile: distances [m]."
    )
    altitude_m: list[float] = Field(default=[], description="Altitude profile: altitudes [m].")
    dt_s: float = Field(default=1.0, ge=0.001, le=3600, description="Time step [s].")

    @model_validator(mode="after")
    def _check(self) -> BusLine:
        p = self.stop_positions_m
        if p[0] != 0:
            raise ValueError("the first stop must be at 0 m (the departure terminal)")
        if any(b <= a for a, b in zip(p, p[1:])):
            raise ValueError("stop_positions_m must be strictly increasing")
        if isinstance(self.dwell_s, list) and len(self.dwell_s) != len(p):
            raise ValueError(f"dwell_s has {len(self.dwell_s)} values for {len(p)} stops")
        if len(self.altitude_distance_m) != len(self.altitude_m):
            raise ValueError("altitude_distance_m and altitude_m must have equal lengths")
        return self


class Parking(Model):
    """A standstill inserted into the cycle at a moment the vehicle stands still."""

    at_s: NonNegFloat = Field(description="Cycle time at which the parking starts [s].")
    duration_s: PositiveFloat = Field(description="Length of the parking [s].")
    charging: bool = Field(default=True, description="Whether a charger is connected [-].")
    dt_s: Annotated[float, Field(ge=0.001)] | None = Field(
        default=None, description="Time step inside the parking; omitted = one step [s]."
    )


class CycleSpec(Model):
    """Which drive cycle, and what to do with it. Exactly one of name, file, bus_line."""

    name: Annotated[str, Field(max_length=MAX_NAME_CHARS)] | None = Field(
        default=None, description="A shipped cycle (hevstudy cycles list)."
    )
    file: Annotated[str, Field(max_length=MAX_PATH_CHARS)] | None = Field(
        default=None, description="A CSV file, relative to the study file."
    )
    bus_line: BusLine | None = None
    repeat: Annotated[int, Field(ge=1)] = Field(default=1, description="Repetitions [-].")
    dt_s: Annotated[float, Field(ge=0.001)] | None = Field(
        default=None, description="Resample to this time step [s]."
    )
    parking: list[Parking] = Field(default=[], description="Parking periods to insert.")
    standstill_max_dt_s: Annotated[float, Field(ge=0)] | None = Field(
        default=None,
        description=(
            "Merge the steps of every standstill (after charging marks) into steps of at most "
            "this length [s]; 0 = never merge; omitted = merge (120 s) only where it is exact: "
            "the convex method with constant-OCV buffers. See docs/cycles.md."
        ),
    )
    # Cleaning a measured trace (docs/cycles.md, "Measured traces"): all off by default.
    # The bounds: a window longer than 60 s or 10 km, or a clip of more than 10 km/h, no longer
    # removes noise but the driving itself.
    smooth_speed_s: Annotated[float, Field(gt=0, le=60)] | None = Field(
        default=None,
        description=(
            "Smooth the file's speed by a centred moving average over this many seconds "
            "(1-3 s for a 10 Hz logger); omitted = no smoothing [s]."
        ),
    )
    smooth_altitude_m: Annotated[float, Field(gt=0, le=10_000)] | None = Field(
        default=None,
        description=(
            "Smooth the file's altitude by a centred moving average over this distance before "
            "the grade is derived from it (100-300 m for GPS altitude); omitted = none [m]."
        ),
    )
    clip_negative_speed_kmh: Annotated[float, Field(ge=0, le=10)] = Field(
        default=0.0,
        description=(
            "Set the file's negative speeds down to minus this to 0 (a sensor's noise around "
            "standstill); more negative ones are still refused; 0 = none [km/h]."
        ),
    )

    @model_validator(mode="after")
    def _one_source(self) -> CycleSpec:
        given = [k for k in ("name", "file", "bus_line") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(
                "give exactly one of name, file, bus_line"
                + (f" (got {', '.join(given)})" if given else "")
            )
        cleaning = [
            k for k in ("smooth_speed_s", "smooth_altitude_m") if getattr(self, k) is not None
        ] + (["clip_negative_speed_kmh"] if self.clip_negative_speed_kmh else [])
        if self.bus_line is not None and cleaning:
            raise ValueError(
                f"{', '.join(cleaning)} cleans a cycle read from a file (name or file); "
                "the bus-line builder's cycle has no noise"
            )
        return self


#: most cycles one study may weigh together (``cycles:``)
MAX_CYCLES = 50
#: the weights of ``cycles:`` must sum to 1 within this [-]
WEIGHT_SUM_TOLERANCE = 1e-9


class WeightedCycle(CycleSpec):
    """One cycle of ``cycles:``: a cycle spec, its share of the yearly distance and its name."""

    weight: float = Field(
        ge=0, le=1, description="Share of the yearly distance driven on this cycle [-]."
    )
    label: Name | None = Field(
        default=None,
        description=(
            "The cycle's name in the record and in trajectory file names; omitted = the "
            "shipped cycle's name, the file's stem or 'bus_line' (then '-2', '-3', ... on repeats)."
        ),
    )

    def default_label(self) -> str:
        """The label given, else the shipped cycle's name, the file's stem or ``bus_line``."""
        if self.label:
            return self.label
        if self.name:
            return self.name
        if self.file:
            return self.file.replace("\\", "/").rsplit("/", 1)[-1].rsplit(".", 1)[0] or "file"
        return "bus_line"


def cycle_labels(cycles: list[WeightedCycle]) -> list[str]:
    """Unique names of ``cycles`` in order (``default_label``, repeats numbered ``-2``, ``-3``)."""
    out: list[str] = []
    for c in cycles:
        base = c.default_label()
        name, k = base, 1
        while name in out:
            k += 1
            name = f"{base}-{k}"
        out.append(name)
    return out


class Solver(Model):
    """Solver options; each field applies to the method named in its description."""

    backend: Literal["clarabel", "ecos", "osqp"] = Field(
        default="clarabel", description="Convex: the conic/QP solver."
    )
    engine_on_thresholds_kw: Annotated[list[float], Field(min_length=1, max_length=200)] | None = (
        Field(
            default=None,
            description=(
                "Convex: the coarse scan of baseline-vehicle power thresholds above which the engine "
                "runs; the search then refines around the cheapest (docs/convex.md) [kW]. Omitted = "
                "11 thresholds from 0 to the peak baseline power plus never on."
            ),
        )
    )
    accept_inaccurate: bool = Field(
        default=False,
        description=(
            "Convex: count the solver's 'optimal_inaccurate' (an accuracy warning) as a result in "
            "reports and the exit code; the status stays optimal_inaccurate. Default: a failure."
        ),
    )
    soc_points: Annotated[int, Field(ge=3, le=1_000_000)] = Field(
        default=401, description="DP: SOC grid points [-]."
    )
    control_points: Annotated[int, Field(ge=2, le=1_000_000)] = Field(
        default=101, description="DP: grid points of the continuous control [-]."
    )
    terminal: Literal["boundary_line", "penalty"] = Field(
        default="boundary_line", description="DP: terminal-constraint method."
    )
    final_soc_min: float | None = Field(default=None, description="DP: final SOC window low [-].")
    final_soc_max: float | None = Field(default=None, description="DP: final SOC window high [-].")
    final_soc_targets: list[Annotated[float, Field(ge=0, le=1)]] = Field(
        default=[],
        max_length=100,
        description="DP: extra final-SOC targets solved from one backward pass [-].",
    )
    formulation: Formulation | None = Field(
        default=None,
        description="DP: model variant: series, parallel or power_split (generated from the "
        "study's components, the same model as the convex method; omitted = the study's "
        "topology).",
    )
    rule_based: bool = Field(
        default=False,
        description="DP (one-buffer series): also simulate a rule-based controller as a "
        "baseline (solver.options.rule_kind, rule, other_rules), with the DP at its final SOC.",
    )
    options: dict[str, Any] = Field(
        default={},
        description=(
            "Options of the method and DP formulation, typed per method (unknown keys are errors; "
            "docs/study-format.md lists them): convex: reuse_compiled, and a mapping under each "
            "backend's name passed to that solver, checked against the installed solver's "
            "settings (e.g. clarabel: {iterative_refinement_enable: true}); DP: the formulation's options (penalty_eur, gears, dp_losses, ...)."
        ),
    )
    ecms: EcmsOptions = Field(
        default=EcmsOptions(),
        description="ECMS: the equivalence factor, SOC feedback, DP comparison, test cycles.",
    )


class Sweep(Model):
    """What varies between jobs. ``scenarios``: named sets of overrides by field path;
    ``grid``: lists of values per field path, combined as a cartesian product (or zipped)."""

    scenarios: dict[Name, dict[str, Any]] = Field(
        default={}, description="name -> {field.path: value}."
    )
    grid: dict[str, Any] = Field(
        default={},
        description="field.path -> list of values, or {start, stop, num} (linear range).",
    )
    combine: Literal["product", "zip"] = Field(
        default="product", description="How grid lists combine."
    )
    methods: list[Method] = Field(default=[], description="Run every job with each method.")


class Study(Model):
    """A hevstudy study file."""

    name: Name = Field(description="Study name; also the default output folder out/<name>.")
    description: str = ""
    topology: Literal["series", "parallel", "electric", "conventional", "power_split"] = Field(
        description=(
            "series (engine-generator unit, motor, buffers), parallel (engine and motor on the "
            "gearbox input, battery), electric (battery-electric: motor, buffers, charger; no "
            "engine; sized by method convex) or conventional (engine and stepped gearbox only; "
            "no motor, no battery: the baseline of a hybrid study) or power_split (one planetary: "
            "engine on the carrier, MG1 on the sun, the ring and MG2 to the final drive; "
            "method dp)."
        )
    )
    method: Method = Field(
        default="convex",
        description="convex (sizes and energy management), dp (energy management of fixed "
        "sizes), convex+dp (sizes by convex, then the DP on that design as a check), "
        "alternate (convex sizing and DP engine schedule in turn until the cost stops falling) "
        "or ecms (a causal equivalent-consumption controller on fixed sizes).",
    )
    vehicle: Vehicle
    components: dict[Name, Component] = Field(description="Components by name.")
    prices: Prices = Prices()
    charging: Charging = Charging()
    emissions: Emissions = Field(
        default=Emissions(),
        description="Carbon content of the fuel for the records' CO2 (docs/results.md).",
    )
    objective: Objective = Field(
        default="cost",
        description=(
            "What every method minimises: cost (operational cost, CO2 price included, plus "
            "prices.component_cost_weight x component cost; the default), fuel (fuel mass "
            "only: no component or electricity cost), co2 (CO2 on emissions.basis), or a "
            "weighted sum {cost_per_eur, fuel_per_kg, co2_per_kg}; the record reports the "
            "costs, fuel and CO2 either way, and objective_value (docs/study-format.md)."
        ),
    )
    performance: Performance = Performance()
    cycle: CycleSpec | None = Field(
        default=None, description="The drive cycle (or give cycles: several, weighted)."
    )
    cycles: Annotated[list[WeightedCycle], Field(min_length=1, max_length=MAX_CYCLES)] | None = (
        Field(
            default=None,
            description=(
                "Several cycles instead of cycle: one design over all of them, each cycle's "
                "operating cost weighted by its share of the yearly distance (weights sum to 1; "
                "docs/study-format.md)."
            ),
        )
    )
    baseline: Annotated[str, Field(min_length=1, max_length=MAX_PATH_CHARS)] | None = Field(
        default=None,
        description=(
            "A conventional study file (topology: conventional), relative to this study's "
            "folder, solved on this study's cycle(s) and performance run inside each job; the "
            "record then carries its fuel, cost and CO2 (baseline) and what this design saves "
            "against it (saved_vs_baseline). docs/study-format.md."
        ),
    )
    solver: Solver = Solver()
    sweep: Sweep | Annotated[list[Sweep], Field(min_length=1)] = Field(
        default=Sweep(),
        description="One sweep, or a list whose jobs are joined (e.g. a price study and a Pareto study).",
    )
    limits: Limits = Field(default=Limits(), description="Most work the study may ask for.")

    @field_validator("name")
    @classmethod
    def _safe_name(cls, v: str) -> str:
        if v.strip() in (".", "..") or "/" in v or "\\" in v:
            raise ValueError(
                "a name must not be '.', '..' or contain '/' or '\\' "
                "(it names the output folder out/<name>)"
            )
        if any(ord(ch) < 32 for ch in v):
            raise ValueError("a name must not contain control characters")
        return v

    @field_validator("cycles")
    @classmethod
    def _weights(cls, v: list[WeightedCycle] | None) -> list[WeightedCycle] | None:
        if v is None:
            return v
        total = math.fsum(c.weight for c in v)
        if abs(total - 1.0) > WEIGHT_SUM_TOLERANCE:
            raise ValueError(
                f"the weights of cycles must sum to 1 (shares of the yearly distance), got "
                f"{total:.12g}"
            )
        for c in v:
            if c.label is not None and (
                "/" in c.label or "\\" in c.label or c.label.strip() in (".", "..")
            ):
                raise ValueError(
                    f"cycle label {c.label!r} must not be '.', '..' or contain '/' or '\\' "
                    "(it names trajectory files)"
                )
        return v

    @model_validator(mode="after")
    def _co2_well_to_wheel(self) -> Study:
        # well-to-wheel includes the burning: per kg of fuel it cannot be below tank-to-wheel
        wtw_kg_per_kg = self.emissions.fuel_wtw_co2_g_per_mj * self.prices.fuel_lhv_mj_per_kg / 1e3
        if wtw_kg_per_kg < self.emissions.fuel_co2_kg_per_kg:
            raise ValueError(
                f"emissions.fuel_wtw_co2_g_per_mj = {self.emissions.fuel_wtw_co2_g_per_mj:g} "
                f"g/MJ at prices.fuel_lhv_mj_per_kg = {self.prices.fuel_lhv_mj_per_kg:g} MJ/kg is "
                f"{wtw_kg_per_kg:.3g} kg CO2 per kg of fuel well-to-wheel, below the "
                f"{self.emissions.fuel_co2_kg_per_kg:g} kg/kg its burning alone emits "
                "(emissions.fuel_co2_kg_per_kg)"
            )
        return self

    @property
    def cycle_spec(self) -> CycleSpec:
        """The study's one cycle; ConfigError for a study with ``cycles:`` (solve each cycle by
        ``powertrain.multicycle.cycle_cases``)."""
        if self.cycle is None:
            raise ConfigError(
                "this step takes one cycle; the study gives several (cycles:)", path="cycles"
            )
        return self.cycle

    def of_type(self, *types: str) -> dict[str, Any]:
        """Components whose ``type`` is one of ``types``, by name."""
        return {n: c for n, c in self.components.items() if c.type in types}
