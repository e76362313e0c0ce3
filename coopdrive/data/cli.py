"""``coopdrive collect`` and ``coopdrive logs info|verify``.

Registered by the top-level CLI through :func:`add_commands`. Every command returns
an exit code: 0 success, 1 a check failed (``logs verify`` found a corrupt shard),
2 bad input (one ``error: ...`` line on stderr), 130 interrupted. With ``--json`` the
last line of stdout is one JSON object with the figures printed above it.
"""

from __future__ import annotations

import argparse
import json
import sys

from coopdrive.cli_args import AGENT_HELP, SCENARIO_HELP, integer, number


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``collect`` and ``logs`` (``info``, ``verify``)."""
    p = subparsers.add_parser(
        "collect", help="collect closed-loop episodes into a Parquet log",
        description="Run closed-loop episodes in worker processes and write Parquet shards plus "
        "manifest.json into --out. Seeds follow from --seed, so the same command gives the same log. "
        "Rerunning the same command resumes (skips finished episodes; a kill loses at most the shards "
        "in flight); --overwrite starts over.")
    # Names are not checked here: a registered episode source (coopdrive.data.sources)
    # decides what it accepts; the simulator's accepts the scenario and agent presets.
    p.add_argument("--scenario", required=True, help=SCENARIO_HELP)
    p.add_argument("--ego", default="expert", help=f"ego {AGENT_HELP} (default expert)")
    p.add_argument("--rsu", default="none", help=f"RSU {AGENT_HELP} (default none: no V2X objects in the rows)")
    p.add_argument("--episodes", type=integer(1), required=True, help="number of episodes (0 .. N-1)")
    p.add_argument("--workers", type=integer(1), default=1, help="worker processes (default: 1)")
    p.add_argument("--out", required=True, help="log folder (created if missing)")
    p.add_argument("--seed", type=integer(0), default=0,
                   help="collection seed; episode seeds derive from it (default: 0)")
    # The default lives in coopdrive.data.collect; importing it here would load pyarrow
    # for every command's --help.
    p.add_argument("--shard-episodes", type=integer(1), default=None,
                   help="episodes per shard (default: the collector's, a few MB per shard)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", dest="overwrite", action="store_false",
                      help="continue a log in --out, skipping finished episodes (the default)")
    mode.add_argument("--overwrite", dest="overwrite", action="store_true",
                      help="delete the log in --out (manifest, shards, feature caches) and start over")
    p.add_argument("--verify", action="store_true",
                   help="on resume, check every listed shard's sha256 too (always: present, right size); "
                        "shards that fail are collected again")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="end with one JSON object of the figures")
    p.set_defaults(func=_collect, overwrite=False)

    logs = subparsers.add_parser("logs", help="inspect and check Parquet logs",
                                 description="Inspect (info) or check (verify) a log folder written by collect.")
    sub = logs.add_subparsers(dest="logs_command", metavar="{info,verify}", required=True)
    info = sub.add_parser("info", help="counts, size, per-scenario breakdown and a sample row",
                          description="Print episode and sample counts, size on disk, the per-scenario "
                          "breakdown, feature caches and one sample row of a log.")
    info.add_argument("dir", help="log folder")
    info.add_argument("--json", action="store_true", help="end with one JSON object of the figures")
    info.set_defaults(func=_info)
    verify = sub.add_parser("verify", help="check every shard's size and sha256 against the manifest",
                            description="Check every shard listed in manifest.json: present, size and "
                            "sha256 as recorded, readable as Parquet with the expected rows and columns. "
                            "Exit 1 if any shard is corrupt.")
    verify.add_argument("dir", help="log folder")
    verify.add_argument("--quick", action="store_true", help="size and sha256 only (do not parse)")
    verify.add_argument("--json", action="store_true", help="end with one JSON object of the result")
    verify.set_defaults(func=_verify)


def add_dataset_arguments(parser: argparse.ArgumentParser) -> None:
    """The LogDataset options as flags, for commands that read logs (train, eval, sweep).

    :func:`dataset_kwargs` turns the parsed flags into ``LogDataset`` keyword arguments.
    """
    g = parser.add_argument_group("log reading")
    g.add_argument("--fraction", type=number(0, 1, low_open=True), default=1.0,
                   help="seeded share of the split's episodes, e.g. 0.01 or 0.1 (default: 1)")
    g.add_argument("--split-seed", type=integer(0), default=0, help="seed of the episode split and fractions")
    g.add_argument("--skip-corrupt", action="store_true",
                   help="leave shards that fail their sha256 check out (counted) instead of stopping")
    g.add_argument("--budget", type=number(0, low_open=True), metavar="B_PER_S",
                   help="replay V2X with this byte budget per RSU")
    g.add_argument("--latency", type=number(0), metavar="S", help="replay V2X with this latency")
    g.add_argument("--object-dropout", type=number(0, 1, high_open=True), default=0.0,
                   help="replay: drop each track with this probability")
    g.add_argument("--detection-noise", type=number(0), default=0.0, metavar="M",
                   help="replay: extra 1-sigma position noise per track axis")
    g.add_argument("--localisation-noise", type=number(0), nargs=2, metavar=("M", "RAD"),
                   help="replace the GNSS pose by the truth plus this 1-sigma noise")
    g.add_argument("--replay-seed", type=integer(0), default=0, help="seed of the replay draws")


def dataset_kwargs(args: argparse.Namespace) -> dict:
    """LogDataset keyword arguments from flags added by :func:`add_dataset_arguments`."""
    return {"fraction": args.fraction, "split_seed": args.split_seed, "skip_corrupt": args.skip_corrupt,
            "budget_bytes_per_s": args.budget, "latency_s": args.latency, "object_dropout": args.object_dropout,
            "detection_noise_m": args.detection_noise,
            "localisation_noise": None if args.localisation_noise is None else tuple(args.localisation_noise),
            "seed": args.replay_seed}


def _agent_names(args: argparse.Namespace) -> tuple[str, str]:
    """``--ego`` and ``--rsu`` by their presets' one names (``risk`` -> ``rsu-risk``), so a
    log records the same name whichever the user typed.

    A name no preset knows is an error naming its flag when the scenario is one of the
    simulator's (its episode source reads agent presets); for any other scenario it
    goes to the registered source as given.
    """
    from coopdrive.cli_args import ArgumentValueError
    from coopdrive.config import ConfigError, preset_names
    from coopdrive.policies.registry import agent_preset

    simulated = args.scenario in preset_names("envs") or args.scenario.endswith(".toml")
    names = []
    for flag, name in (("--ego", args.ego), ("--rsu", args.rsu)):
        try:
            names.append(agent_preset(name))
        except ConfigError as e:
            if simulated:
                raise ArgumentValueError(flag, str(e)) from None
            names.append(name)
    return names[0], names[1]


def _collect(args: argparse.Namespace) -> int:
    from coopdrive.data.collect import collect_agents
    from coopdrive.data.sources import SourceNotFound

    try:
        args.ego, args.rsu = _agent_names(args)
        result = collect_agents(args.out, args.scenario, args.ego, args.rsu, args.episodes, args.seed, args.workers,
                                shard_episodes=args.shard_episodes, overwrite=args.overwrite,
                                progress=not args.no_progress, verify=args.verify)
    except KeyboardInterrupt:
        print(f"interrupted; rerun the same command to resume into {args.out}", file=sys.stderr)
        return 130
    except SourceNotFound as e:
        return _fail(f"--scenario: {e}")
    except (ValueError, OSError) as e:
        return _fail(str(e).splitlines()[0] if str(e) else type(e).__name__)
    for file, reason in result.shards_redone:
        print(f"collected again: {file} ({reason})")
    print(f"collected {result.episodes_run} episodes ({result.episodes_skipped} already in the log), "
          f"{result.rows_written} samples in {result.shards_written} shards, {result.samples_per_s:.1f} samples/s, "
          f"writer {100 * result.writer_share:.1f} % of worker time")
    print(f"log {args.out}: {result.episodes_total} episodes")
    if args.json:
        print(json.dumps({"command": "collect", **result.as_dict()}))
    return 0


def _info(args: argparse.Namespace) -> int:
    from coopdrive.data.info import format_info, log_info

    try:
        info = log_info(args.dir)
    except (ValueError, OSError) as e:
        return _fail(str(e))
    print(format_info(info))
    if args.json:
        # The per-scenario breakdown is the table: one row per scenario (docs/cli.md).
        rows = [{"scenario": name, **figures} for name, figures in info["scenarios"].items()]
        print(json.dumps({"command": "logs info", **{k: v for k, v in info.items() if k != "scenarios"},
                          "rows": rows}))
    return 0


def _verify(args: argparse.Namespace) -> int:
    from coopdrive.data.verify import verify_log

    try:
        report = verify_log(args.dir, deep=not args.quick)
    except (ValueError, OSError) as e:
        return _fail(str(e))
    for file, reason in report.corrupt:
        print(f"CORRUPT {file}: {reason}")
    for file in report.unlisted:
        print(f"unlisted {file}: not in the manifest (left by an interrupted run; the next collect rewrites it)")
    state = "ok" if report.passed else f"{len(report.corrupt)} corrupt"
    print(f"verified {report.checked} shards in {args.dir}: {state}")
    if args.json:
        # One row per shard line printed above (corrupt, then unlisted), as in docs/cli.md.
        figures = {k: v for k, v in report.as_dict().items() if k not in ("corrupt", "unlisted")}
        rows = [{"file": f, "state": "corrupt", "reason": r} for f, r in report.corrupt]
        rows += [{"file": f, "state": "unlisted", "reason": "not in the manifest"} for f in report.unlisted]
        print(json.dumps({"command": "logs verify", **figures, "rows": rows}))
    return 0 if report.passed else 1
