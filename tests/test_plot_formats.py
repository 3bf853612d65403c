"""``hevstudy plot --format``: the figures in the formats asked for only (issue 27 item 4: the
tests that read PNGs render no PDF, which is about half of the saving time), the three of them
without it."""

from __future__ import annotations

import contextlib
import json
import shutil
from pathlib import Path

import pytest

from tests.conftest import DATA

#: one convex job of the minimal series study: SOC, power, maps and engine-point figures
MIN = DATA / "studies" / "series_min.yaml"


@pytest.fixture(scope="module")
def solved(series_min_solved) -> Path:
    """``hevstudy run`` of MIN: the session's run (tests/conftest.py); ``_plot`` copies it."""
    return series_min_solved


def _plot(solved: Path, into: Path, *args: str) -> tuple[list[Path], Path]:
    """``plot`` into a copy of the solved folder (nothing left from another test's figures):
    the files the JSON names, and the plots folder."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    out = into / "out"
    shutil.copytree(solved, out, ignore=shutil.ignore_patterns("plots"))
    json_file = into / "files.json"
    with json_file.open("w") as f, contextlib.redirect_stdout(f):
        code = guarded(app, ["plot", str(out), *args, "--json"])
    assert code == 0
    return [Path(p) for p in json.loads(json_file.read_text())["files"]], out / "plots"


@pytest.fixture(scope="module")
def every(solved, tmp_path_factory) -> list[Path]:
    """The files of ``plot`` without ``--format``: each figure as PNG, SVG and PDF."""
    files, plots = _plot(solved, tmp_path_factory.mktemp("every"))
    stems = {f.stem for f in files}
    assert any(s.startswith("soc_") for s in stems) and any(s.startswith("map_") for s in stems)
    assert sorted(files) == sorted(plots / f"{s}.{e}" for s in stems for e in ("png", "svg", "pdf"))
    assert sorted(plots.iterdir()) == sorted(files)
    return files


def test_format_saves_only_the_formats_asked_for(every, solved, tmp_path):
    stems = {f.stem for f in every}
    files, plots = _plot(solved, tmp_path / "png", "--format", "png")
    assert sorted(files) == sorted(plots / f"{s}.png" for s in stems)
    assert sorted(plots.iterdir()) == sorted(files)
    assert files[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_formats_repeat_and_keep_their_order(every, solved, tmp_path):
    # saved in png-svg-pdf order whatever the order asked, a repeat saved once
    args = ("--format", "svg", "--format", "png", "--format", "svg")
    files, plots = _plot(solved, tmp_path, *args)
    assert [f.name for f in files] == [f.name for f in every if f.suffix != ".pdf"]
    assert sorted(plots.iterdir()) == sorted(files)


def test_an_unknown_format_is_a_usage_error(cli, solved, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(solved, out, ignore=shutil.ignore_patterns("plots"))
    code, _o, err = cli("plot", out, "--format", "jpg")
    assert code == 2 and "jpg" in err and "--format" in err
    assert not (out / "plots").exists() or not any((out / "plots").iterdir())


def test_make_plots_rejects_a_format_it_cannot_save(tmp_path):
    from hevstudy.errors import ConfigError
    from hevstudy.report.plots import make_plots

    with pytest.raises(ConfigError, match="--format"):
        make_plots([], tmp_path, formats=["eps"])
    with pytest.raises(ConfigError, match="no figure format"):
        make_plots([], tmp_path, formats=[])
