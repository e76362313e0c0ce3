"""The expert's closed-loop figures per V2X scenario, and the policy comparison table.

Part 1 (``expert``): the privileged expert over N seeded episodes (default 200, seeds
0..N-1) on each V2X scenario: collision % and route completion with 95 % intervals
(Wilson / percentile bootstrap), against the targets (collision < 1 %, route completion > 90 %).
The expert reads only the ground truth, so by default its episodes run on the bare
world (coopdrive/expert_world.py: the same episodes as the environment, ~15x faster,
``--workers`` processes); ``--env`` runs them through the full environment instead.

Part 2 (``compare``): on the occluded presets, idm-camera (no RSU), idm-v2x under the risk
and all RSU policies, and for reference the expert and constant velocity, all on the
same seeds (``--rows`` picks others); each row is also compared with the first seed by
seed (which seeds crashed in one run only, and the exact McNemar p-value of that split). The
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
from coopdrive.stats import paired_flags  # noqa: E402
from coopdrive.eval_cli import format_table  # noqa: E402
from coopdrive.expert_world import evaluate_expert_world  # noqa: E402

V2X_SCENARIOS = ("intersection-occluded", "intersection-dense", "midblock-crossing", "multi-cav-intersection")
OCCLUDED = ("intersection-occluded", "midblock-crossing")
# (ego, RSU) rows of part 2, the headline first: only idm-v2x reads the SDSMs, so only it
# runs under several RSU policies (idm-v2x under "none" drives as idm-camera does)
COMPARE_ROWS = (("idm-camera", "none"), ("idm-v2x", "risk"), ("idm-v2x", "all"), ("expert", "all"),
                ("constant-velocity", "none"))
TARGET_COLLISION = 0.01  # [1] the expert's collision rate must stay below this
TARGET_COMPLETION = 0.90  # [1] and its mean route completion above this


def _row(scenario, ego, rsu, n, seed, max_steps, out, overrides, world_only=False, workers=1):
    t0 = time.perf_counter()
    if world_only:
        r = evaluate_expert_world(scenario, n, seed, overrides=overrides, workers=workers, max_steps=max_steps)
    else:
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
    ap.add_argument("--rows", default=",".join(f"{e}/{r}" for e, r in COMPARE_ROWS),
                    help="ego/rsu rows of part 2, comma-separated (default: %(default)s)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="scenario override (repeatable)")
    ap.add_argument("--out", default=None, help="append each finished row to this JSON-lines file")
    ap.add_argument("--env", action="store_true", help="part 1 through the full environment (slow)")
    ap.add_argument("--workers", type=int, default=2, help="processes for part 1 on the bare world (default 2)")
    ap.add_argument("--quick", action="store_true", help="2 episodes of at most 8 steps per row")
    ap.add_argument("--json", action="store_true", help="end with one JSON object")
    args = ap.parse_args(argv)
    n_exp, n_cmp, max_steps = args.episodes, args.compare_episodes, None
    if args.quick:
        n_exp = n_cmp = 2
        max_steps = 8
    result = {"expert": [], "compare": {}}
    if args.part in ("expert", "both"):
        rows = [_row(s, "expert", "all", n_exp, args.seed, max_steps, args.out, args.overrides,
                     world_only=not args.env, workers=args.workers) for s in args.scenarios.split(",")]
        print("== expert (privileged)" + ("" if args.env else ", on the bare world") + " ==")
        for r in rows:
            c, rc = r["collision"], r["route_completion"]
            f, a = r["at_fault"], r["arrived"]
            print(f"{r['scenario']}: {r['episodes']} episodes, collision {100 * c['rate']:.1f} % "
                  f"[{100 * c['low']:.1f}, {100 * c['high']:.1f}] (at fault {100 * f['rate']:.1f} %), "
                  f"route completion {rc['mean']:.3f} [{rc['low']:.3f}, {rc['high']:.3f}], "
                  f"arrived {100 * a['rate']:.1f} %, {r['wall_s']:.0f} s")
            ok = c["rate"] < TARGET_COLLISION and rc["mean"] > TARGET_COMPLETION
            print(f"  target collision < {100 * TARGET_COLLISION:g} %, route completion > {TARGET_COMPLETION:g}: "
                  f"{'met' if ok else 'NOT met'}\n")
            result["expert"].append({k: r[k] for k in ("scenario", "episodes", "seeds", "collision", "at_fault",
                                                        "arrived", "route_completion", "wall_s")})
    if args.part in ("compare", "both"):
        for s in args.occluded.split(","):
            pairs = [tuple(row.split("/", 1)) for row in args.rows.split(",")]
            if any(len(pair) != 2 for pair in pairs):
                ap.error(f"--rows {args.rows!r}: expected comma-separated ego/rsu pairs, e.g. idm-camera/none")
            rows = [_row(s, e, r, n_cmp, args.seed, max_steps, args.out, args.overrides) for e, r in pairs]
            print(f"== comparison on {s} ==")
            print(format_table(rows))
            # common random numbers: every row ran the same seeds, so compare seed by seed
            first, paired = rows[0], []
            for r in rows[1:]:
                pair = paired_flags(first["records"], r["records"])
                paired.append({"a": f"{first['ego']}/{first['rsu']}", "b": f"{r['ego']}/{r['rsu']}", **pair})
                print(f"paired on {pair['seeds']} seeds: {first['ego']}/{first['rsu']} alone crashed in "
                      f"{pair['only_a']}, {r['ego']}/{r['rsu']} alone in {pair['only_b']} "
                      f"(exact McNemar p = {pair['p_value']:.3g})")
            print()
            result["compare"][s] = {
                "rows": [{k: r[k] for k in ("ego", "rsu", "episodes", "collision", "at_fault", "arrived",
                                            "route_completion", "bytes_per_s")} for r in rows],
                "paired": paired}
    if args.json:
        print(json.dumps(result, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
