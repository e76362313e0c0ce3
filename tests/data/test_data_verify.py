"""Acceptance: one corrupted byte in a shard is caught by ``logs verify`` and by the dataset,
named, never read silently; --skip-corrupt leaves the shard out and counts it."""

from __future__ import annotations

import json

import pytest

from coopdrive.data.dataset import LogDataset
from coopdrive.data.manifest import load_manifest
from coopdrive.data.shards import CorruptShardError
from coopdrive.data.verify import verify_log
from data_fixtures import run_cli




def _flip_byte(path, offset=None):
    data = bytearray(path.read_bytes())
    i = len(data) // 2 if offset is None else offset
    data[i] ^= 0x01
    path.write_bytes(bytes(data))


def test_clean_log_verifies(v2x_log, capsys):
    code, out, _ = run_cli(["logs", "verify", str(v2x_log), "--json"], capsys)
    assert code == 0
    report = json.loads(out.strip().splitlines()[-1])
    assert report["passed"] and report["checked"] == report["ok"] == 6


def test_one_flipped_byte_is_reported_by_name(v2x_log_copy, capsys):
    victim = load_manifest(v2x_log_copy).shards[2].file
    _flip_byte(v2x_log_copy / "shards" / victim)
    code, out, _ = run_cli(["logs", "verify", str(v2x_log_copy), "--json"], capsys)
    assert code == 1
    assert f"CORRUPT {victim}: sha256" in out
    report = json.loads(out.strip().splitlines()[-1])
    assert [(r["file"], r["state"]) for r in report["rows"]] == [(victim, "corrupt")] and report["ok"] == 5

    with pytest.raises(CorruptShardError, match=f"shard '{victim}' is corrupt: sha256.*skip_corrupt"):
        LogDataset(v2x_log_copy, split="all")
    with pytest.warns(UserWarning, match=f"skipping corrupt shard .*{victim}"):
        ds = LogDataset(v2x_log_copy, split="all", skip_corrupt=True)
    assert len(ds.skipped_shards) == 1 and ds.skipped_shards[0][0].endswith(victim)
    assert len(ds) == 10 * 8  # 5 intact shards x 2 episodes x 2 egos x 4 complete rows
    assert all(e[2] not in load_manifest(v2x_log_copy).shards[2].episodes for e in ds.episodes)


def test_truncated_and_missing_shards_are_named(v2x_log_copy, capsys):
    shards = load_manifest(v2x_log_copy).shards
    path = v2x_log_copy / "shards" / shards[0].file
    path.write_bytes(path.read_bytes()[:-100])
    (v2x_log_copy / "shards" / shards[1].file).unlink()
    report = verify_log(v2x_log_copy)
    reasons = dict(report.corrupt)
    assert "truncated" in reasons[shards[0].file] and "missing" in reasons[shards[1].file]
    code, _, _ = run_cli(["logs", "verify", str(v2x_log_copy), "--quick"], capsys)
    assert code == 1


def test_a_dataset_only_checks_what_it_reads(v2x_log_copy):
    m = load_manifest(v2x_log_copy)
    val = LogDataset(v2x_log_copy, split="val")
    unread = [s for s in m.shards if not any(e[2] in s.episodes for e in val.episodes)]
    assert unread, "12 episodes in 6 shards: the val split leaves some shards unread"
    _flip_byte(v2x_log_copy / "shards" / unread[0].file)
    assert len(LogDataset(v2x_log_copy, split="val")) == len(val)


def test_verify_bad_input_is_exit_2(tmp_path, capsys):
    code, _, err = run_cli(["logs", "verify", str(tmp_path / "nothing")], capsys)
    assert code == 2 and err.strip().splitlines() == [f"error: log folder '{tmp_path / 'nothing'}' does not exist"]
