"""``hevstudy compare OUT_A OUT_B``: the main figures of two runs, job by job."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from hevstudy.cli.cmd_report import foreign_records, load_records
from hevstudy.cli.output import JsonOption, console, print_json
from hevstudy.report.compare import compare, comparison_table
from hevstudy.report.tables import to_rich


def compare_runs(
    out_a: Annotated[Path, typer.Argument(help="Output folder A of `hevstudy run`.")],
    out_b: Annotated[Path, typer.Argument(help="Output folder B.")],
    all_figures: Annotated[
        bool, typer.Option("--all", help="Every figure, also those that are equal.")
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Match the jobs of two runs (by id, else by name) and show how their figures differ:
    status, costs, fuel, electricity, sizes (B - A, and relative to A)."""
    _, a = load_records(out_a)
    _, b = load_records(out_b)
    with foreign_records(out_a, out_b):
        c = compare(a, b)
        rows = c.rows(all_figures=all_figures)
        table_ = comparison_table(c, str(out_a), str(out_b), all_figures=all_figures)
    if as_json:
        print_json(
            {
                "a": str(out_a),
                "b": str(out_b),
                "matched": [
                    {"a_id": ra["id"], "b_id": rb["id"], "name": rb.get("name"), "by": how}
                    for ra, rb, how in c.pairs
                ],
                "only_a": c.only_a,
                "only_b": c.only_b,
                "differences": rows,
            }
        )
        return
    console.print(to_rich(table_))
