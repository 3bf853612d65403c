# DPM's own parallel-HEV example (hev.m on the Japanese 10-15 cycle), as a hevstudy study.
# Source of every number: DPM v1.1.2 (Sundstrom & Guzzella, "A Generic Dynamic Programming
# Matlab Function", IEEE CCA 2009; ETH Zurich IDSC), hev.m / hev_main.m / JN1015.mat, as
# extracted in shared/reference/dpm_parallel_hev_jn1015.json (copied to tests/data/).
# DPM's results on this problem: 120.1 g of fuel converged (601 x 201, boundary line),
# 120.31 g on its coarse 61 x 21 grid with the boundary line, 136.05 g with a penalty only.
# Grid sizes: --set solver.soc_points=61 --set solver.control_points=21 gives DPM's coarse grid.
# Solved by the parallel DP built from the model (hevstudy/dp/formulations/parallel.py), as
# every parallel study: gears from the cycle (gears: schedule), the motor read on its map
# (dp_losses: map, DPM's bilinear interpolation), the engine's Willans line, the crank's inertia
# while the engine runs, no firing below 100 rad/s (below_idle: off), the tabulated pack.
# 120.08 g on the shipped grid (DPM: 120.1; docs/validation.md, "DPM's parallel HEV";
# docs/dp_formulations.md; tests/test_dp_dpm.py).
name: dpm-parallel-hev-jn1015
description: DPM example, 1800 kg parallel HEV on JN1015, SOC state, torque-split control
topology: parallel
method: dp
vehicle:
  mass_kg: 1800                      # hev.m: m = 1800 kg (inertial term 1800 a)
  aero: {kind: coastdown, a_n: 144, b_n_per_mps: 0, c_n_per_mps2: 0.48}  # hev.m: 144 + 0.48 v^2 [N]
  wheel_radius_m: 0.3                # hev.m: r = 0.3 m
  source: DPM v1.1.2 hev.m
components:
  engine:
    type: engine
    source: DPM v1.1.2 hev.m (engine maps on 8 speeds, 112..503 rad/s)
    max_power_kw: 98.59             # max over the map of T_max * w [kW]
    idle_speed_rpm: 954.9297       # hev.m: engine cannot fire below 100 rad/s
    below_idle: "off"                # hev.m: no clutch slip; below 100 rad/s the engine is off
    inertia_kgm2: 0.14               # hev.m: J_e dw/dt on the engine torque while it runs
    limits:
      speed_rpm: [1069.52, 1604.28, 2139.04, 2673.8, 3208.56, 3743.32, 4268.54, 4803.3]   # 112..503 rad/s
      max_torque_nm: [129, 163, 190, 194, 197, 199, 198, 196]
    loss:                            # fuel power = (T_e + T_drag(w)) w / eta(w): a Willans line
      kind: willans
      speed_rpm: [1069.52, 1604.28, 2139.04, 2673.8, 3208.56, 3743.32, 4268.54, 4803.3]
      efficiency: [0.423, 0.42, 0.446, 0.445, 0.446, 0.445, 0.44, 0.423]
      drag_torque_nm: [22.24, 22.24, 22.47, 23.37, 24.65, 27.27, 29.85, 29.77]
  motor:
    type: electric_machine
    source: DPM v1.1.2 hev.m (efficiency map on 13 speeds x 17 |torque| points)
    max_power_kw: 24.5             # max over the map of T_max * w [kW]
    inertia_kgm2: 0.03
    limits:
      speed_rpm: [0, 477.465, 954.93, 1432.39, 1909.86, 2387.32, 2864.79, 3342.25, 3819.72, 4297.18, 4774.65, 5252.11, 5729.58]   # 0..600 rad/s
      max_torque_nm: [130, 130, 130, 110, 105, 95, 80, 70, 59, 50, 40, 32, 28]
    loss:
      kind: efficiency_map
      speed_rpm: [0, 477.465, 954.93, 1432.39, 1909.86, 2387.32, 2864.79, 3342.25, 3819.72, 4297.18, 4774.65, 5252.11, 5729.58]
      torque_nm: [0, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110, 120, 130, 140, 150, 160]    # |T|; generating uses the same efficiency
      efficiency:
          - [0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5]
          - [0.68, 0.7, 0.71, 0.71, 0.71, 0.71, 0.7, 0.7, 0.69, 0.69, 0.69, 0.68, 0.67, 0.67, 0.67, 0.67, 0.67]
          - [0.68, 0.75, 0.8, 0.81, 0.81, 0.81, 0.81, 0.81, 0.81, 0.81, 0.8, 0.8, 0.79, 0.78, 0.77, 0.76, 0.76]
          - [0.68, 0.77, 0.81, 0.85, 0.85, 0.85, 0.85, 0.85, 0.85, 0.84, 0.84, 0.83, 0.83, 0.82, 0.82, 0.8, 0.79]
          - [0.68, 0.78, 0.82, 0.87, 0.88, 0.88, 0.88, 0.88, 0.88, 0.87, 0.87, 0.86, 0.86, 0.85, 0.84, 0.83, 0.83]
          - [0.68, 0.78, 0.82, 0.88, 0.88, 0.89, 0.89, 0.89, 0.88, 0.88, 0.87, 0.85, 0.85, 0.84, 0.84, 0.84, 0.83]
          - [0.69, 0.78, 0.83, 0.87, 0.88, 0.89, 0.89, 0.88, 0.87, 0.85, 0.85, 0.84, 0.84, 0.84, 0.84, 0.84, 0.83]
          - [0.69, 0.73, 0.82, 0.86, 0.87, 0.88, 0.87, 0.86, 0.85, 0.84, 0.84, 0.84, 0.84, 0.84, 0.84, 0.84, 0.83]
          - [0.69, 0.71, 0.8, 0.83, 0.85, 0.86, 0.85, 0.85, 0.84, 0.84, 0.84, 0.84, 0.84, 0.84, 0.83, 0.83, 0.83]
          - [0.69, 0.69, 0.79, 0.82, 0.84, 0.84, 0.84, 0.84, 0.83, 0.83, 0.83, 0.83, 0.83, 0.83, 0.83, 0.82, 0.82]
          - [0.69, 0.68, 0.75, 0.81, 0.82, 0.81, 0.81, 0.81, 0.81, 0.81, 0.81, 0.8, 0.8, 0.8, 0.8, 0.8, 0.8]
          - [0.69, 0.68, 0.73, 0.8, 0.81, 0.8, 0.76, 0.76, 0.76, 0.76, 0.76, 0.76, 0.76, 0.76, 0.75, 0.75, 0.75]
          - [0.69, 0.68, 0.71, 0.75, 0.75, 0.75, 0.75, 0.75, 0.75, 0.75, 0.75, 0.75, 0.74, 0.74, 0.74, 0.74, 0.74]
  gearbox:
    type: gearbox
    source: DPM v1.1.2 hev.m (overall crank-to-wheel ratios; the cycle prescribes the gear)
    ratios: [17, 9.6, 6.3, 4.6, 3.7, 3.5]
    efficiency: 0.95
  battery:
    type: battery
    source: DPM v1.1.2 hev.m (one pack, tables over SOC)
    cells_series: 1                  # the tables describe the whole pack
    cell:
      kind: tabulated
      soc: [0, 0.2, 0.4, 0.6, 0.8, 1]
      ocv_v: [230, 240, 245, 250, 255, 257]
      r_discharge_ohm: [1.75, 0.6, 0.4, 0.3, 0.3, 0.3]
      r_charge_ohm: [0.35, 0.5, 0.85, 1, 2, 5]
      capacity_ah: 6
      coulombic_efficiency_charge: 0.9
    max_discharge_current_a: 100
    max_charge_current_a: 125
    soc_min: 0.4                     # hev_main.m: SOC grid 0.4..0.7
    soc_max: 0.7
    soc_initial: 0.55                # hev_main.m: x0 = 0.55
prices:
  fuel_lhv_mj_per_kg: 42.5           # hev.m: 42.5e6 J/kg
  fuel_density_kg_per_l: 0.745       # shared/reference/README.md: 3.87 L/100 km at 0.745 kg/L
cycle:
  name: jn1015                       # DPM's JN1015.mat, with the prescribed gear per step
solver:
  soc_points: 601
  control_points: 201
  terminal: boundary_line
  final_soc_min: 0.55                # hev_main.m: final SOC in [0.55, 0.56]
  final_soc_max: 0.56
  options:
    gears: schedule                  # hev.m: the cycle prescribes the gear per step
    dp_losses: map                   # hev.m: the motor's map read by bilinear interpolation
