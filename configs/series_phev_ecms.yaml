# The series plug-in car of configs/series_phev.yaml with its sizes fixed at that study's convex
# optimum (motor 1.19, EGU 0.676, battery 1.758: the header of configs/series_phev.yaml, 1.760 since
# the motor's converter loss became c1_abs) on one
# WLTC 3b trip without charging and the battery starting mid-window: the charge-sustaining
# operation of the plug-in after its electric range, where an online controller (ECMS, issue 15)
# is judged against the DP optimum on the same model (docs/ecms.md). Everything else is
# configs/series_phev.yaml's, with its provenance notes.
# `hevstudy run configs/series_phev_ecms.yaml`: ECMS with the equivalence factor from the
# convex co-state, the DP optimum beside it (compare_dp), and UDDS as a cycle it was not tuned on.
name: series-phev-ecms
description: Series PHEV car at its convex sizes, charge-sustaining on one WLTC 3b trip; ECMS against DP
topology: series
method: ecms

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
    scale: 0.676                 # configs/series_phev.yaml convex optimum
    mass_kg_per_kw: 1.5          # as the engine of configs/phev_parallel.yaml (assumed there: engine with its systems)
    cost_eur_per_kw: 43          # convex.md: 43 EUR/kW (the group's EGU figure), as configs/phev_parallel.yaml
    lifetime_years: 12           # as configs/phev_parallel.yaml
  motor:
    type: electric_machine
    source: "configs/phev_parallel.yaml motor (35 kW, loss quadratic per speed, eq. 45; loss model assumed there)"
    max_power_kw: 35
    scale: 1.19                  # configs/series_phev.yaml convex optimum (1.187, rounded up)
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
    scale: 1.758                 # configs/series_phev.yaml convex optimum (35.2 cells, 5.86 kWh) with the signed motor c1 shipped before issue 23; 1.760 since (c1_abs), kept: 0.1 % apart
    cells_series: 20             # nominal pack, as configs/phev_parallel.yaml (a choice, not a datum)
    cell: {kind: affine, u0_v: 3.4, capacitance_f: 270000, capacity_ah: 45, resistance_ohm: 0.0012}   # as configs/city_bus_buffers.yaml
    soc_min: 0.2                 # as configs/phev_parallel.yaml (paper)
    soc_max: 0.8
    # charge-sustaining operation: the middle of the window, where the ECMS literature and the
    # DP start and end (the plug-in after its electric range)
    soc_initial: 0.5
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

charging:
  mode: none                     # one trip, no plug: charge-sustaining

cycle:
  name: wltc_class3b

solver:
  backend: clarabel
  engine_on_thresholds_kw: [10, 15, 20, 1000]   # as configs/series_phev.yaml (the convex run that gives the co-state)
  ecms:
    equivalence: convex          # the convex solution's co-state of the battery energy balance
    soc_feedback: 150            # s = s0 + k (soc_ref - soc), k per unit SOC [-]: docs/ecms.md, tuning
    compare_dp: true             # the DP optimum on the same study, and the gap
    test_cycles: [udds]          # cycles it was not tuned on, with the same factor
