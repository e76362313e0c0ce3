"""benchmarks/cli_startup.py: its selection and ratio arithmetic, and its --quick --json
path on the cheapest measurement (the shape of the report, never its timings)."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "cli_startup.py"


@pytest.fixture(scope="module")
def bench():
    spec = importlib.util.spec_from_file_location("cli_startup", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up while the file runs
    spec.loader.exec_module(module)
    return module


def test_each_target_has_its_baseline(bench):
    rows = bench.measurements("00")
    names = {m.name for m in rows}
    assert {m.baseline for m in rows} <= names
    targets = {m.name: m.target for m in rows if m.target is not None}
    assert targets == {"help": 3.0, "sdsm-size": 6.0, "sdsm-decode": 6.0, "env-reset": 2.0}
    assert next(m for m in rows if m.name == "env-reset").baseline == "highway-env-reset"


def test_select_keeps_the_baselines_of_what_it_picks(bench):
    rows = bench.measurements("00")
    assert [m.name for m in bench.select(rows, ["env-reset"])] == ["highway-env-reset", "env-reset"]
    assert [m.name for m in bench.select(rows, ["help", "sdsm-decode"])] == ["numpy", "help", "sdsm-decode"]
    with pytest.raises(ValueError, match="--only: got 'helpp'"):
        bench.select(rows, ["helpp"])


def test_ratio_is_the_median_over_the_baseline_median(bench):
    m = bench.Measurement("help", ("-m", "coopdrive.cli", "--help"), "numpy", 3.0)
    row = bench.ratio_row(m, [0.9, 0.6, 0.7], [1.0, 1.2, 1.1], [0.2, 0.3, 0.25], [0.5, 0.4, 0.6])
    assert row["cpu_s"] == 0.7 and row["baseline_cpu_s"] == 0.25
    assert row["ratio_cpu"] == pytest.approx(2.8) and row["ratio_wall"] == pytest.approx(1.1 / 0.5)
    assert row["met"] is True
    assert bench.ratio_row(m, [0.8], [1.0], [0.2], [0.5])["met"] is False


def test_quick_json_report_shape():
    done = subprocess.run([sys.executable, str(SCRIPT), "--quick", "--json", "--only", "help"],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["command"] == "benchmarks/cli_startup.py" and report["repeat"] == 3
    assert [r["name"] for r in report["rows"]] == ["numpy", "help"]
    help_row = report["rows"][1]
    assert help_row["runs"] == 3 and help_row["target"] == 3.0 and isinstance(help_row["met"], bool)
    assert help_row["ratio_cpu"] == pytest.approx(help_row["cpu_s"] / help_row["baseline_cpu_s"])
    assert done.stdout.splitlines()[3].startswith("help")  # the table: title, header, numpy, help
