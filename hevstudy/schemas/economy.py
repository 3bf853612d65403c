"""Prices, finance, charging scenario and performance requirements."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Discriminator, Field, Tag, model_validator

from hevstudy.schemas.base import Model, Range, check_increasing, check_same_length


class Prices(Model):
    """Energy prices and finance. Component prices live with each component (cost_eur_per_*)."""

    fuel_eur_per_l: Annotated[float, Range(0, 100, "EUR/L")] = Field(
        default=1.6, description="Fuel price [EUR/L]."
    )
    fuel_lhv_mj_per_kg: Annotated[float, Range(10, 150, "MJ/kg")] = Field(
        default=42.8, description="Lower heating value [MJ/kg]."
    )
    fuel_density_kg_per_l: Annotated[float, Range(0.02, 2, "kg/L")] = Field(
        default=0.832, description="Fuel density [kg/L]."
    )
    electricity_eur_per_kwh: Annotated[float, Range(0, 10, "EUR/kWh")] = Field(
        default=0.15, description="Grid electricity [EUR/kWh]."
    )
    lifetime_years: Annotated[float, Range(0, 100, "years", open_lo=True)] = Field(
        default=10.0, description="Default service life [years]."
    )
    yearly_distance_km: Annotated[float, Range(0, 1e6, "km/year", open_lo=True)] = Field(
        default=15000.0, description="Distance per year [km/year]."
    )
    interest_rate: Annotated[float, Range(0, 1)] = Field(
        default=0.05, description="Yearly interest rate [-]."
    )
    component_cost_weight: Annotated[float, Range(0, 1e6)] = Field(
        default=1.0, description="Weight on component cost in the objective (Pareto studies) [-]."
    )
    co2_eur_per_t: Annotated[float, Range(0, 1e5, "EUR/t")] = Field(
        default=0.0,
        description=(
            "CO2 price [EUR/t], paid with the fuel and the grid electricity (a carbon tax): "
            "every method's objective and the records' operational cost include it "
            "(``co2_cost_eur_per_100km`` says how much), on ``emissions.basis``; sweep it for a "
            "cost-vs-CO2 front by weighting (every method)."
        ),
    )
    source: str = ""


class ObjectiveWeights(Model):
    """A weighted sum as the objective: weight x quantity per 100 km, each weight per unit of
    its quantity (docs/study-format.md, ``objective``)."""

    cost_per_eur: Annotated[float, Range(0, 1e6, "1/EUR")] = Field(
        default=0.0,
        description="Weight on the cost the ``cost`` objective minimises (operational, CO2 "
        "price included, plus prices.component_cost_weight x component cost) [1/EUR].",
    )
    fuel_per_kg: Annotated[float, Range(0, 1e6, "1/kg")] = Field(
        default=0.0, description="Weight on the fuel burned [1/kg]."
    )
    co2_per_kg: Annotated[float, Range(0, 1e6, "1/kg")] = Field(
        default=0.0,
        description="Weight on the CO2 on emissions.basis (the fuel's, and for wtw the plug "
        "electricity's grid CO2) [1/kg].",
    )

    @model_validator(mode="after")
    def _not_all_zero(self) -> ObjectiveWeights:
        if self.cost_per_eur == 0 and self.fuel_per_kg == 0 and self.co2_per_kg == 0:
            raise ValueError(
                "expected at least one weight above 0 (cost_per_eur, fuel_per_kg, co2_per_kg): "
                "an objective of all-zero weights minimises nothing"
            )
        return self


def _objective_kind(v: Any) -> str:
    return "ObjectiveWeights" if isinstance(v, (dict, ObjectiveWeights)) else "ObjectiveName"


#: what every method minimises: a name, or a weighted sum (one branch's error, not both)
Objective = Annotated[
    Annotated[Literal["cost", "fuel", "co2"], Tag("ObjectiveName")]
    | Annotated[ObjectiveWeights, Tag("ObjectiveWeights")],
    Discriminator(_objective_kind),
]


#: kg of CO2 per kg of fuel burned: the carbon mass fraction 0.866 of the carbon balance of
#: Regulation (EU) 2017/1151, Annex XXI, Sub-Annex 7 (its factors 0.1155/D and 0.273 in the
#: fuel-consumption formula), times 44.01/12.011; diesel and petrol both give 3.17
FUEL_CO2_KG_PER_KG = 3.17
#: well-to-wheel greenhouse gas of fossil transport fuel per MJ burned: the fossil fuel
#: comparator of Directive (EU) 2018/2001 (RED II), Annex V, part C, point 19
FUEL_WTW_CO2_G_PER_MJ = 94.0
#: assumed grid intensity, because a study must name one: the order of the EU-27 generation mix
#: in the early 2020s (EEA indicator "Greenhouse gas emission intensity of electricity
#: generation": about 250 g/kWh in 2021-2022); set the grid of each charging scenario
GRID_CO2_G_PER_KWH = 250.0


#: the catalyst's species, in the record's order (``physics.catalyst.SPECIES``)
CATALYST_SPECIES = ("hc", "co", "nox")

_LoadList = list[Annotated[float, Range(0, 1)]]


class CatalystSpecies(Model):
    """One pollutant of ``emissions.catalyst``: its engine-out emission index over the EGU's
    load and its conversion against the monolith temperature (docs/study-format.md, "Cold
    start")."""

    load: _LoadList = Field(
        min_length=1,
        max_length=100,
        description="Load points P / P_max of the engine-out table, increasing [-].",
    )
    engine_out_g_per_kg: list[Annotated[float, Range(0, 1000, "g/kg")]] = Field(
        min_length=1,
        max_length=100,
        description="Engine-out emission index at the load points [g per kg of fuel].",
    )
    light_off_c: Annotated[float, Range(0, 1000, "C")] = Field(
        description="Light-off temperature T_50: 50 % of max_conversion [C]."
    )
    light_off_width_k: Annotated[float, Range(0, 500, "K", open_lo=True)] = Field(
        description="Width w of the logistic light-off curve (12 % to 88 % over 4 w) [K]."
    )
    max_conversion: Annotated[float, Range(0, 1)] = Field(
        description="Conversion efficiency of the hot catalyst [-]."
    )
    weight_g_per_g: Annotated[float, Range(0, 1e6, "g/g")] = Field(
        default=0.0,
        description=(
            "DP objective: grams of fuel one gram of this species at the tailpipe is worth "
            "(0 = the fuel-only DP; the record reports the emissions either way) [g/g]."
        ),
    )
    source: str = ""

    @model_validator(mode="after")
    def _tables(self) -> CatalystSpecies:
        check_increasing("load", self.load)
        check_same_length(load=self.load, engine_out_g_per_kg=self.engine_out_g_per_kg)
        return self


class Catalyst(Model):
    """A three-way catalyst and the EGU's exhaust: the second state of the cold-start DP
    (``dp/formulations/catalyst.py``; ``physics/catalyst.py`` has the equations)."""

    heat_capacity_j_per_k: Annotated[float, Range(0, 1e6, "J/K", open_lo=True)] = Field(
        description="Heat capacity C of the monolith with its washcoat and can [J/K]."
    )
    loss_w_per_k: Annotated[float, Range(0, 1e4, "W/K")] = Field(
        description="Heat loss coefficient hA of the shell to the ambient [W/K]."
    )
    ambient_c: Annotated[float, Range(-60, 60, "C")] = Field(
        default=23.0,
        description="Ambient temperature [C] (default 23: the WLTP Type 1 test's soak, "
        "Regulation (EU) 2017/1151, Annex XXI).",
    )
    initial_c: Annotated[float, Range(-60, 1000, "C")] | None = Field(
        default=None, description="Monolith temperature at the start; omitted = ambient_c [C]."
    )
    gas_load: _LoadList = Field(
        min_length=1,
        max_length=100,
        description="Load points P / P_max of gas_temperature_c, increasing [-].",
    )
    gas_temperature_c: list[Annotated[float, Range(-60, 1200, "C")]] = Field(
        min_length=1,
        max_length=100,
        description="Exhaust gas temperature at the catalyst inlet at the load points [C].",
    )
    air_fuel_ratio: Annotated[float, Range(1, 100)] = Field(
        default=14.7,
        description="Air-fuel mass ratio of the exhaust (default 14.7: stoichiometric gasoline, "
        "the three-way catalyst's operating point; Heywood 1988, chapter 3) [-].",
    )
    gas_cp_j_per_kg_k: Annotated[float, Range(100, 10_000, "J/(kg K)")] = Field(
        default=1100.0,
        description="Heat capacity of the exhaust gas [J/(kg K)] (default 1100, assumed, because "
        "burned gas at 500-1000 K lies at 1.05-1.2 kJ/(kg K): Heywood 1988, chapter 4).",
    )
    temperature_max_c: Annotated[float, Range(0, 1500, "C")] | None = Field(
        default=None,
        description="Top of the DP's temperature grid; omitted = the hottest gas_temperature_c "
        "(the monolith cannot get hotter) [C].",
    )
    hc: CatalystSpecies
    co: CatalystSpecies
    nox: CatalystSpecies
    source: str = ""

    @model_validator(mode="after")
    def _tables(self) -> Catalyst:
        check_increasing("gas_load", self.gas_load)
        check_same_length(gas_load=self.gas_load, gas_temperature_c=self.gas_temperature_c)
        t0 = self.ambient_c if self.initial_c is None else self.initial_c
        top = (
            max(self.gas_temperature_c)
            if self.temperature_max_c is None
            else self.temperature_max_c
        )
        if top <= max(t0, self.ambient_c):
            raise ValueError(
                f"the temperature grid's top ({top:g} C: temperature_max_c, else the hottest "
                f"gas_temperature_c) must lie above the ambient and initial temperature "
                f"({max(t0, self.ambient_c):g} C)"
            )
        return self


class Emissions(Model):
    """Carbon content of the fuel, for the records' CO2 (the grid's intensity is per charging
    scenario: ``charging.grid_co2_g_per_kwh``)."""

    fuel_co2_kg_per_kg: Annotated[float, Range(0, 10, "kg/kg")] = Field(
        default=FUEL_CO2_KG_PER_KG,
        description=(
            "Tank-to-wheel CO2 per kg of fuel burned [kg/kg] (default 3.17: carbon mass "
            "fraction 0.866 of Regulation (EU) 2017/1151's carbon balance, times 44.01/12.011)."
        ),
    )
    fuel_wtw_co2_g_per_mj: Annotated[float, Range(0, 1000, "g/MJ")] = Field(
        default=FUEL_WTW_CO2_G_PER_MJ,
        description=(
            "Well-to-wheel greenhouse gas per MJ of fuel burned (lower heating value), "
            "production and combustion [g CO2eq/MJ] (default 94: the fossil fuel comparator "
            "of Directive (EU) 2018/2001, Annex V, part C)."
        ),
    )
    basis: Literal["ttw", "wtw"] = Field(
        default="wtw",
        description=(
            "What prices.co2_eur_per_t and co2_cap_g_per_km count: wtw = well-to-wheel (fuel "
            "production and burning, and the grid's CO2), ttw = tank-to-wheel (the fuel burned)."
        ),
    )
    co2_cap_g_per_km: Annotated[float, Range(0, 1e5, "g/km")] | None = Field(
        default=None,
        description=(
            "Convex: the most CO2 the design may emit on ``basis`` [g/km] (a constraint: sweep "
            "it for a cost-vs-CO2 front by epsilon-constraint, exact for the convex program)."
        ),
    )
    catalyst: Catalyst | None = Field(
        default=None,
        description=(
            "A three-way catalyst with a light-off: the DP (method dp, series topology) then "
            "has its temperature as a second state and the record tailpipe HC, CO and NOx; "
            'docs/study-format.md, "Cold start".'
        ),
    )
    source: str = ""


class Charging(Model):
    """Where and how long the vehicle can charge. Power/efficiency come from the named charger."""

    mode: Literal["none", "stops", "parking", "before_route"] = Field(
        default="none",
        description=(
            "none; stops = at the listed bus stops for duration_s each; parking = at every standstill "
            "longer than min_parking_s; before_route = one period of duration_s before the cycle starts."
        ),
    )
    stops: list[int] = Field(
        default=[], description="Stop indices with a charger (mode stops) [-]."
    )
    duration_s: Annotated[float, Range(0, 1e6, "s")] = Field(
        default=0.0, description="Charging time per opportunity [s]."
    )
    min_parking_s: Annotated[float, Range(0, 1e7, "s")] = Field(
        default=600.0, description="Shortest parking that charges [s]."
    )
    charger: str = Field(default="charger", description="Name of the charger component.")
    grid_co2_g_per_kwh: Annotated[float, Range(0, 2000, "g/kWh")] = Field(
        default=GRID_CO2_G_PER_KWH,
        description=(
            "Greenhouse gas of the grid electricity drawn at the plug [g CO2eq/kWh], for the "
            "records' well-to-wheel CO2 (default 250, assumed: about the EU-27 generation mix "
            "of 2021-2022 by the EEA; set your grid's)."
        ),
    )
    auxiliary_while_parked: bool = Field(
        default=False,
        description=(
            "Whether vehicle.auxiliary_power_w runs while the vehicle is parked: the inserted "
            "cycle.parking periods, the standstills that charge in mode parking, the charging "
            "period of mode before_route. Off by default (a parked car is switched off). The "
            "stops of a route (mode stops, a bus at its stops) are in service: the load always "
            "runs there."
        ),
    )

    @model_validator(mode="after")
    def _check(self) -> Charging:
        if self.mode == "stops" and not self.stops:
            raise ValueError("mode 'stops' needs at least one stop index in 'stops'")
        if self.mode in ("stops", "before_route") and self.duration_s <= 0:
            raise ValueError(f"mode '{self.mode}' needs duration_s > 0")
        if any(s < 0 for s in self.stops):
            raise ValueError("stop indices must be >= 0")
        return self


class Performance(Model):
    """Performance requirements: acceleration curve scaled by alpha_p, top speed, electric range."""

    accel_speed_kmh: list[Annotated[float, Range(0, 500, "km/h")]] = Field(
        default=[], description="Speeds of the acceleration curve [km/h]."
    )
    accel_mps2: list[Annotated[float, Range(0, 30, "m/s^2", open_lo=True)]] = Field(
        default=[], description="Required acceleration at those speeds [m/s^2]."
    )
    alpha_p: Annotated[float, Range(0.01, 10)] = Field(
        default=1.0, description="Scale on the acceleration curve [-]."
    )
    top_speed_kmh: Annotated[float, Range(0, 500, "km/h", open_lo=True)] | None = Field(
        default=None, description="Top speed to reach [km/h]."
    )
    decel_mps2: Annotated[float, Range(0.1, 30, "m/s^2")] = Field(
        default=2.0, description="Braking after the performance run [m/s^2]."
    )
    aer_km: Annotated[float, Range(0, 10_000, "km")] | None = Field(
        default=None, description="Required all-electric range [km]."
    )

    @model_validator(mode="after")
    def _check(self) -> Performance:
        check_same_length(accel_speed_kmh=self.accel_speed_kmh, accel_mps2=self.accel_mps2)
        check_increasing("accel_speed_kmh", self.accel_speed_kmh)
        if any(a <= 0 for a in self.accel_mps2):
            raise ValueError("accel_mps2 values must be > 0")
        if self.accel_mps2 and self.top_speed_kmh is None:
            raise ValueError("an acceleration curve needs top_speed_kmh")
        return self

    @property
    def has_performance_cycle(self) -> bool:
        return bool(self.accel_mps2)
