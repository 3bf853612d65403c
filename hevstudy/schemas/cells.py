"""Cell models of batteries and supercapacitors (tagged by ``kind``)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from hevstudy.schemas.base import Model, Range, check_increasing, check_same_length

Voltage = Annotated[float, Range(0, 2000, "V")]
CapacityAh = Annotated[float, Range(0, 1e5, "Ah", open_lo=True)]
Resistance = Annotated[float, Range(0, 100, "Ohm", open_lo=True)]


class AffineCell(Model):
    """The convex paper's cell, eqs. (12)-(16): open-circuit voltage u = u0 + q / C, resistance R.

    q is the stored charge [C]; the cell is full at q = capacity. ``u0_v = 0`` is a
    supercapacitor; ``capacitance_f`` omitted (infinite) is a constant-voltage battery.
    """

    kind: Literal["affine"]
    u0_v: Voltage = Field(description="Open-circuit voltage of the empty cell [V].")
    capacitance_f: Annotated[float, Range(0, 1e12, "F", open_lo=True)] | None = Field(
        default=None, description="Capacitance C, slope dq/du; omitted = infinite [F]."
    )
    capacity_ah: CapacityAh = Field(description="Charge of the full cell [Ah].")
    resistance_ohm: Resistance = Field(description="Series resistance [Ohm].")

    @model_validator(mode="after")
    def _check(self) -> AffineCell:
        if self.capacitance_f is None and self.u0_v <= 0:
            raise ValueError("u0_v must be > 0 when capacitance_f is infinite (no voltage at all)")
        return self

    def ocv_full_v(self) -> float:
        """Open-circuit voltage of the full cell [V]."""
        if self.capacitance_f is None:
            return self.u0_v
        return self.u0_v + self.capacity_ah * 3600.0 / self.capacitance_f


class TabulatedCell(Model):
    """OCV and resistances tabulated over SOC (linear interpolation), as DP formulations use."""

    kind: Literal["tabulated"]
    soc: list[float] = Field(min_length=2, description="SOC grid [-].")
    ocv_v: list[Voltage] = Field(min_length=2, description="Open-circuit voltage per SOC [V].")
    r_discharge_ohm: list[Resistance] = Field(
        min_length=2, description="Resistance on discharge [Ohm]."
    )
    r_charge_ohm: list[Resistance] = Field(min_length=2, description="Resistance on charge [Ohm].")
    capacity_ah: CapacityAh = Field(description="Charge of the full cell [Ah].")
    coulombic_efficiency_charge: float = Field(
        default=1.0, gt=0, le=1, description="Fraction of the charging current stored [-]."
    )

    @model_validator(mode="after")
    def _check(self) -> TabulatedCell:
        check_same_length(
            soc=self.soc,
            ocv_v=self.ocv_v,
            r_discharge_ohm=self.r_discharge_ohm,
            r_charge_ohm=self.r_charge_ohm,
        )
        check_increasing("soc", self.soc)
        if self.soc[0] < 0 or self.soc[-1] > 1:
            raise ValueError("soc grid must lie within [0, 1]")
        if any(r <= 0 for r in self.r_discharge_ohm + self.r_charge_ohm):
            raise ValueError("resistances must be > 0")
        return self


class PolynomialCell(Model):
    """OCV as a polynomial in SOC, u = sum_k a_k soc^k, one resistance (racing-car paper's pack)."""

    kind: Literal["polynomial"]
    ocv_coefficients_v: list[float] = Field(
        min_length=1, description="Coefficients a_0, a_1, ... of the OCV polynomial in SOC [V]."
    )
    resistance_ohm: Resistance = Field(description="Series resistance [Ohm].")
    capacity_ah: CapacityAh = Field(description="Charge of the full cell [Ah].")


CellModel = Annotated[AffineCell | TabulatedCell | PolynomialCell, Field(discriminator="kind")]
