"""LogDataset: exactly the planner's tensor dict, splits by episode without leakage,
nested seeded fractions, ego-only logs, extras for the metrics."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import torch
from torch.utils.data import DataLoader

import omniv2x
from omniv2x.context import KNOWN_KEYS, validate_batch

from coopdrive.data.dataset import LogDataset, resample_lanes
from coopdrive.data.manifest import load_manifest


def test_items_follow_the_planner_contract(v2x_log):
    ds = LogDataset(v2x_log, split="all")
    item = ds[0]
    assert set(item) == {"camera", "nav", "v2x", "v2x_mask", "disp"} and set(item) <= KNOWN_KEYS
    assert item["camera"].dtype == torch.uint8 and tuple(item["camera"].shape) == (2, 3, 64, 192)
    assert item["nav"].dtype == torch.int64 and item["nav"].ndim == 0
    assert tuple(item["v2x"].shape) == (16, 13) and item["v2x_mask"].dtype == torch.bool
    assert tuple(item["disp"].shape) == (6, 2) and item["disp"].dtype == torch.float32
    batch = next(iter(DataLoader(ds, batch_size=8, shuffle=True, generator=torch.Generator().manual_seed(0))))
    model = omniv2x.build_planner("small")
    assert validate_batch(batch, model.cfg) == 8
    assert torch.isfinite(model.loss(batch)["loss"])


def test_map_lanes_resampled_to_the_planner_lane_points(v2x_log):
    ds = LogDataset(v2x_log, split="all", use_map=True, lane_points=10)
    item = ds[3]
    assert tuple(item["map"].shape) == (32, 10, 2) and int(item["map_mask"].sum()) == 8
    batch = next(iter(DataLoader(ds, batch_size=4)))
    model = omniv2x.build_planner("small", use_map=True, lane_points=10)
    assert validate_batch(batch, model.cfg) == 4 and torch.isfinite(model.loss(batch)["loss"])
    # as logged, the lanes fit the planner's default lane points: no resampling needed
    as_logged = next(iter(DataLoader(LogDataset(v2x_log, split="all", use_map=True), batch_size=4)))
    assert validate_batch(as_logged, omniv2x.build_planner("small", use_map=True).cfg) == 4
    lanes = np.zeros((2, 20, 2), np.float32)
    lanes[0, :, 0] = np.linspace(0, 19, 20) ** 2 / 19  # uneven spacing along x
    out = resample_lanes(lanes, np.array([True, False]), 5)
    np.testing.assert_allclose(out[0, :, 0], [0, 4.75, 9.5, 14.25, 19], atol=0.5)
    assert not out[1].any()


def test_rows_match_the_shards(v2x_log):
    ds = LogDataset(v2x_log, split="all")
    m = load_manifest(v2x_log)
    table = pq.read_table(v2x_log / "shards" / m.shards[0].file)
    complete = [i for i, v in enumerate(table["target_valid"].to_pylist()) if all(v)]
    first = table.slice(complete[0], 1).to_pylist()[0]
    item, extras = ds[0], ds.extras(0)
    assert (extras["episode"], extras["step"], extras["agent"]) == (first["episode"], first["step"], first["agent"])
    assert item["camera"].numpy().tobytes() == first["camera"]
    np.testing.assert_array_equal(item["disp"].numpy(), np.array(first["target_disp"], np.float32))
    np.testing.assert_array_equal(item["v2x"].numpy(), np.array(first["v2x_tokens"], np.float32))
    assert extras["future_boxes"]["k"].tolist() == [b["k"] for b in first["future_boxes"]]
    assert extras["drivable_ref"] == first["drivable_ref"] and extras["route"].shape == (40, 2)
    assert ds.dropped_incomplete == 12 * 2 * 6  # the last 6 steps of every ego have no full future
    assert len(ds) == 12 * 2 * 4


def test_splits_are_by_episode_and_cover_the_log(v2x_log):
    parts = {s: LogDataset(v2x_log, split=s) for s in ("train", "val", "test")}
    eps = {s: {e[2] for e in d.episodes} for s, d in parts.items()}
    assert not (eps["train"] & eps["val"]) and not (eps["train"] & eps["test"]) and not (eps["val"] & eps["test"])
    assert eps["train"] | eps["val"] | eps["test"] == set(range(12))
    assert sum(len(d) for d in parts.values()) == len(LogDataset(v2x_log, split="all"))
    for s, d in parts.items():  # every row of a split comes from one of its episodes
        assert {d.extras(i)["episode"] for i in range(len(d))} <= eps[s]
    other = {e[2] for e in LogDataset(v2x_log, split="train", split_seed=1).episodes}
    assert other != eps["train"]


def test_fractions_are_seeded_and_nested(v2x_log):
    def episodes(fraction, split_seed=0):
        return {e[2] for e in LogDataset(v2x_log, split="all", fraction=fraction, split_seed=split_seed).episodes}

    quarter, half, full = episodes(0.25), episodes(0.5), episodes(1.0)
    assert len(quarter) == 3 and len(half) == 6 and len(full) == 12
    assert quarter <= half <= full
    assert episodes(0.25) == quarter  # same seed, same subset
    assert len(episodes(0.01)) == 1  # never empty
    with pytest.raises(ValueError, match="fraction=0"):
        LogDataset(v2x_log, fraction=0)
    with pytest.raises(ValueError, match="split='dev'"):
        LogDataset(v2x_log, split="dev")


def test_ego_only_logs_yield_ego_only_items(ego_only_log, v2x_log):
    ds = LogDataset(ego_only_log, split="all")
    assert set(ds[0]) == {"camera", "nav", "disp"} and not ds.v2x
    forced = LogDataset(ego_only_log, split="all", v2x=True)
    assert not forced[0]["v2x_mask"].any() and not forced[0]["v2x"].any()
    both = LogDataset([v2x_log, ego_only_log], split="all")
    assert both.v2x and len(both) == len(LogDataset(v2x_log, split="all")) + len(ds)
    scenarios = {both.extras(i)["scenario"] for i in range(len(both))}
    assert scenarios == {"syn", "ego-only"}
    batch = next(iter(DataLoader(both, batch_size=len(both))))
    assert validate_batch(batch, omniv2x.get_preset("small")) == len(both)


def test_describe_counts(v2x_log):
    info = LogDataset(v2x_log, split="all").describe()
    assert info["samples"] == 96 and info["episodes"] == 12 and info["skipped_shards"] == 0


def _echo_count(ds) -> int:
    """Real tokens inside their ego's box grown by 1 m, over the dataset."""
    from coopdrive.v2x.tokens import self_echo_rows

    n = 0
    for i in range(len(ds)):
        item, length_width = ds[i], ds.extras(i)["ego_size"]
        n += int((self_echo_rows(item["v2x"].numpy(), *length_width, 1.0) & item["v2x_mask"].numpy()).sum())
    return n


def test_the_ego_echo_is_dropped_on_read_even_from_a_log_that_kept_it(v2x_log):
    # the synthetic source logs its tokens as decoded, echoes included (a log from before the setting)
    kept = LogDataset(v2x_log, split="all", self_echo="keep")
    dropped = LogDataset(v2x_log, split="all")  # the log's scenario has no setting: "drop"
    assert _echo_count(kept) > 0 and _echo_count(dropped) == 0
    a, b = kept[0], dropped[0]
    assert b["v2x_mask"].dtype == torch.bool and int(b["v2x_mask"].sum()) <= int(a["v2x_mask"].sum())
    with pytest.raises(ValueError, match="self_echo='maybe'"):
        LogDataset(v2x_log, split="all", self_echo="maybe")
