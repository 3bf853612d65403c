"""The figures, tables, ``compare`` and documentation a reviewer sent back (issue 26, item 5).

Each study is series_min (tests/data/studies/series_min.yaml) solved by the real CLI in this
process, once per module; the figures are the report layer's own
Figure objects (``soc_figure``, ``power_figure``, ``convex_vs_dp_figure``, ``map_figure``)
built from what ``hevstudy plot`` reads (the trajectory CSV, the store's study), so the
assertions look at titles, labels, lines and axis limits instead of pixels.
"""

from __future__ import annotations

import copy
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.planner.maps import output_maps
from hevstudy.report.compare import REL_TOL, compare
from hevstudy.report.maps import job_trajectories, map_figure, map_key
from hevstudy.report.plots import (
    TrajectoryView,
    convex_vs_dp_figure,
    mission_marks,
    paper_style,
    power_figure,
    read_trajectory,
    signal_label,
    soc_figure,
)
from hevstudy.report.tables import (
    TableData,
    latex_columns,
    report_tables,
    scenario_summary,
    to_latex,
)
from tests.conftest import copy_results

ROOT = Path(__file__).resolve().parent.parent
MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
CYCLES = ROOT / "tests" / "data" / "studies" / "series_cycles_min.yaml"

#: series_min with a performance requirement: 0-160 km/h on the curve below (numbers assumed,
#: for the test), appended to NEDC after its end; the motor at 120 kW because 160 km/h needs
#: 94.9 kW at the wheels (measured: series_min's 80 kW motor makes the run infeasible), and a
#: 2 h stop at 190 s (NEDC stands still from 188 to 195 s) for the stop label
PERFORMANCE = {
    "accel_speed_kmh": [0, 50, 100, 160],
    "accel_mps2": [3.0, 2.5, 1.5, 0.8],
    "alpha_p": 1.0,
    "top_speed_kmh": 160,
}
#: a motor map measured to 3000 rpm only (numbers assumed), the machine good to 12000 rpm:
#: the fitted model exists up to 12000 rpm, the data do not
LOW_SPEED_MAP = {
    "kind": "efficiency_map",
    "speed_rpm": [1000.0, 2000.0, 3000.0],
    "torque_nm": [20.0, 100.0, 200.0, 300.0],
    "efficiency": [
        [0.78, 0.85, 0.86, 0.84],
        [0.84, 0.90, 0.91, 0.89],
        [0.88, 0.94, 0.95, 0.93],
    ],
}


def _write(tmp: Path, name: str, edit) -> Path:
    d = copy.deepcopy(yaml.safe_load(MIN.read_text()))
    edit(d)
    p = tmp / name
    p.write_text(yaml.safe_dump(d))
    return p


def _run(study: Path, out: Path, *sets: str) -> Path:
    """``hevstudy run`` in this process (the module's fixtures: a fresh interpreter each cost
    about 2 s of imports on the loaded machine)."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    args = ["run", str(study), "--out", str(out), "-q", *[a for s in sets for a in ("--set", s)]]
    assert guarded(app, args) == 0
    return out


def _records(out: Path) -> list[dict]:
    return json.loads((out / "results.json").read_text())["jobs"]


@pytest.fixture(scope="module")
def perf_out(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("perf")

    def edit(d):
        d["performance"] = PERFORMANCE
        d["components"]["motor"]["max_power_kw"] = 120
        d["cycle"]["parking"] = [{"at_s": 190, "duration_s": 7200, "charging": False, "dt_s": 600}]

    return _run(_write(tmp, "perf.yaml", edit), tmp / "out")


@pytest.fixture(scope="module")
def convex_out(series_min_solved, tmp_path_factory) -> Path:
    """``_run(MIN, ...)``: the session's run of MIN (tests/conftest.py), copied for this module."""
    return copy_results(series_min_solved, tmp_path_factory.mktemp("convex"))


@pytest.fixture(scope="module")
def convex_dp_out(series_min_convex_dp_solved, tmp_path_factory) -> Path:
    """``_run(MIN, ..., "method=convex+dp")``: the session's (tests/conftest.py), copied (a test
    plots into it)."""
    return copy_results(series_min_convex_dp_solved, tmp_path_factory.mktemp("convexdp"))


def _view(out: Path) -> tuple[TrajectoryView, dict]:
    rec = _records(out)[0]
    ((cycle, rel),) = job_trajectories(rec)
    marks = mission_marks(out, [rec])
    return TrajectoryView.of(
        read_trajectory(out / rel), marks.get(map_key(rec["id"], cycle)), rec["name"]
    ), rec


# ---- SOC -------------------------------------------------------------------------------------


def test_soc_figure_names_job_and_cycle_and_draws_the_soc_window(perf_out):
    view, rec = _view(perf_out)
    with paper_style() as plt:
        fig = soc_figure(plt, view, ["soc_battery"])
        ax = fig.axes[0]
        title = ax.get_title(loc="left")
        # the job's name and the mission cycle's (NEDC with the appended run)
        assert f"job {rec['name']}" in title and "cycle NEDC + performance" in title
        # series_min's battery window: soc_min 0.2, soc_max 0.8, as horizontal lines
        flat = {
            round(float(ln.get_ydata()[0]), 9)
            for ln in ax.get_lines()
            if len(set(np.asarray(ln.get_ydata(), float))) == 1 and ln.get_linestyle() == "--"
        }
        assert {0.2, 0.8} <= flat
        texts = [t.get_text() for t in ax.texts]
        assert "battery soc_min 0.2" in texts and "battery soc_max 0.8" in texts
        lo, hi = ax.get_ylim()
        assert lo < 0.2 and hi > 0.8  # the window is inside the axes
        labels = ax.get_legend_handles_labels()[1]
        assert "battery SOC window 0.2-0.8" in labels
        assert "appended performance run" in labels
        plt.close(fig)


def test_the_performance_run_is_shaded_where_it_is(perf_out):
    """The shaded span starts where the cycle's meta says the run starts (NEDC's last sample
    is at 1179 s, cycles/nedc.csv, and the 2 h stop adds 7200 s), on the compressed axis: the
    stop (the 2 h and NEDC's own standstill around 190 s) is drawn 60 s long
    (``plots.COMPRESS_STANDSTILL_S``), so the run starts that much less earlier."""
    view, _ = _view(perf_out)
    assert view.mission is not None and view.mission.performance_s is not None
    start_s = view.mission.performance_s[0]
    assert start_s == pytest.approx(1179.0 + 7200.0)
    with paper_style() as plt:
        fig = soc_figure(plt, view, ["soc_battery"])
        ax = fig.axes[0]
        spans = [p for p in ax.patches if p.get_label() == "appended performance run"]
        assert len(spans) == 1
        x0 = spans[0].get_x()
        ((_, span),) = view.gaps
        assert 7200.0 <= span <= 7200.0 + 20.0  # the parking and NEDC's 188-195 s standstill
        assert x0 == pytest.approx(start_s - (span - 60.0), abs=1e-6)
        assert ax.get_xlim()[1] >= x0 + spans[0].get_width() - 1e-9
        plt.close(fig)


def test_stop_and_performance_labels_sit_above_the_data(perf_out):
    """'stopped 2.0 h' and the performance run's name are annotations placed at the top of the
    axes and offset upwards: outside the data area, so never over a curve."""
    view, _ = _view(perf_out)
    with paper_style() as plt:
        fig = soc_figure(plt, view, ["soc_battery"])
        ax = fig.axes[0]
        fig.canvas.draw()
        top = ax.get_window_extent().y1
        names = {t.get_text(): t for t in ax.texts}
        assert "stopped 2.0 h" in names
        assert "performance run 0-160 km/h at alpha_p 1" in names
        for text in ("stopped 2.0 h", "performance run 0-160 km/h at alpha_p 1"):
            assert names[text].get_window_extent().y0 >= top, text
        plt.close(fig)


# ---- power -----------------------------------------------------------------------------------


def test_power_figure_panels_styles_and_legend_outside(perf_out):
    view, _ = _view(perf_out)
    cols = [
        c
        for c in view.tr
        if c.startswith("P_")
        and c
        in (
            "P_wheel_demand_kw",
            "P_engine_elec_kw",
            "P_motor_mech_kw",
            "P_motor_elec_kw",
            "P_battery_terminal_kw",
            "P_battery_grid_kw",
        )
    ]
    assert len(cols) == 6  # the six traces that were overlaid in one axes
    with paper_style() as plt:
        fig = power_figure(plt, view, cols)
        axes = fig.axes
        assert [a.get_ylabel() for a in axes] == ["mechanical power [kW]", "electrical power [kW]"]
        styles = []
        for ax in axes:
            lines = [ln for ln in ax.get_lines() if ln.get_label().endswith("[kW]")]
            styles += [(ln.get_color(), ln.get_linestyle()) for ln in lines]
            fig.canvas.draw()
            leg = ax.get_legend()
            assert leg is not None
            assert leg.get_window_extent().x0 >= ax.get_window_extent().x1  # right of the data
        assert len(styles) == 6 and len(set(styles)) == 6  # no two traces alike
        assert "power flows: job tiny-series" in axes[0].get_title(loc="left")
        plt.close(fig)


def test_power_scale_is_the_drive_cycles_not_the_performance_runs(perf_out):
    """Each panel's y limits hold every drive-cycle row of its signals and stop short of the
    performance run's extremes (about -94..95 kW at the wheels, measured), which the legend
    names as clipped."""
    view, _ = _view(perf_out)
    t = view.tr["time_s"]
    start_s = view.mission.performance_s[0]
    cols = [
        "P_wheel_demand_kw",
        "P_motor_mech_kw",
        "P_engine_elec_kw",
        "P_motor_elec_kw",
        "P_battery_terminal_kw",
        "P_battery_grid_kw",
    ]
    with paper_style() as plt:
        fig = power_figure(plt, view, cols)
        for ax in fig.axes:
            sig = {ln.get_label() for ln in ax.get_lines() if ln.get_label().endswith("[kW]")}
            data = [c for c in cols if signal_label(c) in sig]
            assert len(data) == len(sig)
            drive = np.concatenate([view.tr[c][: t.size][t < start_s - 1e-9] for c in data])
            every = np.concatenate([view.tr[c] for c in data])
            lo, hi = ax.get_ylim()
            assert lo <= drive.min() and hi >= drive.max()
            assert lo > every.min() or hi < every.max()  # the run is clipped
            # no more than 5 % padding of the cycle's range each side (plots._cycle_limits)
            span = drive.max() - min(drive.min(), 0.0)
            assert hi - drive.max() <= 0.051 * span + 1e-9
            labels = [t.get_text() for t in ax.get_legend().get_texts()]
            assert any(lb.startswith("appended performance run\n(clipped: ") for lb in labels)
        plt.close(fig)


# ---- motor map -------------------------------------------------------------------------------


def test_motor_map_contours_only_over_the_users_data(tmp_path):
    def edit(d):
        m = d["components"]["motor"]
        m["loss"] = LOW_SPEED_MAP
        m["limits"] = {"speed_rpm": [0.0, 12000.0], "max_torque_nm": [300.0, 300.0]}
        m["max_speed_rpm"] = 12000.0
        d["cycle"]["standstill_max_dt_s"] = 0

    out = _run(_write(tmp_path, "low.yaml", edit), tmp_path / "out")
    recs = _records(out)
    maps, notes = output_maps(out, recs, read_trajectory)
    assert not notes
    (motor,) = [m for m in maps[recs[0]["id"]] if m.role == "motor"]
    best = max(max(row) for row in LOW_SPEED_MAP["efficiency"])  # 0.95, the map's best
    assert motor.data_best() == best
    figs = []
    with paper_style() as plt:
        map_figure(
            plt,
            motor,
            "x",
            tmp_path,
            lambda _plt, fig, _base: figs.append(fig) or [],
            recs[0]["model_fit"]["motor"],
        )
        (fig,) = figs
        ax = fig.axes[0]
        from matplotlib.contour import ContourSet

        sets = [c for c in ax.collections if isinstance(c, ContourSet) and not c.filled]
        assert sets, "no contours drawn"
        for cs in sets:
            assert max(cs.levels) <= best + 1e-9  # never a level above the map's best
            for path in cs.get_paths():
                v = path.vertices
                if v.size:
                    # inside the map's speeds (1000-3000 rpm) and |torque| 20-300 N m (the
                    # map's torque >= 0 is mirrored into generating, scale 1)
                    assert v[:, 0].min() >= 1000.0 - 1e-6 and v[:, 0].max() <= 3000.0 + 1e-6
                    assert np.abs(v[:, 1]).max() <= 300.0 + 1e-6
        labels = ax.get_legend_handles_labels()[1]
        assert "the efficiency_map's points (data)" in labels
        assert any("of the fitted model, drawn over the map's data only" in lb for lb in labels)
        assert "(the model fitted to the map)" in ax.get_title(loc="left")
        plt.close(fig)


# ---- convex against DP -----------------------------------------------------------------------


def test_convex_vs_dp_points_named_and_diagonal_across_the_axes(convex_dp_out):
    recs = _records(convex_dp_out)
    with paper_style() as plt:
        fig = convex_vs_dp_figure(plt, recs)
        ax = fig.axes[0]
        assert [t.get_text() for t in ax.texts] == [recs[0]["name"]]
        assert ax.get_xlabel() == "convex operational cost [EUR/100 km]"
        assert ax.get_ylabel() == "DP operational cost, same design [EUR/100 km]"
        (diag,) = [ln for ln in ax.get_lines() if ln.get_label() == "DP = convex"]
        x, y = np.asarray(diag.get_xdata()), np.asarray(diag.get_ydata())
        assert np.allclose(x, y)
        assert ax.get_xlim() == ax.get_ylim()
        assert (x.min(), x.max()) == pytest.approx(ax.get_xlim())  # corner to corner
        # the point inside the axes
        c = recs[0]["costs_eur_per_100km"]["operational"]
        d = recs[0]["dp_check"]["costs_eur_per_100km"]["operational"]
        lo, hi = ax.get_xlim()
        assert lo < min(c, d) and max(c, d) < hi
        plt.close(fig)


def test_plot_cli_draws_every_fixed_figure(cli, perf_out, convex_dp_out):
    for out, names in (
        (perf_out, ["soc_tiny-series", "power_tiny-series"]),
        (convex_dp_out, ["convex_vs_dp", "soc_tiny-series", "power_tiny-series"]),
    ):
        code, _o, err = cli("plot", out, "--format", "png")
        assert code == 0, err
        for n in names:
            assert (out / "plots" / f"{n}.png").stat().st_size > 0


# ---- LaTeX -----------------------------------------------------------------------------------


def _tabular(tex: str) -> tuple[str, list[str], list[str]]:
    """The column spec, the header row and the body rows of a generated table."""
    m = re.search(r"\\begin\{tabularx?\}(?:\{[^}]*\})?\{((?:[^{}]|\{[^{}]*\})*)\}", tex)
    assert m, tex
    body = tex[tex.index(r"\toprule") + len(r"\toprule") : tex.index(r"\bottomrule")]
    rows = [r.strip() for r in body.split(r"\midrule")]
    return m.group(1), _split_rows(rows[0]), _split_rows(rows[1])


def _split_rows(text: str) -> list[str]:
    """Rows at the top-level \\\\ (not inside a braced header or cell)."""
    out, depth, cur, i = [], 0, "", 0
    while i < len(text):
        ch = text[i]
        depth += ch == "{"
        depth -= ch == "}"
        if depth == 0 and text.startswith(r"\\", i):
            out.append(cur.strip())
            cur, i = "", i + 2
            continue
        cur += ch
        i += 1
    return [r for r in out if r]


def _cells(row: str) -> list[str]:
    out, depth, cur, i = [], 0, "", 0
    while i < len(row):
        ch = row[i]
        if ch == "\\" and i + 1 < len(row):
            cur += row[i : i + 2]
            i += 2
            continue
        depth += ch == "{"
        depth -= ch == "}"
        if ch == "&" and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
        i += 1
    return out + [cur.strip()]


def _braces_balanced(tex: str) -> bool:
    r"""Every group closed, none closed before it opens; a backslash escapes the next
    character (``\{`` is a brace to print, ``\\`` a line break)."""
    depth, i = 0, 0
    while i < len(tex):
        if tex[i] == "\\":
            i += 2
            continue
        depth += {"{": 1, "}": -1}.get(tex[i], 0)
        if depth < 0:
            return False
        i += 1
    return depth == 0


def _columns(spec: str) -> list[str]:
    return re.findall(r">\{[^}]*\}X|X|S|l", spec)


@pytest.fixture(scope="module")
def cycles_out(tmp_path_factory) -> Path:
    """series_cycles_min: two jobs (soc_min 0.2 and 0.25), each with an engine-on threshold
    text among the numbers of the per-scenario table."""
    return _run(CYCLES, tmp_path_factory.mktemp("cycles") / "out")


def test_per_scenario_latex_has_s_columns_and_no_llll(cycles_out):
    t = scenario_summary(_records(cycles_out))
    tex = to_latex(t)
    spec, header, rows = _tabular(tex)
    cols = _columns(spec)
    assert "ll" not in "".join("l" if c == "l" else "x" for c in cols)
    # the quantities wrap (tabularx X), each job's column is siunitx S
    assert cols[0].endswith("X") and cols[1:] == ["S", "S"]
    assert tex.count(r"\begin{tabularx}") == tex.count(r"\end{tabularx}") == 1
    assert r"\begin{tabularx}{\columnwidth}" in tex  # one page column wide
    assert len(_cells(header[0])) == len(cols) == len(t.columns)
    for row, data in zip(rows, t.rows):
        cells = _cells(row)
        assert len(cells) == len(cols)
        for c, v in zip(cells[1:], data[1:]):
            if isinstance(v, float):
                assert not c.startswith("{"), c  # a number the S column parses
            else:
                assert c.startswith("{") and c.endswith("}"), c  # text braced in S


def test_every_report_table_is_balanced_and_as_wide_as_its_header(cycles_out, convex_dp_out):
    for out in (cycles_out, convex_dp_out):
        for t in report_tables(_records(out)):
            tex = to_latex(t)
            for env in ("table", "table*", "tabular", "tabularx"):
                opened = len(re.findall(r"\\begin\{" + re.escape(env) + r"\}", tex))
                closed = len(re.findall(r"\\end\{" + re.escape(env) + r"\}", tex))
                assert opened == closed, (t.key, env)
            assert _braces_balanced(tex), t.key
            spec, header, rows = _tabular(tex)
            cols = _columns(spec)
            assert len(cols) == len(t.columns) == len(_cells(header[0])), t.key
            assert all(len(_cells(r)) == len(cols) for r in rows), t.key
            kinds = latex_columns(t)
            for j, k in enumerate(kinds):
                nums = [
                    row[j]
                    for row in t.rows
                    if isinstance(row[j], (int, float)) and not isinstance(row[j], bool)
                ]
                if nums and len(nums) * 2 >= sum(row[j] is not None for row in t.rows):
                    assert k == "S", (t.key, t.columns[j])


@pytest.mark.skipif(shutil.which("pdflatex") is None, reason="pdflatex is not installed")
def test_latex_tables_compile_and_fit_a_two_column_page(cycles_out, convex_dp_out, tmp_path):
    """Every report table in a two-column article (10 pt) compiles, and TeX reports no
    overfull box: nothing sticks out of the column (or, for a table*, of the text)."""
    body = "\n".join(
        to_latex(t) for out in (cycles_out, convex_dp_out) for t in report_tables(_records(out))
    )
    doc = tmp_path / "tables.tex"
    doc.write_text(
        "\\documentclass[twocolumn,10pt]{article}\n\\usepackage{booktabs,siunitx,tabularx}\n"
        "\\sisetup{detect-weight, mode=text}\n\\begin{document}\n"
        + body
        + "\\clearpage\n\\end{document}\n"
    )
    done = subprocess.run(
        ["pdflatex", "-interaction=nonstopmode", "-halt-on-error", doc.name],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    log = (tmp_path / "tables.log").read_text(errors="replace")
    assert done.returncode == 0, log[-3000:]
    assert "Overfull \\hbox" not in log, re.findall(r"Overfull \\hbox.*", log)
    assert (tmp_path / "tables.pdf").stat().st_size > 0


def test_a_text_cell_among_numbers_keeps_the_column_numeric():
    t = TableData(
        "x", "x", ["quantity", "a [kW]"], [["power", 1.5], ["threshold", "5 kW, best of 1"]]
    )
    assert latex_columns(t) == ["l", "S"]
    assert "{5 kW, best of 1}" in to_latex(t)


# ---- compare ---------------------------------------------------------------------------------


def _copy_with(out: Path, dst: Path, factor: float) -> Path:
    """A copy of a results folder whose total cost is ``factor`` times the original's."""
    shutil.copytree(out, dst)
    data = json.loads((dst / "results.json").read_text())
    for r in data["jobs"]:
        r["costs_eur_per_100km"]["total"] *= factor
    (dst / "results.json").write_text(json.dumps(data))
    return dst


def test_compare_ignores_differences_below_the_solvers_accuracy(cli, convex_out, tmp_path):
    """1e-9 relative is far below the solvers' 1e-6 (``compare.REL_TOL``): not a change;
    1e-3 is; --rel-tol 0 lists even 1e-9. In-process (the ``cli`` fixture): five compares in
    fresh interpreters took 9.7 s on the loaded machine, mostly imports."""
    assert REL_TOL == 1e-6
    tiny = _copy_with(convex_out, tmp_path / "tiny", 1 + 1e-9)
    big = _copy_with(convex_out, tmp_path / "big", 1 + 1e-3)
    code, out, err = cli("compare", convex_out, tiny, "--json")
    assert code == 0, err
    assert json.loads(out)["differences"] == []
    code, out, err = cli("compare", convex_out, big, "--json")
    diffs = json.loads(out)["differences"]
    assert [d["quantity"] for d in diffs] == ["total cost [EUR/100km]"]
    assert diffs[0]["relative"] == pytest.approx(1e-3, rel=1e-6)
    code, out, err = cli("compare", convex_out, tiny, "--json", "--rel-tol", "0")
    assert [d["quantity"] for d in json.loads(out)["differences"]] == ["total cost [EUR/100km]"]
    code, out, err = cli("compare", convex_out, tiny)
    assert code == 0 and "1 the same in every figure" in " ".join(out.split())
    code, _o, err = cli("compare", convex_out, tiny, "--rel-tol", "-1")
    assert code == 2 and "--rel-tol" in err


def test_compare_shows_a_change_of_method(cli, convex_out, convex_dp_out):
    """The same study by convex and by convex+dp: matched by name (the method is part of a
    job's content, so the ids differ), the method row and a note say so."""
    code, out, err = cli("compare", convex_out, convex_dp_out, "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["matched"][0]["by"] == "name"
    rows = [d for d in data["differences"] if d["quantity"] == "method"]
    assert [(r["a"], r["b"]) for r in rows] == [("convex", "convex+dp")]
    assert data["method_changes"] == [{"name": "tiny-series", "a": "convex", "b": "convex+dp"}]
    c = compare(_records(convex_out), _records(convex_dp_out))
    assert c.method_changes() == [("tiny-series", "convex", "convex+dp")]
    code, out, err = cli("compare", convex_out, convex_dp_out)
    assert "method changed for 1 job(s): tiny-series (convex -> convex+dp)" in " ".join(out.split())


# ---- docs ------------------------------------------------------------------------------------


def _python_blocks(md: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", md.read_text(), flags=re.S)


def test_api_example_runs_as_a_script_with_two_workers(tmp_path):
    """docs/api.md's first example, as a file run by ``python``, with jobs=2 as written: only
    the study (series_min with the example's fuel-price sweep, 3 jobs), the output folder and
    the parallel car's range column (a series car has none) are swapped for the test's. The
    study solves at one engine-on threshold (series_min's search tries 14): the two workers
    and the script's table are checked here, not the answer."""
    code = _python_blocks(ROOT / "docs" / "api.md")[0]
    assert "jobs=2" in code
    study = yaml.safe_load(MIN.read_text())
    study["solver"] = {"engine_on_thresholds_kw": [10]}
    (tmp_path / "series_min.yaml").write_text(yaml.safe_dump(study))
    for old, new in (
        ('"configs/phev_parallel_sweep.yaml"', repr(str(tmp_path / "series_min.yaml"))),
        ('"out/fuel-price"', repr(str(tmp_path / "out"))),
        (
            ',\n              "sizes.battery.energy_kwh", "equivalent_aer_km"]',
            ', "sizes.battery.energy_kwh"]',
        ),
    ):
        assert old in code, old
        code = code.replace(old, new)
    script = tmp_path / "example.py"
    script.write_text("import matplotlib\nmatplotlib.use('Agg')\n" + code)
    done = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=240, cwd=ROOT
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert "BrokenProcessPool" not in done.stderr
    assert len(_records(tmp_path / "out")) == 3  # the three fuel prices


def test_paper_style_is_documented_and_works_as_a_context_manager():
    import matplotlib

    text = (ROOT / "docs" / "figures.md").read_text()
    assert "`hevstudy.report.plots.paper_style()` is a context manager" in text
    before = matplotlib.rcParams["font.size"]
    (block,) = [b for b in _python_blocks(ROOT / "docs" / "figures.md") if "paper_style" in b]
    exec(compile(block, "figures.md", "exec"), {})
    assert matplotlib.rcParams["font.size"] == before  # the style was for the block only
    with paper_style() as plt:
        assert plt.rcParams["font.size"] == 8


def test_study_format_says_the_exit_code_the_cli_gives_an_infeasible_job(cli, tmp_path):
    """series_min's motor at 10 kW cannot follow NEDC: the job is infeasible, and ``run``
    exits 1 (not 3), as docs/study-format.md now says."""
    text = " ".join((ROOT / "docs" / "study-format.md").read_text().split())
    assert "exit 3" not in text
    assert "and `run` exits 1" in text
    code, _out, err = cli(
        "run", MIN, "--set", "components.motor.max_power_kw=10", "--out", tmp_path / "o", "-q"
    )
    assert code == 1, err
    assert _records(tmp_path / "o")[0]["status"] == "infeasible"
