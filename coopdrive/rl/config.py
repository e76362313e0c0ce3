"""RL presets: what ``coopdrive rl --preset NAME`` trains and how.

An RL preset is an agent preset with ``role = "rl"`` (``agents/reinflow.toml``,
``agents/dsrl.toml``):

```toml
summary = "..."
role = "rl"
method = "reinflow"       # "reinflow" (fine-tune the planner), "dsrl" (steer its noise) or
                          # "rsu" (the RSU's communication policy, against the frozen `ego` preset)

[rewards]                 # the scenario's reward weights for this run (RewardConfig fields)
collision = -10.0

[env]                     # the worlds a rollout steps
num_envs = 8
workers = 2

[ppo]                     # the PPO update
clip_epsilon = 0.01
```

:func:`load_rl_preset` reads one (name or path) with ``--set`` overrides; unknown keys
are :class:`~coopdrive.config.ConfigError` naming the file.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

from coopdrive.config import check, load_role_preset, role_preset_names
from coopdrive.metrics.rewards import RewardConfig

RL_ROLE = "rl"


@dataclass(frozen=True)
class EnvSpec:
    """The vector env a rollout steps: ``num_envs`` worlds split over ``workers`` processes."""

    num_envs: int = 8  # worlds stepped in lock-step; the planner plans all of them in one forward
    workers: int = 2  # env worker processes
    rollout_steps: int = 32  # policy steps (0.5 s) per world per PPO iteration
    seed: int = 100_000  # first episode seed; training seeds run upwards from it, far from eval seeds
    budget_bps: float = 0.0  # [B/s] each RSU's SDSM fill rate, as coopdrive sweep sets it; 0 = the scenario's link

    def __post_init__(self) -> None:
        check(self.num_envs >= 1, "num_envs", self.num_envs, ">= 1")
        check(1 <= self.workers <= self.num_envs, "workers", self.workers, f"in 1..num_envs ({self.num_envs})")
        check(self.rollout_steps >= 1, "rollout_steps", self.rollout_steps, ">= 1")
        check(self.seed >= 0, "seed", self.seed, ">= 0")
        check(self.budget_bps >= 0, "budget_bps", self.budget_bps, ">= 0 (0 = the scenario's link)")


@dataclass(frozen=True)
class PPOSpec:
    """ClipPPOLoss, GAE and the optimiser (ReinFlow's reported settings by default)."""

    epochs: int = 5  # passes over each rollout
    minibatch: int = 64  # frames per gradient step
    clip_epsilon: float = 0.01  # PPO ratio clip
    gamma: float = 0.99  # discount per 0.5 s step
    gae_lambda: float = 0.95
    actor_lr: float = 4.5e-5  # the planner's weights (reinflow) or the noise policy (dsrl)
    noise_lr: float = 1e-3  # reinflow: the noise-scale head
    critic_lr: float = 6.5e-4
    critic_coef: float = 0.5  # weight of the value loss
    entropy_coef: float = 0.0  # dsrl only (the chain has no closed-form entropy; its noise is bounded instead)
    kl_coef: float = 0.05  # weight of the KL anchor per dimension: to the imitation planner (reinflow), to N(0, I) (dsrl)
    max_grad_norm: float = 1.0
    checkpoint_every: int = 5  # iterations between state/ and planner/ writes
    seed: int = 0  # torch generator: the chain's noise, minibatch order

    def __post_init__(self) -> None:
        check(self.epochs >= 1, "epochs", self.epochs, ">= 1")
        check(self.minibatch >= 1, "minibatch", self.minibatch, ">= 1")
        check(0 < self.clip_epsilon < 1, "clip_epsilon", self.clip_epsilon, "in (0, 1)")
        check(0 < self.gamma <= 1, "gamma", self.gamma, "in (0, 1]")
        check(0 <= self.gae_lambda <= 1, "gae_lambda", self.gae_lambda, "in [0, 1]")
        for name in ("actor_lr", "noise_lr", "critic_lr"):
            check(getattr(self, name) > 0, name, getattr(self, name), "> 0")
        for name in ("critic_coef", "entropy_coef", "kl_coef"):
            check(getattr(self, name) >= 0, name, getattr(self, name), ">= 0")
        check(self.max_grad_norm > 0, "max_grad_norm", self.max_grad_norm, "> 0")
        check(self.checkpoint_every >= 1, "checkpoint_every", self.checkpoint_every, ">= 1")


@dataclass(frozen=True)
class ChainSpec:
    """The stochastic chain (reinflow) or the frozen planner's integration (dsrl)."""

    steps: int = 4  # Euler steps of a plan during RL (ReinFlow fine-tunes and deploys at few steps)
    sigma_min: float = 0.10  # reinflow: bounds of the learned per-step noise scale, normalised units
    sigma_max: float = 0.24

    def __post_init__(self) -> None:
        check(1 <= self.steps <= 100, "steps", self.steps, "in 1..100")
        check(0 < self.sigma_min < self.sigma_max, "sigma_min", self.sigma_min, f"in (0, sigma_max={self.sigma_max})")


@dataclass(frozen=True)
class ImitateSpec:
    """rsu: behaviour-clone the scorer on a hand-written RSU policy before PPO (as the ego
    planner is imitation-trained before RL); ``teacher = ""`` starts PPO from scratch."""

    teacher: str = ""  # an RSU preset (e.g. "risk")
    episodes: int = 20  # teacher episodes whose (observation, priorities) pairs are the data
    steps: int = 600  # Adam steps of the mean-squared error on the occupied slots
    batch: int = 256
    lr: float = 3e-3
    seed: int = 90_000  # first seed of the teacher's episodes (apart from the PPO seeds)

    def __post_init__(self) -> None:
        for name in ("episodes", "steps", "batch"):
            check(getattr(self, name) >= 1, name, getattr(self, name), ">= 1")
        check(self.lr > 0, "lr", self.lr, "> 0")


@dataclass(frozen=True)
class RLPreset:
    role: str
    summary: str = ""
    method: Literal["reinflow", "dsrl", "rsu"] = "reinflow"
    ego: str = "idm-v2x"  # rsu: the ego preset every ego follows while the RSU learns
    rewards: RewardConfig = field(default_factory=RewardConfig)
    env: EnvSpec = field(default_factory=EnvSpec)
    ppo: PPOSpec = field(default_factory=PPOSpec)
    chain: ChainSpec = field(default_factory=ChainSpec)
    imitate: ImitateSpec = field(default_factory=ImitateSpec)

    def __post_init__(self) -> None:
        check(self.role == RL_ROLE, "role", self.role, f"{RL_ROLE!r} (an RL preset)")

    @property
    def learns_rsu(self) -> bool:
        return self.method == "rsu"

    def reward_overrides(self) -> tuple[str, ...]:
        """The preset's reward weights as scenario ``--set`` overrides."""
        return tuple(f"rewards.{f.name}={getattr(self.rewards, f.name)!r}" for f in dataclasses.fields(self.rewards))


def load_rl_preset(name_or_path: str, overrides: Sequence[str] = ()) -> RLPreset:
    """The RL preset ``name_or_path`` (``agents/<name>.toml`` or a path) with ``--set`` overrides."""
    return load_role_preset(RLPreset, name_or_path, RL_ROLE, "an RL preset", overrides)


def rl_preset_names() -> list[str]:
    """The shipped RL presets: the agent presets whose role is ``rl``."""
    return role_preset_names(RL_ROLE)
