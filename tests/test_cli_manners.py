"""CLI manners (issue 14): one --json everywhere, choices, --only/--filter, failed jobs' messages
in the report, `compare`, units kept in every terminal table."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import typer
import yaml

ROOT = Path(__file__).resolve().parent.parent
SERIES_MIN = ROOT / "tests" / "data" / "studies" / "series_min.yaml"


def _study(tmp: Path) -> Path:
    """The minimal series study on JN10-15, two jobs (SOC floor 0.2 and 0.3)."""
    data = yaml.safe_load(SERIES_MIN.read_text())
    data["cycle"] = {"name": "jn1015"}
    data["sweep"] = {"grid": {"components.battery.soc_min": [0.2, 0.3]}}
    path = tmp / "study.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """(study, out, first run's stdout, second's): job soc_min=0.2 solved by `run --only`, then
    asked for again (taken from the store), both with --json. One solve in all."""
    from hevstudy.cli.app import app
    from hevstudy.cli.output import guarded

    tmp = tmp_path_factory.mktemp("manners")
    study, out = _study(tmp), tmp / "out"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = guarded(
            app, ["run", str(study), "--out", str(out), "--only", "soc_min=0.2", "--json", "-q"]
        )
    assert code == 0
    first = buf.getvalue()
    buf2 = io.StringIO()
    with contextlib.redirect_stdout(buf2):
        code = guarded(
            app, ["run", str(study), "--out", str(out), "--filter", "soc_min=0.2", "--json", "-q"]
        )
    assert code == 0
    return study, out, first, buf2.getvalue()


def test_every_command_has_the_one_json_option():
    from hevstudy.cli.app import app

    root = typer.main.get_command(app)
    seen = []

    def walk(cmd, path):
        subs = getattr(cmd, "commands", None)
        if subs:
            for name, sub in subs.items():
                walk(sub, [*path, name])
            return
        opts = {o for p in cmd.params for o in getattr(p, "opts", [])}
        assert "--json" in opts, " ".join(path)
        seen.append(" ".join(path))

    walk(root, [])
    assert {"run", "plan", "validate", "report", "plot", "compare", "schema"} <= set(seen)
    assert {"cycles list", "cycles show"} <= set(seen)


def test_run_json_is_results_on_stdout_alone(solved):
    _study_file, out, first, second = solved
    one = json.loads(first)  # stdout is nothing but the JSON document
    assert [r["name"] for r in one["jobs"]] == ["soc_min=0.2"]
    assert one["jobs"][0]["status"] == "optimal"
    again = json.loads(second)
    assert again["skipped"] == 1  # soc_min=0.2 came from the store
    assert again["jobs"] == one["jobs"]
    assert again["jobs"] == json.loads((out / "results.json").read_text())["jobs"]


def test_plan_only_and_filter(cli, tmp_path):
    study = _study(tmp_path)
    code, out, err = cli("plan", study, "--json")
    assert code == 0, err
    jobs = json.loads(out)["jobs"]
    first = jobs[0]["id"]
    code, out, _ = cli("plan", study, "--only", first, "--json")
    assert [j["id"] for j in json.loads(out)["jobs"]] == [first]
    code, out, _ = cli("plan", study, "--filter", "soc_min=0.3", "--json")
    assert [j["name"] for j in json.loads(out)["jobs"]] == ["soc_min=0.3"]
    code, out, _ = cli(
        "plan", study, "--filter", "components.battery.soc_min=0.30000000001", "--json"
    )
    assert [j["name"] for j in json.loads(out)["jobs"]] == ["soc_min=0.3"]  # 1e-9 relative
    code, _out, err = cli("plan", study, "--only", "nope")
    assert code == 2 and "'nope'" in err and "soc_min=0.2" in err
    code, _out, err = cli("plan", study, "--filter", "soc_max=0.8")
    assert code == 2 and "is not a field that varies" in err
    code, _out, err = cli("plan", study, "--filter", "soc_min=0.25")
    assert code == 2 and "no job matches" in err


def test_choices_are_checked(cli, tmp_path, solved):
    _s, out, _a, _b = solved
    code, _o, err = cli("run", _study(tmp_path), "--executor", "threads")
    assert code == 2 and "threads" in err
    code, _o, err = cli("report", out, "--format", "docx")
    assert code == 2 and "docx" in err
    code, o, _e = cli("report", out, "--json")
    assert code == 0 and json.loads(o)[0]["key"] == "summary"


def test_report_shows_each_failed_jobs_message(cli, tmp_path, solved):
    _s, out, _a, _b = solved
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    data = json.loads((bad / "results.json").read_text())
    data["jobs"].append(
        dict(
            data["jobs"][0],
            id="x1",
            name="soc_min=0.3",
            status="infeasible",
            message="motor too small at t = 42 s",
        )
    )
    (bad / "results.json").write_text(json.dumps(data))
    code, o, err = cli("report", bad, "--format", "md")
    assert code == 0, err
    assert "Jobs without a result, and why" in o
    assert "| soc_min=0.3 | convex | infeasible | motor too small at t = 42 s |" in o
    code, o, _ = cli("report", out, "--format", "md")
    assert "without a result" not in o


def test_compare_matches_by_id_then_name(cli, tmp_path, solved):
    _s, out, _a, _b = solved
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(out, a)
    shutil.copytree(out, b)
    data = json.loads((a / "results.json").read_text())
    data["jobs"].append(dict(data["jobs"][0], id="other0000000", name="soc_min=0.3"))
    (a / "results.json").write_text(json.dumps(data))
    rec0, rec1 = data["jobs"]
    total0 = rec0["costs_eur_per_100km"]["total"]
    rec0 = dict(rec0, costs_eur_per_100km=dict(rec0["costs_eur_per_100km"], total=total0 + 0.5))
    rec1 = dict(rec1, id="renamed00000")  # the input changed: matched by name
    (b / "results.json").write_text(json.dumps({"study": data["study"], "jobs": [rec0, rec1]}))
    code, o, err = cli("compare", a, b, "--json")
    assert code == 0, err
    res = json.loads(o)
    assert [m["by"] for m in res["matched"]] == ["id", "name"]
    (diff,) = res["differences"]
    assert diff["job"] == "soc_min=0.2" and diff["quantity"] == "total cost [EUR/100km]"
    assert diff["difference"] == pytest.approx(0.5, rel=1e-9)
    assert diff["relative"] == pytest.approx(0.5 / total0, rel=1e-9)
    code, o, _ = cli("compare", a, b)
    assert code == 0 and "total cost [EUR/100km]" in o and "1 by name" in o


def test_terminal_tables_keep_their_units(cli, solved):
    code, o, _ = cli("cycles", "list")
    assert code == 0 and "duration [s]" in o and "max [km/h]" in o
    _s, out, _a, _b = solved
    code, o, _ = cli("report", out)
    assert "[EUR/100km]" in o and "[L/100km]" in o


def test_api_run_only_and_filters(tmp_path, solved):
    """The API's only/filters select as the CLI's; the selected job is in the store already, so
    nothing is solved here."""
    import hevstudy
    from hevstudy.errors import ConfigError

    study, out, _a, _b = solved
    copy = tmp_path / "out"
    shutil.copytree(out, copy)
    res = hevstudy.run(study, out=copy, filters=["soc_min=0.2"])
    assert [r["name"] for r in res.records] == ["soc_min=0.2"]
    with pytest.raises(ConfigError, match="no job matches"):
        hevstudy.run(study, out=copy, only=["soc_min=0.2"], filters=["soc_min=0.3"])
