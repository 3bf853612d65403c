# configs/series_phev.yaml (free sizes: motor, EGU, battery) with a battery wear model in the
# objective (docs/convex.md, "Battery wear"; the convex paper's extension "Battery wear", Egardt
# et al. 2014, after its refs. [39] Ebbesen, Elbert, Guzzella 2012 and [40] Johannesson et al.
# 2013): the cells wear by C-rate-weighted charge throughput, and the battery's cells cost
# max(calendar depreciation, wear replacement) per 100 km, so the optimiser trades one large
# battery that outlives its calendar life against a smaller one worn out and replaced.
# "assumed, because ..." marks values that no source at hand gives.
#
# The wear parameters come from the cycle-life model of graphite/LiFePO4 cells (A123 ANR26650,
# 2.3 Ah) of Wang et al., J. Power Sources 196 (2011) 3942-3948, the model ref. [39] builds its
# severity factor on: capacity loss Q_loss [%] = B(c) exp((-31700 + 370.3 c) / (R T)) Ah^0.55,
# B = 31630 / 21681 / 12934 / 15512 at c = 0.5 / 2 / 6 / 10 C, Ah the discharge throughput,
# end of life at 20 % loss. The formula and its constants are quoted from memory of the
# published model: neither paper is in /work/shared/papers, and they were not checked against
# the text in this session. At 25 C (298.15 K) the model gives a discharge throughput to end
# of life of 7258 Ah per Ah at 0.5 C; and relative severities (0.5 C throughput over c's) of
# 1 / 0.756 / 0.876 / 3.61 at 0.5 / 2 / 6 / 10 C.
#
# The Saft VL 45E of this car is not a LiFePO4 cell: taking the A123 data for it is assumed,
# because no cycle-life data of the VL 45E is at hand.
#
# `hevstudy run configs/series_phev_wear.yaml` (8 jobs, all optimal; 2026-12-21, 220-400 s a
# job on the heavily shared machine; with the signed motor c1 shipped before issue 23, not
# re-measured since: configs/series_phev.yaml itself went from 7.075 to 7.094 EUR/100 km with
# c1_abs): at the fitted wear the design is configs/series_phev.yaml's
# (battery 5.86 kWh, 7.075 EUR/100 km; the pack wears out in 0.79 of the 12-year vehicle life,
# less than the 1.2 packs its 10-year calendar life buys); where the wear binds (k = 2, half the
# cycle life, the harsh cell) the battery grows to where it wears out exactly with its calendar
# life (8.0-8.8 kWh); only the size-limited harsh cell is worn out and replaced (2.25 packs).
# The table: docs/convex.md, "Battery wear".
extends: series_phev.yaml
name: series-phev-wear
description: Series PHEV car sizing motor, EGU and battery with a priced battery wear model

components:
  battery:
    wear:
      model: c_rate_weighted_throughput
      # Wang et al. 2011 at 25 C: 7258 Ah of discharge per Ah to 20 % capacity loss at 0.5 C;
      # doubled because physics.wear counts charge and discharge (|I| in both directions):
      # 3629 full cycles
      end_of_life_throughput_ah_per_ah: 14516
      reference_c_rate_per_h: 0.5      # Wang et al. 2011: their slowest tested rate
      # the secant of Wang et al.'s severities between 0.5 C (1) and 10 C (3.61):
      # (3.61 - 1) / 9.5 = 0.275 per C; the model is not monotone in between at 25 C (0.76 at
      # 2 C), where the linear severity overstates the wear (1.41 at 2 C): an upper estimate
      severity_slope_per_c: 0.275
      # omitted reference_voltage_v: the OCV at the middle of the 0.2-0.8 window, 3.70 V
      replacement_price_factor: 1.0    # worn cells are bought at the battery's own 500 EUR/kWh
      # the vehicle life: prices.lifetime_years (12 years) of configs/series_phev.yaml
      source: "Wang et al., J. Power Sources 196 (2011) 3942, as used by Ebbesen et al. 2012 (the convex paper's ref. [39]); linear severity as ref. [40]"

sweep:
  # the severity slope: 0 (throughput only), the fit to Wang et al., and two harsher cells
  # (1 and 2 per C: sigma(0) = 0.5 and 0, severity proportional to the C-rate), assumed, because
  # the fit overstates LiFePO4's wear at 2 C and other chemistries wear faster at high rates
  - grid:
      components.battery.wear.severity_slope_per_c: [0.0, 0.275, 1.0, 2.0]
  - scenarios:
      # assumed, because high-energy cells (NMC, NCA) are rated for fewer cycles than LiFePO4:
      # half the throughput to end of life (1815 full cycles) at the fitted severity
      half-cycle-life: {components.battery.wear.end_of_life_throughput_ah_per_ah: 7258}
      # assumed, because it makes the wear bind on this car: a cell of 750 full cycles whose
      # severity grows from 1 at rest by 1 per C (sigma = 1 + c); then the same cell with the
      # battery limited to 1.5 nominal packs (5.0 kWh, below the 8.75 kWh the harsh cell gets;
      # assumed: the space under the floor), the case of a pack worn out and replaced within
      # the vehicle life
      harsh-cell:
        components.battery.wear.end_of_life_throughput_ah_per_ah: 3000
        components.battery.wear.reference_c_rate_per_h: 0
        components.battery.wear.severity_slope_per_c: 1.0
      harsh-cell-space-limited:
        components.battery.wear.end_of_life_throughput_ah_per_ah: 3000
        components.battery.wear.reference_c_rate_per_h: 0
        components.battery.wear.severity_slope_per_c: 1.0
        components.battery.scale.max: 1.5
      # the limiting case: wear reported, not priced (configs/series_phev.yaml's answer)
      no-wear-price: {components.battery.wear.replacement_price_factor: 0.0}
