"""Acceptance: a collection with 2 workers is killed with SIGKILL after its first shard
lands; rerunning the same call finishes it, and the log equals an uninterrupted run row
for row (and byte for byte)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from coopdrive.data.collect import collect
from coopdrive.data.manifest import MANIFEST_NAME, load_manifest
from coopdrive.data.sources import plan_specs
from coopdrive.data.synthetic import SyntheticSource

ROOT = Path(__file__).resolve().parents[2]
EPISODES = 8
# step_delay_s only sleeps: the rows are those of the same source without it
SLOW = SyntheticSource(steps=8, egos=1, step_delay_s=0.06)
FAST = SyntheticSource(steps=8, egos=1)
SCRIPT = textwrap.dedent("""
    import sys
    from coopdrive.data.collect import collect
    from coopdrive.data.sources import plan_specs
    from coopdrive.data.synthetic import SyntheticSource

    if __name__ == "__main__":
        source = SyntheticSource(steps=8, egos=1, step_delay_s=0.06)
        specs = plan_specs("syn", SyntheticSource(steps=8, egos=1).config(), %d, 0)
        collect(sys.argv[1], source, specs, workers=2, shard_episodes=1, progress=False)
""" % EPISODES)


def _listed(out: Path) -> int:
    try:
        return len(json.loads((out / MANIFEST_NAME).read_text())["shards"])
    except (OSError, ValueError, KeyError):
        return 0


def _table(out: Path) -> pa.Table:
    m = load_manifest(out)
    return pa.concat_tables([pq.read_table(out / "shards" / s.file) for s in m.shards])


def test_kill_9_mid_collection_then_resume_equals_an_uninterrupted_run(tmp_path):
    out = tmp_path / "killed"
    script = tmp_path / "run_collect.py"
    script.write_text(SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    proc = subprocess.Popen([sys.executable, str(script), str(out)], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while _listed(out) < 1:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "no shard landed within 60 s"
            time.sleep(0.02)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # kill -9 the collector and its workers
        proc.wait()
    interrupted = load_manifest(out)
    assert 1 <= len(interrupted.shards) < EPISODES, "the kill must land mid-collection"

    specs = plan_specs("syn", FAST.config(), EPISODES, 0)
    resumed = collect(out, SLOW, specs, workers=2, shard_episodes=1, progress=False)
    assert resumed.episodes_skipped == len(interrupted.shards)
    assert resumed.episodes_total == EPISODES

    reference = tmp_path / "reference"
    collect(reference, FAST, specs, workers=1, shard_episodes=1, progress=False)
    assert _table(out).equals(_table(reference))  # row for row, column for column
    assert [(s.file, s.sha256) for s in load_manifest(out).shards] == \
        [(s.file, s.sha256) for s in load_manifest(reference).shards]
    assert not [p for p in (out / "shards").iterdir() if p.name.startswith(".")]  # temp files cleaned
