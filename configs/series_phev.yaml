# A series plug-in hybrid car on a commuter day, written for the convex method (free sizes) and
# solved by DP at the convex's sizes (hevstudy.dp.formulations.series). The car, the motor, the
# battery, the charger, the prices and the day are those of configs/phev_parallel.yaml (case
# study 2 of the convex paper, Egardt et al., IEEE CSM 2014); the engine-generator unit (EGU)
# is the city bus's of configs/city_bus_buffers.yaml scaled by the perspective to 40 kW.
# "assumed, because ..." marks values that no source at hand gives.
# `hevstudy run configs/series_phev.yaml` (convex, clarabel; 8 solves of 1.5-6.6 s, 30 s in all
# on 2 shared cores): motor 1.187 (41.5 kW), EGU 0.676 (27.0 kW), battery 1.760 (35.2 cells,
# 5.86 kWh, 3.52 usable), engine on above 15 kW; 3.14 operational + 3.96 component = 7.09
# EUR/100 km, 0.78 L and 12.56 kWh per 100 km (2026-12-24, the motor's converter loss as
# c1_abs; with the signed c1 shipped before: battery 1.758, 3.12 + 3.96 = 7.07 EUR/100 km,
# 12.44 kWh). tests/test_dp_series_model.py solves the DP at these sizes (rounded up: motor
# 1.19, EGU 0.68, battery 1.76).
name: series-phev
description: Series PHEV car sizing motor, EGU and battery; two WLTC 3b trips, charging while parked
topology: series
method: convex

vehicle:
  mass_kg: 1400                  # as configs/phev_parallel.yaml (compact car without the sized parts)
  aero: {kind: drag_area, drag_coefficient: 0.30, frontal_area_m2: 2.2}   # as configs/phev_parallel.yaml
  rolling_resistance_coefficient: 0.009   # as configs/phev_parallel.yaml
  wheel_radius_m: 0.30           # as configs/phev_parallel.yaml
  # assumed, because neither source gives one: the low-voltage loads of a car (lights, pumps,
  # fans, electronics), typically 0.2-0.5 kW; off while parked (charging.auxiliary_while_parked)
  auxiliary_power_w: 300
  source: configs/phev_parallel.yaml and assumptions noted per field

components:
  egu:
    type: egu
    source: "configs/city_bus_buffers.yaml's EGU (loss quadratic in P_Ge, eq. 46) scaled to 40 kW"
    max_power_kw: 40             # assumed, because a series car needs about its mean highway power: a choice, sized by the optimiser
    # the bus's loss 10 kW + 1.4 P + 2.6e-3 P^2 (P in kW) at scale 150/40 = 3.75 is this loss at
    # scale 1 by the perspective s f(P/s): c0 = 10 / 3.75, c1 = 1.4, c2 = 2.6e-3 x 3.75; about
    # 36 % efficient at 10-25 kW and 35 % at 40 kW
    loss: {kind: quadratic, c0_kw: [2.6667], c1: [1.4], c2_per_kw: [0.00975]}
    # a warm restart costs the fuel of about 9 s of idling (Gaines, Rask, Keller, Argonne, TRB
    # 2013: 10.2 cm3 per restart against 11.3 cm3 per 10 s of idling, a 2011 Ford Fusion 2.5 L;
    # US DOE Fact of the Week #1239, 2022); here 9 s of this EGU's no-load fuel at scale 1 (c0,
    # 2.667 kW): 9 s x 2.667 kW / 42.9 MJ/kg
    start_penalty_g: 0.56        # DP and ECMS only; docs/validation.md, "Switching costs"
    scale: {min: 0.25, max: 3.0}   # sized
    mass_kg_per_kw: 1.5          # as the engine of configs/phev_parallel.yaml (assumed there: engine with its systems)
    cost_eur_per_kw: 43          # convex.md: 43 EUR/kW (the group's EGU figure), as configs/phev_parallel.yaml
    lifetime_years: 12           # as configs/phev_parallel.yaml
  motor:
    type: electric_machine
    source: "configs/phev_parallel.yaml motor (35 kW, loss quadratic per speed, eq. 45; loss model assumed there)"
    max_power_kw: 35
    scale: {min: 0.5, max: 4.0}  # sized: in a series car the motor alone follows the cycle
    max_speed_rpm: 8594          # as configs/phev_parallel.yaml: 900 rad/s
    limits: {speed_rpm: [0, 8594], max_torque_nm: [200, 200]}   # as configs/phev_parallel.yaml
    loss:                        # as configs/phev_parallel.yaml: c0 = 0.15 + 0.003 w [kW], c1_abs = 0.02 (a 2 % converter loss in |P|), c1 = 0, c2 = 3 / w^2 [1/kW]
      kind: quadratic
      speed_rpm: [0, 572.958, 1145.92, 1718.87, 2291.83, 2864.79, 3437.75, 4010.7, 4583.66, 5156.62, 5729.58, 6302.54, 6875.49, 7448.45, 8021.41, 8594.37]
      c0_kw: [0.15, 0.33, 0.51, 0.69, 0.87, 1.05, 1.23, 1.41, 1.59, 1.77, 1.95, 2.13, 2.31, 2.49, 2.67, 2.85]
      c1: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
      c1_abs: [0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02]
      c2_per_kw: [0.03, 0.000833333, 0.000208333, 9.25926e-05, 5.20833e-05, 3.33333e-05, 2.31481e-05, 1.70068e-05, 1.30208e-05, 1.02881e-05, 8.33333e-06, 6.88705e-06, 5.78704e-06, 4.93097e-06, 4.2517e-06, 3.7037e-06]
    mass_kg_per_kw: 1.0          # as configs/phev_parallel.yaml
    cost_eur_per_kw: 20          # as configs/phev_parallel.yaml
    lifetime_years: 12
  final_drive:
    type: final_drive
    ratio: 7.0                   # assumed, because a single reduction must keep the motor below 900 rad/s at WLTC's 131.3 km/h (849 rad/s)
    efficiency: 0.97             # assumed: single-stage reduction gear
  battery:
    type: battery
    source: "Saft VL 45E cells as configs/phev_parallel.yaml and configs/city_bus_buffers.yaml"
    scale: {min: 0.2, max: 8.0}  # sized (1 = 20 cells, 3.24 kWh)
    cells_series: 20             # nominal pack, as configs/phev_parallel.yaml (a choice, not a datum)
    cell: {kind: affine, u0_v: 3.4, capacitance_f: 270000, capacity_ah: 45, resistance_ohm: 0.0012}   # as configs/city_bus_buffers.yaml
    soc_min: 0.2                 # as configs/phev_parallel.yaml (paper)
    soc_max: 0.8
    # assumed, because a plug-in car leaves home charged: full (the top of the window) in the
    # morning; the convex and the DP end the day at or above it (the overnight charge refills it)
    soc_initial: 0.8
    max_discharge_current_a: 150 # as configs/phev_parallel.yaml (assumed there: 3.3 C)
    max_charge_current_a: 112.5  # as configs/phev_parallel.yaml (assumed there: 2.5 C)
    mass_kg_per_cell: 1.07       # datasheet
    packaging_mass_factor: 1.15  # convex.md
    cost_eur_per_kwh: 500        # as configs/phev_parallel.yaml (assumed there)
    lifetime_years: 10           # as configs/phev_parallel.yaml
  charger:
    type: charger
    source: "configs/phev_parallel.yaml (the paper: chargers of constant 95 % efficiency; power assumed there)"
    power_kw: 3.7                # as configs/phev_parallel.yaml: a 16 A single-phase household outlet
    efficiency: 0.95             # paper
    cost_eur_per_kw: 0           # the household outlet is not charged to the car

prices:                          # as configs/phev_parallel.yaml
  fuel_eur_per_l: 1.6
  fuel_lhv_mj_per_kg: 42.9
  fuel_density_kg_per_l: 0.745
  electricity_eur_per_kwh: 0.15
  yearly_distance_km: 15000
  interest_rate: 0.05
  lifetime_years: 12

charging:                        # as configs/phev_parallel.yaml
  mode: parking
  min_parking_s: 600
  charger: charger
  auxiliary_while_parked: false

cycle:                           # as configs/phev_parallel.yaml: WLTC 3b to work, 2 h parked, WLTC 3b home, parked overnight
  name: wltc_class3b
  repeat: 2
  parking:
    - {at_s: 1800, duration_s: 7200, charging: true, dt_s: 60}
    - {at_s: 10800, duration_s: 43200, charging: true, dt_s: 600}

solver:
  backend: clarabel
  engine_on_thresholds_kw: [10, 15, 20, 1000]   # eq. 47 outer search, refined around the best (configs/phev_parallel.yaml scans 5-30 kW); 1000 = never on
