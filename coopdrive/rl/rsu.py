"""PPO for the RSU's communication policy: the RSU learns alone against a frozen ego.

The learner is rsu_0 of :class:`~coopdrive.policies.single_rsu.SingleRsuEnv`; every
ego follows a fixed ego preset (the preset's ``ego``). Its reward is the env's RSU
reward: the team's reward minus the scenario's price per byte it sent.

The actor is a Gaussian over per-track scores, (B, M): the mean from
:func:`~coopdrive.policies.learned_rsu.track_scorer`, one learned, state-independent
log-std; the env takes the scores clamped to [0, 1] as priorities (score <= 0: not
sent). :class:`MaskedNormal` scores only the occupied track slots, so empty slots add
nothing to the log-probability or the entropy. The critic pools its own scorer-shaped
embeddings (mean and max over tracks) into V(s).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torch.distributions import Normal

from coopdrive.policies.learned_rsu import OBSERVATION_KEYS, track_scorer

LOG_STD_INIT = -1.0  # the scores' starting std, e^-1 = 0.37 (priorities live in [0, 1])
LOG_STD_BOUNDS = (-3.0, 0.0)
RSU_INFO = ("crashed", "progress_m", "route_length_m", "bytes_sent")


class MaskedNormal(Normal):
    """Independent Normals over (B, M) scores, scored only where ``mask`` (B, M) is True:
    one log-probability (and entropy) per row."""

    def __init__(self, loc: torch.Tensor, scale: torch.Tensor, mask: torch.Tensor):
        super().__init__(loc, scale)
        self.slot_mask = mask.to(loc.dtype)

    def log_prob(self, value: torch.Tensor) -> torch.Tensor:
        return (super().log_prob(value) * self.slot_mask).sum(-1)

    def entropy(self) -> torch.Tensor:
        return (super().entropy() * self.slot_mask).sum(-1)

    @property
    def deterministic_sample(self) -> torch.Tensor:
        return self.loc


class ScoreParameters(nn.Module):
    """RSU observation -> (loc, scale) of the score distribution, each (B, M)."""

    def __init__(self, scorer: nn.Module):
        super().__init__()
        self.scorer = scorer
        self.log_std = nn.Parameter(torch.tensor(LOG_STD_INIT))

    def forward(self, *observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        loc = self.scorer(*observation)
        return loc, self.log_std.clamp(*LOG_STD_BOUNDS).exp().expand_as(loc)


class RsuValue(nn.Module):
    """V(s) from mean- and max-pooled track embeddings of its own scorer."""

    def __init__(self, hidden: int = 64):
        super().__init__()
        self.encoder = track_scorer(hidden)
        self.mlp = nn.Sequential(nn.Linear(2 * hidden, hidden), nn.SiLU(), nn.Linear(hidden, 1))

    def forward(self, tracks, tracks_mask, egos, egos_mask, routes) -> torch.Tensor:
        h = self.encoder.embed(tracks, tracks_mask, egos, egos_mask, routes)  # (B, M, hidden), 0 where empty
        m = tracks_mask[..., None].to(h.dtype)
        mean = h.sum(1) / m.sum(1).clamp(min=1.0)
        return self.mlp(torch.cat([mean, h.amax(dim=1)], dim=-1))  # (B, 1)


class ScoresToAction(nn.Module):
    """Scores (B, M) -> priorities: clamped to [0, 1], empty slots 0."""

    def forward(self, scores: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return scores.clamp(0.0, 1.0) * mask.to(scores.dtype)


class RsuAgent:
    """The RSU's actor, rollout policy, critic, loss and optimiser (the interface of
    :class:`~coopdrive.rl.ego.EgoAgent`)."""

    action_key = "scores"

    def __init__(self, preset):
        from tensordict.nn import (
            InteractionType,
            TensorDictModule,
            TensorDictSequential,
        )
        from torchrl.modules import ProbabilisticActor, ValueOperator
        from torchrl.objectives import ClipPPOLoss

        ppo = preset.ppo
        self.preset, self.keys = preset, list(OBSERVATION_KEYS)
        self.scorer = track_scorer()
        self.params = ScoreParameters(self.scorer)
        module = TensorDictModule(self.params, in_keys=self.keys, out_keys=["loc", "scale"])
        self.actor = ProbabilisticActor(module, in_keys={"loc": "loc", "scale": "scale", "mask": "tracks_mask"},
                                        out_keys=["scores"], distribution_class=MaskedNormal, return_log_prob=True,
                                        default_interaction_type=InteractionType.RANDOM)
        self.policy = TensorDictSequential(self.actor, TensorDictModule(ScoresToAction(),
                                                                        in_keys=["scores", "tracks_mask"],
                                                                        out_keys=["action"]))
        self.value = RsuValue()
        self.critic = ValueOperator(self.value, in_keys=self.keys)
        entropy = ppo.entropy_coef > 0
        self.loss = ClipPPOLoss(self.actor, self.critic, clip_epsilon=ppo.clip_epsilon, entropy_bonus=entropy,
                                entropy_coeff=ppo.entropy_coef if entropy else None, critic_coeff=ppo.critic_coef,
                                normalize_advantage=True)
        self.loss.set_keys(action="scores", sample_log_prob="scores_log_prob", value="state_value",
                           advantage="advantage", value_target="value_target")
        self.optimizer = torch.optim.Adam([{"params": list(self.params.parameters()), "lr": ppo.actor_lr},
                                           {"params": list(self.value.parameters()), "lr": ppo.critic_lr}])

    def anchor(self, mb) -> None:
        """No KL anchor: the RSU's warm start is imitation, its PPO is plain."""
        return None

    def trained_modules(self) -> dict[str, nn.Module]:
        return {"scores": self.params, "critic": self.value}


def imitate(agent: RsuAgent, scenario: str, overrides: Sequence[str], say) -> dict[str, float]:
    """Behaviour-clone ``agent``'s scorer on the preset's teacher RSU policy: the teacher
    drives ``imitate.episodes`` episodes (seeds from ``imitate.seed``), and the scorer's
    mean is fitted to its priorities on the occupied slots (mean-squared error, Adam).
    The learned std is left as it is. Returns the first and last minibatch errors."""
    from coopdrive.policies import make_agent
    from coopdrive.policies.single_rsu import SingleRsuEnv

    spec, preset = agent.preset.imitate, agent.preset
    teacher = make_agent(spec.teacher, role="rsu")
    env = SingleRsuEnv(scenario, preset.ego, seed=spec.seed, stride=1, overrides=tuple(overrides))
    rows: dict[str, list[np.ndarray]] = {k: [] for k in (*OBSERVATION_KEYS, "target")}
    try:
        for e in range(spec.episodes):
            obs, _ = env.reset()
            teacher.reset(np.random.default_rng(spec.seed + e))
            done = False
            while not done:
                prio = teacher(obs)
                for k in OBSERVATION_KEYS:
                    rows[k].append(np.asarray(obs[k]))
                rows["target"].append(prio)
                obs, _, term, trunc, _ = env.step(prio)
                done = term or trunc
    finally:
        env.close()
    data = {k: torch.as_tensor(np.stack(v)) for k, v in rows.items()}
    n = data["target"].shape[0]
    optimizer = torch.optim.Adam(agent.scorer.parameters(), lr=spec.lr)
    generator = torch.Generator().manual_seed(spec.seed)
    errors = []
    for _ in range(spec.steps):
        idx = torch.randint(0, n, (min(spec.batch, n),), generator=generator)
        mask = data["tracks_mask"][idx].float()
        pred = agent.scorer(*[data[k][idx] for k in OBSERVATION_KEYS])
        loss = ((pred - data["target"][idx]).square() * mask).sum() / mask.sum().clamp(min=1.0)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        errors.append(float(loss.detach()))
    out = {"frames": n, "first_mse": errors[0], "last_mse": float(np.mean(errors[-20:]))}
    say(f"imitated {spec.teacher} on {n} frames of {spec.episodes} episodes: priority MSE "
        f"{out['first_mse']:.4f} -> {out['last_mse']:.4f}")
    return out


def _single_rsu_env(scenario: str, ego: str, seed: int, stride: int, overrides: tuple[str, ...]):
    """One world as a TorchRL env (a module-level factory: worker processes pickle it)."""
    from torchrl.data import Unbounded
    from torchrl.envs.libs.gym import GymWrapper, default_info_dict_reader

    from coopdrive.policies.single_rsu import SingleRsuEnv

    class ArrayInfo(default_info_dict_reader):
        """TorchRL's reader expects arrays; a single env's info holds Python scalars."""

        def __call__(self, info_dict, tensordict):
            return super().__call__({k: np.asarray(v, np.float32) for k, v in info_dict.items() if k in RSU_INFO},
                                    tensordict)

    env = GymWrapper(SingleRsuEnv(scenario, ego, seed=seed, stride=stride, overrides=overrides))
    spec = {k: Unbounded(shape=(), dtype=torch.float32) for k in RSU_INFO}
    env.set_info_dict_reader(ArrayInfo(list(RSU_INFO), spec=spec))
    return env


def rsu_training_env(scenario: str, ego: str, *, num_envs: int, workers: int, seed: int,
                     overrides: Sequence[str] = ()):
    """(TorchRL env of batch [num_envs], a closer): world i runs seeds seed + i + k N.
    ``workers`` 1 steps the worlds in this process (SerialEnv); ``num_envs`` gives each
    its own process (ParallelEnv)."""
    from torchrl.envs import ParallelEnv, RewardSum, SerialEnv, TransformedEnv

    from coopdrive.config import ConfigError

    if workers not in (1, num_envs):
        raise ConfigError(f"env.workers={workers}: the RSU's worlds run in this process (1) or one process "
                          f"each ({num_envs})")
    makers = [functools.partial(_single_rsu_env, scenario, ego, seed + i, num_envs, tuple(overrides))
              for i in range(num_envs)]
    batched = (SerialEnv if workers == 1 else ParallelEnv)(num_envs, makers)
    env = TransformedEnv(batched, RewardSum())

    def close() -> None:  # the collector's shutdown may have closed it already
        if not batched.is_closed:
            batched.close()

    return env, close
