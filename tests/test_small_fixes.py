"""Smaller findings of issue 22, each through the real CLI: a flag that was silently ignored,
a DP message that did not tell the truth, errors that did not name the study file, and numba's
cache inside the package folder."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from tests.test_hostile_inputs import GOOD, ROOT, assert_bad_input


def write_study(tmp_path: Path, data: dict, name: str = "study.yaml") -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


# -------------------------------------------------------------------------------------------
# solver.rule_based: only the one-buffer series DP has a baseline; elsewhere it was ignored
# silently
# -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("study", "sets", "fragment"),
    [
        ("tests/data/studies/series_plugin_min.yaml", ["method=dp"], "charger"),
        ("tests/data/studies/series_min.yaml", [], "method convex"),
        ("configs/phev_parallel.yaml", ["method=dp"], "the parallel DP"),
        ("configs/p2_hev_nedc_dp.yaml", [], "the parallel DP"),  # the P2 study on the model
    ],
)
def test_rule_based_without_a_baseline_is_refused(cli, study, sets, fragment):
    args = [a for s in [*sets, "solver.rule_based=true"] for a in ("--set", s)]
    code, out, err = cli("validate", ROOT / study, *args)
    assert_bad_input(code, out, err, ROOT / study, "solver.rule_based", fragment, "docs/dp.md")


def test_rule_based_stays_valid_where_there_is_a_baseline(cli):
    code, _, err = cli("validate", ROOT / "configs" / "series_racing_dp.yaml")
    assert code == 0, err
    # ... and on any one-buffer series study without a charger (the series model DP's)
    study = ROOT / "tests" / "data" / "studies" / "series_min.yaml"
    code, _, err = cli("validate", study, "--set", "method=dp", "--set", "solver.rule_based=true")
    assert code == 0, err


# -------------------------------------------------------------------------------------------
# a DP that ends below its start (the top grid step) says so and corrects its fuel
# -------------------------------------------------------------------------------------------


def test_dp_below_its_start_says_so_and_corrects_the_fuel(cli, tmp_path):
    import json

    d = copy.deepcopy(GOOD)
    d["method"] = "dp"
    # a start at the top of the window (soc_max 0.8): on 31 SOC points the final window is the
    # top grid step [0.78, 0.8] (step 0.6 / 30), and the DP ends inside it, below 0.8
    d["components"]["battery"]["soc_initial"] = 0.8
    d["solver"] = {"soc_points": 31, "control_points": 11}
    d["prices"] = {"fuel_eur_per_l": 1.6}
    p = write_study(tmp_path, d)
    code, _, err = cli("run", p, "--out", tmp_path / "out")
    assert code == 0, err
    job = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    final = job["final_soc_battery"]
    assert 0.78 - 1e-9 <= final < 0.8
    assert job["final_shortfall_soc"] == pytest.approx(0.8 - final)
    # main said "ends at or above it" and reported only the fuel burnt
    assert "ends at or above it" not in job["message"]
    assert f"it ends at SOC {final:.4g}" in job["message"]
    assert "below its start 0.8" in job["message"]
    assert job["terminal"] in job["message"]
    # no charger: the shortfall is bought back at fuel's price (the EGU's best fuel per stored
    # joule), so its cost over the fuel price is its equivalent fuel [L], per 100 km
    extra_l = job["final_shortfall_eur"] / 1.6 * 1e5 / job["distance_m"]
    assert extra_l > 0
    assert job["fuel_l_per_100km_soc_corrected"] == pytest.approx(
        job["fuel_l_per_100km"] + extra_l, rel=1e-12
    )


# -------------------------------------------------------------------------------------------
# numba's cache in a per-user folder, not in the package (hevstudy/jit_cache.py)
# -------------------------------------------------------------------------------------------

PROBE = """
import json
from hevstudy import jit_cache
from hevstudy.dp import kernels as K
r = K.transition(0, 0.5, 0.1, 1.0, 0.1, 0.1, 1.0, 10.0, 10.0, 0.01)
st = K.transition.stats
print(json.dumps({"dir": jit_cache.CACHE_DIR, "package": jit_cache.__file__, "path": K.transition._cache._cache_path,
                  "hits": sum(st.cache_hits.values()), "misses": sum(st.cache_misses.values()),
                  "next": float(r[0])}))
"""


def _probe(env: dict[str, str], package_root: Path = ROOT) -> dict:
    import json
    import os
    import subprocess
    import sys

    drop = ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME", "HEVSTUDY_NUMBA_CACHE_DIR")
    full = {k: v for k, v in os.environ.items() if k not in drop}
    full.update(env, PYTHONPATH=str(package_root))
    done = subprocess.run(
        [sys.executable, "-c", PROBE],
        capture_output=True,
        text=True,
        env=full,
        timeout=300,
        cwd=package_root,  # "-c" puts the working folder first on the path
    )
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    # additive kind: x' = x + drive = 0.5 + 0.1
    assert out["next"] == pytest.approx(0.6)
    return out


def test_numba_cache_is_per_user_and_reused(tmp_path):
    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    first = _probe(env)
    assert first["dir"] == str(tmp_path / "xdg" / "hevstudy" / "numba")
    assert first["path"].startswith(first["dir"])
    assert first["misses"] == 1 and first["hits"] == 0  # compiled, and written there
    assert list(Path(first["path"]).glob("kernels.transition-*.nbi"))
    second = _probe(env)
    assert second["hits"] == 1 and second["misses"] == 0  # a second process does not compile
    # nothing of this kernel's was written beside the source (numba's default)
    line = Path(first["path"]).glob("kernels.transition-*.nbi").__next__().name.split("-")[1]
    assert not list((ROOT / "hevstudy" / "dp" / "__pycache__").glob(f"kernels.transition-{line}"))


def _package_copy(dest: Path) -> Path:
    """The package's sources (no compiled files) in ``dest``/hevstudy, as a fresh clone has it."""
    import shutil

    shutil.copytree(
        ROOT / "hevstudy", dest / "hevstudy", ignore=shutil.ignore_patterns("__pycache__")
    )
    return dest


def test_numba_cache_is_shared_by_clones_of_the_same_code(tmp_path):
    """A fresh clone at another path loads the kernels an earlier clone compiled (CI clones
    for every run; before, each clone compiled them again into a folder named by its path:
    configs/dpm_parallel_hev_jn1015.yaml 26.2 s in the first copy, 3.4 s in a second,
    measured), and a clone whose numba modules differ
    compiles its own, in its own folder (jit_cache.PackageLocator)."""
    from hevstudy.jit_cache import package_kernel_hash

    env = {"XDG_CACHE_HOME": str(tmp_path / "xdg")}
    one, two = _package_copy(tmp_path / "one"), _package_copy(tmp_path / "two")
    first = _probe(env, one)
    assert first["package"] == str(one / "hevstudy" / "jit_cache.py")  # the copy's code
    assert first["misses"] == 1 and first["hits"] == 0
    second = _probe(env, two)
    assert second["hits"] == 1 and second["misses"] == 0  # not compiled again
    assert second["path"] == first["path"]
    # filed by the code: hevstudy-<hash over the numba modules>/dp under the user's folder
    digest = package_kernel_hash(one / "hevstudy")
    assert first["path"] == str(
        tmp_path / "xdg" / "hevstudy" / "numba" / f"hevstudy-{digest}" / "dp"
    )
    assert digest == package_kernel_hash(ROOT / "hevstudy")
    # any numba module changed: another hash, so another folder and a compile of its own
    # (kernels_nd's kernels call kernels' and must not load against an older callee)
    three = _package_copy(tmp_path / "three")
    with open(three / "hevstudy" / "dp" / "kernels_nd.py", "a") as f:
        f.write("\n# changed\n")
    assert package_kernel_hash(three / "hevstudy") != digest
    third = _probe(env, three)
    assert third["misses"] == 1 and third["hits"] == 0
    assert third["path"] != first["path"]
    # a module that compiles nothing does not take part (editing it keeps the compiled
    # kernels): dp/engine.py imports numba only to set its threads
    four = _package_copy(tmp_path / "four")
    assert b"import numba" in (four / "hevstudy" / "dp" / "engine.py").read_bytes()
    for name in ("errors.py", "dp/engine.py"):
        with open(four / "hevstudy" / name, "a") as f:
            f.write("\n# changed\n")
    assert package_kernel_hash(four / "hevstudy") == digest


def test_old_kernel_folders_are_pruned_when_a_new_one_starts(tmp_path):
    """Each kernel edit makes a new hevstudy-<hash> folder (15-30 MB): beside a new one the
    eight most recently written others stay, older ones go; other folders are not touched."""
    import os

    from hevstudy.jit_cache import KEEP_KERNEL_FOLDERS, prune_kernel_folders

    assert KEEP_KERNEL_FOLDERS == 8
    for i in range(12):
        folder = tmp_path / f"hevstudy-{i:02d}"
        (folder / "dp").mkdir(parents=True)
        (folder / "dp" / "k.nbi").write_bytes(b"x")
        os.utime(folder, (1000.0 + i, 1000.0 + i))  # 11 the newest
    (tmp_path / "dp_0123abcd").mkdir()  # numba's own path-named folder: not ours to remove
    removed = prune_kernel_folders(tmp_path, "hevstudy-new")
    assert sorted(p.name for p in removed) == [f"hevstudy-{i:02d}" for i in range(4)]
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["dp_0123abcd"] + [f"hevstudy-{i:02d}" for i in range(4, 12)]
    assert prune_kernel_folders(tmp_path, "hevstudy-new") == []  # nothing more to remove


def test_numba_cache_falls_back_when_the_folder_cannot_be_made(tmp_path):
    # a file where the cache folder would go: it cannot be created, not even by root
    blocker = tmp_path / "not_a_folder"
    blocker.write_text("")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    out = _probe({"XDG_CACHE_HOME": str(blocker), "TMPDIR": str(tmp)})
    assert out["dir"] is not None and out["dir"].startswith(str(tmp / "hevstudy-numba-"))
    assert out["path"].startswith(out["dir"])


def test_numba_cache_dir_the_user_sets_is_kept(tmp_path):
    mine = tmp_path / "mine"
    out = _probe({"NUMBA_CACHE_DIR": str(mine), "XDG_CACHE_HOME": str(tmp_path / "xdg")})
    assert out["dir"] is None  # left to numba
    assert out["path"].startswith(str(mine))
    assert not (tmp_path / "xdg").exists()


def test_parallel_dp_below_its_start_with_a_charger_corrects_the_electricity(cli, tmp_path):
    import json

    study = ROOT / "configs" / "phev_parallel.yaml"
    sets = [
        "method=dp",
        "components.battery.soc_initial=0.8",  # = soc_max: the top grid step [0.78, 0.8]
        "solver.soc_points=31",
        "solver.control_points=11",
        "components.battery.scale=1",
        "components.motor.scale=1",
        "components.engine.scale=1",
    ]
    args = [a for s in sets for a in ("--set", s)]
    code, _, err = cli("run", study, *args, "--out", tmp_path / "out")
    assert code == 0, err
    job = json.loads((tmp_path / "out" / "results.json").read_text())["jobs"][0]
    assert job["final_soc_battery"] < 0.8
    assert "below its start 0.8" in job["message"]
    # a charger buys the shortfall back: its cost over the study's 0.15 EUR/kWh is the plug
    # energy [kWh], per 100 km
    extra_kwh = job["final_shortfall_eur"] / 0.15 * 1e5 / job["distance_m"]
    assert extra_kwh > 0
    assert job["electricity_kwh_per_100km_soc_corrected"] == pytest.approx(
        job["electricity_kwh_per_100km"] + extra_kwh, rel=1e-12
    )
    assert "fuel_l_per_100km_soc_corrected" not in job
