"""The simulator as a log source: `coopdrive collect` with the real env writes rows the
dataset reads, and replaying a log with its own V2X settings gives back exactly the
tokens the ego saw online."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.data import LogDataset
from coopdrive.data.collect import collect
from coopdrive.data.sources import get_source, plan_specs


@pytest.fixture(scope="module")
def env_log(tmp_path_factory):
    out = tmp_path_factory.mktemp("log")
    resolved = get_source("intersection-occluded", "expert", "rsu-risk")
    specs = plan_specs("intersection-occluded", resolved.config, episodes=2, base_seed=5)
    collect(out, resolved.source, specs, workers=1, replay={"intersection-occluded": resolved.replay}, progress=False)
    return out


def test_env_rows_read_back_as_planner_batches(env_log):
    ds = LogDataset(env_log, split="train", splits=(1.0, 0.0, 0.0))
    assert len(ds) > 20
    item = ds[0]
    assert item["camera"].shape == (2, 3, 64, 192) and item["disp"].shape == (6, 2)
    assert item["v2x"].shape == (16, 13) and item["v2x_mask"].dtype.is_floating_point is False
    # the expert drives forwards along its route: positive forward displacement on average
    disp = np.stack([ds[i]["disp"].numpy() for i in range(len(ds))])
    assert disp[:, :, 0].mean() > 1.0


def test_replay_with_the_logged_budget_reproduces_the_online_tokens(env_log):
    online = LogDataset(env_log, split="train", splits=(1.0, 0.0, 0.0))
    replayed = LogDataset(env_log, split="train", splits=(1.0, 0.0, 0.0), budget_bytes_per_s=1408.0)
    tight = LogDataset(env_log, split="train", splits=(1.0, 0.0, 0.0), budget_bytes_per_s=150.0)
    filled = 0
    for i in range(len(online)):
        a, b = online[i], replayed[i]
        np.testing.assert_array_equal(a["v2x_mask"].numpy(), b["v2x_mask"].numpy())
        np.testing.assert_allclose(a["v2x"].numpy(), b["v2x"].numpy(), atol=1e-5)
        filled += int(a["v2x_mask"].sum())
    assert filled > 0
    assert sum(int(tight[i]["v2x_mask"].sum()) for i in range(len(tight))) < filled


def test_dagger_rows_take_the_experts_plan_at_the_visited_state_as_their_target(tmp_path):
    from coopdrive.data.env_source import EnvEpisodeSource
    from coopdrive.environment.parallel import CoopDriveEnv
    from coopdrive.policies import make_agent
    from coopdrive.policies.team import PolicyTeam

    scenario, overrides = "intersection-ego", ("world.duration_s=6",)
    resolved = get_source(scenario, "constant-velocity", "rsu-none")
    specs = plan_specs(scenario, resolved.config, episodes=1, base_seed=3)
    source = EnvEpisodeSource(scenario, "constant-velocity", "rsu-none", overrides, expert_labels=True)
    collect(tmp_path, source, specs, workers=1, progress=False)
    ds = LogDataset(tmp_path, split="all")
    steps = [ds.extras(i)["step"] for i in range(len(ds))]
    assert len(ds) == 12 and steps == list(range(12))  # labels make every row complete, to the episode's end

    # the same episode driven by hand: the expert's plan at each state is the row's target
    env = CoopDriveEnv(scenario, overrides=overrides, expert=make_agent("expert", role="ego").env_expert())
    team = PolicyTeam(env, "constant-velocity", "rsu-none")
    obs, infos = team.reset(specs[0].seed)
    labels = []
    while env.agents:
        labels.append(infos["ego_0"]["expert_plan"])
        obs, _, _, _, infos = env.step(team.actions(obs))
    for i, step in enumerate(steps):
        np.testing.assert_array_equal(ds[i]["disp"].numpy(), labels[step])
    # and they are not the constant-velocity ego's own future, which goes straight on
    assert any(not np.allclose(ds[i]["disp"].numpy(), ds[0]["disp"].numpy()) for i in range(len(ds)))
