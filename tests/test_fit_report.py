"""The fit of an ``efficiency_map`` in the open (issue 23, item 2): the fit report against hand
calculations, ``model_fit`` in the records of a real convex and DP run, ``validate`` and the map
figure of ``plot``.

Through the real CLI in-process (the ``cli`` fixture). The fitted coefficients are not pinned (the fit itself may change): every figure of the report
is recomputed here from the map (the loss a map implies, by hand) and the fitted model's own
``QuadraticLossMap.loss_w``, and a warning is asserted exactly where the recomputed
over-estimate passes the tolerance.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from hevstudy.physics.fit_report import OVERRATE_TOLERANCE, fit_report
from hevstudy.physics.losses import QuadraticLossMap
from hevstudy.powertrain.checks import fit_figures, fit_warnings
from hevstudy.powertrain.model import loss_map
from hevstudy.schemas.losses import EfficiencyMap

ROOT = Path(__file__).resolve().parent.parent
MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
RPM = 2 * np.pi / 60

#: a flat 95 % motor map over torque >= 0 (the schema mirrors it into generating), with a
#: 0 rpm row and a zero-torque column as measured maps often have
FLAT = {
    "kind": "efficiency_map",
    "speed_rpm": [0.0, 2000.0, 6000.0, 12000.0],
    "torque_nm": [0.0, 100.0, 200.0, 300.0],
    "efficiency": [[0.95] * 4] * 4,
}
#: a map over both quadrants with an efficiency hill a quadratic per speed cannot follow: best
#: at mid torque, poor at light load and at full torque, generating a little worse
HILL = {
    "kind": "efficiency_map",
    "speed_rpm": [1000.0, 4000.0, 8000.0],
    "torque_nm": [-300.0, -150.0, -40.0, 40.0, 150.0, 300.0],
    "efficiency": [
        [0.80, 0.90, 0.84, 0.86, 0.92, 0.83],
        [0.84, 0.93, 0.86, 0.88, 0.94, 0.86],
        [0.83, 0.92, 0.85, 0.87, 0.935, 0.85],
    ],
}


def hand_map_loss(w: np.ndarray, t: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """The loss a map implies [W], by hand: motoring P (1/eta - 1), generating |P| (1 - eta)."""
    p = w[:, None] * t[None, :]
    return np.where(p >= 0, p * (1 / eta - 1), -p * (1 - eta))


def hand_efficiency(p: np.ndarray, loss: np.ndarray) -> np.ndarray:
    """Motoring P / (P + L), generating (|P| - L) / |P| [-]; NaN at P = 0."""
    out = np.full(p.shape, np.nan)
    mot, gen = p > 0, p < 0
    out[mot] = p[mot] / (p[mot] + loss[mot])
    out[gen] = (-p[gen] - loss[gen]) / -p[gen]
    return out


def loss_w(fitted, p: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The fitted model's loss at the powers ``p`` (speeds ``w`` by row) [W], asked one point
    at a time as 1-D arrays."""
    ws = np.broadcast_to(w[:, None], p.shape)
    return np.array(
        [
            float(fitted.loss_w(np.array([a]), np.array([b]))[0])
            for a, b in zip(p.ravel(), ws.ravel())
        ]
    ).reshape(p.shape)


def expected(loss: dict) -> dict:
    """The report's figures recomputed from the map and the fitted model's ``loss_w``."""
    m = EfficiencyMap.model_validate(loss)
    w = np.asarray(m.speed_rpm) * RPM
    t = np.asarray(m.torque_nm)
    eta = np.asarray(m.efficiency)
    fitted = loss_map(m, "components.motor.loss")
    p = w[:, None] * t[None, :]
    model = loss_w(fitted, p, w)
    scored = p != 0
    err = (model - hand_map_loss(w, t, eta))[scored]
    over = hand_efficiency(p, model) - np.where(scored, eta, np.nan)
    k = np.unravel_index(np.nanargmax(over), over.shape)
    # the model between the map's points: mid-points of speeds and torques
    wm, tm = (np.concatenate([x, 0.5 * (x[1:] + x[:-1])]) for x in (w, t))
    pm = wm[:, None] * tm[None, :]
    between = hand_efficiency(pm, loss_w(fitted, pm, wm))
    return {
        "rms": float(np.sqrt(np.mean(err**2))),
        "max": float(np.max(np.abs(err))),
        "over_points": float(100 * np.nanmax(over)),
        "over_at": (float(w[k[0]] / RPM), float(t[k[1]])),
        "model_at": float(hand_efficiency(p, model)[k]),
        "n_over": int(np.sum(np.nan_to_num(over, nan=-1) > OVERRATE_TOLERANCE)),
        "n_points": int(np.sum(scored)),
        "best_between": float(np.nanmax(between)),
        "best_map": float(np.max(eta[scored])),
        "zero_power": int(np.sum(~scored)),
    }


def assert_figures(fig: dict, loss: dict) -> None:
    e = expected(loss)
    assert fig["points"] == e["n_points"]
    assert fig["rms_error_w"] == pytest.approx(e["rms"], rel=1e-9, abs=1e-9)
    assert fig["max_error_w"] == pytest.approx(e["max"], rel=1e-9, abs=1e-9)
    # the over-estimate is the model's efficiency minus the map's at the point it names
    at = fig["overestimate_at"]
    assert fig["max_overestimate_points"] == pytest.approx(e["over_points"], abs=1e-9)
    assert 100 * (at["model_efficiency"] - at["map_efficiency"]) == pytest.approx(
        fig["max_overestimate_points"], abs=1e-9
    )
    assert at["model_efficiency"] == pytest.approx(e["model_at"], abs=1e-12)
    assert fig["tolerance_points"] == 0.5
    assert fig["points_over_tolerance"] == e["n_over"]
    assert len(fig["zero_power_points"]) == e["zero_power"]
    best = fig["best_efficiency"]
    assert best["map"] == pytest.approx(e["best_map"])
    assert best["model_between_points"] == pytest.approx(e["best_between"], abs=1e-12)
    assert best["model"] <= best["model_between_points"] + 1e-12  # the points are in the grid


def study(tmp_path: Path, loss: dict, name: str = "fit.yaml", **top) -> Path:
    """series_min with its motor's loss replaced by ``loss`` (limits so that the map figure
    has an envelope), solved on the cycle's own steps (the map figure takes those)."""
    d = copy.deepcopy(yaml.safe_load(MIN.read_text()))
    motor = d["components"]["motor"]
    motor["loss"] = loss
    motor["limits"] = {"speed_rpm": [0.0, 12000.0], "max_torque_nm": [300.0, 300.0]}
    motor["max_speed_rpm"] = 12000.0
    d["cycle"]["standstill_max_dt_s"] = 0
    d.update(top)
    p = tmp_path / name
    p.write_text(yaml.safe_dump(d))
    return p


# ---- the report, against models written by hand ---------------------------------------------


def test_a_lossless_model_over_rates_a_95_percent_map_by_5_points_everywhere():
    """A model with no loss against a flat 95 % map: efficiency 1 at every point with power,
    so 5 points over at each (1 - 0.95); the loss error is the map's loss itself, largest at
    the largest |P| (12000 rpm x 300 N m = 377 kW, loss 377 (1/0.95 - 1) = 19.8 kW)."""
    w = np.array(FLAT["speed_rpm"]) * RPM
    t = np.array([-300.0, -100.0, 0.0, 100.0, 300.0])
    eta = np.full((w.size, t.size), 0.95)
    zero = QuadraticLossMap(w, np.zeros(4), np.zeros(4), np.zeros(4))
    rep = fit_report(w, t, eta, zero)
    lost = hand_map_loss(w, t, eta)[1:, [0, 1, 3, 4]]  # the points with power
    assert rep.rms_error_w == pytest.approx(np.sqrt(np.mean(lost**2)))
    assert rep.max_error_w == pytest.approx(12000 * RPM * 300 * (1 / 0.95 - 1))
    assert rep.max_overestimate == pytest.approx(0.05)
    assert np.all(rep.over_tolerance[1:, [0, 1, 3, 4]])
    assert rep.overrates
    assert rep.standstill_zero_loss == (0,)  # its 0 rpm row loses nothing
    fig = fit_figures(rep)
    assert fig["points_over_tolerance"] == 12
    assert len(fig["zero_power_points"]) == 5 + 3  # the 0 rpm row and the 0 N m column
    warns = fit_warnings("traction", rep)
    assert len(warns) == 3
    over = warns[0]
    at = fig["overestimate_at"]
    for frag in (
        "traction:",
        f"at {at['speed_rpm']:.0f} rpm, {at['torque_nm']:.4g} N m",
        "model 100.00 % against map 95.00 %",
        "by 5.00 points",
    ):
        assert frag in over, (frag, over)
    # between the points too the model (100 %) passes the map's best (95 %) by 5 points
    assert "reaches 100.00 %" in warns[1] and "5.00 points above the map's best" in warns[1]
    assert "0 rpm row fits as zero loss" in warns[2]
    assert "below 2000 rpm" in warns[2]


def test_a_model_that_is_the_map_has_no_error_and_no_warning():
    """Motoring at a flat 95 %: the loss P (1/0.95 - 1) is the model a1 = 1/0.95 - 1 exactly;
    at 0 rpm the model's a0 is 10 W (so the row is not a zero-loss one)."""
    w = np.array([0.0, 2000.0, 6000.0]) * RPM
    t = np.array([0.0, 100.0, 300.0])
    eta = np.full((3, 3), 0.95)
    a1 = np.full(3, 1 / 0.95 - 1)
    exact = QuadraticLossMap(w, np.array([10.0, 0.0, 0.0]), a1, np.zeros(3))
    rep = fit_report(w, t, eta, exact)
    assert rep.rms_error_w == pytest.approx(0.0, abs=1e-9)
    assert rep.max_error_w == pytest.approx(0.0, abs=1e-9)
    assert rep.max_overestimate == pytest.approx(0.0, abs=1e-12)
    assert rep.best_model == pytest.approx(0.95)
    assert rep.best_map == 0.95
    assert rep.standstill_zero_loss == ()
    assert fit_warnings("motor", rep) == []
    assert fit_figures(rep)["zero_power_points"][1] == {
        "speed_rpm": 0.0,
        "torque_nm": 100.0,
        "model_loss_w": pytest.approx(10.0),  # a0 at 0 rpm, P = 0
    }


# ---- validate, run and plot through the real CLI ----------------------------------------------


def assert_warned_iff_over(warnings: list[str], fig: dict, name: str = "motor") -> None:
    """The over-estimate warning names the component, the point and both efficiencies, and is
    there exactly when the over-estimate passes the tolerance."""
    over = [w for w in warnings if w.startswith(f"{name}: the loss model fitted")]
    beyond = fig["max_overestimate_points"] > fig["tolerance_points"]
    assert len(over) == int(beyond), warnings
    if beyond:
        at = fig["overestimate_at"]
        assert f"{at['speed_rpm']:.0f} rpm, {at['torque_nm']:.4g} N m" in over[0]
        assert f"model {100 * at['model_efficiency']:.2f} %" in over[0]
        assert f"map {100 * at['map_efficiency']:.2f} %" in over[0]
    best = fig["best_efficiency"]
    high = best["model_between_points"] - best["map"] > fig["tolerance_points"] / 100
    assert (
        any(w.startswith(f"{name}: between its efficiency_map's points") for w in warnings) == high
    )


@pytest.mark.parametrize("loss", [FLAT, HILL], ids=["flat", "hill"])
def test_validate_shows_the_fit_of_every_fitted_component(cli, tmp_path, loss):
    f = study(tmp_path, loss)
    code, out, err = cli("validate", f, "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert list(summary["model_fit"]) == ["motor"]  # the EGU's loss is a quadratic, not fitted
    fig = summary["model_fit"]["motor"]
    assert_figures(fig, loss)
    assert_warned_iff_over(summary["warnings"], fig)
    code, out, err = cli("validate", f)
    assert code == 0, err
    at = fig["overestimate_at"]
    fits = out[out.index("efficiency_map fits") :]
    row = next(line for line in fits.splitlines() if line.startswith("│ motor "))
    assert "efficiency_map fits" in out
    assert f"{fig['rms_error_w']:.4g}" in row
    assert f"{fig['max_overestimate_points']:+.2f}" in row
    assert f"{at['speed_rpm']:.0f}, {at['torque_nm']:.4g}" in row
    for w in summary["warnings"]:
        assert f"warning: {w}" in " ".join(err.split()), w


def test_a_study_without_a_fitted_loss_has_no_model_fit(cli, tmp_path):
    code, out, err = cli("validate", MIN, "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["model_fit"] == {}
    assert summary["warnings"] == []


def test_the_racing_study_on_the_model_reports_its_motor_fit(cli):
    """The racing study runs on the series model DP (it once had a formulation of its own,
    which read the map as a table and fitted nothing): the motor's constant 0.92 map is fitted
    as for every model study, exactly (a constant efficiency is a loss linear in power)."""
    code, out, err = cli("validate", ROOT / "configs" / "series_racing_dp.yaml", "--json")
    assert code == 0, err
    fit = json.loads(out)["model_fit"]
    assert list(fit) == ["motor"] and fit["motor"]["points"] > 0


def test_the_p2_study_on_the_model_reports_its_motor_fit(cli):
    """The P2 study runs on the parallel model DP, which fits the motor's efficiency_map to
    its loss model (dp_losses: model): the fit is reported as for every model study."""
    code, out, err = cli("validate", ROOT / "configs" / "p2_hev_nedc_dp.yaml", "--json")
    assert code == 0, err
    fit = json.loads(out)["model_fit"]
    assert list(fit) == ["motor"] and fit["motor"]["points"] > 0


def test_flat_map_zero_rpm_row_is_reported(cli, tmp_path):
    """FLAT's 0 rpm row: zero mechanical power, so the map implies no loss there; the row's
    four points are listed with the model's loss, and if that is zero it is a warning."""
    code, out, err = cli("validate", study(tmp_path, FLAT), "--json")
    assert code == 0, err
    summary = json.loads(out)
    fig = summary["model_fit"]["motor"]
    standstill = [z for z in fig["zero_power_points"] if z["speed_rpm"] == 0.0]
    assert [z["torque_nm"] for z in standstill] == FLAT["torque_nm"]
    zero_loss = all(abs(z["model_loss_w"]) < 1e-3 for z in standstill)
    assert fig["standstill_zero_loss"] == zero_loss
    assert any("0 rpm row fits as zero loss" in w for w in summary["warnings"]) == zero_loss


def test_convex_run_records_model_fit_and_plot_marks_it(cli, tmp_path):
    """A real convex run: the record's ``model_fit`` is validate's, its warnings say the same;
    ``plot`` draws the motor's map with the fit on it (title line and marks)."""
    f = study(tmp_path, FLAT)
    code, out, err = cli("validate", f, "--json")
    assert code == 0, err
    checked = json.loads(out)
    code, _, err = cli("run", f, "--out", tmp_path / "out", "-q")
    assert code == 0, err
    rec = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    assert rec["status"] == "optimal"
    assert rec["model_fit"] == checked["model_fit"]
    for w in checked["warnings"]:
        assert w in rec["warnings"]
    assert_warned_iff_over(rec["warnings"], rec["model_fit"]["motor"])
    code, out, err = cli("plot", tmp_path / "out", "--format", "png", "--format", "svg")
    assert code == 0, err
    svg = tmp_path / "out" / "plots" / "map_motor_tiny-series.svg"  # series_min's name
    png = svg.with_suffix(".png")
    assert png.is_file() and png.stat().st_size > 0, out + err
    text = svg.read_text()
    fig = rec["model_fit"]["motor"]
    assert f"fit: loss error RMS {fig['rms_error_w'] / 1e3:.3g} kW" in text
    at = fig["overestimate_at"]
    assert (
        f"worst over-estimate {fig['max_overestimate_points']:+.2f} points at "
        f"{at['speed_rpm']:.0f} rpm, {at['torque_nm']:.4g} N m"
    ) in text
    if fig["points_over_tolerance"]:
        assert "map points the fit over-rates by &gt; 0.5 points" in text


def test_the_map_of_a_quadratic_loss_has_no_fit_line(cli, tmp_path):
    """series_min's own motor loss (a quadratic, not fitted), by DP (the quicker solve)."""
    quadratic = yaml.safe_load(MIN.read_text())["components"]["motor"]["loss"]
    f = study(tmp_path, quadratic, method="dp")
    code, _, err = cli("run", f, "--out", tmp_path / "out", "-q")
    assert code == 0, err
    rec = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    assert "model_fit" not in rec
    code, _, err = cli("plot", tmp_path / "out", "--format", "svg")
    assert code == 0, err
    svg = next((tmp_path / "out" / "plots").glob("map_motor_*.svg"))
    assert "fit: loss error" not in svg.read_text()


#: an EGU map at one speed (the EGU's model has no speed): efficiency against output power
EGU_MAP = {
    "kind": "efficiency_map",
    "speed_rpm": [3000.0],
    "torque_nm": [20.0, 60.0, 100.0, 160.0],
    "efficiency": [[0.25, 0.33, 0.36, 0.34]],
}


def test_dp_run_records_the_same_model_fit(cli, tmp_path):
    """The DP record of a study with two fitted components carries validate's ``model_fit``
    (one function of the study, whichever method solves it); ``plot`` puts each fit on its
    figure, the EGU's on its efficiency-against-power curve."""
    f = study(tmp_path, HILL, method="dp")
    d = yaml.safe_load(f.read_text())
    d["components"]["egu"]["loss"] = EGU_MAP
    f.write_text(yaml.safe_dump(d))
    code, out, err = cli("validate", f, "--json")
    assert code == 0, err
    checked = json.loads(out)
    assert set(checked["model_fit"]) == {"egu", "motor"}
    code, _, err = cli("run", f, "--out", tmp_path / "out", "-q")
    assert code == 0, err
    rec = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    assert rec["method"] == "dp"
    assert rec["model_fit"] == checked["model_fit"]
    for name in ("egu", "motor"):
        assert_warned_iff_over(rec["warnings"], rec["model_fit"][name], name)
    code, _, err = cli("plot", tmp_path / "out", "--format", "svg")
    assert code == 0, err
    for name in ("egu", "motor"):
        svg = (tmp_path / "out" / "plots" / f"map_{name}_tiny-series.svg").read_text()
        rms = rec["model_fit"][name]["rms_error_w"]
        assert f"fit: loss error RMS {rms / 1e3:.3g} kW" in svg


CYCLES_MIN = ROOT / "tests" / "data" / "studies" / "series_cycles_min.yaml"


def test_a_cycles_study_records_model_fit_too(cli, tmp_path):
    """The planner adds model_fit to every method's record: a cycles: study (convex) carries it
    as a one-cycle study does (on a266ed9 the multi-cycle records had none)."""
    d = copy.deepcopy(yaml.safe_load(CYCLES_MIN.read_text()))
    d["components"]["motor"]["loss"] = HILL
    d.pop("sweep", None)
    p = tmp_path / "cycles_fit.yaml"
    p.write_text(yaml.safe_dump(d))
    code, _out, err = cli("run", str(p), "--out", str(tmp_path / "out"), "-q")
    assert code in (0, 1), err
    recs = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"]
    assert recs and all("motor" in r.get("model_fit", {}) for r in recs)
