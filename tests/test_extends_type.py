"""``extends``: a mapping of another ``type`` replaces the base mapping (docs/study-format.md).

The case is the one that needed it: configs/phev_parallel_cvt.yaml puts a CVT (``type: cvt``)
in place of configs/phev_parallel.yaml's 6-speed ``gearbox``; merged key by key the stepped
fields (``ratios``, shift speeds) would stay and the cvt type would refuse them.
"""

from __future__ import annotations

import copy
from pathlib import Path

import yaml

from hevstudy.schemas.load import build_study, deep_merge, load_study_data

CFG = Path(__file__).resolve().parent.parent / "configs"
STEPPED = {"type": "gearbox", "ratios": [3.6, 2.1], "efficiency": 0.97, "upshift_speed_rpm": 2500}


def test_a_mapping_of_another_type_replaces_the_base_mapping():
    cvt = {"type": "cvt", "ratio_min": 0.65, "ratio_max": 3.6}
    base = {"components": {"gearbox": STEPPED, "engine": {"type": "engine", "scale": 1.0}}}
    out = deep_merge(base, {"components": {"gearbox": cvt}})
    assert out["components"]["gearbox"] == cvt  # none of the stepped box's fields left
    assert out["components"]["engine"] == base["components"]["engine"]  # the rest merged
    assert base["components"]["gearbox"] == STEPPED  # the base is not changed


def test_the_same_type_or_none_still_merges_key_by_key():
    base = {"gearbox": STEPPED}
    same = deep_merge(base, {"gearbox": {"type": "gearbox", "efficiency": 0.95}})
    assert same["gearbox"] == {**STEPPED, "efficiency": 0.95}
    untyped = deep_merge(base, {"gearbox": {"efficiency": 0.95}})
    assert untyped["gearbox"] == {**STEPPED, "efficiency": 0.95}


def test_the_cvt_config_is_the_parallel_car_with_another_gearbox():
    cvt = load_study_data(CFG / "phev_parallel_cvt.yaml")
    base = load_study_data(CFG / "phev_parallel.yaml")
    own = yaml.safe_load((CFG / "phev_parallel_cvt.yaml").read_text())
    assert own["extends"] == "phev_parallel.yaml"
    assert cvt["components"]["gearbox"] == own["components"]["gearbox"]
    assert "ratios" not in cvt["components"]["gearbox"]
    # everything else is the base study's, but the name, the description and the engine
    # inertia the CVT's free engine speed needs
    expect = copy.deepcopy(base)
    expect["components"]["gearbox"] = own["components"]["gearbox"]
    expect["components"]["engine"]["inertia_kgm2"] = own["components"]["engine"]["inertia_kgm2"]
    expect["name"], expect["description"] = own["name"], own["description"]
    assert cvt == expect
    study = build_study(cvt, file=str(CFG / "phev_parallel_cvt.yaml"), base_dir=CFG)
    assert study.components["gearbox"].type == "cvt"
