"""Report tables built from result records, and their renderings (rich, md, csv, latex, json)."""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from rich.markup import escape
from rich.table import Table as RichTable

from hevstudy.results.pareto import pareto_mask
from hevstudy.results.solution import record_ok

#: statuses that are a success without an opt-in (kept for importers); a record is usable when
#: ``record_ok`` says so: ``optimal``, or ``optimal_inaccurate`` with ``accept_inaccurate``
OK = ("optimal",)


@dataclass(frozen=True)
class TableData:
    """A table: a title, column headers (with units) and rows of cells (str or number or None)."""

    key: str
    title: str
    columns: list[str]
    rows: list[list[Any]]
    notes: list[str] = field(default_factory=list)
    #: (row, column) of cells to mark, e.g. each column's minimum: "*" after the value in text,
    #: bold in LaTeX, ``marks`` in JSON; the cells themselves stay numbers
    marks: list[tuple[int, int]] = field(default_factory=list)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if v == 0:
            return "0"
        return f"{v:.3g}" if abs(v) < 0.01 or abs(v) >= 1e4 else f"{v:.2f}"
    return str(v)


def _size_cells(rec: dict[str, Any]) -> str:
    parts = []
    for name, s in (rec.get("sizes") or {}).items():
        if s.get("energy_kwh") is not None:
            usable = s.get("usable_energy_kwh")
            tail = f" ({usable:.2f} usable)" if usable is not None else ""
            parts.append(f"{name} {s['energy_kwh']:.2f} kWh nominal{tail}")
        elif s.get("power_kw") is not None:
            plug = s.get("power_at_plug_kw")
            tail = f" ({plug:.0f} at the plug)" if plug is not None else ""
            parts.append(f"{name} {s['power_kw']:.0f} kW{tail}")
    return ", ".join(parts)


def status_cell(rec: dict[str, Any]) -> str:
    """The status as reported: an accepted inaccurate solution says so."""
    st = str(rec.get("status"))
    if st == "optimal_inaccurate" and record_ok(rec):
        return "optimal_inaccurate (accepted)"
    return st


def threshold_cell(rec: dict[str, Any]) -> str | None:
    """The engine-on threshold of a convex job: "20.6 kW, best of 14" (None without a search)."""
    n = rec.get("threshold_solves")
    if not n or "threshold_kw" not in rec:
        return None
    t = rec.get("threshold_kw")
    where = "never on" if t is None else f"{t:.4g} kW"
    if t is not None and rec.get("threshold_never_on"):
        where = f"never on ({t:.4g} kW)"
    return f"{where}, best of {n}"


def summary(records: list[dict[str, Any]]) -> TableData:
    """One row per job: status, costs, consumption, sizes, the engine-on threshold search."""
    rows = []
    for r in records:
        c = r.get("costs_eur_per_100km") or {}
        rows.append(
            [
                r["name"],
                r["method"],
                status_cell(r),
                c.get("operational"),
                c.get("component"),
                c.get("total"),
                r.get("fuel_l_per_100km"),
                r.get("electricity_kwh_per_100km"),
                r.get("fuel_g"),
                _size_cells(r),
                threshold_cell(r),
            ]
        )
    columns = [
        "job",
        "method",
        "status",
        "operational [EUR/100km]",
        "component [EUR/100km]",
        "total [EUR/100km]",
        "fuel [L/100km]",
        "electricity [kWh/100km]",
        "fuel [g]",
        "sizes",
        "engine-on threshold",
    ]
    # a column no job fills (fuel in grams for convex jobs, costs for DP jobs) is left out
    keep = [i for i in range(len(columns)) if i < 3 or any(r[i] not in (None, "") for r in rows)]
    notes = []
    warned: dict[str, list[str]] = {}
    for r in records:
        if r.get("status") == "inexact" or (
            r.get("status") == "optimal_inaccurate" and not record_ok(r)
        ):
            notes.append(
                f"{r['name']}: {r['status']}, not counted as a result ({r.get('message', '')})"
            )
        chk = r.get("dp_check")
        if isinstance(chk, dict) and chk.get("flagged"):
            notes.append(f"{r['name']}: dp_check: {chk.get('flag', 'flagged')}")
        for w in r.get("warnings") or []:
            warned.setdefault(w, []).append(str(r["name"]))
    for w, names in warned.items():  # one note per warning, with the jobs it concerns
        who = ", ".join(names[:5]) + (f" and {len(names) - 5} more" if len(names) > 5 else "")
        notes.append(f"warning ({who}): {w}")
    return TableData(
        "summary", "Jobs", [columns[i] for i in keep], [[r[i] for i in keep] for r in rows], notes
    )


def failures(records: list[dict[str, Any]]) -> TableData | None:
    """Every job that is not a result (failed, infeasible, inexact, a missed terminal window, an
    inaccurate solution not accepted) with its message in full; None when every job is one."""
    rows = [
        [r.get("name"), r.get("method"), status_cell(r), r.get("message") or ""]
        for r in records
        if not record_ok(r)
    ]
    if not rows:
        return None
    return TableData(
        "failures", "Jobs without a result, and why", ["job", "method", "status", "message"], rows
    )


def scenario_summary(records: list[dict[str, Any]]) -> TableData:
    """Table-II style: one column per job, one row per quantity (sizes, costs, consumption)."""
    ok = [r for r in records if record_ok(r)]
    quantities: list[tuple[str, Any]] = []
    comp_keys: list[tuple[str, str, str]] = []
    for r in ok:
        for name, s in (r.get("sizes") or {}).items():
            for key, label in (
                ("energy_kwh", "nominal energy [kWh]"),
                ("usable_energy_kwh", "usable energy (SOC window) [kWh]"),
                ("power_kw", "power [kW]"),
                ("power_at_plug_kw", "power at the plug [kW]"),
            ):
                if key == "power_kw" and "power_at_plug_kw" in s:
                    label = "power at the vehicle [kW]"  # a charger: both sides, each named
                if s.get(key) is not None and (name, key, label) not in comp_keys:
                    comp_keys.append((name, key, label))
    rows = []
    for name, key, label in comp_keys:
        rows.append(
            [f"{name} {label}"] + [((r.get("sizes") or {}).get(name) or {}).get(key) for r in ok]
        )
    for label, getter in (
        ("total cost [EUR/100km]", lambda r: (r.get("costs_eur_per_100km") or {}).get("total")),
        (
            "operational cost [EUR/100km]",
            lambda r: (r.get("costs_eur_per_100km") or {}).get("operational"),
        ),
        (
            "component cost [EUR/100km]",
            lambda r: (r.get("costs_eur_per_100km") or {}).get("component"),
        ),
        ("fuel [L/100km]", lambda r: r.get("fuel_l_per_100km")),
        ("electricity [kWh/100km]", lambda r: r.get("electricity_kwh_per_100km")),
        ("engine-on threshold", threshold_cell),
    ):
        rows.append([label] + [getter(r) for r in ok])
    quantities.clear()
    rows = [row for row in rows if any(v is not None for v in row[1:])]  # a row no job fills
    return TableData(
        "scenarios",
        "Optimal results per scenario (cf. the convex paper's Table II)",
        ["quantity"] + [r["name"] for r in ok],
        rows,
    )


def _gap(convex_op: Any, dp_op: Any) -> float | None:
    if convex_op is None or dp_op is None or abs(convex_op) < 1e-12:
        return None
    return (convex_op - dp_op) / convex_op


def method_comparison(records: list[dict[str, Any]]) -> TableData | None:
    """Convex against DP on the same design, one row per design: a ``convex+dp`` job (its
    ``dp_check``), or a convex and a DP job of a ``methods: [convex, dp]`` sweep with the same
    other parameters. None when no record has both. ``gap`` is (convex - DP) / convex of the
    operational cost: >= 0 up to the DP's grid error (the DP frees the convex's heuristic engine
    schedule and gears on the same model)."""
    rows: list[list[Any]] = []
    notes: list[str] = []
    for r in records:
        chk = r.get("dp_check")
        if r.get("method") != "convex+dp" or not isinstance(chk, dict):
            continue
        c_op = (r.get("costs_eur_per_100km") or {}).get("operational")
        d_op = (chk.get("costs_eur_per_100km") or {}).get("operational")
        rows.append(
            [
                r["name"],
                c_op,
                d_op,
                _gap(c_op, d_op),
                r.get("fuel_l_per_100km"),
                chk.get("fuel_l_per_100km"),
                chk.get("status"),
                "yes" if chk.get("flagged") else "no",
            ]
        )
        if chk.get("flagged"):
            notes.append(f"{r['name']}: {chk.get('flag', 'flagged')}")
    pairs: dict[str, dict[str, dict[str, Any]]] = {}
    for r in records:
        params = dict(r.get("params") or {})
        if params.pop("method", None) is None or r.get("method") not in ("convex", "dp"):
            continue
        key = json.dumps(params, sort_keys=True, default=str)
        pairs.setdefault(key, {})[r["method"]] = r
    for pair in pairs.values():
        if set(pair) != {"convex", "dp"}:
            continue
        c, d = pair["convex"], pair["dp"]
        c_op = (c.get("costs_eur_per_100km") or {}).get("operational") if record_ok(c) else None
        d_op = (d.get("costs_eur_per_100km") or {}).get("operational") if record_ok(d) else None
        gap = _gap(c_op, d_op)
        rows.append(
            [
                f"{c['name']} / {d['name']}",
                c_op,
                d_op,
                gap,
                c.get("fuel_l_per_100km"),
                d.get("fuel_l_per_100km"),
                d.get("status"),
                "yes" if gap is not None and gap < -5e-3 else "no",
            ]
        )
    if not rows:
        return None
    return TableData(
        "methods",
        "Convex against DP on the same design",
        [
            "job",
            "convex operational [EUR/100km]",
            "DP operational [EUR/100km]",
            "gap (convex - DP) / convex [-]",
            "convex fuel [L/100km]",
            "DP fuel [L/100km]",
            "DP status",
            "DP dearer by > 0.5 %",
        ],
        rows,
        notes,
    )


def _numeric_params(records: list[dict[str, Any]]) -> list[str]:
    paths: list[str] = []
    for r in records:
        for k, v in (r.get("params") or {}).items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k not in paths:
                paths.append(k)
    return [p for p in paths if len({(r.get("params") or {}).get(p) for r in records}) > 1]


def range_key(records: list[dict[str, Any]]) -> str | None:
    """The range field to plot cost against: ``aer_km`` where every record has one (the motor
    alone follows the cycle), else the paper's ``equivalent_aer_km`` (docs/results.md)."""
    if records and all(r.get("aer_km") is not None for r in records):
        return "aer_km"
    if any(r.get("equivalent_aer_km") is not None for r in records):
        return "equivalent_aer_km"
    return None


def x_value(rec: dict[str, Any], key: str) -> Any:
    """A swept value (``params[key]``) or a derived result field of the record (``aer_km``)."""
    params = rec.get("params") or {}
    return params[key] if key in params else rec.get(key)


def _scenario_constants(records: list[dict[str, Any]]) -> dict[str | None, set[str]]:
    """Per scenario, the parameters that do not change within it (its own overrides)."""
    out: dict[str | None, set[str]] = {}
    by: dict[str | None, list[dict[str, Any]]] = {}
    for r in records:
        by.setdefault(r.get("scenario"), []).append(r)
    for scen, recs in by.items():
        if scen is None:
            out[scen] = set()
            continue
        keys = set().union(*[set(r.get("params") or {}) for r in recs])
        out[scen] = {
            k for k in keys if len({repr((r.get("params") or {}).get(k)) for r in recs}) == 1
        }
    return out


def group_labels(records: list[dict[str, Any]], exclude: str | set[str]) -> list[str]:
    """One label per record: its scenario and the swept values other than ``exclude``."""
    excl = {exclude} if isinstance(exclude, str) else set(exclude)
    const = _scenario_constants(records)
    labels = []
    for r in records:
        scen = r.get("scenario")
        parts = [scen] if scen else []
        for k, v in (r.get("params") or {}).items():
            if k in excl or k in const.get(scen, set()):
                continue
            parts.append(
                f"{k.split('.')[-1]}={v:.10g}"
                if isinstance(v, float)
                else f"{k.split('.')[-1]}={v}"
            )
        labels.append(", ".join(parts) or "all")
    return labels


def swept_params(records: list[dict[str, Any]]) -> list[str]:
    """Numeric parameters worth a cost-versus table: within some group of jobs that agree on every
    other parameter, they take at least two values (a value set once per named scenario is not)."""
    out = []
    for path in _numeric_params(records):
        values: dict[str, set] = {}
        for r, label in zip(records, group_labels(records, path)):
            v = (r.get("params") or {}).get(path)
            if v is not None:
                values.setdefault(label, set()).add(v)
        if any(len(vals) > 1 for vals in values.values()):
            out.append(path)
    return out


def cost_versus(
    records: list[dict[str, Any]], x_key: str, *, group_by_exclude: str | None = None
) -> TableData:
    """Total cost against a swept value (or a derived field such as ``aer_km``), one column per
    group of the other swept values or scenario; each column's minimum marked '*'."""
    ok = [
        r
        for r in records
        if record_ok(r) and (r.get("costs_eur_per_100km") or {}).get("total") is not None
    ]
    ok = [r for r in ok if x_value(r, x_key) is not None]
    if group_by_exclude:  # a derived x (aer_km) only over the jobs that sweep what sets it
        ok = [r for r in ok if group_by_exclude in (r.get("params") or {})]
    labels = group_labels(ok, {x_key, group_by_exclude or x_key})
    groups: dict[str, dict[float, float]] = {}
    for r, label in zip(ok, labels):
        groups.setdefault(label, {})[float(x_value(r, x_key))] = r["costs_eur_per_100km"]["total"]
    xs = sorted({x for g in groups.values() for x in g})
    names = list(groups)
    minima = {g: min(groups[g].items(), key=lambda kv: kv[1])[0] for g in names if groups[g]}
    rows = []
    marks = []
    for i, x in enumerate(xs):
        row: list[Any] = [x]
        for j, g in enumerate(names):
            row.append(groups[g].get(x))
            if minima.get(g) == x:
                marks.append((i, j + 1))
        rows.append(row)
    notes = [
        f"minimum of '{g}': {groups[g][minima[g]]:.2f} EUR/100km at {x_key} = {minima[g]:.4g}"
        for g in minima
    ]
    return TableData(
        f"cost_vs_{x_key.split('.')[-1]}",
        f"Total cost [EUR/100km] against {x_key}; marked: the minimum of each column",
        [x_key] + names,
        rows,
        notes,
        marks,
    )


def _pareto_records(records: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], str]:
    ok = [r for r in records if record_ok(r) and r.get("costs_eur_per_100km")]
    weight = next((p for p in _numeric_params(ok) if "weight" in p), "")
    if weight:
        ok = [r for r in ok if weight in (r.get("params") or {})]
    return ok, weight


def pareto(records: list[dict[str, Any]]) -> TableData:
    """Component against operational cost; ``dominated`` (True/False) per group (the jobs that
    sweep the component-cost weight, grouped by their other values, e.g. alpha_p), with the
    tolerance of ``results.pareto.PARETO_REL_TOL``."""
    ok, weight = _pareto_records(records)
    groups: dict[str, list[dict[str, Any]]] = {}
    for r, label in zip(ok, group_labels(ok, weight) if weight else ["all"] * len(ok)):
        groups.setdefault(label, []).append(r)
    rows = []
    for label, recs in groups.items():
        pts = np.array(
            [
                [r["costs_eur_per_100km"]["component"], r["costs_eur_per_100km"]["operational"]]
                for r in recs
            ]
        )
        mask = pareto_mask(pts)
        for i in np.argsort(pts[:, 0]):
            rows.append(
                [
                    label,
                    recs[i]["name"],
                    float(pts[i, 0]),
                    float(pts[i, 1]),
                    recs[i]["costs_eur_per_100km"]["total"],
                    not bool(mask[i]),
                ]
            )
    return TableData(
        "pareto",
        "Pareto front: component against operational cost",
        [
            "group",
            "job",
            "component [EUR/100km]",
            "operational [EUR/100km]",
            "total [EUR/100km]",
            "dominated",
        ],
        rows,
    )


def _cost_weight(path: str) -> bool:
    """A swept component-cost weight (a Pareto study), not a cycle's weight (``cycles[i].weight``)."""
    return "weight" in path and not path.startswith("cycles")


def report_tables(records: list[dict[str, Any]]) -> list[TableData]:
    """Every table that fits the records: summary, per-scenario, cost-versus-parameter, Pareto."""
    tables = [summary(records)]
    failed = failures(records)
    if failed is not None:
        tables.append(failed)
    methods = method_comparison(records)
    if methods is not None:
        tables.append(methods)
    ok = [r for r in records if record_ok(r)]
    if ok and any(r.get("costs_eur_per_100km") for r in ok):
        tables.append(scenario_summary(records))
        swept = swept_params(ok)
        for path in swept:
            if not _cost_weight(path):
                tables.append(cost_versus(records, path))
                rk = range_key([r for r in ok if path in (r.get("params") or {})])
                if rk is not None and path.endswith("battery.scale"):
                    tables.append(cost_versus(records, rk, group_by_exclude=path))
        if any(_cost_weight(p) for p in swept):
            tables.append(pareto(records))
    tables += co2_fronts(records)  # a sweep over a CO2 price or cap
    tables += [t for t in (cycles_table(records), sensitivity_table(records)) if t is not None]
    saved = baseline_savings(records)
    if saved is not None:
        tables.append(saved)
    tailpipe = emissions_table(records)
    if tailpipe is not None:
        tables.append(tailpipe)
    return tables


#: the species of the cold-start DP's record (``emissions.catalyst``: docs/study-format.md)
_SPECIES = ("hc", "co", "nox")


def emissions_table(records: list[dict[str, Any]]) -> TableData | None:
    """The cold-start DP's pollutants per job: fuel, tailpipe and engine-out HC, CO and NOx
    [g/km] and the catalyst's light-off per species [s after the cycle's start]; None when no
    record has them (a study without ``emissions.catalyst``)."""
    ok = [r for r in records if record_ok(r) and "tailpipe_hc_g_per_km" in r]
    if not ok:
        return None
    columns = ["job", "fuel [L/100 km]"]
    columns += [f"tailpipe {k.upper()} [g/km]" for k in _SPECIES]
    columns += [f"engine-out {k.upper()} [g/km]" for k in _SPECIES]
    columns += [f"light-off {k.upper()} [s]" for k in _SPECIES]
    rows = []
    for r in ok:
        light = r.get("catalyst_light_off_s") or {}
        row: list[Any] = [r.get("name"), r.get("fuel_l_per_100km")]
        row += [r.get(f"tailpipe_{k}_g_per_km") for k in _SPECIES]
        row += [r.get(f"engine_out_{k}_g_per_km") for k in _SPECIES]
        row += [light.get(k) for k in _SPECIES]
        rows.append(row)
    notes = [
        "light-off: the first time the catalyst reaches the species' light-off temperature "
        "(50 % conversion); empty when it never does"
    ]
    return TableData("emissions", "Cold-start emissions (catalyst DP)", columns, rows, notes=notes)


#: the columns of ``baseline_savings``: key of ``saved_vs_baseline``, header
_SAVED_COLUMNS = (
    ("fuel_l_per_100km", "fuel saved [L/100 km]"),
    ("cost_eur_per_100km", "cost saved [EUR/100 km]"),
    ("co2_ttw_g_per_km", "CO2 TTW saved [g/km]"),
    ("co2_wtw_g_per_km", "CO2 WTW saved [g/km]"),
)


def baseline_savings(records: list[dict[str, Any]]) -> TableData | None:
    """What each job saves against its study's conventional baseline (``baseline``,
    ``saved_vs_baseline`` of the record: docs/study-format.md): the baseline's fuel and total
    cost, then per figure the saving, absolute and relative; None when no record has one."""
    ok = [r for r in records if record_ok(r) and isinstance(r.get("saved_vs_baseline"), dict)]
    if not ok:
        return None
    columns = ["job", "baseline fuel [L/100 km]", "baseline cost [EUR/100 km]"]
    for _, header in _SAVED_COLUMNS:
        columns += [header, header.split(" [")[0] + " [%]"]
    rows = []
    for r in ok:
        base = r.get("baseline") or {}
        saved = r["saved_vs_baseline"]
        row: list[Any] = [
            r.get("name"),
            base.get("fuel_l_per_100km"),
            (base.get("costs_eur_per_100km") or {}).get("total"),
        ]
        for key, _ in _SAVED_COLUMNS:
            fig = saved.get(key) or {}
            rel = fig.get("relative")
            row += [fig.get("absolute"), None if rel is None else 100.0 * rel]
        rows.append(row)
    files = sorted({str((r.get("baseline") or {}).get("file")) for r in ok})
    methods = sorted({str((r.get("baseline") or {}).get("method")) for r in ok})
    notes = [
        f"baseline: {', '.join(files)} (method {', '.join(methods)}), solved on each job's "
        "own cycle(s), performance run and prices; saved = baseline - this design"
    ]
    return TableData(
        "baseline", "Saved against the conventional baseline", columns, rows, notes=notes
    )


# ---- the cost-versus-CO2 front of a CO2 price or cap sweep (figure: report.co2) ----

#: the swept fields that trace a cost-versus-CO2 front
CO2_SWEEPS = ("prices.co2_eur_per_t", "emissions.co2_cap_g_per_km", "objective.co2_per_kg")


def co2_sweep_how(key: str) -> tuple[str, str]:
    """(unit of the swept value, how it traces the front) of a ``CO2_SWEEPS`` field."""
    if key.endswith("eur_per_t"):
        return "EUR/t", "weighting (a CO2 price)"
    if key.endswith("co2_per_kg"):
        return "1/kg", "weighting (a weighted-sum objective's CO2 weight)"
    return "g/km", "epsilon-constraint (a CO2 cap)"


def co2_sweeps(records: list[dict[str, Any]]) -> list[str]:
    """The CO2 price and/or cap the records sweep."""
    swept = swept_params([r for r in records if record_ok(r)])
    return [k for k in CO2_SWEEPS if k in swept]


def own_cost(rec: dict[str, Any]) -> float | None:
    """The job's cost without its CO2 price [EUR/100 km]."""
    total = (rec.get("costs_eur_per_100km") or {}).get("total")
    if total is None:
        return None
    return float(total) - float(rec.get("co2_cost_eur_per_100km") or 0.0)


def co2_of(rec: dict[str, Any]) -> float | None:
    """The job's CO2 on the basis its study counts [g/km]."""
    key = "co2_ttw_g_per_km" if rec.get("co2_basis") == "ttw" else "co2_wtw_g_per_km"
    v = rec.get(key)
    return None if v is None else float(v)


def _co2_points(records: list[dict[str, Any]], key: str) -> dict[str, list[dict[str, Any]]]:
    ok = [
        r
        for r in records
        if record_ok(r)
        and key in (r.get("params") or {})
        and own_cost(r) is not None
        and co2_of(r) is not None
    ]
    groups: dict[str, list[dict[str, Any]]] = {}
    for r, label in zip(ok, group_labels(ok, key)):
        groups.setdefault(label, []).append(r)
    return groups


def co2_fronts(records: list[dict[str, Any]]) -> list[TableData]:
    """One ``co2_front`` per CO2 price or cap the records sweep."""
    return [t for t in (co2_front(records, k) for k in co2_sweeps(records)) if t is not None]


def co2_front(records: list[dict[str, Any]], key: str) -> TableData | None:
    """Cost against CO2 over the jobs that sweep ``key`` (a CO2 price or cap), per group of the
    other swept values, sorted by CO2; ``dominated`` (True/False) with the tolerance of
    ``results.pareto.PARETO_REL_TOL``."""
    groups = _co2_points(records, key)
    if not groups:
        return None
    basis = {r.get("co2_basis", "wtw") for g in groups.values() for r in g}
    rows = []
    for label, recs in groups.items():
        pts = np.array([[co2_of(r), own_cost(r)] for r in recs], dtype=float)
        mask = pareto_mask(pts)
        for i in np.argsort(pts[:, 0], kind="stable"):
            r = recs[i]
            rows.append(
                [
                    label,
                    r["name"],
                    r["params"][key],
                    float(pts[i, 0]),
                    float(pts[i, 1]),
                    r.get("fuel_l_per_100km"),
                    r.get("electricity_kwh_per_100km"),
                    not bool(mask[i]),
                ]
            )
    unit, how = co2_sweep_how(key)
    b = "/".join(sorted(basis))
    return TableData(
        f"co2_front_{key.split('.')[-1]}",
        f"Cost against CO2 ({b}), by {how}",
        [
            "group",
            "job",
            f"{key.split('.')[-1]} [{unit}]",
            f"CO2 {b} [g/km]",
            "cost without CO2 price [EUR/100km]",
            "fuel [L/100km]",
            "electricity [kWh/100km]",
            "dominated",
        ],
        rows,
        notes=[
            "cost without CO2 price = total cost minus co2_cost_eur_per_100km; a dominated job "
            "is beaten on both by another of its group"
        ],
    )


#: the unit of a study field, by the end of its path (the sensitivity table's "per" column)
_FIELD_UNITS = (
    ("cost_eur_per_kwh", "EUR/kWh"),
    ("cost_eur_per_kw", "EUR/kW"),
    ("cost_eur_per_cell", "EUR/cell"),
    ("cost_fixed_eur", "EUR"),
    ("fuel_eur_per_l", "EUR/L"),
    ("electricity_eur_per_kwh", "EUR/kWh"),
    ("interest_rate", "1 (= 100 %)"),
    ("yearly_distance_km", "km/year"),
    ("lifetime_years", "year"),
    ("scale.min", "scale [-]"),
    ("scale.max", "scale [-]"),
)


def _objective_label(rec: dict[str, Any]) -> str:
    """A record's ``objective`` as text: its name, or its weights (``cost_per_eur=1,
    co2_per_kg=0.3``); ``cost`` for a record from before the field."""
    o = rec.get("objective", "cost")
    if isinstance(o, dict):
        return ", ".join(f"{k}={v:g}" for k, v in o.items() if v)
    return str(o)


def _objective_heading(records: list[dict[str, Any]]) -> str:
    """The shadow-price table's title: the change of the total cost [EUR/100km per unit]
    under ``objective: cost``; else of the objective the convex program minimised, by name
    and unit, in EUR-equivalent (``powertrain.objective.objective_prices``: the objective
    scaled so a litre of fuel costs its price)."""
    # a weighted sum of the cost alone is the cost objective (its record is the default's)
    labels = {"cost" if (lb := _objective_label(r)) == "cost_per_eur=1" else lb for r in records}
    if labels == {"cost"}:
        return "Shadow prices: change of the total cost per unit of each field [EUR/100km per unit]"
    units = {str(r.get("objective_unit", "EUR/100km")) for r in records}
    unit = units.pop() if len(units) == 1 else "its unit"
    if len(labels) > 1:
        what = f"each job's objective ({'; '.join(sorted(labels))}) [{unit}]"
    else:
        what = f"the objective {labels.pop()} [{unit}]"
    return (
        f"Shadow prices: change of {what} per unit of each field, in EUR-equivalent (the "
        "objective scaled so a litre of fuel costs its price) [EUR-eq/100km per unit]"
    )


def sensitivity_table(records: list[dict[str, Any]]) -> TableData | None:
    """Shadow prices (``sensitivities_eur_per_100km``): one row per study field, one column per
    job; fields that are 0 in every job (a bound that does not bind, a price of nothing used)
    are left out. None when no usable record has them."""
    ok = [r for r in records if record_ok(r) and r.get("sensitivities_eur_per_100km")]
    if not ok:
        return None
    keys: list[str] = []
    for r in ok:
        keys += [k for k in r["sensitivities_eur_per_100km"] if k not in keys]
    rows = []
    for k in keys:
        vals = [r["sensitivities_eur_per_100km"].get(k) for r in ok]
        if all(not v for v in vals):
            continue
        unit = next((u for end, u in _FIELD_UNITS if k.endswith(end)), "unit")
        rows.append([k, unit, *vals])
    return TableData(
        "sensitivities",
        _objective_heading(ok),
        ["field", "per", *[r["name"] for r in ok]],
        rows,
        notes=[
            "derivatives at each job's engine schedule and binding limits (docs/convex.md, "
            "'Shadow prices'); fields at 0 in every job are left out"
        ],
    )


def cycles_table(records: list[dict[str, Any]]) -> TableData | None:
    """Each cycle of the jobs with ``cycles:``: its weight and its own figures per 100 km."""
    rows = []
    for r in records:
        if not record_ok(r):
            continue
        for c in r.get("cycles") or []:
            soc = [v for k, v in c.items() if k.startswith("soc_range_used_")]
            rows.append(
                [
                    r["name"],
                    c.get("name"),
                    c.get("weight"),
                    c.get("fuel_l_per_100km"),
                    c.get("electricity_kwh_per_100km"),
                    c.get("operational_cost_eur_per_100km"),
                    "; ".join(f"{lo:.3f}-{hi:.3f}" for lo, hi in soc) if soc else None,
                ]
            )
    if not rows:
        return None
    return TableData(
        "cycles",
        "Per cycle of a design over several cycles (weights: shares of the yearly distance)",
        [
            "job",
            "cycle",
            "weight [-]",
            "fuel [L/100km]",
            "electricity [kWh/100km]",
            "operational cost [EUR/100km]",
            "SOC used [-]",
        ],
        rows,
    )


# ---- renderings -------------------------------------------------------------------------------


#: control characters (C0, DEL, C1): a name from a foreign results.json must not move the
#: cursor or recolour the terminal (ESC [31m)
_CONTROL = re.compile(r"[\x00-\x08\x0b-\x1f\x7f-\x9f]")


def _shown(text: str) -> str:
    """``text`` for a terminal: Rich markup escaped, control characters shown as ``?``."""
    return escape(_CONTROL.sub("?", text))


def to_rich(t: TableData) -> RichTable:
    """The table for a terminal. Every text is escaped: Rich reads ``[kW]`` as markup and
    would drop the units of the headers; control characters are shown as ``?``."""
    rt = RichTable(*[_shown(c) for c in t.columns], title=_shown(t.title))
    for i, row in enumerate(t.rows):
        rt.add_row(*[_shown(_marked(t, i, j, v)) for j, v in enumerate(row)])
    if t.notes:
        rt.caption = _shown("; ".join(t.notes))
    return rt


def _marked(t: TableData, i: int, j: int, v: Any) -> str:
    """A cell as text, with "*" when ``t.marks`` marks it."""
    text = _fmt(v)
    return f"{text}*" if (i, j) in t.marks else text


def summary_table(records: list[dict[str, Any]]) -> RichTable:
    return to_rich(summary(records))


def to_markdown(t: TableData) -> str:
    lines = [
        f"### {t.title}",
        "",
        "| " + " | ".join(t.columns) + " |",
        "|" + "---|" * len(t.columns),
    ]
    lines += [
        "| " + " | ".join(_marked(t, i, j, v) for j, v in enumerate(row)) + " |"
        for i, row in enumerate(t.rows)
    ]
    lines += [""] + [f"- {n}" for n in t.notes]
    return "\n".join(lines).rstrip() + "\n"


def to_csv(t: TableData) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(t.columns)
    for row in t.rows:
        w.writerow(["" if v is None else v for v in row])
    return buf.getvalue()


_LATEX = {
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
    "\\": r"\textbackslash{}",
    # not in the default (OT1) font's slots: "|" would print as a dash, "<" as an inverted "!"
    "|": r"\textbar{}",
    "<": r"\textless{}",
    ">": r"\textgreater{}",
}


def _tex(s: Any) -> str:
    return "".join(_LATEX.get(ch, ch) for ch in _fmt(s))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


def _numeric_column(t: TableData, j: int) -> bool:
    """Column ``j`` is a column of numbers: most of its filled cells are numbers (bools are
    not). Its few text cells (the scenario table's engine-on threshold row) are set as text
    inside the siunitx column."""
    vals = [row[j] for row in t.rows if row[j] is not None]
    n = sum(1 for v in vals if _is_number(v))
    return n > 0 and 2 * n >= len(vals)


#: a text cell longer than this [characters] makes its column a wrapped one (tabularx ``X``):
#: an ``l`` column of "motor 80 kW, egu 50 kW, battery 13.82 kWh nominal (8.29 usable)" is
#: wider than a column of a two-column page (3.5 in hold about 45 characters at 9 pt)
WRAP_ABOVE_CHARS = 24
#: the widths a table is fitted to [in]: one column and the text of a two-column page (IEEE:
#: 3.5 and 7.16 in), and the width of a character of 10 pt Computer Modern on average with
#: the space between two columns (2 x 6 pt) [in]; a table estimated wider than one column is
#: a ``table*``, one wider than the text (or with wrapped text) a ``tabularx`` of the text's
#: width in small type with the headers broken into lines
COLUMN_IN = 3.5
TEXT_IN = 7.16
_CHAR_IN = 0.075
_COLSEP_IN = 12 / 72.27
#: the longest line of a header broken into lines [characters]
HEADER_LINE_CHARS = 12
#: a wrapped column, ragged right (``array``'s >{...}, loaded by tabularx)
_WRAPPED = r">{\raggedright\arraybackslash}X"


def _stacked(lines: list[str], align: str = "b", col: str = "c") -> str:
    """LaTeX lines as a one-column tabular (a header over several lines, a text cell among
    numbers): each line braced, as a line that starts with [ would be read as \\'s optional
    argument. ``align``: ``b`` (a header, on the header row's bottom) or ``t`` (a cell, its
    first line on the row's)."""
    if len(lines) < 2:
        return "".join(lines)
    body = r"\\".join("{" + ln + "}" for ln in lines)
    # braced: the inner tabular's \\ stays inside one cell for whoever splits the rows
    return rf"{{\begin{{tabular}}[{align}]{{@{{}}{col}@{{}}}}{body}\end{{tabular}}}}"


def _header_lines(text: str) -> list[str]:
    """A header in lines of at most ``HEADER_LINE_CHARS`` (a word longer stays whole), the
    unit in brackets on a line of its own."""
    import textwrap

    name, bracket, unit = text.partition(" [")
    lines = textwrap.wrap(
        name, HEADER_LINE_CHARS, break_long_words=False, break_on_hyphens=False
    ) or [name]
    return lines + ([f"[{unit}"] if bracket else [])


def _comma_lines(v: Any) -> list[str]:
    """A text cell in lines at its ", " (each comma kept): "5 kW," "best of 1"."""
    parts = _fmt(v).split(", ")
    return [p + ("," if i < len(parts) - 1 else "") for i, p in enumerate(parts)]


def _breakable(v: Any) -> str:
    """A cell of a wrapped column: a word longer than a header line (a field path,
    ``components.battery.cost_eur_per_kwh``) may break after its dots and underscores."""
    out = []
    for word in _fmt(v).split(" "):
        tex = _tex(word)
        if len(word) > HEADER_LINE_CHARS:
            tex = tex.replace(".", r".\allowbreak{}").replace(r"\_", r"\_\allowbreak{}")
        out.append(tex)
    return " ".join(out)


def latex_columns(t: TableData) -> list[str]:
    """Each column's kind in ``to_latex``: ``S`` (siunitx, numbers aligned on the decimal
    point), ``X`` (text wrapped, for long text such as the sizes) or ``l`` (short text)."""
    kinds = []
    for j in range(len(t.columns)):
        if _numeric_column(t, j):
            kinds.append("S")
        elif any(len(_fmt(row[j])) > WRAP_ABOVE_CHARS for row in t.rows):
            kinds.append("X")
        else:
            kinds.append("l")
    return kinds


def _width_in(t: TableData, kinds: list[str], *, small: bool) -> float:
    """The table's estimated width [in]: each column as wide as its longest cell or header, a
    wrapped column as narrow as ``HEADER_LINE_CHARS``; ``small``: in 8 pt type with 2 pt
    between the columns, headers and text cells among numbers broken into lines."""
    total = 0.0
    char, sep = (0.8 * _CHAR_IN, 4 / 72.27) if small else (_CHAR_IN, _COLSEP_IN)
    for j, c in enumerate(t.columns):
        head = max(map(len, _header_lines(c))) if small else len(c)
        parts = [p for r in t.rows for p in (_comma_lines(r[j]) if small else [_fmt(r[j])])]
        cells = max(map(len, parts), default=0)
        if kinds[j] == "X":
            head = cells = HEADER_LINE_CHARS
        total += max(head, cells) * char + sep
    return total


def to_latex(t: TableData) -> str:
    """A booktabs table: number columns siunitx ``S`` columns (aligned on the decimal point;
    a text cell among the numbers braced), short text columns left-aligned, long text (the
    sizes, the per-scenario quantities) in wrapped ``X`` columns of a ``tabularx``; marked
    cells bold, ``\\label{tab:<key>}``. Fitted to a two-column page: a ``table`` of the
    column's width where it fits one (``COLUMN_IN``), else a ``table*`` across the text; a
    table with wrapped text or wider than the text is a ``tabularx`` of that width in small
    type, its number headers broken into lines. Needs ``\\usepackage{booktabs,siunitx,
    tabularx}`` and ``\\sisetup{detect-weight, mode=text}`` (bold numbers)."""
    kinds = latex_columns(t)
    wrapped = "X" in kinds
    small = wrapped or _width_in(t, kinds, small=False) > TEXT_IN
    wide = _width_in(t, kinds, small=small) > COLUMN_IN
    env = "table*" if wide else "table"
    if small:  # text wider than a header's line: in lines at ", " (the engine-on threshold)
        for j, k in enumerate(kinds):  # or wrapped
            parts = [p for r in t.rows for p in _fmt(r[j]).split(", ")]
            if k == "l" and max(map(len, parts), default=0) > HEADER_LINE_CHARS:
                kinds[j] = "X"
            elif k == "l":
                kinds[j] = "L"
        wrapped = "X" in kinds
    spec = "".join({"X": _WRAPPED, "L": "l"}.get(k, k) for k in kinds)
    caption = re.sub(r"\s*\(cf\. [^)]*\)", "", t.title)

    def cell(i: int, j: int, v: Any) -> str:
        if kinds[j] == "X":
            return _breakable(v)
        if kinds[j] == "L":
            return _stacked([_tex(p) for p in _comma_lines(v)], "t", "l")
        if kinds[j] != "S":
            return _tex(v)
        if v is None:
            return "{--}"
        if not _is_number(v):
            text = [_tex(p) for p in _comma_lines(v)] if small else [_tex(v)]
            return "{" + _stacked(text, "t") + "}"
        num = _fmt(v)
        return rf"\bfseries {num}" if (i, j) in t.marks else num

    def head(j: int, c: str) -> str:
        lines = [_tex(ln) for ln in _header_lines(c)]
        if small and lines[-1].startswith("["):  # the unit in smaller type: the numbers'
            lines[-1] = r"\scriptsize " + lines[-1]  # columns are as wide as their headers
        text = _stacked(lines, "b", "c" if kinds[j] == "S" else "l") if small else _tex(c)
        return "{" + text + "}" if kinds[j] == "S" else text

    if wrapped:
        width = r"\textwidth" if wide else r"\columnwidth"
        begin, end = rf"\begin{{tabularx}}{{{width}}}{{{spec}}}", r"\end{tabularx}"
    else:
        begin, end = rf"\begin{{tabular}}{{{spec}}}", r"\end{tabular}"
    lines = [
        "% needs \\usepackage{booktabs,siunitx,tabularx}, \\sisetup{detect-weight, mode=text}",
        rf"\begin{{{env}}}[ht]",
        r"\centering",
    ]
    if small:
        lines += [r"\footnotesize", r"\setlength{\tabcolsep}{2pt}"]
    lines += [
        rf"\caption{{{_tex(caption)}}}",
        rf"\label{{tab:{t.key}}}",
        begin,
        r"\toprule",
        " & ".join(head(j, c) for j, c in enumerate(t.columns)) + r" \\",
        r"\midrule",
    ]
    lines += [
        " & ".join(cell(i, j, v) for j, v in enumerate(row)) + r" \\"
        for i, row in enumerate(t.rows)
    ]
    lines += [r"\bottomrule", end]
    if t.notes:
        lines += [
            r"\par\smallskip{\raggedright\footnotesize " + _tex("; ".join(t.notes)) + r"\par}"
        ]
    lines += [rf"\end{{{env}}}"]
    return "\n".join(lines) + "\n"


def to_json(t: TableData) -> dict[str, Any]:
    """Cells as they are: numbers stay numbers, flags booleans, absent values null; ``marks``
    lists the [row, column] of marked cells (each column's minimum)."""
    return {
        "key": t.key,
        "title": t.title,
        "columns": t.columns,
        "rows": t.rows,
        "notes": t.notes,
        "marks": [list(m) for m in t.marks],
    }


def render(tables: list[TableData], fmt: str) -> str:
    if fmt == "md":
        return "\n".join(to_markdown(t) for t in tables)
    if fmt == "csv":
        return "\n".join(f"# {t.title}\n{to_csv(t)}" for t in tables)
    if fmt == "latex":
        return "\n".join(to_latex(t) for t in tables)
    if fmt == "json":
        return json.dumps([to_json(t) for t in tables], indent=2, default=str) + "\n"
    raise ValueError(fmt)
