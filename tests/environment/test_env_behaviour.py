"""What the environment does: V2X reaches the ego only through the channel, priorities
decide what is sent, bytes are counted, episodes are deterministic, bad actions fail
loudly."""

from __future__ import annotations

import numpy as np
import pytest

import coopdrive
from coopdrive.scenario import scenario_names

SHORT = ("world.duration_s=6",)
CRUISE = np.tile([3.0, 0.0], (6, 1)).astype(np.float32)  # 6 m/s straight ahead


def actions_for(env, rsu_priority: float = 1.0) -> dict:
    return {a: CRUISE if a.startswith("ego") else np.full(32, rsu_priority, np.float32) for a in env.agents}


def run(env, seed: int, rsu_priority: float = 1.0):
    """Every (obs, rewards, terminations, truncations, infos) of one full episode."""
    out = [env.reset(seed=seed)]
    while env.agents:
        out.append(env.step(actions_for(env, rsu_priority)))
    return out


def assert_same(a, b, where=""):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)


@pytest.mark.parametrize("scenario", scenario_names())
def test_same_seed_and_actions_give_a_bit_identical_episode(scenario):
    first = run(coopdrive.parallel_env(scenario, overrides=SHORT), seed=7)
    second = run(coopdrive.parallel_env(scenario, overrides=SHORT), seed=7)
    assert len(first) >= 2
    assert_same(first, second)


def test_a_different_seed_gives_a_different_episode():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    a, b = run(env, seed=1), run(env, seed=2)
    assert not np.array_equal(a[0][0]["ego_0"]["camera"], b[0][0]["ego_0"]["camera"])


def test_v2x_tokens_arrive_only_when_the_rsu_sends_and_bytes_add_up():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    for priority, expect_tokens in ((0.0, False), (1.0, True)):
        env.reset(seed=3)
        tokens, sent, received = 0, 0, 0
        for _ in range(4):
            obs, rewards, _, _, infos = env.step(actions_for(env, priority))
            tokens += int(obs["ego_0"]["v2x_mask"].sum())
            sent += infos["rsu_0"]["bytes_sent"]
            received += infos["ego_0"]["bytes_received"]
        assert (tokens > 0) == expect_tokens
        assert (sent > 0) == expect_tokens
        # a lossless link within range: every SDSM byte sent reaches the one ego
        assert received == sent == env.channel.bytes_sent("rsu_0")
        assert infos["rsu_0"]["bytes_sent_total"] == sent
        # the RSU pays for its bytes
        price = env.scenario.rewards.price_per_byte
        assert rewards["rsu_0"] == pytest.approx(infos["rsu_0"]["term_team"] - price * infos["rsu_0"]["bytes_sent"])


def test_a_tight_budget_sends_fewer_objects_than_a_loose_one():
    counts = {}
    for budget in (200, 100000):
        env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT + (
            f"channel.default.budget_bytes_per_s={budget}", f"channel.default.burst_bytes={budget}"))
        env.reset(seed=3)
        for _ in range(4):
            env.step(actions_for(env))
        stats = env.channel.link("rsu_0").stats
        assert stats.bytes_sent <= budget + 4 * 0.5 * budget  # the bucket never overspends
        counts[budget] = stats.items_sent
    assert 0 < counts[200] < counts[100000]


def test_rsu_hears_the_ego_bsm_and_sees_its_route():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    obs, _ = env.reset(seed=0)
    assert obs["rsu_0"]["egos_mask"].sum() == 0  # nothing heard before the first step
    obs, *_ = env.step(actions_for(env))
    assert obs["rsu_0"]["egos_mask"][0] == 1
    ego_xy = env.snapshot.position[env.snapshot.ego_rows[0]] - env.roadside["rsu_0"].position
    # the BSM was sent at the step's start: the ego moved ~3 m since, plus GNSS error
    assert np.hypot(*(obs["rsu_0"]["egos"][0, :2] - ego_xy)) < 6.0
    assert np.hypot(*(obs["rsu_0"]["routes"][0, 0] - ego_xy)) < 1.0


def test_map_lanes_arrive_when_the_scenario_broadcasts_a_map():
    quiet = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    loud = coopdrive.parallel_env("intersection-occluded", overrides=SHORT + ("map_rate_hz=1",))
    for env, expected in ((quiet, 0), (loud, 24)):
        env.reset(seed=0)
        obs, *_ = env.step(actions_for(env, 0.0))
        assert obs["ego_0"]["map_mask"].sum() == expected
    assert loud.channel.bytes_sent("rsu_0:map") == 594


def test_occluded_preset_hides_road_users_that_the_rsu_tracks():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    hidden_tracked = 0
    for seed in range(3):
        env.reset(seed=seed)
        while env.agents:
            _, _, _, _, infos = env.step(actions_for(env))
            if "ego_0" in infos:
                assert infos["ego_0"]["hidden_tracked"] <= infos["ego_0"]["hidden"]
                hidden_tracked += infos["ego_0"]["hidden_tracked"]
    assert hidden_tracked > 0


def test_render_draws_the_scene():
    env = coopdrive.parallel_env("intersection-occluded", render_mode="rgb_array", overrides=SHORT)
    env.reset(seed=0)
    env.step(actions_for(env))
    image = env.render()
    assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 5


@pytest.mark.parametrize(
    "agent, action, error, message",
    [
        ("ego_0", np.zeros((5, 2)), ValueError, r"action of ego_0 has shape \(5, 2\); expected a Box of shape \(6, 2\)"),
        ("ego_0", np.full((6, 2), np.nan), ValueError, "action of ego_0 contains NaN or inf"),
        ("rsu_0", np.full(32, np.inf), ValueError, "action of rsu_0 contains NaN or inf"),
        ("ego_9", CRUISE, KeyError, r"actions for unknown agents \['ego_9'\]"),
    ],
)
def test_bad_actions_are_named_errors_and_leave_the_world_untouched(agent, action, error, message):
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    env.reset(seed=0)
    before = env.world.time_s
    actions = actions_for(env)
    actions[agent] = action
    with pytest.raises(error, match=message):
        env.step(actions)
    assert env.world.time_s == before


def test_missing_action_and_step_after_the_end():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    env.reset(seed=0)
    with pytest.raises(KeyError, match=r"no action for live agents \['rsu_0'\]"):
        env.step({"ego_0": CRUISE})
    while env.agents:
        env.step(actions_for(env))
    with pytest.raises(RuntimeError, match="step\\(\\) called after the episode ended"):
        env.step({})


def test_out_of_range_actions_are_clamped_with_a_warning():
    env = coopdrive.parallel_env("intersection-occluded", overrides=SHORT)
    env.reset(seed=0)
    actions = actions_for(env, 3.0)
    with pytest.warns(RuntimeWarning, match="action of rsu_0 outside its space was clamped"):
        env.step(actions)


def test_heading_steps_are_the_unwrapped_differences():
    """The comfort terms' yaw steps: np.diff(np.unwrap(h)) in value, with and without a
    step across the +-pi seam (where the shortcut hands over to np.unwrap)."""
    from coopdrive.environment.parallel import _heading_steps

    rng = np.random.default_rng(0)
    seams = 0
    for _ in range(300):
        h = np.cumsum(rng.normal(0.0, 0.4, 6)) + rng.uniform(-np.pi, np.pi)
        h = (h + np.pi) % (2 * np.pi) - np.pi  # wrapped as headings are: some steps jump by ~2 pi
        seams += bool((np.abs(np.diff(h)) >= np.pi).any())
        np.testing.assert_array_equal(_heading_steps(h), np.diff(np.unwrap(h)))
    assert 20 < seams < 280  # both branches ran
