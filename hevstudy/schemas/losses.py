"""Loss models of machines (tagged by ``kind``): quadratic in power per speed, efficiency map, Willans."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from hevstudy.schemas.base import Model, Range, check_increasing, check_same_length

SpeedRpm = Annotated[float, Range(0, 1e5, "rpm")]


class QuadraticLoss(Model):
    """Loss P_d = c0 + c1 P + c2 P^2 at each grid speed, linear in speed between grid speeds.

    P is the component's output power (mechanical for motors and engines, electrical for an
    engine-generator unit), convex paper eqs. (45), (46), (49). For an engine or an EGU the loss
    is the fuel power minus the output power. A one-point speed grid means speed-independent.
    """

    kind: Literal["quadratic"]
    speed_rpm: list[SpeedRpm] = Field(
        default=[0.0], min_length=1, description="Speed grid [rpm]; one point = any speed."
    )
    c0_kw: list[Annotated[float, Range(-1e3, 1e4, "kW")]] = Field(
        min_length=1, description="Constant loss at each speed [kW]."
    )
    c1: list[Annotated[float, Range(-10, 100)]] = Field(
        min_length=1, description="Linear coefficient at each speed [-]."
    )
    c2_per_kw: list[Annotated[float, Range(-1e3, 1e3, "1/kW")]] = Field(
        min_length=1, description="Quadratic coefficient at each speed, >= 0 for convexity [1/kW]."
    )

    @model_validator(mode="after")
    def _check(self) -> QuadraticLoss:
        check_same_length(
            speed_rpm=self.speed_rpm, c0_kw=self.c0_kw, c1=self.c1, c2_per_kw=self.c2_per_kw
        )
        check_increasing("speed_rpm", self.speed_rpm)
        if any(c < 0 for c in self.c2_per_kw):
            raise ValueError("c2_per_kw must be >= 0 at every speed (a concave loss is not convex)")
        return self


class EfficiencyMap(Model):
    """Efficiency table over speed x torque; hevstudy fits a convex quadratic per speed.

    ``efficiency[i][j]`` is the efficiency at ``speed_rpm[i]`` and ``torque_nm[j]``. Negative
    torques mean generating; if only non-negative torques are given the map is mirrored
    (generating efficiency equal to motoring efficiency at |torque|). Power out = eta * power in
    when motoring, power in = eta * power out when generating.
    """

    kind: Literal["efficiency_map"]
    speed_rpm: list[SpeedRpm] = Field(min_length=1, description="Speed grid [rpm].")
    torque_nm: list[Annotated[float, Range(-1e5, 1e5, "N m")]] = Field(
        min_length=2, description="Torque grid [N m]."
    )
    efficiency: list[list[float]] = Field(
        description="Efficiency per (speed, torque) [-], in (0, 1]."
    )

    @model_validator(mode="after")
    def _check(self) -> EfficiencyMap:
        check_increasing("speed_rpm", self.speed_rpm)
        check_increasing("torque_nm", self.torque_nm)
        if len(self.efficiency) != len(self.speed_rpm):
            raise ValueError(
                f"efficiency has {len(self.efficiency)} rows but speed_rpm has {len(self.speed_rpm)} points"
            )
        for i, row in enumerate(self.efficiency):
            if len(row) != len(self.torque_nm):
                raise ValueError(
                    f"efficiency row {i} has {len(row)} values but torque_nm has {len(self.torque_nm)}"
                )
            if any(not (0 < e <= 1) for e in row):
                raise ValueError(f"efficiency row {i} has a value outside (0, 1]")
        return self


class WillansLoss(Model):
    """Willans line: fuel power P_f = (P + T_drag(w) w) / eta(w) for output power P >= 0.

    ``efficiency`` is the indicated (thermodynamic) efficiency at each grid speed and
    ``drag_torque_nm`` the friction torque there; loss = P_f - P, affine in P per speed.
    """

    kind: Literal["willans"]
    speed_rpm: list[SpeedRpm] = Field(default=[0.0], min_length=1, description="Speed grid [rpm].")
    efficiency: list[float] = Field(min_length=1, description="Indicated efficiency per speed [-].")
    drag_torque_nm: list[Annotated[float, Range(0, 1e4, "N m")]] = Field(
        min_length=1, description="Friction (drag) torque per speed [N m]."
    )

    @model_validator(mode="after")
    def _check(self) -> WillansLoss:
        check_same_length(
            speed_rpm=self.speed_rpm, efficiency=self.efficiency, drag_torque_nm=self.drag_torque_nm
        )
        check_increasing("speed_rpm", self.speed_rpm)
        if any(not (0 < e <= 1) for e in self.efficiency):
            raise ValueError("efficiency must lie in (0, 1]")
        if any(t < 0 for t in self.drag_torque_nm):
            raise ValueError("drag_torque_nm must be >= 0")
        return self


LossModel = Annotated[QuadraticLoss | EfficiencyMap | WillansLoss, Field(discriminator="kind")]
