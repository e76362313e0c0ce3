"""The TorchRL environment RL trains the ego in: N single-ego worlds in lock-step.

:func:`training_env` wraps :class:`~coopdrive.policies.single_ego_vector.SingleEgoVectorEnv`
(``coopdrive.vector_env``) as a TorchRL env of batch size [N]: its W worker processes
step the worlds, and the policy plans all N egos in one batched forward in the
trainer's process. A collector of N separate PettingZoo envs would run the planner N
times per step on the same 2 cores (``benchmarks/rl.py`` measures both). The RSUs
follow an RSU preset; the ego is the learner.

Besides the observation, the tensordict carries from each step's info the episode
facts the trainer reports (:data:`EPISODE_INFO`), and ``episode_reward``, the running
return (TorchRL's ``RewardSum``).
"""

from __future__ import annotations

from collections.abc import Sequence

EPISODE_INFO = ("crashed", "term_at_fault", "progress_m", "route_length_m")  # info entries read at every step


def planner_keys(planner) -> list[str]:
    """The observation entries ``planner`` reads, in its batch's names."""
    cfg = planner.cfg
    keys = ["camera", "nav", "v2x", "v2x_mask"]
    if cfg.use_map:
        keys += ["map", "map_mask"]
    if cfg.ego_status:
        keys.append("ego_status")
    return keys


def training_env(scenario: str, rsu: str, *, num_envs: int, workers: int, seed: int,
                 overrides: Sequence[str] = (), observe_ego_status: bool = True):
    """(TorchRL env, the vector env under it) for ``num_envs`` worlds of ``scenario``,
    their RSUs following ``rsu``, world i's k-th episode seeded ``seed + i + k N``.
    Close the vector env to stop its workers."""
    import torch
    from torchrl.data import Unbounded
    from torchrl.envs import RewardSum, TransformedEnv
    from torchrl.envs.libs.gym import default_info_dict_reader

    import coopdrive

    vec = coopdrive.vector_env(scenario, num_envs=num_envs, seed=seed, workers=workers, rsu=rsu,
                               overrides=tuple(overrides), observe_ego_status=observe_ego_status)
    try:
        env = vec.to_torchrl()
        spec = {k: Unbounded(shape=(num_envs,), dtype=torch.float32) for k in EPISODE_INFO}
        env.set_info_dict_reader(default_info_dict_reader(list(EPISODE_INFO), spec=spec))
        return TransformedEnv(env, RewardSum()), vec
    except BaseException:
        vec.close()
        raise
