"""Case studies of the convex paper as ready ``Problem``s, with every number sourced.

Case study 1 (``city_bus_problem``), and a case-study-2 set-up (``parallel_car_problem``).

Series plug-in bus: 150 kW engine-generator unit, 200 kW motor, a battery of Saft VL 45E cells
and a supercapacitor of Maxwell BCAP2000 P270 cells, charged either at seven bus stops (10 s,
200 kW, 92 %) or once for 10 min before the route (charger power sized). Sources:
"paper" = Egardt et al. 2014 (the convex paper), "convex.md" = /work/shared/notes/convex.md
(public CVX example code of the Chalmers group, Maxwell datasheet). "assumed, because ..."
marks values no source here gives.
"""

from __future__ import annotations

import numpy as np

from hevstudy.cycles.core import Cycle
from hevstudy.errors import ConfigError
from hevstudy.physics.buffers import cell_energy_from_charge, cell_energy_from_voltage
from hevstudy.physics.losses import (
    QuadraticLossMap,
    no_load_loss_where_turning,
    power_limits_from_torque,
)
from hevstudy.powertrain.problem import (
    Buffer,
    Charger,
    Economy,
    Engine,
    EngineGenerator,
    Machine,
    Problem,
    Scale,
    demand_from_intervals,
    performance_mask,
    replace_sized,
    sized,
)

SCENARIOS = ("seven-short-charges", "one-long-charge")

# --- vehicle --------------------------------------------------------------------------------
CHASSIS_MASS_KG = 14_500.0  # convex.md: "City bus: ... 14.5 t chassis"
ROLLING_COEFFICIENT = 0.007  # assumed, because no source here gives it: typical bus tyres
DRAG_AREA_M2 = 0.7 * 7.5  # assumed: c_d 0.7 x 7.5 m^2 frontal area, typical 12 m city bus
AIR_DENSITY = 1.2  # [kg/m^3] standard air at 20 C
ROTATING_MASS_KG = 700.0  # assumed: wheels and axles, about 5 % of the chassis mass
WHEEL_RADIUS_M = 0.5  # assumed: 275/70 R22.5 bus tyre
FINAL_DRIVE_RATIO = 6.0  # assumed: motor at ~1600 rpm at 50 km/h
FINAL_DRIVE_EFFICIENCY = 0.97  # assumed: paper says "constant" without the number
PACKAGING_FACTOR = 1.15  # convex.md: "battery pack mass +15 % for packaging" (used for both)

# --- motor (paper: 200 kW EM, s_M = 1, loss quadratic per speed, eq. 45) -----------------------
MOTOR_POWER_W = 200e3  # paper, case study 1
MOTOR_BASE_SPEED_RAD_S = FINAL_DRIVE_RATIO * 25 / 3.6 / WHEEL_RADIUS_M  # assumed: base at 25 km/h
# Loss model (assumed, because the paper's Figure 9 map is not in the text): copper c_cu T^2,
# iron+friction c0 + c_w w, converter 2 % of power; at rated point ~92 % efficient.
MOTOR_C_CU = 1.5e-3  # [W/(N m)^2]
MOTOR_C0_W = 500.0  # [W]
MOTOR_C_W = 20.0  # [W/(rad/s)]
MOTOR_A1 = 0.02  # [-]

# --- engine-generator unit (paper: 150 kW EGU, loss quadratic in P_Ge, eq. 46) -----------------
EGU_POWER_W = 150e3  # paper, case study 1
# assumed, because [21] is not available here: idle fuel 10 kW, 35 % at 150 kW, best ~37 %.
EGU_A0_W = 10e3
EGU_A1 = 1.4
EGU_A2_PER_W = 2.6e-6

# --- battery: Saft VL 45E (paper [33]) ---------------------------------------------------------
VL45E_CAPACITY_AH = 45.0  # name and public datasheet: 45 Ah
VL45E_NOMINAL_V = 3.6  # public datasheet: 3.6 V nominal
VL45E_MASS_KG = 1.07  # public datasheet: ~1.07 kg
# OCV affine in SOC (paper: "approximated as affine in SOC"); assumed 3.4 V at 0 % to 4.0 V at
# 100 %, because Figure 10 is not in the text. C = Q / 0.6 V.
VL45E_U0_V = 3.4
VL45E_C_F = VL45E_CAPACITY_AH * 3600 / 0.6
VL45E_R_OHM = 1.2e-3  # assumed, because no datasheet is at hand: "low mOhm" DC resistance
VL45E_I_MAX_A = 150.0  # assumed: ~3.3C discharge for a high-energy cell
VL45E_I_MIN_A = -112.5  # assumed: 2.5C charge
SOC_MIN, SOC_MAX = 0.2, 0.8  # paper, case study 1 (convex.md gives 0.3-0.7 for the CVX code)
BATTERY_EUR_PER_KWH = 500.0  # paper, case study 1 (convex.md: 900 in the CVX code; paper wins)
BATTERY_LIFE_Y = 5.0  # assumed: typical bus battery replacement interval
BATTERY_NOMINAL_CELLS = 100.0  # nominal pack (s = 1): 16.2 kWh; a choice, not a datum

# --- supercapacitor: Maxwell BCAP2000 P270 (convex.md datasheet) -------------------------------
BCAP_C_F = 2000.0  # rated capacitance
BCAP_U_RATED_V = 2.70  # rated voltage
BCAP_R_OHM = 0.35e-3  # ESR, DC, maximum initial
BCAP_MASS_KG = 0.360  # typical mass
BCAP_I_MAX_A = 400.0  # assumed: between 170 A continuous (40 C rise) and the 1,600 A 1-s peak,
# because the duty is pulses of a few seconds
SC_U_MIN_V = BCAP_U_RATED_V / 2  # assumed: half-voltage floor, 75 % of the energy usable
SUPERCAP_EUR_PER_KWH = 10_000.0  # paper, case study 1
SUPERCAP_LIFE_Y = 10.0  # assumed: supercapacitors outlive batteries (cycle life ~1e6)
SUPERCAP_NOMINAL_CELLS = 200.0  # nominal pack: 0.41 kWh

# --- charging and prices -----------------------------------------------------------------------
CHARGER_POWER_W = 200e3  # paper: "The magnitude of charging power is 200 kW for each charger"
CHARGER_EFFICIENCY = 0.92  # paper: "constant and identical efficiency of 92%"
CHARGER_EUR_PER_KW = 50.0  # assumed: a depot charger's share per bus, only used to size it
CHARGER_LIFE_Y = 10.0  # assumed
DIESEL_EUR_PER_L = 1.6  # convex.md
DIESEL_J_PER_L = 38.6e6  # convex.md
ELECTRICITY_EUR_PER_KWH = 0.15  # assumed, because [35] is not at hand: European commercial
# tariff incl. grid fees, 0.1-0.2 EUR/kWh
INTEREST = 0.05  # convex.md
YEARLY_DISTANCE_M = 70_000e3  # convex.md: 70,000 km per year


def city_bus_cycle(
    scenario: str,
    *,
    n_stops: int = 30,
    spacing_m: float = 500.0,
    dwell_s: float = 20.0,
    cruise_kmh: float = 45.0,
) -> Cycle:
    """A synthetic flat bus line for the two scenarios (trapezoidal runs between stops).

    Not Gothenburg line 17 (its trace is not shipped): ``n_stops`` stops ``spacing_m`` apart,
    cruise 45 km/h, 0.8 m/s^2 / 1.0 m/s^2, 20 s dwell (assumed, typical city-bus figures).
    ``seven-short-charges``: chargers at seven evenly spread stops, 10 s each (paper).
    ``one-long-charge``: a 10 min charge at the first stop before the route (paper).
    """
    from hevstudy.cycles import build_bus_line

    stops = spacing_m * np.arange(n_stops)
    dwell = np.full(n_stops, float(dwell_s))
    if scenario == "seven-short-charges":
        chargers = sorted({int(round(i)) for i in np.linspace(1, n_stops - 1, 7)})
        charge = 10.0
    elif scenario == "one-long-charge":
        chargers = [0]
        dwell[0] = 600.0
        charge = 600.0
    else:
        raise ConfigError(f"unknown scenario {scenario!r}; use one of {SCENARIOS}", path="scenario")
    return build_bus_line(
        stops,
        cruise_kmh / 3.6,
        0.8,
        1.0,
        dwell,
        chargers=chargers,
        charge_s=charge,
        name=f"city bus ({scenario})",
    )


def motor_loss_map() -> QuadraticLossMap:
    """Speed-gridded quadratic loss of the 200 kW motor (eq. 45), from the assumed loss model.

    At speed w and torque T = P / w: loss = c_cu T^2 + c0 + c_w w + a1 P, so
    a0 = c0 + c_w w, a1 = 0.02, a2 = c_cu / w^2 (w floored at 5 rad/s: below that the torque
    limit keeps P small, and the floor bounds a2 for conditioning).
    """
    grid = np.arange(0.0, 400.0 + 1e-9, 10.0)
    w = np.maximum(grid, 5.0)
    return QuadraticLossMap(
        speed_grid_rad_s=grid,
        a0_w=MOTOR_C0_W + MOTOR_C_W * grid,
        a1=np.full(grid.size, MOTOR_A1),
        a2_per_w=MOTOR_C_CU / w**2,
    )


def battery(*, scale: Scale = Scale(0.05, 4.0), initial_soc: float | None = None) -> Buffer:
    q_max = VL45E_CAPACITY_AH * 3600

    def e(soc: float) -> float:
        return float(cell_energy_from_charge(soc * q_max, VL45E_U0_V, VL45E_C_F))

    cell_kg = VL45E_MASS_KG * PACKAGING_FACTOR
    cell_kwh = VL45E_NOMINAL_V * VL45E_CAPACITY_AH / 1e3
    n0 = BATTERY_NOMINAL_CELLS
    return sized(
        Buffer,
        name="battery",
        n_cells=n0,
        cell_u0_v=VL45E_U0_V,
        cell_capacitance_f=VL45E_C_F,
        cell_resistance_ohm=VL45E_R_OHM,
        cell_energy_min_j=e(SOC_MIN),
        cell_energy_max_j=e(SOC_MAX),
        cell_charge_max_c=q_max,
        cell_energy_nominal_j=cell_kwh * 3.6e6,
        cell_i_max_a=VL45E_I_MAX_A,
        cell_i_min_a=VL45E_I_MIN_A,
        current_limit="asymmetric",
        grid_power_max_w=np.inf,
        grid_power_min_w=0.0,
        initial_cell_energy_j=None if initial_soc is None else e(initial_soc),
        scale=scale,
        mass_kg_per_scale=n0 * cell_kg,
        cost_eur_per_scale=n0 * cell_kwh * BATTERY_EUR_PER_KWH,
        lifetime_years=BATTERY_LIFE_Y,
    )


def supercap(*, scale: Scale = Scale(0.05, 6.0)) -> Buffer:
    e_rated = float(cell_energy_from_voltage(BCAP_U_RATED_V, 0.0, BCAP_C_F))  # 7,290 J = 2.03 Wh
    n0 = SUPERCAP_NOMINAL_CELLS
    return sized(
        Buffer,
        name="supercap",
        n_cells=n0,
        cell_u0_v=0.0,
        cell_capacitance_f=BCAP_C_F,
        cell_resistance_ohm=BCAP_R_OHM,
        cell_energy_min_j=float(cell_energy_from_voltage(SC_U_MIN_V, 0.0, BCAP_C_F)),
        cell_energy_max_j=e_rated,
        cell_charge_max_c=BCAP_C_F * BCAP_U_RATED_V,
        cell_energy_nominal_j=e_rated,
        cell_i_max_a=BCAP_I_MAX_A,
        cell_i_min_a=-BCAP_I_MAX_A,
        current_limit="symmetric",
        scale=scale,
        mass_kg_per_scale=n0 * BCAP_MASS_KG * PACKAGING_FACTOR,
        cost_eur_per_scale=n0 * e_rated / 3.6e6 * SUPERCAP_EUR_PER_KWH,
        lifetime_years=SUPERCAP_LIFE_Y,
    )


def city_bus_problem(
    scenario: str,
    cycle: Cycle,
    *,
    buffers: tuple[Buffer, ...] | None = None,
    engine_on: np.ndarray | None = None,
) -> Problem:
    """The case-study-1 problem on ``cycle`` for ``scenario`` (``SCENARIOS``).

    The cycle's ``charging`` marks are used as they are when present; otherwise they are
    added: seven 10 s charges at seven evenly spread stops, or a 10 min standstill charge
    prepended. The charger is sized (scale 0.05-1.5 of 200 kW) only in ``one-long-charge``.
    """
    if scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario {scenario!r}; use one of {SCENARIOS}", path="scenario")
    if not np.any(cycle.charging):
        cycle = _add_charging(scenario, cycle)
    iv = cycle.intervals()
    bufs = buffers if buffers is not None else (battery(), supercap())
    baseline_mass = CHASSIS_MASS_KG + sum(b.mass_kg_fixed + b.mass_kg_per_scale for b in bufs)
    demand = demand_from_intervals(
        iv,
        time_s=cycle.time_s,
        mass_fixed_kg=CHASSIS_MASS_KG,
        baseline_mass_kg=baseline_mass,
        rolling_coefficient=ROLLING_COEFFICIENT,
        c_n_per_mps2=0.5 * AIR_DENSITY * DRAG_AREA_M2,
        rotating_mass_kg=ROTATING_MASS_KG,
        performance=performance_mask(cycle),
    )
    w_start = cycle.speed_mps[:-1] * FINAL_DRIVE_RATIO / WHEEL_RADIUS_M
    w_end = cycle.speed_mps[1:] * FINAL_DRIVE_RATIO / WHEEL_RADIUS_M
    w = 0.5 * (w_start + w_end)
    a0, a1, a2 = motor_loss_map().coefficients(w)
    a0 = no_load_loss_where_turning(a0, w_start, w_end)
    t_max = MOTOR_POWER_W / MOTOR_BASE_SPEED_RAD_S
    # at standstill the motor may still hold torque: floor the envelope at 1 kW
    p_max = np.maximum(power_limits_from_torque(w, t_max, MOTOR_POWER_W), 1e3)
    # Regenerating beyond the vertex of P + f(P) only adds loss (P_e rises again): there the
    # loss is not increasing and the relaxation would not be tight (Sidebar 3 of the paper
    # needs g strictly increasing), so the generating limit stops at the vertex and the
    # friction brake takes the rest. It binds only below ~10 rad/s.
    p_min = -np.minimum(p_max, 0.9 * (1.0 + a1) / (2.0 * a2))
    motor = sized(
        Machine,
        speed_rad_s=w,
        kinetic_rate_rad2_s3=(w_end**2 - w_start**2) / (2 * iv.dt_s),
        loss_a0_w=a0,
        loss_a1=a1,
        loss_a2_per_w=a2,
        power_max_w=p_max,
        power_min_w=p_min,
        rated_power_w=MOTOR_POWER_W,
        scale=Scale.at(1.0),  # paper: s_M = 1
        inertia_kgm2_fixed=1.0,  # assumed: rotor of a 200 kW machine, ~1 kg m^2
    )
    engine = sized(
        EngineGenerator,
        loss_a0_w=EGU_A0_W,
        loss_a1=EGU_A1,
        loss_a2_per_w=EGU_A2_PER_W,
        power_max_w=EGU_POWER_W,
        on=engine_on,
        scale=Scale.at(1.0),
    )  # EGU and motor costs left out: not sized in case study 1, eq. (31) sums sized parts
    charger = sized(
        Charger,
        available=np.asarray(iv.charging, dtype=bool),
        power_max_w=CHARGER_POWER_W,
        efficiency=CHARGER_EFFICIENCY,
        scale=Scale(0.05, 1.5) if scenario == "one-long-charge" else Scale.at(1.0),
        cost_eur_per_scale=(
            CHARGER_EUR_PER_KW * CHARGER_POWER_W / 1e3 if scenario == "one-long-charge" else 0.0
        ),
        lifetime_years=CHARGER_LIFE_Y,
    )
    economy = Economy(
        fuel_price_eur_per_l=DIESEL_EUR_PER_L,
        fuel_energy_j_per_l=DIESEL_J_PER_L,
        electricity_price_eur_per_kwh=ELECTRICITY_EUR_PER_KWH,
        interest_rate=INTEREST,
        yearly_distance_m=YEARLY_DISTANCE_M,
    )
    return Problem(
        name=f"city bus, {scenario}",
        demand=demand,
        motor=motor,
        economy=economy,
        buffers=tuple(bufs),
        engine=engine,
        charger=charger,
        final_drive_efficiency=FINAL_DRIVE_EFFICIENCY,
    )


def _add_charging(scenario: str, cycle: Cycle) -> Cycle:
    from dataclasses import replace

    chg = np.zeros(cycle.n_samples, dtype=bool)
    if scenario == "one-long-charge":
        dt = float(np.median(np.diff(cycle.time_s)))
        k = int(round(600.0 / dt))
        t = np.concatenate([dt * np.arange(k), cycle.time_s - cycle.time_s[0] + k * dt])

        def pad(x, v):
            return np.concatenate([np.full(k, v, dtype=np.asarray(x).dtype), x])

        chg = np.concatenate([np.ones(k + 1, bool), np.zeros(cycle.n_samples - 1, bool)])
        return replace(
            cycle,
            time_s=t,
            speed_mps=pad(cycle.speed_mps, 0.0),
            grade=pad(cycle.grade, cycle.grade[0]),
            stop=pad(cycle.stop, True),
            charging=chg,
            gear=None if cycle.gear is None else pad(cycle.gear, 0),
        )
    # seven stops: the first 10 s of seven evenly spread standstill runs
    st = np.asarray(cycle.stop, dtype=bool) | (cycle.speed_mps <= 1e-6)
    starts = np.flatnonzero(st & ~np.concatenate([[False], st[:-1]]))
    dt = float(np.median(np.diff(cycle.time_s)))
    k = int(round(10.0 / dt))
    for i in np.unique(np.linspace(0, starts.size - 1, min(7, starts.size)).round().astype(int)):
        j = starts[i]
        run_end = j
        while run_end + 1 < st.size and st[run_end + 1] and run_end - j < k:
            run_end += 1
        chg[j : run_end + 1] = True
    return replace(cycle, charging=chg)


# --- case study 2 (parallel plug-in car) ------------------------------------------------------
# Paper: 65 kW ICE, 35 kW EM on a 6-speed gearbox at 97 %, battery as in case study 1 with SOC
# 20-80 %, chargers at 95 %. Everything else below is assumed (a typical compact car), because
# the paper's maps and [37] are not at hand.
CAR_MASS_KG = 1400.0  # assumed: compact car without the sized components
CAR_ROLLING = 0.009  # assumed
CAR_DRAG_AREA_M2 = 0.30 * 2.2  # assumed: c_d 0.30 x 2.2 m^2
CAR_WHEEL_RADIUS_M = 0.30  # assumed
CAR_GEARS = np.array([3.6, 2.1, 1.4, 1.0, 0.8, 0.65])  # assumed ratios
CAR_FINAL_DRIVE = 3.7  # assumed
CAR_UPSHIFT_MPS = np.array([4.5, 8.5, 12.5, 17.0, 22.0])  # assumed shift speeds
CAR_DOWNSHIFT_MPS = 0.75 * CAR_UPSHIFT_MPS  # assumed hysteresis band
GEARBOX_EFFICIENCY = 0.97  # paper, case study 2
ICE_POWER_W, ICE_TORQUE_NM, ICE_IDLE_RAD_S = 65e3, 150.0, 85.0  # paper 65 kW; torque, idle assumed
ICE_EFFICIENCY, ICE_FRICTION_W_PER_RAD_S = 0.40, 8.0  # assumed Willans line: e = 0.4, friction
ICE_C2_PER_W = 1.5e-6  # assumed curvature of P_f(P) (eq. 49)
EM_POWER_W, EM_TORQUE_NM = 35e3, 200.0  # paper 35 kW; torque assumed
CHARGER_CAR_W, CHARGER_CAR_EFFICIENCY = 3.7e3, 0.95  # paper 95 %; household charger assumed


def parallel_car_problem(
    cycle: Cycle,
    *,
    battery_scale: Scale = Scale(0.05, 1.0),
    engine_scale: Scale = Scale(0.5, 1.5),
    motor_scale: Scale = Scale(0.5, 2.0),
) -> Problem:
    """Case study 2 at the Problem level: parallel PHEV car on ``cycle`` (charging marks used).

    Gears by ``powertrain.schedule.hysteresis_gears`` (later upshifts under hard acceleration);
    engine and motor speeds from the gear; below idle speed the engine slips its clutch at idle
    (speed floored, power limited by torque at idle); the motor is geared with the engine.
    """
    from hevstudy.powertrain.schedule import hysteresis_gears

    iv = cycle.intervals()
    gear = hysteresis_gears(
        iv.speed_mps,
        iv.accel_mps2,
        upshift_speed_mps=CAR_UPSHIFT_MPS,
        downshift_speed_mps=CAR_DOWNSHIFT_MPS,
    )
    ratio = CAR_GEARS[gear - 1] * CAR_FINAL_DRIVE / CAR_WHEEL_RADIUS_M
    w_start = cycle.speed_mps[:-1] * ratio
    w_end = cycle.speed_mps[1:] * ratio
    w = 0.5 * (w_start + w_end)
    bat = battery(scale=battery_scale)
    bat = replace_field(
        bat,
        n_cells=20.0,
        mass_kg_per_scale=20.0 * VL45E_MASS_KG * PACKAGING_FACTOR,
        cost_eur_per_scale=20.0 * VL45E_NOMINAL_V * VL45E_CAPACITY_AH / 1e3 * BATTERY_EUR_PER_KWH,
        lifetime_years=10.0,
    )  # 20-cell nominal pack, 3.2 kWh
    ice_mass, em_mass = 1.5 * ICE_POWER_W / 1e3, 1.0 * EM_POWER_W / 1e3  # assumed kg/kW
    baseline_mass = CAR_MASS_KG + ice_mass + em_mass + bat.mass_kg_per_scale
    demand = demand_from_intervals(
        iv,
        time_s=cycle.time_s,
        mass_fixed_kg=CAR_MASS_KG,
        baseline_mass_kg=baseline_mass,
        rolling_coefficient=CAR_ROLLING,
        c_n_per_mps2=0.5 * AIR_DENSITY * CAR_DRAG_AREA_M2,
        performance=performance_mask(cycle),
    )
    we = np.maximum(w, ICE_IDLE_RAD_S)
    e = ICE_EFFICIENCY
    engine = sized(
        Engine,
        speed_rad_s=we,
        fuel_c0_w=ICE_FRICTION_W_PER_RAD_S * we / e,
        fuel_c1=np.full(w.size, 1 / e),
        fuel_c2_per_w=np.full(w.size, ICE_C2_PER_W),
        power_max_w=power_limits_from_torque(np.maximum(w, 1.0), ICE_TORQUE_NM, ICE_POWER_W),
        rated_power_w=ICE_POWER_W,
        scale=engine_scale,
        mass_kg_per_scale=ice_mass,
        cost_eur_per_scale=43.0 * ICE_POWER_W / 1e3,  # convex.md: 43 EUR/kW (their EGU figure)
        lifetime_years=12.0,  # assumed
    )
    grid = np.arange(0.0, 900.0 + 1e-9, 20.0)
    a2 = 2.0 * MOTOR_C_CU * (200.0 / EM_TORQUE_NM) ** 2 / np.maximum(grid, 10.0) ** 2
    em_map = QuadraticLossMap(grid, 150.0 + 3.0 * grid, np.full(grid.size, MOTOR_A1), a2)
    b0, b1, b2 = em_map.coefficients(w)  # assumed: the bus motor's loss model, scaled down
    b0 = no_load_loss_where_turning(b0, w_start, w_end)
    p_max = np.maximum(power_limits_from_torque(w, EM_TORQUE_NM, EM_POWER_W), 500.0)
    motor = sized(
        Machine,
        speed_rad_s=w,
        kinetic_rate_rad2_s3=(w_end**2 - w_start**2) / (2 * iv.dt_s),
        loss_a0_w=b0,
        loss_a1=b1,
        loss_a2_per_w=b2,
        power_max_w=p_max,
        power_min_w=-np.minimum(p_max, 0.9 * (1 + b1) / (2 * b2)),
        rated_power_w=EM_POWER_W,
        scale=motor_scale,
        mass_kg_per_scale=em_mass,
        cost_eur_per_scale=20.0 * EM_POWER_W / 1e3,
        lifetime_years=12.0,  # assumed: 20 EUR/kW
    )
    charger = sized(
        Charger,
        available=np.asarray(iv.charging, bool),
        power_max_w=CHARGER_CAR_W,
        efficiency=CHARGER_CAR_EFFICIENCY,
    )
    economy = Economy(
        fuel_price_eur_per_l=DIESEL_EUR_PER_L,
        fuel_energy_j_per_l=DIESEL_J_PER_L,
        electricity_price_eur_per_kwh=ELECTRICITY_EUR_PER_KWH,
        interest_rate=INTEREST,
        yearly_distance_m=15_000e3,
    )  # assumed car mileage
    return Problem(
        name="parallel PHEV car",
        demand=demand,
        motor=motor,
        economy=economy,
        buffers=(bat,),
        combustion=engine,
        charger=charger,
        final_drive_efficiency=GEARBOX_EFFICIENCY,
        topology="parallel",
    )


def replace_field(obj, **changes):
    """``dataclasses.replace`` that also takes the ``Sizing`` fields."""
    return replace_sized(obj, **changes)
