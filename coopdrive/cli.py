"""The ``coopdrive`` command line.

Each command family lives beside the code it drives and registers itself through an
``add_commands(subparsers)`` function listed in :data:`COMMAND_MODULES`; this file only
assembles the parser and turns errors into one-line messages with exit code 2.

Startup is part of the interface: every command module imports only the standard
library and :mod:`coopdrive.cli_args` at module level, and imports what it drives
(the env, torch, pyarrow, asn1tools) inside the function that runs the command, so
``coopdrive --help`` and ``coopdrive sdsm size`` do not pay for the simulator
(``benchmarks/cli_startup.py`` holds the targets).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import sys
from typing import Sequence

from coopdrive import __version__
from coopdrive.cli_args import EXIT_BAD_INPUT, ArgumentValueError, CommandParser
from coopdrive.config import ConfigError, preset_names, preset_summary, read_toml, resolve_preset

# Modules that contribute sub-commands, in the order --help lists them.
COMMAND_MODULES = (
    "coopdrive.cli", "coopdrive.demo", "coopdrive.eval_cli", "coopdrive.train_cli", "coopdrive.data.cli",
    "coopdrive.v2x.cli", "coopdrive.sweep.cli", "coopdrive.rl.cli",
)
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE: what a shell reports for a reader that closed the pipe


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """The preset listings: ``coopdrive scenarios`` and ``coopdrive agents``."""
    for kind, command, what in (
        ("envs", "scenarios", "scenario presets (envs/*.toml)"),
        ("agents", "agents", "agent presets (agents/*.toml): ego planners and RSU policies"),
    ):
        p = subparsers.add_parser(
            command,
            help=f"list the {what}",
            description=f"List the {what} with their one-line summaries, or show one "
            "preset's file with --show NAME."
            + (" RSU presets also answer to their short name (risk = rsu-risk), in every command."
               if kind == "agents" else ""),
        )
        p.add_argument("--show", metavar="NAME", help="print the TOML of one preset")
        p.add_argument("--json", action="store_true", help="end with one JSON object")
        p.set_defaults(func=_list_presets, kind=kind)


def _list_presets(args: argparse.Namespace) -> int:
    if args.show:
        name = args.show
        try:
            if args.kind == "agents":
                from coopdrive.policies.registry import agent_preset

                name = agent_preset(name)
            path = resolve_preset(args.kind, name)
        except ConfigError as e:
            raise ArgumentValueError("--show", str(e)) from None
        text = path.read_text()
        print(text, end="" if text.endswith("\n") else "\n")
        if args.json:
            print(json.dumps({"command": args.command, "name": name, "path": str(path), "preset": read_toml(path)}))
        return 0
    rows = [_preset_row(args.kind, name) for name in preset_names(args.kind)]
    columns = ("name", "role", "short", "summary") if args.kind == "agents" else ("name", "summary")
    cells = [[str(r.get(c) or "-") for c in columns] for r in rows]
    widths = [max([len(c)] + [len(row[i]) for row in cells]) for i, c in enumerate(columns)]
    print("  ".join(f"{c:<{w}}" for c, w in zip(columns, widths)).rstrip())
    for row in cells:
        print("  ".join(f"{c:<{w}}" for c, w in zip(row, widths)).rstrip())
    if args.json:
        print(json.dumps({"command": args.command, "rows": rows}))
    return 0


def _preset_row(kind: str, name: str) -> dict:
    row = {"name": name, "summary": preset_summary(kind, name)}
    if kind == "agents":
        from coopdrive.policies.registry import short_name

        row["role"] = str(read_toml(resolve_preset(kind, name)).get("role", ""))
        row["short"] = short_name(name)
    return row


def build_parser() -> argparse.ArgumentParser:
    parser = CommandParser(
        prog="coopdrive",
        description="coopdrive: a V2X cooperative-driving gym and the OmniV2X planner.",
    )
    parser.add_argument("--version", action="version", version=f"coopdrive {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_commands(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        args.argv = list(sys.argv[1:] if argv is None else argv)  # the command as typed, for reports
        if not getattr(args, "func", None):
            parser.print_help()
            return EXIT_BAD_INPUT
        try:
            code = int(args.func(args) or 0)
        except BrokenPipeError:
            raise  # an OSError, but not bad input: handled below
        except (ConfigError, ValueError, OSError) as e:
            # Bad input is the user's to fix: one line naming what was wrong, no traceback.
            print(f"error: {_first_line(e)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        sys.stdout.flush()  # a closed pipe shows here, inside the handler below
        return code
    except BrokenPipeError:
        # The reader went away (`coopdrive sdsm decode ... | head -1`): that is not an
        # error of ours. Point stdout at /dev/null so the interpreter's own flush at exit
        # does not raise again (the recipe of Python's signal docs), and end quietly.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


if __name__ == "__main__":
    sys.exit(main())
