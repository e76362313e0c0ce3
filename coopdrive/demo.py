"""``coopdrive demo``: the main job, end to end in a few minutes.

An ego that sees the world through its camera and the V2X objects it receives
(``idm-v2x``) drives the occluded intersection while the RSU runs different
communication policies and byte budgets; the privileged expert (which sees through
buildings) is the reference. It prints one table, writes a bar chart and a GIF of one
episode with the risk-ranked SDSMs, and a JSON summary. The trained OmniV2X planner
takes the ego's seat once the training recipe exists.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from coopdrive.cli_args import integer

SCENARIO = "intersection-occluded"
# (label, ego preset, RSU preset, scenario overrides): each row of the demo's table.
ROWS = (
    ("no V2X", "idm-v2x", "rsu-none", ()),
    ("risk, 1408 B/s", "idm-v2x", "rsu-risk", ("channel.default.budget_bytes_per_s=1408",)),
    ("all, 1408 B/s", "idm-v2x", "rsu-all", ("channel.default.budget_bytes_per_s=1408",)),
    ("all, 300 B/s", "idm-v2x", "rsu-all", ("channel.default.budget_bytes_per_s=300",
                                            "channel.default.burst_bytes=300")),
    ("expert (privileged)", "expert", "rsu-none", ()),
)


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="the main job: V2X vs no V2X at the occluded intersection, table + plot + GIF",
        description="Run the ego with camera + V2X through the occluded intersection under several RSU "
        "policies and byte budgets (and the privileged expert as reference); print the table, write "
        "demo.png, demo.gif and demo.json into --out.")
    p.add_argument("--episodes", type=integer(1), default=20, help="episodes per row (default 20)")
    p.add_argument("--seed", type=integer(0), default=0, help="first episode seed (default 0)")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override applied to every row (repeatable)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="end with one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from coopdrive.eval import evaluate
    from coopdrive.eval_cli import format_table

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for label, ego, rsu, overrides in ROWS:
        gif = str(out / "demo.gif") if rsu == "rsu-risk" else None
        summary = evaluate(SCENARIO, ego, rsu, args.episodes, args.seed, overrides=(*overrides, *args.overrides),
                           render=gif, progress=not args.no_progress)
        summary["label"] = label
        rows.append(summary)
    print(format_table([{**r, "rsu": r["label"]} for r in rows]))  # the label names policy and budget
    plot = out / "demo.png"
    _plot(rows, plot)
    report = {"command": "demo", "scenario": SCENARIO, "episodes": args.episodes, "seed": args.seed, "plot": str(plot),
              "gif": str(out / "demo.gif"),
              "rows": [{k: v for k, v in r.items() if k != "records"} for r in rows]}
    _write_atomic(out / "demo.json", json.dumps(report, indent=1, default=float))
    print(f"wrote {plot}, {out / 'demo.gif'} and {out / 'demo.json'}")
    if args.json:
        print(json.dumps(report, default=float))
    return 0


def _plot(rows: list[dict], path: Path) -> None:
    """Collision rate and route completion per row, with their 95 % intervals."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [r["label"] for r in rows]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, value, title in ((axes[0], "collision", "rate", "collision rate"),
                                  (axes[1], "route_completion", "mean", "route completion")):
        mean = [r[key][value] for r in rows]
        low = [max(r[key][value] - r[key]["low"], 0.0) for r in rows]
        high = [max(r[key]["high"] - r[key][value], 0.0) for r in rows]
        ax.barh(labels, mean, xerr=[low, high], color="#4a78b5", capsize=3)
        ax.set_xlim(0, 1)
        ax.set_title(f"{title} (95 % CI)")
        ax.invert_yaxis()
    axes[1].set_yticklabels([])
    fig.suptitle(f"{SCENARIO}: camera + V2X ego under RSU policies and budgets")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _write_atomic(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)
