"""collect(): deterministic shards whatever the worker count, manifest contents, resume,
refusals that name the mismatch, and errors from a source."""

from __future__ import annotations

import json

import pyarrow.parquet as pq
import pytest

from coopdrive import __version__
from coopdrive.data.atomic import sha256_file
from coopdrive.data.collect import CollectError, collect, plan_tasks
from coopdrive.data.manifest import load_manifest
from coopdrive.data.rows import RowError
from coopdrive.data.sources import plan_specs
from coopdrive.data.synthetic import SyntheticSource

from data_fixtures import V2X_SOURCE, make_log

SMALL = SyntheticSource(steps=7, egos=1, v2x=False)


def _shards(folder):
    m = load_manifest(folder)
    return [(s.file, s.sha256, s.rows) for s in m.shards]


def test_two_workers_write_the_same_bytes_as_one(tmp_path):
    one = make_log(tmp_path / "w1", SMALL, 6, shard_episodes=1, workers=1)
    two = make_log(tmp_path / "w2", SMALL, 6, shard_episodes=1, workers=2)
    assert one.rows_written == two.rows_written == 6 * 7
    assert _shards(tmp_path / "w1") == _shards(tmp_path / "w2")


def test_manifest_records_what_and_how(v2x_log):
    doc = json.loads((v2x_log / "manifest.json").read_text())
    assert doc["schema_version"] == 1 and doc["package"]["version"] == __version__
    assert doc["configs"]["syn"] == V2X_SOURCE.config()
    assert doc["replay"]["syn"]["channel"]["default"]["budget_bytes_per_s"] == 1408.0
    assert doc["shapes"]["camera"] == [2, 3, 64, 192]
    assert doc["totals"] == {"shards": 6, "episodes": 12, "rows": 12 * 10 * 2,
                             "bytes": sum(s["bytes"] for s in doc["shards"])}
    seeds = [seed for s in doc["shards"] for seed in s["seeds"]]
    assert seeds == [spec.seed for spec in plan_specs("syn", {}, 12, 0)]
    for s in doc["shards"]:
        path = v2x_log / "shards" / s["file"]
        assert sha256_file(path) == s["sha256"] and path.stat().st_size == s["bytes"]
        assert pq.read_metadata(path).num_rows == s["rows"] == sum(s["rows_per_episode"])


def test_rerun_skips_finished_episodes_and_extends(tmp_path):
    out = tmp_path / "log"
    first = make_log(out, SMALL, 3, shard_episodes=2)
    again = make_log(out, SMALL, 3, shard_episodes=2)
    assert (first.episodes_run, again.episodes_run, again.episodes_skipped) == (3, 0, 3)
    more = make_log(out, SMALL, 5, shard_episodes=2)
    assert (more.episodes_run, more.episodes_skipped, more.episodes_total) == (2, 3, 5)
    files = [s.file for s in load_manifest(out).shards]
    assert files == ["syn-e000000-000001.parquet", "syn-e000002-000002.parquet",
                     "syn-e000003-000003.parquet", "syn-e000004-000004.parquet"]


def test_resume_refuses_another_config_or_seed(tmp_path):
    out = tmp_path / "log"
    make_log(out, SMALL, 2)
    other = SyntheticSource(steps=8, egos=1, v2x=False)
    with pytest.raises(CollectError, match=r"another config for scenario 'syn' \(differs at steps\).*--overwrite"):
        make_log(out, other, 2)
    with pytest.raises(CollectError, match="episode 0 of 'syn' was collected with seed"):
        make_log(out, SMALL, 2, base_seed=9)
    with pytest.raises(CollectError, match="--shard-episodes 2, this run 1"):
        make_log(out, SMALL, 2, shard_episodes=1)
    specs = plan_specs("syn", other.config(), 2, 0)
    result = collect(out, other, specs, overwrite=True, shard_episodes=2, progress=False)
    assert result.episodes_run == 2 and load_manifest(out).configs["syn"] == other.config()


def test_refuses_a_foreign_folder(tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(CollectError, match="not empty and holds no manifest.json"):
        make_log(tmp_path, SMALL, 1)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_overwrite_removes_only_what_collect_wrote(tmp_path):
    out = tmp_path / "log"
    make_log(out, SMALL, 2)
    (out / ".features").mkdir()
    (out / "README.txt").write_text("keep me")
    specs = plan_specs("syn", SMALL.config(), 1, 0)
    collect(out, SMALL, specs, overwrite=True, progress=False)
    assert (out / "README.txt").exists() and not (out / ".features").exists()
    assert load_manifest(out).totals()["episodes"] == 1


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_source_names_the_episode_and_keeps_finished_shards(tmp_path, workers):
    bad = SyntheticSource(steps=7, egos=1, v2x=False, fail_episode=3)
    specs = plan_specs("syn", bad.config(), 4, 0)
    with pytest.raises(RuntimeError, match="synthetic failure in episode 3"):
        collect(tmp_path / "log", bad, specs, workers, shard_episodes=1, progress=False)
    done = load_manifest(tmp_path / "log").done_episodes()
    assert ("syn", 3) not in done
    assert not list((tmp_path / "log" / "shards").glob(".*"))  # no temporary file left behind


def test_rows_must_carry_the_spec_identifiers(tmp_path):
    def lying_source(spec):
        for row in SMALL(spec):
            yield {**row, "episode": spec.episode + 1}

    with pytest.raises(RowError, match="a row has episode=1, the spec says 0"):
        collect(tmp_path / "log", lying_source, plan_specs("syn", {}, 1), progress=False)


def test_plan_tasks_groups_by_episode_block():
    specs = plan_specs("s", {}, 7)
    tasks = plan_tasks(specs, {("s", 1), ("s", 4)}, 3)
    assert [(n, [s.episode for s in g]) for n, g in tasks] == [
        ("s-e000000-000002.parquet", [0, 2]), ("s-e000003-000005.parquet", [3, 5]),
        ("s-e000006-000006.parquet", [6])]


def test_resume_compares_configs_as_json(tmp_path):
    # a config with tuples reads back from manifest.json with lists: still the same config
    config = {"world": {"geo_origin_deg": (42.3, -83.7)}, "steps": 7}
    specs = plan_specs("syn", config, 2, 0)
    collect(tmp_path / "log", SMALL, specs, shard_episodes=1, progress=False)
    again = collect(tmp_path / "log", SMALL, specs, shard_episodes=1, progress=False)
    assert again.episodes_skipped == 2
