"""``coopdrive eval``: closed-loop episodes of ego and RSU policies, summarised in a table.

    coopdrive eval --scenario intersection-occluded --ego expert --rsu risk --episodes 200 --seed 0
    coopdrive eval --ego idm-camera,idm-v2x --rsu none,risk,all --episodes 50   # one row per pair
    coopdrive eval --episodes 1 --render episode.gif                            # draw episode 0
    coopdrive eval --log logs/S --split test --ego constant-velocity,expert     # open loop on a log
    coopdrive eval --log logs/S --ego checkpoint --checkpoint runs/x/planner --sample-seeds 3

Several comma-separated ``--ego`` and ``--rsu`` presets give one row per pair, all on
the same seeds. ``--json`` ends the output with one JSON object (the summaries, with
per-episode records unless ``--no-records``).

With ``--log DIR`` the command scores planners open loop on logged rows instead
(:mod:`coopdrive.eval_open_loop`): ``--ego`` then names open-loop planners
(``constant-velocity``, ``expert`` / ``log``, ``checkpoint`` with ``--checkpoint``, and
``checkpoint-no-v2x``: the same weights with the V2X objects left out).
"""

from __future__ import annotations

import argparse
import json
import math

from coopdrive.cli_args import AGENT_HELP, SCENARIO_HELP, ArgumentValueError, expected, integer, scenario

COLUMNS = ("ego", "rsu", "collision %", "at-fault %", "arrived %", "route compl.", "progress m", "jerk", "a_lat",
           "min TTC s", "B/s per RSU (JSON)", "hidden delivered %", "info age s")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval", help="closed-loop evaluation of ego and RSU policies on a scenario",
        description="Run seeded closed-loop episodes (seeds SEED .. SEED+N-1) and print collision, "
        "route completion, progress, comfort and RSU bytes/s with 95 % intervals: Wilson score for "
        "shares, seeded bootstrap percentile for means (both stay inside the metric's range).")
    p.add_argument("--scenario", type=scenario, default="intersection-occluded", help=SCENARIO_HELP)
    p.add_argument("--ego", type=egos, default="expert",
                   help=f"ego {AGENT_HELP}; comma-separated for several rows (default expert). With --log: "
                   "open-loop planners constant-velocity, expert (= log), checkpoint, checkpoint-no-v2x (the same "
                   "weights without the V2X objects)")
    p.add_argument("--rsu", type=agents, default="none",
                   help=f"RSU {AGENT_HELP}; comma-separated for several rows (default none)")
    p.add_argument("--episodes", type=integer(1), default=20, help="episodes per row (default 20)")
    p.add_argument("--seed", type=integer(0), default=0, help="first episode seed (default 0)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override, e.g. world.duration_s=30 (repeatable)")
    p.add_argument("--ego-set", dest="ego_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="ego preset override, e.g. params.time_gap_s=2 (repeatable)")
    p.add_argument("--max-steps", type=integer(1), default=None, help="cut episodes after this many 0.5 s steps")
    p.add_argument("--render", metavar="OUT.gif", help="write a GIF of one episode of the first row")
    p.add_argument("--render-episode", type=integer(0), default=0,
                   help="which episode (index, 0..episodes-1) to draw")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-records", action="store_true", help="leave per-episode records out of --json")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    g = p.add_argument_group("open loop (--log)")
    g.add_argument("--log", metavar="DIR", help="score planners open loop on this log folder instead of driving")
    g.add_argument("--split", choices=("train", "val", "test", "all"), default="test",
                   help="the log's episode split (default test)")
    g.add_argument("--checkpoint", metavar="PATH", help="OmniV2X checkpoint folder of --ego checkpoint")
    g.add_argument("--sample-seeds", type=integer(1), default=1, metavar="K",
                   help="sampling seeds 0..K-1 of a stochastic planner: mean and std over them (default 1)")
    g.add_argument("--sample-steps", type=integer(1), default=20, help="Euler steps of a flow checkpoint (default 20)")
    g.add_argument("--batch-size", type=integer(1), default=32, help="rows per planner call (default 32)")
    g.add_argument("--device", default="cpu", help="torch device of a checkpoint planner (default cpu)")
    from coopdrive.data.cli import add_dataset_arguments

    add_dataset_arguments(p)
    p.set_defaults(func=run)


def agents(text: str) -> list[str]:
    """An argparse ``type``: comma-separated agent presets, each by name, short name
    (``risk`` for ``rsu-risk``) or TOML path; returns their one names (``rsu-risk``)."""
    from coopdrive.config import ConfigError
    from coopdrive.policies.registry import agent_preset  # imports the policies: only for eval

    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise argparse.ArgumentTypeError(expected(text, "one or more agent presets, comma-separated"))
    try:
        return [agent_preset(item) for item in items]
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


OPEN_LOOP_ONLY = ("log", "checkpoint", "checkpoint-no-v2x")  # open-loop planners (with --log) that are no agent preset


def egos(text: str) -> list[str]:
    """An argparse ``type``: :func:`agents`, where the open-loop planners that are no
    agent preset (``log``, ``checkpoint``) also pass; :func:`run` checks them against
    the mode."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        return agents(text)  # its error names the empty list
    it = iter(agents(",".join(i for i in items if i not in OPEN_LOOP_ONLY))
              if any(i not in OPEN_LOOP_ONLY for i in items) else [])
    return [i if i in OPEN_LOOP_ONLY else next(it) for i in items]


def run(args: argparse.Namespace) -> int:
    if args.log is not None:
        from coopdrive.eval_open_loop import run_open_loop

        return run_open_loop(args)
    open_loop_only = [e for e in args.ego if e in OPEN_LOOP_ONLY]
    if open_loop_only:
        raise ArgumentValueError("--ego", f"{open_loop_only[0]!r} is an open-loop planner: it needs --log DIR")
    from coopdrive.eval import evaluate

    if args.render_episode >= args.episodes:
        raise ArgumentValueError("--render-episode", f"got {args.render_episode}, expected 0..{args.episodes - 1} "
                                 f"(--episodes {args.episodes})")
    rows = []
    for k, (ego, rsu) in enumerate((e, r) for e in args.ego for r in args.rsu):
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
        print(json.dumps({"command": "eval", "scenario": args.scenario, "rows": rows}, default=float))
    return 0


def interval_text(x: dict, scale: float = 1.0, digits: int = 2) -> str:
    """``value [low, high]`` of a summary entry (a rate or a mean), times ``scale``; ``-``
    where the value is NaN (a share with nothing to divide)."""
    v = x["rate"] if "rate" in x else x["mean"]
    if math.isnan(v):
        return "-"
    return f"{scale * v:.{digits}f} [{scale * x['low']:.{digits}f}, {scale * x['high']:.{digits}f}]"


def format_table(rows: list[dict]) -> str:
    """A plain-text table, one line per (ego, rsu) summary, with the conventions below it."""
    from coopdrive.eval import CONVENTIONS

    body = []
    for r in rows:
        bps = " ".join(f"{n}:{v['mean']:.0f} ({r['json_bytes_per_s'][n]['mean']:.0f})"
                       for n, v in r["bytes_per_s"].items()) or "-"
        share, age = r["delivered_share"], r["info_age_s"]
        rates = [interval_text(r[k], 100, 1) for k in ("collision", "at_fault", "arrived")]
        body.append((r["ego"], r["rsu"], *rates, interval_text(r["route_completion"]),
                     interval_text(r["progress_m"], digits=1), interval_text(r["jerk"]),
                     interval_text(r["lateral_accel"]), interval_text(r["min_ttc_s"]), bps,
                     f"{interval_text(share, 100, 0)} of {share['of']}", interval_text(age)))
    widths = [max(len(c), *(len(b[i]) for b in body)) for i, c in enumerate(COLUMNS)]
    line = lambda cells: "  ".join(f"{c:<{w}}" for c, w in zip(cells, widths))  # noqa: E731
    first = rows[0]
    seeds = f"seeds {first['seeds']['first']}..{first['seeds']['first'] + first['seeds']['count'] - 1}"
    out = [f"{first['scenario']}: {first['episodes']} episodes per row, {seeds}"
           + (f", --set {' '.join(first['overrides'])}" if first["overrides"] else ""),
           f"value [low, high]: 95 % interval, Wilson score for rates (%), percentile bootstrap for means",
           line(COLUMNS), line(["-" * w for w in widths]), *(line(b) for b in body), ""]
    out += [f"  {k}: {v}" for k, v in CONVENTIONS.items()]
    return "\n".join(out)
