"""Training recipes: what ``coopdrive train --recipe NAME`` collects and how it trains.

A recipe is an agent preset with ``role = "train"`` (``agents/pretrain.toml``,
``agents/finetune.toml``, ``agents/scratch.toml``). It names the logs to train on (each
a scenario, the expert ego, an RSU policy, an episode count and a base seed, collected
through the resumable ``coopdrive collect`` machinery when missing), the planner, the
optimiser and the DAgger rounds:

```toml
summary = "..."
role = "train"
init = "none"             # "none", "optional" or "required": may/must --init name a checkpoint
fraction = 1.0            # share of the training split's episodes used (nested subsets)

[planner]
preset = "small"          # an omniv2x preset
kind = "flow"             # "flow" (OmniV2X) or "ar" (the paper's autoregressive ablation)
v2x = true                # feed the V2X object tokens (the logs must have them)
map = false               # feed the MAP lanes
ego_status = false        # the odometry segment (speed, acceleration); off in the paper

[[data]]
scenario = "intersection-occluded"
rsu = "all"
episodes = 400
seed = 1

[optim]                   # omniv2x.train.TrainConfig fields
steps = 6000

[dagger]
rounds = 0
```

:func:`load_recipe` reads one (name or path) with ``--set`` overrides; unknown keys are
:class:`~coopdrive.config.ConfigError` naming the file.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal, Sequence

from coopdrive.config import check, load_role_preset, role_preset_names

RECIPE_ROLE = "train"


@dataclass(frozen=True)
class LogSpec:
    """One log a recipe trains on: ``episodes`` expert episodes of ``scenario``."""

    scenario: str
    ego: str = "expert"
    rsu: str = "none"
    episodes: int = 100
    seed: int = 1  # base seed of the collection (episode e gets episode_seed(seed, e))

    def __post_init__(self) -> None:
        check(self.episodes >= 1, "episodes", self.episodes, ">= 1")
        check(self.seed >= 0, "seed", self.seed, ">= 0")


@dataclass(frozen=True)
class PlannerSpec:
    preset: str = "small"
    kind: Literal["flow", "ar"] = "flow"  # the rectified-flow planner, or the paper's autoregressive ablation
    v2x: bool = True  # the V2X object tokens enter the batch (ego-only logs have none either way)
    map: bool = False  # the MAP lanes enter the batch and the planner's lane tokeniser is built
    ego_status: bool = False  # the odometry context segment (off in the paper)


@dataclass(frozen=True)
class OptimSpec:
    """:class:`omniv2x.train.TrainConfig` fields (steps, batch size, AdamW, schedule, EMA)."""

    steps: int = 6000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.01
    warmup_steps: int = 200
    min_lr_ratio: float = 0.05
    grad_clip: float = 1.0
    ema_decay: float = 0.999
    seed: int = 0
    log_every: int = 50
    val_every: int = 1000
    checkpoint_every: int = 500

    def __post_init__(self) -> None:
        check(self.steps >= 1, "steps", self.steps, ">= 1")
        check(self.batch_size >= 1, "batch_size", self.batch_size, ">= 1")


@dataclass(frozen=True)
class DaggerSpec:
    """DAgger: roll the planner closed loop, label each visited state with the expert's plan, retrain."""

    rounds: int = 0
    scenario: str = "intersection-occluded"
    rsu: str = "all"
    episodes: int = 40  # closed-loop rollouts per round (labelled and added to the data)
    seed: int = 2  # base seed of the rollouts (round r uses seed + r)
    steps: int = 2000  # training steps per round, from the previous round's weights
    lr: float = 3e-4
    eval_episodes: int = 20  # closed-loop episodes measured before each round and after the last
    eval_seed: int = 1000  # first seed of those episodes (eval seeds are seed, seed+1, ...)

    def __post_init__(self) -> None:
        check(self.rounds >= 0, "rounds", self.rounds, ">= 0")
        check(self.episodes >= 1, "episodes", self.episodes, ">= 1")
        check(self.steps >= 1, "steps", self.steps, ">= 1")
        check(self.eval_episodes >= 0, "eval_episodes", self.eval_episodes, ">= 0")


@dataclass(frozen=True)
class TrainRecipe:
    role: str
    data: tuple[LogSpec, ...]
    summary: str = ""
    init: Literal["none", "optional", "required"] = "none"
    fraction: float = 1.0
    split_seed: int = 0
    planner: PlannerSpec = field(default_factory=PlannerSpec)
    optim: OptimSpec = field(default_factory=OptimSpec)
    dagger: DaggerSpec = field(default_factory=DaggerSpec)

    def __post_init__(self) -> None:
        check(self.role == RECIPE_ROLE, "role", self.role, f"{RECIPE_ROLE!r} (a training recipe)")
        check(len(self.data) >= 1, "data", self.data, "at least one [[data]] log")
        check(0 < self.fraction <= 1, "fraction", self.fraction, "in (0, 1]")

    def with_changes(self, **changes) -> "TrainRecipe":
        """A copy with top-level fields replaced (``fraction``) or sub-specs updated
        (``optim={"steps": 10}``, ``dagger={"rounds": 1}``)."""
        out = {}
        for key, value in changes.items():
            current = getattr(self, key)
            out[key] = dataclasses.replace(current, **value) if isinstance(value, dict) else value
        return dataclasses.replace(self, **out)


def load_recipe(name_or_path: str, overrides: Sequence[str] = ()) -> TrainRecipe:
    """The recipe preset ``name_or_path`` (``agents/<name>.toml`` or a path) with ``--set`` overrides."""
    return load_role_preset(TrainRecipe, name_or_path, RECIPE_ROLE, "a training recipe", overrides)


def recipe_names() -> list[str]:
    """The shipped recipes: the agent presets whose role is ``train``."""
    return role_preset_names(RECIPE_ROLE)
