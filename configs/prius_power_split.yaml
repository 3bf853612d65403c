# A THS-II-like power-split hybrid: the 2004-2009 Toyota Prius (NHW20) from published data,
# solved by DP (dp/formulations/power_split.py), by ECMS on the DP's columns (ecms/power_split.py),
# by the convex program's relaxation
# (convex/power_split.py) and by convex+dp (the DP's check of the convex design, its gap in
# the record's dp_check) on UDDS, HWFET and WLTC 3b, charge-sustaining.
# One planetary gear set: the 1NZ-FXE engine on the carrier, MG1 on the sun, the ring (with MG2
# directly on it, THS II has no MG2 reduction gear) to the wheels through the counter gear and
# the differential.
# Sources (found with the search tool on 2026-12-24; [*] = not re-checked in this session):
#   [ORNL] Staunton, Ayers, Marlino, Chiasson, Burress, "Evaluation of 2004 Toyota Prius Hybrid
#     Electric Drive System", ORNL/TM-2006/423, May 2006 (osti.gov 890029, abstract): engine
#     57 kW at 5000 rpm; motor (MG2) 50 kW over 1200-1540 rpm; 82 kW system at 85 km/h.
#   [WARDS] Ward's AutoWorld, "Toyota 1.5L DOHC I-4" (10 Best Engines 2004): 1NZ-FXE Atkinson,
#     111 N m at 4200 rpm; MG2 400 N m (295 lb ft) available at 1200-1540 rpm.
#   [PC] priuschat.com: power split device sun 30 / ring 78 teeth (post 1048061, the THS
#     gear set shared by NHW20 and ZVW30); THS II has MG2 1:1 with the ring gear (thread
#     128625); sun = MG1, ring = counter drive gear, carrier = engine (Toyota repair manual
#     text); MG1's ratings are not in Toyota's spec sheets (thread 59089).
#   [TOY*] Toyota NHW20 specifications, as issue 24 lists them: NiMH 28 modules x 6 cells x
#     1.2 V = 201.6 V, 6.5 Ah; Cd 0.26; kerb mass 1310 kg; overall final ratio 4.113; MG1
#     top speed 10000 rpm; MG1 about 30 kW.
# Every value that no source above gives is marked "assumed, because ...".
# Measured (hevstudy run, 2026-12-25; fuel in L/100 km; gap = dp_check.relative_gap, the
# convex's operating cost minus the DP's over the convex's, the DP on the same rated design):
#   cycle     DP      convex  gap      convex's powers at their implied speeds (exact_replay)
#   UDDS      2.559   2.485   -3.0 %   2.531
#   HWFET     3.092   2.960   -4.5 %   3.185
#   WLTC 3b   3.255   3.132   -3.9 %   3.267
#   weighted  2.799   2.699   -3.7 %   (0.55 UDDS + 0.45 HWFET)
# The convex is a relaxation, a lower bound on its own engine schedule (docs/convex.md, "Power
# split"); the published figures beside these are in docs/validation.md.
name: prius-power-split
description: 2004 Toyota Prius (THS II) power split, DP, convex and convex+dp on UDDS, HWFET and WLTC 3b
topology: power_split
method: dp
# every job by each method: the DP's optimum, the convex lower bound (its engine schedule from
# its threshold search on the ring's demand, the default thresholds 0-33 kW), and the DP on the
# convex design (here the same rated design: every size is fixed at scale 1, as published)
sweep:
  methods: [dp, ecms, convex, convex+dp]

vehicle:
  # assumed, because the test mass is not in the sources at hand: kerb 1310 kg [TOY*] + 90 kg
  # (driver and fuel, as the EPA's 300 lb loaded-vehicle allowance, rounded down)
  mass_kg: 1400
  aero: {kind: drag_area, drag_coefficient: 0.26, frontal_area_m2: 2.2}   # Cd 0.26 [TOY*]; area assumed, because the published 2.2-2.3 m^2 vary by source
  rolling_resistance_coefficient: 0.0085   # assumed, because not published: low-rolling-resistance 185/65 R15 tyres
  wheel_radius_m: 0.30             # assumed: 185/65 R15 (0.31 m unloaded), loaded radius
  auxiliary_power_w: 200           # assumed, because not published: 12 V load through the DC-DC, lights off
  source: 2004 Toyota Prius (NHW20) [TOY*]; see the header

components:
  engine:
    type: engine
    source: "1NZ-FXE Atkinson-cycle 1.5 L [WARDS][ORNL]; its fuel map is not published: Willans model assumed (below)"
    max_power_kw: 57               # [ORNL] 57 kW at 5000 rpm
    idle_speed_rpm: 1000           # assumed, because THS II runs the engine from about 1000 rpm (lowest speed of the engine-on grid)
    max_speed_rpm: 5000            # [ORNL] rated speed 5000 rpm; assumed, because no higher limit is given: the top speed
    limits:
      speed_rpm: [1000, 2000, 3000, 4200, 5000]
      max_torque_nm: [80, 98, 105, 111, 108.9]   # 111 N m at 4200 rpm [WARDS], 57 kW at 5000 rpm [ORNL]; below 4200 rpm assumed, because the curve is not published
    # assumed, because the 1NZ-FXE map is not in the sources at hand: a Willans model, indicated
    # efficiency 0.38 at 1000 rpm (heat loss at low speed) rising to 0.42, friction rising with
    # speed: best brake efficiency 0.372 (226 g/kWh at 42.9 MJ/kg) near 2000-3000 rpm at high
    # load, the figure usually quoted for the engine; 0.346 at 1200 rpm and 80 N m
    loss:
      kind: willans
      speed_rpm: [1000, 2000, 3000, 4000, 5000]
      efficiency: [0.38, 0.41, 0.42, 0.42, 0.41]
      drag_torque_nm: [9, 10, 12, 14, 17]
    start_penalty_g: 0.2           # assumed: ~2 s of idling per start (as p2_hev_nedc_dp.yaml's suggestion)
  mg1:
    type: electric_machine
    role: mg1
    source: "THS II generator MG1 on the sun [PC]; ~30 kW (issue 24); limits and losses assumed"
    max_power_kw: 30               # issue 24's figure for the NHW20's MG1
    max_speed_rpm: 10000           # [TOY*]
    # assumed, because MG1's torque curve is not in the sources at hand: it must hold the
    # engine's 111 N m x 30/108 = 30.8 N m on the sun; 60 N m at low speed
    limits: {speed_rpm: [0, 10000], max_torque_nm: [60, 60]}
    # assumed, because no MG1 map is published in the sources at hand: a no-load loss of
    # 0.2 kW, 5 % and a quadratic term (89 % at 30 kW), as the shipped configs' machines; the
    # 5 % on |P| (c1_abs), so that generating loses as motoring does (a signed c1 of 0.05
    # made the loss negative, generation above 100 % efficient, up to ~25 kW)
    loss: {kind: quadratic, speed_rpm: [0, 10000], c0_kw: [0.0, 0.2], c1: [0.0, 0.0], c1_abs: [0.05, 0.05], c2_per_kw: [0.002, 0.002]}
  mg2:
    type: electric_machine
    role: mg2
    source: "THS II traction motor MG2 on the ring [PC]: 50 kW [ORNL], 400 N m [WARDS]; top speed and losses assumed"
    max_power_kw: 50               # [ORNL]
    max_speed_rpm: 6000            # assumed, because not in the sources at hand: 6000 rpm is the figure usually quoted for the NHW20's MG2 (~163 km/h)
    limits: {speed_rpm: [0, 1200, 6000], max_torque_nm: [400, 400, 400]}   # 400 N m [WARDS] up to the 50 kW cap [ORNL] (1194 rpm); above 1540 rpm the real power falls off: assumed held, because the curve is not published
    # assumed, because ORNL's efficiency contours are a figure, not a table: 0.3 kW no-load,
    # 4 % and a quadratic term (about 91 % at 50 kW; ORNL measured 90-96 % over most of the map);
    # the 4 % on |P| (c1_abs), as MG1's: regeneration loses as driving does
    loss: {kind: quadratic, speed_rpm: [0, 6000], c0_kw: [0.0, 0.3], c1: [0.0, 0.0], c1_abs: [0.04, 0.04], c2_per_kw: [0.001, 0.001]}
  planetary:
    type: planetary
    source: "THS II power split device: sun 30 teeth, ring 78 teeth [PC]"
    sun_teeth: 30
    ring_teeth: 78
    mg2_ratio: 1.0                 # [PC]: MG2 1:1 with the ring gear in THS II
    efficiency: 1.0                # assumed, because the tooth losses are not published: ideal (the final drive carries the drivetrain loss)
  final_drive:
    type: final_drive
    ratio: 4.113                   # [TOY*] overall ratio ring -> wheels (counter gear and differential)
    efficiency: 0.97               # assumed, because not published: two gear meshes at ~98.5 % each
    source: "[TOY*]"
  battery:
    type: battery
    source: "NHW20 NiMH pack, 168 cells (28 x 6) x 1.2 V = 201.6 V, 6.5 Ah [TOY*]"
    cells_series: 168
    # the OCV's slope and the resistance assumed, because not in the sources at hand: a flat
    # 1.2 V OCV and 1.8 mOhm per cell (0.3 Ohm for the pack, the usual figure for the NHW20)
    cell: {kind: affine, u0_v: 1.2, capacity_ah: 6.5, resistance_ohm: 0.0018}
    soc_min: 0.4                   # assumed: THS II keeps its NiMH roughly within 40-80 %
    soc_max: 0.8
    soc_initial: 0.6
    max_discharge_current_a: 100   # assumed, because not published: ~20 kW at 201.6 V, the pack's usual rating
    max_charge_current_a: 100
    mass_kg_per_cell: 0.23         # assumed, because not in the sources at hand: a ~39 kg pack / 168 cells

prices:
  fuel_eur_per_l: 1.6              # assumed: petrol
  fuel_lhv_mj_per_kg: 42.9         # petrol (EN 228), typical
  fuel_density_kg_per_l: 0.745     # petrol, typical

cycles:
  - {name: udds, weight: 0.55}     # EPA city cycle; weights 55/45 city/highway as the EPA combined figure, WLTC 3b unweighted
  - {name: hwfet, weight: 0.45}
  - {name: wltc_class3b, weight: 0.0}

solver:
  soc_points: 201                  # SOC 0.4-0.8 in steps of 0.002 (0.0026 kWh)
  options:
    engine_speed_points: 24        # 1000-5000 rpm in 174 rpm steps
    engine_torque_points: 20       # 0 to the limit in 5.3 % steps
  ecms:
    equivalence: bisection         # the factor that ends each cycle charge-sustaining: the power split's convex relaxation records no co-state yet (docs/ecms.md)
    compare_dp: true               # the DP on the same design and cycle beside each ECMS run: the gap in ecms_check (cycles[i].ecms_check)
    soc_feedback: 50               # per unit SOC; assumed, because tuned: the pack holds 1.31 kWh per unit SOC, 4.8x less than series_phev_ecms.yaml's (150 there), and 50 gives +3.1 / +2.9 / +3.2 % over the DP on UDDS / HWFET / WLTC 3b (the record of 2026-12-25; docs/ecms.md has the tuning's figures)
