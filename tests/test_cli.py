"""The ``coopdrive`` command line: preset listings, --json, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from coopdrive.cli import main
from coopdrive.config import preset_names


@pytest.mark.parametrize("command, kind", [("scenarios", "envs"), ("agents", "agents")])
def test_listing_matches_the_preset_folder(command, kind, capsys):
    assert main([command, "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    report = json.loads(lines[-1])
    assert [p["name"] for p in report["presets"]] == preset_names(kind)
    assert all(p["summary"] for p in report["presets"]), "every preset needs a one-line summary"
    assert lines[0].split() == ["name", "summary"]
    assert len(lines) == 2 + len(preset_names(kind))


def test_show_unknown_preset_is_a_one_line_error(capsys):
    assert main(["scenarios", "--show", "no-such-place"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: no envs preset named 'no-such-place'")


def test_console_script_help_lists_commands():
    out = subprocess.run(
        [sys.executable, "-m", "coopdrive.cli", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for command in ("scenarios", "agents", "sdsm"):
        assert command in out
