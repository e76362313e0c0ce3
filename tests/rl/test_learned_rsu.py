"""The learned RSU policy: its scorer (equivariant over track slots, invariant over ego
order, silent on empty slots), the masked score distribution PPO trains, the scorer's
round trip through its folder, and the single-RSU view it learns in."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from coopdrive.config import ConfigError
from coopdrive.environment.roadside import MAX_TRACKS
from coopdrive.layout import RSU_ROUTE_POINTS, EgoFeature, TrackFeature
from coopdrive.policies.learned_rsu import (
    LearnedParams,
    LearnedRsu,
    load_scorer,
    save_scorer,
    track_scorer,
)
from coopdrive.rl.rsu import MaskedNormal, ScoresToAction


def _observation(seed: int, tracks: int = 5, egos: int = 2) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = {
        "tracks": np.zeros((MAX_TRACKS, len(TrackFeature)), np.float32),
        "tracks_mask": np.zeros(MAX_TRACKS, bool),
        "egos": rng.normal(0, 10, (egos, len(EgoFeature))).astype(np.float32),
        "egos_mask": np.ones(egos, bool),
        "routes": rng.normal(0, 20, (egos, RSU_ROUTE_POINTS, 2)).astype(np.float32),
    }
    obs["tracks"][:tracks] = rng.normal(0, 10, (tracks, len(TrackFeature)))
    obs["tracks_mask"][:tracks] = True
    return obs


def _randomized(seed: int = 0):
    torch.manual_seed(seed)
    scorer = track_scorer(16)
    with torch.no_grad():
        for p in scorer.parameters():
            p.normal_(0, 0.5)
    return scorer.eval()


def _scores(scorer, obs) -> torch.Tensor:
    keys = ("tracks", "tracks_mask", "egos", "egos_mask", "routes")
    with torch.no_grad():
        return scorer(*[torch.as_tensor(obs[k])[None] for k in keys])[0]


def test_scores_follow_their_tracks_and_ignore_ego_order():
    scorer, obs = _randomized(), _observation(1)
    base = _scores(scorer, obs)
    perm = np.random.default_rng(2).permutation(MAX_TRACKS)
    moved = {**obs, "tracks": obs["tracks"][perm], "tracks_mask": obs["tracks_mask"][perm]}
    torch.testing.assert_close(_scores(scorer, moved), base[perm], atol=1e-5, rtol=1e-5)
    swapped = {**obs, "egos": obs["egos"][::-1].copy(), "routes": obs["routes"][::-1].copy()}
    torch.testing.assert_close(_scores(scorer, swapped), base, atol=1e-5, rtol=1e-5)
    # a track's score depends on the egos: move one ego and the scores change
    shifted = {**obs, "egos": obs["egos"] + np.float32(5.0)}
    assert not torch.allclose(_scores(scorer, shifted)[:5], base[:5])


def test_a_fresh_scorer_sends_every_track_at_half_priority_and_empty_slots_never(tmp_path):
    policy_dir = save_scorer(track_scorer(), tmp_path / "rsu")
    policy = LearnedRsu(LearnedParams(checkpoint=str(policy_dir)))
    out = policy(_observation(3, tracks=7))
    assert out.dtype == np.float32 and out.shape == (MAX_TRACKS,)
    np.testing.assert_array_equal(out[:7], np.full(7, 0.5, np.float32))
    np.testing.assert_array_equal(out[7:], np.zeros(MAX_TRACKS - 7, np.float32))


def test_the_scorer_round_trips_through_its_folder(tmp_path):
    scorer = _randomized(4)
    loaded = load_scorer(save_scorer(scorer, tmp_path / "s"))
    obs = _observation(5)
    torch.testing.assert_close(_scores(loaded, obs), _scores(scorer, obs), atol=0, rtol=0)
    with pytest.raises(ConfigError, match="no scorer in .*expected scorer.json"):
        load_scorer(tmp_path / "missing")


def test_the_masked_normal_scores_occupied_slots_only():
    g = torch.Generator().manual_seed(0)
    loc, scale = torch.randn(3, 6, generator=g), torch.rand(3, 6, generator=g) + 0.1
    mask = torch.tensor([[1, 1, 0, 0, 0, 0], [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0]], dtype=torch.bool)
    dist = MaskedNormal(loc, scale, mask)
    x = torch.randn(3, 6, generator=g)
    expected = torch.stack([torch.distributions.Normal(loc[i][mask[i]], scale[i][mask[i]]).log_prob(x[i][mask[i]]).sum()
                            for i in range(3)])
    torch.testing.assert_close(dist.log_prob(x), expected)
    y = x.clone()
    y[~mask] = 100.0  # what an empty slot's score is changes nothing
    torch.testing.assert_close(dist.log_prob(y), dist.log_prob(x))
    assert float(dist.entropy()[2]) == 0.0 and torch.equal(dist.deterministic_sample, loc)
    prio = ScoresToAction()(torch.tensor([[-0.3, 0.4, 1.7]]), torch.tensor([[True, True, False]]))
    torch.testing.assert_close(prio, torch.tensor([[0.0, 0.4, 0.0]]))


def test_the_single_rsu_view_runs_its_seed_sequence_and_charges_the_rsu_its_bytes():
    from coopdrive.policies.single_rsu import SingleRsuEnv

    quiet, loud = (SingleRsuEnv("intersection-occluded", "idm-v2x", seed=10, stride=3) for _ in range(2))
    obs, info = quiet.reset()
    assert quiet.episode_seed == 10 and obs["tracks"].shape == (MAX_TRACKS, len(TrackFeature))
    assert info["crashed"] is False and info["route_length_m"] > 0
    quiet.reset()
    assert quiet.episode_seed == 13  # the next of its sequence
    obs, _ = quiet.reset(seed=10)
    same, _ = loud.reset()
    np.testing.assert_array_equal(same["tracks"], obs["tracks"])  # the same seed, the same episode
    silent = np.zeros(MAX_TRACKS, np.float32)
    while not obs["tracks_mask"].any():  # until the tracker has confirmed a road user
        obs, *_ = quiet.step(silent)
        loud.step(silent)
    _, r_quiet, *_, i_quiet = quiet.step(silent)
    _, r_loud, *_, i_loud = loud.step(np.where(obs["tracks_mask"], 1.0, 0.0).astype(np.float32))
    # one step with the same team terms (the ego reads what arrived only at its next plan): the
    # RSU that sent pays for its bytes
    price = quiet.multi.scenario.rewards.price_per_byte
    assert i_loud["bytes_sent"] > i_quiet["bytes_sent"]
    assert r_loud == pytest.approx(r_quiet - price * (i_loud["bytes_sent"] - i_quiet["bytes_sent"]), abs=1e-9)
    quiet.close()
    loud.close()


def test_learning_curves_pool_iterations_by_their_episodes():
    from coopdrive.rl.curves import pooled_curves

    rows = [{"frames": "8", "episodes": "0", "return": "nan", "collision": "nan", "route_completion": "nan"},
            {"frames": "16", "episodes": "1", "return": "4", "collision": "1", "route_completion": "0.5"},
            {"frames": "24", "episodes": "3", "return": "8", "collision": "0", "route_completion": "1.0"}]
    c = pooled_curves(rows, window=1)
    assert c["frames"] == [8, 16, 24] and np.isnan(c["collision"][0])
    assert c["collision"][1:] == [1.0, 0.0] and c["return"][1:] == [4.0, 8.0]
    c = pooled_curves(rows, window=2)  # the last point pools 1 + 3 episodes
    assert c["collision"][2] == pytest.approx(0.25) and c["return"][2] == pytest.approx(7.0)
