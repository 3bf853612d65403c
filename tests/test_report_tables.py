"""Report tables for a paper (issue 14): LaTeX with booktabs and decimal-aligned numbers, JSON
whose numbers stay numbers. Records are hand-made, the figures in them arbitrary."""

from __future__ import annotations

import json

from hevstudy.report.tables import cost_versus, pareto, render, to_json, to_latex, to_markdown


def _rec(name, comp, op, **params):
    return {
        "id": name,
        "name": name,
        "method": "convex",
        "status": "optimal",
        "params": params,
        "costs_eur_per_100km": {"component": comp, "operational": op, "total": comp + op},
    }


RECS = [
    _rec("w1", 1.0, 5.0, **{"prices.component_cost_weight": 1.0}),
    _rec("w2", 2.0, 3.0, **{"prices.component_cost_weight": 2.0}),
    _rec("w3", 3.0, 4.0, **{"prices.component_cost_weight": 3.0}),
]


def test_latex_is_booktabs_with_aligned_numbers_and_a_label():
    tex = to_latex(pareto(RECS))
    lines = tex.splitlines()
    # group, job: text, left; the three costs: siunitx S; dominated (yes/no): text
    assert r"\begin{tabular}{llSSSl}" in lines
    assert r"\toprule" in lines and r"\midrule" in lines and r"\bottomrule" in lines
    assert r"\hline" not in tex
    assert r"\label{tab:pareto}" in lines
    header = lines[lines.index(r"\toprule") + 1]
    assert header.startswith(r"group & job & {component [EUR/100km]} & ")  # S headers braced
    # (3, 4) is dominated by (2, 3): w3's row says so in words
    assert r"all & w3 & 3.00 & 4.00 & 7.00 & yes \\" in lines
    assert "docs/" not in tex


def test_latex_marks_minimum_bold_and_keeps_absent_cells_out_of_the_number_parser():
    recs = [
        _rec("a", 1.0, 4.0, **{"components.battery.scale": 1.0, "prices.interest_rate": 0.05}),
        _rec("b", 1.0, 2.0, **{"components.battery.scale": 2.0, "prices.interest_rate": 0.05}),
        _rec("c", 1.0, 6.0, **{"components.battery.scale": 1.0, "prices.interest_rate": 0.06}),
    ]
    t = cost_versus(recs, "components.battery.scale")
    tex = to_latex(t)
    assert r"\begin{tabular}{SSS}" in tex
    assert r"2.00 & \bfseries 3.00 & {--} \\" in tex  # scale 2: only the 0.05 group has it
    assert r"1.00 & 5.00 & \bfseries 7.00 \\" in tex
    assert "3.00*" in to_markdown(t)


def test_json_numbers_stay_numbers():
    recs = [_rec(f"s{s}", 1.0, 5.0 - s, **{"components.battery.scale": float(s)}) for s in (1, 2)]
    tables = json.loads(
        render([cost_versus(recs, "components.battery.scale"), pareto(RECS)], "json")
    )
    cv, pf = tables
    assert cv["rows"] == [[1.0, 5.0], [2.0, 4.0]] and cv["marks"] == [[1, 1]]
    assert [row[-1] for row in pf["rows"]] == [False, False, True]  # its own boolean column
    assert all(isinstance(v, float) for row in pf["rows"] for v in row[2:5])
    assert to_json(pareto(RECS))["columns"][-1] == "dominated"
