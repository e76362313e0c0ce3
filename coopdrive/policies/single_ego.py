"""A single-ego Gymnasium view of the multi-agent environment, for single-agent libraries.

``coopdrive.gym_env(scenario, rsu="risk")``: the learner drives ``ego_0``; every RSU is
driven by the named RSU policy preset (``risk`` or ``rsu-risk``, as everywhere, or a path), and
any other egos by the privileged expert. Observation and action spaces are ego_0's.
The episode ends when ego_0 terminates or the scenario's time is up.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from coopdrive.environment.checks import checked_seed
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies.team import PolicyTeam


class SingleEgoEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, scenario: str = "intersection-occluded", rsu: str = "risk", *,
                 render_mode: str | None = None, observe_speed: bool = False, observe_ego_status: bool = False,
                 overrides: tuple[str, ...] = ()):
        self.multi = CoopDriveEnv(scenario, render_mode=render_mode, observe_speed=observe_speed,
                                  observe_ego_status=observe_ego_status, overrides=tuple(overrides))
        self.render_mode = render_mode
        self.learner = self.multi.ego_names[0]
        self.team = PolicyTeam(self.multi, "expert", rsu, learners=(self.learner,))  # the other egos and the RSUs
        self.observation_space = self.multi.observation_space(self.learner)
        self.action_space = self.multi.action_space(self.learner)
        self._obs: dict[str, Any] = {}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = checked_seed(seed)  # before Gymnasium's own check, so bad seeds read as in the multi-agent env
        super().reset(seed=seed)
        # the team's policies draw from the policy streams of the same seed: an episode is fixed by it
        self._obs, infos = self.team.reset(seed)
        return self._obs[self.learner], infos[self.learner]

    def step(self, action):
        actions = {**self.team.actions(self._obs), self.learner: action}
        obs, rewards, terms, truncs, infos = self.multi.step(actions)
        self._obs = obs
        return obs[self.learner], rewards[self.learner], terms[self.learner], truncs[self.learner], infos[self.learner]

    def render(self):
        return self.multi.render()

    def close(self):
        self.multi.close()
