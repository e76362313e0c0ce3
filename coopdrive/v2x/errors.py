"""The one exception family of the V2X stack.

Every failure to encode, decode, validate or convert a message is a :class:`V2XError`
(a ``ValueError``) whose message names the field path, e.g.
``objects[3].detObjCommon.speed=9000 out of 0..8191``.
"""

from __future__ import annotations


class V2XError(ValueError):
    """A V2X message, value or byte string is not acceptable."""

    def __init__(self, message: str, path: str = "") -> None:
        super().__init__(message)
        self.path = path  # dotted field path of the offending value ("" for the whole message)


class V2XValueError(V2XError):
    """A value is out of range, of the wrong type, or missing (before encoding or after decoding)."""


class V2XDecodeError(V2XError):
    """Bytes (or JSON text) are not a valid encoding of the expected message."""
