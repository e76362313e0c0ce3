"""``coopdrive sweep``: a tiny budget sweep in a subprocess writes its report, CSV and
figures; a sweep killed mid-run resumes to the records of an uninterrupted one; the
robustness sweep runs its axes; bad flags are named."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from coopdrive.cli import main
from coopdrive.sweep.cells import budget_cells
from coopdrive.sweep.store import SweepStore

TINY = ["--scenario", "intersection-occluded", "--rsu", "none,risk", "--budgets", "150,600", "--max-steps", "4",
        "--no-progress"]


def _sweep(*argv: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    return subprocess.run([sys.executable, "-m", "coopdrive.cli", "sweep", *argv], capture_output=True, text=True,
                          env=env, timeout=300)


def _records(folder: Path, episodes: int) -> dict:
    cells = budget_cells(["intersection-occluded"], "idm-v2x", ["rsu-none", "rsu-risk"], [150.0, 600.0])
    store = SweepStore(folder)
    return {c.key: store.episodes(c, range(episodes)) for c in cells}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    done = _sweep("budgets", *TINY, "--episodes", "2", "--out", str(out), "--json")
    assert done.returncode == 0, done.stderr
    return out, done


def test_a_tiny_budget_sweep_writes_its_outputs(tiny):
    out, done = tiny
    doc = json.loads(done.stdout.strip().splitlines()[-1])
    assert doc["command"] == "sweep budgets" and len(doc["cells"]) == 3  # none once, risk at two budgets
    assert doc["run"] == {**doc["run"], "episodes_run": 6, "episodes_on_disk": 0}
    for name in ("report.md", "cells.csv", "paired.csv", "budget_intersection-occluded.png", "sweep.json"):
        assert (out / name).stat().st_size > 0, name
    report = (out / "report.md").read_text()
    assert "coopdrive sweep budgets --scenario intersection-occluded" in report and "seeds 0..1" in report
    risk = [c for c in doc["cells"] if c["rsu"] == "rsu-risk"]
    assert all(c["air_bytes_per_s"]["mean"] > 0 for c in risk) and all(c["episodes"] == 2 for c in doc["cells"])
    silent = [c for c in doc["cells"] if c["rsu"] == "rsu-none"][0]
    assert silent["air_bytes_per_s"]["mean"] == 0 and silent["air_json_bytes_per_s"]["mean"] == 0
    # paired rows: risk against none at each budget (once: not again as none against risk), on both seeds
    assert sorted((p["value"], p["a"], p["b"]) for p in doc["paired"]) == [(150.0, "rsu-risk", "rsu-none"),
                                                                           (600.0, "rsu-risk", "rsu-none")]
    assert all(p["collision"]["seeds"] == 2 for p in doc["paired"])
    lines = (out / "cells.csv").read_text().splitlines()
    assert lines[0].startswith("scenario,ego,rsu,axis,value,episodes,collision") and len(lines) == 4


def test_rerunning_runs_nothing_and_a_larger_episodes_extends(tiny, tmp_path):
    out, _ = tiny
    again = _sweep("budgets", *TINY, "--episodes", "3", "--out", str(out), "--json")
    assert again.returncode == 0, again.stderr
    doc = json.loads(again.stdout.strip().splitlines()[-1])
    assert (doc["run"]["episodes_run"], doc["run"]["episodes_on_disk"]) == (3, 6)
    assert all(c["episodes"] == 3 for c in doc["cells"])
    # the report totals both runs into the folder
    assert doc["history"]["runs"] == 2 and doc["history"]["episodes_run"] == 9
    assert "all 2 run(s) into this folder (runs.jsonl): 9 episodes" in (out / "report.md").read_text()


def test_a_killed_sweep_resumes_to_the_uninterrupted_records(tmp_path):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    args = [*TINY, "--episodes", "4", "--chunk", "1"]
    assert _sweep("budgets", *args, "--out", str(whole)).returncode == 0
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen([sys.executable, "-m", "coopdrive.cli", "sweep", "budgets", *args, "--out", str(killed)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 240
    while not list(killed.glob("records/*/part-*.parquet")) and time.monotonic() < deadline:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    parts = list(killed.glob("records/*/part-*.parquet"))
    assert 1 <= len(parts) < 12  # killed part way: 3 cells x 4 episodes, one file each
    resumed = _sweep("budgets", *args, "--out", str(killed), "--json")
    assert resumed.returncode == 0, resumed.stderr
    run = json.loads(resumed.stdout.strip().splitlines()[-1])["run"]
    assert run["episodes_on_disk"] == len(parts) and run["episodes_run"] == 12 - len(parts)
    # as JSON: NaN (a share with nothing to divide) reads "NaN" on both sides, where NaN != NaN
    assert json.dumps(_records(killed, 4), sort_keys=True) == json.dumps(_records(whole, 4), sort_keys=True)


def test_a_robustness_sweep_runs_its_axes(tmp_path, capsys):
    code = main(["sweep", "robustness", "--scenario", "intersection-occluded", "--rsu", "risk", "--axes",
                 "loss=0:0.5,gnss_level=4", "--episodes", "1", "--max-steps", "3", "--no-progress",
                 "--out", str(tmp_path), "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [(c["axis"], c["value"]) for c in doc["cells"]] == [("loss", 0.0), ("loss", 0.5), ("gnss_level", 4.0)]
    # one policy: the paired rows compare the levels of an axis (loss 0.5 against loss 0)
    assert [(p["a"], p["b"]) for p in doc["paired"]] == [("rsu-risk at 0", "rsu-risk at 0.5")]
    assert (tmp_path / "robustness_intersection-occluded.png").stat().st_size > 0


@pytest.mark.parametrize("argv, message", [
    (["budgets", "--budgets", "0,100"], "--budgets"),
    (["robustness", "--axes", "speed"], "unknown robustness axis 'speed'"),
    (["robustness", "--log", "somewhere"], "--checkpoint"),
    (["robustness", "--log", "nowhere", "--checkpoint", "nothing"], "--log: got 'nowhere'"),
    (["budgets", "--reference", "no-such-policy"], "--reference: no agent"),
    (["budgets", "--ego", "idm-v2x,expert"], "--ego: a sweep drives one ego preset"),
])
def test_bad_flags_are_named(tmp_path, capsys, argv, message):
    try:  # a flag argparse refuses exits; one the command refuses returns the code
        code = main(["sweep", *argv, "--out", str(tmp_path), "--no-progress", "--episodes", "1", "--max-steps", "1"])
    except SystemExit as e:
        code = e.code
    assert code == 2
    assert message in capsys.readouterr().err
