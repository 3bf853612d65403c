# The Noao series racing HEV at Magny-Cours: DP vs the rule-based controller, and endurance.
# Source: Z. Asus, E. H. Aglzim, D. Chrenko, Z. Che Daud, L. Le Moyne, "Optimization of racing
# series hybrid electric vehicle using dynamic programming", 2013 ("the paper"); every parameter,
# equation and result with what is missing: docs/references/series_racing.md. Section, table and
# equation numbers below are the paper's.
# Paper's Table 2 (regular cycle, SOC 0.54 -> 0.37): RB 1.914 kg fuel, DP 1.729 kg (-9.7 %);
# DP endurance (final SOC 0.42, "20 turns") 1.913 kg. Results here: docs/dp_formulations.md.
# An ordinary series study on the series DP built from the model (docs/dp.md): the paper's
# Table 2 is the record's energy balance, its rule-based controller the DP's baseline
# (solver.rule_based), its endurance question the DP's endurance run (solver.options.target_laps).
# Grid: 401 SOC x 11 EGU powers (0, 5, ..., 50 kW); finer with
# --set solver.soc_points=1601 --set solver.control_points=51.
name: series-racing-noao-magny-cours
description: Noao series racing HEV, 4 laps of Magny-Cours (regular), DP on SOC with EGU power control
topology: series
method: dp
vehicle:
  mass_kg: 1200                        # Table 1: m_v = 1200 kg
  aero: {kind: drag_area, drag_coefficient: 0.35, frontal_area_m2: 2.0}   # Table 1: Cx 0.35, S 2.0 m^2
  rolling_resistance_coefficient: 0.012  # Table 1: mu = 0.012
  wheel_radius_m: 0.31                 # Table 1: wheel diameter 0.62 m
  rotating_inertia:                    # eq. (2): m_r = (I_w + I_p eta_f i_f^2 + I_EM eta_f (i_f i_g)^2) / r_w^2 = 187.1 kg
    kind: inertias                     # (the paper prints 185 kg "from calculation"; we keep eq. (2)'s value)
    wheels_kgm2: 3.2                   # Sec. 2.1: I_w = 3.2 kg m^2
    shaft_kgm2: 0.05                   # Sec. 2.1: I_p = 0.05 kg m^2
    motor_kgm2: 1.8                    # Sec. 2.1: I_EM = 1.8 kg m^2
    final_ratio: 2.9                   # Sec. 2.1: transmission ratio 2.9
    gear_ratio: 1.0                    # Sec. 2.1: single reduction (no gearbox)
    efficiency: 0.95                   # Sec. 2.1: mechanical efficiency 0.95
  auxiliary_power_w: 0                 # the paper mentions no auxiliaries; assumed 0, because (8) balances without them
  air_density_kg_per_m3: 1.2           # assumed, because not stated: standard air
  source: Asus et al. 2013, Table 1 and Sec. 2.1
components:
  egu:
    type: egu
    source: >-
      Sec. 2.1.2: 3-cylinder 1.0 L DI gasoline, 50 kW, with a 54 kW generator, on its optimal
      operating line in 5 kW steps. The map (Fig. 5) has no numbers: assumed Willans line in
      electrical output, P_fuel = (P_EG + 7.5 kW) / 0.316 (docs/references/series_racing.md 1c),
      calibrated so that eta_EG(50 kW) = 0.275, near the tables' highest mean 0.2708, and
      eta_EG(20 kW) = 0.23
    max_power_kw: 50                   # assumed, because P_EG,max is not stated: the engine's 50 kW nominal (the generator's 54 kW is not the limit)
    min_power_kw: 5                    # Sec. 2.1.2: operating line "traced along an increment of 5kW"; with it the DP's powers are 0, 5, ..., 50 kW
    loss:                              # loss = fuel power - electrical power = 7.5/0.316 kW + (1/0.316 - 1) P
      kind: quadratic
      c0_kw: [23.734177]               # 7.5 / 0.316
      c1: [2.164557]                   # 1 / 0.316 - 1
      c2_per_kw: [0.0]
    start_penalty_g: 0                 # Sec. 2.1.2: EG dynamics neglected
  motor:
    type: electric_machine
    source: >-
      EM 90 kW / 220 N m nominal, 167 kW / 400 N m peak (auto-innovations.com, 26 Oct 2012, trade
      press); eta_EM of eq. (1) has no value in the paper
    max_power_kw: 167                  # public peak power (not in the paper)
    loss:                              # assumed, because eq. (1)'s eta_EM has no value: 0.92 constant (motor + power conditioner, typical cycle average)
      kind: efficiency_map             # read as a table (solver.options.dp_losses: map): P_elec = P / 0.92 driving, 0.92 P braking
      speed_rpm: [1000, 5000]          # the lap's motor speeds, 1180 to 4810 rpm (47 to 194 km/h)
      torque_nm: [0, 1500]             # every torque the lap asks (up to 1355 N m, 167 kW at 1180 rpm): eq. (1) has no torque limit, the public 400 N m peak is not applied
      efficiency: [[0.92, 0.92], [0.92, 0.92]]
    limits:                            # only the regeneration cap: driving is limited by the 167 kW alone
      # assumed, calibrated: regeneration capped at 52 kW electrical (52 / 0.92 = 56.52 kW at the shaft)
      # so that 4 laps need the paper's sum P_req = 32.448 MJ (net); as a generating torque curve
      # -56.52 kW / w on 33 speeds 5 % apart (linear in between: at most 0.06 % above the cap)
      speed_rpm: [1100, 1155, 1212.8, 1273.4, 1337.1, 1403.9, 1474.1, 1547.8, 1625.2, 1706.5, 1791.8,
        1881.4, 1975.4, 2074.2, 2177.9, 2286.8, 2401.2, 2521.2, 2647.3, 2779.6, 2918.6, 3064.6,
        3217.8, 3378.7, 3547.6, 3725, 3911.2, 4106.8, 4312.1, 4527.7, 4754.1, 4991.8, 5241.4]
      max_torque_nm: [1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500,
        1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500, 1500,
        1500, 1500, 1500, 1500, 1500]
      min_torque_nm: [-490.68, -467.31, -445.04, -423.86, -403.67, -384.46, -366.15, -348.72, -332.11,
        -316.29, -301.23, -286.88, -273.23, -260.22, -247.83, -236.03, -224.78, -214.08,
        -203.88, -194.18, -184.93, -176.12, -167.74, -159.75, -152.14, -144.9, -138, -131.43,
        -125.17, -119.21, -113.53, -108.13, -102.98]
  final_drive:
    type: final_drive
    ratio: 2.9                         # Sec. 2.1
    efficiency: 0.95                   # assumed, because eq. (1)'s eta_trans has no value: the paper's 0.95 of eq. (2)
    source: Asus et al. 2013 Sec. 2.1
  battery:
    type: battery
    source: >-
      Sec. 2.1.1: "three Lithium-ion batteries of 500V nominal voltage", OCV per cell eq. (5),
      SOC in [0.09, 0.9] (13). Cell count, capacity and resistance are not stated
    cells_series: 132                  # assumed, because n_cell is not stated: 500 V / 3.80 V (eq. (5) at SOC 0.5)
    cell:
      kind: tabulated
      # eq. (5): u = 3.685 + 0.2156 SOC - 0.1178 SOC^2 + 0.321 SOC^3 - 1.031 exp(-35 SOC) [V],
      # tabulated every 0.025 in SOC (41 points, linear in between)
      soc: [0, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.175, 0.2, 0.225, 0.25, 0.275, 0.3, 0.325,
        0.35, 0.375, 0.4, 0.425, 0.45, 0.475, 0.5, 0.525, 0.55, 0.575, 0.6, 0.625, 0.65, 0.675,
        0.7, 0.725, 0.75, 0.775, 0.8, 0.825, 0.85, 0.875, 0.9, 0.925, 0.95, 0.975, 1]
      ocv_v: [2.654, 3.260537, 3.516365, 3.625957, 3.674569, 3.697758, 3.710363, 3.718587, 3.725036,
        3.730811, 3.73639, 3.741989, 3.747717, 3.753635, 3.759787, 3.76621, 3.772935, 3.779994,
        3.787416, 3.795233, 3.803475, 3.812171, 3.821352, 3.831047, 3.841288, 3.852104,
        3.863524, 3.87558, 3.888301, 3.901717, 3.915859, 3.930757, 3.94644, 3.962939, 3.980284,
        3.998504, 4.017631, 4.037694, 4.058723, 4.080748, 4.1038]
      # assumed, because R is not stated: 0.15 ohm per pack / 132 cells (a ~44 Ah high-power pack);
      # eta_ESS ~ 1 in the tables shows R hardly matters
      r_discharge_ohm: &r_cell [0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114,
        0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114,
        0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114,
        0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114, 0.00114,
        0.00114, 0.00114, 0.00114, 0.00114, 0.00114]
      r_charge_ohm: *r_cell
      capacity_ah: 37.77               # assumed: C_t = 68 MJ, the value every table row implies (sum P_bat / delta SOC), / (132 x 3.8035 V) / 3600
    soc_min: 0.09                      # eq. (13)
    soc_max: 0.9                       # eq. (13)
    soc_initial: 0.54                  # Table 2: SOC initial 0.54
    max_discharge_current_a: 334       # assumed: P_ESS,max = 167 kW (the EM's peak) at 500 V
    max_charge_current_a: 300          # assumed: 150 kW at 500 V, above what regeneration (52 kW) plus the EGU (50 kW) can push
prices:
  fuel_lhv_mj_per_kg: 44.0             # Tables 2-3: sum P_fuel / sum m_fuel = 44.0 MJ/kg in every column
  fuel_density_kg_per_l: 0.745         # assumed, because not stated: gasoline
cycle:
  file: ../cycles/magny_cours_lap.csv  # one flying lap, 152.5 s, 4.411 km (see its header: built, calibrated, assumed)
  repeat: 4                            # Sec. 2.1 / Fig. 3: "four turns of the racing circuit", 610 s
  dt_s: 1.0                            # Sec. 2.1.2: "discrete time optimization of 1s interval"
solver:
  soc_points: 401                      # assumed; the paper gives no grid (about 20 M points over 611 steps)
  control_points: 11                   # 0, 5, ..., 50 kW: the 5 kW steps of Sec. 2.1.2
  terminal: boundary_line
  final_soc_min: 0.37                  # Table 2: DP to SOC final 0.37, as the RB run
  final_soc_max: 0.3705                # a window, not a point: the EGU power is gridded
  rule_based: true                     # the baseline, with the DP at its own final SOC
  options:
    dp_losses: map                     # the motor's constant 0.92 read as a table (its fitted model has no kink at 0)
    target_laps: 20                    # Sec. 3.3: endurance target, 20 turns
    endurance_soc_start: 0.9           # Sec. 3.3: "SOC depletion from 0.9 to 0.3"
    endurance_soc_floor: 0.3
    rule_kind: power_follower          # Sec. 3.2 / Fig. 9: EG power follows the request
    rule:                              # docs/references/series_racing.md section 5 (Fig. 9 thresholds); the ramp and the regen value are assumed
      p_idle_kw: 20                    # Fig. 9: 0 kW for -20 <= P_req <= 20 kW
      p_full_kw: 60                    # Fig. 9: 40 kW when P_req > 60 kW
      p_high_kw: 40
      p_regen_kw: 25                   # Fig. 9: "scattered between 15kW to 35kW" while braking; mid value assumed
      k_soc_kw: 200                    # SOC correction k (soc_ref - SOC) [kW per unit SOC]: not in the paper; assumed, because with
      soc_ref: 0.5                     # Fig. 9's thresholds alone the rule makes only 15.8 MJ on this lap (SOC 0.54 -> 0.28); calibrated to
                                       # give SOC 0.54 -> 0.37 and sum P_EG 21.8 MJ (paper: 0.37, 20.894 MJ)
    other_rules:                       # more baselines, reported in rule_based.others (not in the paper)
      thermostat: {soc_low: 0.5, soc_high: 0.55, power_kw: 40}   # assumed: EGU at the RB's 40 kW level below SOC 0.5, off above 0.55 (ends at 0.376)
