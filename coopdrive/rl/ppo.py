"""PPO with TorchRL, on the OmniV2X ego or on the RSU: the loop behind ``coopdrive rl``.

One iteration:

1. **Collect.** A TorchRL ``Collector`` runs the stochastic policy for ``rollout_steps``
   steps in each of the N worlds: those of :func:`~coopdrive.rl.env.training_env` for
   the ego (the env's worker processes step the worlds; the policy plans all N egos in
   one forward), of :func:`~coopdrive.rl.rsu.rsu_training_env` for the RSU. Episodes run
   on across iterations; a finished world is reset with its next seed.
2. **Advantages.** The critic values every state and next state; GAE (gamma, lambda)
   bootstraps through time-outs and stops at terminations.
3. **Update.** The frames go into a replay buffer, sampled without replacement in
   minibatches for ``epochs`` passes of ``ClipPPOLoss`` (explicit ``set_keys``) plus
   ``kl_coef`` times the agent's KL anchor (:meth:`~coopdrive.rl.ego.EgoAgent.anchor`).
   Adam, one learning rate per part, gradient norm clipped.

Methods (the preset's ``method``):

- ``reinflow``: the planner itself is fine-tuned as a ReinFlow chain of ``chain.steps``
  noisy Euler steps (:func:`~coopdrive.rl.actor.reinflow_actor`); the action stored is
  the chain, the env gets its last state as a plan.
- ``dsrl``: the planner is frozen; a Gaussian policy picks its starting noise
  (:func:`~coopdrive.rl.dsrl.dsrl_actor`), and the planner integrates it with
  ``chain.steps`` deterministic steps.
- ``rsu``: the RSU's per-track scorer against a frozen ego preset
  (:class:`~coopdrive.rl.rsu.RsuAgent`), warm-started by imitation of a hand-written
  RSU policy.

The run folder:

    planner/        the fine-tuned planner (reinflow), an omniv2x checkpoint, or the
                    frozen one (dsrl)
    ego.toml        an ego agent preset that drives as the run trained (--ego OUT/ego.toml
                    in coopdrive eval): the chain's steps from x_0 ~ N(0, I), the DSRL
                    noise policy's draws for dsrl
    rsu/, rsu-learned.toml   (rsu) the learned scorer, and an RSU agent preset naming it:
                    --rsu OUT/rsu-learned.toml in coopdrive eval and coopdrive sweep
    policy.safetensors   every trained module (noise head / noise policy / scorer, critic)
    state/          what resuming needs (weights, optimiser, torch generator, counters),
                    replaced atomically as in ``coopdrive train``
    metrics.csv     one row per iteration; tb/ the same as TensorBoard events
    curves.png      return, collision rate and route completion against frames
    rl.json         the command's settings and the final summary

Resuming continues the same run: the weights, the optimiser, the torch generator, the
counters and metrics.csv are those of the last checkpoint, and the worlds start fresh
episodes above every seed begun (the first seed + frames + worlds). Episodes that were cut by the kill are
not replayed (the simulator's state is not checkpointed), so a resumed run's later
episodes differ from an uninterrupted run's.
"""

from __future__ import annotations

import io
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch

from coopdrive.config import ConfigError, jsonable
from coopdrive.conventions import STEP_DT_S
from coopdrive.rl.config import RLPreset

STATE_FILE = "trainer.pt"
RSU_DIR = "rsu"  # the learned RSU scorer (method rsu)
RSU_PRESET = "rsu-learned.toml"  # an RSU agent preset naming it
EGO_PRESET = "ego.toml"  # (reinflow, dsrl) an ego agent preset driving as RL trained: --ego OUT/ego.toml
POLICY_FILE = "policy.safetensors"
METRICS_FILE = "metrics.csv"
SUMMARY_FILE = "rl.json"
CURVES_FILE = "curves.png"


@dataclass(frozen=True)
class RLRunSpec:
    """What ``coopdrive rl`` was asked to do (besides the preset)."""

    scenario: str
    rsu: str
    frames: int  # env steps (over all worlds) to train for
    init: str  # the planner folder it starts from
    overrides: tuple[str, ...] = ()  # scenario --set overrides, after the preset's rewards


def iteration_frames(preset: RLPreset) -> int:
    return preset.env.num_envs * preset.env.rollout_steps


def agent_state(agent) -> dict[str, torch.Tensor]:
    """Every trained module's weights, keyed ``<module>.<name>``."""
    return {f"{name}.{k}": v.detach().cpu().contiguous().clone()
            for name, m in agent.trained_modules().items() for k, v in m.state_dict().items()}


def load_agent_state(agent, state: dict[str, torch.Tensor]) -> None:
    for name, m in agent.trained_modules().items():
        prefix = f"{name}."
        m.load_state_dict({k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)})


# --------------------------------------------------------------------------- one iteration


def episode_stats(batch) -> dict[str, list[float]]:
    """The episodes that ended in ``batch`` ([N, T]): return, collision, route completion."""
    done = batch["next", "done"].squeeze(-1)
    nxt = batch["next"]
    route = nxt["route_length_m"][done].double()
    return {
        "return": nxt["episode_reward"].squeeze(-1)[done].tolist(),
        "collision": nxt["crashed"][done].float().tolist(),
        "route_completion": (nxt["progress_m"][done].double() / route.clamp(min=1e-6)).clamp(0, 1).tolist(),
    }


def advantages(agent, batch) -> None:
    """Write state_value, advantage and value_target into ``batch`` ([N, T]) by GAE."""
    from torchrl.objectives.value.functional import generalized_advantage_estimate

    ppo = agent.preset.ppo
    flat = batch.reshape(-1)
    with torch.no_grad():
        value = agent.critic(flat.select(*agent.keys).clone())["state_value"].reshape(*batch.shape, 1)
        next_value = agent.critic(flat["next"].select(*agent.keys).clone())["state_value"].reshape(*batch.shape, 1)
    adv, target = generalized_advantage_estimate(
        ppo.gamma, ppo.gae_lambda, value, next_value, batch["next", "reward"].float(), batch["next", "done"],
        batch["next", "terminated"], time_dim=1)
    batch["state_value"], batch["advantage"], batch["value_target"] = value, adv, target


def rollout_buffer(preset: RLPreset):
    """The replay buffer one iteration's frames go into: sampled without replacement, in
    minibatches, for the PPO epochs (emptied and refilled every iteration)."""
    from torchrl.data import LazyTensorStorage, ReplayBuffer
    from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement

    n = iteration_frames(preset)
    return ReplayBuffer(storage=LazyTensorStorage(n), sampler=SamplerWithoutReplacement(drop_last=True),
                        batch_size=min(preset.ppo.minibatch, n))


def update(agent, batch, buffer, generator: torch.Generator) -> dict[str, float]:
    """``epochs`` passes of minibatched PPO over ``batch`` through ``buffer``; the mean of
    each loss part."""
    ppo = agent.preset.ppo
    keys = [*agent.keys, agent.action_key, f"{agent.action_key}_log_prob", "advantage", "value_target",
            "state_value"]
    flat = batch.reshape(-1).select(*keys)
    n, size = flat.shape[0], buffer.batch_size
    buffer.empty()
    buffer.extend(flat)
    sums: dict[str, float] = {}
    count = 0
    params = [p for g in agent.optimizer.param_groups for p in g["params"]]
    torch_state = torch.random.get_rng_state()
    torch.random.set_rng_state(generator.get_state())  # the sampler draws from torch's global generator
    try:
        for _ in range(ppo.epochs):
            for _ in range(n // size):
                mb = buffer.sample()
                parts = agent.loss(mb)
                total = parts["loss_objective"] + parts["loss_critic"]
                if "loss_entropy" in parts.keys():
                    total = total + parts["loss_entropy"]
                row = {"loss_objective": parts["loss_objective"], "loss_critic": parts["loss_critic"],
                       "clip_fraction": parts["clip_fraction"], "kl_approx": parts["kl_approx"]}
                kl = agent.anchor(mb)
                if kl is not None:
                    total = total + ppo.kl_coef * kl
                    row["kl_anchor"] = kl
                if not torch.isfinite(total):  # a ValueError: the command line reports it in one line
                    parts_text = ", ".join(f"{k}={float(torch.as_tensor(v).detach()):.4g}" for k, v in row.items())
                    raise ValueError(f"the PPO loss is {float(total.detach())} ({parts_text}); the run stopped, its last "
                                     f"checkpoint is intact (start a new --out with a lower ppo.actor_lr or ppo.clip_epsilon)")
                agent.optimizer.zero_grad(set_to_none=True)
                total.backward()
                row["grad_norm"] = torch.nn.utils.clip_grad_norm_(params, ppo.max_grad_norm)
                agent.optimizer.step()
                for k, v in row.items():
                    sums[k] = sums.get(k, 0.0) + float(torch.as_tensor(v).detach())
                count += 1
    finally:
        generator.set_state(torch.random.get_rng_state())
        torch.random.set_rng_state(torch_state)
    return {k: v / max(count, 1) for k, v in sums.items()}


# --------------------------------------------------------------------------- the run


def planner_folder(init: str | None) -> Path:
    """The planner folder ``--init`` names (a run folder or a planner folder; None = the shipped one)."""
    from coopdrive.policies.omniv2x_ego import SHIPPED_CHECKPOINT
    from coopdrive.training import planner_path

    folder = SHIPPED_CHECKPOINT if init is None else planner_path(init)
    if not (folder / "config.json").is_file():
        raise ConfigError(f"--init {init}: no planner there (expected {folder}/config.json)")
    return folder.resolve()


class _Bar:
    """A tqdm bar on stderr over env frames: episode return, collision rate, steps/s."""

    def __init__(self, total: int, initial: int, enabled: bool):
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="frame", desc="rl", file=sys.stderr,
                            dynamic_ncols=True, mininterval=0.5)

    def update(self, frames: int, row: dict[str, float]) -> None:
        if self.bar is not None:
            self.bar.set_postfix(ret=f"{row['return']:.2f}", coll=f"{row['collision']:.0%}",
                                 steps_s=f"{row['steps_per_s']:.0f}", refresh=False)
            self.bar.update(frames)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _mean(values: Sequence[float]) -> float:
    return float(sum(values) / len(values)) if values else math.nan


def train_rl(preset: RLPreset, spec: RLRunSpec, out: str | Path, *, resume: bool = True, progress: bool = True,
             say: Callable[[str], None] = print) -> dict[str, Any]:
    """Run (or resume) one RL run into ``out``; returns its summary (also in rl.json)."""
    from safetensors.torch import save

    from omniv2x.train import MetricsLog, recover_state, tensorboard_writer, write_state

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    state_dir = recover_state(out)
    settings = {"preset": jsonable(asdict(preset)), "run": jsonable(asdict(spec))}
    saved = None
    if state_dir is not None and resume:  # without resume, the run starts over and overwrites it
        saved = torch.load(state_dir / STATE_FILE, weights_only=True)
        if saved["settings"] != json.dumps(settings, sort_keys=True):
            raise ConfigError(f"{out} holds a run with other settings (its state/ was written for "
                              f"{saved['settings'][:200]}...); use another --out, or --restart to start over")
    torch.manual_seed(preset.ppo.seed)
    agent = build_agent(preset, spec)
    generator = torch.Generator().manual_seed(preset.ppo.seed + 1)
    iteration, frames = 0, 0
    episodes = {"episodes": 0, "collisions": 0}
    if saved is not None:
        from safetensors.torch import load

        load_agent_state(agent, load(saved["weights"]))
        agent.optimizer.load_state_dict(saved["optimizer"])
        torch.random.set_rng_state(saved["torch_rng"])
        generator.set_state(saved["generator"])
        iteration, frames = int(saved["iteration"]), int(saved["frames"])
        episodes = {"episodes": int(saved["episodes"]), "collisions": int(saved["collisions"])}
    # Every seed a world has begun is below env.seed + frames + num_envs (an episode lasts >= 1 step),
    # so a resumed run starts there: fresh episodes, none run twice.
    seed = preset.env.seed + (frames + preset.env.num_envs if frames else 0)
    imitation = None
    if saved is not None:
        say(f"resuming {out} at iteration {iteration} ({frames} frames); new episodes from seed {seed}")
    elif preset.learns_rsu and preset.imitate.teacher:  # a fresh RSU run starts from its teacher
        from coopdrive.rl.rsu import imitate

        imitation = imitate(agent, spec.scenario, run_overrides(preset, spec), say)
    per_iter = iteration_frames(preset)
    total_iters = math.ceil(spec.frames / per_iter)
    log = MetricsLog(out / METRICS_FILE, keep_until=iteration if saved is not None else None,
                     columns=["step", "frames"])
    tb = tensorboard_writer(out / "tb")
    summary: dict[str, Any] = {"settings": settings}
    if imitation is not None:
        summary["imitation"] = imitation
    if iteration >= total_iters:
        return _finish(out, agent, summary, iteration, frames, episodes, say)
    env, close_env = build_env(preset, spec, seed, agent)
    bar = _Bar(total_iters * per_iter, iteration * per_iter, progress)

    def checkpoint() -> None:
        buf = io.BytesIO()
        torch.save({"settings": json.dumps(settings, sort_keys=True), "weights": save(agent_state(agent)),
                    "optimizer": agent.optimizer.state_dict(), "torch_rng": torch.random.get_rng_state(),
                    "generator": generator.get_state(), "iteration": iteration, "frames": frames,
                    **episodes}, buf)
        _write_outputs(out, agent, save)
        write_state(out, {STATE_FILE: buf.getvalue()})

    try:
        from torchrl.collectors import Collector

        collector = Collector(env, agent.policy, frames_per_batch=per_iter, total_frames=-1)
        batches = iter(collector)
        buffer = rollout_buffer(preset)
        while iteration < total_iters:
            t0 = time.perf_counter()
            batch = next(batches)  # [N, T]
            t1 = time.perf_counter()
            stats = episode_stats(batch)
            advantages(agent, batch)
            losses = update(agent, batch, buffer, generator)
            t2 = time.perf_counter()
            iteration += 1
            frames += batch.numel()
            episodes["episodes"] += len(stats["return"])
            episodes["collisions"] += int(sum(stats["collision"]))
            row = {"step": iteration, "frames": frames, "episodes": len(stats["return"]),
                   "return": _mean(stats["return"]), "collision": _mean(stats["collision"]),
                   "route_completion": _mean(stats["route_completion"]), "reward": float(batch["next", "reward"].mean()),
                   **losses, "steps_per_s": batch.numel() / (t1 - t0), "update_s": t2 - t1}
            if preset.method == "reinflow":
                row["sigma"] = float(batch["sigma"].mean())
            if preset.learns_rsu:
                row["bytes_per_s"] = float(batch["next", "bytes_sent"].mean()) / STEP_DT_S
            log.append(row)
            if tb is not None:
                for k, v in row.items():
                    if k != "step" and math.isfinite(float(v)):
                        tb.add_scalar(k, float(v), frames)
            bar.update(batch.numel(), row)
            if iteration % preset.ppo.checkpoint_every == 0 or iteration == total_iters:
                checkpoint()
        collector.shutdown()
    finally:
        bar.close()
        if tb is not None:
            tb.close()
        close_env()
    return _finish(out, agent, summary, iteration, frames, episodes, say)


def build_agent(preset: RLPreset, spec: RLRunSpec):
    """The agent the preset's method trains: the ego planner (from ``spec.init``) or the RSU."""
    if preset.learns_rsu:
        from coopdrive.rl.rsu import RsuAgent

        return RsuAgent(preset)
    import omniv2x
    from coopdrive.rl.ego import EgoAgent, action_box

    planner = omniv2x.load_planner(spec.init)
    planner.train()
    return EgoAgent(preset, planner, *action_box())


def build_env(preset: RLPreset, spec: RLRunSpec, seed: int, agent) -> tuple[Any, Callable[[], None]]:
    """(TorchRL env, its closer) for the preset's method, its worlds' first seeds from ``seed``."""
    overrides = run_overrides(preset, spec)
    env = preset.env
    if preset.learns_rsu:
        from coopdrive.rl.rsu import rsu_training_env

        return rsu_training_env(spec.scenario, preset.ego, num_envs=env.num_envs, workers=env.workers, seed=seed,
                                overrides=overrides)
    from coopdrive.rl.env import training_env

    tenv, vec = training_env(spec.scenario, spec.rsu, num_envs=env.num_envs, workers=env.workers, seed=seed,
                             overrides=overrides, observe_ego_status=bool(agent.planner.cfg.ego_status))
    return tenv, vec.close


def run_overrides(preset: RLPreset, spec: RLRunSpec) -> tuple[str, ...]:
    """The scenario overrides of a run: the preset's rewards, its budget, then ``--env-set``."""
    return (*preset.reward_overrides(), *_budget_overrides(preset, spec), *spec.overrides)


def _budget_overrides(preset: RLPreset, spec: RLRunSpec) -> tuple[str, ...]:
    if preset.env.budget_bps <= 0:
        return ()
    from coopdrive.scenario import load_scenario
    from coopdrive.sweep.cells import budget_overrides

    return budget_overrides(load_scenario(spec.scenario, spec.overrides), preset.env.budget_bps)


def _write_outputs(out: Path, agent, save) -> None:
    from omniv2x.train import write_bytes_atomic

    if agent.preset.learns_rsu:
        from coopdrive.policies.learned_rsu import save_scorer

        save_scorer(agent.scorer, out / RSU_DIR)
        write_bytes_atomic(out / RSU_PRESET, rsu_preset_text(out / RSU_DIR).encode())
    else:
        from omniv2x.checkpoint import save_planner

        save_planner(agent.planner, out / "planner")
        write_bytes_atomic(out / EGO_PRESET, ego_preset_text(agent.preset, out).encode())
    write_bytes_atomic(out / POLICY_FILE, save(agent_state(agent)))


def ego_preset_text(preset: RLPreset, out: Path) -> str:
    """An omniv2x ego preset that drives as the run trained: its planner with the chain's
    steps, from x_0 ~ N(0, I) without the per-step noise (ReinFlow), or the frozen
    planner from the noise policy's draws (DSRL). ``noise_scale = 0`` would take x_0 = 0
    (the policy's mean for DSRL)."""
    out = out.resolve()
    noise = "noise_scale = 1.0  # x_0 ~ N(0, I), as in training; 0: x_0 = 0\n"
    if preset.method == "dsrl":
        noise += f"noise_policy = {json.dumps(str(out))}  # x_0 from the DSRL noise policy\n"
    return (f'summary = "OmniV2X planner after coopdrive rl ({preset.method}, {out})"\nrole = "ego"\n'
            f'policy = "omniv2x"\n\n[params]\ncheckpoint = {json.dumps(str(out / "planner"))}\n'
            f"steps = {preset.chain.steps}\n{noise}")


def rsu_preset_text(folder: Path) -> str:
    """An RSU agent preset for the scorer in ``folder``: what ``--rsu`` of eval and sweep takes."""
    return (f'summary = "RSU policy learned by coopdrive rl ({folder.resolve()})"\nrole = "rsu"\n'
            f'policy = "learned"\n\n[params]\ncheckpoint = {json.dumps(str(folder.resolve()))}\n')


def _finish(out: Path, agent, summary: dict, iteration: int, frames: int, episodes: dict,
            say: Callable[[str], None]) -> dict[str, Any]:
    from coopdrive.rl.curves import plot_curves
    from omniv2x.train import write_json_atomic

    summary.update({"iterations": iteration, "frames": frames, **episodes, "policy": str(out / POLICY_FILE)})
    run = summary["settings"]["run"]
    title = f"{agent.preset.method} on {run['scenario']}"
    curves = plot_curves(out / METRICS_FILE, out / CURVES_FILE, title) if (out / METRICS_FILE).is_file() else None
    if curves is not None:
        summary["curves"] = str(curves)
    if agent.preset.learns_rsu:
        summary["rsu_preset"] = str(out / RSU_PRESET)
    else:
        summary["planner"] = str(out / "planner")
        summary["ego_preset"] = str(out / EGO_PRESET)
    write_json_atomic(out / SUMMARY_FILE, summary)
    return summary
