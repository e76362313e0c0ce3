"""Re-applying budget, latency, dropout, detection and localisation noise offline from the
logged track lists: the logged settings reproduce the logged tokens, changes act as
they should, and every draw is deterministic."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coopdrive.data.dataset import LogDataset
from coopdrive.data.replay import ReplayOptions, move_lanes, move_tokens


def _tokens(ds):
    return np.stack([ds[i]["v2x"].numpy() for i in range(len(ds))]), \
        np.stack([ds[i]["v2x_mask"].numpy() for i in range(len(ds))])


@pytest.fixture(scope="module")
def logged(v2x_log):
    return _tokens(LogDataset(v2x_log, split="all"))


def test_logged_settings_reproduce_the_logged_tokens(v2x_log, logged):
    # the same budget and latency rerun the whole SDSM path: encode, channel, decode, tokens
    again = _tokens(LogDataset(v2x_log, split="all", budget_bytes_per_s=1408.0, latency_s=0.1))
    np.testing.assert_array_equal(again[1], logged[1])
    np.testing.assert_array_equal(again[0], logged[0])


def test_a_smaller_budget_sends_fewer_objects(v2x_log, logged):
    tokens, mask = _tokens(LogDataset(v2x_log, split="all", budget_bytes_per_s=120.0))
    assert mask.sum() < 0.6 * logged[1].sum()
    assert (mask.sum(1) <= logged[1].sum(1)).all()


def test_full_dropout_and_long_latency_leave_nothing(v2x_log):
    assert not _tokens(LogDataset(v2x_log, split="all", object_dropout=1.0))[1].any()
    # arriving 2 s late, every object is older than the token builder's 1.5 s limit
    assert not _tokens(LogDataset(v2x_log, split="all", latency_s=2.0))[1].any()


def test_detection_noise_moves_objects_and_is_seeded(v2x_log):
    # the echo rule kept out: noise moves objects into and out of the ego's box, and the rows
    # that close up behind a dropped one would no longer line up with the logged rows
    logged = _tokens(LogDataset(v2x_log, split="all", self_echo="keep"))
    a = _tokens(LogDataset(v2x_log, split="all", detection_noise_m=1.0, seed=3, self_echo="keep"))
    b = _tokens(LogDataset(v2x_log, split="all", detection_noise_m=1.0, seed=3, self_echo="keep"))
    c = _tokens(LogDataset(v2x_log, split="all", detection_noise_m=1.0, seed=4, self_echo="keep"))
    np.testing.assert_array_equal(a[0], b[0])
    both = a[1] & logged[1]
    shift = np.abs(a[0][..., :2] - logged[0][..., :2])[both]
    assert 0.3 < shift.mean() < 2.0  # about 0.8 m per axis for 1 m sigma
    assert not np.array_equal(a[0], c[0])


def test_reading_order_does_not_change_the_draws(v2x_log):
    ds = LogDataset(v2x_log, split="all", object_dropout=0.5, localisation_noise=(0.5, 0.05), seed=1)
    forward = [ds[i]["v2x"].numpy() for i in range(len(ds))]
    fresh = LogDataset(v2x_log, split="all", object_dropout=0.5, localisation_noise=(0.5, 0.05), seed=1)
    backward = [fresh[i]["v2x"].numpy() for i in reversed(range(len(fresh)))][::-1]
    for x, y in zip(forward, backward):
        np.testing.assert_array_equal(x, y)


def test_localisation_paths_agree(v2x_log):
    # moving the logged tokens to the true pose == rerunning the channel with the true pose
    moved = _tokens(LogDataset(v2x_log, split="all", localisation_noise=(0.0, 0.0)))
    rerun = _tokens(LogDataset(v2x_log, split="all", localisation_noise=(0.0, 0.0), budget_bytes_per_s=1408.0))
    np.testing.assert_array_equal(moved[1], rerun[1])
    np.testing.assert_allclose(moved[0], rerun[0], atol=2e-3)


def test_localisation_noise_moves_map_lanes_rigidly(v2x_log):
    plain = LogDataset(v2x_log, split="all", use_map=True)
    noisy = LogDataset(v2x_log, split="all", use_map=True, localisation_noise=(2.0, 0.2), seed=5)
    a, b = plain[4], noisy[4]
    real = a["map_mask"].numpy()
    la, lb = a["map"].numpy()[real], b["map"].numpy()[real]
    assert np.abs(la - lb).max() > 0.5  # moved
    seg = lambda lanes: np.linalg.norm(np.diff(lanes, axis=1), axis=-1)  # noqa: E731
    np.testing.assert_allclose(seg(la), seg(lb), atol=1e-3)  # rigidly
    pose = noisy.extras(4)["pose_used"]
    assert not np.allclose(pose, noisy.extras(4)["pose_gnss"])


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-50, 50), min_size=6, max_size=6), st.floats(-3, 3), st.floats(-3, 3))
def test_moving_tokens_there_and_back_is_the_identity(values, h_old, h_new):
    rng = np.random.default_rng(0)
    tokens = rng.normal(0, 10, (16, 13)).astype(np.float32)
    angle = rng.uniform(-np.pi, np.pi, 16)
    tokens[:, 6], tokens[:, 7] = np.sin(angle), np.cos(angle)
    mask = np.arange(16) < 9
    old = np.array([values[0], values[1], h_old])
    new = np.array([values[2], values[3], h_new])
    back = move_tokens(move_tokens(tokens, mask, old, new), mask, new, old)
    np.testing.assert_allclose(back, tokens, atol=2e-3)
    assert not back[~mask].any() or np.array_equal(back[~mask], tokens[~mask])
    lanes = rng.normal(0, 20, (32, 20, 2)).astype(np.float32)
    lanes_back = move_lanes(move_lanes(lanes, mask[:16].repeat(2), old, new), mask[:16].repeat(2), new, old)
    np.testing.assert_allclose(lanes_back, lanes, atol=2e-3)


@pytest.mark.parametrize("kwargs, message", [
    ({"budget_bytes_per_s": 0.0}, "budget_bytes_per_s=0.0"),
    ({"latency_s": -1.0}, "latency_s=-1.0"),
    ({"object_dropout": 1.5}, "object_dropout=1.5"),
    ({"localisation_noise": (-1.0, 0.0)}, "localisation_noise"),
])
def test_bad_options_name_the_value(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ReplayOptions(**kwargs)


def test_a_log_without_replay_context_says_so(v2x_log_copy):
    path = v2x_log_copy / "manifest.json"
    doc = json.loads(path.read_text())
    doc["replay"] = {}
    path.write_text(json.dumps(doc))
    ds = LogDataset(v2x_log_copy, split="all", budget_bytes_per_s=500.0)
    with pytest.raises(ValueError, match="no V2X replay context for scenario 'syn'"):
        ds[0]
