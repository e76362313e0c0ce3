"""``coopdrive train``: collect a recipe's logs if missing, train the OmniV2X planner, DAgger."""

from __future__ import annotations

import argparse
import json
import sys

from coopdrive.cli_args import ArgumentValueError, add_resume_flags, integer, number

RECIPES_HELP = "a training recipe: pretrain, finetune, scratch (agents/*.toml with role = 'train') or a TOML path"


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train", help="train the OmniV2X planner by imitation from expert logs (collected when missing)",
        description="Run a training recipe: collect the expert logs it names that are not there yet "
        "(resumable), precompute the frozen backbone's features, train OmniV2X with AdamW, warm-up + "
        "cosine, clipping and EMA, validate on the val split, and optionally run DAgger rounds. "
        "The planner lands in OUT/planner; rerunning the same command resumes bit-exactly.")
    p.add_argument("--recipe", required=True, help=RECIPES_HELP)
    p.add_argument("--out", required=True, help="run folder (planner/, state/, metrics.csv, run.json)")
    p.add_argument("--init", metavar="RUN", help="start from this run's (or planner folder's) weights (finetune)")
    p.add_argument("--logs", default="logs", help="folder holding the recipe's logs (default: logs)")
    p.add_argument("--workers", type=integer(1), default=1, help="collection worker processes (default 1)")
    p.add_argument("--fraction", type=number(0, 1, low_open=True), help="share of the training split's episodes")
    p.add_argument("--steps", type=integer(1), help="training steps (default: the recipe's)")
    p.add_argument("--dagger-rounds", type=integer(0), help="DAgger rounds after training (default: the recipe's)")
    p.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda or cuda:N")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="recipe override, e.g. optim.lr=5e-4 or data.0.episodes=50 (repeatable)")
    add_resume_flags(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help="end with one JSON object of the run's summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from coopdrive.config import ConfigError
    from coopdrive.recipes import load_recipe
    from coopdrive.training import train_recipe

    try:
        recipe = load_recipe(args.recipe, args.overrides)
    except ConfigError as e:
        raise ArgumentValueError("--recipe", str(e).splitlines()[0]) from None
    changes = {}
    if args.fraction is not None:
        changes["fraction"] = args.fraction
    if args.steps is not None:
        changes["optim"] = {"steps": args.steps}
    if args.dagger_rounds is not None:
        changes["dagger"] = {"rounds": args.dagger_rounds}
    recipe = recipe.with_changes(**changes)
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    try:
        summary = train_recipe(recipe, args.out, init=args.init, logs_root=args.logs, workers=args.workers,
                               device=args.device, resume=args.resume, progress=not args.no_progress, say=say)
    except KeyboardInterrupt:
        print(f"interrupted; rerun the same command to resume into {args.out}", file=sys.stderr)
        return 130
    t = summary["train"]
    print(f"trained {t['steps']} steps on {t['samples']} samples; planner: {args.out}/planner")
    for name, value in sorted(t["metrics"].items()):
        print(f"  {name} {value:.4g}")
    for r in summary.get("dagger", []):
        if "collision" in r:
            print(f"  DAgger round {r['round']}: {r['collision']:.1%} collisions, "
                  f"route completion {r['route_completion']:.3f} ({r['episodes']} episodes)")
    if args.json:
        rows = [{"round": r["round"], **{k: v for k, v in r.items() if k not in ("round", "train")}}
                for r in summary.get("dagger", [])]
        print(json.dumps({"command": "train", **summary, "rows": rows}))
    return 0
