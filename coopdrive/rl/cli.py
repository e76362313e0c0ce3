"""``coopdrive rl``: PPO fine-tuning of the OmniV2X ego planner in closed loop (TorchRL).

    coopdrive rl --init runs/finetune --scenario intersection-occluded --rsu risk \\
        --steps 40000 --out runs/rl
    coopdrive rl --preset ppo-rsu --scenario intersection-occluded --steps 20000 --out runs/rsu

The preset (``--preset``, default ``reinflow``; ``dsrl`` steers the frozen planner's
noise instead; ``ppo-rsu`` trains the RSU's communication policy against a frozen ego)
holds the reward weights, the worlds and the PPO settings. Rerunning the
same command resumes the run in ``--out``.
"""

from __future__ import annotations

import argparse
import json
import sys

from coopdrive.cli_args import ArgumentValueError, add_resume_flags, integer, scenario


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "rl", help="PPO with TorchRL: fine-tune the OmniV2X planner, or learn what the RSU sends",
        description="Fine-tune an imitation-trained OmniV2X planner in closed loop with PPO: a TorchRL "
        "collector over N worlds, GAE, ClipPPOLoss and a critic on the pooled context. The preset "
        "'reinflow' makes the planner a stochastic chain of few noisy Euler steps with a learned noise "
        "scale and a KL anchor to the imitation planner; 'dsrl' trains a Gaussian policy over the frozen "
        "planner's starting noise; 'ppo-rsu' trains the RSU's choice of tracks against a frozen ego. Writes "
        "OUT/planner and OUT/ego.toml (an ego preset for coopdrive eval), or OUT/rsu-learned.toml, with "
        "metrics.csv, tb/, curves.png and state/; rerunning the same command resumes.")
    p.add_argument("--init", metavar="RUN", help="the imitation run (or planner folder) the ego starts from "
                   "(default: the shipped planner; not with --preset ppo-rsu)")
    p.add_argument("--scenario", type=scenario, default="intersection-occluded",
                   help="scenario preset or TOML path (default intersection-occluded)")
    p.add_argument("--rsu", help="RSU policy preset the worlds' RSUs follow while the ego learns (default risk; "
                   "not with --preset ppo-rsu, where the RSU is the learner)")
    p.add_argument("--steps", type=integer(1), required=True,
                   help="env steps to train for, over all worlds (rounded up to whole iterations)")
    p.add_argument("--out", required=True, help="run folder (planner/, ego.toml, metrics.csv, tb/, state/, rl.json)")
    p.add_argument("--preset", default="reinflow", help="RL preset: reinflow, dsrl, ppo-rsu (agents/*.toml "
                   "with role = 'rl') or a TOML path (default reinflow)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="preset override, e.g. ppo.clip_epsilon=0.02 or env.num_envs=4 (repeatable)")
    p.add_argument("--env-set", dest="env_overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="scenario override, applied after the preset's rewards (repeatable)")
    add_resume_flags(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="end with one JSON object of the run's summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from coopdrive.config import ConfigError
    from coopdrive.policies.registry import agent_preset
    from coopdrive.rl.config import load_rl_preset
    from coopdrive.rl.ppo import RLRunSpec, planner_folder, train_rl

    try:
        preset = load_rl_preset(args.preset, args.overrides)
    except ConfigError as e:
        raise ArgumentValueError("--preset", str(e).splitlines()[0]) from None
    if preset.learns_rsu:
        for flag, value in (("--rsu", args.rsu), ("--init", args.init)):
            if value is not None:
                raise ArgumentValueError(flag, f"preset {args.preset!r} trains the RSU against the frozen "
                                               f"{preset.ego!r} ego: {flag} does not apply")
        rsu, init = "", ""
    else:
        try:
            rsu = agent_preset(args.rsu or "risk")
        except ConfigError as e:
            raise ArgumentValueError("--rsu", str(e).splitlines()[0]) from None
        init = str(planner_folder(args.init))
    spec = RLRunSpec(scenario=args.scenario, rsu=rsu, frames=args.steps, init=init,
                     overrides=tuple(args.env_overrides))
    say = (lambda text: print(text, file=sys.stderr)) if args.json else print
    try:
        summary = train_rl(preset, spec, args.out, resume=args.resume, progress=not args.no_progress, say=say)
    except KeyboardInterrupt:
        print(f"interrupted; rerun the same command to resume into {args.out}", file=sys.stderr)
        return 130
    rate = summary["collisions"] / summary["episodes"] if summary["episodes"] else float("nan")
    made = (f"ego preset: {summary['ego_preset']}" if "ego_preset" in summary
            else f"RSU preset: {summary['rsu_preset']}")
    say(f"{summary['iterations']} iterations, {summary['frames']} frames, {summary['episodes']} episodes "
        f"({rate:.1%} with a collision); {made}")
    if args.json:
        print(json.dumps({"command": "rl", **summary}))
    return 0
