"""A compiled UPER (X.691 unaligned) fast path for the plain values this project sends:
one generated encoder and one generated decoder per ASN.1 type, with asn1tools as the
reference they hand everything else to.

asn1tools' UPER codec is generic: one object and several method calls per field, and
a bit string rebuilt for every read. On the V2X hot path (an SDSM of ~20 objects
encoded and decoded every step) it is most of what the message path costs. The
functions generated here from the schema's nodes (as :mod:`coopdrive.v2x.fastcheck`
does for the checks) write every field with one shift-and-or into a Python integer
and read it with one slice of the payload's bit string.

Both only handle the plain form of a value, and give up (None) on anything else, so
the codec (:mod:`coopdrive.v2x.codec`) runs asn1tools exactly as before:

- :func:`encode` checks as it writes (exact Python types, every range and SIZE in its
  root, no extension additions): what it accepts is what the fast checker accepts,
  and the bytes are asn1tools' (tests compare both on seeded random values of every
  message type and on the interop recordings). A BIT STRING with named bits and a
  variable size is left to asn1tools, which strips its trailing zero bits.
- :func:`decode` gives up on every extension bit that is set, every value beyond its
  root range, enumeration index or alternative, and on input that runs out: the value
  it returns is asn1tools' decoding of the same bytes, with the same Python types, and
  is within every constraint (so the checks after decoding have nothing to reject);
  the bit count it returns is what those checks would compute.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

from coopdrive.v2x.fastcheck import _GIVE_UP, _Generated, _sized_prefix
from coopdrive.v2x.schema import (
    _Boolean, _Choice, _Enumerated, _field_bits, _Integer, _Node, _Null, _Octets, _Sequence,
    _SequenceOf, schema,
)

# What a generated decoder raises on input it does not handle: its own signal, an
# index beyond a table (enumeration, alternative) or a read past the end.
_DECODE_GIVE_UP = (*_GIVE_UP, IndexError, ValueError)

_COMPOSITE = (_Sequence, _SequenceOf, _Choice)


def encode(type_name: str, value: Any) -> bytes | None:
    """The UPER encoding of plainly valid ``value`` as ``type_name``; None for any other
    value (asn1tools then checks and encodes it)."""
    try:
        acc = _encoder(type_name)(value, 1)  # a leading 1 bit marks where the encoding starts
    except _GIVE_UP:
        return None
    bits = acc.bit_length() - 1
    octets = max(1, (bits + 7) // 8)  # X.691 11.1: a complete encoding has at least one octet
    return ((acc ^ (1 << bits)) << (8 * octets - bits)).to_bytes(octets, "big")


def decode(type_name: str, payload: bytes) -> tuple[Any, int] | None:
    """(value, bits read) of a UPER ``payload`` of ``type_name`` in plain form; None
    where asn1tools must decode it (an extension, an out-of-root value, short input)."""
    total = 8 * len(payload)
    text = format(int.from_bytes(payload, "big"), f"0{total}b")
    try:
        value, end = _decoder(type_name)(text, 0)
    except _DECODE_GIVE_UP:
        return None
    return (value, end) if end <= total else None


@functools.cache
def _encoder(type_name: str) -> Callable[[Any, int], int]:
    return _Encoders().function_of(schema().node(type_name))


@functools.cache
def _decoder(type_name: str) -> Callable[[str, int], tuple[Any, int]]:
    return _Decoders().function_of(schema().node(type_name))


def source(type_name: str) -> str:
    """The generated source of ``type_name``'s encoder and decoder (for reading and debugging)."""
    enc, dec = _Encoders(), _Decoders()
    enc.function_of(schema().node(type_name))
    dec.function_of(schema().node(type_name))
    return "\n".join(enc.lines + dec.lines)


class _Encoders(_Generated):
    """``e(value, acc) -> acc``: checks ``value`` and appends its bits to ``acc``."""

    prefix = "e"

    def _define(self, name: str, node: _Node) -> list[str]:
        body: list[str] = []
        self._write(node, "v", body, 1)
        return [f"def {name}(v, a):", *body, "    return a"]

    def _put(self, out: list[str], pad: str, bits: int, expr: str) -> None:
        if bits:
            out.append(f"{pad}a = a << {bits} | {expr}")

    def _write(self, node: _Node, var: str, out: list[str], depth: int) -> None:
        pad = "    " * depth
        if isinstance(node, _COMPOSITE) and var != "v":
            out.append(f"{pad}a = {self._function(node)}({var}, a)")
        elif isinstance(node, _Integer):
            if node.lo is None or node.hi is None:
                out.append(f"{pad}raise _NotPlain")
                return
            out.append(f"{pad}if type({var}) is not int or not {node.lo} <= {var} <= {node.hi}: raise _NotPlain")
            self._put(out, pad, (1 if node.ext else 0) + node.root_bits, f"({var} - {node.lo})")
        elif isinstance(node, _Boolean):
            out.append(f"{pad}if {var} is not True and {var} is not False: raise _NotPlain")
            out.append(f"{pad}a = a << 1 | {var}")
        elif isinstance(node, _Null):
            out.append(f"{pad}if {var} is not None: raise _NotPlain")
        elif isinstance(node, _Enumerated):
            index = {name: i for i, name in enumerate(node.root)}
            out.append(f"{pad}a = a << {node.bits} | {self._const(index)}[{var}]")  # KeyError: not a root name
        elif isinstance(node, _Octets):
            self._octets(node, var, out, pad)
        elif isinstance(node, _SequenceOf):
            prefix = _sized_prefix(node)
            if prefix is None:
                out.append(f"{pad}raise _NotPlain")
                return
            out.append(f"{pad}if type({var}) is not list or not {node.lo} <= len({var}) <= {node.hi}: raise _NotPlain")
            self._put(out, pad, prefix, f"(len({var}) - {node.lo})")
            item = f"i{depth}"
            out.append(f"{pad}for {item} in {var}:")
            self._write(node.element, item, out, depth + 1)
        elif isinstance(node, _Sequence):
            root = frozenset(m[0] for m in node.members)
            out.append(f"{pad}if type({var}) is not dict or not {self._const(root)}.issuperset({var}): raise _NotPlain")
            if node.ext:
                out.append(f"{pad}a <<= 1")  # extension bit: no additions
            for name, _, optional in node.members:
                if optional:
                    out.append(f"{pad}a = a << 1 | ({name!r} in {var})")  # presence bitmap
            for k, (name, child, optional) in enumerate(node.members):
                item = f"m{depth}_{k}"
                if optional:
                    out.append(f"{pad}if {name!r} in {var}:")
                    out.append(f"{pad}    {item} = {var}[{name!r}]")
                    self._write(child, item, out, depth + 1)
                else:
                    out.append(f"{pad}{item} = {var}[{name!r}]")
                    self._write(child, item, out, depth)
        elif isinstance(node, _Choice):
            alt, inner = f"a{depth}", f"c{depth}"
            out.append(f"{pad}if type({var}) is not tuple or len({var}) != 2: raise _NotPlain")
            out.append(f"{pad}{alt}, {inner} = {var}")
            for k, (name, child) in enumerate(node.members):
                out.append(f"{pad}{'if' if k == 0 else 'elif'} {alt} == {name!r}:")
                out.append(f"{pad}    a = a << {node.index_bits} | {k}" if node.index_bits else f"{pad}    pass")
                self._write(child, inner, out, depth + 1)
            out.append(f"{pad}else: raise _NotPlain" if node.members else f"{pad}raise _NotPlain")
        else:
            out.append(f"{pad}raise _NotPlain")

    def _octets(self, node: _Octets, var: str, out: list[str], pad: str) -> None:
        prefix = _sized_prefix(node)
        if prefix is None or (node.named_bits and node.lo != node.hi):
            out.append(f"{pad}raise _NotPlain")
            return
        if node.kind == "OCTET STRING":
            out.append(f"{pad}if type({var}) is not bytes and type({var}) is not bytearray: raise _NotPlain")
            count = f"len({var})"
        elif node.kind == "IA5String":
            out.append(f"{pad}if type({var}) is not str or not {var}.isascii(): raise _NotPlain")
            count = f"len({var})"
        else:
            out.append(
                f"{pad}if (type({var}) is not tuple or len({var}) != 2 or type({var}[1]) is not int"
                f" or (type({var}[0]) is not bytes and type({var}[0]) is not bytearray)"
                f" or not 0 <= {var}[1] <= 8 * len({var}[0])): raise _NotPlain")
            count = f"{var}[1]"
        out.append(f"{pad}if not {node.lo} <= {count} <= {node.hi}: raise _NotPlain")
        if node.lo != node.hi:
            self._put(out, pad, prefix, f"({count} - {node.lo})")
        elif prefix:
            out.append(f"{pad}a <<= {prefix}")  # the extension bit of a fixed size
        if node.kind == "OCTET STRING":
            out.append(f"{pad}a = a << 8 * len({var}) | int.from_bytes({var}, 'big')")
        elif node.kind == "IA5String":
            out.append(f"{pad}for ch in {var}.encode('ascii'): a = a << 7 | ch")
        else:
            out.append(f"{pad}u = int.from_bytes({var}[0], 'big'); spare = 8 * len({var}[0]) - {var}[1]")
            if node.named_bits:  # asn1tools would strip zeros from the whole octets: only unset spare bits agree
                out.append(f"{pad}if u & ((1 << spare) - 1): raise _NotPlain")
            out.append(f"{pad}a = a << {var}[1] | u >> spare")


class _Decoders(_Generated):
    """``d(bits, pos) -> (value, pos)``: reads a value from the payload's bit string."""

    prefix = "d"

    def _define(self, name: str, node: _Node) -> list[str]:
        body: list[str] = []
        self._read(node, "x", body, 1)
        return [f"def {name}(s, p):", *body, "    return x, p"]

    @staticmethod
    def _field(out: list[str], pad: str, target: str, bits: int, offset: int | str = 0) -> None:
        """``target = offset + the next ``bits`` bits`` (unsigned)."""
        if bits == 0:
            out.append(f"{pad}{target} = {offset}")
        else:
            out.append(f"{pad}{target} = int(s[p:p + {bits}], 2) + {offset}; p += {bits}")

    @staticmethod
    def _no_extension(out: list[str], pad: str) -> None:
        out.append(f"{pad}if s[p] != '0': raise _NotPlain")  # an extension: asn1tools decodes and the checks judge
        out.append(f"{pad}p += 1")

    def _read(self, node: _Node, var: str, out: list[str], depth: int) -> None:
        pad = "    " * depth
        if isinstance(node, _COMPOSITE) and var != "x":
            out.append(f"{pad}{var}, p = {self._function(node)}(s, p)")
        elif isinstance(node, _Integer):
            if node.lo is None or node.hi is None:
                out.append(f"{pad}raise _NotPlain")
                return
            if node.ext:
                self._no_extension(out, pad)
            self._field(out, pad, var, node.root_bits, node.lo)
            if node.hi < node.lo + (1 << node.root_bits) - 1:  # the field can carry more than the range
                out.append(f"{pad}if {var} > {node.hi}: raise _NotPlain")
        elif isinstance(node, _Boolean):
            out.append(f"{pad}{var} = s[p] == '1'; p += 1")
        elif isinstance(node, _Null):
            out.append(f"{pad}{var} = None")
        elif isinstance(node, _Enumerated):
            if node.ext:
                self._no_extension(out, pad)
            self._field(out, pad, "k", node.bits - (1 if node.ext else 0))
            out.append(f"{pad}{var} = {self._const(tuple(node.root))}[k]")  # IndexError: beyond the root
        elif isinstance(node, _Octets):
            self._octets(node, var, out, pad)
        elif isinstance(node, _SequenceOf):
            prefix = _sized_prefix(node)
            if prefix is None:
                out.append(f"{pad}raise _NotPlain")
                return
            if node.ext:
                self._no_extension(out, pad)
            count = f"n{depth}"
            self._field(out, pad, count, prefix - (1 if node.ext else 0), node.lo)
            out.append(f"{pad}if {count} > {node.hi}: raise _NotPlain")
            out.append(f"{pad}{var} = []")
            item = f"i{depth}"
            out.append(f"{pad}for _ in range({count}):")
            self._read(node.element, item, out, depth + 1)
            out.append(f"{pad}    {var}.append({item})")
        elif isinstance(node, _Sequence):
            if node.ext:
                self._no_extension(out, pad)
            optional = [name for name, _, opt in node.members if opt]
            flags = f"f{depth}"
            if optional:
                out.append(f"{pad}{flags} = s[p:p + {len(optional)}]; p += {len(optional)}")
            out.append(f"{pad}{var} = {{}}")
            j = 0
            for k, (name, child, opt) in enumerate(node.members):
                item = f"m{depth}_{k}"
                if opt:
                    out.append(f"{pad}if {flags}[{j}] == '1':")
                    self._read(child, item, out, depth + 1)
                    out.append(f"{pad}    {var}[{name!r}] = {item}")
                    j += 1
                else:
                    self._read(child, item, out, depth)
                    out.append(f"{pad}{var}[{name!r}] = {item}")
        elif isinstance(node, _Choice):
            if node.ext:
                self._no_extension(out, pad)
            which = f"w{depth}"
            self._field(out, pad, which, _field_bits(len(node.members)))
            inner = f"c{depth}"
            for k, (name, child) in enumerate(node.members):
                out.append(f"{pad}{'if' if k == 0 else 'elif'} {which} == {k}:")
                self._read(child, inner, out, depth + 1)
                out.append(f"{pad}    {var} = ({name!r}, {inner})")
            out.append(f"{pad}else: raise _NotPlain" if node.members else f"{pad}raise _NotPlain")
        else:
            out.append(f"{pad}raise _NotPlain")

    def _octets(self, node: _Octets, var: str, out: list[str], pad: str) -> None:
        prefix = _sized_prefix(node)
        if prefix is None:
            out.append(f"{pad}raise _NotPlain")
            return
        if node.ext:
            self._no_extension(out, pad)
        self._field(out, pad, "n", prefix - (1 if node.ext else 0), node.lo)
        if node.lo != node.hi:
            out.append(f"{pad}if n > {node.hi}: raise _NotPlain")
        if node.kind == "OCTET STRING":
            out.append(f"{pad}{var} = int(s[p:p + 8 * n] or '0', 2).to_bytes(n, 'big'); p += 8 * n")
        elif node.kind == "IA5String":
            out.append(f"{pad}{var} = ''.join([chr(int(s[q:q + 7], 2)) for q in range(p, p + 7 * n, 7)]); p += 7 * n")
        else:  # (octets holding the bits from the top, number of bits), as asn1tools gives it
            out.append(f"{pad}{var} = ((int(s[p:p + n] or '0', 2) << (-n % 8)).to_bytes((n + 7) // 8, 'big'), n)")
            out.append(f"{pad}p += n")
