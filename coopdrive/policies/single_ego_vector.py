"""N single-ego worlds in lock-step as one Gymnasium vector env, for throughput.

``coopdrive.vector_env(scenario, num_envs=N, seed=s, workers=1, rsu="risk")`` is a
``gymnasium.vector.VectorEnv`` over N :class:`~coopdrive.policies.single_ego.SingleEgoEnv`
worlds: one ``step`` takes a (N, 6, 2) action and steps every world once. With
``workers=W`` the worlds are split into W contiguous shares, each stepped by a worker
process (:mod:`.lockstep`); the results are the same, bit for bit, as with one process.

Auto-reset is Gymnasium's ``AutoresetMode.SAME_STEP``: a world whose episode ends in a
step is reset in that same step with its next episode seed; the step returns the new
episode's first observation and info for it, the finished episode's last ones in
``infos["final_obs"]`` (an object array, None for the other worlds) and
``infos["final_info"]`` (batched, with its ``_final_info`` mask), and its reward,
termination and truncation. Chosen over NEXT_STEP because every world then has a live
observation at every step, so every step's action counts and a batched planner plans N
live worlds at once; TorchRL's ``GymWrapper`` refuses NEXT_STEP. ``autoreset_mode=
AutoresetMode.DISABLED`` leaves a finished world as it ended until
``reset(options={"reset_mask": mask})`` resets it; :meth:`SingleEgoVectorEnv.to_torchrl`
uses that mode (TorchRL resets the finished worlds itself).

Seeding: ``reset(seed=s)`` (or the constructor's ``seed=s`` at the first ``reset()``)
starts world i with episode seed ``s + i``; its k-th new episode (k = 1, 2, ..., an
auto-reset or a masked reset) has seed ``s + i + k * N``. The N worlds together run the seeds s, s+1, s+2, ... each once. An
episode with seed e is the episode ``coopdrive.gym_env(scenario, rsu).reset(seed=e)``
gives. ``reset(seed=[a_0, .., a_{N-1}])`` starts world i at a_i, then a_i + k N;
``reset()`` without a seed moves every world on to its next seed (fresh OS entropy if
the env was never given one), a masked reset the worlds of its mask.

:meth:`SingleEgoVectorEnv.plan` plans every world's ego with one ego policy per world
in a single ``plan_batch`` call (one planner forward for the N egos, as
:class:`~coopdrive.policies.team.PolicyTeam` batches the egos of one world); the policy
of world i is reset with ``learner_stream(e)`` at the start of each of its episodes e.

:meth:`SingleEgoVectorEnv.to_torchrl` wraps it as a TorchRL env of batch size [N].
"""

from __future__ import annotations

import multiprocessing
import numbers
import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space, concatenate, create_empty_array

from coopdrive.environment.checks import EnvInputError, checked_action, checked_seed
from coopdrive.environment.seeds import learner_stream
from coopdrive.policies.lockstep import WorkerShare, WorldShare, WorldSpec
from coopdrive.policies.registry import make_agent
from coopdrive.scenario import load_scenario


def _count(name: str, value: Any) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral) or value < 1:
        raise EnvInputError(f"{name}={value!r}: expected an int >= 1")
    return int(value)


class SingleEgoVectorEnv(gymnasium.vector.VectorEnv):
    """N single-ego worlds stepped in lock-step; see the module docstring.

    ``num_envs`` worlds of ``scenario`` (a preset name or a path, with ``overrides``),
    their RSUs following the ``rsu`` preset; ``seed`` the base seed of the first
    ``reset()``; ``workers`` processes (1 = all worlds in this one), started with
    ``start_method`` ("spawn" is safe whatever the parent has loaded, torch included);
    ``observe_speed`` and ``observe_ego_status`` as in the single-ego view.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, scenario: str = "intersection-occluded", num_envs: int = 1, *, seed: int | None = None,
                 workers: int = 1, rsu: str = "risk", observe_speed: bool = False, observe_ego_status: bool = False,
                 overrides: Sequence[str] = (), start_method: str = "spawn",
                 autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP):
        self.num_envs = _count("num_envs", num_envs)
        workers = _count("workers", workers)
        if workers > self.num_envs:
            raise EnvInputError(f"workers={workers} > num_envs={self.num_envs}: every worker needs a world")
        if start_method not in multiprocessing.get_all_start_methods():
            raise EnvInputError(f"start_method={start_method!r}: expected one of "
                                f"{multiprocessing.get_all_start_methods()}")
        self.set_autoreset_mode(autoreset_mode)
        self.base_seed = checked_seed(seed)
        self.workers = workers
        spec = WorldSpec(str(scenario), rsu, observe_speed, observe_ego_status, tuple(overrides))
        self.shares: list[WorldShare | WorkerShare] = []
        if workers == 1:
            self.shares.append(WorldShare(spec, list(range(self.num_envs))))
        else:
            load_scenario(spec.scenario, spec.overrides)  # a wrong scenario fails here, before any worker starts
            try:
                for k, part in enumerate(np.array_split(np.arange(self.num_envs), workers)):
                    self.shares.append(WorkerShare(spec, part.tolist(), k, start_method))
            except BaseException:
                self.close_extras()
                raise
        self.single_observation_space, self.single_action_space = self.shares[0].spaces()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.render_mode = None
        # World i's episode seed is start_seeds[i] + episode_index[i] * N (None: OS entropy).
        self.start_seeds: list[int | None] | None = None  # None until the first reset
        self.episode_index = np.zeros(self.num_envs, np.int64)
        self._episodes_begun = np.zeros(self.num_envs, np.int64)  # episodes begun per world, reset() included
        self._finished = np.zeros(self.num_envs, np.bool_)  # ended, not yet reset (DISABLED mode only)
        self._obs: list[dict[str, np.ndarray]] = []  # each world's latest observation, for plan()
        self._planned: list[tuple[Any, int] | None] = [None] * self.num_envs  # (policy, episode) last reset
        self._needs_reset = True

    def set_autoreset_mode(self, mode: AutoresetMode | str) -> None:
        """SAME_STEP (the default; see the module docstring) or DISABLED (the caller
        resets finished worlds with ``reset(options={"reset_mask": ...})``, as TorchRL
        does). The seeds follow the same rule in both."""
        try:
            mode = AutoresetMode(mode)
        except ValueError:
            raise EnvInputError(f"autoreset_mode={mode!r}: expected AutoresetMode.SAME_STEP or DISABLED") from None
        if mode is AutoresetMode.NEXT_STEP:
            raise EnvInputError("autoreset_mode=NEXT_STEP is not supported: its reset-only steps would waste a "
                                "batched plan, and TorchRL refuses it; use SAME_STEP or DISABLED")
        self.autoreset_mode = mode  # TorchRL's GymWrapper reads the attribute, Gymnasium's wrappers the metadata
        self.metadata = {**type(self).metadata, "autoreset_mode": mode}

    # ------------------------------------------------------------------ seeds
    def episode_seed(self, i: int, episode: int | None = None) -> int | None:
        """The seed of world ``i``'s ``episode``-th episode since the last seeded reset
        (default: its current one): ``start + episode * num_envs``."""
        if self.start_seeds is None:
            raise RuntimeError("reset() the vector env first")
        start = self.start_seeds[i]
        k = int(self.episode_index[i] if episode is None else episode)
        return None if start is None else start + k * self.num_envs

    def _start(self, seed: int | Sequence[int | None] | None, mask: np.ndarray) -> None:
        """Set the episode seeds of the worlds in ``mask`` for ``reset(seed)``."""
        if seed is None and self.start_seeds is not None:
            self.episode_index[mask] += 1  # each world moves on to its next episode seed
            return
        if seed is None:
            seed = self.base_seed
        if seed is None or isinstance(seed, numbers.Integral):
            first = checked_seed(seed)
            starts = [None if first is None else first + i for i in range(self.num_envs)]
        else:
            starts = list(seed)
            if len(starts) != self.num_envs:
                raise EnvInputError(f"reset(seed=[...]): {len(starts)} seeds for {self.num_envs} worlds")
            starts = [checked_seed(s) for s in starts]
        if self.start_seeds is None and not mask.all():
            raise RuntimeError("reset() every world once before a reset_mask")
        self.start_seeds = [new if m else old for new, old, m in zip(starts, self.start_seeds or starts, mask)]
        self.episode_index[mask] = 0

    def _reset_mask(self, options: dict | None) -> np.ndarray:
        mask = (options or {}).get("reset_mask")
        if mask is None:
            return np.ones(self.num_envs, np.bool_)
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
            raise EnvInputError(f"options['reset_mask'] must be a bool numpy array of shape ({self.num_envs},)")
        if not mask.any():
            raise EnvInputError("options['reset_mask'] resets no world")
        return mask

    # ------------------------------------------------------------------ the vector env
    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        """Reset every world, or those of ``options["reset_mask"]`` (a (N,) bool array);
        see the module docstring for the seeds. Other options are not used, as by the
        single-ego view. The infos are those of the worlds reset."""
        mask = self._reset_mask(options)
        self._start(seed, mask)
        if isinstance(seed, numbers.Integral):
            super().reset(seed=int(seed))  # seeds self.np_random, as Gymnasium's vector envs do
        seeds = [self.episode_seed(i) for i in range(self.num_envs)]
        self._needs_reset = True  # until every share has answered
        for share in self.shares:
            share.send("reset", [seeds[i] for i in share.indices], mask[share.indices].tolist())
        results = [r for share in self.shares for r in share.receive()]
        self._needs_reset = False
        self._episodes_begun[mask] += 1
        self._finished[mask] = False
        obs = list(self._obs) or [None] * self.num_envs
        infos: dict[str, Any] = {}
        for i, result in enumerate(results):
            if result is not None:
                obs[i] = result[0]
                infos = self._add_info(infos, result[1], i)
        self._obs = obs
        return self._batch(self._obs), infos

    def step(self, actions):
        """One policy step (0.5 s) of every world with ``actions`` (N, 6, 2); worlds
        whose episode ends are reset in the same step (SAME_STEP; see the module
        docstring) or wait for a masked ``reset`` (DISABLED)."""
        if self._needs_reset:
            raise RuntimeError("step() before reset() (or after a failed step): call reset() first")
        if self._finished.any():
            raise RuntimeError(f"worlds {np.flatnonzero(self._finished).tolist()} have ended their episodes; "
                               f"reset them with reset(options={{'reset_mask': ...}}) (autoreset_mode DISABLED)")
        a = checked_action("the vector env's egos", actions, self.action_space)
        clipped = np.clip(a, self.action_space.low, self.action_space.high)
        if not np.array_equal(clipped, a):  # clamped here: the warning reaches the caller whatever the workers
            warnings.warn(f"actions outside the action space were clamped to [{self.action_space.low.min()}, "
                          f"{self.action_space.high.max()}]", RuntimeWarning, stacklevel=2)
        autoreset = self.autoreset_mode is AutoresetMode.SAME_STEP
        next_seeds = [self.episode_seed(i, self.episode_index[i] + 1) for i in range(self.num_envs)]
        self._needs_reset = True  # a share that fails leaves the worlds out of step
        for share in self.shares:
            share.send("step", clipped[share.indices], [next_seeds[i] for i in share.indices] if autoreset else None)
        results = [share.receive() for share in self.shares]
        self._needs_reset = False
        # each field of the shares' StepResults, joined in world order
        obs, rewards, terminations, truncations, step_infos, finals = ([x for part in field for x in part]
                                                                       for field in zip(*results))
        infos: dict[str, Any] = {}
        for i, final in enumerate(finals):
            if final is not None:
                self.episode_index[i] += 1
                self._episodes_begun[i] += 1
                infos = self._add_info(infos, {"final_obs": final[0], "final_info": final[1]}, i)
            infos = self._add_info(infos, step_infos[i], i)
        self._obs = obs
        terminations, truncations = np.array(terminations, np.bool_), np.array(truncations, np.bool_)
        if not autoreset:
            self._finished = terminations | truncations
        return self._batch(obs), np.array(rewards, np.float64), terminations, truncations, infos

    def _batch(self, obs: list[dict[str, np.ndarray]]):
        out = create_empty_array(self.single_observation_space, self.num_envs)
        return concatenate(self.single_observation_space, obs, out)

    # ------------------------------------------------------------------ batched planning
    def ego_policies(self, preset: str, overrides: Sequence[str] = ()) -> list[Any]:
        """One ego policy of agent preset ``preset`` per world, for :meth:`plan` (the
        ``omniv2x`` ones share one loaded planner)."""
        policies = [make_agent(preset, role="ego", overrides=tuple(overrides)) for _ in range(self.num_envs)]
        self._check_odometry(policies[0])
        return policies

    def _check_odometry(self, policy: Any) -> None:
        """A planner that reads ``ego_status`` needs worlds that observe it; unlike
        PolicyTeam, the vector env cannot switch it on later (its spaces are fixed)."""
        if getattr(policy, "observes_odometry", False) and "ego_status" not in self.single_observation_space.spaces:
            raise ValueError(f"{type(policy).__name__}'s planner reads odometry (ego_status): build the vector env "
                             f"with observe_ego_status=True")

    def plan(self, policies: Sequence[Any]) -> np.ndarray:
        """(N, 6, 2) float32 actions: ``policies[i]`` plans world i's ego from its latest
        observation (and ego context). A policy class with ``plan_batch`` (the learned
        planner) plans all N in one call, one forward; others plan world by world.

        Policy i is reset with ``learner_stream(e)`` when world i has begun an episode
        e since it last planned for it, so a seeded vector env plans the same every run.
        Privileged policies (the expert) read the world, which stays in its worker:
        they need ``workers=1``.
        """
        if self._needs_reset:
            raise RuntimeError("plan() before reset(): call reset() first")
        policies = list(policies)
        if len(policies) != self.num_envs:
            raise ValueError(f"plan: {len(policies)} policies for {self.num_envs} worlds; expected one per world")
        kind = type(policies[0])
        if any(type(p) is not kind for p in policies):
            raise ValueError("plan: the policies are of different classes; give one preset's policies")
        self._check_odometry(policies[0])
        privileged = bool(getattr(policies[0], "privileged", False))
        if privileged and self.workers > 1:
            raise ValueError(f"plan: {kind.__name__} is privileged (it reads the world), and the worlds live in "
                             f"{self.workers} worker processes; use workers=1")
        for i, policy in enumerate(policies):
            mark = self._planned[i]
            if mark is None or mark[0] is not policy or mark[1] != self._episodes_begun[i]:
                policy.reset(np.random.default_rng(learner_stream(self.episode_seed(i))))
                self._planned[i] = (policy, int(self._episodes_begun[i]))
        for share in self.shares:
            share.send("contexts", privileged)
        contexts = [c for share in self.shares for c in share.receive()]
        batched = getattr(kind, "plan_batch", None)
        if batched is not None:
            plans = batched(policies, self._obs, contexts)
        else:
            plans = [p.plan(o, c) for p, o, c in zip(policies, self._obs, contexts)]
        return np.stack([np.asarray(p, np.float32) for p in plans])

    # ------------------------------------------------------------------ TorchRL, close
    def to_torchrl(self, device: str = "cpu"):
        """This vector env as a TorchRL ``EnvBase`` of batch size [N] (``GymWrapper``;
        ``nav`` a categorical). It switches this env to ``AutoresetMode.DISABLED``,
        TorchRL's preferred mode, where TorchRL resets the finished worlds itself with a
        reset mask (the seeds follow the same rule): TorchRL 0.14.1's same-step reader
        fills the final observation of a Dict space with zeros. The infos are not read
        (they are the Gymnasium view's). Closing it closes this env. torchrl is imported
        here: it is slow to import."""
        from torchrl.envs.libs.gym import GymWrapper

        self.set_autoreset_mode(AutoresetMode.DISABLED)
        return GymWrapper(self, categorical_action_encoding=True, device=device)

    def close_extras(self, **kwargs: Any) -> None:
        for share in self.shares:
            share.close()
        self.shares = []

    def __del__(self):
        if not getattr(self, "closed", True) and getattr(self, "shares", None):
            try:
                self.close()
            except Exception:  # noqa: BLE001  (at interpreter exit the pipes may be gone; workers are daemons)
                pass

    def __repr__(self) -> str:
        return f"SingleEgoVectorEnv(num_envs={self.num_envs}, workers={self.workers})"
