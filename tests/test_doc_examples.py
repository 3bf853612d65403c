"""Every shell and Python example of README.md and docs/*.md runs, and the site builds.

The fenced code blocks are read from the pages. Their tag says what happens to them:

- ``python``: run as a script (``python block.py``) in a fresh interpreter;
- ``sh`` / ``bash``, and the ``$ `` lines of ``console``: run by bash, ``hevstudy ...`` through
  the real CLI (``python -m hevstudy.cli.app``), ``python`` as this interpreter;
- anything else (``yaml``, ``text``, ``csv``, ...) is not run; a block with no tag fails
  ``test_every_block_is_tagged``, so nothing is left out without the page saying so.

A page's examples run in order in one folder (a tmp dir with the repo's configs/, cycles/,
tests/ and benchmarks/ linked in), so a block that reads a results folder gets it from the
block before it on the same page. A Python block that is a fragment (names defined elsewhere on
the page, a signature) is marked in the page by ``<!-- not run: WHY -->`` on the line before
its fence; a shell block that cannot run is tagged ``text`` in the page instead.

Examples that solve a whole shipped study are too slow for the suite: STAND_INS substitutes
the study by a small one of the same kind (same topology and method, a short cycle), in the
text of that page's blocks, before they run. To run a page's examples as written, empty its
STAND_INS entry. Pages whose examples stay slow with their stand-in are marked ``slow`` (SLOW,
with the reason; .ci/run runs them).

The CLI lines of every block (tagged ``text`` and ``yaml`` too: synopses, CI steps) name
commands and options the CLI has (``test_cli_lines_use_real_commands_and_options``).
"""

from __future__ import annotations

import contextlib
import os
import re
import shlex
import signal
import socket
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

RUN_TAGS = {"python", "sh", "bash", "console"}
NOT_RUN_TAGS = {"text", "yaml", "csv", "json", "toml", "latex"}

#: a whole example's wall time on the loaded 2-core machine is a few seconds to 30 s; a hang
#: (a worker waiting on a lock, a scheduler without workers) fails the page instead
BLOCK_TIMEOUT_S = 900

# A small parallel plug-in car with phev_parallel_sweep.yaml's sweep: WLTC class 1 (1022 s)
# once, an hour parked and charging after it, one engine-on threshold (10 kW: what the search
# over [10, 1000] kW picked for each of the api.md example's three fuel prices, the same
# answers, measured 2026-12-25; one convex solve a job instead of two). The examples that
# override the sweep get 3 jobs of about 1 s (a job of the shipped commuter day: about 50 s).
PHEV_SWEEP_SMALL = """\
extends: configs/phev_parallel_sweep.yaml
name: phev-parallel-sweep
cycle:
  name: wltc_class1
  repeat: 1
  parking: [{at_s: 1022, duration_s: 3600, charging: true, dt_s: 600}]
solver: {engine_on_thresholds_kw: [10]}
"""


#: {page: {text in the page's blocks: what runs instead}}; see the module docstring
STAND_INS: dict[str, dict[str, str]] = {
    # the 36-job sweep of Figures 13-15 on its 17-hour commuter day: 160 s for the 3 jobs of the
    # example on the loaded machine; the small car: 21 s (10 s at its one threshold, load 4)
    "docs/api.md": {"configs/phev_parallel_sweep.yaml": "phev_parallel_sweep_small.yaml"},
    # the city bus's first scenario: 69 s for the two solves; the tiny series car: 9 s. Its
    # engine must come on below the bus's 64 kW threshold (at 64 kW it never does, and its
    # battery alone cannot drive the cycle: InfeasibleDesign); at 10 kW it does
    # the multi-machine Dask recipe on this one machine: the scheduler and the workers in the
    # background (the shell ends them), on 127.0.0.1 at a free port; the sweep (36 jobs of a
    # convex sweep) by tests' 5-job convex sweep of a fraction of a second a job
    "docs/studies.md": {
        "dask scheduler --port 8786": "dask scheduler --host 127.0.0.1 --port $DASK_PORT "
        "--no-dashboard &",
        "--nthreads 1": "--nthreads 1 &",
        "SCHEDULER:8786": "127.0.0.1:$DASK_PORT",
        "configs/phev_parallel_sweep.yaml": "tests/data/studies/series_sweep_shard.yaml",
    },
    "docs/convex.md": {
        "configs/city_bus_buffers.yaml": "tests/data/studies/series_min.yaml",
        "thresholds_w=[64e3,": "thresholds_w=[10e3,",
    },
}

#: pages whose examples take minutes even so: {page: why}
SLOW: dict[str, str] = {
    "docs/ecms.md": "the shipped ECMS study (convex, ECMS and the 401 x 101 DP on WLTC 3b and "
    "UDDS) and benchmarks/ecms_compare.py, the source of the page's table: 107 s for both on the "
    "loaded 2-core machine",
    "docs/studies.md": "its one example starts a Dask scheduler and a worker process beside the "
    "run: 20.6 s on the loaded 2-core machine (2026-12-25), most of it Dask starting and "
    "stopping; the Dask executor stays in the fast lane with "
    "tests/test_studies.py::test_dask_local_cluster",
}

#: shell blocks not run, each with the reason: {(page, the block's first line): why}.
#: test_not_run_blocks_exist keeps the list honest when a page changes.
NOT_RUN: dict[tuple[str, str], str] = {
    (
        "README.md",
        "python3 -m venv .venv && .venv/bin/pip install -q . && .venv/bin/hevstudy run "
        "configs/city_bus_buffers.yaml --out out/city_bus",
    ): "the Quick start installs into .venv and runs the test suite: .ci/run runs its test "
    "command (and the install) itself",
    (
        "README.md",
        ".venv/bin/ruff check hevstudy tests benchmarks && .venv/bin/ruff format --check "
        "hevstudy tests benchmarks && .venv/bin/mypy hevstudy",
    ): ".ci/run's checks (test_readme_checks_are_those_of_ci_run)",
    (
        "README.md",
        ".venv/bin/python -m pytest -q -n 2 --dist loadgroup -m slow",
    ): "the slow lane, which .ci/run runs after the Quick start's fast lane",
}


@dataclass(frozen=True)
class Block:
    page: str  # relative to the repo
    line: int  # of the opening fence, 1-based
    tag: str
    text: str
    not_run: str | None  # the reason of a "<!-- not run: ... -->" mark before the fence

    @property
    def where(self) -> str:
        return f"{self.page}:{self.line}"


FENCE = re.compile(r"^(\s*)(`{3,})\s*([\w+-]*)")
NOT_RUN_MARK = re.compile(r"<!--\s*not run:\s*(.+?)\s*-->")


def read_blocks(path: Path) -> list[Block]:
    rel = path.relative_to(ROOT).as_posix()
    lines = path.read_text(encoding="utf-8").splitlines()
    out: list[Block] = []
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, ticks, tag = len(m.group(1)), m.group(2), m.group(3)
        mark = NOT_RUN_MARK.search(lines[i - 1]) if i else None
        start, body = i, []
        i += 1
        while i < len(lines) and not lines[i].strip().startswith(ticks):
            body.append(lines[i][indent:])
            i += 1
        out.append(
            Block(rel, start + 1, tag, "\n".join(body) + "\n", mark.group(1) if mark else None)
        )
        i += 1
    return out


BLOCKS = [b for page in PAGES for b in read_blocks(page)]


def page_block(page: str, start: str) -> str:
    """The text of the block of ``page`` that starts with ``start``."""
    return next(b.text for b in BLOCKS if b.page == page and b.text.startswith(start))


#: files written into the page's folder before its examples run: {page: {path: text}}
FILES: dict[str, dict[str, str]] = {
    "docs/api.md": {"phev_parallel_sweep_small.yaml": PHEV_SWEEP_SMALL},
    # the reader's own log that cycles.md loads: the page's example of the CSV format
    "docs/cycles.md": {
        "logs/commute.csv": page_block("docs/cycles.md", "# name: My route\n# source")
    },
}


def first_line(block: Block) -> str:
    return next((ln.strip() for ln in block.text.splitlines() if ln.strip()), "")


def runnable(block: Block) -> bool:
    return (
        block.tag in RUN_TAGS
        and block.not_run is None
        and (block.page, first_line(block)) not in NOT_RUN
    )


RUN_PAGES = sorted({b.page for b in BLOCKS if runnable(b)})


def test_every_block_is_tagged():
    """A block without a tag, or with one the test does not know, would be skipped silently."""
    bad = [b.where for b in BLOCKS if b.tag not in RUN_TAGS | NOT_RUN_TAGS]
    assert not bad, f"blocks with no (or an unknown) language tag: {bad}"


def test_not_run_blocks_exist():
    blocks = {(b.page, first_line(b)) for b in BLOCKS if b.tag in RUN_TAGS}
    assert set(NOT_RUN) <= blocks, set(NOT_RUN) - blocks
    marked = [b for b in BLOCKS if b.not_run is not None]
    assert all(b.tag == "python" for b in marked), [b.where for b in marked]
    for page, subs in STAND_INS.items():
        text = (ROOT / page).read_text(encoding="utf-8")
        assert all(old in text for old in subs), (page, subs)


def test_readme_checks_are_those_of_ci_run():
    """The README's lint command is what .ci/run checks, so it needs no run of its own here."""
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    line = next(key[1] for key in NOT_RUN if key[1].startswith(".venv/bin/ruff"))
    for check in line.split(" && "):
        assert f'"{check}' in ci, check


@pytest.fixture
def workspace(tmp_path):
    for name in ("configs", "cycles", "tests", "benchmarks"):
        (tmp_path / name).symlink_to(ROOT / name, target_is_directory=True)
    return tmp_path


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), *filter(None, [env.get("PYTHONPATH")])])
    env["MPLBACKEND"] = "Agg"  # the examples' plots draw without a display
    env["HEVSTUDY_PY"] = sys.executable
    env["DASK_PORT"] = str(free_port())
    return env


SHELL_PRELUDE = """\
set -euo pipefail
hevstudy() { "$HEVSTUDY_PY" -m hevstudy.cli.app "$@"; }
python() { "$HEVSTUDY_PY" "$@"; }
dask() { "$HEVSTUDY_PY" -m dask "$@"; }
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def run_block(block: Block, cwd: Path, text: str) -> None:
    if block.tag == "python":
        script = cwd / f"example_{block.line}.py"
        script.write_text(text, encoding="utf-8")
        cmd = [sys.executable, script.name]
    else:
        if block.tag == "console":
            text = "\n".join(ln[2:] for ln in text.splitlines() if ln.startswith("$ ")) + "\n"
        cmd = ["bash", "-c", SHELL_PRELUDE + text]
    out, err = cwd / f"example_{block.line}.out", cwd / f"example_{block.line}.err"
    # a session of its own, and files not pipes: what the block started in the background (a
    # Dask scheduler and workers) neither holds the output open nor outlives the block
    with out.open("w") as fo, err.open("w") as fe:
        proc = subprocess.Popen(
            cmd, cwd=cwd, env=_env(), stdout=fo, stderr=fe, text=True, start_new_session=True
        )
        try:
            code = proc.wait(timeout=BLOCK_TIMEOUT_S)
        finally:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
    assert code == 0, (
        f"{block.where} ({block.tag}) exited {code}\n--- block:\n{text}"
        f"--- stdout:\n{out.read_text()[-3000:]}\n--- stderr:\n{err.read_text()[-3000:]}"
    )


@pytest.mark.parametrize(
    "page",
    [pytest.param(p, marks=[pytest.mark.slow] if p in SLOW else []) for p in RUN_PAGES],
)
def test_page_examples_run(page, workspace):
    for path, text in FILES.get(page, {}).items():
        (workspace / path).parent.mkdir(parents=True, exist_ok=True)
        (workspace / path).write_text(text, encoding="utf-8")
    for block in (b for b in BLOCKS if b.page == page and runnable(b)):
        text = block.text
        for old, new in STAND_INS.get(page, {}).items():
            text = text.replace(old, new)
        run_block(block, workspace, text)


# -------------------------------------------------------------------------------------------
# CLI lines in every block, run or not: real commands and options
# -------------------------------------------------------------------------------------------


def command_tree() -> dict[str, list[str]]:
    """The CLI's command tree from the real app: {"run": [options], "cycles show": [...], ...}.
    In this process: the tree is the app's, whichever interpreter imports it (a fresh one cost
    about 1 s of CPU for its imports)."""
    import typer.main

    from hevstudy.cli.app import app

    def walk(cmd, prefix: str, out: dict[str, list[str]]) -> None:
        # a group has commands (typer's click may be its own copy)
        if hasattr(cmd, "commands"):
            for name, sub in cmd.commands.items():
                walk(sub, (prefix + " " + name).strip(), out)
        else:
            out[prefix] = sorted(o for p in cmd.params for o in (*p.opts, *p.secondary_opts))

    tree: dict[str, list[str]] = {}
    walk(typer.main.get_command(app), "", tree)
    return tree


#: ``hevstudy`` where a command starts: a line (a prompt, a CI step's ``run:``), after ``&&``,
#: ``|`` or ``;``, or a venv's ``bin/``; not an argument (``ruff check hevstudy tests``)
CLI_LINE = re.compile(r"(?:^\s*(?:\$\s+|-\s+run:\s+)?|(?:&&|\||;)\s+|bin/)hevstudy\s+([a-z].*)")


def cli_lines() -> list[tuple[Block, str]]:
    out = []
    for b in BLOCKS:
        if b.tag == "python":
            continue
        for ln in b.text.splitlines():
            for m in CLI_LINE.finditer(ln):
                # one command: up to a pipe, an && or a comment
                out.append((b, re.split(r"\s(?:\||&&|;|#)\s", m.group(1))[0]))
    return out


def test_cli_lines_use_real_commands_and_options():
    tree = command_tree()
    lines = cli_lines()
    assert len(lines) >= 20  # README's synopsis, the CI workflows' steps, ...
    bad = []
    for block, line in lines:
        words = shlex.split(line.replace("[", " ").replace("]", " "), comments=True)
        cmd = next((c for c in (" ".join(words[:2]), words[0]) if c in tree), None)
        if cmd is None:
            bad.append(f"{block.where}: no command in {line!r}")
            continue
        for word in words:
            opt = word.split("=", 1)[0]
            if re.fullmatch(r"--?[a-z][\w-]*", opt) and opt not in tree[cmd]:
                bad.append(f"{block.where}: {cmd} has no option {opt} ({line!r})")
    assert not bad, "\n".join(bad)


# -------------------------------------------------------------------------------------------
# the site
# -------------------------------------------------------------------------------------------


#: the HTML the pages use on purpose, outside code
HTML_OK = ("<!--", "<br", "<sub", "<sup", "<img", "<a ", "</")


def test_no_text_is_taken_for_html():
    """``x = <E_B, g, e>`` outside code is an HTML tag to Markdown: the site would show
    ``x = `` (the forge's renderer hides it too); such text goes in backticks."""
    bad = []
    for page in PAGES:
        text = re.sub(r"^\s*```.*?^\s*```", "", page.read_text(encoding="utf-8"), flags=re.S | re.M)
        text = re.sub(r"`[^`]*`", "", text)  # a code span may go on over a line break
        bad += [
            f"{page.name}: {m.group(0)}"
            for m in re.finditer(r"<[A-Za-z/][^>\n]*>", text)
            if not m.group(0).startswith(HTML_OK)
        ]
    assert not bad, bad


def test_site_builds_without_a_warning(tmp_path):
    """``mkdocs build --strict`` (mkdocs.yml turns broken links and anchors into warnings):
    every page in the nav, the API reference generated from the docstrings."""
    env = _env() | {"NO_MKDOCS_2_WARNING": "1"}  # mkdocs-material's banner about MkDocs 2
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    assert "WARNING" not in done.stderr, done.stderr[-5000:]
    ref = (tmp_path / "reference" / "index.html").read_text(encoding="utf-8")
    for name in ("load_study", "run", "open_results", "Results"):
        assert f'id="hevstudy.api.{name}"' in ref, name
    # every figure of docs/figures is shown on a page of the site
    pages = "".join(p.read_text(encoding="utf-8") for p in (tmp_path).rglob("index.html"))
    for png in sorted((ROOT / "docs" / "figures").glob("*.png")):
        assert (tmp_path / "figures" / png.name).is_file(), png.name
        assert f'src="{png.name}"' in pages or f'/{png.name}"' in pages, png.name
