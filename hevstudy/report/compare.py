"""Two runs side by side (``hevstudy compare``): jobs matched by id, else by name, and the
differences of their main figures."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hevstudy.report.tables import TableData, status_cell

#: the main figures of a record: (label with unit, getter)
_FIGURES: list[tuple[str, Any]] = [
    ("total cost [EUR/100km]", lambda r: (r.get("costs_eur_per_100km") or {}).get("total")),
    (
        "operational cost [EUR/100km]",
        lambda r: (r.get("costs_eur_per_100km") or {}).get("operational"),
    ),
    ("component cost [EUR/100km]", lambda r: (r.get("costs_eur_per_100km") or {}).get("component")),
    ("fuel [L/100km]", lambda r: r.get("fuel_l_per_100km")),
    ("electricity [kWh/100km]", lambda r: r.get("electricity_kwh_per_100km")),
    ("fuel [g]", lambda r: r.get("fuel_g")),
    ("final SOC [-]", lambda r: r.get("final_soc")),
]
_SIZES = (("energy_kwh", "nominal energy [kWh]"), ("power_kw", "power [kW]"))


def figures(rec: dict[str, Any]) -> dict[str, Any]:
    """The main figures of a record by label (unit in the label); absent ones left out."""
    out: dict[str, Any] = {"status": status_cell(rec)}
    for label, get in _FIGURES:
        v = get(rec)
        if v is not None:
            out[label] = v
    for name, size in (rec.get("sizes") or {}).items():
        for key, label in _SIZES:
            if size.get(key) is not None:
                out[f"{name} {label}"] = size[key]
    return out


@dataclass
class Comparison:
    """Matched jobs (``pairs``: (A record, B record, matched by "id" or "name")) and the jobs
    of each run without a partner."""

    pairs: list[tuple[dict[str, Any], dict[str, Any], str]]
    only_a: list[str] = field(default_factory=list)
    only_b: list[str] = field(default_factory=list)

    def rows(self, *, all_figures: bool = False) -> list[dict[str, Any]]:
        """One row per job and figure: job, matched_by, quantity, a, b, difference (b - a),
        relative (b - a) / |a|; only the figures that differ unless ``all_figures``."""
        out = []
        for a, b, how in self.pairs:
            fa, fb = figures(a), figures(b)
            for q in [*fa, *(k for k in fb if k not in fa)]:
                va, vb = fa.get(q), fb.get(q)
                num = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (va, vb))
                diff = vb - va if num else None  # type: ignore[operator]
                rel = diff / abs(va) if num and va else None
                if not all_figures and (va == vb):
                    continue
                out.append(
                    {
                        "job": str(b.get("name")),
                        "matched_by": how,
                        "quantity": q,
                        "a": va,
                        "b": vb,
                        "difference": diff,
                        "relative": rel,
                    }
                )
        return out


def compare(a: list[dict[str, Any]], b: list[dict[str, Any]]) -> Comparison:
    """Match B's jobs to A's: by id (the same content), else by name (the same label; the input
    changed). Each job is matched at most once."""
    by_id = {r["id"]: r for r in a}
    by_name = {r.get("name"): r for r in a}
    used: set[str] = set()
    pairs = []
    unmatched_b = []
    for rb in b:
        ra = by_id.get(rb["id"])
        how = "id"
        if ra is None or ra["id"] in used:
            ra, how = by_name.get(rb.get("name")), "name"
        if ra is None or ra["id"] in used:
            unmatched_b.append(str(rb.get("name")))
            continue
        used.add(ra["id"])
        pairs.append((ra, rb, how))
    only_a = [str(r.get("name")) for r in a if r["id"] not in used]
    return Comparison(pairs, only_a, unmatched_b)


def comparison_table(
    c: Comparison, label_a: str, label_b: str, *, all_figures: bool = False
) -> TableData:
    """The figures that differ between the matched jobs (every figure with ``all_figures``),
    with notes on what matched."""
    rows = [
        [r["job"], r["quantity"], r["a"], r["b"], r["difference"], r["relative"]]
        for r in c.rows(all_figures=all_figures)
    ]
    same = sum(1 for a, b, _ in c.pairs if figures(a) == figures(b))
    notes = [
        f"{len(c.pairs)} job(s) matched ({sum(1 for p in c.pairs if p[2] == 'name')} by name, "
        f"the rest by id); {same} identical in every figure"
    ]
    if c.only_a:
        notes.append(
            f"only in A: {', '.join(c.only_a[:10])}" + (" ..." if len(c.only_a) > 10 else "")
        )
    if c.only_b:
        notes.append(
            f"only in B: {', '.join(c.only_b[:10])}" + (" ..." if len(c.only_b) > 10 else "")
        )
    return TableData(
        "compare",
        f"A = {label_a} against B = {label_b}",
        ["job", "quantity", "A", "B", "B - A", "(B - A) / |A| [-]"],
        rows,
        notes,
    )
