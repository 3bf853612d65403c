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

    An electric machine may have its own generating branch: ``c0 + c1_generating P +
    c2_generating_per_kw P^2`` (each defaulting to the motoring value), and ``c1_abs`` adds a
    loss ``c1_abs |P|`` (+c1_abs on the motoring slope, -c1_abs on the generating one). The
    loss is then the larger of the two pieces (convex; ``physics.losses``).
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
    c1_generating: list[Annotated[float, Range(-10, 100)]] | None = Field(
        default=None,
        min_length=1,
        description="Linear coefficient of the generating branch (P <= 0) at each speed; "
        "default c1 [-].",
    )
    c2_generating_per_kw: list[Annotated[float, Range(0, 1e3, "1/kW")]] | None = Field(
        default=None,
        min_length=1,
        description="Quadratic coefficient of the generating branch at each speed; "
        "default c2_per_kw [1/kW].",
    )
    c1_abs: list[Annotated[float, Range(0, 10)]] | None = Field(
        default=None,
        min_length=1,
        description="Loss proportional to |P| at each speed: + on the motoring slope, - on "
        "the generating slope [-].",
    )

    @property
    def two_branch(self) -> bool:
        """True when a generating branch or an |P| term is given."""
        return any(
            v is not None for v in (self.c1_generating, self.c2_generating_per_kw, self.c1_abs)
        )

    def branch_slopes(self) -> tuple[list[float], list[float]]:
        """(motoring, generating) linear coefficients at each speed [-]."""
        k = self.c1_abs or [0.0] * len(self.c1)
        gen = self.c1_generating or self.c1
        return [c + a for c, a in zip(self.c1, k)], [c - a for c, a in zip(gen, k)]

    @model_validator(mode="after")
    def _check(self) -> QuadraticLoss:
        check_same_length(
            speed_rpm=self.speed_rpm, c0_kw=self.c0_kw, c1=self.c1, c2_per_kw=self.c2_per_kw
        )
        for name in ("c1_generating", "c2_generating_per_kw", "c1_abs"):
            if getattr(self, name) is not None:
                check_same_length(speed_rpm=self.speed_rpm, **{name: getattr(self, name)})
        check_increasing("speed_rpm", self.speed_rpm)
        if any(c < 0 for c in self.c2_per_kw):
            raise ValueError("c2_per_kw must be >= 0 at every speed (a concave loss is not convex)")
        mot, gen = self.branch_slopes()
        bad = [i for i, (m, g) in enumerate(zip(mot, gen)) if g > m]
        if bad:
            i = bad[0]
            raise ValueError(
                f"at {self.speed_rpm[i]:g} rpm the generating slope ({gen[i]:g}) exceeds the "
                f"motoring one ({mot[i]:g}): a loss whose slope drops at P = 0 is not convex; "
                "give c1_generating - c1_abs <= c1 + c1_abs"
            )
        return self


class EfficiencyMap(Model):
    """Efficiency table over speed x torque; hevstudy fits a convex loss model per speed.

    ``efficiency[i][j]`` is the efficiency at ``speed_rpm[i]`` and ``torque_nm[j]``. Negative
    torques mean generating. For an electric machine the fit has a motoring branch (T > 0) and
    a generating branch (T < 0); if only non-negative torques are given the generating branch
    is fitted to the same efficiency at |torque|. An engine's map is fitted on T > 0 only.
    Power out = eta * power in when motoring, power in = eta * power out when generating.
    Points at zero torque or zero speed carry no loss information and are not fitted
    (``physics.losses.fit_quadratic_loss``).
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
    Between grid speeds the loss's coefficients are interpolated linearly in speed (the
    constant ``T_drag w / eta`` and the slope ``1 / eta - 1``), not ``eta`` and ``T_drag``
    themselves: the two readings differ by up to 0.2 % of a cycle's fuel on the shipped Prius.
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
