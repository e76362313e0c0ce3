"""Policies for every agent of a :class:`~coopdrive.environment.parallel.CoopDriveEnv`.

:class:`PolicyTeam` drives the egos with one ego agent preset and the RSUs with one RSU
agent preset (names or paths, with ``--set params.x=...`` overrides each). The closed-
loop evaluation, the env as a log source and the digest test all run episodes with it;
the single-ego Gymnasium view drives every agent but its learner with one.

An ego policy class with a ``plan_batch(policies, obs_list, ctx_list) -> list[plan]``
classmethod (a learned planner: one forward for all egos is cheaper than one each) is
asked once per step for every live ego the team drives; the others plan ego by ego.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.environment.seeds import policy_streams
from coopdrive.policies import make_agent


class PolicyTeam:
    """Policies for every agent of ``env`` but the ``learners`` (whose actions come from
    elsewhere): ``ego`` and ``rsu`` are agent preset names (or paths), with optional
    ``--set params.x=...`` overrides each."""

    def __init__(self, env: CoopDriveEnv, ego: str, rsu: str, ego_overrides: tuple[str, ...] = (),
                 rsu_overrides: tuple[str, ...] = (), *, learners: tuple[str, ...] = ()):
        self.env = env
        self.egos = {name: make_agent(ego, role="ego", overrides=ego_overrides)
                     for name in env.ego_names if name not in learners}
        self.rsus = {name: make_agent(rsu, role="rsu", overrides=rsu_overrides)
                     for name in env.rsu_names if name not in learners}
        if any(getattr(p, "observes_odometry", False) for p in self.egos.values()):
            env.observe_odometry()  # a planner reading ego_status gets it

    def reset(self, seed: int | None) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed)
        # Policies draw from their own streams of the episode seed: the episode is fixed by it.
        policies = [*self.egos.values(), *self.rsus.values()]
        for policy, stream in zip(policies, policy_streams(seed, len(policies))):
            policy.reset(np.random.default_rng(stream))
        return obs, infos

    def actions(self, obs: dict[str, Any]) -> dict[str, np.ndarray]:
        """The action of every live agent the team drives (learners left out)."""
        egos = [name for name in self.env.agents if name in self.egos]
        contexts = {name: self.env.ego_context(name, privileged=self.egos[name].privileged) for name in egos}
        plans = {}
        batched = getattr(type(self.egos[egos[0]]), "plan_batch", None) if egos else None
        if batched is not None:  # every ego of the team has the same preset, hence the same class
            done = batched([self.egos[n] for n in egos], [obs[n] for n in egos], [contexts[n] for n in egos])
            plans = dict(zip(egos, done))
        out = {}
        for name in self.env.agents:
            if name in self.egos:
                out[name] = plans[name] if name in plans else self.egos[name].plan(obs[name], contexts[name])
            elif name in self.rsus:
                out[name] = self.rsus[name](obs[name])
        return out
