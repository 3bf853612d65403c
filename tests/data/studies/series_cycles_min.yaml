# series_min.yaml on two weighted cycles (cycles:), for the store and resume tests; numbers
# assumed, for tests only. Short cycles at coarse steps (JN1015 at 3 s, HWFET at 5 s) and one
# engine-on threshold keep a job to a fraction of a second once the solver is loaded.
name: tiny-series-cycles
topology: series
method: convex
vehicle:
  mass_kg: 1500
  aero: {kind: drag_area, drag_coefficient: 0.3, frontal_area_m2: 2.0}
  rolling_resistance_coefficient: 0.01
  wheel_radius_m: 0.3
components:
  egu:
    type: egu
    max_power_kw: 50
    loss: {kind: quadratic, c0_kw: [2.0], c1: [1.5], c2_per_kw: [0.002]}
  motor:
    type: electric_machine
    max_power_kw: 80
    loss: {kind: quadratic, c0_kw: [0.5], c1: [0.05], c2_per_kw: [0.001]}
  final_drive: {type: final_drive, ratio: 8.0, efficiency: 0.97}
  battery:
    type: battery
    cell: {kind: affine, u0_v: 3.6, capacity_ah: 40, resistance_ohm: 0.002}
    cells_series: 96
    soc_min: 0.2
    soc_max: 0.8
solver: {engine_on_thresholds_kw: [5]}
cycles:
  - {name: JN1015, dt_s: 3, weight: 0.6}
  - {name: HWFET, dt_s: 5, weight: 0.4, label: highway}
sweep:
  grid: {components.battery.soc_min: [0.2, 0.25]}
