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
def test_world_step_quick_prints_a_ratio():
    out = _run("world_step.py", "--quick", "--json", "--episodes", "2", "--steps", "10")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["ratio"] > 0 and result["ours"]["steps"] > 0 and result["highway_env"]["steps"] > 0
