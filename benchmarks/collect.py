"""Collection throughput: samples/s with 1 and 2 workers (the scaling ratio), bytes per
sample, and the writer's share of the workers' time, measured in the same run.

    python benchmarks/collect.py            # 24 episodes per configuration
    python benchmarks/collect.py --quick    # 12 episodes per configuration
    python benchmarks/collect.py --json     # last line: one JSON object

By default the episodes come from the simulator (``--source env``: the expert ego and
the risk RSU policy in ``intersection-occluded``, as ``coopdrive collect`` runs them).
``--source synthetic`` uses coopdrive.data.synthetic instead: kinematic road users, a
flat-shaded camera and the real V2X path, with ``--step-cost-ms`` of CPU per step
standing in for the env (its frames compress far better than rendered ones).
Targets: 2 workers >= 1.8x one worker on 2 free cores; writer < 10 % of worker time.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # run from a checkout

import numpy as np  # noqa: E402

from coopdrive.data import schema as S  # noqa: E402
from coopdrive.data.collect import collect  # noqa: E402
from coopdrive.data.sources import get_source, plan_specs  # noqa: E402
from coopdrive.data.synthetic import SyntheticSource  # noqa: E402


ENV_SCENARIO = "intersection-occluded"


def _work_unit(n: int) -> int:
    """A fixed amount of CPU work (the same numpy loop the synthetic env stand-in burns)."""
    a = np.ones(64)
    for _ in range(n):
        a = np.sqrt(a + 1.0)
    return int(a[0])


def machine_scaling(units: int = 48, size: int = 16000) -> float:
    """How much faster 2 processes finish fixed CPU work than 1, on this machine, now.

    The baseline for the collector's scaling: on a machine whose cores are shared, 2
    workers cannot beat what 2 plain processes get. Pools are warmed up before timing.
    """
    ctx = mp.get_context("spawn")
    times = []
    for workers in (1, 2):
        with ctx.Pool(workers) as pool:
            pool.map(_work_unit, [10] * workers)  # start-up outside the timing
            start = time.perf_counter()
            pool.map(_work_unit, [size] * units, chunksize=1)
            times.append(time.perf_counter() - start)
    return times[0] / times[1]


def _source(kind: str, steps: int, step_cost_ms: float) -> tuple[str, object, dict, dict]:
    """(scenario name, source, resolved config, replay context) of the benchmark's episodes."""
    if kind == "synthetic":
        source = SyntheticSource(steps=steps, egos=1, v2x=True, step_cost_s=step_cost_ms / 1e3)
        return "bench", source, source.config(), source.replay_context().to_dict()
    resolved = get_source(ENV_SCENARIO, "expert", "rsu-risk")
    return ENV_SCENARIO, resolved.source, resolved.config, resolved.replay


def _run(out: Path, kind: tuple, episodes: int, workers: int) -> dict:
    scenario, source, config, replay = kind
    specs = plan_specs(scenario, config, episodes, base_seed=0)
    start = time.perf_counter()
    result = collect(out, source, specs, workers, shard_episodes=1, progress=False, replay={scenario: replay})
    wall = time.perf_counter() - start
    # steady state: after each worker's first shard (start-up: spawn, imports, the ASN.1
    # compile), rows per second until the last shard; a long collection converges to it
    done = result.shard_done_s
    rows_per_shard = result.rows_written / len(done)
    steady = rows_per_shard * (len(done) - workers) / (done[-1] - done[workers - 1])
    return {"workers": workers, "episodes": episodes, "samples": result.rows_written, "wall_s": wall,
            "samples_per_s": result.rows_written / wall, "steady_samples_per_s": steady,
            "startup_s": done[0], "bytes": result.bytes_written,
            "bytes_per_sample": result.bytes_written / result.rows_written,
            "writer_share": result.writer_share,
            "writer_ms_per_sample": 1e3 * result.writer_s / result.rows_written,
            "source_ms_per_sample": 1e3 * result.source_s / result.rows_written}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="6 episodes per configuration instead of 24")
    p.add_argument("--episodes", type=int, help="episodes per configuration (overrides --quick)")
    p.add_argument("--steps", type=int, default=20, help="policy steps per episode (default 20 = 10 s)")
    p.add_argument("--step-cost-ms", type=float, default=20.0,
                   help="CPU per policy step standing in for the env (default 20 ms)")
    p.add_argument("--source", choices=("env", "synthetic"), default="env",
                   help="the simulator (default) or the synthetic stand-in")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    args = p.parse_args(argv)
    episodes = args.episodes or (6 if args.quick else 24)
    source = _source(args.source, args.steps, args.step_cost_ms)
    tmp = Path(tempfile.mkdtemp(prefix="coopdrive-bench-"))
    try:
        baseline_before = machine_scaling()
        runs = [_run(tmp / f"w{w}", source, episodes, w) for w in (1, 2)]
        baseline_after = machine_scaling()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    one, two = runs
    ratio = two["samples_per_s"] / one["samples_per_s"]
    steady = two["steady_samples_per_s"] / one["steady_samples_per_s"]
    baseline = (baseline_before + baseline_after) / 2
    raw = S.camera_bytes()
    what = (f"synthetic source, {args.steps} steps per episode, {args.step_cost_ms:.0f} ms env stand-in per step"
            if args.source == "synthetic" else f"{ENV_SCENARIO} (expert ego, risk RSU), 20 s episodes")
    print(f"collection benchmark: {what}, {episodes} episodes per run, {os.cpu_count()} CPUs")
    print(f"{'workers':>7}  {'samples':>7}  {'wall s':>7}  {'first shard s':>13}  {'samples/s':>9}  "
          f"{'steady samples/s':>16}  {'B/sample':>8}  {'writer ms/sample':>16}  {'writer share':>12}")
    for r in runs:
        print(f"{r['workers']:>7}  {r['samples']:>7}  {r['wall_s']:>7.2f}  {r['startup_s']:>13.2f}  "
              f"{r['samples_per_s']:>9.1f}  {r['steady_samples_per_s']:>16.1f}  {r['bytes_per_sample']:>8.0f}  "
              f"{r['writer_ms_per_sample']:>16.2f}  {100 * r['writer_share']:>11.1f} %")
    print(f"scaling 2 workers / 1 worker: {ratio:.2f}x wall, {steady:.2f}x steady state "
          f"(target >= 1.8x on 2 free cores)")
    print(f"baseline, 2 plain processes / 1 on this machine now: {baseline:.2f}x "
          f"(before {baseline_before:.2f}x, after {baseline_after:.2f}x); "
          f"collection reaches {100 * ratio / baseline:.0f} % of it")
    print(f"bytes per sample: {one['bytes_per_sample']:.0f} B on disk (zstd), {raw} B of raw camera per sample")
    print(f"writer share of worker time: {100 * one['writer_share']:.1f} % (target < 10 %)")
    if args.json:
        print(json.dumps({"runs": runs, "scaling": ratio, "steady_scaling": steady, "machine_scaling": baseline, "camera_raw_bytes": raw,
                          "source": args.source, "episodes": episodes}))
    return 0


if __name__ == "__main__":  # required: the workers are started with 'spawn'
    sys.exit(main())
