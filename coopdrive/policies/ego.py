"""Ego driving policies: the non-privileged baselines beside the privileged expert.

Every ego policy has ``privileged`` (a class attribute: does it need
``env.ego_context(agent, privileged=True)``?), ``reset(rng)`` and
``plan(obs, ctx) -> (6, 2) float32`` step-wise displacements [m] in the ego frame
(x forward, y left), one per 0.5 s. They are registered by name for agent presets:

| name | knows about other road users | predicts them |
|---|---|---|
| constant-velocity | nothing (NAVSIM's constant-velocity agent) | - |
| idm-camera | the true state of every road user its camera sees (``ctx.visible``) | constant velocity |
| idm-v2x | that, plus the decoded, noisy V2X objects of ``obs["v2x"]`` | constant velocity |
| expert | the ground truth, occluded users included, and the world's rules | along their routes |

``idm-camera`` is a perception oracle for visible objects: no detector runs on the
camera image; it reads the true position, velocity, heading and size of each road user
the camera shows, and nothing of the hidden ones. So ``idm-camera`` vs ``idm-v2x``
compares "oracle for visible objects" with "that plus noisy V2X". The three IDM
policies share one planner (:mod:`.idm`), so a comparison between them isolates
knowledge, not planner quality.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.config import check
from coopdrive.conventions import PLAN_DT_S, PLAN_STEPS
from coopdrive.policies.expert import EnvExpert, Expert, ExpertParams
from coopdrive.policies.idm import Decision, IdmParams, plan_along_path
from coopdrive.policies.prediction import Obstacles, constant_velocity
from coopdrive.policies.registry import register
from coopdrive.sim.truth import ObjectClass
from coopdrive.v2x.tokens import TokenFeature as T
from coopdrive.v2x.tokens import drop_self_echo


__all__ = ["ConstantVelocity", "IdmCamera", "IdmV2x", "Expert", "ExpertParams", "EnvExpert", "IdmParams",
           "V2xParams"]


@dataclass(frozen=True)
class NoParams:
    """This policy has no parameters."""


@register("ego", "constant-velocity", NoParams)
class ConstantVelocity:
    """Straight ahead at the current speed (the lower bound every planner must beat)."""

    privileged = False

    def __init__(self, params: NoParams = NoParams()):
        self.params = params

    def reset(self, rng: np.random.Generator) -> None:
        pass

    def plan(self, obs, ctx) -> np.ndarray:
        step = np.array([ctx.speed_mps * PLAN_DT_S, 0.0], dtype=np.float32)
        return np.tile(step, (PLAN_STEPS, 1))


@register("ego", "idm-camera", IdmParams)
class IdmCamera:
    """The shared planner on the true state of the road users its camera sees
    (``ctx.visible``): a perception oracle for visible objects, with no detector, no
    noise and no V2X. Users hidden behind buildings or trucks do not exist for it."""

    privileged = False

    def __init__(self, params: IdmParams = IdmParams()):
        self.params = params
        self.last: Decision | None = None

    def reset(self, rng: np.random.Generator) -> None:
        self.last = None

    def obstacles(self, obs, ctx) -> Obstacles:
        vis = ctx.visible
        return constant_velocity(vis.position, vis.velocity, vis.heading, vis.length, vis.width, self.params.times,
                                 vulnerable=vis.classes != ObjectClass.VEHICLE)

    def plan(self, obs, ctx) -> np.ndarray:
        self.last = plan_along_path(ctx.route, ctx.speed_mps, ctx.speed_limit_mps, ctx.length_m, ctx.width_m,
                                    self.obstacles(obs, ctx), self.params)
        return self.last.plan


@dataclass(frozen=True)
class V2xParams(IdmParams):
    """The shared planner's parameters plus how V2X objects join the camera's."""

    duplicate_m: float = 2.5  # [m] a V2X object this close to a camera object is the same road user
    # [m] a V2X object inside the ego's box grown by this is the ego itself (coopdrive.v2x.tokens.drop_self_echo)
    self_margin_m: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        check(self.duplicate_m >= 0, "duplicate_m", self.duplicate_m, ">= 0")
        check(self.self_margin_m >= 0, "self_margin_m", self.self_margin_m, ">= 0")


@register("ego", "idm-v2x", V2xParams)
class IdmV2x(IdmCamera):
    """The shared planner on what :class:`IdmCamera` knows (the true state of the road
    users its camera sees) plus the V2X objects the RSUs sent (``obs["v2x"]`` tokens in
    the ego frame, with the RSU detector's noise and misses, the channel's latency and
    loss, and the ego's GNSS error)."""

    def __init__(self, params: V2xParams = V2xParams()):
        super().__init__(params)

    def obstacles(self, obs, ctx) -> Obstacles:
        camera = super().obstacles(obs, ctx)
        p = self.params
        # the RSU tracks the ego too: its own echo goes, whatever the scenario's on-board unit did
        tok, mask = drop_self_echo(np.asarray(obs["v2x"], dtype=np.float64), obs["v2x_mask"], ctx.length_m,
                                   ctx.width_m, p.self_margin_m)
        tok = tok[mask]  # (K, 13)
        if not len(tok):
            return camera
        xy = tok[:, [T.X, T.Y]]
        seen = ctx.visible.position
        if len(seen):
            dup = np.hypot(*(xy[:, None] - seen[None]).transpose(2, 0, 1)).min(axis=1) < p.duplicate_m
        else:
            dup = np.zeros(len(tok), dtype=bool)
        tok = tok[~dup]
        if not len(tok):
            return camera
        heading = np.arctan2(tok[:, T.SIN_HEADING], tok[:, T.COS_HEADING])
        vulnerable = (tok[:, T.IS_PEDESTRIAN] > 0.5) | (tok[:, T.IS_CYCLIST] > 0.5)
        v2x = constant_velocity(tok[:, [T.X, T.Y]], tok[:, [T.VX, T.VY]], heading, tok[:, T.LENGTH], tok[:, T.WIDTH],
                                p.times, vulnerable=vulnerable)
        return camera.concat(v2x)

