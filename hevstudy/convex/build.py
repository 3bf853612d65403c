"""Build the convex (SOCP) series or parallel powertrain problem of the convex paper, eq. (34)-(49).

One ``define_*`` function per component adds its variables (named ``"{component}-{signal}"``)
and constraints to a ``Model`` and returns early when the component is absent. Internal units
are kW, kWh, hours for energy updates and per-unit for squared voltages, so that all numbers
handed to the solver are O(1)-O(100) (convex.md, "Conditioning").

Relaxation (eq. 35-38): each loss is an epigraph variable ``L >= f(P)``; the power balances are
equalities ``P_in = P_out + L``. The only free waste is the friction brake
``P_T2 >= wheel demand`` (eq. 38, 44). A tiny price ``loss_penalty`` on the loss epigraphs
makes waste go to the brake rather than to a slack loss when energy must be thrown away
(otherwise an interior-point solver spreads it over every relaxed inequality); it is not
counted in any reported cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from hevstudy.convex.limits import define_current_limit, window_rows
from hevstudy.convex.thermal import define_thermal
from hevstudy.convex.wear import add_wear_cost, wear_price_values
from hevstudy.physics.buffers import OCV_STEP_SHARE
from hevstudy.physics.buffers import ocv_step_share as physics_ocv_step_share
from hevstudy.powertrain.problem import (
    Buffer,
    Co2Cap,
    Engine,
    EngineGenerator,
    Machine,
    Problem,
)

KW = 1e3  # W per kW
J_PER_KWH = 3.6e6
# Each buffer's energy is a variable in its own unit: the nominal pack's energy window divided
# by WINDOW_UNITS, so that every buffer's window spans about WINDOW_UNITS whatever its size
# (a 0.4 kWh supercapacitor and a 50 kWh battery alike). One unit for all buffers measured
# worse on the city bus: 1e4 J left a total inaccurate by 3e-6, 1e6 J and 3.6e6 J (kWh) a
# threshold at "optimal_inaccurate"; windows of 10 and 30 units did too, 100 did not.
WINDOW_UNITS = 100.0


def energy_unit_j(b: Buffer) -> float:
    """The unit of buffer ``b``'s energy variable [J]."""
    return b.n_cells * (b.cell_energy_max_j - b.cell_energy_min_j) / WINDOW_UNITS


QuadMode = Literal["cone", "quad", "cuts"]


FuelCones = Literal["interval", "single"]


@dataclass
class Model:
    """A built cvxpy problem and what post-processing needs to read it back."""

    problem: Problem
    engine_on: np.ndarray
    quad_mode: QuadMode
    vars: dict[str, cp.Variable] = field(default_factory=dict)
    expr: dict[str, Any] = field(default_factory=dict)
    constraints: list = field(default_factory=list)
    cost_terms: dict[str, Any] = field(default_factory=dict)  # EUR per 100 km
    penalty_terms: list = field(default_factory=list)
    # epigraph constraints T >= c P^2 / D, kept for the OSQP cutting-plane path
    quads: list[dict[str, Any]] = field(default_factory=list)
    cvx: cp.Problem | None = None
    diagnose: bool = False
    # a sized engine's fuel quadratic: a cone per on interval, or cvxpy's one cone over all of
    # them (``fuel_quadratic_kwh``; the fallback after a solver failure, ``solve``)
    fuel_cones: FuelCones = "interval"
    # prices as cvxpy Parameters (values from ``price_values``), so that jobs differing only in
    # prices reuse the compiled problem (``hevstudy.convex.solve``: compiled-structure reuse)
    params: dict[str, cp.Parameter] = field(default_factory=dict)

    def param(self, name: str, value: float) -> cp.Parameter:
        """A nonnegative scalar price Parameter, created once per name."""
        if name not in self.params:
            self.params[name] = cp.Parameter(nonneg=True, name=name, value=float(value))
        return self.params[name]

    @property
    def dt_h(self) -> np.ndarray:
        return self.problem.demand.dt_s / 3600.0

    @property
    def per_100km(self) -> float:
        """Factor from EUR over the cycle to EUR per 100 km."""
        return 1e5 / self.problem.demand.distance_m


def masked_var(m: Model, name: str, mask: np.ndarray):
    """A length-N signal that is a variable only where ``mask`` holds and 0 elsewhere.

    Returns (variable or None, expression of length N, index array). Pairs of bounds that
    would pin a variable to 0 leave an interior-point solver without a strictly feasible
    point, so absent entries are not variables at all.
    """
    idx = np.flatnonzero(mask)
    n = mask.size
    if idx.size == 0:
        return None, np.zeros(n), idx
    v = cp.Variable(idx.size, name=name)
    m.vars[name] = v
    S = sp.csr_matrix((np.ones(idx.size), (idx, np.arange(idx.size))), shape=(n, idx.size))
    return v, S @ v, idx


#: A free buffer size factor is the variable ``"{name}-scale"`` divided by this: its column
#: touches several rows per interval (energy window, loss and current-limit cones) with
#: coefficients up to ~100, and giving it small coefficients took Clarabel from 45 to 39
#: iterations on the merged long haul (1e-3 to 1e-2 alike; 10 made it 48; measured). The
#: machines' sizes keep unit coefficients: scaled too, the parallel car's motor-loss slack
#: grew from 5e-6 to 3e-4.
SCALE_VARIABLE_UNITS = 1000.0


def scale_var(m: Model, name: str, scale, units: float = 1.0) -> cp.Expression | float:
    """A size factor: a constant when fixed, else ``"{name}-scale" / units`` with the variable
    bounded (buffers use ``SCALE_VARIABLE_UNITS``)."""
    if scale.fixed:
        return float(scale.lower)
    v = cp.Variable(name=f"{name}-scale")
    m.vars[f"{name}-scale"] = v
    m.constraints += [v >= scale.lower * units, v <= scale.upper * units]
    return v / units if units != 1.0 else v


def quad_over_lin_epigraph(
    m: Model, key: str, T: cp.Expression, c: np.ndarray, P: cp.Expression, D, p_ref=None
) -> None:
    """Add ``T >= c * P^2 / D`` elementwise (c >= 0 constant, D > 0 affine or constant).

    One vectorised rotated second-order cone per element,
    ``||(2 sqrt(c) P, a D - T / a)|| <= a D + T / a``, which squares to
    ``4 c P^2 + (a D - T/a)^2 <= (a D + T/a)^2``, i.e. ``c P^2 <= D T`` for any a > 0
    (convex.md's form is a = 1; checked in ``tests/test_convex_cones.py``). The balance
    ``a = sqrt(c p_ref^2)`` makes ``a D`` and ``T / a`` of similar size when the loss at the
    reference power ``p_ref`` is large or small compared with D ~ 1: ECOS needed that.

    cvxpy's own canonicalisation of ``T >= c * square(P)`` made Clarabel stop at
    "optimal_inaccurate" on the city bus (measured), so the cone is written by hand even for
    a constant D. On the OSQP path (``quad_mode="cuts"``) the constraint is recorded and the
    driver adds tangent planes instead.
    """
    c = np.asarray(c, dtype=float)
    n = T.shape[0]
    if p_ref is None:
        a = np.ones(n)
    else:
        a = np.sqrt(np.clip(c * np.asarray(p_ref, dtype=float) ** 2, 1e-2, 1e2))
        a = np.broadcast_to(a, (n,)).copy()
    variable_d = isinstance(D, cp.Expression) and not D.is_constant()
    if not variable_d:
        Dc = np.broadcast_to(
            np.asarray(D.value if isinstance(D, cp.Expression) else D, float), (n,)
        )
        ref = np.broadcast_to(np.asarray(1.0 if p_ref is None else p_ref, float), (n,)).copy()
        m.quads.append({"key": key, "T": T, "P": P, "coef": c / Dc, "p_ref": ref})
        if m.quad_mode == "cuts":
            return  # cuts are added by the OSQP driver
        Dv: Any = Dc
    else:
        Dv = D if D.shape == (n,) else D * np.ones(n)
    x = cp.multiply(a, Dv)
    y = cp.multiply(1.0 / a, T)
    z = cp.vstack([cp.multiply(2.0 * np.sqrt(c), P), x - y])
    m.constraints.append(cp.SOC(x + y, z, axis=0))


def diagonal_square_sum(x: cp.Expression, w: np.ndarray) -> cp.Expression:
    """``sum (w x)^2`` as a quadratic form of the variable itself.

    cvxpy canonicalises ``sum_squares(multiply(w, x))`` with an auxiliary variable and an
    equality row per element; ``quad_form(x, diag(w^2))`` goes into the objective's P matrix
    directly (measured: 17,000 fewer variables and rows on the merged long haul).
    """
    return cp.quad_form(x, sp.diags(np.asarray(w, float) ** 2).tocsc(), assume_PSD=True)


def fuel_quadratic_kwh(
    m: Model, key: str, P: cp.Expression, dt_h: np.ndarray, c2: np.ndarray, s, p_ref
) -> Any:
    """``sum dt_h c2 P^2 / s`` [kWh]: an engine's quadratic fuel term over its on intervals
    (``P`` [kW], ``c2`` [1/kW], ``s`` its size, a number or a variable; ``p_ref`` [kW] balances
    the cones as in ``quad_over_lin_epigraph``).

    With a fixed size the sum goes into the objective's P matrix (``diagonal_square_sum``).
    With a sized engine each interval gets its own cone ``Q >= c2 P^2 / s`` [kW] and the sum
    is ``dt_h @ Q``, the same function as cvxpy's ``quad_over_lin`` of the whole vector (one
    cone whose dimension is the number of on intervals). That single cone left Clarabel
    short of "optimal" without iterative refinement on every schedule of the parallel PHEV
    (configs/phev_parallel_sweep.yaml: "AlmostSolved" or "InsufficientProgress" at a primal
    residual rising from 2e-8 to 7e-5), so every schedule was solved twice or refined at
    twice the cost per iteration; with a cone per interval the plain solve is "optimal"
    (measured, docs/benchmarks.md "Sweeps"). ``m.fuel_cones == "single"`` gives that one cone
    instead: on a schedule just short of feasible the cones per interval left Clarabel with a
    solver error where the single cone reported "infeasible" (found in review), so
    ``solve.solve_or_single_fuel_cone`` builds it after a solver failure."""
    if not (isinstance(s, cp.Expression) and not s.is_constant()):
        size = float(np.asarray(s.value if isinstance(s, cp.Expression) else s, float))
        return diagonal_square_sum(P, np.sqrt(dt_h * c2)) / size
    if m.fuel_cones == "single":
        return cp.quad_over_lin(cp.multiply(np.sqrt(dt_h * c2), P), s)
    n = P.shape[0]
    Q = cp.Variable(n, name=f"{key}-fuel_quadratic_kw")
    # read back by the sensitivities (``sensitivity.tighten_fuel_epigraphs``) and the solver
    # failure's fallback (``solve.solve_or_single_fuel_cone``)
    m.expr.setdefault("fuel_epigraphs", []).append((Q, P, np.asarray(c2, float), s))
    quad_over_lin_epigraph(
        m, key, Q, np.asarray(c2, float), P, s, p_ref=np.broadcast_to(p_ref, (n,))
    )
    return dt_h @ Q


def mass_expression(m: Model, scales: dict[str, Any]) -> Any:
    """Vehicle mass m(s), affine in the sizes (eq. 27, 28) [kg]."""
    p = m.problem
    mass: Any = p.demand.mass_fixed_kg
    comps: list[tuple[str, Machine | EngineGenerator | Engine | Buffer | None]] = [
        ("motor", p.motor),
        ("engine", p.engine),
        ("combustion", p.combustion),
    ]
    comps += [(b.name, b) for b in p.buffers]
    for name, c in comps:
        if c is None:
            continue
        mass = mass + c.mass_kg_fixed + c.mass_kg_per_scale * scales[name]
    return mass


def moving_mask(problem: Problem) -> np.ndarray:
    """Intervals whose wheel power is not identically zero (the car moves at either end).

    At standstill the wheel demand is 0 for every size, the machines stand still and the
    transmission input power is fixed at 0: no variable, no limit rows there.
    """
    d = problem.demand
    return (np.asarray(d.wheel_power_fixed_w) != 0) | (np.asarray(d.wheel_power_per_kg_w) != 0)


def _demand_range(p: Problem, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Smallest and largest wheel demand on intervals ``idx`` over the size bounds [kW]."""
    d = p.demand
    ends = [
        (d.wheel_power_fixed_w[idx] + d.wheel_power_per_kg_w[idx] * p.mass_kg_at(b)) / KW
        for b in ("lower", "upper")
    ]
    return np.minimum(*ends), np.maximum(*ends)


def define_drive(m: Model, scales: dict[str, Any]) -> None:
    """Wheels and final drive (eq. 38, 43, 44) with the wheel power and gear loss eliminated.

    ``drive-P_in`` [kW] is the power into the final drive (motor plus engine in a parallel car)
    on moving intervals, 0 at standstill. The relaxed wheel balance ``P_T2 >= demand(m(s))``
    and the gear loss ``P_in = P_T2 + max((1/eta - 1) P_T2, (eta - 1) P_T2)`` combine into
    ``P_in >= demand / eta`` (traction) and ``P_in >= eta * demand`` (braking), each written
    where the demand can have that sign for some size (one row per interval when the sizes
    cannot change the sign). The wheel power is recovered exactly after the solve (``post``);
    a gap above the demand is friction braking.
    """
    d = m.problem.demand
    mass = mass_expression(m, scales)
    demand = d.wheel_power_fixed_w / KW + (d.wheel_power_per_kg_w / KW) * mass
    m.expr["vehicle-demand_kw"] = demand
    m.expr["vehicle-mass_kg"] = mass
    moving = moving_mask(m.problem)
    m.expr["drive-moving"] = moving
    v, P_in, idx = masked_var(m, "drive-P_in", moving)
    m.expr["drive-P_in"] = P_in
    m.expr["motor-P_Mm"] = P_in
    if v is None:
        return
    eta = m.problem.final_drive_efficiency
    d_min, d_max = _demand_range(m.problem, idx)
    w_fixed = d.wheel_power_fixed_w[idx] / KW
    w_kg = d.wheel_power_per_kg_w[idx] / KW
    for f, rows in ((1.0 / eta, d_max >= 0), (eta, d_min < 0)):
        j = np.flatnonzero(rows)
        if j.size == 0:
            continue
        if isinstance(mass, cp.Expression):
            rhs: Any = f * w_fixed[j] + cp.multiply(f * w_kg[j], mass * np.ones(j.size))
        else:
            rhs = f * (w_fixed[j] + w_kg[j] * float(mass))
        m.constraints.append(v[j] >= rhs)


def motor_active(m: Model) -> np.ndarray:
    """Intervals where the traction machine can carry power (moving, or engine on in parallel)."""
    act = np.asarray(m.expr["drive-moving"], bool).copy()
    if m.problem.combustion is not None:
        act |= m.engine_on
    return act


def define_motor(m: Model, s_M) -> None:
    """Traction machine power limits (eq. 9, 42) where it can carry power.

    Where the machine drives alone (a series car, a parallel car with the engine off)
    ``P_Mm = P_in >= eta * demand``, so the generating limit is redundant, and left out,
    wherever ``eta * demand`` cannot fall below it for any size.
    """
    mot = m.problem.motor
    n = m.problem.demand.n
    P_Mm = m.expr["motor-P_Mm"]
    act = np.flatnonzero(motor_active(m))
    m.expr["motor-active"] = act
    if act.size == 0 or not isinstance(P_Mm, cp.Expression):
        return
    p_max = np.broadcast_to(mot.power_max_w / KW, (n,))[act]
    p_min = np.broadcast_to(mot.power_min_w / KW, (n,))[act]
    P = P_Mm[act]
    m.constraints.append(P <= cp.multiply(p_max, s_M * np.ones(act.size)))
    # where the machine carries the drive alone (a series car; a parallel car's intervals with
    # the engine off) P_Mm = P_in >= eta * demand >= floor for every size
    alone = np.ones(act.size, bool)
    if m.problem.combustion is not None:
        alone = ~np.asarray(m.engine_on, bool)[act]
    eta = m.problem.final_drive_efficiency
    d_min, _ = _demand_range(m.problem, act)
    floor = eta * np.minimum(d_min, 0.0)
    need_min = ~alone | (floor < p_min * mot.scale.lower)
    # where it drives alone a traction demand for every size: P_Mm >= demand / eta >= 0
    m.expr["motor-motoring"] = alone & (d_min >= 0)
    j = np.flatnonzero(need_min)
    if j.size:
        m.constraints.append(P[j] >= cp.multiply(p_min[j], s_M * np.ones(j.size)))


def define_motor_loss(m: Model, s_M, L_M) -> None:
    """Motor loss (eq. 7, 42): ``L_M - a0 s - a1 P >= a2 P^2 / s`` where the machine can turn,
    ``L_M >= a0 s`` where it stands still; ``L_M`` is the bus surplus (``define_bus``).

    With a generating branch (``Machine.two_branch``) the loss is the larger of two pieces:
    ``L_M`` is above each piece's perspective, one cone per piece (the epigraph of a maximum
    is the intersection of the epigraphs)."""
    mot = m.problem.motor
    n = m.problem.demand.n
    P_Mm = m.expr["motor-P_Mm"]
    act = m.expr["motor-active"]
    a0 = np.broadcast_to(mot.loss_a0_w / KW, (n,))
    a1 = np.broadcast_to(mot.loss_a1, (n,))
    a2 = np.broadcast_to(mot.loss_a2_per_w * KW, (n,))
    if act.size:
        P = P_Mm[act]
        T = L_M[act] - cp.multiply(a0[act], s_M * np.ones(act.size)) - cp.multiply(a1[act], P)
        p_ref = np.broadcast_to(mot.power_max_w / KW, (n,))[act]
        quad_over_lin_epigraph(m, "motor", T, a2[act], P, s_M, p_ref=p_ref)
        if mot.loss_a1_gen is not None and mot.loss_a2_gen_per_w is not None:
            a1g = np.broadcast_to(mot.loss_a1_gen, (n,))
            a2g = np.broadcast_to(mot.loss_a2_gen_per_w * KW, (n,))
            T_g = (
                L_M[act] - cp.multiply(a0[act], s_M * np.ones(act.size)) - cp.multiply(a1g[act], P)
            )
            p_ref_g = np.broadcast_to(np.abs(mot.power_min_w) / KW, (n,))[act]
            # where P_Mm >= 0 and the motoring piece's slope and curvature are at least the
            # generating one's, the motoring cone implies the generating one: left out
            implied = (
                np.asarray(m.expr.get("motor-motoring", np.zeros(act.size, bool)), bool)
                & (a1[act] >= a1g[act])
                & (a2[act] >= a2g[act])
            )
            g = np.flatnonzero(~implied)
            if g.size:
                quad_over_lin_epigraph(
                    m,
                    "motor-generating",
                    T_g[g],
                    a2g[act][g],
                    P[g],
                    s_M,
                    p_ref=np.maximum(p_ref_g, p_ref)[g],
                )
    rest = np.setdiff1d(np.arange(n), act)
    if rest.size:
        m.constraints.append(L_M[rest] >= cp.multiply(a0[rest], s_M * np.ones(rest.size)))
    m.penalty_terms.append(L_M)


def define_engine(m: Model, s_G) -> None:
    """EGU (eq. 33, 34, 46): ``engine-P_Ge`` >= 0 only where on; fuel cost in the objective."""
    eng = m.problem.engine
    n = m.problem.demand.n
    if eng is None:
        m.expr["engine-P_Ge"] = np.zeros(n)
        return
    on = m.engine_on.astype(float)
    P_on, P_Ge, idx = masked_var(m, "engine-P_Ge", m.engine_on)
    m.expr["engine-P_Ge"] = P_Ge
    dt_h = m.dt_h
    fuel_kwh: Any = (eng.loss_a0_w / KW) * float(np.sum(dt_h * on)) * s_G
    eur_per_kwh = m.param(
        "fuel_eur_per_100km_per_kwh", price_values(m.problem)["fuel_eur_per_100km_per_kwh"]
    )
    if P_on is None:
        m.expr["engine-fuel_kwh"] = fuel_kwh
        m.cost_terms["fuel"] = eur_per_kwh * fuel_kwh
        return
    m.constraints += [P_on <= (eng.power_max_w / KW) * s_G]
    if eng.power_min_w > 0:
        m.constraints.append(P_on >= (eng.power_min_w / KW) * s_G)
    else:
        m.constraints.append(P_on >= 0)
    a2 = np.full(idx.size, eng.loss_a2_per_w * KW)
    # fuel energy over the cycle [kWh]: sum dt (a0 s on + (1 + a1) P + a2 P^2 / s)
    lin = fuel_kwh + (1.0 + eng.loss_a1) * (dt_h[idx] @ P_on)
    quad = fuel_quadratic_kwh(m, "engine", P_on, dt_h[idx], a2, s_G, eng.power_max_w / KW)
    fuel_kwh = lin + quad
    m.expr["engine-fuel_kwh"] = fuel_kwh
    m.cost_terms["fuel"] = eur_per_kwh * fuel_kwh


def define_combustion(m: Model, s_E) -> None:
    """Parallel engine (eq. 49): ``combustion-P_Em`` >= 0 where on; motor takes the rest.

    The transmission input ``P_in = P_T2 + L_T`` is shared: ``P_Mm = P_in - P_Em``.
    """
    eng = m.problem.combustion
    if eng is None:
        return
    if m.problem.cvt is not None:  # the engine behind a CVT (convex/cvt.py)
        from hevstudy.convex.cvt import define_cvt

        tools: dict[str, Any] = {
            "masked_var": masked_var,
            "quad_over_lin_epigraph": quad_over_lin_epigraph,
            "fuel_quadratic_kwh": fuel_quadratic_kwh,
        }
        price = price_values(m.problem)["fuel_eur_per_100km_per_kwh"]
        define_cvt(m, s_E, tools, m.param("fuel_eur_per_100km_per_kwh", price))
        return
    n = m.problem.demand.n
    P_on, P_Em, idx = masked_var(m, "combustion-P_Em", m.engine_on)
    m.expr["combustion-P_Em"] = P_Em
    dt_h = m.dt_h
    on = m.engine_on.astype(float)
    fuel_kwh: Any = float(np.sum(dt_h * on * eng.fuel_c0_w / KW)) * s_E
    if P_on is not None:
        p_max = eng.power_max_w[idx] / KW
        m.constraints += [P_on >= 0, P_on <= cp.multiply(p_max, s_E * np.ones(idx.size))]
        c2 = eng.fuel_c2_per_w[idx] * KW
        quad = fuel_quadratic_kwh(m, "combustion", P_on, dt_h[idx], c2, s_E, p_max)
        fuel_kwh = fuel_kwh + (dt_h[idx] * eng.fuel_c1[idx]) @ P_on + quad
    eur_per_kwh = m.param(
        "fuel_eur_per_100km_per_kwh", price_values(m.problem)["fuel_eur_per_100km_per_kwh"]
    )
    m.expr["engine-fuel_kwh"] = fuel_kwh
    m.cost_terms["fuel"] = eur_per_kwh * fuel_kwh
    m.expr["motor-P_Mm"] = m.expr["motor-P_Mm"] - P_Em
    del n


def _buffer_consts(b: Buffer) -> dict[str, float]:
    """Per-unit constants of a buffer: reference voltage, loss and denominator coefficients."""
    inv_c = 0.0 if np.isinf(b.cell_capacitance_f) else 1.0 / b.cell_capacitance_f
    u_ref2 = b.cell_u0_v**2 + 2.0 * b.cell_energy_max_j * inv_c  # OCV^2 at full window
    n0 = b.n_cells
    e_unit = energy_unit_j(b)
    return {
        "u_ref2": u_ref2,
        "e_unit_j": e_unit,
        "d_s": b.cell_u0_v**2 / u_ref2,  # D/(n0 u_ref^2) = d_s s + d_e E (E in e_unit_j)
        "d_e": 2.0 * e_unit * inv_c / (n0 * u_ref2),
        "k": KW * b.cell_resistance_ohm / (n0 * u_ref2),  # loss_kW = k P_kW^2 / D_pu
        "e_per_scale_min": n0 * b.cell_energy_min_j / e_unit,
        "e_per_scale_max": n0 * b.cell_energy_max_j / e_unit,
    }


#: a step whose cell OCV can move by more than this share of itself (at the buffer's current
#: limit, from the bottom of its window) takes the buffer's loss at the step's mid-point energy
#: (``loss_energy_weight``); a battery's 1 s steps stay at the start (about 1.6e-4 for the
#: city bus's Saft cells), a supercapacitor's move (0.15 at 400 A)
MIDPOINT_OCV_SHARE = OCV_STEP_SHARE


def ocv_step_share(b: Buffer, dt_s: np.ndarray) -> np.ndarray:
    """``physics.buffers.ocv_step_share`` of buffer ``b``'s cell at its larger current limit [-]."""
    i = max(b.cell_i_max_a, -b.cell_i_min_a)
    return physics_ocv_step_share(dt_s, i, b.cell_u0_v, b.cell_capacitance_f, b.cell_energy_min_j)


def loss_energy_weight(p: Problem, b: Buffer) -> np.ndarray | None:
    """Where in each step buffer ``b``'s loss takes its energy: ``E_k + w (E_k+1 - E_k)`` [-].

    0 (the start, the convex paper's discrete form) where the OCV hardly moves over a step,
    1/2 (the mid-point) where it can move by more than ``MIDPOINT_OCV_SHARE``
    (``ocv_step_share``) and on merged standstill steps. At the start the loss is first order
    in the step: replaying the one-long-charge bus's powers in the exact cell left its
    supercapacitor 0.0083 kWh short of the model, below its window; with the mid-point 0.0004
    kWh (docs/validation.md). On a 2 h park merged into 60 / 600 / 3600 s steps the mid-point
    leaves the optimum within 2.7e-8 / 2.8e-8 / 1e-6 of the unmerged one, the start within
    1.4e-6 / 1.5e-5 / 9e-5 (measured, tests/test_standstill.py). The current-limit hypograph
    uses the same energy. None when every step is at the start.
    """
    mid = ocv_step_share(b, p.demand.dt_s) > MIDPOINT_OCV_SHARE
    merged = p.demand.merged
    if merged is not None:
        mid = mid | np.asarray(merged, bool)
    if not np.any(mid):
        return None
    return np.where(mid, 0.5, 0.0)


def define_buffer(m: Model, b: Buffer, s_B, charger_on: np.ndarray) -> None:
    """Buffer (eq. 10-22, 35, 41): energy, internal/terminal/grid power, loss, limits."""
    n = m.problem.demand.n
    k = _buffer_consts(b)
    nm = b.name
    E = cp.Variable(n + 1, name=f"{nm}-E")  # [k["e_unit_j"]]
    L = cp.Variable(n, name=f"{nm}-loss")
    m.vars.update({f"{nm}-E": E, f"{nm}-loss": L})
    m.expr[f"{nm}-e_unit_j"] = k["e_unit_j"]
    dt_u = m.problem.demand.dt_s * KW / k["e_unit_j"]
    # the internal power stays a variable with its energy-update row (eq. 11): eliminating it
    # (P_s = (E[k] - E[k+1]) / dt) made ECOS fail on the city bus and left Clarabel at
    # "optimal_inaccurate" on small problems (measured), for 20 % less time per iteration
    P_s = cp.Variable(n, name=f"{nm}-P_s")
    m.vars[f"{nm}-P_s"] = P_s
    m.constraints.append(E[1:] == E[:-1] - cp.multiply(dt_u, P_s))
    m.expr[f"{nm}-P_s"] = P_s
    # energy window (eq. 20), without the rows that limits.window_rows proves implied (where
    # the buffer can only discharge the energy cannot rise: 27,248 of 166,086 rows on the
    # long haul, docs/convex.md "Conditioning")
    keep_lo, keep_hi = window_rows(m, n)  # each keeps E[n] / E[0] at least
    e_lo, e_hi = k["e_per_scale_min"] * s_B, k["e_per_scale_max"] * s_B
    m.constraints.append((E if keep_lo.all() else E[np.flatnonzero(keep_lo)]) >= e_lo)
    m.constraints.append((E if keep_hi.all() else E[np.flatnonzero(keep_hi)]) <= e_hi)
    if b.initial_cell_energy_j is None:
        m.constraints.append(E[n] == E[0])
    else:
        e0 = b.n_cells * b.initial_cell_energy_j / k["e_unit_j"]
        m.constraints.append(E[0] == e0 * s_B)
        if m.diagnose:  # a priced final-energy shortfall names the end condition (solve._diagnose)
            short = cp.Variable(nonneg=True, name=f"{nm}-final_shortfall")
            m.vars[f"{nm}-final_shortfall"] = short
            m.constraints.append(E[n] + short >= E[0])
        else:
            m.constraints.append(E[n] >= E[0])
    # loss L >= k P_s^2 / D(s, E) (eq. 18) at the energy where it is evaluated: the start of
    # the step, or on a merged standstill step its mid-point (``loss_energy_weight``)
    theta = loss_energy_weight(m.problem, b)
    if k["d_e"] == 0:
        D = k["d_s"] * s_B
    elif theta is None:
        D = k["d_s"] * s_B + k["d_e"] * E[:-1]
    else:
        D = k["d_s"] * s_B + k["d_e"] * (E[:-1] + cp.multiply(theta, E[1:] - E[:-1]))
    # reference internal power [kW]: at the current limit, or without one the largest power
    # the electric bus can ask of it, the motor's (the OSQP cuts start from tangents spread
    # over it and measure their error against it; an infinite reference made the data NaN)
    i_ref = max(b.cell_i_max_a, -b.cell_i_min_a)
    if np.isfinite(i_ref):
        p_ref = b.n_cells * np.sqrt(k["u_ref2"]) * i_ref / KW
    else:
        mot = m.problem.motor
        p_ref = (
            max(float(np.max(np.abs(mot.power_max_w))), float(np.max(np.abs(mot.power_min_w))), 1e3)
            * mot.scale.upper
            / KW
        )
    quad_over_lin_epigraph(m, nm, L, np.full(n, k["k"]), P_s, D, p_ref=p_ref)
    m.penalty_terms.append(L)
    # current limits
    R, n0 = b.cell_resistance_ohm, b.n_cells
    if b.current_limit == "symmetric":
        i = max(b.cell_i_max_a, -b.cell_i_min_a)
        m.constraints.append(L <= n0 * R * i * i / KW * s_B)  # eq. 19
    elif b.current_limit == "asymmetric":
        # eq. 22: n0 i sqrt(s (2E/(n0 C) + s u0^2)) = n0 u_ref i sqrt(s * D_pu) with D_pu as above
        u_ref = np.sqrt(k["u_ref2"])
        y = D if isinstance(D, cp.Expression) and D.shape == (n,) else D * np.ones(n)
        G: Any = None
        if k["d_e"] == 0:
            # constant OCV: D_pu = d_s s, so sqrt(s D_pu) = sqrt(d_s) s exactly, and the limits
            # are linear (no cone per interval; Clarabel's time per iteration follows the
            # number of cones, docs/benchmarks.md)
            G = np.sqrt(k["d_s"]) * s_B
        elif isinstance(s_B, cp.Expression) or (
            isinstance(y, cp.Expression) and not y.is_constant()
        ):
            # sqrt(s D) is concave in the variables: a hypograph cone per interval only where
            # the linear rows of convex/limits.py do not do (checked after the solve,
            # solve.solve_model); 199,572 -> 116,530 cones on the long haul (docs/benchmarks.md)
            define_current_limit(m, nm, b, s_B, y, L, P_s, float(u_ref))
        else:
            x = np.full(n, s_B)
            yv = y.value if isinstance(y, cp.Expression) else y
            G = np.sqrt(x * yv)
        if G is not None:
            m.constraints += [
                P_s <= n0 * u_ref * b.cell_i_max_a / KW * G,
                P_s >= n0 * u_ref * b.cell_i_min_a / KW * G,
            ]
    _buffer_grid(m, b, P_s, L, charger_on)


def _buffer_grid(m: Model, b: Buffer, P_s, L, charger_on: np.ndarray) -> None:
    """Buffer ``b``'s grid power and terminal power (eq. 10, 21) (``define_buffer``)."""
    n = m.problem.demand.n
    nm = b.name
    if grid_on_bus(m.problem):
        m.expr[f"{nm}-P_grid"] = np.zeros(n)
        m.expr[f"{nm}-P_t"] = P_s - L
        return
    # grid power into this buffer (eq. 21), only where the charger is connected
    P_on, P_e, _idx = masked_var(m, f"{nm}-P_grid", charger_on)
    m.expr[f"{nm}-P_grid"] = P_e
    ch = m.problem.charger
    cap = np.inf if ch is None else ch.scale.upper * max(ch.power_max_w, -ch.power_min_w)
    # an infinite buffer limit is replaced by the charger's (bounds of 1e6 spoil the scaling)
    hi = min(b.grid_power_max_w, cap) / KW
    lo = max(b.grid_power_min_w, -cap) / KW
    if P_on is not None:
        # with one buffer its grid power is the charger's total, which define_charger bounds
        # by power_max s_C <= power_max upper: a bound above that is redundant, one row per
        # connected interval fewer (48,166 on the long haul); kept for OSQP's cuts, whose ADMM
        # rounds it helps although it is redundant (27 instead of 46 rounds on
        # tests/test_convex_small.py::test_osqp_without_current_limits, measured)
        implied = (
            m.quad_mode != "cuts"
            and ch is not None
            and len(m.problem.buffers) == 1
            and hi * KW >= ch.power_max_w * ch.scale.upper
        )
        if not implied:
            m.constraints.append(P_on <= (hi if np.isfinite(hi) else 0.0))
        m.constraints.append(P_on >= (lo if np.isfinite(lo) else 0.0))
    # terminal power to the electric bus (eq. 10): P_t = P_s - L + P_grid
    m.expr[f"{nm}-P_t"] = P_s - L + P_e


def grid_on_bus(p: Problem) -> bool:
    """True when several buffers share the charger and no buffer limits its own grid power.

    Then the grid feeds the electric bus through one variable ``charger-P_grid``: with
    per-buffer ports (eq. 21, 48) the split between ports is not unique (the ports share the
    lossless bus), and ECOS failed on that degenerate optimum (measured).
    """
    ch = p.charger
    if ch is None or len(p.buffers) < 2:
        return False
    cap_hi = ch.scale.upper * ch.power_max_w
    cap_lo = ch.scale.upper * ch.power_min_w
    return all(b.grid_power_max_w >= cap_hi and b.grid_power_min_w <= cap_lo for b in p.buffers)


def define_charger(m: Model, s_C) -> None:
    """Charger (eq. 48): limits on the total grid power, electricity cost at the plug."""
    p = m.problem
    n = p.demand.n
    if p.charger is not None and grid_on_bus(p):
        P_on, P_bus, _ = masked_var(m, "charger-P_grid", p.charger.available)
        grids = [] if P_on is None else [P_on]
        m.expr["charger-P_bus"] = P_bus
    else:
        grids = [m.vars[f"{b.name}-P_grid"] for b in p.buffers if f"{b.name}-P_grid" in m.vars]
    if p.charger is None or not grids:
        return
    ch = p.charger
    idx = np.flatnonzero(ch.available)
    if ch.power_min_w >= 0 and grid_on_bus(p):
        m.constraints.append(grids[0] >= 0)
    total = grids[0] if len(grids) == 1 else sum(grids[1:], grids[0])  # on charging intervals
    m.constraints += [total <= (ch.power_max_w / KW) * s_C]
    if ch.power_min_w < 0:
        m.constraints.append(total >= (ch.power_min_w / KW) * s_C)
    eta = ch.efficiency
    if ch.power_min_w < 0:
        plug = cp.maximum(total / eta, eta * total)  # delivery to the grid earns eta P
    else:
        plug = total / eta
    plug_kwh = m.dt_h[idx] @ plug
    S = sp.csr_matrix((np.ones(idx.size), (idx, np.arange(idx.size))), shape=(n, idx.size))
    m.expr["charger-P_plug"] = S @ plug
    m.expr["charger-plug_kwh"] = plug_kwh
    price = m.param(
        "electricity_eur_per_100km_per_kwh", price_values(p)["electricity_eur_per_100km_per_kwh"]
    )
    m.cost_terms["electricity"] = price * plug_kwh


def define_bus(m: Model, s_M) -> None:
    """Electric bus (eq. 36, 42) with the motor loss eliminated.

    The bus balance ``supply = P_Mm + L_M + J(s) w dw + P_aux`` defines the motor loss
    ``motor-loss`` as the bus surplus; its relaxed loss model (``define_motor_loss``) is then
    the only bus constraint, so surplus power is the relaxation's slack (priced by the loss
    penalty, checked after the solve).
    """
    p = m.problem
    mot = p.motor
    supply: Any = m.expr["engine-P_Ge"]
    if "charger-P_bus" in m.expr:
        supply = supply + m.expr["charger-P_bus"]
    for b in p.buffers:
        supply = supply + m.expr[f"{b.name}-P_t"]
    if m.diagnose:
        # diagnosis of an infeasible design: unserved power at a price far above any other
        U = cp.Variable(p.demand.n, name="bus-unserved", nonneg=True)
        m.vars["bus-unserved"] = U
        supply = supply + U
    inertia = mot.inertia_kgm2_fixed + mot.inertia_kgm2_per_scale * s_M
    P_Mm = m.expr["motor-P_Mm"]
    kinetic = (mot.kinetic_rate_rad2_s3 / KW) * inertia
    L_M = supply - P_Mm - kinetic - p.auxiliary_power_w / KW
    if not isinstance(L_M, cp.Expression):
        L_M = cp.Constant(np.asarray(L_M, float))
    m.expr["motor-loss"] = L_M
    m.expr["motor-P_Me"] = P_Mm + L_M + kinetic
    define_motor_loss(m, s_M, L_M)


def define_electric_range(m: Model, scales: dict[str, Any]) -> None:
    """All-electric-range requirement: summed usable buffer energy >= ``min_usable_energy_j``."""
    p = m.problem
    if p.min_usable_energy_j <= 0 or not p.buffers:
        return
    usable: Any = 0.0
    for b in p.buffers:
        window = b.n_cells * (b.cell_energy_max_j - b.cell_energy_min_j) / J_PER_KWH
        usable = usable + window * scales[b.name]
    m.constraints.append(usable >= p.min_usable_energy_j / J_PER_KWH)  # [kWh]


def co2_g_per_km(m: Model, cap: Co2Cap) -> Any:
    """The CO2 counted by ``cap`` as an expression [g/km]: the fuel burned and the plug energy
    over the cycle, each times its CO2 per unit, per km; None when nothing emits."""
    fuel_l_per_kwh = J_PER_KWH / m.problem.economy.fuel_energy_j_per_l
    g: Any = None
    if "engine-fuel_kwh" in m.expr:
        g = cap.fuel_g_per_l * fuel_l_per_kwh * m.expr["engine-fuel_kwh"]
    if "charger-plug_kwh" in m.expr and cap.plug_g_per_kwh > 0:
        plug = cap.plug_g_per_kwh * m.expr["charger-plug_kwh"]
        g = plug if g is None else g + plug
    return None if g is None else g * (1e3 / m.problem.demand.distance_m)


def define_co2_cap(m: Model) -> None:
    """CO2 cap (``emissions.co2_cap_g_per_km``): at most the cap per km of the cycle. Linear in
    the fuel and plug energies, so the cost-vs-CO2 front a sweep of the cap traces is exact
    (epsilon-constraint). Several cycles cap their weighted sum instead (convex.multicycle)."""
    cap = m.problem.co2_cap
    if cap is None:
        return
    g = co2_g_per_km(m, cap)
    if g is None:
        return  # nothing on board emits: the cap holds by construction
    m.expr["co2_g_per_km"] = g
    if m.diagnose:  # priced, not imposed: the diagnosis says by how much the cap is missed
        excess = cp.Variable(nonneg=True, name="co2-excess")
        m.vars["co2-excess"] = excess
        m.constraints.append(g <= cap.cap_g_per_km + excess)
        return
    m.constraints.append(g <= cap.cap_g_per_km)


def _costed(p: Problem) -> list[tuple[str, Any]]:
    comps = [
        ("motor", p.motor),
        ("engine", p.engine),
        ("charger", p.charger),
        ("combustion", p.combustion),
    ]
    return [(n, c) for n, c in comps + [(b.name, b) for b in p.buffers] if c is not None]


def price_values(p: Problem) -> dict[str, float]:
    """Every price Parameter's value for problem ``p`` (EUR per 100 km per unit).

    ``{name}-cost_fixed`` / ``{name}-cost_per_scale``: depreciation per 100 km (eq. 31) of the
    fixed and size-proportional purchase cost; ``..._weighted``: the same times the
    component-cost weight (the objective's copy, kept apart so each product has one Parameter,
    as DPP requires); fuel and electricity in EUR per 100 km per kWh over the cycle.
    """
    eco = p.economy
    per100 = 1e5 / p.demand.distance_m
    out = {
        "fuel_eur_per_100km_per_kwh": eco.fuel_price_eur_per_l
        / (eco.fuel_energy_j_per_l / J_PER_KWH)
        * per100,
        "electricity_eur_per_100km_per_kwh": eco.electricity_price_eur_per_kwh * per100,
    }
    w = eco.component_cost_weight
    for name, c in _costed(p):
        f = eco.per_100km_factor(c.lifetime_years)
        out[f"{name}-cost_fixed"] = f * c.cost_eur_fixed
        out[f"{name}-cost_per_scale"] = f * c.cost_eur_per_scale
        out[f"{name}-cost_fixed_weighted"] = w * f * c.cost_eur_fixed
        out[f"{name}-cost_per_scale_weighted"] = w * f * c.cost_eur_per_scale
    out.update(wear_price_values(p))  # battery wear (convex/wear.py)
    return out


def set_prices(m: Model, p: Problem) -> None:
    """Point a built model at problem ``p`` with the same structure: new Parameter values."""
    m.problem = p
    for name, value in price_values(p).items():
        if name in m.params:
            m.params[name].value = float(value)


def define_component_cost(m: Model, scales: dict[str, Any]) -> None:
    """Component cost per 100 km (eq. 31): depreciation with interest factor (1 + i (n+1)/2).

    ``cost_terms["component"]`` is the unweighted cost (reported); ``component_weighted`` the
    objective's weighted copy.
    """
    vals = price_values(m.problem)
    total: Any = 0.0
    weighted: Any = 0.0
    for name, _ in _costed(m.problem):
        s = scales[name]
        term = (
            m.param(f"{name}-cost_fixed", vals[f"{name}-cost_fixed"])
            + m.param(f"{name}-cost_per_scale", vals[f"{name}-cost_per_scale"]) * s
        )
        m.expr[f"{name}-cost_per_100km"] = term
        total = total + term
        weighted = (
            weighted
            + m.param(f"{name}-cost_fixed_weighted", vals[f"{name}-cost_fixed_weighted"])
            + m.param(f"{name}-cost_per_scale_weighted", vals[f"{name}-cost_per_scale_weighted"])
            * s
        )
    # a battery's cells cost max(calendar, wear) (convex/wear.py): the excess over calendar
    total, weighted = add_wear_cost(m, scales, total, weighted)
    m.cost_terms["component"] = total
    m.cost_terms["component_weighted"] = weighted


def build(
    problem: Problem,
    engine_on: np.ndarray,
    *,
    quad_mode: QuadMode = "cone",
    loss_penalty_eur_per_kwh: float = 1e-3,
    diagnose: bool = False,
    fuel_cones: FuelCones = "interval",
) -> Model:
    """Assemble the cvxpy problem for one engine on/off sequence (no loop over time steps).

    ``fuel_cones``: a sized engine's fuel quadratic as a cone per on interval (the default)
    or as one cone over all of them (``fuel_quadratic_kwh``).

    ``diagnose=True`` adds an unserved-power variable on the electric bus, priced far above
    everything else, so that an infeasible design solves and shows where it falls short.
    """
    m = Model(
        problem=problem,
        engine_on=np.asarray(engine_on, dtype=bool),
        quad_mode=quad_mode,
        diagnose=diagnose,
        fuel_cones=fuel_cones,
    )
    p = problem
    scales: dict[str, Any] = {"motor": scale_var(m, "motor", p.motor.scale)}
    if p.engine is not None:
        scales["engine"] = scale_var(m, "engine", p.engine.scale)
    if p.charger is not None:
        scales["charger"] = scale_var(m, "charger", p.charger.scale)
    if p.combustion is not None:
        scales["combustion"] = scale_var(m, "combustion", p.combustion.scale)
    for b in p.buffers:
        scales[b.name] = scale_var(m, b.name, b.scale, SCALE_VARIABLE_UNITS)
    m.expr["scales"] = scales
    charger_on = (
        np.asarray(p.charger.available, dtype=bool)
        if p.charger is not None
        else np.zeros(p.demand.n, bool)
    )
    define_drive(m, scales)
    define_combustion(m, scales.get("combustion", 1.0))
    define_motor(m, scales["motor"])
    define_engine(m, scales.get("engine", 1.0))
    for b in p.buffers:
        define_buffer(m, b, scales[b.name], charger_on)
        define_thermal(m, b, scales[b.name])  # pack temperature and its limit (convex/thermal.py)
    define_charger(m, scales.get("charger", 1.0))
    define_bus(m, scales["motor"])
    define_electric_range(m, scales)
    define_co2_cap(m)
    define_component_cost(m, scales)
    objective: Any = m.cost_terms["component_weighted"]
    for key in ("fuel", "electricity"):
        if key in m.cost_terms:
            objective = objective + m.cost_terms[key]
    if loss_penalty_eur_per_kwh > 0:
        for L in m.penalty_terms:
            objective = objective + loss_penalty_eur_per_kwh * m.per_100km * (m.dt_h @ L)
    if diagnose:
        objective = objective + 1e3 * m.per_100km * (m.dt_h @ m.vars["bus-unserved"])
        if "co2-excess" in m.vars:  # 10 EUR/100 km per g/km = 1e5 EUR/t: above any CO2
            # price, below unserved power (1000 EUR/kWh) and a final shortfall (100 EUR/kWh)
            objective = objective + 10.0 * m.vars["co2-excess"]
        for b in p.buffers:  # 100 EUR/kWh: cheaper than unserved power, dearer than any price
            if f"{b.name}-final_shortfall" in m.vars:
                objective = (
                    objective
                    + 1e2
                    * m.per_100km
                    * (energy_unit_j(b) / J_PER_KWH)
                    * m.vars[f"{b.name}-final_shortfall"]
                )
    m.expr["objective"] = objective
    m.cvx = cp.Problem(cp.Minimize(objective), m.constraints)
    return m
