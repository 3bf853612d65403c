# P2 parallel HEV ("hypothetical Ford Focus HEV") on the NEDC by DP with three states: SOC, gear
# and engine on/off. Source of the model: A. K. Marroquin, "Optimizing Power Split Controls in
# Hybrid-Electric Vehicles through Dynamic Programming", TU Dresden internship report, 2016 ("the
# report"); what it gives and lacks: docs/references/p2_report.md. Its Table 1 lost every name and
# value, so nearly every number here is assumed. As the reference notes propose, the engine, motor
# and battery are those of DPM's parallel-HEV example (DPM v1.1.2 hev.m, Sundstrom & Guzzella 2009;
# shared/reference/dpm_parallel_hev_jn1015.json; the same data as configs/dpm_parallel_hev_jn1015.yaml).
# The report gives no usable result to match: its 3-13 L (about 10 L charge-sustaining) over 11 km
# is not physical (the report suspects its own units); this model gives a few tenths of a litre.
# Solved by the parallel DP built from the model (hevstudy/dp/formulations/parallel.py), as
# every parallel study: SOC x gear x engine on/off (10 modes), the motor's power the control,
# adjacent shifts, the shift and start penalties the modes' switching costs, the motor read on
# its map (dp_losses: map), the crank's inertia while the engine runs, no firing below idle.
# Grid: 201 SOC points x 21 motor powers x 10 modes runs in seconds; change it with
# --set solver.soc_points=401 --set solver.control_points=41. Charge-sustaining 345.74 g
# (4.21 L/100 km), the figure of the study's former formulation of its own (345.99 g, removed in
# issue 25) to 0.07 %; docs/dp_formulations.md, "The P2 report"; tests/test_dp_p2.py.
name: p2-hev-nedc
description: P2 parallel HEV on NEDC, DP over SOC x gear x engine on/off with the motor's power as the control
topology: parallel
method: dp
vehicle:
  mass_kg: 1500                      # assumed, because Table 1 is empty: Focus-class kerb ~1300 kg + P2 kit ~100 kg + 100 kg NEDC reference load
  aero: {kind: drag_area, drag_coefficient: 0.30, frontal_area_m2: 2.2}   # assumed: typical C-segment values (eq. (5)'s c_alpha v^2 has no numbers)
  rolling_resistance_coefficient: 0.010   # assumed: passenger-car tyres 0.008-0.015 (Guzzella & Sciarretta ch. 2); eq. (5)'s c_beta
  wheel_radius_m: 0.30               # assumed: 205/55 R16 ~0.31 m; DPM's example uses 0.3 m (eq. (4)'s r)
  rotating_inertia: {kind: equivalent_mass, mass_kg: 0}   # assumed 0, because eq. (5) has none; engine and motor inertias act at the crank (below)
  auxiliary_power_w: 300             # assumed: typical base electrical load 200-500 W (eq. (9)'s P_AUX), drawn from the battery
  air_density_kg_per_m3: 1.2         # assumed: standard air
  source: Marroquin 2016 (model); all values assumed, docs/references/p2_report.md section 1b
components:
  engine:
    type: engine
    source: >-
      DPM v1.1.2 hev.m engine (Willans form: fuel power = (T + T_drag(w)) w / eta(w)), as the
      reference notes propose; the 850 rpm point is DPM's own linear extrapolation of its map
      (hev.m interpolates with 'extrap'), added because the report's idle speed lies below DPM's
      first map speed (112 rad/s)
    max_power_kw: 98.59              # DPM map: max of T_max w
    idle_speed_rpm: 850              # report (DP Implementation): omega_ICE,MIN = 89 rad/s "or 850 RPM"; engine on below it is infeasible
    below_idle: "off"                # report: the engine cannot run below it (no clutch slip)
    max_speed_rpm: 4803.3            # DPM map's last speed, 503 rad/s
    inertia_kgm2: 0.14               # DPM hev.m; acts at the crank while the engine is on (clutch closed)
    start_penalty_g: 0               # report: "no penalties were assigned" (Fig. 6 caption); e.g. --set components.engine.start_penalty_g=0.2 (~2 s of idling)
    limits:
      speed_rpm: [850, 1069.52, 1604.28, 2139.04, 2673.8, 3208.56, 3743.32, 4268.54, 4803.3]   # 89, 112..503 rad/s
      max_torque_nm: [115.0, 129, 163, 190, 194, 197, 199, 198, 196]                          # DPM; 115 at 850 rpm extrapolated
    loss:
      kind: willans
      speed_rpm: [850, 1069.52, 1604.28, 2139.04, 2673.8, 3208.56, 3743.32, 4268.54, 4803.3]
      efficiency: [0.4242, 0.423, 0.42, 0.446, 0.445, 0.446, 0.445, 0.44, 0.423]               # DPM indicated efficiency; 0.4242 extrapolated
      drag_torque_nm: [22.24, 22.24, 22.24, 22.47, 23.37, 24.65, 27.27, 29.85, 29.77]          # DPM drag torque (held below 112 rad/s, as hev.m clamps it)
  motor:
    type: electric_machine
    source: DPM v1.1.2 hev.m P2 motor on the crank shaft (efficiency map on 13 speeds x 17 |torque| points), as the reference notes propose
    max_power_kw: 24.5             # DPM map: max of T_max w [kW] (the notes' "30 kW peak" is approximate; DPM's own limits are used)
    inertia_kgm2: 0.03             # DPM hev.m; always at the crank (P2: motor between clutch and gearbox)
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
    source: DPM v1.1.2 hev.m overall crank-to-wheel ratios (first five), as the reference notes propose; the report gives none
    ratios: [17, 9.6, 6.3, 4.6, 3.7]     # assumed: 5 gears of DPM's example (eq. (4)'s gamma(g))
    efficiency: 0.95                     # assumed: DPM's example, used as eq. (6a)'s eta_g
    shift_penalty_g: 0                   # report: beta_g not assigned (Fig. 6 caption); e.g. --set components.gearbox.shift_penalty_g=0.1
  battery:
    type: battery
    source: DPM v1.1.2 hev.m battery (1.5 kWh, OCV 230-257 V, R tables), as the reference notes propose; shaped like the report's Fig. 4 (OCV rising with SOC)
    cells_series: 1                      # the tables describe the whole pack
    cell:
      kind: tabulated
      soc: [0, 0.2, 0.4, 0.6, 0.8, 1]
      ocv_v: [230, 240, 245, 250, 255, 257]
      r_discharge_ohm: [1.75, 0.6, 0.4, 0.3, 0.3, 0.3]
      r_charge_ohm: [0.35, 0.5, 0.85, 1, 2, 5]
      capacity_ah: 6
      coulombic_efficiency_charge: 0.9
    max_discharge_current_a: 100         # DPM hev.m
    max_charge_current_a: 125            # DPM hev.m
    soc_min: 0.3                         # assumed, because the report lets SOC run 0-100 %: a usual HEV window, and it keeps the DPM tables' steep ends out
    soc_max: 0.9
    soc_initial: 0.6                     # report (Results): "starting state of charge ... of 60%"
prices:
  fuel_lhv_mj_per_kg: 42.5               # DPM hev.m: 42.5e6 J/kg (the report's own LHV is suspect, Results)
  fuel_density_kg_per_l: 0.745           # gasoline, as DPM's reference README
cycle:
  name: nedc                             # report: NEDC, 4 x UDC + EUDC, 1 s steps (eq. (4) text); flat ("defined here flat")
solver:
  soc_points: 201                        # assumed; the report's 1000 J steps would be 5401 points over 0-100 %
  control_points: 21                     # motor powers between the engine's and the motor's limits per stage and gear
  terminal: boundary_line
  final_soc_min: 0.6                     # charge-sustaining: final SOC = the initial 60 %
  final_soc_max: 0.6005                  # a window, not a point: with the engine off only u = 1 is possible
  final_soc_targets: [0.4, 0.5, 0.6, 0.7, 0.8]   # report: "all reachable final SOC values" at once; fuel per target in extra.family
  options:
    dp_losses: map                       # the motor's DPM map read by bilinear interpolation, as DPM
