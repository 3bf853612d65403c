# The scale benchmark's problem (benchmarks/convex_scale.py): a series plug-in car that sizes its
# battery on a long cycle, charging whenever it is parked for 10 min or more. A benchmark
# fixture, not a case study: every number is assumed (typical of a compact series PHEV) unless
# its comment names a source; the cycle is set by the benchmark (WLTC 3b, WLTC 3b x 10, long haul).
name: series-plugin-scale
description: Series plug-in car sizing its battery (convex scale benchmark)
topology: series
method: convex
vehicle:
  mass_kg: 1500                  # assumed: compact car without the sized battery
  aero: {kind: drag_area, drag_coefficient: 0.30, frontal_area_m2: 2.2}   # assumed: typical compact car
  rolling_resistance_coefficient: 0.009   # assumed: low-rolling-resistance tyres
  wheel_radius_m: 0.30           # assumed: 195/65 R15
  source: assumed compact car
components:
  egu:
    type: egu
    source: assumed 50 kW range extender; fuel power quadratic in electric power (paper eq. 33)
    max_power_kw: 50
    loss: {kind: quadratic, c0_kw: [2.0], c1: [1.5], c2_per_kw: [0.002]}   # assumed: about 36 % peak efficiency
    cost_eur_per_kw: 43          # convex.md (the Chalmers group's EGU figure)
  motor:
    type: electric_machine
    source: assumed 80 kW traction machine; loss quadratic in power (paper eq. 7)
    max_power_kw: 80
    loss: {kind: quadratic, c0_kw: [0.5], c1: [0.05], c2_per_kw: [0.001]}  # assumed: about 92 % at 40 kW
  final_drive: {type: final_drive, ratio: 8.0, efficiency: 0.97}   # assumed
  battery:
    type: battery
    source: "Saft VL 45E cells as configs/city_bus_buffers.yaml (datasheet 45 Ah, 1.07 kg)"
    scale: {min: 0.1, max: 4.0}  # free: 1 = 96 cells, 15.6 kWh nominal
    cells_series: 96             # the nominal pack (a choice, not a datum)
    cell: {kind: affine, u0_v: 3.4, capacitance_f: 270000, capacity_ah: 45, resistance_ohm: 0.0012}   # as configs/city_bus_buffers.yaml
    soc_min: 0.2                 # paper (case study 1)
    soc_max: 0.8
    max_discharge_current_a: 150 # assumed, as the bus
    max_charge_current_a: 112.5
    mass_kg_per_cell: 1.07       # datasheet
    packaging_mass_factor: 1.15  # convex.md
    cost_eur_per_kwh: 500        # assumed, as the bus
    lifetime_years: 10           # assumed
  charger:
    type: charger
    source: assumed 11 kW three-phase wallbox at 95 % (paper's charger efficiency)
    power_kw: 11
    efficiency: 0.95
prices:
  fuel_eur_per_l: 1.6            # convex.md
  fuel_lhv_mj_per_kg: 42.9       # petrol (EN 228), typical
  fuel_density_kg_per_l: 0.745   # petrol, typical
  electricity_eur_per_kwh: 0.15  # assumed, as configs/phev_parallel.yaml
  yearly_distance_km: 15000      # assumed: a private car
  interest_rate: 0.05            # convex.md
  lifetime_years: 12             # assumed
charging:
  mode: parking                  # as the convex paper's case study 2: charge when parked >= 10 min
  min_parking_s: 600
  charger: charger
cycle: {name: wltc_class3b}      # the benchmark sets the cycle per case
solver:
  backend: clarabel
  engine_on_thresholds_kw: [10]  # one schedule: the benchmark times one solve
