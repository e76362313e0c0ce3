"""benchmarks/pipeline.py, sweep.py, rl.py and rl_report.py: their --quick runs measure every part and report what they printed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_pipeline_quick_times_every_stage():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "pipeline.py"), "--quick", "--json"],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    result = json.loads(lines[-1])
    assert result["quick"] is True
    c, t, e = result["collection"], result["training"], result["closed_loop"]
    assert c["samples"] > 0 and c["samples_per_s"] == pytest.approx(c["samples"] / c["wall_s"], rel=1e-9)
    assert t["steps_per_s"] == pytest.approx(t["samples_per_s"] / t["batch_size"], rel=1e-9)
    assert e["env_steps"] >= e["episodes"] and e["episodes_per_s"] > 0
    envs = [r["env"] for r in result["rl_collection"]]
    assert envs == ["gym_env via GymWrapper", "vector_env(4).to_torchrl()"]
    assert all(r["env_steps"] >= 40 and r["env_steps_per_s"] > 0 for r in result["rl_collection"])
    assert (result["gpu"] is None) == ("GPU column: no CUDA device here" in lines)
    assert any(line.startswith(f"collection: {c['samples_per_s']:.1f} samples/s") for line in lines)


@pytest.mark.slow
def test_sweep_quick_reports_the_probe_share_and_both_worker_counts():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sweep.py"), "--quick", "--json"],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    probe = result["probe"]
    assert 0 < probe["probe_share"] < 1 and probe["ratio_with_over_without"] == pytest.approx(
        1 / (1 - probe["probe_share"]), rel=1e-9)
    assert [r["workers"] for r in result["sweep"]] == [1, 2] and all(r["episodes"] == 4 for r in result["sweep"])
    assert result["ratio_2_over_1_workers"] == pytest.approx(
        result["sweep"][1]["episodes_per_s"] / result["sweep"][0]["episodes_per_s"], rel=1e-9)


@pytest.mark.slow
def test_rl_quick_reports_both_wrappers_every_collector_and_the_update():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "rl.py"), "--quick", "--json"],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.strip().splitlines()
    result = json.loads(lines[-1])
    assert set(result["wrappers_steps_per_s"]) == {"pettingzoo_wrapper", "vector_env_gym_wrapper"}
    rates = result["collector_steps_per_s"]
    assert list(rates) == ["1 world", "4 worlds, 1 worker", "4 worlds, 2 workers"] and min(rates.values()) > 0
    assert result["collector_speedup"]["1 world"] == 1.0 and result["update_s"] > 0
    assert any(line.startswith("PPO update (1 epochs, ") for line in lines)


@pytest.mark.slow
def test_rl_report_quick_compares_every_row_with_the_first_on_the_same_seeds():
    out = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "rl_report.py"), "--quick", "--json"],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert [r["ego"] for r in result["rows"]] == ["omniv2x", "omniv2x-no-v2x"]
    (pair,) = result["paired"]
    assert pair["collision"]["seeds"] == 2 and pair["progress_m"]["seeds"] == 2
    a, b = (r["progress_m"]["mean"] for r in result["rows"])
    assert pair["progress_change"] == pytest.approx((b - a) / a, rel=1e-9)
