"""The argument types and the error style every ``coopdrive`` command shares.

One rule for the whole command line: a bad value gives one line on stderr,
``error: --FLAG: got 'VALUE', expected WHAT IS ALLOWED``, and exit code 2; no usage
block, no traceback. :class:`CommandParser` (the parser class of every command and
sub-command) prints argparse's own errors that way; the ``type=`` functions below
check each value where it is parsed, so the message names the flag; checks that need
several flags at once (or a file's content) raise :class:`ArgumentValueError`, which
the commands' ``main`` prints the same way.

This module imports only the standard library and :mod:`coopdrive.config`, so the
top-level parser stays cheap (``coopdrive --help`` must answer at once) and every
layer's commands (``coopdrive.v2x.cli``, ``coopdrive.data.cli``) can use it. Agent names
are checked by the commands that take them, through
:func:`coopdrive.policies.registry.agent_preset`.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Callable, NoReturn, Sequence

from coopdrive.config import ConfigError, resolve_preset

EXIT_BAD_INPUT = 2  # exit code of every bad flag value, file or preset name


class ArgumentValueError(ValueError):
    """A flag's value is not allowed: ``--FLAG: <reason>``, the reason saying what is."""

    def __init__(self, flag: str, reason: str) -> None:
        super().__init__(f"{flag}: {reason}")
        self.flag = flag


def expected(value: object, allowed: str) -> str:
    """The reason of every bad value: ``got 'VALUE', expected ALLOWED``."""
    return f"got {str(value)!r}, expected {allowed}"


class CommandParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one ``error: ...`` line and exit code 2.

    argparse words its errors ``argument --seed: <reason>``; the ``argument`` is
    dropped so every error reads ``error: --seed: <reason>``. Sub-parsers created
    through ``add_subparsers`` inherit the class.
    """

    def error(self, message: str) -> NoReturn:
        if message.startswith("argument "):
            message = message[len("argument "):]
        print(f"error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def _fail(text: str, allowed: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(expected(text, allowed))


def integer(low: int | None = None, high: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: a whole number in ``low..high`` (either end may be open)."""
    if low is not None and high is not None:
        allowed = f"an integer in {low}..{high}"
    elif low is not None:
        allowed = f"an integer >= {low}"
    elif high is not None:
        allowed = f"an integer <= {high}"
    else:
        allowed = "an integer"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise _fail(text, allowed) from None
        if (low is not None and value < low) or (high is not None and value > high):
            raise _fail(text, allowed)
        return value

    parse.__name__ = "integer"
    return parse


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False,
           high_open: bool = False) -> Callable[[str], float]:
    """An argparse ``type``: a finite number between ``low`` and ``high``; ``low_open``
    and ``high_open`` exclude the ends (``number(0, low_open=True)`` is "> 0")."""
    parts = []
    if low is not None:
        parts.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        parts.append(f"{'<' if high_open else '<='} {high:g}")
    allowed = "a number" + (f" {' and '.join(parts)}" if parts else "")

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise _fail(text, allowed) from None
        if not math.isfinite(value):
            raise _fail(text, allowed)
        if low is not None and (value < low or (low_open and value == low)):
            raise _fail(text, allowed)
        if high is not None and (value > high or (high_open and value == high)):
            raise _fail(text, allowed)
        return value

    parse.__name__ = "number"
    return parse


def one_of(names: Sequence[str]) -> Callable[[str], str]:
    """An argparse ``type``: one of ``names`` (used instead of ``choices=`` so the error
    reads like every other one)."""
    allowed = f"one of {', '.join(names)}"

    def parse(text: str) -> str:
        if text not in names:
            raise _fail(text, allowed)
        return text

    parse.__name__ = "choice"
    return parse


def scenario(text: str) -> str:
    """An argparse ``type``: a scenario preset name (``coopdrive scenarios``) or a path
    to a scenario TOML; the name is kept as given."""
    try:
        resolve_preset("envs", text)
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


AGENT_HELP = "agent preset: a name from `coopdrive agents`, an RSU preset's short name (risk = rsu-risk), or a .toml path"
SCENARIO_HELP = "scenario: a name from `coopdrive scenarios` or a .toml path"


def add_resume_flags(p: argparse.ArgumentParser) -> None:
    """``--resume`` (the default: continue the run in OUT) and ``--restart`` (start over in
    OUT, whatever it holds), as ``args.resume``; the commands that write resumable runs share them."""
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--resume", dest="resume", action="store_true", default=True,
                      help="continue a run in OUT (the default)")
    mode.add_argument("--restart", dest="resume", action="store_false",
                      help="start from the beginning even if OUT holds a run's state")
