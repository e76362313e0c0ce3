"""The frozen-backbone feature cache: exact features, computed once, keyed by the
backbone's fingerprint, invalidated by another backbone or a changed shard."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

import omniv2x
from omniv2x.backbone import ConvPatchEncoder
from omniv2x.context import validate_batch

from coopdrive.data.dataset import LogDataset
from coopdrive.data.features import FEATURES_DIR, backbone_fingerprint, load_features, precompute_features


class CountingEncoder(ConvPatchEncoder):
    """The default backbone, counting its forward calls."""

    calls = 0

    def forward(self, images):
        CountingEncoder.calls += 1
        return super().forward(images)


def _backbone(seed=0):
    return CountingEncoder(channels=(4,), feature_dim=8, patch_size=16, seed=seed)


def test_dataset_yields_exact_cached_features(v2x_log_copy):
    backbone = _backbone()
    plain = LogDataset(v2x_log_copy, split="all")
    cached = LogDataset(v2x_log_copy, split="all", features=backbone)
    item = cached[5]
    assert "camera" not in item and tuple(item["camera_features"].shape) == (2, 48, 8)
    with torch.no_grad():
        direct = backbone(plain[5]["camera"])  # (T, P, F): the two frames as a batch
    torch.testing.assert_close(item["camera_features"], direct, rtol=1e-5, atol=1e-5)  # batch of 2 vs cached: float32 reordering
    model = omniv2x.build_planner("small", feature_dim=8)
    batch = next(iter(DataLoader(cached, batch_size=4)))
    assert validate_batch(batch, model.cfg) == 4 and torch.isfinite(model.loss(batch)["loss"])


def test_features_are_computed_once(v2x_log_copy):
    backbone = _backbone()
    precompute_features(v2x_log_copy, backbone)
    CountingEncoder.calls = 0
    LogDataset(v2x_log_copy, split="train", features=backbone)
    assert CountingEncoder.calls == 0
    meta = json.loads(next((v2x_log_copy / FEATURES_DIR).glob("*/meta.json")).read_text())
    assert meta["fingerprint"] == backbone_fingerprint(backbone) and len(meta["shards"]) == 6


def test_another_backbone_gets_its_own_cache(v2x_log_copy):
    first, second = _backbone(seed=0), _backbone(seed=1)
    assert backbone_fingerprint(first) != backbone_fingerprint(second)
    assert backbone_fingerprint(first) == backbone_fingerprint(_backbone(seed=0))
    a = precompute_features(v2x_log_copy, first)
    shard = next(iter(a.arrays))
    features_a = np.array(a.arrays[shard])
    CountingEncoder.calls = 0
    b = precompute_features(v2x_log_copy, second)
    assert CountingEncoder.calls > 0 and a.fingerprint != b.fingerprint
    assert load_features(v2x_log_copy, first) is None  # stale caches are removed
    assert not np.allclose(features_a, b.arrays[shard])
    with torch.no_grad():
        first.net[0].weight.add_(1e-3)  # a changed weight is another backbone
    assert backbone_fingerprint(first) != a.fingerprint


def test_a_changed_shard_invalidates_its_features(v2x_log_copy):
    backbone = _backbone()
    cache = precompute_features(v2x_log_copy, backbone)
    meta_path = cache.folder / "meta.json"
    meta = json.loads(meta_path.read_text())
    victim = sorted(meta["shards"])[0]
    meta["shards"][victim]["sha256"] = "0" * 64  # as if the shard had been re-collected
    meta_path.write_text(json.dumps(meta))
    assert load_features(v2x_log_copy, backbone) is None
    CountingEncoder.calls = 0
    precompute_features(v2x_log_copy, backbone)
    assert CountingEncoder.calls > 0 and load_features(v2x_log_copy, backbone) is not None


def test_float16_cache_and_bad_dtype(v2x_log_copy):
    cache = precompute_features(v2x_log_copy, _backbone(), dtype="float16")
    assert next(iter(cache.arrays.values())).dtype == np.float16
    with pytest.raises(ValueError, match="dtype='int8'"):
        precompute_features(v2x_log_copy, _backbone(), dtype="int8")


def test_two_runs_computing_one_cache_at_once_take_turns(v2x_log_copy):
    # two trainings started together on one log: the second waits for the first's cache
    # instead of clearing its temporary files mid-write
    import threading

    backbone = _backbone()
    results, errors = [], []

    def run():
        try:
            results.append(precompute_features(v2x_log_copy, backbone))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    CountingEncoder.calls = 0
    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors and len(results) == 2
    single = CountingEncoder.calls
    precompute_features(v2x_log_copy, backbone)
    assert CountingEncoder.calls == single  # the cache is complete: nothing recomputed
    a, b = results
    assert a.fingerprint == b.fingerprint and sorted(a.arrays) == sorted(b.arrays)
    for name in a.arrays:
        np.testing.assert_array_equal(a.arrays[name], b.arrays[name])
