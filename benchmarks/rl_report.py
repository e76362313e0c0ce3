"""Imitation against RL: closed-loop outcomes of ego presets on the same held-out seeds.

Every row is one ego preset (a name or a TOML path: the ``ego.toml`` a ``coopdrive rl``
run writes) driving ``--episodes`` episodes of ``--scenario`` from ``--seed`` on, its
RSUs following ``--rsu``. The first row is the reference: every other row is compared
with it seed by seed (common random numbers). Collisions and at-fault collisions by the
exact McNemar test on the seeds that crashed in one run only, progress and route
completion by a paired bootstrap of the per-seed difference. The acceptance check of RL
fine-tuning: collisions cut by at least a third, progress down by at most 5 %.

    python benchmarks/rl_report.py --rows omniv2x,runs/rl-reinflow/ego.toml --episodes 200 --seed 5000
    python benchmarks/rl_report.py --quick       # 2 short episodes per row (< 1 min)

Rows run in ``--workers`` processes; every finished row is appended to ``--out`` (JSON
lines) at once; ``--json`` ends the output with one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

os.environ.setdefault("OMP_NUM_THREADS", "1")

COLLISION_CUT = 1 / 3  # RL must cut the reference's collision rate by at least this share
PROGRESS_LOSS = 0.05  # while losing at most this share of its mean progress


def _row(args: tuple) -> dict:
    from coopdrive.eval import evaluate

    scenario, ego, rsu, episodes, seed, max_steps, overrides = args
    t0 = time.perf_counter()
    r = evaluate(scenario, ego, rsu, episodes, seed, overrides=overrides, progress=False, max_steps=max_steps)
    r["wall_s"] = time.perf_counter() - t0
    r["records"] = [{k: v for k, v in e.items() if k != "egos"} for e in r["records"]]
    return r


def compare(reference: dict, row: dict) -> dict:
    """``row`` against ``reference`` seed by seed, and the acceptance check."""
    from coopdrive.stats import paired_difference, paired_flags

    out = {"a": reference["ego"], "b": row["ego"]}
    for flag in ("collision", "at_fault"):
        out[flag] = paired_flags(reference["records"], row["records"], flag)
    for key in ("progress_m", "route_completion"):
        a = {e["seed"]: float(e[key]) for e in row["records"]}
        b = {e["seed"]: float(e[key]) for e in reference["records"]}
        out[key] = paired_difference(a, b)  # row minus reference
    base_c, c = reference["collision"]["rate"], row["collision"]["rate"]
    base_p, p = reference["progress_m"]["mean"], row["progress_m"]["mean"]
    out["collision_cut"] = (base_c - c) / base_c if base_c > 0 else float("nan")
    out["progress_change"] = (p - base_p) / base_p if base_p > 0 else float("nan")
    out["meets_target"] = bool(out["collision_cut"] >= COLLISION_CUT and out["progress_change"] >= -PROGRESS_LOSS)
    return out


def main(argv=None) -> int:
    from coopdrive.eval_cli import format_table

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rows", default="omniv2x", help="ego presets or TOML paths, the reference first (comma-separated)")
    ap.add_argument("--scenario", default="intersection-occluded")
    ap.add_argument("--rsu", default="risk", help="RSU preset of every row (default risk)")
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=5000, help="first seed (default 5000: held out from RL's 100000+)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="scenario override (repeatable)")
    ap.add_argument("--workers", type=int, default=2, help="rows run in parallel (default 2)")
    ap.add_argument("--out", default=None, help="append each finished row to this JSON-lines file")
    ap.add_argument("--quick", action="store_true", help="2 episodes of at most 8 steps per row")
    ap.add_argument("--json", action="store_true", help="end with one JSON object")
    args = ap.parse_args(argv)
    episodes, max_steps = (2, 8) if args.quick else (args.episodes, None)
    egos = [e for e in args.rows.split(",") if e]
    if args.quick and len(egos) == 1:
        egos.append("omniv2x-no-v2x")
    jobs = [(args.scenario, ego, args.rsu, episodes, args.seed, max_steps, tuple(args.overrides)) for ego in egos]
    with ProcessPoolExecutor(max_workers=max(1, min(args.workers, len(jobs)))) as pool:
        rows = []
        for r in pool.map(_row, jobs):
            rows.append(r)
            if args.out:
                with open(args.out, "a") as f:
                    f.write(json.dumps(r, default=float) + "\n")
    print(f"{args.scenario}, RSU {args.rsu}: {episodes} episodes per row, seeds {args.seed}..{args.seed + episodes - 1}")
    print(format_table(rows))
    paired = [compare(rows[0], r) for r in rows[1:]]
    for p in paired:
        c, f, d = p["collision"], p["at_fault"], p["progress_m"]
        print(f"{p['b']} against {p['a']}: collisions cut by {100 * p['collision_cut']:.0f} % "
              f"(crashed only with {p['a']}: {c['only_a']}, only with {p['b']}: {c['only_b']}, McNemar p = "
              f"{c['p_value']:.3g}; at fault p = {f['p_value']:.3g}); progress {100 * p['progress_change']:+.1f} % "
              f"(paired {d['mean']:+.1f} m [{d['low']:+.1f}, {d['high']:+.1f}]); target (cut >= "
              f"{100 * COLLISION_CUT:.0f} %, progress >= -{100 * PROGRESS_LOSS:.0f} %): "
              f"{'met' if p['meets_target'] else 'NOT met'}")
    if args.json:
        keep = ("ego", "rsu", "episodes", "seeds", "collision", "at_fault", "arrived", "route_completion", "progress_m",
                "jerk", "min_ttc_s", "wall_s")
        print(json.dumps({"command": "benchmarks/rl_report.py", "quick": args.quick, "scenario": args.scenario,
                          "rows": [{k: r[k] for k in keep} for r in rows], "paired": paired}, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
