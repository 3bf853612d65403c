"""The thermal model of a buffer pack (``components.<battery>.thermal``): one lumped heat
capacity cooled to a constant ambient through one thermal resistance (docs/study-format.md).

Values are those of the nominal pack (the ``cells_series x cells_parallel`` cells at scale 1,
as every component's data): a pack of ``s`` times the cells has ``s`` times the heat capacity
and ``1/s`` times the thermal resistance (each cell heated and cooled alike), so its time
constant is the nominal pack's.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, model_validator

from hevstudy.schemas.base import Model, Range

TemperatureC = Annotated[float, Range(-100, 500, "C")]


class BufferThermal(Model):
    """Lumped pack temperature ``C dT/dt = P_loss - (T - T_amb) / R_th`` (pack level, nominal
    pack at scale 1); ``P_loss`` is the cells' resistive dissipation [W], T in [C]."""

    heat_capacity_j_per_k: Annotated[float, Range(0, 1e9, "J/K", open_lo=True)] = Field(
        description="Heat capacity of the nominal pack (cells and what heats with them) [J/K]."
    )
    thermal_resistance_k_per_w: Annotated[float, Range(0, 1e3, "K/W", open_lo=True)] = Field(
        description="Thermal resistance from the nominal pack to the ambient air [K/W]."
    )
    ambient_c: TemperatureC = Field(description="Ambient (cooling air) temperature [C].")
    initial_c: TemperatureC = Field(description="Pack temperature at the start of the cycle [C].")
    max_temperature_c: TemperatureC = Field(
        description="Highest allowed pack temperature at any time [C]."
    )
    resistance_temperature_coefficient_per_k: Annotated[float, Range(-1, 1, "1/K")] = Field(
        default=0.0,
        description=(
            "Cell resistance R(T) = R (1 + alpha (T - resistance_reference_c)); 0 = constant "
            "R. DP only: the convex model needs R independent of T [1/K]."
        ),
    )
    resistance_reference_c: TemperatureC = Field(
        default=25.0,
        description="Temperature at which the cell's resistance_ohm holds [C].",
    )

    @model_validator(mode="after")
    def _check(self) -> BufferThermal:
        if self.initial_c > self.max_temperature_c:
            raise ValueError(
                f"initial_c ({self.initial_c}) exceeds max_temperature_c ({self.max_temperature_c})"
            )
        if self.ambient_c > self.max_temperature_c:
            raise ValueError(
                f"ambient_c ({self.ambient_c}) exceeds max_temperature_c "
                f"({self.max_temperature_c}): the pack cannot cool below the limit"
            )
        a = self.resistance_temperature_coefficient_per_k
        if a != 0.0:
            # the pack stays between min(ambient, initial) and the limit (it only dissipates)
            for t in (min(self.ambient_c, self.initial_c), self.max_temperature_c):
                if 1.0 + a * (t - self.resistance_reference_c) <= 0.0:
                    raise ValueError(
                        f"resistance_temperature_coefficient_per_k ({a}) makes the cell "
                        f"resistance <= 0 at {t} C"
                    )
        return self
