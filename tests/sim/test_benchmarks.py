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


@pytest.mark.parametrize("script", ["env_speed.py", "pipeline.py", "occlusion_report.py"])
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
def test_env_speed_quick_compares_equal_work_and_reports_the_ratios_it_prints():
    episodes, steps = 2, 10  # 5 s of a 20 s episode: no side's episode ends early
    out = _run("env_speed.py", "--quick", "--json", "--episodes", str(episodes), "--steps", str(steps),
               "--no-scaling", "--no-vector")
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    result = json.loads(lines[-1])
    assert {"ratio_full", "ratio_world", "ratio_no_v2x", "sides", "scaling", "vector"} <= set(result)
    sides = result["sides"]
    assert set(sides) == {"highway_env", "world", "no_v2x", "full"}
    # the same work on every side: every episode ran its steps in full
    assert {side["steps"] for side in sides.values()} == {episodes * steps}
    assert all(side["mean_road_users"] > 1 for side in sides.values())
    base = sides["highway_env"]["steps_per_s"]
    for key in ("world", "no_v2x", "full"):
        assert result[f"ratio_{key}"] == pytest.approx(sides[key]["steps_per_s"] / base, rel=1e-12)
    for side in sides.values():
        assert side["ms_per_step"] * side["steps_per_s"] == pytest.approx(1000.0, rel=1e-9)
    parts = sides["full"]["ms_per_step_by_part"]
    assert set(parts) == {"world", "rsu_sensing", "v2x", "ego_sensing", "outputs"}
    assert all(v > 0 for v in parts.values())
    assert sum(parts.values()) == pytest.approx(sides["full"]["ms_per_step"], rel=1e-9)
    printed = [line for line in lines if line.startswith("ratio_full ")]
    assert printed and printed[0].startswith(f"ratio_full {result['ratio_full']:.2f}x")
