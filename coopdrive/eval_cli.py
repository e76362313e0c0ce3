"""``coopdrive eval``: closed-loop episodes of ego and RSU policies, summarised in a table.

    coopdrive eval --scenario intersection-occluded --ego expert --rsu risk --episodes 200 --seed 0
    coopdrive eval --ego idm-camera,idm-v2x --rsu none,risk,all --episodes 50   # one row per pair
    coopdrive eval --episodes 1 --render episode.gif                            # draw episode 0

Several comma-separated ``--ego`` and ``--rsu`` presets give one row per pair, all on
the same seeds. ``--json`` ends the output with one JSON object (the summaries, with
per-episode records unless ``--no-records``).
"""

from __future__ import annotations

import argparse
import json

from coopdrive.eval import CONVENTIONS, evaluate

COLUMNS = ("ego", "rsu", "collision %", "at-fault %", "arrived %", "route compl.", "progress m", "jerk", "a_lat",
           "min TTC s", "B/s per RSU")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval", help="closed-loop evaluation of ego and RSU policies on a scenario",
        description="Run seeded closed-loop episodes (seeds SEED .. SEED+N-1) and print collision, "
        "route completion, progress, comfort and RSU bytes/s with 95 % intervals (Wilson for rates, "
        "Student-t for means).")
    p.add_argument("--scenario", default="intersection-occluded", help="scenario preset name or TOML path")
    p.add_argument("--ego", default="expert", help="ego preset(s), comma-separated (e.g. expert,idm-camera)")
    p.add_argument("--rsu", default="none", help="RSU preset(s), comma-separated (none, all, risk, rsu-aoi, ...)")
    p.add_argument("--episodes", type=int, default=20, help="episodes per row (default 20)")
    p.add_argument("--seed", type=int, default=0, help="first episode seed (default 0)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override, e.g. world.duration_s=30 (repeatable)")
    p.add_argument("--ego-set", dest="ego_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="ego preset override, e.g. params.time_gap_s=2 (repeatable)")
    p.add_argument("--max-steps", type=int, default=None, help="cut episodes after this many 0.5 s steps")
    p.add_argument("--render", metavar="OUT.gif", help="write a GIF of one episode of the first row")
    p.add_argument("--render-episode", type=int, default=0, help="which episode (index) to draw")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-records", action="store_true", help="leave per-episode records out of --json")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    p.set_defaults(func=run)


def _split(text: str) -> list[str]:
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ValueError(f"no preset in {text!r}")
    return items


def run(args: argparse.Namespace) -> int:
    rows = []
    for k, (ego, rsu) in enumerate((e, r) for e in _split(args.ego) for r in _split(args.rsu)):
        rows.append(evaluate(args.scenario, ego, rsu, args.episodes, args.seed, overrides=args.overrides,
                             ego_overrides=args.ego_overrides, render=args.render if k == 0 else None,
                             render_episode=args.render_episode, progress=not args.no_progress,
                             max_steps=args.max_steps))
    print(format_table(rows))
    if args.render:
        print(f"episode {args.seed + args.render_episode} drawn to {args.render}")
    if args.json:
        if args.no_records:
            rows = [{k: v for k, v in r.items() if k != "records"} for r in rows]
        print(json.dumps({"scenario": args.scenario, "rows": rows}, default=float))
    return 0


def _rate(x: dict) -> str:
    return f"{100 * x['rate']:.1f} [{100 * x['low']:.1f}, {100 * x['high']:.1f}]"


def _mean(x: dict, digits: int = 2) -> str:
    return f"{x['mean']:.{digits}f} [{x['low']:.{digits}f}, {x['high']:.{digits}f}]"


def format_table(rows: list[dict]) -> str:
    """A plain-text table, one line per (ego, rsu) summary, with the conventions below it."""
    body = []
    for r in rows:
        bps = " ".join(f"{n}:{v['mean']:.0f}" for n, v in r["bytes_per_s"].items()) or "-"
        body.append((r["ego"], r["rsu"], _rate(r["collision"]), _rate(r["at_fault"]), _rate(r["arrived"]),
                     _mean(r["route_completion"]), _mean(r["progress_m"], 1), _mean(r["jerk"]),
                     _mean(r["lateral_accel"]), _mean(r["min_ttc_s"]), bps))
    widths = [max(len(c), *(len(b[i]) for b in body)) for i, c in enumerate(COLUMNS)]
    line = lambda cells: "  ".join(f"{c:<{w}}" for c, w in zip(cells, widths))  # noqa: E731
    first = rows[0]
    seeds = f"seeds {first['seeds']['first']}..{first['seeds']['first'] + first['seeds']['count'] - 1}"
    out = [f"{first['scenario']}: {first['episodes']} episodes per row, {seeds}"
           + (f", --set {' '.join(first['overrides'])}" if first["overrides"] else ""),
           line(COLUMNS), line(["-" * w for w in widths]), *(line(b) for b in body), ""]
    out += [f"  {k}: {v}" for k, v in CONVENTIONS.items()]
    return "\n".join(out)
