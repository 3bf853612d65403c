# configs/series_phev.yaml at fixed sizes (its convex design rounded up, as
# tests/test_dp_series_model.py: motor 1.19, EGU 0.68, battery 1.76) with a thermal model of the
# battery pack (docs/convex.md, "Thermal state"; the convex paper's first extension, Egardt et
# al. 2014, "Extensions: thermal states", after Murgovski et al., CDC 2012). The pack's
# temperature follows C dT/dt = P_loss - (T - T_amb) / R_th; values are for the nominal pack of
# 20 cells (scale 1) and scale with the cells (the 35.2-cell pack here: 1.76 C, R_th / 1.76).
# "assumed, because ..." marks values that no source at hand gives.
# `hevstudy run configs/series_phev_thermal.yaml` (convex, clarabel, the engine-on threshold
# search of configs/series_phev.yaml; 12 s on 2 shared cores): the 27 C limit binds (25 C
# ambient; unconstrained the pack reaches 33.6 C): 2.65 L/100 km, 5.33 operational + 3.97
# component = 9.29 EUR/100 km, engine on above 10 kW (2026-12-24, the motor's converter loss as
# c1_abs; 5.32 operational with the signed c1 shipped before issue 23, which the figures
# below are measured on). `--set
# components.battery.thermal.max_temperature_c=200`: 0.78 L/100 km, 3.12 operational, engine on
# above 15.1 kW, as configs/series_phev.yaml's design. `--set method=dp` solves SOC x pack
# temperature (docs/dp_model.md); a coarser grid than the default keeps it to minutes: with
# `--set solver.soc_points=241 --set solver.control_points=31` (241 x 23 temperature points x
# 41 controls x 4440 stages x 2 modes: the EGU's 0.56 g start penalty of configs/series_phev.yaml,
# 837 MB) 2.78 L/100 km, 5.48 operational (convex + 2.7 %), 28 starts, peak 27.0 C, 102 s wall
# on the shared machine (24 s CPU; 2026-12-25); without the penalty 2.75 L/100 km, 5.42, 98
# starts. tests/test_thermal.py runs a reduced version (one trip, without the penalty).
extends: series_phev.yaml
name: series-phev-thermal
description: Series PHEV car at fixed sizes with a battery temperature limit; two WLTC 3b trips

components:
  motor:
    scale: 1.19
  egu:
    scale: 0.68
  battery:
    scale: 1.76
    thermal:
      # assumed, because no source at hand gives the pack's: 20 cells of 1.07 kg (Saft VL 45E
      # datasheet mass, as mass_kg_per_cell) at 1000 J/(kg K), a typical specific heat of
      # lithium-ion cells (published values 800-1100 J/(kg K)); the packaging is not counted
      heat_capacity_j_per_k: 21400
      # assumed, because the cooling is not specified: forced air at about 25 W/(m^2 K) over
      # the 20 cells' mantles (cylinders of about 54 mm x 222 mm, 0.038 m^2 each: 0.75 m^2),
      # 1 / (25 x 0.75) = 0.053 K/W; time constant R_th C = 1140 s
      thermal_resistance_k_per_w: 0.053
      ambient_c: 25                 # assumed, because the standard test temperature of WLTP (23 +- 5 C) rounded to the cells' rating temperature
      initial_c: 25                 # assumed: the car has stood overnight at the ambient temperature
      max_temperature_c: 27         # the issue's example of a binding limit (issue 12), not a cell rating (cells allow about 45-60 C)
