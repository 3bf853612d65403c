# DynaProg's series HEV example (F. Miretti, D. Misul, E. Spessa, "DynaProg: Deterministic
# Dynamic Programming solver for finite horizon multi-stage decision problems", SoftwareX 14,
# 2021; fmiretti/ddp-shev, MIT licence, the 'base' experiment of SHEV/shevProblemSetup.m), as an
# ordinary series study: every number from tests/data/shev_wltc3.json (shev_data.mat, WLTP3.mat).
# The reference gives the problem, not a result. Solved by the series DP built from the model
# (hevstudy/dp/formulations/series.py): the genset always on (always_on), 70 % of the braking on
# the motor (regen_share), the motor read on its map (dp_losses: map), the OCV table as it is.
# 746.96 g on the shipped grid; the independent numpy DP of the same problem
# (shared/reference/yardsticks/shev_dp_reference.py, --motor-convention physical) 745.78 g: the
# model's intervals against the reference's samples, +0.16 % (docs/dp_formulations.md,
# "DynaProg's series HEV"; docs/validation.md; tests/test_dp_shev.py).
name: shev-wltc3
description: DynaProg's series HEV on WLTC 3, genset always on, SOC state, genset power control
topology: series
method: dp
vehicle:
  mass_kg: 1200                    # shev_data.mat: vehicle mass
  aero: {kind: coastdown, a_n: 76.11, b_n_per_mps: 2.957, c_n_per_mps2: 0.3664}   # f0 + f1 v + f2 v^2 [N]
  rolling_resistance_coefficient: 0     # in f0
  wheel_radius_m: 0.3
  regen_share: 0.7                  # brake_factor: the motor takes 70 % of the braking torque, the friction brake the rest
  source: fmiretti/ddp-shev SHEV/noteData/shev_data.mat (tests/data/shev_wltc3.json)
components:
  egu:
    type: egu
    source: >-
      shev_data.mat genset: fuel = c0 u^2 + c1 u + c2 [g/s], u = P / P_max, burnt at u = 0 too;
      as fuel power P + c0' + c1' P + c2' P^2 at 42.5 kJ/g (prices.fuel_lhv_mj_per_kg): c0' =
      0.17999602284006988 g/s x 42.5 kJ/g, c1' = 1.6854909995193628 x 42.5 kJ/g / P_max - 1, c2' = 3.174992087647047 x
      42.5 kJ/g / P_max^2; the grams do not depend on the heating value chosen
    max_power_kw: 54.743589743589745
    always_on: true                      # the reference's genset never stops (it burns c2 at u = 0)
    loss: {kind: quadratic, speed_rpm: [0], c0_kw: [7.64983097070297], c1: [0.30852521391257315], c2_per_kw: [0.04502617269347701]}
  motor:
    type: electric_machine
    source: shev_data.mat motor efficiency map (14 speeds x 21 signed torques), no torque limit given
    max_power_kw: 250                    # assumed: the map's reach (300 N m x 838 rad/s), no limit in the reference
    loss:
      kind: efficiency_map
      speed_rpm: [0, 615.3846154, 1230.769231, 1846.153846, 2461.538462, 3076.923077, 3692.307692, 4307.692308, 4923.076923, 5538.461538, 6153.846154, 6769.230769, 7384.615385, 8000]   # 0..837.8 rad/s
      torque_nm: [-300, -270, -240, -210, -180, -150, -120, -90, -60, -30, 0, 30, 60, 90, 120, 150, 180, 210, 240, 270, 300]
      efficiency:
        - [0.7, 0.74, 0.76, 0.78, 0.78, 0.8, 0.82, 0.82, 0.8, 0.78, 0.52, 0.78, 0.8, 0.82, 0.82, 0.8, 0.78, 0.78, 0.76, 0.74, 0.7]
        - [0.7, 0.74, 0.76, 0.78, 0.78, 0.8, 0.82, 0.82, 0.8, 0.78, 0.52, 0.78, 0.8, 0.82, 0.82, 0.8, 0.78, 0.78, 0.76, 0.74, 0.7]
        - [0.82, 0.82, 0.84, 0.84, 0.86, 0.86, 0.86, 0.86, 0.84, 0.78, 0.52, 0.78, 0.84, 0.86, 0.86, 0.86, 0.86, 0.84, 0.84, 0.82, 0.82]
        - [0.84, 0.84, 0.86, 0.86, 0.88, 0.88, 0.88, 0.86, 0.86, 0.8, 0.52, 0.8, 0.86, 0.86, 0.88, 0.88, 0.88, 0.86, 0.86, 0.84, 0.84]
        - [0.86, 0.86, 0.86, 0.88, 0.88, 0.88, 0.88, 0.88, 0.86, 0.8, 0.52, 0.8, 0.86, 0.88, 0.88, 0.88, 0.88, 0.88, 0.86, 0.86, 0.86]
        - [0.88, 0.88, 0.88, 0.9, 0.9, 0.9, 0.9, 0.88, 0.86, 0.8, 0.52, 0.8, 0.86, 0.88, 0.9, 0.9, 0.9, 0.9, 0.88, 0.88, 0.88]
        - [0.91, 0.91, 0.92, 0.92, 0.92, 0.91, 0.91, 0.9, 0.88, 0.82, 0.52, 0.82, 0.88, 0.9, 0.91, 0.91, 0.92, 0.92, 0.92, 0.91, 0.91]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.92, 0.91, 0.91, 0.88, 0.82, 0.52, 0.82, 0.88, 0.91, 0.91, 0.92, 0.93, 0.93, 0.93, 0.93, 0.93]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.92, 0.92, 0.9, 0.84, 0.52, 0.84, 0.9, 0.92, 0.92, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.91, 0.86, 0.62, 0.86, 0.91, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.91, 0.86, 0.66, 0.86, 0.91, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.92, 0.86, 0.7, 0.86, 0.92, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.92, 0.86, 0.7, 0.86, 0.92, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93]
        - [0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.91, 0.86, 0.72, 0.86, 0.91, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93, 0.93]
  final_drive:
    type: final_drive
    ratio: 4.2
    efficiency: 1.0                      # the reference has no final-drive loss
  battery:
    type: battery
    source: shev_data.mat battery (one pack; OCV table over SOC, one resistance at 20 C, no current limit)
    cells_series: 1
    cell:
      kind: tabulated
      soc: [0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9]
      ocv_v: [165.1078359, 166.5532957, 167.6238269, 168.605933, 169.5774419, 170.0065339, 170.2742814, 170.5841369, 170.8185073, 171.0702076, 171.3384446, 171.7092618, 172.1524127, 172.6439598, 173.0212729, 173.613343, 174.6415017]
      r_discharge_ohm: [0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378]
      r_charge_ohm: [0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378, 0.08239805378]
      capacity_ah: 21.6
    soc_min: 0.4                         # shevProblemSetup.m: SOC grid 0.4:0.0005:0.8
    soc_max: 0.8
    soc_initial: 0.6                     # shevProblemSetup.m: x0 = 0.6
prices:
  fuel_lhv_mj_per_kg: 42.5               # assumed (the grams do not depend on it: see the EGU)
  fuel_density_kg_per_l: 0.745           # as hevstudy's other reference problems
cycle:
  file: ../cycles/shev_wltc3.csv         # WLTP3.mat, 1800 one-second stages
solver:
  soc_points: 801                        # shevProblemSetup.m: 0.4:0.0005:0.8
  control_points: 81                     # shevProblemSetup.m: u = linspace(0, 1, 81)
  terminal: boundary_line
  final_soc_min: 0.6                     # shevProblemSetup.m: final SOC in [0.6, 0.601]
  final_soc_max: 0.601
  options:
    dp_losses: map                       # the map read by bilinear interpolation, as the reference
