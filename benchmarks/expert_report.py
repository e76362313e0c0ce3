"""The expert's closed-loop figures per V2X scenario, and the policy comparison table.

Part 1 (``expert``): the privileged expert over N seeded episodes (default 200, seeds
0..N-1) on each V2X scenario with the ``all`` RSU policy: collision % and route
completion with 95 % intervals (Wilson / Student-t), against the targets (collision
< 1 %, route completion > 90 %).

Part 2 (``compare``): on the occluded presets, expert / idm-camera / idm-v2x under the
none / risk / all RSU policies, plus constant velocity, all on the same seeds. The
claim to check: the camera-only IDM crashes visibly more often than the V2X one.

    python benchmarks/expert_report.py                 # both parts, 200 / 100 episodes
    python benchmarks/expert_report.py --quick         # 2 short episodes per row (< 1 min)
    python benchmarks/expert_report.py --part compare --compare-episodes 50 --out cmp.json

Every finished row is appended to ``--out`` (JSON lines) at once, so a long run that is
stopped keeps what it finished; ``--json`` ends the output with one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

from coopdrive.eval import evaluate  # noqa: E402
from coopdrive.eval_cli import format_table  # noqa: E402

V2X_SCENARIOS = ("intersection-occluded", "intersection-dense", "midblock-crossing", "multi-cav-intersection")
OCCLUDED = ("intersection-occluded", "midblock-crossing")
EGOS = ("expert", "idm-camera", "idm-v2x")
RSUS = ("none", "risk", "all")
TARGET_COLLISION = 0.01  # [1] the expert's collision rate must stay below this
TARGET_COMPLETION = 0.90  # [1] and its mean route completion above this


def _row(scenario, ego, rsu, n, seed, max_steps, out, overrides):
    t0 = time.perf_counter()
    r = evaluate(scenario, ego, rsu, n, seed, overrides=overrides, progress=True, max_steps=max_steps)
    r["wall_s"] = time.perf_counter() - t0
    if out:
        with open(out, "a") as f:
            f.write(json.dumps({k: v for k, v in r.items() if k != "records"}
                               | {"records": [{k: v for k, v in e.items() if k != "egos"} for e in r["records"]]},
                               default=float) + "\n")
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", choices=("expert", "compare", "both"), default="both")
    ap.add_argument("--episodes", type=int, default=200, help="expert episodes per scenario")
    ap.add_argument("--compare-episodes", type=int, default=100, help="episodes per comparison row")
    ap.add_argument("--seed", type=int, default=0, help="first seed")
    ap.add_argument("--scenarios", default=",".join(V2X_SCENARIOS), help="scenarios of part 1")
    ap.add_argument("--occluded", default=",".join(OCCLUDED), help="scenarios of part 2")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="scenario override (repeatable)")
    ap.add_argument("--out", default=None, help="append each finished row to this JSON-lines file")
    ap.add_argument("--quick", action="store_true", help="2 episodes of at most 8 steps per row")
    ap.add_argument("--json", action="store_true", help="end with one JSON object")
    args = ap.parse_args(argv)
    n_exp, n_cmp, max_steps = args.episodes, args.compare_episodes, None
    if args.quick:
        n_exp = n_cmp = 2
        max_steps = 8
    result = {"expert": [], "compare": {}}
    if args.part in ("expert", "both"):
        rows = [_row(s, "expert", "all", n_exp, args.seed, max_steps, args.out, args.overrides)
                for s in args.scenarios.split(",")]
        print("== expert (privileged), RSU policy 'all' ==")
        for r in rows:
            print(format_table([r]).split("\n  unit")[0])
            c, rc = r["collision"], r["route_completion"]
            ok = c["rate"] < TARGET_COLLISION and rc["mean"] > TARGET_COMPLETION
            print(f"  target collision < {100 * TARGET_COLLISION:g} %, route completion > {TARGET_COMPLETION:g}: "
                  f"{'met' if ok else 'NOT met'}\n")
            result["expert"].append({k: r[k] for k in ("scenario", "episodes", "seeds", "collision", "at_fault",
                                                        "arrived", "route_completion", "wall_s")})
    if args.part in ("compare", "both"):
        for s in args.occluded.split(","):
            rows = [_row(s, e, r, n_cmp, args.seed, max_steps, args.out, args.overrides) for e in EGOS for r in RSUS]
            rows.append(_row(s, "constant-velocity", "none", n_cmp, args.seed, max_steps, args.out, args.overrides))
            print(f"== comparison on {s} ==")
            print(format_table(rows))
            print()
            result["compare"][s] = [{k: r[k] for k in ("ego", "rsu", "episodes", "collision", "at_fault", "arrived",
                                                       "route_completion", "bytes_per_s")} for r in rows]
    if args.json:
        print(json.dumps(result, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
