"""Training throughput of the `small` planner: cached backbone features vs the frozen
backbone run on every batch, both through omniv2x.train in the same process; and the
plan latency of the `omniv2x` ego policy inside the env step.

    python benchmarks/train.py            # full run (a few minutes on 2 cores)
    python benchmarks/train.py --quick    # under a minute
    python benchmarks/train.py --json     # ... and one JSON object as the last line

Both sides train the same planner on the same random rows (camera + nav + 16 V2X slots +
targets); the cached side's rows hold `camera_features` (the backbone's output, computed
once beforehand, as LogDataset(features=...) yields them) instead of the uint8 `camera`.
samples/s is the median over the logging windows after the first (which holds the
optimiser's one-off start-up); the ratio is cached over backbone.

Plan latency: the shipped checkpoint (or --checkpoint) drives intersection-occluded with
every RSU track sent; per policy step, the time of the ego's plan (building its batch
from the observation and 20 Euler steps) and of the env step, medians over the steps.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import omniv2x  # noqa: E402
from omniv2x.train import TrainConfig, train  # noqa: E402


def rows(cfg: omniv2x.PlannerConfig, n: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    M = cfg.max_objects
    return {"camera": torch.randint(0, 256, (n, cfg.num_frames, 3, cfg.image_height, cfg.image_width),
                                    dtype=torch.uint8, generator=g),
            "nav": torch.randint(0, 3, (n,), generator=g),
            "v2x": torch.randn(n, M, 13, generator=g) * 10.0,
            "v2x_mask": torch.arange(M)[None].expand(n, M) < M // 2,
            "disp": torch.randn(n, cfg.horizon, 2, generator=g) + torch.tensor([4.0, 0.0])}


@torch.no_grad()
def cached(model: omniv2x.PlannerBase, data: dict, chunk: int = 64) -> dict:
    """The same rows with the backbone's features in place of the images."""
    feats = torch.cat([model.context.visual.features(data["camera"][i:i + chunk])
                       for i in range(0, data["camera"].shape[0], chunk)])
    return {k: v for k, v in data.items() if k != "camera"} | {"camera_features": feats}


def measure(name: str, data: dict, steps: int, batch: int, log_every: int, device: str = "cpu") -> dict:
    torch.manual_seed(0)
    model = omniv2x.build_planner("small")
    model.fit_normalizer(data["disp"])
    cfg = TrainConfig(steps=steps, batch_size=batch, warmup_steps=min(10, steps), log_every=log_every,
                      checkpoint_every=steps, device=device)
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = train(model, data, cfg, out, progress=False)
        wall = time.perf_counter() - t0
        with open(result.metrics_csv) as f:
            header, *lines = f.read().splitlines()
    col = header.split(",").index("samples_per_s")
    windows = [float(line.split(",")[col]) for line in lines]
    return {"mode": name, "steps": steps, "batch_size": batch, "samples_per_s": statistics.median(windows[1:]),
            "window_samples_per_s": windows, "wall_s": wall, "final_loss": result.metrics["loss"]}


def plan_in_env(checkpoint: str, steps: int) -> dict:
    """Median [ms] of the omniv2x ego's plan and of the env step, over ``steps`` policy steps."""
    from coopdrive.environment.parallel import CoopDriveEnv
    from coopdrive.policies.team import PolicyTeam

    env = CoopDriveEnv("intersection-occluded")
    overrides = (f"params.checkpoint={checkpoint}",) if checkpoint else ()
    team = PolicyTeam(env, "omniv2x", "rsu-all", overrides)
    obs, _ = team.reset(0)
    team.actions(obs)  # the first plan loads the planner and warms torch up
    plan_ms, step_ms = [], []
    while len(plan_ms) < steps:
        if not env.agents:
            obs, _ = team.reset(len(plan_ms))
        t0 = time.perf_counter()
        actions = team.actions(obs)
        t1 = time.perf_counter()
        obs, *_ = env.step(actions)
        t2 = time.perf_counter()
        plan_ms.append(1e3 * (t1 - t0))
        step_ms.append(1e3 * (t2 - t1))
    plan, step = statistics.median(plan_ms), statistics.median(step_ms)
    return {"checkpoint": checkpoint or "shipped", "steps": steps, "plan_ms": plan, "env_step_ms": step,
            "plan_share": plan / (plan + step)}


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer steps and smaller batches (< 1 min)")
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    parser.add_argument("--checkpoint", default="", help="planner folder for the plan latency (default: shipped)")
    parser.add_argument("--threads", type=int, default=torch.get_num_threads(),
                        help="torch threads (default: torch's, %(default)s)")
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads: got {args.threads!r}, expected an int >= 1")
    torch.set_num_threads(args.threads)
    steps, batch, n, log_every = (16, 16, 128, 4) if args.quick else (80, 64, 512, 10)
    cfg = omniv2x.get_preset("small")
    images = rows(cfg, n)
    t0 = time.perf_counter()
    features = cached(omniv2x.build_planner("small"), images)
    feature_s = time.perf_counter() - t0
    results = [measure("cached camera_features", features, steps, batch, log_every),
               measure("camera through the backbone", images, steps, batch, log_every)]
    ratio = results[0]["samples_per_s"] / results[1]["samples_per_s"]
    in_env = plan_in_env(args.checkpoint, 10 if args.quick else 60)
    report = {"command": "benchmarks/train.py", "mode": "quick" if args.quick else "full",
              "preset": "small", "threads": torch.get_num_threads(), "rows_in_data": n,
              "feature_cache_s": feature_s, "rows": results, "cached_over_backbone": ratio, "plan_in_env": in_env}
    print(f"training the small planner, torch {torch.__version__}, {report['threads']} thread(s), "
          f"{report['mode']} run: {steps} steps of {batch} rows")
    print("| input | samples/s (median window) | wall |")
    print("|---|---|---|")
    for r in results:
        print(f"| {r['mode']} | {r['samples_per_s']:.0f} | {r['wall_s']:.1f} s |")
    print(f"cached features train {ratio:.2f}x faster; caching {n} rows took {feature_s:.1f} s")
    print(f"omniv2x ego in intersection-occluded ({in_env['checkpoint']} checkpoint, {in_env['steps']} steps): "
          f"plan {in_env['plan_ms']:.1f} ms, env step {in_env['env_step_ms']:.1f} ms (median; the plan is "
          f"{100 * in_env['plan_share']:.0f} % of a policy step)")
    if args.json:
        print(json.dumps(report))
    return report


if __name__ == "__main__":
    main()
