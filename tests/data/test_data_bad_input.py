"""Bad logs: a manifest of the wrong structure is a ManifestError naming the file and the
field (in ``logs verify``, ``logs info`` and LogDataset alike, never a traceback); a
changed ``shapes.camera`` stops LogDataset too; a resumed collection finds truncated,
flipped and deleted shards and collects their episodes again."""

from __future__ import annotations

import json
import shutil

import pytest

from coopdrive.data.dataset import LogDataset
from coopdrive.data.manifest import MANIFEST_NAME, ManifestError, load_manifest
from coopdrive.data.shards import CorruptShardError, shard_path
from coopdrive.data.verify import verify_log
from data_fixtures import run_cli, V2X_SOURCE, make_log




def _edit_manifest(folder, edit) -> None:
    path = folder / MANIFEST_NAME
    d = json.loads(path.read_text())
    edit(d)
    path.write_text(json.dumps(d))


def _set(d: dict, dotted: str, value) -> None:
    *keys, last = dotted.split(".")
    for k in keys:
        d = d[int(k)] if isinstance(d, list) else d[k]
    d[int(last) if isinstance(d, list) else last] = value


@pytest.mark.parametrize("field, value, message", [
    ("shards", {}, r"shards must be a list of shard records, not dict"),
    ("shards.0.sha256", 12345, r"shards\[0\]\.sha256 \('syn-e000000-000001.parquet'\) must be a string of 64 "
                               r"lowercase hex digits, not 12345"),
    ("shards.0.sha256", "abc", r"shards\[0\]\.sha256 .* not 'abc'"),
    ("shards.1.bytes", "100", r"shards\[1\]\.bytes .* must be a non-negative int, not '100'"),
    ("shards.0.episodes", 5, r"shards\[0\]\.episodes .* must be a non-empty ascending list"),
    ("shards.0.seeds", [1], r"shards\[0\]\.seeds .* one per episode"),
    ("shards.0.rows_per_episode", [1, 2], r"shards\[0\]\.rows_per_episode .* summing to rows"),
    ("shards.0.file", "../manifest.json", r"shards\[0\]\.file must be a plain file name"),
    ("shards.0", [], r"shards\[0\] must be an object, not list"),
    ("shapes.camera", [2, 3, 64], r"shapes\.camera must be \[2, 3, H, W\] with H, W > 0, not \[2, 3, 64\]"),
    ("shapes", [], r"shapes must map column names"),
    ("package", "coopdrive", r"package must be a JSON object, not str"),
    ("request", [], r"request must be a JSON object, not list"),
])
def test_a_manifest_of_the_wrong_structure_names_the_file_and_the_field(v2x_log_copy, capsys, field, value,
                                                                         message):
    _edit_manifest(v2x_log_copy, lambda d: _set(d, field, value))
    where = str(v2x_log_copy / MANIFEST_NAME)
    with pytest.raises(ManifestError, match=message) as e:
        load_manifest(v2x_log_copy)
    assert str(e.value).startswith(where)
    with pytest.raises(ManifestError, match=message):
        LogDataset(v2x_log_copy, split="all")
    for argv in (["logs", "verify", str(v2x_log_copy)], ["logs", "info", str(v2x_log_copy)]):
        code, out, err = run_cli(argv, capsys)
        assert code == 2 and out == ""
        assert err.startswith(f"error: {where}") and len(err.strip().splitlines()) == 1


def test_a_manifest_without_shards_is_refused(v2x_log_copy):
    _edit_manifest(v2x_log_copy, lambda d: d.pop("shards"))
    with pytest.raises(ManifestError, match=r"manifest\.json lacks 'shards'"):
        load_manifest(v2x_log_copy)


def test_a_changed_camera_shape_stops_the_dataset_as_it_fails_verify(v2x_log_copy):
    # (64, 192) -> (192, 64): the same bytes per frame, so only the shards' own metadata tells
    _edit_manifest(v2x_log_copy, lambda d: _set(d, "shapes.camera", [2, 3, 192, 64]))
    report = verify_log(v2x_log_copy)
    assert not report.passed and len(report.corrupt) == 6
    assert all("camera frames are [2, 3, 64, 192]" in reason for _, reason in report.corrupt)
    with pytest.raises(CorruptShardError, match=r"camera frames are \[2, 3, 64, 192\] \(T, C, H, W\), the "
                                                r"manifest's shapes.camera says \[2, 3, 192, 64\]"):
        LogDataset(v2x_log_copy, split="all")


def _damage(folder, files) -> None:
    truncated, flipped, deleted = (shard_path(folder, f) for f in files)
    truncated.write_bytes(truncated.read_bytes()[:-100])
    data = bytearray(flipped.read_bytes())
    data[len(data) // 2] ^= 0x01
    flipped.write_bytes(bytes(data))
    deleted.unlink()


def test_resume_recollects_truncated_flipped_and_deleted_shards(v2x_log, tmp_path):
    out = tmp_path / "log"
    shutil.copytree(v2x_log, out)
    good = load_manifest(v2x_log)
    files = [s.file for s in good.shards]
    _damage(out, files[:3])
    untouched = {f: shard_path(out, f).stat().st_mtime_ns for f in files[3:]}

    cheap = make_log(out, V2X_SOURCE, 12)  # presence and size only: the flipped byte stays unseen
    assert [f for f, _ in cheap.shards_redone] == [files[0], files[2]]
    assert "the manifest says" in cheap.shards_redone[0][1] and "missing" in cheap.shards_redone[1][1]
    assert cheap.episodes_skipped == 8 and cheap.episodes_run == 4

    deep = make_log(out, V2X_SOURCE, 12, verify=True)
    assert [f for f, _ in deep.shards_redone] == [files[1]] and "sha256" in deep.shards_redone[0][1]
    assert deep.episodes_skipped == 10 and deep.episodes_run == 2

    assert verify_log(out).passed
    redone = load_manifest(out)
    assert [(s.file, s.sha256, s.bytes) for s in redone.shards] == [(s.file, s.sha256, s.bytes) for s in good.shards]
    assert {f: shard_path(out, f).stat().st_mtime_ns for f in files[3:]} == untouched  # good shards not rewritten
    again = make_log(out, V2X_SOURCE, 12, verify=True)
    assert again.shards_redone == () and again.episodes_run == 0
