# Case study 1 of the convex paper (Egardt, Murgovski, Pourabdollah, Johannesson, "Electromobility
# studies based on convex optimization", IEEE CSM 2014): a series plug-in city bus that sizes a
# battery (energy cells) and a supercapacitor for two charging infrastructures, Table II.
#   paper      = the convex paper (case study 1 section, Table II)
#   convex.md  = shared notes: parameters of the Chalmers group's public CVX example code,
#                Maxwell BCAP2000 P270 K04 datasheet figures
#   "assumed, because ..." marks values that no source at hand gives.
# Gothenburg line 17's recorded trace is not public here: the route is made with the bus-line
# builder from assumed, typical city-bus figures (about 11 km, 27 stops, 45 km/h cruise).
name: city-bus-buffers
description: Series plug-in city bus, battery + supercapacitor sizing, seven short charges vs one long charge
topology: series
method: convex

vehicle:
  mass_kg: 14500                 # convex.md: "14.5 t chassis" (buffer masses are added by the optimiser)
  aero: {kind: drag_area, drag_coefficient: 0.7, frontal_area_m2: 7.5}  # assumed, because the paper gives none: typical 12 m city bus
  rolling_resistance_coefficient: 0.007   # assumed, because the paper gives none: bus tyres on asphalt
  wheel_radius_m: 0.5            # assumed: 275/70 R22.5 bus tyre
  rotating_inertia: {kind: equivalent_mass, mass_kg: 700}   # assumed: wheels and axles, about 5 % of the chassis mass
  # assumed, not in the paper (which gives no auxiliary load): HVAC, air compressor, steering
  # of a 12 m bus (typically 5-15 kW). It runs while driving and at the stops (in service),
  # not while the bus charges before the route (charging.auxiliary_while_parked below); it is
  # about 35 % of the grid energy of one-long-charge (docs/convex.md)
  auxiliary_power_w: 8000
  source: convex.md and assumptions noted per field

components:
  egu:
    type: egu
    source: paper (150 kW EGU, loss quadratic in P_Ge, eq. 46); coefficients assumed
    max_power_kw: 150            # paper, case study 1
    # assumed, because ref. [21] of the paper is not at hand: 10 kW of fuel at idle and about
    # 35 % efficiency at 150 kW: loss = P_f - P = 10 kW + 1.4 P + 2.6e-3 P^2 (P in kW), i.e.
    # P_f(150 kW) = 150 + 10 + 210 + 58.5 = 428.5 kW
    loss: {kind: quadratic, c0_kw: [10.0], c1: [1.4], c2_per_kw: [0.0026]}
    scale: 1.0                   # paper: not sized in case study 1
  motor:
    type: electric_machine
    source: paper (200 kW EM, loss quadratic in P per speed, eq. 45, s_M = 1); loss model assumed
    max_power_kw: 200            # paper, case study 1
    # torque limit 2400 N m up to the base speed 25 km/h (83.3 rad/s), then 200 kW (assumed)
    limits: {speed_rpm: [0, 3819.72], max_torque_nm: [2400, 2400]}
    inertia_kgm2: 1.0            # assumed: rotor of a 200 kW machine
    # assumed, because the paper's Figure 9 is not in the text: copper loss 1.5e-3 T^2, iron and
    # friction 0.5 kW + 20 W per rad/s, converter 2 % of the power; with T = P / w this is, per
    # speed, c0 = 0.5 + 0.02 w [kW], c2 = 1.5 / w^2 [1/kW] (w floored at 5 rad/s), and the
    # converter's 2 % a loss in |P| (it loses 2 % whichever way the power flows): c1_abs = 0.02,
    # c1 = 0 (paper eq. 45 per branch: b1 = +0.02 motoring, -0.02 generating). Written as a
    # signed c1 = 0.02 before, it credited the 2 % as a gain when generating
    loss:
      kind: quadratic
      speed_rpm: [0, 190.986, 381.972, 572.958, 763.944, 954.93, 1145.92, 1336.9, 1527.89, 1718.87, 1909.86, 2100.85, 2291.83, 2482.82, 2673.8, 2864.79, 3055.77, 3246.76, 3437.75, 3628.73, 3819.72]
      c0_kw: [0.5, 0.9, 1.3, 1.7, 2.1, 2.5, 2.9, 3.3, 3.7, 4.1, 4.5, 4.9, 5.3, 5.7, 6.1, 6.5, 6.9, 7.3, 7.7, 8.1, 8.5]
      c1: [0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0]
      c1_abs: [0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02, 0.02]
      c2_per_kw: [0.06, 0.00375, 0.0009375, 0.000416667, 0.000234375, 0.00015, 0.000104167, 7.65306e-05, 5.85938e-05, 4.62963e-05, 3.75e-05, 3.09917e-05, 2.60417e-05, 2.21893e-05, 1.91327e-05, 1.66667e-05, 1.46484e-05, 1.29758e-05, 1.15741e-05, 1.03878e-05, 9.375e-06]
    scale: 1.0                   # paper: s_M = 1
  final_drive:
    type: final_drive
    ratio: 6.0                   # assumed: motor at about 1600 rpm at 50 km/h
    efficiency: 0.97             # assumed, because the paper says "constant" without the number
  battery:
    type: battery
    source: "Saft VL 45E (paper ref. [33]); public datasheet 45 Ah, 3.6 V nominal, about 1.07 kg"
    scale: {min: 0.02, max: 6.0}  # free: the optimiser sizes it (1 = 100 cells, 16.2 kWh)
    cells_series: 100            # the nominal pack (a choice, not a datum)
    # OCV affine in SOC (paper: "approximated as affine in SOC"); assumed 3.4 V empty to 4.0 V
    # full, because Figure 10 is not in the text: C = 45 Ah x 3600 / 0.6 V = 270,000 F
    cell: {kind: affine, u0_v: 3.4, capacitance_f: 270000, capacity_ah: 45, resistance_ohm: 0.0012}  # R assumed: low-mOhm DC resistance of a 45 Ah cell
    soc_min: 0.2                 # paper: "SOC range is limited between 20%-80%"
    soc_max: 0.8
    # assumed, because the VL 45E datasheet is not at hand and the paper gives no limit:
    # 3.3 C discharge, 2.5 C charge, continuous ratings typical of a high-energy cell. With one
    # long charge they size the battery (the charge current during the 600 s charge), so it
    # uses SOC 0.37-0.80 where the paper's uses its whole window (docs/convex.md)
    max_discharge_current_a: 150
    max_charge_current_a: 112.5
    mass_kg_per_cell: 1.07       # datasheet
    packaging_mass_factor: 1.15  # convex.md: "battery pack mass +15 % for packaging"
    cost_eur_per_kwh: 500        # assumed, because Table II's inputs are not in the text (convex.md's CVX code: 900)
    lifetime_years: 5            # assumed: typical bus battery replacement interval
  supercapacitor:
    type: supercapacitor
    source: "Maxwell BCAP2000 P270 K04 datasheet (convex.md): 2000 F, 2.70 V rated, ESR 0.35 mOhm, 360 g"
    scale: {min: 0.02, max: 10.0}
    cells_series: 200            # the nominal pack: 200 x 2.03 Wh = 0.41 kWh
    # u0 = 0 (a supercapacitor); full charge at 2.70 V: 2000 F x 2.70 V = 5400 C = 1.5 Ah
    cell: {kind: affine, u0_v: 0.0, capacitance_f: 2000, capacity_ah: 1.5, resistance_ohm: 0.00035}
    soc_min: 0.5                 # assumed: half-voltage floor (SOC = q / q_max), 75 % of the energy usable
    soc_max: 1.0
    max_discharge_current_a: 400 # assumed, because the duty is pulses of seconds: between 170 A continuous and 1600 A for 1 s
    max_charge_current_a: 400
    mass_kg_per_cell: 0.36       # datasheet
    packaging_mass_factor: 1.15  # convex.md (as for the battery)
    cost_eur_per_kwh: 10000      # convex.md: "10,000 EUR/kWh in the convex paper"
    lifetime_years: 10           # assumed: about a million cycles, outlives the battery
  charger:
    type: charger
    source: paper ("200 kW for each charger", "constant and identical efficiency of 92%")
    power_kw: 200
    efficiency: 0.92
    scale: 1.0                   # sized in the one-long-charge scenario (sweep below)
    cost_eur_per_kw: 0           # infrastructure not charged to the bus unless it is sized
    lifetime_years: 10           # assumed

prices:
  fuel_eur_per_l: 1.6            # convex.md
  fuel_lhv_mj_per_kg: 46.4       # 38.6 MJ/L (convex.md) at 0.832 kg/L (EN 590 diesel, 15 C)
  fuel_density_kg_per_l: 0.832
  electricity_eur_per_kwh: 0.10  # assumed, because ref. [35] is not at hand: a Swedish depot (industrial) tariff of the paper's time, about 0.1 EUR/kWh
  yearly_distance_km: 70000      # convex.md
  interest_rate: 0.05            # convex.md
  lifetime_years: 10             # assumed default for components without their own

charging:
  mode: stops                    # set per scenario below
  stops: [3, 7, 11, 15, 19, 23, 26]
  duration_s: 10
  charger: charger
  auxiliary_while_parked: false  # assumed: the bus is switched off while it charges before the route

cycle:
  bus_line:                      # assumed route, see the header
    stop_positions_m: [0, 420, 830, 1300, 1700, 2150, 2600, 3000, 3450, 3900, 4350, 4750, 5200, 5650, 6050, 6500, 6950, 7350, 7800, 8250, 8650, 9100, 9550, 9950, 10400, 10800, 11200]
    dwell_s: 20                  # assumed: 20 s at every stop
    cruise_speed_kmh: 45         # assumed
    accel_mps2: 0.8              # assumed: comfortable city-bus values
    decel_mps2: 1.0
    altitude_distance_m: [0, 1500, 3000, 4500, 6000, 7500, 9000, 11200]   # assumed: a hilly route (Gothenburg)
    altitude_m: [10, 25, 45, 30, 15, 35, 20, 10]
    dt_s: 1.0

solver:
  backend: clarabel
  engine_on_thresholds_kw: [0, 20, 40, 60, 80, 100, 120, 1000]   # eq. 47 outer search; 1000 = never on

sweep:
  scenarios:
    seven-short-charges: {charging.mode: stops, charging.duration_s: 10}
    one-long-charge:
      charging.mode: before_route
      charging.duration_s: 600   # paper: 10 min before the route
      components.charger.scale: {min: 0.05, max: 1.5}   # paper: charger power sized
      # assumed, because the paper gives no charger price: a depot charger's share per bus.
      # Any positive price gives the same charger, the smallest that delivers the route's
      # energy in the 600 s window (at 0 EUR/kW every larger one is optimal too)
      components.charger.cost_eur_per_kw: 50
