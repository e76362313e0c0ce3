"""The ``coopdrive`` command line: preset listings, one naming, --json shape, one error style."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest

from coopdrive.cli import main
from coopdrive.config import preset_names


def run(argv: list[str], capsys) -> tuple[int, str, str]:
    """``coopdrive ARGV`` in this process: (exit code, stdout, stderr)."""
    try:
        code = main(argv)
    except SystemExit as e:  # argparse exits for --help and for bad flag values
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def last_json(out: str) -> dict:
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.parametrize("command, kind", [("scenarios", "envs"), ("agents", "agents")])
def test_listing_matches_the_preset_folder(command, kind, capsys):
    code, out, _ = run([command, "--json"], capsys)
    assert code == 0
    lines = out.strip().splitlines()
    report = last_json(out)
    assert report["command"] == command
    assert [p["name"] for p in report["rows"]] == preset_names(kind)
    assert all(p["summary"] for p in report["rows"]), "every preset needs a one-line summary"
    assert lines[0].split()[0] == "name" and lines[0].split()[-1] == "summary"
    assert len(lines) == 2 + len(preset_names(kind))


def test_agents_listing_shows_roles_and_short_names(capsys):
    code, out, _ = run(["agents", "--json"], capsys)
    rows = {r["name"]: r for r in last_json(out)["rows"]}
    assert rows["rsu-risk"]["role"] == "rsu" and rows["rsu-risk"]["short"] == "risk"
    assert rows["expert"]["role"] == "ego" and rows["expert"]["short"] is None
    assert any(line.split()[:3] == ["rsu-risk", "rsu", "risk"] for line in out.splitlines())


@pytest.mark.parametrize("name", ["risk", "rsu-risk"])
def test_show_takes_short_and_full_names(name, capsys):
    code, out, _ = run(["agents", "--show", name, "--json"], capsys)
    doc = last_json(out)
    assert code == 0 and doc["name"] == "rsu-risk" and doc["preset"]["role"] == "rsu"


def test_the_same_names_everywhere():
    from coopdrive.eval_cli import agents
    from coopdrive.policies.registry import agent_preset, load_agent_spec

    assert agent_preset("risk") == agent_preset("rsu-risk") == "rsu-risk"
    assert agent_preset("expert") == "expert"
    assert agents("risk, rsu-all,none") == ["rsu-risk", "rsu-all", "rsu-none"]
    assert dataclasses.asdict(load_agent_spec("risk")) == dataclasses.asdict(load_agent_spec("rsu-risk"))


@pytest.mark.parametrize("argv, message", [
    (["scenarios", "--show", "no-such-place"], "error: --show: no scenario named 'no-such-place'; available: "),
    (["agents", "--show", "no-such-agent"], "error: --show: no agent named 'no-such-agent'; available: "),
    (["eval", "--seed", "-1"], "error: --seed: got '-1', expected an integer >= 0"),
    (["eval", "--episodes", "0"], "error: --episodes: got '0', expected an integer >= 1"),
    (["eval", "--episodes", "two"], "error: --episodes: got 'two', expected an integer >= 1"),
    (["eval", "--max-steps", "0"], "error: --max-steps: got '0', expected an integer >= 1"),
    (["eval", "--episodes", "2", "--render-episode", "2"],
     "error: --render-episode: got 2, expected 0..1 (--episodes 2)"),
    (["eval", "--scenario", "mars"], "error: --scenario: no scenario named 'mars'; available: "),
    (["eval", "--rsu", "risk,telepathy"], "error: --rsu: no agent named 'telepathy'; available: "),
    (["eval", "--ego", ","], "error: --ego: got ',', expected one or more agent presets, comma-separated"),
    (["collect", "--scenario", "intersection-occluded", "--episodes", "-1", "--out", "x"],
     "error: --episodes: got '-1', expected an integer >= 1"),
    (["collect", "--scenario", "intersection-occluded", "--episodes", "1", "--workers", "0", "--out", "x"],
     "error: --workers: got '0', expected an integer >= 1"),
    (["collect", "--scenario", "intersection-occluded", "--episodes", "1", "--seed", "-3", "--out", "x"],
     "error: --seed: got '-3', expected an integer >= 0"),
    (["demo", "--episodes", "0"], "error: --episodes: got '0', expected an integer >= 1"),
    (["demo", "--seed", "x"], "error: --seed: got 'x', expected an integer >= 0"),
    (["sdsm", "size", "--objects", "0"], "error: --objects: got '0', expected an integer in 1..256"),
    (["bsm", "size", "--rate", "-1"], "error: --rate: got '-1', expected a number > 0 and <= 100"),
    (["map", "size", "--lanes", "256"], "error: --lanes: got '256', expected an integer in 1..255"),
    (["collect", "--scenario", "intersection-occluded", "--rsu", "telepathy", "--episodes", "1", "--out", "x"],
     "error: --rsu: no agent named 'telepathy'; available: "),
    (["collect", "--scenario", "atlantis", "--episodes", "1", "--out", "x"],
     "error: --scenario: no episode source is registered for scenario='atlantis'"),
    (["logs", "info"], "error: the following arguments are required: dir"),
    (["logs"], "error: the following arguments are required: {info,verify}"),
    (["logs", "info", "/no/such/log"], "error: log folder '/no/such/log' does not exist"),
    (["no-such-command"], "error: COMMAND: invalid choice: 'no-such-command'"),
])
def test_every_bad_value_is_one_error_line_naming_its_flag(argv, message, capsys):
    code, out, err = run(argv, capsys)
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), lines


def test_console_script_help_lists_commands():
    out = subprocess.run(
        [sys.executable, "-m", "coopdrive.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for command in ("scenarios", "agents", "sdsm", "eval", "collect", "logs", "demo"):
        assert command in out


def test_the_top_level_parser_imports_nothing_heavy():
    # `coopdrive --help` must answer at once: no simulator, planner, log or codec library
    code = ("import sys; from coopdrive.cli import build_parser; build_parser(); "
            "print(' '.join(m for m in ('torch', 'highway_env', 'pettingzoo', 'pyarrow', 'asn1tools', "
            "'scipy', 'matplotlib', 'pandas', 'coopdrive.environment', 'coopdrive.eval') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == ""


@pytest.mark.parametrize("argv, command", [
    (["scenarios", "--json"], "scenarios"),
    (["agents", "--json"], "agents"),
    (["sdsm", "size", "--objects", "4", "--json"], "sdsm size"),
    (["bsm", "size", "--json"], "bsm size"),
    (["map", "size", "--lanes", "4", "--json"], "map size"),
])
def test_json_shape_a_table_is_rows_of_the_same_keys(argv, command, capsys):
    # docs/cli.md: the last line is one object naming its command; a table is `rows`
    code, out, _ = run(argv, capsys)
    doc = last_json(out)
    assert code == 0 and doc["command"] == command
    rows = doc["rows"]
    assert rows and all(isinstance(r, dict) and r.keys() == rows[0].keys() for r in rows)
    assert not any(isinstance(v, list) and v and isinstance(v[0], dict) for k, v in doc.items() if k != "rows")


def test_json_shape_of_a_single_result_has_no_rows(capsys, tmp_path):
    code, out, _ = run(["agents", "--show", "expert", "--json"], capsys)
    doc = last_json(out)
    assert code == 0 and doc["command"] == "agents" and "rows" not in doc and doc["name"] == "expert"
