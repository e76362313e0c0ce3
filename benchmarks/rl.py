"""What RL costs: env steps/s collected with 1 and 2 workers, and time per PPO update.

Part 1 (``wrappers``): TorchRL env steps/s with a fixed action, no policy: a
``PettingZooWrapper`` over one multi-agent ``CoopDriveEnv`` (ego and RSU groups, the
RSU sending every track) against the ``GymWrapper`` over ``coopdrive.vector_env`` that
``coopdrive rl`` trains in (the RSU following ``risk``), with 1 world.

Part 2 (``collect``): a TorchRL ``Collector`` running the ReinFlow policy (the shipped
planner, 4 noisy Euler steps) over 1 world, and over 8 worlds with 1 and 2 env worker
processes: env steps/s, and the ratio to the 1-world collector.

Part 3 (``update``): one PPO update of ``coopdrive rl`` (5 epochs of 64-frame
minibatches of ClipPPOLoss and the KL anchor, GAE included) on the 8-world collector's
batch of 256 frames, one iteration of the ``reinflow`` preset.

    python benchmarks/rl.py            # 256 frames per collector (one iteration), 2 updates
    python benchmarks/rl.py --quick    # 32 frames, 4 worlds, 1 update of 1 epoch (< 1 min)

``--json`` ends the output with one JSON object.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np
import torch

SCENARIO = "intersection-occluded"


def wrapper_rates(frames: int) -> dict[str, float]:
    """Env steps/s of a fixed action through PettingZooWrapper and through the vector env's GymWrapper."""
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    from coopdrive.environment.parallel import CoopDriveEnv
    from coopdrive.rl.env import training_env

    out = {}
    pz = PettingZooWrapper(CoopDriveEnv(SCENARIO, observe_ego_status=True), return_state=False, use_mask=True)
    td = pz.reset(seed=0)
    actions = {("ego", "action"): torch.tensor([2.0, 0.0]).expand(pz.full_action_spec["ego", "action"].shape).clone(),
               ("rsu", "action"): torch.ones(pz.full_action_spec["rsu", "action"].shape)}
    out["pettingzoo_wrapper"] = _rate(pz, td, actions, frames)
    env, vec = training_env(SCENARIO, "risk", num_envs=1, workers=1, seed=0)
    try:
        out["vector_env_gym_wrapper"] = _rate(env, env.reset(), {"action": torch.tensor([2.0, 0.0]).expand(
            1, 6, 2).clone()}, frames)
    finally:
        vec.close()
    return out


def _rate(env, td, actions: dict, frames: int) -> float:
    """Steps/s of ``frames`` steps of a fixed action, resetting finished episodes."""
    t0 = time.perf_counter()
    for _ in range(frames):
        for key, value in actions.items():
            td[key] = value
        _, td = env.step_and_maybe_reset(td)
    return frames / (time.perf_counter() - t0)


def collect_rates(preset, frames: int, worlds: int) -> tuple[dict[str, float], object, object]:
    """Env steps/s of the ReinFlow policy's collector: 1 world; ``worlds`` with 1 and 2 workers.
    Also returns the last batch and its agent (for the update)."""
    from torchrl.collectors import Collector

    import omniv2x
    from coopdrive.rl.ego import EgoAgent, action_box
    from coopdrive.rl.env import training_env
    from coopdrive.rl.ppo import planner_folder

    rates, batch, agent = {}, None, None
    for name, n, workers in (("1 world", 1, 1), (f"{worlds} worlds, 1 worker", worlds, 1),
                             (f"{worlds} worlds, 2 workers", worlds, 2)):
        planner = omniv2x.load_planner(planner_folder(None)).train()
        agent = EgoAgent(preset, planner, *action_box())
        env, vec = training_env(SCENARIO, "risk", num_envs=n, workers=workers, seed=0)
        try:
            steps = max(1, frames // n)
            collector = Collector(env, agent.policy, frames_per_batch=n * steps, total_frames=-1)
            batches = iter(collector)
            next(batches)  # warm-up: the first reset and the planner's first forward
            t0 = time.perf_counter()
            batch = next(batches)
            rates[name] = batch.numel() / (time.perf_counter() - t0)
            collector.shutdown()
        finally:
            vec.close()
    return rates, batch, agent


def update_seconds(agent, batch, repeats: int) -> float:
    from coopdrive.rl.ppo import advantages, rollout_buffer, update

    buffer = rollout_buffer(dataclasses.replace(agent.preset, env=dataclasses.replace(
        agent.preset.env, num_envs=batch.shape[0], rollout_steps=batch.shape[1])))
    generator = torch.Generator().manual_seed(0)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        advantages(agent, batch)
        update(agent, batch, buffer, generator)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def main(argv=None) -> int:
    from coopdrive.rl.config import load_rl_preset

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--quick", action="store_true", help="32 frames, 4 worlds, 1 update of 1 epoch (< 1 min)")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    args = p.parse_args(argv)
    frames, worlds, repeats = (32, 4, 1) if args.quick else (256, 8, 2)  # 256 = one iteration of the preset
    preset = load_rl_preset("reinflow", ["ppo.epochs=1"] if args.quick else [])
    wrappers = wrapper_rates(frames)
    print(f"TorchRL env steps/s, fixed action, 1 world ({frames} steps):")
    for name, rate in wrappers.items():
        print(f"  {name:<26} {rate:7.1f}")
    print(f"  ratio vector env / PettingZooWrapper: "
          f"{wrappers['vector_env_gym_wrapper'] / wrappers['pettingzoo_wrapper']:.2f}x")
    rates, batch, agent = collect_rates(preset, frames, worlds)
    base = rates["1 world"]
    print(f"Collector with the ReinFlow policy, env steps/s ({frames} frames after a warm-up batch):")
    for name, rate in rates.items():
        print(f"  {name:<26} {rate:7.1f}  ({rate / base:.2f}x)")
    seconds = update_seconds(agent, batch, repeats)
    print(f"PPO update ({preset.ppo.epochs} epochs, {batch.numel()} frames, minibatch {preset.ppo.minibatch}): "
          f"{seconds:.2f} s")
    if args.json:
        print(json.dumps({"command": "benchmarks/rl.py", "quick": args.quick, "threads": torch.get_num_threads(),
                          "wrappers_steps_per_s": wrappers, "collector_steps_per_s": rates,
                          "collector_speedup": {k: v / base for k, v in rates.items()},
                          "update_s": seconds, "update_frames": batch.numel(), "epochs": preset.ppo.epochs}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
