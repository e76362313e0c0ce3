"""The codec benchmark runs (tiny repeat count) and prints one JSON object last."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "v2x_codec.py"


def test_benchmark_json_last_line():
    out = subprocess.run([sys.executable, str(SCRIPT), "--repeat", "3", "--json"],
                         capture_output=True, text=True, check=True, timeout=120).stdout
    lines = out.strip().splitlines()
    doc = json.loads(lines[-1])
    assert [r["content"] for r in doc["rows"]] == ["minimal", "vehicle", "full"]
    assert [r["uper_bytes"] for r in doc["rows"]] == [288, 430, 668]
    assert doc["paper_assumed_bytes_per_s"] == 1408 and doc["paper_measured_json_bytes_per_s"] == 4231
    assert "1609.2" in lines[0]


def test_benchmark_help():
    out = subprocess.run([sys.executable, str(SCRIPT), "--help"], capture_output=True, text=True,
                         check=True, timeout=60).stdout
    assert "--quick" in out and "--json" in out
