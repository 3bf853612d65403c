"""Every reference case the project ships, ours beside the published figure.

    python benchmarks/references.py [--fast] [--out docs/validation.md] [-j N] [--only PREFIX]

Prints one JSON line per comparison ("case") on stdout and writes ``--out`` (default
docs/validation.md): a table per paper with our figure, the published one, the difference and
its explanation. Each line has:

case, paper : ids (``racing.t2.dp_fuel``); quantity, unit : what is compared;
ours, published : the two figures (``published`` is null where the paper gives none, e.g. a
    trend stated in words or a consistency check); difference_abs, difference_rel : ours -
    published and that over |published| (null where published is null or 0);
kind : ``value`` (a figure with a tolerance), ``direction`` (the sign of a change, the measured
    magnitude in ``ours``) or ``info`` (reported beside the paper, no pass/fail: the figure
    depends on inputs the paper does not publish);
criterion, pass, reason : what must hold, whether it does (null for ``info``) and why not;
explanation : the cause of the difference (computed from the run, or the case's text in
    EXPLAIN below); source : where the published figure is (paper, table, section, file);
    source_checked : the quoted words were found in the paper's text (null: text not at hand);
runs, seconds : the solves the row comes from and their wall time [s] (shared by rows of one
    run); mode : ``fast`` or ``full``.

Every solve goes through the tool's own path: ``plan_jobs`` (hevstudy/planner/run.py: the study
file, ``--set`` overrides, the sweep) and ``execute`` (hevstudy/planner/executors.py), the code
``hevstudy run`` uses. The DP/convex cross-check has no study-file entry (the DP side is the
``series_fixed`` formulation); it calls the same library functions as tests/test_dp_vs_convex.py.

``--fast`` runs every case on coarser grids or shorter threshold lists, in about 30 s; it is what
tests/test_validation_refs.py runs. Texts that explain a difference are in EXPLAIN (one entry
per case, ``str.format`` fields from the row's ``vars``), the published figures in PUBLISHED:
edit them there.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

DATA = ROOT / "tests" / "data"
CONFIGS = ROOT / "configs"

# --------------------------------------------------------------------------------------------
# Published figures: value, unit, where, and words quoted from the paper's text (checked when
# the text is at hand: HEVSTUDY_PAPERS, ../shared/papers or /work/shared/papers).
# --------------------------------------------------------------------------------------------

PAPER_FILES = {
    "convex": "000_df7d2327b537adb5.txt",
    "p2": "001_02e966cd91b14115.txt",
    "racing": "002_bbc4b34179025236.txt",
}

PAPERS = {
    "dpm": "DPM's parallel-HEV example (Sundström & Guzzella 2009, DPM v1.1.2 hev.m on JN1015): "
    "reference file `tests/data/dpm_parallel_hev_jn1015.json`",
    "p2": "The P2 report (Marroquin 2016, TU Dresden): P2 parallel HEV on NEDC; "
    "`configs/p2_hev_nedc_dp.yaml`, figures collected in docs/references/p2_report.md",
    "racing": "The racing paper (Asus et al. 2013): Noao series racing HEV at Magny-Cours, "
    "Tables 2-3; `configs/series_racing_dp.yaml`, docs/references/series_racing.md",
    "convex": "The convex paper (Egardt, Murgovski, Pourabdollah, Johannesson, IEEE CSM 2014): "
    "case study 1 (Table II, `configs/city_bus_buffers.yaml`) and case study 2 "
    "(Figures 13-14, `configs/phev_parallel.yaml`, `configs/phev_parallel_sweep.yaml`)",
    "crosscheck": "DP against the convex program on one problem (tests/test_dp_vs_convex.py), "
    "and the DP on the series HEV reference problem `tests/data/shev_wltc3.json`",
}

T2 = "racing paper, Table 2 (regular cycle)"
T3 = "racing paper, Table 3 (aggressive cycle)"
CS1 = "convex paper, case study 1, Table II"
CS2 = "convex paper, case study 2, Optimal PHEV designs (text on Figures 13-14)"

#: key -> (value, unit, source, quote from the paper's text or None)
PUBLISHED: dict[str, tuple[float | None, str, str, str | None]] = {
    # the P2 report, Results
    "p2.fuel_cs": (
        10.0,
        "L",
        "P2 report, Results (supervisor's charge-sustaining estimate)",
        "estimated a fuel use of about 10 L",
    ),
    "p2.fuel_low": (
        3.0,
        "L",
        "P2 report, Results (fuel over all final SOCs 0-100 %)",
        "ranges from 3 to 13 liters",
    ),
    "p2.fuel_high": (
        13.0,
        "L",
        "P2 report, Results (fuel over all final SOCs 0-100 %)",
        "ranges from 3 to 13 liters",
    ),
    "p2.trend": (
        None,
        "g",
        "P2 report, Results: lower final SOC needs less fuel",
        "lower SOC trajectories require less fuel",
    ),
    "p2.engine_eudc": (
        800.0,
        "s",
        "P2 report, Results: the engine comes on in the EUDC",
        "signal at around 800 seconds",
    ),
    # racing paper
    "racing.t2.sum_req": (32.448, "MJ", T2 + ", sum P_req", "32.448"),
    "racing.t2.rb_fuel": (1.914, "kg", T2 + ", Actual RB method, sum m_fuel", "1.914"),
    "racing.t2.rb_soc": (0.37, "-", T2 + ", Actual RB method, SOC final", None),
    "racing.t2.rb_laps": (
        14.0,
        "laps",
        "racing paper, Sec. 3.3 (RB: 14 turns over SOC 0.9 -> 0.3)",
        "can achieve 14 turns of the circuit",
    ),
    "racing.t2.dp_fuel": (1.729, "kg", T2 + ", DP, sum m_fuel", "1.729"),
    "racing.t2.dp_eta_eg": (0.2696, "-", T2 + ", DP, average eta_EG", "0.2696"),
    "racing.t2.dp_eta_sys": (0.3693, "-", T2 + ", DP, average eta_system", "0.3693"),
    "racing.t2.dp_saving": (
        100 * (1.914 - 1.729) / 1.914,
        "%",
        T2 + ": DP vs RB fuel, (1.914 - 1.729) / 1.914",
        None,
    ),
    "racing.t2.eta_sys_gain": (
        0.3693 - 0.3387,
        "-",
        T2 + ": eta_system DP 0.3693 - RB 0.3387",
        "0.3387",
    ),
    "racing.t2.end_fuel": (
        1.913,
        "kg",
        T2 + ", DP endurance (final SOC 0.42), sum m_fuel",
        "1.913",
    ),
    "racing.t2.end_extra": (
        100 * (1.913 - 1.729) / 1.729,
        "%",
        T2 + ": DP endurance vs DP fuel, (1.913 - 1.729) / 1.729",
        None,
    ),
    "racing.t2.end_laps": (
        20.0,
        "laps",
        "racing paper, Sec. 3.3 (20 turns: final SOC 0.42, feasible, Sec. 5)",
        "the car is imposed to complete 20 turns",
    ),
    "racing.t3.sum_req": (38.342, "MJ", T3 + ", sum P_req", "38.342"),
    "racing.t3.opt_fuel": (
        1.511,
        "kg",
        T3 + ", DP performance optimized (SOC 0.38 -> 0.09), sum m_fuel",
        "1.511",
    ),
    "racing.t3.max_soc": (
        0.14,
        "-",
        "racing paper, Sec. 4 and Table 3: final SOC 0.26 unattainable, 0.14 reached",
        "it gives 0.14 as the final SOC value",
    ),
    "racing.t3.max_fuel": (
        1.804,
        "kg",
        T3 + ", DP performance maximum (final SOC 0.14), sum m_fuel",
        "1.804",
    ),
    "racing.t3.rb_soc": (
        0.09,
        "-",
        T3 + ", Actual RB method, SOC final (Sec. 3.4: 0.38 -> 0.09)",
        "SOC depletes from 0.38 to 0.09 in 580 seconds",
    ),
    "racing.t3.dp_saving": (
        100 * (1.650 - 1.511) / 1.650,
        "%",
        T3 + ": DP vs RB fuel, (1.650 - 1.511) / 1.650",
        "1.650",
    ),
    # convex paper, case study 1
    "convex.t2.short.sc": (
        0.8,
        "kWh",
        CS1 + ", 7 chargers: supercapacitor energy",
        "Supercapacitor energy\t0.8\t0.4",
    ),
    "convex.t2.short.bat": (
        2.4,
        "kWh",
        CS1 + ", 7 chargers: available battery energy",
        "Available battery energy\t2.4\t15.6",
    ),
    "convex.t2.short.cost": (
        31.7,
        "EUR/100 km",
        CS1 + ", 7 chargers: total cost",
        "Total cost\t31.7\t16.3",
    ),
    "convex.t2.short.fuel": (
        16.4,
        "L/100 km",
        CS1 + ", 7 chargers: diesel fuel consumption",
        "Diesel fuel consumption\t16.4\t0",
    ),
    "convex.t2.short.charger": (
        200.0,
        "kW",
        CS1 + ", 7 chargers: charging power (an input: '200 kW for each charger')",
        "Charging power\t200\t121",
    ),
    "convex.t2.long.sc": (
        0.4,
        "kWh",
        CS1 + ", 1 charger: supercapacitor energy",
        "Supercapacitor energy\t0.8\t0.4",
    ),
    "convex.t2.long.bat": (
        15.6,
        "kWh",
        CS1 + ", 1 charger: available battery energy",
        "Available battery energy\t2.4\t15.6",
    ),
    "convex.t2.long.cost": (
        16.3,
        "EUR/100 km",
        CS1 + ", 1 charger: total cost",
        "Total cost\t31.7\t16.3",
    ),
    "convex.t2.long.fuel": (
        0.0,
        "L/100 km",
        CS1 + ", 1 charger: diesel fuel consumption",
        "Diesel fuel consumption\t16.4\t0",
    ),
    "convex.t2.long.charger": (
        121.0,
        "kW",
        CS1 + ", 1 charger: charging power",
        "Charging power\t200\t121",
    ),
    "convex.t2.cost_ratio": (
        16.3 / 31.7,
        "-",
        CS1 + ": total cost 1 charger / 7 chargers, 16.3 / 31.7",
        None,
    ),
    "convex.t2.bat_ratio": (
        15.6 / 2.4,
        "-",
        CS1 + ": available battery energy 1 charger / 7 chargers, 15.6 / 2.4",
        None,
    ),
    "convex.t2.sc_ratio": (
        0.8 / 0.4,
        "-",
        CS1 + ": supercapacitor energy 7 chargers / 1 charger, 0.8 / 0.4",
        None,
    ),
    "convex.t2.sc_share": (
        None,
        "%",
        CS1 + ", Optimal results: with 7 chargers the grid energy goes "
        "'almost entirely' into the supercapacitor",
        "almost entirely accumulated by the supercapacitor",
    ),
    # convex paper, case study 2
    "convex.cs2.battery": (
        5.2,
        "kWh",
        CS2 + ": optimal battery at present prices",
        "The optimal battery size is 5.2 kWh",
    ),
    "convex.cs2.aer": (
        20.0,
        "km",
        CS2 + ": optimal AER at present prices",
        "approximately 20 km of AER",
    ),
    "convex.cs2.cheap_battery": (
        None,
        "%",
        CS2 + ": 30 % cheaper batteries buy a larger battery (Figure 14)",
        None,
    ),
    "convex.cs2.cheap_aer": (
        50.0,
        "%",
        CS2 + ": 30 % cheaper batteries -> optimal AER about +50 % (Figure 14)",
        "increases the optimal AER about 50%",
    ),
    "convex.cs2.dear_battery": (
        None,
        "%",
        CS2 + ": 30 % dearer fuel must not buy a smaller battery (Figure 14)",
        None,
    ),
    "convex.cs2.dear_aer": (
        50.0,
        "%",
        CS2 + ": 30 % dearer fuel -> optimal AER about +50 % (Figure 14)",
        "increases the optimal AER about 50%",
    ),
    "convex.cs2.sweep_aer": (
        20.0,
        "km",
        CS2 + ": minimum of the cost-AER curve (Figure 13)",
        "approximately 20 km of AER",
    ),
    "convex.cs2.sweep_cheap_aer": (
        50.0,
        "%",
        CS2 + ": optimum of the cost-AER curve with 30 % cheaper batteries (Figure 14)",
        "increases the optimal AER about 50%",
    ),
    "convex.cs2.sweep_dear_aer": (
        50.0,
        "%",
        CS2 + ": optimum of the cost-AER curve with 30 % dearer fuel (Figure 14)",
        "increases the optimal AER about 50%",
    ),
}

#: Why ours differs from the published figure, per case: ``str.format`` fields come from the
#: row's ``vars`` (``ours``, ``published``, ``diff``, ``rel`` and what the case adds). Phrase them
#: around the measured numbers so that they stay true when the numbers move.
EXPLAIN: dict[str, str] = {
    "dpm.fuel": "DPM's model as an ordinary parallel study (the parallel DP built from the model) "
    "on DPM's grid; the difference ({diff:+.2f} g) is the grids' interpolation (the model's "
    "control columns are motor powers, DPM's a torque-split factor) and DPM's own tolerance.",
    "dpm.fuel_coarse": "DPM's boundary line gives 120.31 g on this grid; ours is {gap:.2f} g from the "
    "converged 120.1 g (DPM: 0.21 g): 21 motor-power columns between the engine's and the "
    "motor's limits are coarser than DPM's 21 split factors.",
    "dpm.aux": "No published figure: 2 kW of auxiliaries over the 661 s cycle ({aux_mj:.2f} MJ "
    "electrical) must cost fuel; ours changes fuel by {ours:+.2f} g.",
    "p2.fuel_cs": "Not comparable: our {ours:.3f} L over {dist_km:.2f} km is {l100:.2f} L/100 km; "
    "the report's 10 L would be about {rep_l100:.0f} L/100 km, and the report suspects its "
    "own units (N m vs kN m, MJ vs J). Its Table 1 lost every value, so our vehicle is "
    "assumed (DPM's engine, motor and battery; docs/references/p2_report.md 1b).",
    "p2.fuel_low": "As above (units suspected in the report, vehicle assumed); ours is the lowest final "
    "SOC of the shipped family ({soc_lo:g}), the report's range covers final SOC 0-100 %.",
    "p2.fuel_high": "As above; ours at final SOC {soc_hi:g} (the shipped SOC window ends at 0.9).",
    "p2.trend": "Fuel per final SOC {family}: the report's trend (lower final SOC, less fuel) holds "
    "when every step is positive (smallest step {ours:.1f} g).",
    "p2.engine_eudc": "The EUDC starts at 780 s with about 20 s of idle; its first acceleration "
    "needs the engine at {ours:.0f} s.",
    "p2.reach": "The report solves every reachable final SOC. Issue 10 measured on main that "
    "0.3035 is reachable and 0.31 solves at about 253 g; here: {status} ({detail}).",
    "p2.penalty": "With `terminal: penalty` and the window [0.5, 0.503] the DP ends at "
    "{final_soc:.5f} with status {status}: an answer outside its window must not be "
    "labelled optimal.",
    "racing.t2.sum_req": "The lap (cycles/magny_cours_lap.csv) is built and calibrated to this sum "
    "(regeneration capped at 52 kW); the rest is the lap-time model.",
    "racing.t2.rb_fuel": "The power follower is reconstructed from Fig. 9 plus an assumed SOC "
    "correction calibrated to end near 0.37 (ours {rb_soc:.4f}); the fuel follows "
    "from the assumed Willans line (eta_EG {rb_eta:.4f} vs the paper's 0.2482).",
    "racing.t2.rb_soc": "Calibrated: the rule's SOC correction (k = 200 kW, SOC_ref 0.5) was chosen "
    "to end at the paper's 0.37.",
    "racing.t2.rb_laps": "Follows from the calibrated final SOC: 4 x 0.6 / (0.54 - {rb_soc:.4f}).",
    "racing.t2.dp_fuel": "The EGU map (Fig. 5) has no numbers: the assumed Willans line peaks at "
    "eta_EG 0.275 (at 50 kW), and the lap is rebuilt, not measured.",
    "racing.t2.dp_eta_eg": "The DP runs the EGU at 0 or 50 kW, the best point of the assumed line "
    "(0.2747); the paper's map is not published.",
    "racing.t2.dp_eta_sys": "Our buffer loses more (eta_ESS {dp_eta_ess:.3f}, paper 1.014): the pack "
    "resistance (0.15 ohm) is assumed; the paper's sums imply an almost "
    "lossless buffer.",
    "racing.t2.dp_saving": "DP vs RB at the RB's own final SOC ({rb_soc:.4f}). Ours is smaller: the "
    "assumed Willans line is flatter at part load than the paper's map, so the "
    "RB loses less (its eta_EG {rb_eta:.4f} vs the paper's 0.2482).",
    "racing.t2.eta_sys_gain": "eta_system DP {dp_sys:.4f} - RB {rb_sys:.4f} at the same final SOC.",
    "racing.t2.end_fuel": "Endurance (final SOC 0.42): the EGU makes {end_eg:.2f} MJ (paper 22.79 MJ); "
    "the assumed line and buffer losses as above.",
    "racing.t2.end_extra": "Extra fuel of the endurance run over the charge-depleting DP: "
    "{end_kg:.3f} vs {dp_kg:.3f} kg.",
    "racing.t2.end_laps": "Final SOC 0.42 reached ({end_soc:.4f}); laps = 4 x 0.6 / (0.54 - final SOC).",
    "racing.t3.sum_req": "The aggressive lap (cycles/magny_cours_lap_aggressive.csv) is calibrated "
    "to 145.0 s per lap and this sum.",
    "racing.t3.opt_fuel": "The DP to the RB's final SOC 0.09: {status} ({detail}).",
    "racing.t3.max_soc": "The paper's target 0.26 is unattainable in both; ours can reach at most "
    "{ours:.3f} (paper 0.14): the paper's further bounds (EGU limit on the "
    "aggressive data, charge bound) are not published.",
    "racing.t3.max_fuel": "Our DP run to the paper's 0.14 (reached {soc:.4f}); the assumed EGU line "
    "and the rebuilt aggressive lap as in Table 2.",
    "racing.t3.rb_soc": "The power follower is calibrated on the regular lap only; on the aggressive "
    "lap its SOC correction holds the SOC at {ours:.3f}.",
    "racing.t3.dp_saving": "DP vs RB at the RB's own final SOC ({rb_soc:.3f}); the paper compares at "
    "0.09. The uncalibrated RB runs the EGU near its best point already "
    "(eta_EG {rb_eta:.4f}), which leaves the DP little to gain.",
    "convex.t2.short.sc": "Nominal energy {ours:.2f} kWh, usable {usable:.2f} kWh between SOC 0.5 and 1 "
    "(Table II does not say which). The route, loss maps and prices are assumed "
    "(config header).",
    "convex.t2.short.bat": "{bat_note} Nominal {nominal:.2f} kWh, SOC used {soc_lo:.2f}-{soc_hi:.2f}. "
    "The paper's battery is 'sized by the power' and uses < 50 % of its range.",
    "convex.t2.short.cost": "Operational {op:.2f} + components {comp:.2f} EUR/100 km; the electricity "
    "price (0.10 EUR/kWh), lifetimes and the route are assumed.",
    "convex.t2.short.fuel": "Engine on above the best threshold of the search ({thr:g} kW); the "
    "EGU map (paper ref. [21]) and the route are assumed.",
    "convex.t2.short.charger": "An input in both (fixed at 200 kW).",
    "convex.t2.long.sc": "Nominal energy {ours:.2f} kWh, usable {usable:.2f} kWh (Table II does not say "
    "which).",
    "convex.t2.long.bat": "Usable energy {ours:.2f} of {nominal:.2f} kWh nominal; the battery takes "
    "{charged:.2f} kWh in the {window_s:.0f} s window, {c_rate:.2f} C of its "
    "nominal energy ({c_note}); SOC used {soc_lo:.3f}-{soc_hi:.2f}.",
    "convex.t2.long.cost": "Electricity {op:.2f} + components {comp:.2f} EUR/100 km. The assumed "
    "{aux_kw:.0f} kW auxiliary load (not in the paper) runs on the route, not "
    "while the bus charges (charging.auxiliary_while_parked: false): "
    "{aux_kwh:.2f} kWh, {aux_share:.0f} % of the energy charged into the bus.",
    "convex.t2.long.fuel": "All-electric in both.",
    "convex.t2.long.charger": "Ours is the energy charged in the window over its length: {veh_kwh:.2f} "
    "kWh into the bus / {window_s:.0f} s = {ours:.1f} kW at the vehicle "
    "({plug_kw:.1f} kW at the plug, efficiency {eta:g}); the charger price "
    "({price:g} EUR/kW, assumed) keeps it at that minimum. The paper does not "
    "say whether its 121 kW is at the plug or at the vehicle, nor its price.",
    "convex.t2.cost_ratio": "Total cost 1 charger / 7 chargers: {long_cost:.2f} / {short_cost:.2f} "
    "EUR/100 km (paper: about half).",
    "convex.t2.bat_ratio": "Usable battery energy 1 charger / 7 chargers: {long_bat:.2f} / "
    "{short_bat:.2f} kWh.",
    "convex.t2.sc_ratio": "Nominal supercapacitor energy 7 chargers / 1 charger: {short_sc:.2f} / "
    "{long_sc:.2f} kWh.",
    "convex.t2.sc_share": "Grid energy into supercapacitor / battery with 7 chargers: {sc_kwh:.2f} / "
    "{bat_kwh:.2f} kWh per route.",
    "convex.cs2.battery": "Nominal energy (usable {usable:.2f} kWh; the paper does not say which). Free "
    "sizes at present prices, best of {n_thr} engine thresholds ({thr:g} kW). The "
    "paper's maps and Gothenburg log are not public: an assumed "
    "compact car on a WLTC 3b commuter day (config header).",
    "convex.cs2.aer": "Equivalent AER of the free-size optimum (usable {usable:.2f} kWh over the "
    "electric consumption of driving): the motor sized for the engine threshold cannot "
    "follow WLTC 3b's peaks alone, so the AER proper is not defined (aer_note); the "
    "assumed car and cycle as above.",
    "convex.cs2.cheap_battery": "{size_note}",
    "convex.cs2.cheap_aer": "{aer_note}",
    "convex.cs2.dear_battery": "{size_note}",
    "convex.cs2.dear_aer": "{aer_note}",
    "convex.cs2.sweep_aer": "Minimum of total cost over the fixed battery sizes {sizes} kWh at present "
    "prices: {best_kwh:.2f} kWh; the grid step is {step_km:.1f} km of AER.{left_out}",
    "convex.cs2.sweep_cheap_aer": "Optimum of the cost-AER curve {base_aer:.1f} -> {ours_aer:.1f} km; "
    "the battery grid (about {step_km:.1f} km of AER per step) limits the "
    "resolution.{left_out}",
    "convex.cs2.sweep_dear_aer": "Optimum of the cost-AER curve {base_aer:.1f} -> {ours_aer:.1f} km; the "
    "battery grid (about {step_km:.1f} km per step) limits the resolution."
    "{left_out}",
    "crosscheck.dp_fine": "The same problem (fixed sizes and engine schedule, tests/data/studies/"
    "series_min.yaml on NEDC): the relaxation is tight (slack {slack:.1e}), so "
    "the DP on {grid} approaches the convex optimum from above.",
    "crosscheck.dp_grid": "DP on {grid}: the grid error of a coarser SOC and control grid.",
    "crosscheck.dp_not_below": "The DP cannot beat the optimum of the same problem by more than the "
    "solver tolerance (smallest relative gap over the grids {ours:+.2e}).",
    "crosscheck.shev": "The reference file gives the problem only (no result); ours, the study "
    "configs/shev_wltc3_dp.yaml on the series DP built from the model, on its own grid "
    "(801 SOC x 81 controls, boundary line), final SOC {final_soc:.4f} in "
    "[0.6, 0.601]; on 201 x 21 it is {coarse:.2f} g. The yardstick shev_dp_reference.py "
    "(801 x 81, penalty) gives 745.78 g: the model takes stage k on its interval (mean speed, "
    "end-to-end acceleration), the reference at sample k (v_k, central-difference "
    "acceleration): the motor draws 3.385 against 3.371 kWh (+0.41 %), and the fuel is +0.15 % "
    "(746.93 g with the penalty, +0.16 % on the boundary line). Nothing else differs: the "
    "yardstick on the intervals gives 746.93 g, the study's penalty DP to 1e-12, and the "
    "study's DP with the stages on the samples the yardstick's 745.78 g "
    "(tests/test_shev_yardstick.py).",
}

#: Cases known to fail on main when this page was written (issue 10), shown beside a failing row.
KNOWN_ISSUES: dict[str, str] = {
    # a row's known cause, shown while it fails; issue 10's entries are fixed
}


# --------------------------------------------------------------------------------------------
# Runs: one solve (or a study's jobs) through the tool's path, timed
# --------------------------------------------------------------------------------------------


@dataclass
class Run:
    """The outcome of one study run: its jobs' solutions in plan order, wall time, notes."""

    key: str
    config: str
    overrides: list[str]
    seconds: float
    jobs: list[Any] = field(default_factory=list)  # planner Job
    solutions: list[Any] = field(default_factory=list)  # results Solution
    error: str | None = None
    note: str = ""
    load_1min: float | None = field(
        default_factory=lambda: _load_avg()
    )  # machine load at the start

    def records(self) -> list[dict[str, Any]]:
        return [
            s.record(job_id=j.id, name=j.name, params=j.params)
            for j, s in zip(self.jobs, self.solutions)
        ]

    def by_name(self) -> dict[str, tuple[Any, Any]]:
        return {j.name: (j, s) for j, s in zip(self.jobs, self.solutions)}

    def one(self) -> tuple[Any, Any]:
        if self.error or not self.solutions:
            raise RunFailed(self.error or "no job")
        return self.jobs[0], self.solutions[0]


def _load_avg() -> float | None:
    try:
        return round(os.getloadavg()[0], 2)
    except (AttributeError, OSError):
        return None


class RunFailed(Exception):
    """A run produced no solution; the rows that need it report the cause."""


class Context:
    """Runs each (config, overrides) once; ``fast`` selects the coarse variants."""

    def __init__(self, fast: bool, workers: int = 1) -> None:
        self.fast = fast
        self.workers = max(int(workers), 1)
        self.runs: dict[str, Run] = {}

    def run(
        self,
        key: str,
        config: str,
        overrides: list[str] | None = None,
        fast_overrides: list[str] | None = None,
        select: Callable[[Any], bool] | None = None,
    ) -> Run:
        """Plan and solve ``config`` with ``overrides`` (+ ``fast_overrides`` in fast mode).

        A fast override the study no longer accepts (a renamed field) is dropped with a note,
        so that the page still runs after the code changes.
        """
        if key in self.runs:
            return self.runs[key]
        from hevstudy.errors import HevstudyError
        from hevstudy.planner.executors import execute
        from hevstudy.planner.run import plan_jobs

        path = CONFIGS / config
        over = list(overrides or [])
        extra = list(fast_overrides or []) if self.fast else []
        note = ""
        load = _load_avg()
        t0 = time.perf_counter()
        try:
            try:
                jobs = plan_jobs(path, over + extra)
            except HevstudyError as exc:
                if not extra:
                    raise
                note = f"fast overrides {extra} not accepted ({exc}); ran without them"
                extra = []
                jobs = plan_jobs(path, over)
            if select is not None:
                jobs = [j for j in jobs if select(j)]
            order = {j.id: i for i, j in enumerate(jobs)}
            done = list(
                execute(
                    jobs,
                    executor="serial" if self.workers == 1 else "process",
                    workers=self.workers,
                    file=str(path),
                )
            )
            done.sort(key=lambda t: order[t[0].id])
            run = Run(
                key,
                config,
                over + extra,
                time.perf_counter() - t0,
                [d[0] for d in done],
                [d[1] for d in done],
                note=note,
            )
        except Exception as exc:  # a broken case must not hide the others
            run = Run(
                key,
                config,
                over + extra,
                time.perf_counter() - t0,
                error=f"{type(exc).__name__}: {exc}",
                note=note,
            )
        run.load_1min = load
        self.runs[key] = run
        return run

    def timed(self, key: str, label: str, fn: Callable[[], Any]) -> tuple[Any, Run]:
        """A run that is not a study file (the cross-check): ``fn`` returns its result."""
        if key in self.runs:
            return self.runs[key].solutions[0] if self.runs[key].solutions else None, self.runs[key]
        load = _load_avg()
        t0 = time.perf_counter()
        try:
            out = fn()
            run = Run(key, label, [], time.perf_counter() - t0, [None], [out])
        except Exception as exc:
            out = None
            run = Run(
                key,
                label,
                [],
                time.perf_counter() - t0,
                error=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=2)}",
            )
        run.load_1min = load
        self.runs[key] = run
        return out, run


# --------------------------------------------------------------------------------------------
# Rows
# --------------------------------------------------------------------------------------------


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))


def make_row(
    case: str,
    quantity: str,
    ours: float | None,
    *,
    pub_key: str | None = None,
    published: float | None = None,
    unit: str | None = None,
    source: str | None = None,
    kind: str = "info",
    ok: bool | None = None,
    criterion: str = "",
    reason: str = "",
    runs: list[Run] = (),
    vars: dict[str, Any] | None = None,
    explain_key: str | None = None,
) -> dict[str, Any]:
    """One comparison. ``ok`` is the criterion's outcome (ignored for ``info``)."""
    quote = None
    if pub_key is not None:
        published, p_unit, source, quote = PUBLISHED[pub_key]
        unit = unit or p_unit
    ours_f = float(ours) if _finite(ours) else None
    diff = rel = None
    if ours_f is not None and _finite(published):
        diff = ours_f - float(published)
        rel = diff / abs(float(published)) if float(published) != 0 else None
    failed_runs = [r for r in runs if r.error]
    if kind == "info":
        passed = None
    elif failed_runs or ok is None:
        passed = False
        if not reason:
            reason = (
                "; ".join(f"run {r.key} failed: {r.error.splitlines()[0]}" for r in failed_runs)
                or "no result"
            )
    else:
        passed = bool(ok)
    if passed is False and case in KNOWN_ISSUES:
        reason = (
            f"{reason} [known: {KNOWN_ISSUES[case]}]"
            if reason
            else f"[known: {KNOWN_ISSUES[case]}]"
        )
    v = dict(vars or {})
    v.update(
        ours=ours_f if ours_f is not None else float("nan"),
        published=published if _finite(published) else float("nan"),
        diff=diff if diff is not None else float("nan"),
        rel=rel if rel is not None else float("nan"),
    )
    text = EXPLAIN.get(explain_key or case, "")
    try:
        explanation = text.format(**v)
    except (KeyError, ValueError, IndexError, TypeError):
        explanation = text  # a field the run did not give: the text unformatted
    if failed_runs:
        explanation = "; ".join(
            f"run {r.key} failed: {r.error.splitlines()[0]}" for r in failed_runs
        )
    return {
        "case": case,
        "paper": case.split(".")[0],
        "quantity": quantity,
        "ours": ours_f,
        "published": float(published) if _finite(published) else None,
        "unit": unit or "",
        "difference_abs": diff,
        "difference_rel": rel,
        "kind": kind,
        "criterion": criterion,
        "pass": passed,
        "reason": reason if passed is False else "",
        "explanation": explanation,
        "source": source or "",
        "source_quote": quote,
        "source_checked": None,
        "runs": [r.key for r in runs],
        "seconds": round(sum(r.seconds for r in runs), 3),
    }


def _get(d: Any, *keys: str, default: Any = None) -> Any:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def _status_detail(run: Run) -> tuple[str, str, Any, Any]:
    """(status, short message, record or None, solution or None) of a one-job run."""
    if run.error:
        return "error", run.error.splitlines()[0], None, None
    job, sol = run.one()
    rec = sol.record(job_id=job.id, name=job.name, params=job.params)
    msg = " ".join(sol.message.split())
    return sol.status, msg[:200], rec, sol


# --------------------------------------------------------------------------------------------
# The cases
# --------------------------------------------------------------------------------------------


def case_dpm(ctx: Context) -> list[dict[str, Any]]:
    ref = json.loads((DATA / "dpm_parallel_hev_jn1015.json").read_text())["reference_results"]
    src = "tests/data/dpm_parallel_hev_jn1015.json, reference_results (DPM v1.1.2 under Octave)"
    converged, line61 = float(ref["Line"]["601x201"]), float(ref["Line"]["61x21"])
    rows = []
    cfg = "dpm_parallel_hev_jn1015.yaml"
    coarse_set = ["solver.soc_points=61", "solver.control_points=21"]
    if not ctx.fast:
        r = ctx.run("dpm", cfg)
        st, msg, rec, _ = _status_detail(r)
        fuel = _get(rec, "fuel_g") if st == "optimal" else None
        rows.append(
            make_row(
                "dpm.fuel",
                "fuel over JN1015, shipped grid 601 x 201 (boundary line)",
                fuel,
                published=converged,
                unit="g",
                source=src + ": Line 601x201, 'converged optimum about 120.1 g'",
                kind="value",
                ok=fuel is not None and abs(fuel / converged - 1) <= 0.005,
                criterion="within 0.5 % of 120.1 g (reference README)",
                runs=[r],
                reason="" if fuel is not None else f"status {st}: {msg}",
            )
        )
    r = ctx.run("dpm_coarse", cfg, coarse_set)
    st, msg, rec, _ = _status_detail(r)
    fuel = _get(rec, "fuel_g") if st == "optimal" else None
    gap = abs(fuel - converged) if fuel is not None else None
    rows.append(
        make_row(
            "dpm.fuel_coarse",
            "fuel on DPM's coarse grid 61 x 21",
            fuel,
            published=line61,
            unit="g",
            source=src + ": Line 61x21",
            kind="value",
            # the parallel DP built from the model: its control columns span the motor's power
            # between the engine's and the motor's limits, not DPM's split factor over
            # [-1, 1], so 21 of them are coarser (120.50 g, DPM's own 120.31 g)
            ok=gap is not None and gap <= 0.005 * converged,
            criterion="within 0.5 % of the converged 120.1 g (DPM's own 61 x 21: 0.17 %)",
            runs=[r],
            vars={"gap": gap if gap is not None else float("nan")},
            reason="" if fuel is not None else f"status {st}: {msg}",
        )
    )
    r2 = ctx.run("dpm_coarse_aux", cfg, coarse_set + ["vehicle.auxiliary_power_w=2000"])
    st2, _msg2, rec2, _ = _status_detail(r2)
    fuel2 = _get(rec2, "fuel_g") if st2 == "optimal" else None
    d = fuel2 - fuel if (fuel is not None and fuel2 is not None) else None
    rows.append(
        make_row(
            "dpm.aux",
            "fuel change with 2 kW auxiliaries (61 x 21)",
            d,
            unit="g",
            source="consistency (no published figure): issue 10, 'Auxiliary load in every formulation'",
            kind="direction",
            ok=(d > 0) if d is not None else (st2 == "infeasible"),
            criterion="more fuel (or infeasible) with 2 kW of auxiliary load",
            runs=[r, r2],
            vars={"aux_mj": 2000 * 661 / 1e6},
            reason=""
            if d is None or d > 0
            else f"fuel unchanged or lower: {fuel:.3f} -> {fuel2:.3f} g",
        )
    )
    return rows


def case_p2(ctx: Context) -> list[dict[str, Any]]:
    import numpy as np

    cfg = "p2_hev_nedc_dp.yaml"
    rows = []
    r = ctx.run("p2", cfg)
    st, msg, rec, sol = _status_detail(r)
    ok = st == "optimal"
    dens = 0.745
    dist_km = 11.013
    litres = _get(rec, "fuel_g") / 1000 / dens if ok else None
    l100 = _get(rec, "fuel_l_per_100km") if ok else float("nan")
    rows.append(
        make_row(
            "p2.fuel_cs",
            "fuel over NEDC, charge-sustaining (0.6 -> 0.6)",
            litres,
            pub_key="p2.fuel_cs",
            runs=[r],
            vars={"dist_km": dist_km, "l100": l100, "rep_l100": 10 / dist_km * 100},
        )
    )
    fam = [f for f in (_get(rec, "family") or []) if f.get("status") == "optimal"] if ok else []
    fam.sort(key=lambda f: f["final_soc"])
    if fam:
        lo, hi = fam[0], fam[-1]
        rows.append(
            make_row(
                "p2.fuel_low",
                f"fuel at the lowest final SOC of the family ({lo['final_soc']:g})",
                lo["fuel_g"] / 1000 / dens,
                pub_key="p2.fuel_low",
                runs=[r],
                vars={"soc_lo": lo["final_soc"]},
            )
        )
        rows.append(
            make_row(
                "p2.fuel_high",
                f"fuel at the highest final SOC of the family ({hi['final_soc']:g})",
                hi["fuel_g"] / 1000 / dens,
                pub_key="p2.fuel_high",
                runs=[r],
                vars={"soc_hi": hi["final_soc"]},
            )
        )
    steps = [b["fuel_g"] - a["fuel_g"] for a, b in zip(fam, fam[1:])]
    rows.append(
        make_row(
            "p2.trend",
            "smallest fuel step between successive final SOC targets",
            min(steps) if steps else None,
            pub_key="p2.trend",
            kind="direction",
            ok=bool(steps) and min(steps) > 0 if steps else None,
            criterion="fuel rises with every higher final SOC target",
            runs=[r],
            vars={"family": ", ".join(f"{f['final_soc']:g}: {f['fuel_g']:.1f} g" for f in fam)},
            reason="" if not steps or min(steps) > 0 else "fuel does not rise with the final SOC",
        )
    )
    t_on = None
    if ok and "engine_on" in sol.trajectories:
        t = np.asarray(sol.trajectories["time_s"], float)
        on = np.asarray(sol.trajectories["engine_on"], float) > 0.5
        idx = np.flatnonzero(on & (t >= 780.0))
        t_on = float(t[idx[0]]) if idx.size else None
    rows.append(
        make_row(
            "p2.engine_eudc",
            "first engine start in the EUDC (t >= 780 s)",
            t_on,
            pub_key="p2.engine_eudc",
            kind="value",
            ok=t_on is not None and abs(t_on - 800.0) <= 20.0,
            criterion="within 20 s of 800 s (the EUDC's first acceleration)",
            runs=[r],
        )
    )
    # consistency: a reachable low final SOC, and the penalty terminal
    r = ctx.run(
        "p2_reach",
        cfg,
        ["solver.final_soc_min=0.31", "solver.final_soc_max=0.3105", "solver.final_soc_targets=[]"],
    )
    st, msg, rec, _ = _status_detail(r)
    fuel = _get(rec, "fuel_g") if st == "optimal" else None
    rows.append(
        make_row(
            "p2.reach",
            "fuel to final SOC 0.31 (0.6 -> 0.31)",
            fuel,
            unit="g",
            source="consistency: the report solves every reachable final SOC (Results); issue 10 measured "
            "0.31 as reachable (about 253 g)",
            kind="direction",
            ok=st == "optimal",
            criterion="solved (status optimal)",
            runs=[r],
            vars={"status": st, "detail": f"{fuel:.1f} g" if fuel is not None else msg},
            reason="" if st == "optimal" else f"status {st}: {msg}",
        )
    )
    r = ctx.run(
        "p2_penalty",
        cfg,
        [
            "solver.terminal=penalty",
            "solver.final_soc_min=0.5",
            "solver.final_soc_max=0.503",
            "solver.final_soc_targets=[]",
        ],
    )
    st, msg, rec, _ = _status_detail(r)
    fsoc = _get(rec, "final_soc_battery")
    inside = fsoc is not None and 0.5 - 1e-9 <= fsoc <= 0.503 + 1e-9
    good = (st != "optimal") or inside
    rows.append(
        make_row(
            "p2.penalty",
            "final SOC with terminal: penalty, window [0.5, 0.503]",
            fsoc,
            unit="-",
            source="consistency: issue 10, 'Terminal penalty'",
            kind="direction",
            ok=good if not r.error else None,
            criterion="status optimal only with the final SOC inside the window",
            runs=[r],
            vars={"status": st, "final_soc": fsoc if fsoc is not None else float("nan")},
            reason="" if good else f"labelled {st} at final SOC {fsoc:.5f}, outside [0.5, 0.503]",
        )
    )
    return rows


def _table(rec: dict[str, Any] | None, *path: str) -> dict[str, Any]:
    t = _get(rec, *path) if path else rec
    return t if isinstance(t, dict) else {}


def case_racing(ctx: Context) -> list[dict[str, Any]]:
    cfg = "series_racing_dp.yaml"
    rows = []
    r = ctx.run("racing", cfg)
    st, _msg, rec, _ = _status_detail(r)
    ok = st == "optimal"
    dp = rec if ok else {}
    rb = _table(rec, "rule_based")
    rb_dp = _table(rb, "dp_same_final_soc")
    end = _table(rec, "endurance")
    end_t = _table(end, "table")
    v = {
        "rb_soc": rb.get("soc_final", float("nan")),
        "rb_eta": rb.get("mean_generator_efficiency", float("nan")),
        "dp_eta_ess": dp.get("mean_buffer_efficiency", float("nan")),
        "dp_sys": rb_dp.get("system_efficiency", float("nan")),
        "rb_sys": rb.get("system_efficiency", float("nan")),
        "end_eg": end_t.get("sum_generator_power_mj", float("nan")),
        "end_kg": end_t.get("fuel_kg", float("nan")),
        "dp_kg": dp.get("fuel_kg", float("nan")),
        "end_soc": end.get("final_soc", float("nan")),
    }
    s_req = dp.get("sum_requested_power_mj")
    rows.append(
        make_row(
            "racing.t2.sum_req",
            "sum of requested power, 4 regular laps",
            s_req,
            pub_key="racing.t2.sum_req",
            kind="value",
            ok=s_req is not None and abs(s_req / 32.448 - 1) <= 0.005,
            criterion="within 0.5 % (the lap is calibrated to it)",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.rb_fuel",
            "RB (power follower) fuel",
            rb.get("fuel_kg"),
            pub_key="racing.t2.rb_fuel",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.rb_soc",
            "RB final SOC",
            rb.get("soc_final"),
            pub_key="racing.t2.rb_soc",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.rb_laps",
            "RB endurance, laps over SOC 0.9 -> 0.3",
            rb.get("laps_reached"),
            pub_key="racing.t2.rb_laps",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.dp_fuel",
            "DP fuel (0.54 -> 0.37)",
            dp.get("fuel_kg"),
            pub_key="racing.t2.dp_fuel",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.dp_eta_eg",
            "DP mean EGU efficiency",
            dp.get("mean_generator_efficiency"),
            pub_key="racing.t2.dp_eta_eg",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.dp_eta_sys",
            "DP system efficiency",
            dp.get("system_efficiency"),
            pub_key="racing.t2.dp_eta_sys",
            runs=[r],
            vars=v,
        )
    )
    sav = rb.get("dp_fuel_saving")
    sav = 100 * sav if _finite(sav) else None
    rows.append(
        make_row(
            "racing.t2.dp_saving",
            "DP fuel saving vs RB at the RB's final SOC",
            sav,
            pub_key="racing.t2.dp_saving",
            kind="direction",
            ok=sav is not None and sav > 0,
            criterion="DP saves fuel (> 0)",
            runs=[r],
            vars=v,
        )
    )
    gain = (rb_dp["system_efficiency"] - rb["system_efficiency"]) if rb_dp and rb else None
    rows.append(
        make_row(
            "racing.t2.eta_sys_gain",
            "system efficiency gain DP - RB",
            gain,
            pub_key="racing.t2.eta_sys_gain",
            kind="direction",
            ok=gain is not None and gain > 0,
            criterion="DP raises the system efficiency (> 0)",
            runs=[r],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "racing.t2.end_fuel",
            "DP endurance fuel (0.54 -> 0.42)",
            end_t.get("fuel_kg"),
            pub_key="racing.t2.end_fuel",
            runs=[r],
            vars=v,
        )
    )
    extra = 100 * (end_t["fuel_kg"] / dp["fuel_kg"] - 1) if end_t and dp.get("fuel_kg") else None
    rows.append(
        make_row(
            "racing.t2.end_extra",
            "endurance extra fuel over the DP",
            extra,
            pub_key="racing.t2.end_extra",
            kind="direction",
            ok=extra is not None and extra > 0,
            criterion="endurance costs more fuel (> 0)",
            runs=[r],
            vars=v,
        )
    )
    laps = end.get("laps_reached")
    rows.append(
        make_row(
            "racing.t2.end_laps",
            "DP endurance laps (final SOC 0.42)",
            laps,
            pub_key="racing.t2.end_laps",
            kind="value",
            ok=bool(end.get("feasible")) and laps is not None and laps >= 20 - 1e-6,
            criterion="feasible, >= 20 laps",
            runs=[r],
            vars=v,
        )
    )
    # Table 3: the aggressive lap, from 0.38
    aggr = [
        "cycle.file=../cycles/magny_cours_lap_aggressive.csv",
        "components.battery.soc_initial=0.38",
    ]
    r_max = ctx.run(
        "racing_aggr_to_0.14",
        cfg,
        aggr
        + [
            "solver.final_soc_min=0.14",
            "solver.final_soc_max=0.1405",
            "solver.options.target_laps=20",
        ],
    )
    st, _msg, rec, _ = _status_detail(r_max)
    ok = st == "optimal"
    rec = rec if ok else {}
    end = _table(rec, "endurance")
    rb = _table(rec, "rule_based")
    s_req = rec.get("sum_requested_power_mj")
    rows.append(
        make_row(
            "racing.t3.sum_req",
            "sum of requested power, 4 aggressive laps",
            s_req,
            pub_key="racing.t3.sum_req",
            kind="value",
            ok=s_req is not None and abs(s_req / 38.342 - 1) <= 0.005,
            criterion="within 0.5 % (the lap is calibrated to it)",
            runs=[r_max],
        )
    )
    r_opt = ctx.run(
        "racing_aggr_to_0.09",
        cfg,
        aggr + ["solver.final_soc_min=0.09", "solver.final_soc_max=0.0905"],
    )
    st_o, msg_o, rec_o, _ = _status_detail(r_opt)
    fuel = _get(rec_o, "fuel_kg") if st_o == "optimal" else None
    rows.append(
        make_row(
            "racing.t3.opt_fuel",
            "DP fuel, aggressive lap 0.38 -> 0.09",
            fuel,
            pub_key="racing.t3.opt_fuel",
            kind="direction",
            ok=st_o == "optimal",
            criterion="the final SOC 0.09 is reachable (solved)",
            runs=[r_opt],
            vars={"status": st_o, "detail": f"{fuel:.3f} kg" if fuel is not None else msg_o},
            reason="" if st_o == "optimal" else f"status {st_o}: {msg_o}",
        )
    )
    hi = end.get("highest_reachable_final_soc", rec.get("highest_reachable_final_soc"))
    needed = end.get("final_soc_needed")
    rows.append(
        make_row(
            "racing.t3.max_soc",
            "highest final SOC the DP can reach (target 0.26 for 20 laps)",
            hi,
            pub_key="racing.t3.max_soc",
            kind="direction",
            ok=hi is not None and hi < 0.26 and not end.get("feasible", True),
            criterion="0.26 unattainable (highest reachable < 0.26)",
            runs=[r_max],
            vars={"needed": needed if needed is not None else float("nan")},
        )
    )
    rows.append(
        make_row(
            "racing.t3.max_fuel",
            "DP fuel, aggressive lap 0.38 -> 0.14",
            rec.get("fuel_kg"),
            pub_key="racing.t3.max_fuel",
            runs=[r_max],
            vars={"soc": rec.get("final_soc", float("nan"))},
        )
    )
    rows.append(
        make_row(
            "racing.t3.rb_soc",
            "RB final SOC on the aggressive lap",
            rb.get("soc_final"),
            pub_key="racing.t3.rb_soc",
            runs=[r_max],
        )
    )
    sav = rb.get("dp_fuel_saving")
    sav = 100 * sav if _finite(sav) else None
    rows.append(
        make_row(
            "racing.t3.dp_saving",
            "DP fuel saving vs RB at the RB's final SOC (aggressive)",
            sav,
            pub_key="racing.t3.dp_saving",
            kind="direction",
            ok=sav is not None and sav > 0,
            criterion="DP saves fuel (> 0)",
            runs=[r_max],
            vars={
                "rb_soc": rb.get("soc_final", float("nan")),
                "rb_eta": rb.get("mean_generator_efficiency", float("nan")),
            },
        )
    )
    return rows


def case_convex_bus(ctx: Context) -> list[dict[str, Any]]:
    cfg = "city_bus_buffers.yaml"
    # two of the shipped thresholds: the best of the shipped search for each scenario
    r = ctx.run("bus", cfg, fast_overrides=["solver.engine_on_thresholds_kw=[40, 1000]"])
    rows: list[dict[str, Any]] = []
    byname = r.by_name() if not r.error else {}
    recs = {n: s.record(job_id=j.id, name=j.name, params=j.params) for n, (j, s) in byname.items()}
    sols = {n: s for n, (j, s) in byname.items()}
    jobs = {n: j for n, (j, s) in byname.items()}
    short, long_ = recs.get("seven-short-charges", {}), recs.get("one-long-charge", {})
    ok_s, ok_l = short.get("status") == "optimal", long_.get("status") == "optimal"

    def sz(rec, comp, key):
        return _get(rec, "sizes", comp, key)

    def usable(rec, comp):
        return sz(rec, comp, "usable_energy_kwh")

    for tag, rec, good in (("short", short, ok_s), ("long", long_, ok_l)):

        def g(x, good=good):
            return x if good else None

        soc = rec.get("soc_range_used_battery") or [float("nan"), float("nan")]
        job = jobs.get("seven-short-charges" if tag == "short" else "one-long-charge")
        v = {
            "usable": usable(rec, "supercapacitor") or float("nan"),
            "nominal": sz(rec, "battery", "energy_kwh") or float("nan"),
            "soc_lo": soc[0],
            "soc_hi": soc[1],
            "op": _get(rec, "costs_eur_per_100km", "operational", default=float("nan")),
            "comp": _get(rec, "costs_eur_per_100km", "component", default=float("nan")),
            "thr": rec.get("threshold_kw", float("nan")),
        }
        bscale = sz(rec, "battery", "scale")
        bat_note = ""
        if job is not None and bscale is not None:
            smin = job.study.components["battery"].scale
            smin = getattr(smin, "min", None) if not isinstance(smin, (int, float)) else smin
            if smin is not None and bscale <= float(smin) * 1.001:
                bat_note = f"The battery sits at its lower size bound (scale {bscale:.3g} = min {float(smin):g})."
            else:
                bat_note = f"The battery is sized inside its bounds (scale {bscale:.3g})."
        v["bat_note"] = bat_note
        if tag == "long" and job is not None and good:
            ch = job.study.components["charger"]
            window_s = float(job.study.charging.duration_s)
            veh_kwh = rec["plug_kwh"] * ch.efficiency
            cap_kwh = sz(rec, "battery", "energy_kwh")
            c_rate = (
                rec["charged_energy_kwh_battery"] / cap_kwh / (window_s / 3600)
                if cap_kwh
                else float("nan")
            )
            bat = job.study.components["battery"]
            c_lim = (
                bat.max_charge_current_a / bat.cell.capacity_ah
                if bat.max_charge_current_a
                else float("nan")
            )
            t = sols["one-long-charge"].trajectories.get("time_s")
            dur_s = float(t[-1] - t[0]) if t is not None and len(t) else float("nan")
            # the record's own figure: the load is off while parked unless the study says so
            aux_kwh = rec.get(
                "auxiliary_energy_kwh", job.study.vehicle.auxiliary_power_w * dur_s / 3.6e6
            )
            v.update(
                window_s=window_s,
                veh_kwh=veh_kwh,
                plug_kw=rec["plug_kwh"] * 3600 / window_s,
                eta=ch.efficiency,
                price=ch.cost_eur_per_kw,
                charged=rec["charged_energy_kwh_battery"],
                c_rate=c_rate,
                c_note=(
                    f"about the assumed {c_lim:.2f} C charge-current limit"
                    if abs(c_rate / c_lim - 1) < 0.03
                    else f"the assumed charge-current limit is {c_lim:.2f} C"
                ),
                aux_kw=job.study.vehicle.auxiliary_power_w / 1000,
                dur_s=dur_s,
                aux_kwh=aux_kwh,
                aux_share=100 * aux_kwh / veh_kwh if veh_kwh else float("nan"),
            )
        p = f"convex.t2.{tag}"
        rows += [
            make_row(
                p + ".sc",
                "supercapacitor energy (nominal)",
                g(sz(rec, "supercapacitor", "energy_kwh")),
                pub_key=p + ".sc",
                runs=[r],
                vars=v,
            ),
            make_row(
                p + ".bat",
                "available (usable) battery energy",
                g(usable(rec, "battery")),
                pub_key=p + ".bat",
                runs=[r],
                vars=v,
            ),
            make_row(
                p + ".cost",
                "total cost",
                g(_get(rec, "costs_eur_per_100km", "total")),
                pub_key=p + ".cost",
                runs=[r],
                vars=v,
            ),
        ]
        fuel = g(rec.get("fuel_l_per_100km"))
        if tag == "long":
            rows.append(
                make_row(
                    p + ".fuel",
                    "diesel",
                    fuel,
                    pub_key=p + ".fuel",
                    kind="value",
                    ok=fuel is not None and fuel < 0.05,
                    criterion="all-electric (< 0.05 L/100 km)",
                    runs=[r],
                    vars=v,
                )
            )
        else:
            rows.append(
                make_row(p + ".fuel", "diesel", fuel, pub_key=p + ".fuel", runs=[r], vars=v)
            )
        chg = g(sz(rec, "charger", "power_kw"))
        if tag == "short":
            rows.append(
                make_row(
                    p + ".charger",
                    "charging power",
                    chg,
                    pub_key=p + ".charger",
                    kind="value",
                    ok=chg is not None and abs(chg - 200) < 0.2,
                    criterion="200 kW (an input)",
                    runs=[r],
                    vars=v,
                )
            )
        else:
            rows.append(
                make_row(
                    p + ".charger",
                    "charging power (sized, at the vehicle)",
                    chg,
                    pub_key=p + ".charger",
                    runs=[r],
                    vars=v,
                )
            )
    both = ok_s and ok_l
    ratio = (
        (long_["costs_eur_per_100km"]["total"] / short["costs_eur_per_100km"]["total"])
        if both
        else None
    )
    rows.append(
        make_row(
            "convex.t2.cost_ratio",
            "total cost, 1 charger / 7 chargers",
            ratio,
            pub_key="convex.t2.cost_ratio",
            kind="direction",
            ok=ratio is not None and ratio < 1,
            criterion="one long charge is cheaper (< 1)",
            runs=[r],
            vars={
                "long_cost": _get(long_, "costs_eur_per_100km", "total", default=float("nan")),
                "short_cost": _get(short, "costs_eur_per_100km", "total", default=float("nan")),
            },
        )
    )
    lb, sb = usable(long_, "battery"), usable(short, "battery")
    ratio = lb / sb if both and sb else None
    rows.append(
        make_row(
            "convex.t2.bat_ratio",
            "usable battery energy, 1 charger / 7 chargers",
            ratio,
            pub_key="convex.t2.bat_ratio",
            kind="direction",
            ok=ratio is not None and ratio > 1,
            criterion="one long charge buys the larger battery (> 1)",
            runs=[r],
            vars={"long_bat": lb or float("nan"), "short_bat": sb or float("nan")},
        )
    )
    ls, ss = sz(long_, "supercapacitor", "energy_kwh"), sz(short, "supercapacitor", "energy_kwh")
    ratio = ss / ls if both and ls else None
    rows.append(
        make_row(
            "convex.t2.sc_ratio",
            "supercapacitor energy, 7 chargers / 1 charger",
            ratio,
            pub_key="convex.t2.sc_ratio",
            kind="direction",
            ok=ratio is not None and ratio > 1,
            criterion="short charges buy the larger supercapacitor (> 1)",
            runs=[r],
            vars={"long_sc": ls or float("nan"), "short_sc": ss or float("nan")},
        )
    )
    sc, bt = short.get("charged_energy_kwh_supercapacitor"), short.get("charged_energy_kwh_battery")
    share = (
        100 * sc / (sc + bt) if ok_s and sc is not None and bt is not None and sc + bt > 0 else None
    )
    rows.append(
        make_row(
            "convex.t2.sc_share",
            "share of the grid energy into the supercapacitor, 7 chargers",
            share,
            pub_key="convex.t2.sc_share",
            kind="direction",
            ok=share is not None and share > 50,
            criterion="most of it (> 50 %)",
            runs=[r],
            vars={
                "sc_kwh": sc if sc is not None else float("nan"),
                "bat_kwh": bt if bt is not None else float("nan"),
            },
        )
    )
    return rows


SCEN = {
    "present": [],
    "cheap_battery": ["components.battery.cost_eur_per_kwh=350"],
    "dear_fuel": ["prices.fuel_eur_per_l=2.08"],
}


def _pct(a: float | None, b: float | None) -> float | None:
    return 100 * (a / b - 1) if _finite(a) and _finite(b) and b else None


def _aer(rec: dict[str, Any]) -> float | None:
    """The record's AER proper where the motor alone follows the cycle, else the paper's
    equivalent range (docs/results.md)."""
    a = rec.get("aer_km")
    return a if a is not None else rec.get("equivalent_aer_km")


def case_convex_cs2(ctx: Context) -> list[dict[str, Any]]:
    cfg = "phev_parallel.yaml"
    fast = ["solver.engine_on_thresholds_kw=[17.5]"]  # near the best of the full search (18.1 kW)
    res: dict[str, dict[str, Any]] = {}
    runs: dict[str, Run] = {}
    for name, over in SCEN.items():
        runs[name] = ctx.run(f"phev_free_{name}", cfg, over, fast_overrides=fast)
        st, _msg, rec, _ = _status_detail(runs[name])
        res[name] = rec if st == "optimal" else {}
    base = res["present"]
    rows = []
    search = base.get("threshold_search") or []
    v = {
        "n_thr": len(search),
        "thr": base.get("threshold_kw", float("nan")),
        "usable": _get(base, "sizes", "battery", "usable_energy_kwh", default=float("nan")),
        "wh_km": base.get("electric_wh_per_km", float("nan")),
    }
    rows.append(
        make_row(
            "convex.cs2.battery",
            "optimal battery (nominal), free sizes, present prices",
            _get(base, "sizes", "battery", "energy_kwh"),
            pub_key="convex.cs2.battery",
            runs=[runs["present"]],
            vars=v,
        )
    )
    rows.append(
        make_row(
            "convex.cs2.aer",
            "AER of that design",
            _aer(base),
            pub_key="convex.cs2.aer",
            runs=[runs["present"]],
            vars=v,
        )
    )
    b = {k: _get(r, "sizes", "battery", "energy_kwh") for k, r in res.items()}
    a = {k: _aer(r) for k, r in res.items()}
    for scen, label, strict in (
        ("cheap_battery", "30 % cheaper batteries", True),
        ("dear_fuel", "30 % dearer fuel", False),
    ):
        db, da = _pct(b[scen], b["present"]), _pct(a[scen], a["present"])
        fmt = lambda x: f"{x:.2f}" if _finite(x) else "n/a"  # noqa: E731
        same = db is not None and abs(db) < 0.1
        size_note = (
            f"Battery {fmt(b['present'])} -> {fmt(b[scen])} kWh (AER {fmt(a['present'])} -> {fmt(a[scen])} km)"
            + (
                ": the same design at both prices, so the battery is not sized by the price trade-off "
                "(issue 10 names an assumed 150 A discharge limit under the 20 kW threshold and the "
                "parked motor loss)."
                if same
                else "."
            )
        )
        aer_note = (
            f"AER {fmt(a['present'])} -> {fmt(a[scen])} km ({'n/a' if da is None else f'{da:+.1f} %'}; "
            f"paper about +50 % on its data)." + (" " + size_note if same else "")
        )
        vv = {"size_note": size_note, "aer_note": aer_note}
        rr = [runs["present"], runs[scen]]
        lim = 0.1 if strict else -0.1  # percent: strictly larger, or not smaller (solver noise)
        crit = "larger (> +0.1 %)" if strict else "not smaller (>= -0.1 %)"
        rows.append(
            make_row(
                f"convex.cs2.{'cheap' if strict else 'dear'}_battery",
                f"battery change with {label} (free sizes)",
                db,
                pub_key=f"convex.cs2.{'cheap' if strict else 'dear'}_battery",
                kind="direction",
                ok=db is not None and (db > lim if strict else db >= lim),
                criterion=f"battery {crit}",
                runs=rr,
                vars=vv,
                reason=""
                if db is None
                else f"battery {fmt(b['present'])} -> {fmt(b[scen])} kWh ({db:+.2f} %)",
            )
        )
        rows.append(
            make_row(
                f"convex.cs2.{'cheap' if strict else 'dear'}_aer",
                f"AER change with {label} (free sizes)",
                da,
                pub_key=f"convex.cs2.{'cheap' if strict else 'dear'}_aer",
                kind="direction",
                ok=da is not None and (da > lim if strict else da >= lim),
                criterion=f"AER {crit}",
                runs=rr,
                vars=vv,
                reason=""
                if da is None
                else f"AER {fmt(a['present'])} -> {fmt(a[scen])} km ({da:+.2f} %)",
            )
        )
    if not ctx.fast:
        rows += _cs2_sweep(ctx)
    return rows


def _cs2_sweep(ctx: Context) -> list[dict[str, Any]]:
    """Figures 13-14 as the paper draws them: fixed battery sizes, the cost minimum per scenario."""
    r = ctx.run(
        "phev_sweep_fig13_14", "phev_parallel_sweep.yaml", select=lambda j: j.scenario is not None
    )
    per: dict[str, list[tuple[float, float, float]]] = {}
    left_out: dict[str, list[str]] = {}
    for rec in r.records() if not r.error else []:
        if rec.get("status") != "optimal":  # optimal_inaccurate is not a result here (issue 10)
            scen, _, rest = rec["name"].partition("/")
            left_out.setdefault(scen, []).append(f"{rest}: {rec.get('status')}")
            continue
        per.setdefault(rec["name"].split("/")[0], []).append(
            (rec["sizes"]["battery"]["energy_kwh"], _aer(rec), rec["costs_eur_per_100km"]["total"])
        )
    best = {k: min(v, key=lambda t: t[2]) for k, v in per.items() if v}
    pres = per.get("present-prices", [])
    sizes = sorted(t[0] for t in pres)
    aers = sorted(t[1] for t in pres)
    step_km = (aers[-1] - aers[0]) / (len(aers) - 1) if len(aers) > 1 else float("nan")
    b0 = best.get("present-prices")
    rows = [
        make_row(
            "convex.cs2.sweep_aer",
            "AER at the minimum of the cost-AER curve (fixed sizes), present prices",
            b0[1] if b0 else None,
            pub_key="convex.cs2.sweep_aer",
            runs=[r],
            vars={
                "sizes": ", ".join(f"{s:.1f}" for s in sizes),
                "best_kwh": b0[0] if b0 else float("nan"),
                "step_km": step_km,
                "left_out": _left_out_text(left_out, ["present-prices"]),
            },
        )
    ]
    for scen, key, strict in (
        ("batteries-30pc-cheaper", "convex.cs2.sweep_cheap_aer", True),
        ("fuel-30pc-dearer", "convex.cs2.sweep_dear_aer", False),
    ):
        bs = best.get(scen)
        d = _pct(bs[1] if bs else None, b0[1] if b0 else None)
        rows.append(
            make_row(
                key,
                f"change of the optimal AER (fixed sizes), {scen}",
                d,
                pub_key=key,
                kind="direction",
                ok=d is not None and (d > 0.1 if strict else d >= -0.1),
                criterion="longer (> +0.1 %)" if strict else "not shorter (>= -0.1 %)",
                runs=[r],
                vars={
                    "base_aer": b0[1] if b0 else float("nan"),
                    "ours_aer": bs[1] if bs else float("nan"),
                    "step_km": step_km,
                    "left_out": _left_out_text(left_out, ["present-prices", scen]),
                },
                reason=""
                if d is None
                else f"optimal AER {b0[1]:.1f} -> {bs[1]:.1f} km ({d:+.1f} %)",
            )
        )
    return rows


def _left_out_text(left_out: dict[str, list[str]], scenarios: list[str]) -> str:
    """The sweep's jobs that gave no usable result, for the explanation ('' if none)."""
    parts = [f"{sc}/{item}" for sc in scenarios for item in left_out.get(sc, [])]
    return f" Left out (not optimal): {'; '.join(parts)}." if parts else ""


def case_crosscheck(ctx: Context) -> list[dict[str, Any]]:
    def solve_pair():
        from hevstudy.convex.solve import solve_convex
        from hevstudy.dp.formulations.series_fixed import solve_series_fixed
        from hevstudy.powertrain.mission import mission_cycle
        from hevstudy.powertrain.model import series_problem
        from hevstudy.powertrain.schedule import engine_on_by_threshold
        from hevstudy.schemas.load import load_study

        d = DATA / "studies"
        study = load_study(d / "series_min.yaml")
        prob, _ = series_problem(study, mission_cycle(study, d))
        on = engine_on_by_threshold(
            prob.demand.baseline_power_w, 10e3
        )  # as tests/test_dp_vs_convex.py
        prob = replace(prob, engine=replace(prob.engine, on=on))
        conv = solve_convex(prob)
        dps = {
            g: solve_series_fixed(prob, n_x=g[0], n_u=g[1])
            for g in [(101, 11), (401, 41), (1601, 161)]
        }
        return conv, dps

    out, run = ctx.timed(
        "crosscheck_series_min", "tests/data/studies/series_min.yaml (DP vs convex)", solve_pair
    )
    rows = []
    src = "the convex optimum of the same problem (hevstudy.convex, Clarabel); tests/test_dp_vs_convex.py"
    conv_ok = out is not None and out[0].status == "optimal"
    c = out[0].costs_eur_per_100km["operational"] if conv_ok else None
    errs = []
    if out is not None:
        for (nx, nu), dp in out[1].items():
            val = dp.costs_eur_per_100km["operational"] if dp.status == "optimal" else None
            if val is not None and c:
                errs.append(val / c - 1)
            grid = f"{nx} x {nu}"
            fine = (nx, nu) == (1601, 161)
            rows.append(
                make_row(
                    "crosscheck.dp_fine" if fine else f"crosscheck.dp_{nx}x{nu}",
                    f"DP operational cost, {grid}",
                    val,
                    published=c,
                    unit="EUR/100 km",
                    source=src,
                    kind="value" if fine else "info",
                    ok=(val is not None and c is not None and abs(val / c - 1) < 0.01)
                    if fine
                    else None,
                    criterion="within 1 % of the convex optimum" if fine else "",
                    runs=[run],
                    vars={"grid": grid, "slack": out[0].max_relative_slack or 0.0},
                    explain_key="crosscheck.dp_fine" if fine else "crosscheck.dp_grid",
                )
            )
    else:
        rows.append(
            make_row(
                "crosscheck.dp_fine",
                "DP operational cost, 1601 x 161",
                None,
                unit="EUR/100 km",
                source=src,
                kind="value",
                ok=None,
                runs=[run],
            )
        )
    m = min(errs) if errs else None
    rows.append(
        make_row(
            "crosscheck.dp_not_below",
            "smallest relative gap DP - convex over the grids",
            m,
            unit="-",
            source=src,
            kind="direction",
            ok=m is not None and m > -1e-4,
            criterion="> -1e-4 (the DP never beats the optimum)",
            runs=[run],
        )
    )
    if not ctx.fast:
        # DynaProg's series HEV as an ordinary series study on the series DP built from the
        # model (configs/shev_wltc3_dp.yaml), on its own grid and on 201 x 21
        r2 = ctx.run("shev_wltc3", "shev_wltc3_dp.yaml")
        st2, msg2, rec2, _ = _status_detail(r2)
        r3 = ctx.run(
            "shev_wltc3_coarse",
            "shev_wltc3_dp.yaml",
            ["solver.soc_points=201", "solver.control_points=21"],
        )
        st3, _msg3, rec3, _ = _status_detail(r3)
        fine = _get(rec2, "fuel_g") if st2 == "optimal" else None
        fs = _get(rec2, "final_soc") if st2 == "optimal" else None
        rows.append(
            make_row(
                "crosscheck.shev",
                "DP fuel, series HEV on WLTC 3 (reference problem, its own grid 801 x 81)",
                fine,
                unit="g",
                source="tests/data/shev_wltc3.json (fmiretti/ddp-shev 'base' experiment): parameters only",
                kind="direction",
                ok=fs is not None and 0.6 - 1e-9 <= fs <= 0.601 + 1e-9,
                criterion="final SOC in the reference window [0.6, 0.601]",
                runs=[r2, r3],
                vars={
                    "final_soc": fs if fs is not None else float("nan"),
                    "coarse": _get(rec3, "fuel_g") if st3 == "optimal" else float("nan"),
                },
                reason="" if fine is not None else f"status {st2}: {msg2}",
            )
        )
    return rows


CASES: list[tuple[str, Callable[[Context], list[dict[str, Any]]]]] = [
    ("dpm", case_dpm),
    ("p2", case_p2),
    ("racing", case_racing),
    ("convex.t2", case_convex_bus),
    ("convex.cs2", case_convex_cs2),
    ("crosscheck", case_crosscheck),
]


# --------------------------------------------------------------------------------------------
# Sources, collection, output
# --------------------------------------------------------------------------------------------


def papers_dir() -> Path | None:
    for cand in (
        os.environ.get("HEVSTUDY_PAPERS"),
        ROOT.parent / "shared" / "papers",
        "/work/shared/papers",
    ):
        if cand and Path(cand).is_dir():
            return Path(cand)
    return None


def check_sources(rows: list[dict[str, Any]]) -> None:
    """Set ``source_checked``: the quoted words are in the paper's text (whitespace-insensitive)."""
    d = papers_dir()
    if d is None:
        return
    texts: dict[str, str] = {}
    for paper, name in PAPER_FILES.items():
        p = d / name
        if p.is_file():
            texts[paper] = re.sub(r"\s+", " ", p.read_text(encoding="utf-8", errors="replace"))
    for row in rows:
        q = row.get("source_quote")
        if q and row["paper"] in texts:
            row["source_checked"] = re.sub(r"\s+", " ", q) in texts[row["paper"]]


def collect(
    fast: bool,
    workers: int = 1,
    only: str | None = None,
    on_rows: Callable[[list[dict[str, Any]]], None] | None = None,
) -> tuple[list[dict[str, Any]], Context]:
    """Run the cases (all, or those whose id starts with ``only``); return rows and the context.

    ``on_rows`` gets each group's rows as soon as they are done (the script prints them).
    """
    ctx = Context(fast, workers)
    rows: list[dict[str, Any]] = []
    for prefix, fn in CASES:
        if only and not (prefix.startswith(only) or only.startswith(prefix)):
            continue
        try:
            got = fn(ctx)
        except Exception as exc:  # a bug in a case: one failing row, the others go on
            got = [
                make_row(
                    f"{prefix}.error",
                    "the case itself",
                    None,
                    kind="value",
                    ok=False,
                    reason=f"{type(exc).__name__}: {exc}",
                    source=traceback.format_exc(limit=3),
                )
            ]
        got = [r for r in got if not only or r["case"].startswith(only)]
        for r in got:
            r["mode"] = "fast" if fast else "full"
        check_sources(got)
        if on_rows is not None:
            on_rows(got)
        rows += got
    return rows, ctx


def _fmt(x: Any, unit: str = "") -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        if x == 0:
            return "0"
        a = abs(x)
        s = f"{x:.4g}" if 1e-3 <= a < 1e5 else f"{x:.2e}"
        return s
    return str(x)


def _diff(r: dict[str, Any]) -> str:
    if r["difference_abs"] is None:
        return "-"
    s = _fmt(r["difference_abs"])
    if not s.startswith("-"):
        s = "+" + s
    if r["difference_rel"] is not None:
        s += f" ({100 * r['difference_rel']:+.1f} %)"
    return s


def _check(r: dict[str, Any]) -> str:
    if r["kind"] == "info":
        return "info"
    return ("**pass**" if r["pass"] else "**FAIL**") + f" ({r['kind']}: {r['criterion']})"


def _cell(s: str) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


#: a hand-written block of the page (a finding measured outside this script) starts and ends
#: with these lines; ``write_markdown`` keeps every such block of the page it overwrites
KEPT_START = "<!-- kept: written by hand, kept by benchmarks/references.py -->"
KEPT_END = "<!-- end kept -->"


def kept_blocks(text: str) -> list[str]:
    """The hand-written blocks of a page (markers included), in their order."""
    out, rest = [], text
    while KEPT_START in rest and KEPT_END in rest.split(KEPT_START, 1)[1]:
        _, tail = rest.split(KEPT_START, 1)
        body, rest = tail.split(KEPT_END, 1)
        out.append(KEPT_START + body + KEPT_END)
    return out


def write_markdown(rows: list[dict[str, Any]], ctx: Context, path: Path, argv: list[str]) -> None:
    fast = ctx.fast
    n_pass = sum(r["pass"] is True for r in rows)
    n_fail = sum(r["pass"] is False for r in rows)
    n_info = sum(r["pass"] is None for r in rows)
    total_s = sum(r.seconds for r in ctx.runs.values())
    mode_text = "fast subset: coarser grids and threshold lists" if fast else "full"
    lines = [
        "# Validation: ours beside the published figures",
        "",
        f"Generated by `python benchmarks/references.py{' ' + ' '.join(argv) if argv else ''}` on "
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')} ({mode_text}; "
        f"Python {platform.python_version()}, {os.cpu_count()} cores, "
        f"{total_s:.0f} s of solving). Do not edit by hand: the texts are in the script's `EXPLAIN` and "
        "`PUBLISHED` tables, the numbers come from the runs.",
        "",
        "Every solve goes through `hevstudy run`'s own path (the study file, `--set` overrides, the "
        "planner and executor); the overrides of each run are listed under *Runs* below. Kinds: "
        "**value** a figure with a tolerance; **direction** the sign of a change (the measured "
        "magnitude beside the paper's); **info** reported beside the paper without pass/fail, "
        "because the figure depends on inputs the paper does not publish.",
        "",
        f"Checks: {n_pass} pass, {n_fail} fail, {n_info} info.",
        "",
    ]
    fails = [r for r in rows if r["pass"] is False]
    if fails:
        lines += ["## Failing checks", ""]
        lines += [f"- `{r['case']}` ({r['quantity']}): {r['reason']}" for r in fails]
        lines.append("")
    for paper, title in PAPERS.items():
        prow = [r for r in rows if r["paper"] == paper]
        if not prow:
            continue
        lines += [
            f"## {title.split(':')[0].split(' (')[0]}",
            "",
            title + ".",
            "",
            "| case | quantity | ours | published | unit | difference | check | explanation | source |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for r in prow:
            src = r["source"] + (" (quote checked in the text)" if r["source_checked"] else "")
            lines.append(
                "| "
                + " | ".join(
                    _cell(x)
                    for x in (
                        f"`{r['case']}`",
                        r["quantity"],
                        _fmt(r["ours"]),
                        _fmt(r["published"]),
                        r["unit"],
                        _diff(r),
                        _check(r),
                        r["explanation"],
                        src,
                    )
                )
                + " |"
            )
        lines.append("")
    old = path.read_text(encoding="utf-8") if path.exists() else ""
    for block in kept_blocks(old):
        lines += [block, ""]
    lines += [
        "## Runs",
        "",
        "Wall time of each run (planning, solving and post-processing; serial "
        "unless `-j` was given), as measured on this machine for this page; the machine's load "
        "average beside it (times on a shared machine vary with it).",
        "",
        "| run | study | overrides | jobs | seconds | load (1 min) at start | note |",
        "|---|---|---|---|---|---|---|",
    ]
    for run in ctx.runs.values():
        lines.append(
            "| "
            + " | ".join(
                _cell(x)
                for x in (
                    f"`{run.key}`",
                    run.config,
                    " ".join(f"`{o}`" for o in run.overrides) or "-",
                    str(len(run.solutions)),
                    f"{run.seconds:.2f}",
                    _fmt(run.load_1min),
                    (run.error or run.note or "").splitlines()[0]
                    if (run.error or run.note)
                    else "",
                )
            )
            + " |"
        )
    lines.append("")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--fast", action="store_true", help="coarser grids and threshold lists (about 30 s)"
    )
    ap.add_argument(
        "--out", type=Path, default=ROOT / "docs" / "validation.md", help="Markdown page to write"
    )
    ap.add_argument(
        "-j", "--jobs", type=int, default=1, help="worker processes for multi-job studies"
    )
    ap.add_argument("--only", default=None, help="run only the cases whose id starts with this")
    args = ap.parse_args(argv)

    def emit(group: list[dict[str, Any]]) -> None:
        for r in group:
            print(json.dumps(r, allow_nan=False, default=str), flush=True)

    rows, ctx = collect(args.fast, args.jobs, args.only, on_rows=emit)
    write_markdown(rows, ctx, args.out, argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
