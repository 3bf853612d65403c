"""Pareto dominance on hand-made points."""

from __future__ import annotations

import numpy as np

from hevstudy.report.tables import cost_versus, pareto
from hevstudy.results.pareto import pareto_mask


def test_pareto_mask_by_hand():
    # (component, operational): (1,5) (2,3) (3,3) (4,1) (2,6) (5,5)
    # (3,3) is dominated by (2,3); (2,6) by (1,5)? no: 2>1 and 6>5 -> yes; (5,5) by (2,3).
    pts = np.array([[1, 5], [2, 3], [3, 3], [4, 1], [2, 6], [5, 5]], float)
    assert pareto_mask(pts).tolist() == [True, True, False, True, False, False]


def test_duplicates_and_single_point():
    assert pareto_mask(np.array([[1.0, 1.0], [1.0, 1.0]])).tolist() == [True, True]
    assert pareto_mask(np.array([[3.0, 4.0]])).tolist() == [True]


def _rec(name, comp, op, **params):
    return {
        "id": name,
        "name": name,
        "method": "convex",
        "status": "optimal",
        "params": params,
        "costs_eur_per_100km": {"component": comp, "operational": op, "total": comp + op},
    }


def test_pareto_table_marks_dominated_per_group():
    recs = [
        _rec("a", 1, 5, **{"prices.component_cost_weight": 1.0, "performance.alpha_p": 1}),
        _rec("b", 2, 3, **{"prices.component_cost_weight": 2.0, "performance.alpha_p": 1}),
        _rec("c", 3, 4, **{"prices.component_cost_weight": 3.0, "performance.alpha_p": 1}),
        _rec("d", 9, 9, **{"prices.component_cost_weight": 1.0, "performance.alpha_p": 2}),
    ]
    t = pareto(recs)
    marks = {row[1]: row[-1] for row in t.rows}
    assert marks == {"a": False, "b": False, "c": True, "d": False}  # d alone in its alpha_p group


def test_cost_versus_marks_minimum():
    recs = [
        _rec(f"e{e}", e, 10 - e if e < 4 else e, **{"components.battery.scale": float(e)})
        for e in (1, 2, 3, 4)
    ]
    # totals: 10, 10, 10, 8 -> minimum at 4
    t = cost_versus(recs, "components.battery.scale")
    assert t.rows[-1][1] == 8 and t.marks == [(3, 1)]  # numbers stay numbers; the mark aside
    assert "at components.battery.scale = 4" in t.notes[0]


def test_terminal_tables_keep_their_bracketed_units():
    # Rich reads "[kW]" as markup and drops it unless escaped (issue 14)
    import io

    from rich.console import Console

    from hevstudy.report.tables import summary_table

    rec = {
        "id": "a",
        "name": "job [1]",
        "method": "convex",
        "status": "optimal",
        "costs_eur_per_100km": {"operational": 1.0, "component": 2.0, "total": 3.0},
        "fuel_l_per_100km": 4.0,
        "sizes": {},
    }
    buf = io.StringIO()
    Console(file=buf, width=400).print(summary_table([rec]))
    text = buf.getvalue()
    assert "[EUR/100km]" in text and "[L/100km]" in text and "job [1]" in text


def test_dominance_has_a_tolerance():
    # the case of issue 14: (component, operational) 2e-5 EUR/100km apart on ~7 EUR/100km
    # (3e-6 relative) is a tie at the default 1e-4; exact dominance still available
    pts = np.array([[2.0, 7.0], [2.0, 7.00002], [1.0, 9.0]])
    assert pareto_mask(pts).tolist() == [True, True, True]
    assert pareto_mask(pts, rel_tol=0.0).tolist() == [True, False, True]
    # a real difference: 1e-3 of the largest operational cost (9) is 9e-3 > 9e-4
    pts = np.array([[2.0, 7.0], [2.0, 7.009], [1.0, 9.0]])
    assert pareto_mask(pts).tolist() == [True, False, True]
