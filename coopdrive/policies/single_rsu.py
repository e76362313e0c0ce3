"""A single-RSU Gymnasium view of the multi-agent environment: the RSU learns what to send.

``SingleRsuEnv(scenario, ego="idm-v2x")``: the learner is ``rsu_0``; every ego follows
the named ego preset (frozen), and any other RSU sends nothing. The observation and
action spaces are rsu_0's (its tracks, the egos' BSMs and routes; a priority per track
slot), the reward its own: the team's reward minus the scenario's price per byte sent.
The episode ends with the multi-agent one.

Besides rsu_0's own info, each step's info carries the egos' episode facts the trainer
reports: ``crashed`` (some ego has collided), ``progress_m`` and ``route_length_m``
(summed over egos).

Seeds: ``reset(seed=s)`` runs episode s; ``reset()`` without a seed runs the next
episode of this view's sequence ``seed, seed + stride, seed + 2 stride, ...`` (the
constructor's ``seed`` and ``stride``), so N views with seeds s..s+N-1 and stride N run
every seed from s once.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from coopdrive.environment.checks import checked_seed
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies.team import PolicyTeam

EGO_FACTS = ("crashed", "progress_m", "route_length_m")


class SingleRsuEnv(gymnasium.Env):
    metadata = {"render_modes": [], "render_fps": 2}

    def __init__(self, scenario: str = "intersection-occluded", ego: str = "idm-v2x", *, seed: int = 0,
                 stride: int = 1, overrides: tuple[str, ...] = ()):
        self.multi = CoopDriveEnv(scenario, overrides=tuple(overrides))
        if not self.multi.rsu_names:
            raise ValueError(f"scenario {scenario!r} has no RSU to learn")
        self.learner = self.multi.rsu_names[0]
        self.team = PolicyTeam(self.multi, ego, "none", learners=(self.learner,))
        self.observation_space = self.multi.observation_space(self.learner)
        self.action_space = self.multi.action_space(self.learner)
        self.next_episode_seed, self.stride = int(checked_seed(seed)), int(stride)
        self._obs: dict[str, Any] = {}
        self._facts: dict[str, dict] = {}  # ego name -> its latest EGO_FACTS

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seed = checked_seed(seed)
        if seed is None:
            seed = self.next_episode_seed
            self.next_episode_seed += self.stride
        super().reset(seed=seed)
        self.episode_seed = seed
        self._obs, infos = self.team.reset(seed)
        self._facts = {}
        return self._obs[self.learner], self._info(infos)

    def step(self, action):
        actions = {**self.team.actions(self._obs), self.learner: action}
        obs, rewards, terms, truncs, infos = self.multi.step(actions)
        self._obs = obs
        return (obs[self.learner], rewards[self.learner], terms[self.learner], truncs[self.learner],
                self._info(infos))

    def _info(self, infos: dict[str, dict]) -> dict[str, Any]:
        for name in self.multi.ego_names:  # an ego that has left keeps its last facts
            if name in infos:
                self._facts[name] = {k: infos[name][k] for k in EGO_FACTS}
        facts = list(self._facts.values())
        return {**infos[self.learner], "crashed": any(f["crashed"] for f in facts),
                "progress_m": float(sum(f["progress_m"] for f in facts)),
                "route_length_m": float(sum(f["route_length_m"] for f in facts))}

    def close(self):
        self.multi.close()
