"""Schemas: each component kind validates, bad values are rejected with the field path."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from pydantic import ValidationError

from hevstudy.errors import ConfigError
from hevstudy.schemas import (
    AffineCell,
    Battery,
    Charger,
    EfficiencyMap,
    ElectricMachine,
    Engine,
    EngineGenerator,
    FinalDrive,
    Gearbox,
    PolynomialCell,
    QuadraticLoss,
    Study,
    Supercapacitor,
    TabulatedCell,
    Vehicle,
    WillansLoss,
)
from hevstudy.schemas.base import ScaleRange, scale_bounds
from hevstudy.schemas.load import build_study, load_study, set_path, split_path

DATA = Path(__file__).parent / "data" / "studies"
QUAD = {"kind": "quadratic", "c0_kw": [1.0], "c1": [0.1], "c2_per_kw": [0.001]}


def minimal() -> dict:
    return yaml.safe_load((DATA / "series_min.yaml").read_text())


def test_minimal_study_loads():
    s = load_study(DATA / "series_min.yaml")
    assert s.topology == "series"
    assert s.components["battery"].n_cells == 96
    assert s.solver.soc_points == 401  # the documented default


def test_schemas_are_frozen():
    s = load_study(DATA / "series_min.yaml")
    with pytest.raises(ValidationError, match="frozen"):
        s.name = "x"  # type: ignore[misc]


@pytest.mark.parametrize(
    "model, data",
    [
        (Engine, {"type": "engine", "max_power_kw": 65, "loss": QUAD, "idle_speed_rpm": 850}),
        (
            ElectricMachine,
            {
                "type": "electric_machine",
                "max_power_kw": 35,
                "loss": QUAD,
                "limits": {"speed_rpm": [0, 3000, 9000], "max_torque_nm": [200, 200, 60]},
            },
        ),
        (
            EngineGenerator,
            {"type": "egu", "max_power_kw": 150, "loss": QUAD, "scale": {"min": 0.5, "max": 2}},
        ),
        (Gearbox, {"type": "gearbox", "ratios": [3.5, 2.0, 1.3, 1.0, 0.8], "efficiency": 0.97}),
        (FinalDrive, {"type": "final_drive", "ratio": 4.1}),
        (
            Battery,
            {
                "type": "battery",
                "cells_series": 10,
                "cell": {
                    "kind": "affine",
                    "u0_v": 3.3,
                    "capacitance_f": 30000,
                    "capacity_ah": 45,
                    "resistance_ohm": 0.001,
                },
            },
        ),
        (
            Supercapacitor,
            {
                "type": "supercapacitor",
                "cells_series": 100,
                "cell": {
                    "kind": "affine",
                    "u0_v": 0,
                    "capacitance_f": 2000,
                    "capacity_ah": 1.5,
                    "resistance_ohm": 0.00035,
                },
            },
        ),
        (Charger, {"type": "charger", "power_kw": 200, "efficiency": 0.92, "cost_eur_per_kw": 100}),
    ],
)
def test_each_component_kind_validates(model, data):
    obj = model.model_validate(data)
    assert obj.type == data["type"]


def test_scale_fixed_or_free():
    assert scale_bounds(2.0) == (2.0, 2.0)
    assert scale_bounds(ScaleRange(min=0.1, max=2.0)) == (0.1, 2.0)
    with pytest.raises(ValueError):
        ScaleRange(min=3, max=2)


def test_loss_models():
    q = QuadraticLoss.model_validate({**QUAD, "speed_rpm": [0.0]})
    assert q.c2_per_kw == [0.001]
    with pytest.raises(ValueError, match="convex"):
        QuadraticLoss.model_validate({**QUAD, "c2_per_kw": [-1.0]})
    with pytest.raises(ValueError, match="equal lengths"):
        QuadraticLoss.model_validate({**QUAD, "speed_rpm": [0, 1000]})
    m = EfficiencyMap.model_validate(
        {
            "kind": "efficiency_map",
            "speed_rpm": [1000, 2000],
            "torque_nm": [10, 50],
            "efficiency": [[0.8, 0.9], [0.85, 0.92]],
        }
    )
    assert m.efficiency[1][1] == 0.92
    with pytest.raises(ValueError, match="row 1"):
        EfficiencyMap.model_validate(
            {
                "kind": "efficiency_map",
                "speed_rpm": [1000, 2000],
                "torque_nm": [10, 50],
                "efficiency": [[0.8, 0.9], [0.85]],
            }
        )
    w = WillansLoss.model_validate({"kind": "willans", "efficiency": [0.4], "drag_torque_nm": [20]})
    assert w.efficiency == [0.4]


def test_cell_models():
    # BCAP2000-like cell: 2000 F, empty at 0 V, full charge 1.5 Ah -> 1.5*3600/2000 = 2.7 V full
    sc = AffineCell(
        kind="affine", u0_v=0, capacitance_f=2000, capacity_ah=1.5, resistance_ohm=3.5e-4
    )
    assert sc.ocv_full_v() == pytest.approx(2.7)
    with pytest.raises(ValueError, match="infinite"):
        AffineCell(kind="affine", u0_v=0, capacity_ah=1, resistance_ohm=1e-3)
    TabulatedCell.model_validate(
        {
            "kind": "tabulated",
            "soc": [0, 1],
            "ocv_v": [3.2, 4.1],
            "r_discharge_ohm": [0.01, 0.01],
            "r_charge_ohm": [0.012, 0.012],
            "capacity_ah": 6,
            "coulombic_efficiency_charge": 0.9,
        }
    )
    PolynomialCell.model_validate(
        {
            "kind": "polynomial",
            "ocv_coefficients_v": [3.4, 0.8],
            "resistance_ohm": 0.002,
            "capacity_ah": 40,
        }
    )


def test_vehicle_rotating_mass_from_inertias():
    # Series racing-car paper eq. (2) with its numbers: I_w 3.2, I_p 0.05, I_EM 1.8 kg m^2,
    # eta 0.95, i_f 2.9, wheel radius 0.31 m (0.62 m wheels):
    # (3.2 + 0.05*0.95*2.9^2 + 1.8*0.95*2.9^2) / 0.31^2 = 17.98 / 0.0961 = 187.1 kg;
    # the paper states "185 kg" (rounded, radius not given to more digits).
    v = Vehicle.model_validate(
        {
            "mass_kg": 1200,
            "aero": {"kind": "drag_area", "drag_coefficient": 0.35, "frontal_area_m2": 2.0},
            "rolling_resistance_coefficient": 0.012,
            "wheel_radius_m": 0.31,
            "rotating_inertia": {
                "kind": "inertias",
                "wheels_kgm2": 3.2,
                "shaft_kgm2": 0.05,
                "motor_kgm2": 1.8,
                "final_ratio": 2.9,
                "efficiency": 0.95,
            },
        }
    )
    expected = (3.2 + 0.05 * 0.95 * 2.9**2 + 1.8 * 0.95 * 2.9**2) / 0.31**2
    assert v.rotating_mass_kg() == pytest.approx(expected)
    assert v.rotating_mass_kg() == pytest.approx(185, rel=0.02)


def test_coastdown_with_rolling_is_a_contradiction():
    with pytest.raises(ValueError, match="rolling"):
        Vehicle.model_validate(
            {
                "mass_kg": 1200,
                "aero": {"kind": "coastdown", "a_n": 76, "c_n_per_mps2": 0.37},
                "rolling_resistance_coefficient": 0.01,
                "wheel_radius_m": 0.3,
            }
        )


def test_prices_and_performance_defaults():
    s = build_study(minimal())
    assert s.prices.interest_rate == 0.05
    assert not s.performance.has_performance_cycle


def test_paths():
    assert split_path("components.battery.cell.ocv_v[2]") == [
        "components",
        "battery",
        "cell",
        "ocv_v",
        2,
    ]
    with pytest.raises(ConfigError):
        split_path("a..b")
    d = set_path({"a": {"b": [1, 2]}}, "a.b[1]", 5)
    assert d == {"a": {"b": [1, 5]}}


def test_soc_window_outside_unit_interval_names_the_path():
    d = minimal()
    d["components"]["battery"]["soc_max"] = 1.3
    with pytest.raises(ConfigError) as e:
        build_study(d, file="x.yaml")
    assert "components.battery" in str(e.value) and "outside [0, 1]" in str(e.value)


def test_json_schema_documents_units():
    text = str(Study.model_json_schema())
    assert "[kg]" in text and "[kW]" in text and "[EUR/kWh]" in text


def test_json_schema_carries_the_plausibility_ranges():
    lhv = Study.model_json_schema()["$defs"]["Prices"]["properties"]["fuel_lhv_mj_per_kg"]
    assert (lhv["minimum"], lhv["maximum"]) == (10, 150)


def test_yaml_structure_bounds_count_expanded_aliases():
    from hevstudy.schemas.load import MAX_NESTING, MAX_NODES, check_yaml_structure

    # the root mapping, keys a and b, a's list of 1 + 10, b's list of 1 + 10 x 11: 125 values
    doc = "a: &a [1, 2, 3, 4, 5, 6, 7, 8, 9, 10]\nb: &b [" + ", ".join(["*a"] * 10) + "]\n"
    check_yaml_structure(doc, "x.yaml")
    # 6 levels of 10 aliases: level i holds 1 + 10 x (level i - 1), level 5 = 1,111,111 values
    lines = ["l0: &l0 [0, 0, 0, 0, 0, 0, 0, 0, 0, 0]"]
    lines += [f"l{i}: &l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, 6)]
    assert MAX_NODES < 10**6
    with pytest.raises(ConfigError, match="aliases expanded"):
        check_yaml_structure("\n".join(lines), "x.yaml")
    # an alias adds its anchor's depth: 25 + 25 levels > MAX_NESTING (40)
    deep = "[" * 25 + "]" * 25
    assert MAX_NESTING < 50
    with pytest.raises(ConfigError, match="nested more than"):
        check_yaml_structure(f"a: &a {deep}\nb: " + "[" * 25 + "*a" + "]" * 25, "x.yaml")


def test_extends_chain_is_bounded(tmp_path):
    from hevstudy.schemas.load import MAX_EXTENDS, read_study_mapping

    (tmp_path / "s0.yaml").write_text(yaml.safe_dump(minimal()))
    for i in range(1, MAX_EXTENDS + 2):
        (tmp_path / f"s{i}.yaml").write_text(f"extends: s{i - 1}.yaml\n")
    assert read_study_mapping(tmp_path / f"s{MAX_EXTENDS}.yaml")["name"] == "tiny-series"
    with pytest.raises(ConfigError, match="extend each other"):
        read_study_mapping(tmp_path / f"s{MAX_EXTENDS + 1}.yaml")


def test_a_fifo_is_not_read(tmp_path):
    import os

    from hevstudy.files import read_regular_file

    fifo = tmp_path / "pipe.yaml"
    os.mkfifo(fifo)  # opening it for reading would block until a writer comes
    with pytest.raises(ConfigError, match="not a regular file"):
        read_regular_file(fifo, max_bytes=100, what="a YAML study file")
    big = tmp_path / "big.yaml"
    big.write_text("x" * 101)
    with pytest.raises(ConfigError, match="at most 100"):
        read_regular_file(big, max_bytes=100, what="a YAML study file")


def test_options_of_a_method_sweep_are_the_union():
    d = minimal()
    d["sweep"] = {"methods": ["convex", "dp"]}
    d["solver"] = {
        "options": {"reuse_compiled": False, "target_laps": 20},
    }  # convex + the series DP (its endurance run)
    build_study(d)
    d["method"] = "convex"
    d["sweep"] = {}
    with pytest.raises(ConfigError, match="target_laps: unknown option of the convex method"):
        build_study(d)
