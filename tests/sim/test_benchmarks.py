"""The simulator's benchmark scripts: --help is fast; their --quick runs are slow tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(script: str, *args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "benchmarks" / script), *args], capture_output=True,
                          text=True, timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize("script", ["world_step.py", "occlusion_report.py"])
def test_help(script):
    out = _run(script, "--help", timeout=60)
    assert out.returncode == 0 and "--quick" in out.stdout and "--json" in out.stdout


@pytest.mark.slow
def test_occlusion_report_quick_runs_without_exceptions():
    out = _run("occlusion_report.py", "--quick", "--json", "--scenarios", "intersection-occluded", "midblock-crossing")
    assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert [r["exceptions"] for r in report["scenarios"]] == [0, 0]
    assert all(r["hidden_tracked_share"] > 0 for r in report["scenarios"])


@pytest.mark.slow
def test_world_step_quick_compares_equal_work_and_reports_the_ratio_it_prints():
    episodes, steps = 2, 10  # 5 s of a 20 s episode: neither side's episode ends early
    out = _run("world_step.py", "--quick", "--json", "--episodes", str(episodes), "--steps", str(steps))
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    result = json.loads(lines[-1])
    assert set(result) == {"scenario", "episodes", "steps_per_episode", "ours", "highway_env",
                           "highway_env_cut_at_termination", "ratio", "ratio_vs_cut_episodes"}
    assert (result["scenario"], result["episodes"], result["steps_per_episode"]) == ("intersection-occluded",
                                                                                     episodes, steps)
    ours, theirs, cut = result["ours"], result["highway_env"], result["highway_env_cut_at_termination"]
    # the same work on both sides: every episode ran its steps in full
    assert ours["steps"] == theirs["steps"] == episodes * steps
    assert 0 < cut["steps"] <= theirs["steps"]
    assert ours["mean_road_users"] > 1 and theirs["mean_road_users"] > 1
    # the figures agree with each other and with what is printed
    assert result["ratio"] == pytest.approx(ours["steps_per_s"] / theirs["steps_per_s"], rel=1e-12)
    assert result["ratio_vs_cut_episodes"] == pytest.approx(ours["steps_per_s"] / cut["steps_per_s"], rel=1e-12)
    for side in (ours, theirs, cut):
        assert side["ms_per_step"] * side["steps_per_s"] == pytest.approx(1000.0, rel=1e-9)
    parts = ours["world_ms_per_step"] + ours["rsu_ms_per_step"] + ours["camera_gnss_ms_per_step"]
    assert parts == pytest.approx(ours["ms_per_step"], rel=1e-9)
    printed = [line for line in lines if line.startswith("ratio ours / highway-env: ")]
    assert printed and printed[0].startswith(f"ratio ours / highway-env: {result['ratio']:.2f}x on equal episodes")
    assert f"{result['ratio_vs_cut_episodes']:.2f}x against its cut episodes" in printed[0]
