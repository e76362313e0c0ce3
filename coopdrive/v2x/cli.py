"""``coopdrive sdsm|bsm|map decode|encode|size``: the V2X codec from the command line.

``coopdrive.cli`` calls :func:`add_commands` on its subparsers; every subcommand sets
``func(args) -> int``. Flag values are checked by the shared types of
:mod:`coopdrive.cli_args`; the codec and the samples are imported when a command runs. Bad input gives exit code 2 and one line
``error: ...`` on stderr. With ``--json`` the last line of output is one JSON object.
Byte figures are J2735 MessageFrames; the IEEE 1609.2 security envelope and the lower
layers are not counted.
"""

from __future__ import annotations

import argparse
import json
import string
import sys
from pathlib import Path
from typing import Callable

from coopdrive.cli_args import integer, number, one_of
from coopdrive.v2x import codec
from coopdrive.v2x.errors import V2XError
from coopdrive.v2x.sdsm import CONTENT_LEVELS

NOT_COUNTED = "IEEE 1609.2 security envelope and lower layers not counted"
PAPER_ASSUMED_BPS = 1408  # [B/s] OmniV2X paper: 16 objects x 44 B x 2 Hz
PAPER_MEASURED_JSON_BPS = 4231  # [B/s] OmniV2X paper, measured as JSON
_HEX = set(string.hexdigits)
MIXES = ("vehicles", "mixed")  # the object mixes of samples.sample_sdsm
MAX_RATE_HZ = 100.0  # [Hz] highest --rate of `size` (J2735 messages go at 10 Hz at most)


class InputError(Exception):
    """A command-line input that cannot be used (bad file, not hex, bad number)."""


def add_commands(subparsers) -> None:
    """Register ``sdsm``, ``bsm`` and ``map`` on an argparse subparsers object."""
    titles = {"sdsm": "J3224 Sensor Data Sharing Message", "bsm": "J2735 Basic Safety Message",
              "map": "J2735 MapData (intersection geometry)"}
    for kind, title in titles.items():
        p = subparsers.add_parser(kind, help=f"decode, encode and size the {title}",
                                  description=f"The {title} in UPER (J2735 MessageFrame) and JSON.")
        sub = p.add_subparsers(dest="action", required=True, metavar="{decode,encode,size}")
        d = sub.add_parser("decode", help="print a UPER MessageFrame as JSON (J2735 names, raw integers)",
                           description="Decode hex (an argument, or a file of hex lines, or a binary "
                                       "file) and print each message as JSON.")
        d.add_argument("input", metavar="HEX_OR_FILE", help="hex digits, a file of hex lines, or a binary file; - for stdin")
        d.add_argument("--bare", action="store_true", help="the input is the bare message, without a MessageFrame")
        d.add_argument("--json", action="store_true", help="one compact JSON object per line")
        d.set_defaults(func=_decode_command(kind))
        e = sub.add_parser("encode", help="print the UPER MessageFrame of a JSON message as hex",
                           description='Read {"messageId": N, "value": {...}} (what decode prints) or a '
                                       "bare message object and print the UPER MessageFrame as hex.")
        e.add_argument("input", metavar="FILE.json", help="the JSON file; - for stdin")
        e.add_argument("--json", action="store_true", help='also print {"hex": ..., "bytes": N} as the last line')
        e.set_defaults(func=_encode_command(kind))
        s = sub.add_parser("size", help="bytes per message (UPER and JSON) and bytes per second",
                           description=f"Sizes of representative messages; {NOT_COUNTED}.")
        if kind == "sdsm":
            s.add_argument("--objects", type=integer(1, 256), default=16, help="objects per message, 1..256 (default 16)")
            s.add_argument("--content", type=one_of(CONTENT_LEVELS), metavar="{" + ",".join(CONTENT_LEVELS) + "}",
                           help="one content level (default: all)")
            s.add_argument("--mix", type=one_of(MIXES), default="vehicles", metavar="{" + ",".join(MIXES) + "}",
                           help="all vehicles, or vehicles, pedestrians and cyclists (default vehicles)")
        if kind == "map":
            s.add_argument("--lanes", type=integer(1, 255), default=16, help="lanes of the intersection, 1..255 (default 16)")
            s.add_argument("--nodes", type=integer(2, 63), default=3, help="nodes per lane, 2..63 (default 3)")
            s.add_argument("--connections", type=integer(0, 16), default=2,
                           help="connections per ingress lane, 0..16 (default 2)")
        default_rate = {"sdsm": 2.0, "bsm": 10.0, "map": 1.0}[kind]
        s.add_argument("--rate", type=number(0, MAX_RATE_HZ, low_open=True), default=default_rate,
                       help=f"messages per second, 0 < rate <= {MAX_RATE_HZ:g} (default {default_rate:g})")
        s.add_argument("--json", action="store_true", help="print the figures as one JSON object on the last line")
        s.set_defaults(func=_size_command(kind))


# --------------------------------------------------------------------------- helpers
def _guard(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    def command(args: argparse.Namespace) -> int:
        try:
            return run(args)
        except (V2XError, InputError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
    return command


def _read(source: str) -> bytes:
    if source == "-":
        return sys.stdin.buffer.read()
    path = Path(source)
    try:
        return path.read_bytes()
    except OSError as e:
        raise InputError(f"{source}: cannot read ({e.strerror})") from None


def _is_file(source: str) -> bool:
    try:
        return Path(source).is_file()
    except (OSError, ValueError):  # e.g. a long hex string is too long for a file name
        return False


def parse_hex(text: str, where: str) -> bytes:
    """Bytes of hex digits (spaces and a 0x prefix allowed)."""
    digits = "".join(text.split())
    if digits[:2].lower() == "0x":
        digits = digits[2:]
    if not digits:
        raise InputError(f"{where}: no hex digits")
    bad = next((c for c in digits if c not in _HEX), None)
    if bad is not None:
        raise InputError(f"{where}: {bad!r} is not a hex digit")
    if len(digits) % 2:
        raise InputError(f"{where}: odd number of hex digits ({len(digits)})")
    return bytes.fromhex(digits)


def read_messages(source: str) -> list[tuple[str, bytes]]:
    """(where, bytes) of each message in HEX_OR_FILE: hex text, a file of hex lines, or binary."""
    if not (source == "-" or _is_file(source)):
        if set(source.replace(" ", "")) <= _HEX | {"x", "X"}:
            return [("input", parse_hex(source, "input"))]
        raise InputError(f"{source}: not a file, and not hex digits")
    data = _read(source)
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        text = None
    if text is not None and text.strip() and set("".join(text.split())) <= _HEX | {"x", "X"}:
        lines = [(i + 1, line) for i, line in enumerate(text.splitlines()) if line.strip()]
        return [(f"{source}:{n}", parse_hex(line, f"{source}:{n}")) for n, line in lines]
    if not data:
        raise InputError(f"{source}: empty input")
    return [(source, data)]


# --------------------------------------------------------------------------- commands
def _decode_command(kind: str):
    @_guard
    def run(args: argparse.Namespace) -> int:
        for where, data in read_messages(args.input):
            try:
                if args.bare:
                    value = codec.decode_payload(kind, data)
                else:
                    _, value = codec.decode(data, kind)
            except V2XError as e:
                raise InputError(f"{where}: {e}") from None
            print(codec.to_json(kind, value, indent=None if args.json else 2))
        return 0
    return run


def _encode_command(kind: str):
    @_guard
    def run(args: argparse.Namespace) -> int:
        _, value = codec.from_json(_read(args.input), kind)
        frame = codec.encode(kind, value)
        print(frame.hex())
        if args.json:
            print(json.dumps({"command": f"{kind} encode", "kind": kind, "hex": frame.hex(), "bytes": len(frame)}))
        return 0
    return run


def size_rows(kind: str, args: argparse.Namespace) -> list[dict]:
    """The figures ``<kind> size`` prints, one row per variant (flags checked by the parser)."""
    from coopdrive.v2x import samples
    from coopdrive.v2x.bsm import encode_bsm
    from coopdrive.v2x.mapdata import encode_map
    from coopdrive.v2x.sdsm import encode_sdsm

    rows = []
    if kind == "sdsm":
        msg = samples.sample_sdsm(args.objects, args.mix)
        for content in [args.content] if args.content else CONTENT_LEVELS:
            frame = encode_sdsm(msg, content)
            rows.append(_row(kind, content, frame, args.rate, objects=args.objects))
    elif kind == "bsm":
        rows.append(_row(kind, "core", encode_bsm(samples.sample_bsm()), args.rate))
    else:
        frame = encode_map(samples.sample_map(args.lanes, args.nodes, args.connections))
        rows.append(_row(kind, f"{args.lanes} lanes x {args.nodes} nodes", frame, args.rate, lanes=args.lanes))
    return rows


def _row(kind: str, content: str, frame: bytes, rate: float, objects: int = 0, lanes: int = 0) -> dict:
    _, value = codec.decode(frame, kind)
    json_b = codec.json_bytes(kind, value)
    row = {"content": content, "uper_bytes": len(frame), "uper_bytes_per_s": len(frame) * rate,
           "json_bytes": json_b, "json_bytes_per_s": json_b * rate}
    if objects:
        from coopdrive.v2x.schema import schema

        node = schema().node("DetectedObjectData")
        bits = sum(node.check(o, "") for o in value["objects"])
        row["bits_per_object"] = bits / objects
    return row


def _size_command(kind: str):
    @_guard
    def run(args: argparse.Namespace) -> int:
        rows = size_rows(kind, args)
        title = {"sdsm": f"SDSM, {getattr(args, 'objects', 0)} objects ({getattr(args, 'mix', '')})",
                 "bsm": "BSM core", "map": "MAP"}[kind]
        print(f"{title} at {args.rate:g} Hz; J2735 MessageFrame bytes; {NOT_COUNTED}")
        head = f"{'content':<22}{'UPER B/msg':>11}{'UPER B/s':>10}{'JSON B/msg':>12}{'JSON B/s':>10}"
        if kind == "sdsm":
            head += f"{'B/object':>10}"
        print(head)
        for r in rows:
            line = (f"{r['content']:<22}{r['uper_bytes']:>11}{r['uper_bytes_per_s']:>10.0f}"
                    f"{r['json_bytes']:>12}{r['json_bytes_per_s']:>10.0f}")
            if kind == "sdsm":
                line += f"{r['bits_per_object'] / 8:>10.2f}"
            print(line)
        if kind == "sdsm":
            print(f"OmniV2X paper: {PAPER_ASSUMED_BPS} B/s assumed (44 B/object), "
                  f"{PAPER_MEASURED_JSON_BPS} B/s measured as JSON")
        if args.json:
            doc = {"command": f"{kind} size", "kind": kind, "rate_hz": args.rate, "rows": rows, "not_counted": NOT_COUNTED}
            if kind == "sdsm":
                doc.update(objects=args.objects, mix=args.mix, paper_assumed_bytes_per_s=PAPER_ASSUMED_BPS,
                           paper_measured_json_bytes_per_s=PAPER_MEASURED_JSON_BPS)
            print(json.dumps(doc))
        return 0
    return run
