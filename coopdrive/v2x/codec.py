"""Encode and decode J2735 MessageFrames carrying an SDSM, a BSM or a MAP, in UPER and
in JSON (X.697 JER), with validation on both sides.

The modules are parsed once per process and compiled by asn1tools from that one parse
into both codecs (:func:`uper`, :func:`jer`), on first use: importing this module does
not import asn1tools.
Values are asn1tools' Python form of the J2735 members (raw integers, enumeration
names); :mod:`coopdrive.v2x.sdsm` and friends convert them to SI objects.

- Before encoding, :func:`validate` checks every type and member (the project's
  :class:`~coopdrive.v2x.schema.Schema`) and every range and size (asn1tools' own
  constraints checker), and names the field of the first bad value; so asn1tools never
  sees a value it would wrap.
- After decoding, the same checks run on the decoded value (UPER is not
  self-describing: wrong bytes can decode "successfully"), unknown extension values are
  rejected, and a frame must not carry trailing bytes.
- Every failure is a :class:`~coopdrive.v2x.errors.V2XError`; nothing else escapes.
- Fast paths, for speed only: a plainly valid value (exact Python types, everything in
  its root) is checked by :mod:`~coopdrive.v2x.fastcheck` and encoded by
  :mod:`~coopdrive.v2x.fastuper`, and a frame in plain form is decoded by it; both
  generate code per type and give up on anything else, which then takes the path
  above (asn1tools and both checkers), so bytes, values and errors are the same.

A UPER MessageFrame is ``[ext bit, messageId:15][length determinant][payload octets]``:
2 bytes, then 1 length byte for payloads under 128 bytes (2 under 16384), then the
payload, so its size follows from the payload's exactly (:func:`frame_bytes`).
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from coopdrive.v2x import fastuper
from coopdrive.v2x.errors import V2XDecodeError, V2XError, V2XValueError
from coopdrive.v2x.fastcheck import fast_bits
from coopdrive.v2x.schema import parsed_modules, schema

if TYPE_CHECKING:
    import asn1tools


@functools.cache
def _asn1_error() -> type[Exception]:
    """asn1tools' base exception (imported with the codecs, not with this module)."""
    import asn1tools

    return asn1tools.Error


@functools.cache
def _decode_failures() -> tuple[type[BaseException], ...]:
    """Low-level exceptions asn1tools (and bitstruct under it) can raise on malformed
    input; RuntimeError covers its unsupported-feature errors (e.g. huge extension lengths)."""
    return (_asn1_error(), ValueError, IndexError, KeyError, TypeError,
            AttributeError, OverflowError, RuntimeError, UnicodeDecodeError)


@dataclass(frozen=True)
class MessageKind:
    """One J2735 message the stack carries."""

    name: str  # short name used by the CLI: "sdsm", "bsm", "map"
    type_name: str  # the ASN.1 type
    message_id: int  # the J2735 DSRCmsgID in the MessageFrame
    title: str  # human name


KINDS: dict[str, MessageKind] = {
    k.name: k
    for k in (
        MessageKind("sdsm", "SensorDataSharingMessage", 41, "SDSM"),
        MessageKind("bsm", "BasicSafetyMessage", 20, "BSM"),
        MessageKind("map", "MapData", 18, "MAP"),
    )
}
_BY_ID = {k.message_id: k for k in KINDS.values()}


def kind_of(name: str) -> MessageKind:
    """The :class:`MessageKind` called ``name`` (``sdsm``, ``bsm`` or ``map``)."""
    try:
        return KINDS[name]
    except KeyError:
        raise V2XValueError(f"message kind {name!r} is not one of {', '.join(KINDS)}") from None


@functools.cache
def uper() -> asn1tools.compiler.Specification:
    """The project's modules compiled for UPER, once per process, from the one parse."""
    import asn1tools

    return asn1tools.compile_dict(parsed_modules(), "uper")


@functools.cache
def jer() -> asn1tools.compiler.Specification:
    """The project's modules compiled for JSON encoding rules (X.697), once per process,
    from the one parse."""
    import asn1tools

    return asn1tools.compile_dict(parsed_modules(), "jer")


def validate(kind: str, value: Any) -> int:
    """Check ``value`` as message ``kind``; return its UPER payload size in bits."""
    k = kind_of(kind)
    bits = check_value(k.type_name, value)
    if bits is None:  # extension additions present: measure by encoding
        bits = 8 * len(uper().encode(k.type_name, value))
    return bits


def check_value(type_name: str, value: Any) -> int | None:
    """Both checks of ``value`` as ``type_name`` (types and members, then ranges and
    sizes); its UPER bits, None where extension additions make them no plain sum.

    The compiled fast path (:mod:`coopdrive.v2x.fastcheck`) accepts plainly valid
    values; anything else goes to the reference checkers, which raise the
    :class:`V2XValueError` naming the first bad field.
    """
    bits = fast_bits(type_name, value)
    if bits is not None:
        return bits
    bits = schema().check(type_name, value)  # types and members first: the constraints check assumes them
    check_constraints(type_name, value)
    return bits


# The largest payload one UPER length determinant carries without fragmenting (X.691
# 11.9: lengths of 16K octets and over are sent in fragments); this stack never fragments, so
# no frame it writes or accepts is longer than MAX_FRAME_BYTES, and the decoder refuses
# a longer input before any decoding work. The largest SDSM (256 objects, every optional
# field) takes about 8.5 KB.
MAX_PAYLOAD_BYTES = 16383
MAX_FRAME_BYTES = 4 + MAX_PAYLOAD_BYTES  # 2 bytes of frame header, 2 of length, the payload


def check_constraints(type_name: str, value: Any) -> None:
    """asn1tools' own check of every range, SIZE and alphabet in ``value`` (whose types
    the schema has checked); a violation is a :class:`V2XValueError` naming the field."""
    import asn1tools

    try:
        uper().types[type_name].check_constraints(value)
    except asn1tools.ConstraintsError as e:
        path = _indexed_path(value, list(reversed(e.location))[1:])
        reason = e.message.rstrip(".")
        reason = reason[:1].lower() + reason[1:]
        raise V2XValueError(f"{path or type_name}: {reason}", path) from None


def _indexed_path(value: Any, location: list) -> str:
    """The field path (``objects[2].detObjCommon.heading``) of a constraints error.

    asn1tools' error names the members from the message down (``location``, its checker
    objects below the message type) but not which list item failed; the item is found
    by asking asn1tools' checker of the list's element about each item in turn.
    """
    import asn1tools

    path, node = "", value
    for loc in location:
        if isinstance(node, tuple):  # CHOICE: (alternative, value)
            node = node[1]
        elif isinstance(node, dict):
            node = node.get(loc.name)
        path = f"{path}.{loc.name}" if path else loc.name
        element = getattr(loc, "element_type", None)  # a SEQUENCE OF: which item?
        if element is not None and isinstance(node, list):
            for i, item in enumerate(node):
                try:
                    element.encode(item)
                except asn1tools.ConstraintsError:
                    path, node = f"{path}[{i}]", item
                    break
    return path


def frame_bytes(payload_bytes: int) -> int:
    """Bytes of a UPER MessageFrame carrying a payload of ``payload_bytes`` octets."""
    if payload_bytes < 128:
        return 3 + payload_bytes
    if payload_bytes <= MAX_PAYLOAD_BYTES:
        return 4 + payload_bytes
    raise V2XValueError(f"payload of {payload_bytes} bytes needs a fragmented length; at most {MAX_PAYLOAD_BYTES}")


def payload_bytes_of(bits: int) -> int:
    """Octets of a complete UPER encoding of ``bits`` bits (at least one, X.691 11.1)."""
    return max(1, math.ceil(bits / 8))


# --------------------------------------------------------------------------- UPER
def encode_payload(kind: str, value: Any) -> bytes:
    """The UPER encoding of message ``kind`` (no frame), after validation."""
    k = kind_of(kind)
    payload = fastuper.encode(k.type_name, value)  # checks as it writes; None: not plainly valid
    if payload is not None:
        return payload
    validate(kind, value)  # explains what is wrong, or passes a value only asn1tools encodes
    try:
        return uper().encode(k.type_name, value)
    except _asn1_error() as e:
        raise V2XValueError(f"{k.title}: cannot encode: {e}") from None


def encode(kind: str, value: Any) -> bytes:
    """The UPER MessageFrame carrying message ``kind`` with ``value``."""
    payload = encode_payload(kind, value)
    return wrap(kind, payload)


def wrap(kind: str, payload: bytes) -> bytes:
    """The UPER MessageFrame around an already encoded ``payload``.

    Written directly (a test checks it against asn1tools' encoding of MessageFrame for
    every length form): the extension bit 0 and the 15-bit messageId fill two octets,
    so the length determinant (X.691 11.9: one octet under 128, else two with the top
    bits 10) and the payload start octet-aligned.
    """
    n = len(payload)
    frame_bytes(n)  # rejects payloads that need fragmentation
    msg_id = kind_of(kind).message_id
    length = bytes([n]) if n < 128 else bytes([0x80 | n >> 8, n & 0xFF])
    return bytes([msg_id >> 8, msg_id & 0xFF]) + length + bytes(payload)


def unwrap(data: bytes, kind: str | None = None) -> tuple[MessageKind, bytes]:
    """Split a UPER MessageFrame into (kind, payload octets); ``kind`` checks the id."""
    if not isinstance(data, (bytes, bytearray)):
        raise V2XDecodeError(f"MessageFrame: expected bytes, got {type(data).__name__}")
    if len(data) > MAX_FRAME_BYTES:  # first: a long input costs nothing to refuse
        raise V2XDecodeError(f"MessageFrame: {len(data)} bytes is longer than any frame (at most {MAX_FRAME_BYTES})")
    if len(data) < 3:
        raise V2XDecodeError(f"MessageFrame: {len(data)} bytes is too short (a frame has at least 3)")
    plain = _plain_frame(data)
    if plain is not None and (kind is None or plain[0].name == kind_of(kind).name):
        return plain
    try:
        frame = uper().decode("MessageFrame", bytes(data))
    except _decode_failures() as e:
        raise V2XDecodeError(f"MessageFrame: not a valid UPER frame ({_reason(e)})") from None
    if data[0] & 0x80:
        raise V2XDecodeError("MessageFrame: extension bit set; no J2735 frame uses extensions")
    payload = frame["value"]
    expected = frame_bytes(len(payload)) if len(payload) < 16384 else None
    if expected is None or expected != len(data):
        raise V2XDecodeError(
            f"MessageFrame: {len(data)} bytes but the frame declares a "
            f"{len(payload)}-byte payload ({expected} bytes in all)"
        )
    msg_id = frame["messageId"]
    found = _BY_ID.get(msg_id)
    if found is None:
        known = ", ".join(f"{k.message_id} ({k.title})" for k in _BY_ID.values())
        raise V2XDecodeError(f"messageId={msg_id} is not one of {known}")
    if kind is not None and found.name != kind_of(kind).name:
        want = kind_of(kind)
        raise V2XDecodeError(
            f"messageId={msg_id} carries a {found.title}, expected a {want.title} ({want.message_id})"
        )
    return found, payload


def _plain_frame(data: bytes | bytearray) -> tuple[MessageKind, bytes] | None:
    """(kind, payload) of a well-formed frame of a known message, read directly (the
    layout of :func:`wrap`); None for anything else, which :func:`unwrap` then decodes
    with asn1tools to explain what is wrong."""
    head, length = data[0], data[2]
    if head & 0x80:  # the extension bit
        return None
    if length < 0x80:
        start, n = 3, length
    elif length < 0xC0 and len(data) > 3:
        start, n = 4, (length & 0x3F) << 8 | data[3]
    else:  # fragmented
        return None
    found = _BY_ID.get(head << 8 | data[1])
    if found is None or frame_bytes(n) != len(data) or start + n != len(data):
        return None
    return found, bytes(data[start:])


def decode_payload(kind: str, payload: bytes) -> dict[str, Any]:
    """Decode and validate the UPER encoding of message ``kind`` (no frame)."""
    k = kind_of(kind)
    if not payload:
        raise V2XDecodeError(f"{k.title}: empty payload")
    if len(payload) > MAX_PAYLOAD_BYTES:
        raise V2XDecodeError(f"{k.title}: a {len(payload)}-byte payload is longer than any frame carries "
                             f"(at most {MAX_PAYLOAD_BYTES})")
    fast = fastuper.decode(k.type_name, bytes(payload))
    if fast is not None and payload_bytes_of(fast[1]) == len(payload):
        return fast[0]  # in plain form and within every constraint: the checks below would pass it
    try:
        value = uper().decode(k.type_name, bytes(payload))
    except _decode_failures() as e:
        raise V2XDecodeError(f"{k.title}: not a valid UPER {k.type_name} ({_reason(e)})") from None
    bits = _check_decoded(k, value)
    if bits is not None and payload_bytes_of(bits) != len(payload):
        raise V2XDecodeError(
            f"{k.title}: the payload has {len(payload)} bytes but its content takes "
            f"{payload_bytes_of(bits)} ({bits} bits)"
        )
    return value


def decode(data: bytes, kind: str | None = None) -> tuple[str, dict[str, Any]]:
    """Decode a UPER MessageFrame; return (kind name, validated message value)."""
    k, payload = unwrap(data, kind)
    return k.name, decode_payload(k.name, payload)


def _check_decoded(k: MessageKind, value: Any) -> int | None:
    try:
        return check_value(k.type_name, value)
    except V2XValueError as e:
        raise V2XDecodeError(f"{k.title}: decoded value is invalid: {e}", e.path) from None


def _reason(e: BaseException) -> str:
    text = str(e).strip() or type(e).__name__
    return text.splitlines()[0][:200]


# --------------------------------------------------------------------------- JSON
def to_json(kind: str, value: Any, indent: int | None = None) -> str:
    """The message as JSON: ``{"messageId": id, "value": <X.697 JER of the message>}``.

    J2735 member names and raw integers; OCTET and BIT STRINGs are hex, as in JER.
    ``indent=None`` gives the compact form whose length is the JSON size.
    """
    k = kind_of(kind)
    validate(kind, value)
    try:
        body = jer().encode(k.type_name, value)
    except _asn1_error() as e:
        raise V2XValueError(f"{k.title}: cannot encode as JSON: {e}") from None
    text = '{"messageId":%d,"value":%s}' % (k.message_id, body.decode())
    if indent is None:
        return text
    return json.dumps(json.loads(text), indent=indent)


def json_bytes(kind: str, value: Any) -> int:
    """Bytes of the compact JSON form of the message (UTF-8)."""
    return len(to_json(kind, value).encode())


def from_json(text: str | bytes, kind: str | None = None) -> tuple[str, dict[str, Any]]:
    """Parse JSON written by :func:`to_json` (or a bare message object if ``kind`` is given)."""
    try:
        doc = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise V2XDecodeError(f"JSON: not valid JSON ({e})") from None
    if isinstance(doc, dict) and set(doc) == {"messageId", "value"}:
        msg_id = doc["messageId"]
        found = _BY_ID.get(msg_id) if isinstance(msg_id, int) and not isinstance(msg_id, bool) else None
        if found is None:
            known = ", ".join(f"{k.message_id} ({k.title})" for k in _BY_ID.values())
            raise V2XDecodeError(f"messageId={msg_id!r} is not one of {known}")
        if kind is not None and found.name != kind_of(kind).name:
            raise V2XDecodeError(
                f"messageId={msg_id} carries a {found.title}, expected a {kind_of(kind).title}"
            )
        body = doc["value"]
    elif kind is not None:
        found, body = kind_of(kind), doc
    else:
        raise V2XDecodeError('JSON: expected {"messageId": ..., "value": {...}}')
    try:
        value = jer().decode(found.type_name, json.dumps(body).encode())
    except _decode_failures() as e:
        raise V2XDecodeError(f"{found.title}: JSON does not match {found.type_name} ({_reason(e)})") from None
    try:
        check_value(found.type_name, value)
    except V2XValueError as e:
        raise V2XDecodeError(f"{found.title}: {e}", e.path) from None
    return found.name, value


def describe_error(e: V2XError) -> str:
    """One line for a user: the message without the exception class."""
    return str(e).splitlines()[0] if str(e) else type(e).__name__
