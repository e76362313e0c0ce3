"""`coopdrive demo` runs end to end at a tiny budget and writes its table, plot and GIF."""

from __future__ import annotations

import json
import subprocess
import sys


def test_demo_writes_table_plot_gif_and_json(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "coopdrive.cli", "demo", "--episodes", "1", "--out", str(out), "--no-progress",
         "--set", "world.duration_s=4", "--json"],
        capture_output=True, text=True, check=True, timeout=600,
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["command"] == "demo"
    labels = [row["label"] for row in report["rows"]]
    assert labels == ["no V2X", "risk, 1408 B/s", "all, 1408 B/s", "all, 300 B/s", "expert (privileged)"]
    assert report["rows"][0]["bytes_per_s"]["rsu_0"]["mean"] == 0  # "no V2X" sends nothing
    # the 300 B/s bucket (300 B burst) over a 4 s episode allows at most (300 + 4 * 300) / 4 B/s
    assert 0 < report["rows"][3]["bytes_per_s"]["rsu_0"]["mean"] <= 300 + 300 / 4
    for name in ("demo.png", "demo.gif", "demo.json"):
        assert (out / name).stat().st_size > 1000
    assert "no V2X" in proc.stdout and "expert (privileged)" in proc.stdout
