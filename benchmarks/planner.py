"""OmniV2X planner benchmarks on CPU, baselines measured in the same process.

    python benchmarks/planner.py            # full run (a few minutes)
    python benchmarks/planner.py --quick    # under a minute
    python benchmarks/planner.py --json     # ... and one JSON object as the last line

Measures
1. latency of one plan (batch 1, 20 Euler steps, camera + nav + 16 V2X slots) for `small`
   and `paper`, with and without K/V reuse, and the AR baseline; one thread;
2. plans/s at batch 64, one thread;
3. peak tensor memory of one plan (bytes of live tensors made by aten ops; kernel
   scratch space is not visible, parameters are not counted);
4. cross-attention injection (the flow planner: H queries against L context tokens) vs
   prefix conditioning (the AR baseline's joint attention over L + H tokens), same width
   and depth, at context lengths 128, 512, 2048: time of one conditioned forward from a
   fresh context (the flow side includes its K/V projection for every block), the time of
   a later ODE step (K/V reused), peak tensor memory of that forward in inference (the
   flow side both as it runs, keeping every block's K/V for reuse, and with each block's
   K/V made and dropped like the prefix side's activations; the ratio uses the latter),
   and the activations a training forward keeps for backward.
Times are the median over repeats (the minimum is in the JSON): the machine may be shared.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import sys
import time
import weakref

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_flatten

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import omniv2x  # noqa: E402

STEPS = 20
H = 6


# --- measurement helpers ---

def timed(fn, repeats: int, warmup: int = 2) -> dict:
    """Median and min wall time of fn() in ms."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": statistics.median(times), "min_ms": min(times)}


class PeakTensorMemory(TorchDispatchMode):
    """Peak bytes of live tensor storages created by aten ops inside the `with` block."""

    def __init__(self) -> None:
        super().__init__()
        self.live = 0
        self.peak = 0
        self._refs: dict[int, weakref.ref] = {}

    def _release(self, key: int, nbytes: int) -> None:
        self._refs.pop(key, None)
        self.live -= nbytes

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        out = func(*args, **(kwargs or {}))
        for t in tree_flatten(out)[0]:
            if isinstance(t, torch.Tensor) and not t.is_meta:
                storage = t.untyped_storage()
                key, nbytes = storage.data_ptr(), storage.nbytes()
                if nbytes and key not in self._refs:
                    self._refs[key] = weakref.ref(
                        storage, lambda _, k=key, n=nbytes: self._release(k, n))
                    self.live += nbytes
                    self.peak = max(self.peak, self.live)
        return out


def peak_bytes(fn) -> int:
    with PeakTensorMemory() as tracker:
        fn()
    return tracker.peak


def saved_activation_bytes(fn, params) -> int:
    """Bytes of the tensors autograd keeps for backward during fn() (parameters excluded):
    the activation memory a training step must hold."""
    param_ptrs = {p.untyped_storage().data_ptr() for p in params}
    seen: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        storage = t.untyped_storage()
        if storage.data_ptr() not in param_ptrs:
            seen.setdefault(storage.data_ptr(), storage.nbytes())
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        fn()
    return sum(seen.values())


def plan_batch(cfg: omniv2x.PlannerConfig, B: int, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    M = cfg.max_objects
    v2x = torch.randn(B, M, 13, generator=g) * 10.0
    mask = torch.arange(M)[None].expand(B, M) < M // 2  # half the budget in use
    return {"camera": torch.randint(0, 256, (B, cfg.num_frames, 3, cfg.image_height,
                                            cfg.image_width), dtype=torch.uint8, generator=g),
            "nav": torch.ones(B, dtype=torch.int64), "v2x": v2x, "v2x_mask": mask}


# --- 1-3: plans ---

def bench_plans(preset: str, quick: bool) -> dict:
    torch.manual_seed(0)
    flow = omniv2x.build_planner(preset).eval()
    ar = omniv2x.build_planner(preset, kind="ar").eval()
    cfg = flow.cfg
    one = plan_batch(cfg, 1)
    reps = 5 if preset == "paper" and quick else (10 if preset == "paper" else 30)
    out = {
        "params_trainable": flow.num_parameters(),
        "params_total": flow.num_parameters(trainable_only=False),
        "latency_b1": timed(lambda: flow.sample(one, steps=STEPS), reps),
        "latency_b1_no_kv_reuse": timed(lambda: flow.sample(one, steps=STEPS, reuse_kv=False),
                                        reps),
        "ar_latency_b1": timed(lambda: ar.sample(one), reps),
        "peak_tensor_mb_b1": peak_bytes(lambda: flow.sample(one, steps=STEPS)) / 2**20,
    }
    out["kv_reuse_speedup"] = (out["latency_b1_no_kv_reuse"]["median_ms"]
                               / out["latency_b1"]["median_ms"])
    if not (quick and preset == "paper"):
        big = plan_batch(cfg, 64)
        t = timed(lambda: flow.sample(big, steps=STEPS), 2 if preset == "paper" else 5, warmup=1)
        out["plans_per_s_b64"] = 64 / (t["median_ms"] / 1e3)
        out["peak_tensor_mb_b64"] = peak_bytes(lambda: flow.sample(big, steps=STEPS)) / 2**20
    return out


# --- 4: cross-attention injection vs prefix conditioning ---

def compare_at(flow, ar, L: int, reps: int) -> dict:
    """Cross-attention injection (flow) vs prefix conditioning (AR) at context length L."""
    g = torch.Generator().manual_seed(L)
    tokens = torch.randn(1, L, flow.cfg.d_model, generator=g)  # (1, L, D) a context
    mask = torch.ones(1, L, dtype=torch.bool)
    x = torch.randn(1, 1, H, 2, generator=g)
    t = torch.full((1,), 0.5)

    def cross(reuse_kv: bool = True):  # one conditioned forward from a fresh context
        plan = flow._plan(tokens, mask, reuse_kv=reuse_kv)  # every block's K/V, or per block
        return flow.velocity(x, flow.condition(t), plan)

    def prefix():  # one joint forward over [C ; waypoint tokens]
        return ar.predict(tokens, mask, x[:, 0])

    plan = flow._plan(tokens, mask, reuse_kv=True)
    cond = flow.condition(t)
    with torch.inference_mode():
        t_cross, t_prefix = timed(cross, reps), timed(prefix, reps)
        t_step = timed(lambda: flow.velocity(x, cond, plan), reps)  # a later step, K/V reused
        m_cross, m_prefix = peak_bytes(cross), peak_bytes(prefix)
        m_transient = peak_bytes(lambda: cross(reuse_kv=False))
    tm_cross = saved_activation_bytes(cross, flow.parameters())
    tm_prefix = saved_activation_bytes(prefix, ar.parameters())
    return {
        "cross_ms": t_cross["median_ms"], "prefix_ms": t_prefix["median_ms"],
        "cross_step_kv_reused_ms": t_step["median_ms"],
        "time_ratio": t_prefix["median_ms"] / t_cross["median_ms"],
        "cross_infer_mb": m_cross / 2**20, "cross_transient_infer_mb": m_transient / 2**20,
        "prefix_infer_mb": m_prefix / 2**20, "infer_mem_ratio": m_prefix / m_transient,
        "cross_train_mb": tm_cross / 2**20, "prefix_train_mb": tm_prefix / 2**20,
        "train_mem_ratio": tm_prefix / tm_cross,
    }


def bench_attention(preset: str, lengths: list[int], quick: bool) -> dict:
    torch.manual_seed(0)
    flow = omniv2x.build_planner(preset).eval()
    ar = omniv2x.build_planner(preset, kind="ar").eval()
    return {str(L): compare_at(flow, ar, L, 3 if L >= 2048 else (5 if quick else 10))
            for L in lengths}


# --- report ---

def print_report(res: dict) -> None:
    print(f"torch {torch.__version__}, {res['threads']} thread(s), {res['mode']} run")
    print("\n| planner | trainable params | plan b=1, 20 steps (median / min) | no K/V reuse "
          "| K/V reuse speed-up | AR baseline b=1 | plans/s b=64 | peak tensors b=1 | b=64 |")
    print("|---|---|---|---|---|---|---|---|---|")
    for preset, r in res["plans"].items():
        pps = f"{r['plans_per_s_b64']:.0f}" if "plans_per_s_b64" in r else "-"
        m64 = f"{r['peak_tensor_mb_b64']:.1f} MB" if "peak_tensor_mb_b64" in r else "-"
        print(f"| {preset} | {r['params_trainable'] / 1e6:.2f} M | "
              f"{r['latency_b1']['median_ms']:.1f} / {r['latency_b1']['min_ms']:.1f} ms | "
              f"{r['latency_b1_no_kv_reuse']['median_ms']:.1f} ms | {r['kv_reuse_speedup']:.2f}x | "
              f"{r['ar_latency_b1']['median_ms']:.1f} ms | {pps} | "
              f"{r['peak_tensor_mb_b1']:.1f} MB | {m64} |")
    for preset, rows in res["attention"].items():
        cfg = omniv2x.get_preset(preset)
        print(f"\nCross-attention injection vs prefix conditioning, {preset} dims "
              f"(D={cfg.d_model}, {cfg.n_blocks} blocks, {cfg.n_heads} heads), batch 1, H={H}:")
        print("| L | cross | prefix | time ratio | later step, K/V reused "
              "| inference peak: cross, K/V kept / transient / prefix | ratio "
              "| saved activations cross / prefix | ratio |")
        print("|---|---|---|---|---|---|---|---|---|")
        for L, r in rows.items():
            print(f"| {L} | {r['cross_ms']:.2f} ms | {r['prefix_ms']:.2f} ms | "
                  f"{r['time_ratio']:.1f}x | {r['cross_step_kv_reused_ms']:.2f} ms | "
                  f"{r['cross_infer_mb']:.1f} / {r['cross_transient_infer_mb']:.1f} / "
                  f"{r['prefix_infer_mb']:.1f} MB | {r['infer_mem_ratio']:.1f}x | "
                  f"{r['cross_train_mb']:.1f} / {r['prefix_train_mb']:.1f} MB | "
                  f"{r['train_mem_ratio']:.1f}x |")
    lat = res["plans"]["small"]["latency_b1"]
    print(f"\ntarget small b=1 plan < 10 ms: {lat['min_ms']:.1f} ms min, {lat['median_ms']:.1f} ms "
          f"median (min over repeats, as timeit advises on a shared machine): "
          f"{'met' if lat['min_ms'] < 10 else 'missed'}")
    for dims, rows in res["attention"].items():
        ratio = rows["512"]["time_ratio"]
        print(f"target cross >= 5x cheaper than prefix at L=512, {dims} dims: {ratio:.1f}x: "
              f"{'met' if ratio >= 5 else 'missed'}")
    print(f"process peak RSS {res['max_rss_mb']:.0f} MB")


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="fewer repeats and sizes (< 1 min)")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object with every number as the last line")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    lengths = [128, 512, 2048]
    res = {"threads": args.threads, "mode": "quick" if args.quick else "full",
           "torch": torch.__version__, "steps": STEPS,
           "plans": {p: bench_plans(p, args.quick) for p in ("small", "paper")},
           "attention": {"small": bench_attention("small", lengths, args.quick)}}
    if not args.quick:
        res["attention"]["paper"] = bench_attention("paper", lengths, args.quick)
    res["max_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print_report(res)
    if args.json:
        print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
