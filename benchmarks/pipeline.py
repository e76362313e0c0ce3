"""End to end: how fast each stage of the planner's pipeline runs on this machine.

- collection: samples/s of ``coopdrive collect`` (the expert ego, the risk RSU policy,
  ``intersection-occluded``, one worker, start-up included);
- training: optimiser steps/s of the ``small`` planner through ``omniv2x.train`` on
  cached camera features (batch 32);
- closed-loop evaluation: episodes/s and env steps/s of ``coopdrive eval`` with the
  shipped ``omniv2x`` ego and the ``rsu-all`` RSU policy;
- RL collection: env steps/s under a TorchRL ``Collector`` with a random policy, over
  the single-ego Gymnasium env (one world) and over the vector env's TorchRL view
  (``--num-envs`` worlds in one process).

Each stage is timed on its own (no baseline runs beside it: the before/after figures in
docs/benchmarks.md are two runs of this script). Where a CUDA device is present the
GPU column is added: plan latency and peak memory of the ``paper`` preset (the OmniV2X
paper reports 35 ms and 550 MB with its ViT-B backbone) and training throughput.

    python benchmarks/pipeline.py            # the figures in docs/benchmarks.md
    python benchmarks/pipeline.py --quick    # under a minute
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))  # benchmarks/train.py's helpers

import numpy as np  # noqa: E402
import torch  # noqa: E402

SCENARIO = "intersection-occluded"


def collection(episodes: int) -> dict:
    """Samples/s of one collection worker writing ``episodes`` expert episodes."""
    from coopdrive.data.collect import collect
    from coopdrive.data.sources import get_source, plan_specs

    resolved = get_source(SCENARIO, "expert", "rsu-risk")
    specs = plan_specs(SCENARIO, resolved.config, episodes, base_seed=0)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = collect(Path(out) / "log", resolved.source, specs, 1, shard_episodes=1, progress=False,
                         replay={SCENARIO: resolved.replay})
        wall = time.perf_counter() - t0
    return {"episodes": episodes, "samples": result.rows_written, "wall_s": wall,
            "samples_per_s": result.rows_written / wall}


def training(steps: int, batch: int = 32, device: str = "cpu") -> dict:
    """Optimiser steps/s of the small planner on cached camera features."""
    import omniv2x
    from train import cached, measure, rows

    cfg = omniv2x.build_planner("small").cfg
    data = cached(omniv2x.build_planner("small"), rows(cfg, 4 * batch))
    r = measure("cached", data, steps, batch, log_every=max(1, steps // 4), device=device)
    return {"device": device, "steps": steps, "batch_size": batch, "samples_per_s": r["samples_per_s"],
            "steps_per_s": r["samples_per_s"] / batch}


def closed_loop(episodes: int, max_steps: int | None) -> dict:
    """Episodes/s and env steps/s of the closed-loop evaluation with the shipped planner."""
    from coopdrive.eval import evaluate

    t0 = time.perf_counter()
    summary = evaluate(SCENARIO, "omniv2x", "rsu-all", episodes, seed=0, progress=False, max_steps=max_steps)
    wall = time.perf_counter() - t0
    steps = int(sum(r["steps"] for r in summary["records"]))
    return {"episodes": episodes, "env_steps": steps, "wall_s": wall, "episodes_per_s": episodes / wall,
            "env_steps_per_s": steps / wall}


def rl_collection(frames: int, num_envs: int) -> list[dict]:
    """Env steps/s under TorchRL's Collector (random policy): one world through
    GymWrapper, and ``num_envs`` worlds through the vector env's TorchRL view."""
    from torchrl.collectors import Collector
    from torchrl.envs import GymWrapper

    import coopdrive

    def run(env, label: str, n_worlds: int) -> dict:
        per_batch = 10 * n_worlds
        collector = Collector(env, policy=None, frames_per_batch=per_batch, total_frames=frames + per_batch)
        it = iter(collector)
        next(it)  # the first batch: resets, lazy imports
        t0 = time.perf_counter()
        done = 0
        for batch in it:
            done += batch.numel()
        wall = time.perf_counter() - t0
        collector.shutdown()
        return {"env": label, "worlds": n_worlds, "env_steps": done, "env_steps_per_s": done / wall}

    out = [run(GymWrapper(coopdrive.gym_env(SCENARIO, rsu="rsu-all")), "gym_env via GymWrapper", 1)]
    if hasattr(coopdrive, "vector_env"):  # a checkout from before the vector env measures the single env only
        venv = coopdrive.vector_env(SCENARIO, num_envs=num_envs, rsu="rsu-all")
        out.append(run(venv.to_torchrl(), f"vector_env({num_envs}).to_torchrl()", num_envs))
    return out


def gpu_column(batch: int, device: str = "cuda", preset: str = "paper") -> dict | None:
    """Plan latency and peak memory of the ``preset`` planner, and training throughput
    of the small one, on ``device`` (None without CUDA)."""
    if device == "cuda" and not torch.cuda.is_available():
        return None
    import omniv2x
    from train import measure, rows

    cuda = device == "cuda"
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    model = omniv2x.build_planner(preset).to(device).eval()
    one = {k: v[:1].to(device) for k, v in rows(model.cfg, 1).items() if k != "disp"}
    with torch.no_grad():
        for _ in range(3):
            model.sample(one)
        sync()
        if cuda:
            torch.cuda.reset_peak_memory_stats()
        times = []
        for _ in range(20):
            t0 = time.perf_counter()
            model.sample(one)
            sync()
            times.append(time.perf_counter() - t0)
    peak_mb = torch.cuda.max_memory_allocated() / 2 ** 20 if cuda else None
    train_r = measure("images", rows(omniv2x.build_planner("small").cfg, 4 * batch), 20, batch, 5, device=device)
    return {"device": torch.cuda.get_device_name() if cuda else device, "preset": preset,
            "plan_ms": 1e3 * float(np.median(times)), "plan_peak_mb": peak_mb,
            "small_train_samples_per_s": train_r["samples_per_s"]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--quick", action="store_true", help="small runs of every stage (under a minute)")
    parser.add_argument("--num-envs", type=int, default=8, help="worlds of the vector env under the RL collector")
    parser.add_argument("--json", action="store_true", help="end with one JSON object")
    args = parser.parse_args(argv)
    q = args.quick
    warnings.filterwarnings("ignore", category=UserWarning)
    stages = {}
    stages["collection"] = c = collection(1 if q else 8)
    print(f"collection: {c['samples_per_s']:.1f} samples/s ({c['samples']} samples of {c['episodes']} episodes, "
          f"one worker, start-up included)")
    stages["training"] = t = training(10 if q else 100)
    print(f"training: {t['steps_per_s']:.2f} steps/s ({t['samples_per_s']:.0f} samples/s, batch {t['batch_size']}, "
          "small planner, cached camera features, CPU)")
    stages["closed_loop"] = e = closed_loop(1 if q else 10, 10 if q else None)
    print(f"closed-loop eval: {e['episodes_per_s']:.3f} episodes/s, {e['env_steps_per_s']:.1f} env steps/s "
          "(omniv2x ego, rsu-all)")
    stages["rl_collection"] = rl = rl_collection(40 if q else 400, 4 if q else args.num_envs)
    for r in rl:
        print(f"RL collector ({r['env']}): {r['env_steps_per_s']:.1f} env steps/s")
    gpu = gpu_column(32)
    if gpu is None:
        print("GPU column: no CUDA device here")
    else:
        print(f"GPU ({gpu['device']}): paper preset plan {gpu['plan_ms']:.1f} ms, peak "
              f"{gpu['plan_peak_mb']:.0f} MB; small planner training {gpu['small_train_samples_per_s']:.0f} samples/s")
    if args.json:
        print(json.dumps({"quick": q, **stages, "gpu": gpu}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
