"""The ``coopdrive`` command line.

Each command family lives beside the code it drives and registers itself through an
``add_commands(subparsers)`` function listed in :data:`COMMAND_MODULES`; this file only
assembles the parser and turns errors into one-line messages with exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Sequence

from coopdrive import __version__
from coopdrive.config import ConfigError, preset_names, preset_summary, read_toml, resolve_preset

# Modules that contribute sub-commands, in the order --help lists them.
COMMAND_MODULES = (
    "coopdrive.cli", "coopdrive.demo", "coopdrive.eval_cli", "coopdrive.data.cli", "coopdrive.v2x.cli",
)


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """The preset listings: ``coopdrive scenarios`` and ``coopdrive agents``."""
    for kind, command, what in (
        ("envs", "scenarios", "scenario presets (envs/*.toml)"),
        ("agents", "agents", "agent presets (agents/*.toml)"),
    ):
        p = subparsers.add_parser(
            command,
            help=f"list the {what}",
            description=f"List the {what} with their one-line summaries, or show one "
            "preset's file with --show NAME.",
        )
        p.add_argument("--show", metavar="NAME", help="print the TOML of one preset")
        p.add_argument("--json", action="store_true", help="end with one JSON object")
        p.set_defaults(func=_list_presets, kind=kind)


def _list_presets(args: argparse.Namespace) -> int:
    if args.show:
        path = resolve_preset(args.kind, args.show)
        text = path.read_text()
        print(text, end="" if text.endswith("\n") else "\n")
        if args.json:
            print(json.dumps({"name": args.show, "path": str(path), "preset": read_toml(path)}))
        return 0
    rows = [(name, preset_summary(args.kind, name)) for name in preset_names(args.kind)]
    width = max([len("name")] + [len(n) for n, _ in rows])
    print(f"{'name':<{width}}  summary")
    for name, summary in rows:
        print(f"{name:<{width}}  {summary}")
    if args.json:
        print(json.dumps({"kind": args.kind, "presets": [{"name": n, "summary": s} for n, s in rows]}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="coopdrive",
        description="coopdrive: a V2X cooperative-driving gym and the OmniV2X planner.",
    )
    parser.add_argument("--version", action="version", version=f"coopdrive {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ConfigError, ValueError, OSError) as e:
        # Bad input is the user's to fix: one line naming what was wrong, no traceback.
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
