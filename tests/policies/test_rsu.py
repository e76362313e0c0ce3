"""RSU communication policies on constructed observations, and the agent presets."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.config import ConfigError, preset_names
from coopdrive.conventions import ROUTE_SPACING_M
from coopdrive.layout import RSU_ROUTE_POINTS, EgoFeature, TrackFeature
from coopdrive.policies import load_agent_spec, make_agent


def observation(tracks: list[dict], egos: list[dict], n_slots: int = 6) -> dict:
    """An RSU observation with the given tracks/egos (feature name -> value) and routes
    straight along each ego's velocity direction (east when standing still)."""
    obs = {
        "tracks": np.zeros((n_slots, len(TrackFeature)), np.float32),
        "tracks_mask": np.zeros(n_slots, bool),
        "egos": np.zeros((2, len(EgoFeature)), np.float32),
        "egos_mask": np.zeros(2, bool),
        "routes": np.zeros((2, RSU_ROUTE_POINTS, 2), np.float32),
    }
    for i, t in enumerate(tracks):
        slot = t.pop("slot", i)
        for k, v in t.items():
            obs["tracks"][slot, TrackFeature[k.upper()]] = v
        obs["tracks_mask"][slot] = True
    for i, e in enumerate(egos):
        for k, v in e.items():
            obs["egos"][i, EgoFeature[k.upper()]] = v
        obs["egos_mask"][i] = True
        direction = np.array([e.get("vx", 1.0), e.get("vy", 0.0)])
        direction /= np.linalg.norm(direction)
        start = np.array([e.get("x", 0.0), e.get("y", 0.0)])
        obs["routes"][i] = start + np.arange(RSU_ROUTE_POINTS)[:, None] * ROUTE_SPACING_M * direction
    return obs


EGO = {"x": 0.0, "y": 0.0, "vx": 8.0, "vy": 0.0}
SCENE = observation(
    [
        {"slot": 1, "x": 60.0, "y": 0.0},  # far ahead on the route, static
        {"slot": 2, "x": 5.0, "y": 30.0, "vx": 0.0, "vy": -1.0},  # slow, off to the side
        {"slot": 4, "x": -10.0, "y": -2.0},  # just behind the ego
    ],
    [EGO],
)


def order_of(priorities: np.ndarray) -> list[int]:
    """Slots with positive priority, highest first."""
    sent = np.flatnonzero(priorities > 0)
    return [int(i) for i in sent[np.argsort(-priorities[sent], kind="stable")]]


def test_every_preset_loads_and_outputs_a_legal_action():
    names = [n for n in preset_names("agents") if n.startswith("rsu-")]
    assert {"rsu-none", "rsu-all", "rsu-nearest-k", "rsu-random-k", "rsu-aoi", "rsu-risk"} <= set(names)
    for name in names:
        policy = make_agent(name, role="rsu")
        policy.reset(np.random.default_rng(0))
        action = policy(SCENE)
        assert action.shape == (6,) and action.dtype == np.float32
        assert np.all((action >= 0) & (action <= 1))
        assert np.all(action[~SCENE["tracks_mask"]] == 0), name


def test_none_sends_nothing_and_all_sends_nearest_to_the_rsu_first():
    assert not make_agent("rsu-none")(SCENE).any()
    # distances to the RSU: slot 1 60 m, slot 2 30.4 m, slot 4 10.2 m
    assert order_of(make_agent("rsu-all")(SCENE)) == [4, 2, 1]


def test_nearest_k_ranks_by_distance_to_the_ego():
    policy = make_agent("rsu-nearest-k", overrides=["params.k=2"])
    # distances to the ego: slot 4 10.2 m, slot 2 30.4 m, slot 1 60 m
    assert order_of(policy(SCENE)) == [4, 2]


def test_random_k_is_seeded_and_sends_exactly_k():
    policy = make_agent("rsu-random-k", overrides=["params.k=2"])
    picks = []
    for seed in (0, 0, 1, 2, 3, 4):
        policy.reset(np.random.default_rng(seed))
        picks.append(tuple(order_of(policy(SCENE))))
    assert all(len(p) == 2 and set(p) <= {1, 2, 4} for p in picks)
    assert picks[0] == picks[1]
    assert len(set(picks)) > 1


def test_age_of_information_sends_longest_unsent_first():
    scene = observation(
        [{"x": 1.0, "since_sent": 0.5}, {"x": 50.0, "since_sent": 2.0}, {"x": 20.0, "since_sent": 0.5}],
        [EGO],
    )
    # slot 1 waited longest; slots 0 and 2 tie on age and go nearest-to-the-ego first
    assert order_of(make_agent("rsu-aoi")(scene)) == [1, 0, 2]


def test_risk_ranks_a_crossing_pedestrian_above_traffic_moving_away():
    scene = observation(
        [
            {"x": 16.0, "y": -6.0, "vx": 0.0, "vy": 1.5, "is_pedestrian": 1},  # crosses the route at ~16 m in 4 s
            {"x": -15.0, "y": 3.5, "vx": -10.0},  # behind the ego, driving away
            {"x": 40.0, "y": 30.0, "vx": 0.0, "vy": 0.0},  # parked far from the route
        ],
        [EGO],
    )
    policy = make_agent("rsu-risk")
    risk = policy.risk(scene)
    assert risk[0] > 0.1 and risk[1] < 1e-3 and risk[2] < 1e-3
    assert order_of(policy(scene)) == [0, 1, 2]  # zero-risk tracks tie on the floor, by slot
    strict = make_agent("rsu-risk", overrides=["params.send_threshold=0.05"])
    assert order_of(strict(scene)) == [0]


def test_risk_without_egos_still_lets_tracks_fill_the_budget():
    scene = observation([{"x": 5.0}], [])
    action = make_agent("rsu-risk")(scene)
    assert action[0] == pytest.approx(1e-3) and not action[1:].any()


def test_bad_presets_and_parameters_are_named(tmp_path):
    bad = tmp_path / "mine.toml"
    bad.write_text('role = "rsu"\npolicy = "loudest"\n')
    with pytest.raises(ConfigError, match="policy='loudest' is not a registered rsu policy; expected one of age-of-information, all"):
        load_agent_spec(str(bad))
    with pytest.raises(ConfigError, match=r"in \[params\]: k=0 is not allowed; expected >= 1"):
        make_agent("rsu-nearest-k", overrides=["params.k=0"])
    with pytest.raises(ConfigError, match="unknown key 'params.kk'"):
        make_agent("rsu-nearest-k", overrides=["params.kk=3"])
    with pytest.raises(ConfigError, match="is an rsu policy, not an ego policy"):
        make_agent("rsu-all", role="ego")
