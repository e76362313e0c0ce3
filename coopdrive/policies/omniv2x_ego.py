"""The OmniV2X planner as an ego policy: the learned, non-privileged planner in the gym.

``omniv2x`` reads its observation only (the camera frames, the nav command, the V2X
object tokens and, if its checkpoint was trained with them, the MAP lanes), never the
ego context: no route, no speed, no ground truth. Its batch is built by
:func:`coopdrive.planner_inputs.planner_inputs`, exactly as ``LogDataset`` builds a
training item from a logged row, and a plan is the planner's 6 step-wise displacements
[m] in the ego frame, sampled with ``steps`` Euler steps from noise drawn from the
policy's own generator (seeded from ``reset(rng)``: the same episode seed, the same
plans), or, with ``params.noise_policy``, from a DSRL run's noise policy (loc + scale x
that draw: ``noise_scale`` 0 takes its mean).

``PolicyTeam`` plans every ego of a step in one batched forward
(:meth:`Omniv2xEgo.plan_batch`); each ego's noise still comes from its own generator,
so a batched plan equals the ego's own :meth:`~Omniv2xEgo.plan` to float32 rounding.
The planner is loaded once per process and checkpoint (an env builds a policy per ego,
an evaluation an env per episode batch).

torch and ``omniv2x`` are imported when a policy is built, not when the registry is:
listing agents or running scripted ones never loads them.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from coopdrive.config import ConfigError, check
from coopdrive.conventions import PLAN_STEPS
from coopdrive.policies.registry import register

# The planner that ships with the package (package data, filled by training `small` on
# the expert's logs); params.checkpoint = "" means this one.
SHIPPED_CHECKPOINT = Path(__file__).resolve().parent.parent / "checkpoints" / "omniv2x-small"
CONFIG_FILE = "config.json"  # omniv2x.checkpoint.CONFIG_FILE: what makes a folder a planner checkpoint


@dataclass(frozen=True)
class Omniv2xParams:
    """Which planner the ego runs and what it gives it."""

    checkpoint: str = ""  # a planner folder (config.json + model.safetensors); "" = the shipped one
    steps: int = 20  # [1] Euler steps per plan
    noise_scale: float = 1.0  # [1] scale of the flow's starting noise; 0 = the same plan for the same input
    noise_policy: str = ""  # a coopdrive rl --preset dsrl run folder: draw the noise from its noise policy
    v2x: bool = True  # give it obs["v2x"]; False: the same weights with the V2X context left out
    map: bool = True  # give it the MAP lanes, if its checkpoint was trained with them (use_map)
    device: str = "cpu"  # torch device it runs on ("cpu", "cuda", "cuda:1", ...)

    def __post_init__(self) -> None:
        check(isinstance(self.steps, int) and not isinstance(self.steps, bool) and 1 <= self.steps <= 1000,
              "steps", self.steps, "an int in 1..1000")
        check(self.noise_scale >= 0, "noise_scale", self.noise_scale, ">= 0")
        check(isinstance(self.device, str) and self.device.split(":")[0] in ("cpu", "cuda", "mps"),
              "device", self.device, "'cpu', 'cuda', 'cuda:N' or 'mps'")


def checkpoint_folder(params: Omniv2xParams) -> Path:
    """The planner folder ``params`` names, checked to hold a checkpoint config."""
    folder = Path(params.checkpoint).expanduser() if params.checkpoint else SHIPPED_CHECKPOINT
    if not (folder / CONFIG_FILE).is_file():
        what = "the shipped planner checkpoint" if not params.checkpoint else "params.checkpoint"
        raise ConfigError(
            f"omniv2x ego: {what} is missing: no {CONFIG_FILE} in {folder.resolve()}; train a planner with "
            f"`coopdrive train` and set params.checkpoint=<its planner folder> (e.g. --ego-set "
            f"params.checkpoint=runs/x/planner)")
    return folder.resolve()


@functools.lru_cache(maxsize=8)
def _cached_planner(folder: str, stamp: tuple[int, int], device: str):
    """The planner of ``folder`` on ``device``, in eval mode; ``stamp`` (mtime, size of its
    weights) keys the cache, so a folder rewritten in place is read again."""
    import omniv2x

    return omniv2x.load_planner(folder).to(device).eval()


def load_ego_planner(params: Omniv2xParams):
    """The planner ``params`` name, loaded once per process, checkpoint and device."""
    folder = checkpoint_folder(params)
    weights = folder / "model.safetensors"
    stat = weights.stat() if weights.is_file() else None
    stamp = (stat.st_mtime_ns, stat.st_size) if stat else (0, 0)
    model = _cached_planner(str(folder), stamp, params.device)
    if model.cfg.horizon != PLAN_STEPS:
        raise ConfigError(f"omniv2x ego: the planner in {folder} plans {model.cfg.horizon} steps; the gym's "
                          f"action is {PLAN_STEPS}")
    return model


@functools.lru_cache(maxsize=8)
def _cached_noise_policy(run: str, stamp: tuple[int, int], model):
    from coopdrive.policies.noise_policy import load_noise_policy

    return load_noise_policy(run, model)


def load_dsrl_noise(run: str, model):
    """A DSRL run's noise policy over ``model``, loaded once per process, run and planner
    (read again when the run rewrites it)."""
    from coopdrive.policies.noise_policy import WEIGHTS_FILE

    file = Path(run).expanduser() / WEIGHTS_FILE
    stat = file.stat() if file.is_file() else None
    return _cached_noise_policy(run, (stat.st_mtime_ns, stat.st_size) if stat else (0, 0), model)


@register("ego", "omniv2x", Omniv2xParams)
class Omniv2xEgo:
    """The OmniV2X planner on the ego's observation (see the module docstring)."""

    privileged = False

    def __init__(self, params: Omniv2xParams = Omniv2xParams()):
        self.params = params
        self.model = load_ego_planner(params)
        self.noise_policy = load_dsrl_noise(params.noise_policy, self.model) if params.noise_policy else None
        self.use_map = bool(params.map and self.model.cfg.use_map)
        self.generator = None  # torch.Generator, made by reset

    def reset(self, rng: np.random.Generator) -> None:
        import torch

        self.generator = torch.Generator().manual_seed(int(rng.integers(0, 2 ** 63 - 1)))

    def inputs(self, obs: dict[str, Any]) -> dict:
        """The planner tensors of one observation (no batch dimension)."""
        from coopdrive.planner_inputs import planner_inputs

        return planner_inputs(
            obs["camera"], int(obs["nav"]),
            v2x=obs["v2x"] if self.params.v2x else None, v2x_mask=obs["v2x_mask"] if self.params.v2x else None,
            lanes=obs["map"] if self.use_map else None, lane_mask=obs["map_mask"] if self.use_map else None,
            lane_points=self.model.cfg.lane_points, ego_status=self._ego_status(obs))

    @property
    def observes_odometry(self) -> bool:
        """Does the checkpoint's planner read ``obs["ego_status"]`` (its ``ego_status`` option)?"""
        return bool(self.model.cfg.ego_status)

    def _ego_status(self, obs: dict[str, Any]):
        if not self.observes_odometry:
            return None
        if "ego_status" not in obs:
            raise ValueError("this checkpoint's planner reads odometry (ego_status = true): the env must observe "
                             "it (CoopDriveEnv(observe_ego_status=True); PolicyTeam asks for it)")
        return obs["ego_status"]

    def plan(self, obs: dict[str, Any], ctx: Any) -> np.ndarray:
        """(6, 2) float32 step-wise displacements [m], ego frame; ``ctx`` is never read."""
        return type(self).plan_batch([self], [obs], [ctx])[0]

    @classmethod
    def plan_batch(cls, policies: Sequence[Omniv2xEgo], obs_list: Sequence[dict[str, Any]],
                   ctx_list: Sequence[Any]) -> list[np.ndarray]:
        """One forward for several egos: ``policies[i]`` plans for ``obs_list[i]``, with
        noise from its own generator. The policies share one preset (one planner)."""
        import torch

        from coopdrive.planner_inputs import collate
        from omniv2x import FlowPlanner

        if not policies or not len(policies) == len(obs_list) == len(ctx_list):
            raise ValueError(f"plan_batch: {len(policies)} policies, {len(obs_list)} observations and "
                             f"{len(ctx_list)} contexts; expected the same number, at least one")
        first = policies[0]
        if any(p.params != first.params for p in policies):
            raise ValueError("plan_batch: the policies have different params; batch only one preset's egos")
        if any(p.generator is None for p in policies):
            raise RuntimeError("plan_batch: reset(rng) the policy before it plans")
        model = first.model
        batch = collate([p.inputs(obs) for p, obs in zip(policies, obs_list)], first.params.device)
        kwargs = {}
        if isinstance(model, FlowPlanner):  # each ego's starting noise from its own generator
            eps = first.params.noise_scale * torch.cat(
                [torch.randn((1, model.cfg.horizon, 2), generator=p.generator) for p in policies])
            if first.noise_policy is not None:  # DSRL: loc + scale * eps (its mean for noise_scale 0)
                with torch.no_grad():
                    kwargs["context"] = model.encode(batch)  # encoded once, for the noise policy and the plan
                    loc, scale = first.noise_policy.parameters_from(kwargs["context"])
                eps = loc + scale * eps.to(first.params.device)
            kwargs["noise"] = eps
        disp = model.sample(batch, steps=first.params.steps, **kwargs)  # (B, 6, 2) m
        out = disp.detach().to("cpu", torch.float32).numpy()
        return [np.ascontiguousarray(out[i]) for i in range(len(policies))]
