"""A compiled, flat fast path of the two value checks (:class:`~coopdrive.v2x.schema.Schema`
and asn1tools' constraints checker): one generated Python function per ASN.1 type.

The reference checkers walk a value node by node, building a field path string at
every member and calling one method per node; on the V2X hot path (an SDSM of ~20
objects written, validated, encoded, decoded and validated again every step) that walk
costs more than the UPER codec itself. :func:`fast_bits` runs instead a function
generated once per type from the schema's nodes, with every leaf (INTEGER, ENUMERATED,
BOOLEAN, strings) inlined into its SEQUENCE's code, no paths and constant sizes summed
at compile time.

The fast path only ever *accepts*. It returns the UPER size in bits when the value is
plainly valid: exact Python types (``int``, ``str``, ``bytes``, ``dict``, ``list``,
``tuple``), every range and SIZE within its root, no extension additions or unknown
names. For anything else (a bad value, an ``IntEnum``, an extension addition, a
construct it does not model) it gives up with None, and the caller runs the reference
checkers, which produce the verdict and the error message exactly as before. So the
fast path can never change what is rejected or how; it must only never accept a value
the reference rejects, and give the reference's bit count (tests compare both on
seeded random values and on every malformed-input case).
"""

from __future__ import annotations

import abc
import functools
import itertools
from typing import Any, Callable

from coopdrive.v2x.schema import (
    _Boolean, _Choice, _Enumerated, _field_bits, _Integer, _Node, _Null, _Octets, _Sequence,
    _SequenceOf, schema,
)


class _NotPlain(Exception):
    """Raised inside a generated checker: leave this value to the reference checkers."""


# What a generated checker raises on a value it does not accept: its own signal, or
# what the value's shape causes (a missing member, an unhashable enumeration value).
_GIVE_UP = (_NotPlain, KeyError, TypeError)


def fast_bits(type_name: str, value: Any) -> int | None:
    """UPER bits of ``value`` as ``type_name`` if it is plainly valid, else None (then
    the reference checkers decide and explain)."""
    try:
        return compiled(type_name)(value)
    except _GIVE_UP:
        return None


@functools.cache
def compiled(type_name: str) -> Callable[[Any], int]:
    """The generated checker of named type ``type_name`` (raises on values it does not
    accept), built once per process."""
    return _Generator().function_of(schema().node(type_name))


def source(type_name: str) -> str:
    """The generated Python source of ``type_name``'s checker (for reading and debugging)."""
    gen = _Generator()
    gen.function_of(schema().node(type_name))
    return "\n".join(gen.lines)


def _sized_prefix(node: Any) -> int | None:
    """Bits of the length part of a SIZE-constrained string or list whose size is in
    its root; None where the fast path does not model it (unbounded, or >= 64K)."""
    if node.lo is None or node.hi is None or node.hi >= 65536:
        return None
    return (1 if node.ext else 0) + _field_bits(node.hi - node.lo + 1)


class _Generated(abc.ABC):
    """Writes Python source with one function per composite node (SEQUENCE, SEQUENCE OF,
    CHOICE), leaves inlined where their value is read, and compiles it; subclasses say
    what a function does (:meth:`_define`). Shared by this checker and the generated
    UPER codec (:mod:`coopdrive.v2x.fastuper`)."""

    prefix = ""

    def __init__(self) -> None:
        self.namespace: dict[str, Any] = {"_NotPlain": _NotPlain}
        self.lines: list[str] = []
        self.names: dict[int, str] = {}  # id(node) -> its function's name
        self._ids = itertools.count()

    def function_of(self, node: _Node) -> Callable:
        name = self._function(node)
        exec("\n".join(self.lines), self.namespace)  # noqa: S102 - source generated from the schema only
        return self.namespace[name]

    def _const(self, value: Any) -> str:
        name = f"K{next(self._ids)}"
        self.namespace[name] = value
        return name

    def _function(self, node: _Node) -> str:
        """Name of the function for ``node`` (written on first use)."""
        if id(node) in self.names:
            return self.names[id(node)]
        name = f"{self.prefix}{next(self._ids)}_{''.join(c if c.isalnum() else '_' for c in node.name)}"
        self.names[id(node)] = name
        self.lines += self._define(name, node) + [""]
        return name

    @abc.abstractmethod
    def _define(self, name: str, node: _Node) -> list[str]:
        """The source lines of function ``name`` for ``node``: ``def`` line and body."""


class _Generator(_Generated):
    """``f(value) -> bits``: the checker of a node, its UPER bit count if plain."""

    prefix = "f"

    def _define(self, name: str, node: _Node) -> list[str]:
        body: list[str] = []
        const = self._body(node, "v", body, 1)
        return [f"def {name}(v):", "    b = 0", *body, f"    return b + {const}"]

    def _body(self, node: _Node, var: str, out: list[str], depth: int) -> int:
        """Append to ``out`` the checks of ``var`` as ``node``; return its constant bits
        (variable bits are added to ``b`` by the appended lines)."""
        pad = "    " * depth
        if isinstance(node, _Integer):
            if node.lo is None or node.hi is None:
                out.append(f"{pad}raise _NotPlain")  # unconstrained sizes: left to the reference
                return 0
            out.append(f"{pad}if type({var}) is not int or not {node.lo} <= {var} <= {node.hi}: raise _NotPlain")
            return (1 if node.ext else 0) + node.root_bits
        if isinstance(node, _Boolean):
            out.append(f"{pad}if {var} is not True and {var} is not False: raise _NotPlain")
            return 1
        if isinstance(node, _Null):
            out.append(f"{pad}if {var} is not None: raise _NotPlain")
            return 0
        if isinstance(node, _Enumerated):
            out.append(f"{pad}if {var} not in {self._const(frozenset(node.root))}: raise _NotPlain")
            return node.bits
        if isinstance(node, _Octets):
            return self._octets(node, var, out, pad)
        if isinstance(node, _SequenceOf):
            prefix = _sized_prefix(node)
            if prefix is None:
                out.append(f"{pad}raise _NotPlain")
                return 0
            out.append(f"{pad}if type({var}) is not list or not {node.lo} <= len({var}) <= {node.hi}: raise _NotPlain")
            item = f"i{depth}"
            out.append(f"{pad}for {item} in {var}:")
            const = self._child(node.element, item, out, depth + 1)
            if const:
                out.append(f"{pad}b += {const} * len({var})")
            return prefix
        if isinstance(node, _Sequence):
            return self._sequence(node, var, out, depth)
        if isinstance(node, _Choice):
            return self._choice(node, var, out, depth)
        out.append(f"{pad}raise _NotPlain")  # OBJECT IDENTIFIER and anything else: the reference decides
        return 0

    def _child(self, node: _Node, var: str, out: list[str], depth: int) -> int:
        """Checks of a member or item: inline for a leaf, a call for a composite."""
        if isinstance(node, (_Sequence, _SequenceOf, _Choice)):
            out.append(f"{'    ' * depth}b += {self._function(node)}({var})")
            return 0
        return self._body(node, var, out, depth)

    def _octets(self, node: _Octets, var: str, out: list[str], pad: str) -> int:
        prefix = _sized_prefix(node)
        if prefix is None:
            out.append(f"{pad}raise _NotPlain")
            return 0
        if node.kind == "OCTET STRING":
            out.append(f"{pad}if type({var}) is not bytes and type({var}) is not bytearray: raise _NotPlain")
            count = f"len({var})"
        elif node.kind == "IA5String":
            # IA5's permitted alphabet (asn1tools checks it) is exactly ASCII
            out.append(f"{pad}if type({var}) is not str or not {var}.isascii(): raise _NotPlain")
            count = f"len({var})"
        else:  # BIT STRING: (bytes, number_of_bits)
            out.append(
                f"{pad}if (type({var}) is not tuple or len({var}) != 2 or type({var}[1]) is not int"
                f" or (type({var}[0]) is not bytes and type({var}[0]) is not bytearray)"
                f" or not 0 <= {var}[1] <= 8 * len({var}[0])): raise _NotPlain")
            count = f"{var}[1]"
        out.append(f"{pad}if not {node.lo} <= {count} <= {node.hi}: raise _NotPlain")
        if node.lo == node.hi:
            return prefix + node.lo * node.unit_bits
        out.append(f"{pad}b += {node.unit_bits} * {count}")
        return prefix

    def _sequence(self, node: _Sequence, var: str, out: list[str], depth: int) -> int:
        pad = "    " * depth
        root = frozenset(m[0] for m in node.members)  # an extension addition is left to the reference
        out.append(f"{pad}if type({var}) is not dict or not {self._const(root)}.issuperset({var}): raise _NotPlain")
        const = node.preamble
        for k, (name, child, optional) in enumerate(node.members):
            item = f"m{depth}_{k}"
            if optional:
                out.append(f"{pad}if {name!r} in {var}:")
                out.append(f"{pad}    {item} = {var}[{name!r}]")
                inner: list[str] = []
                bits = self._child(child, item, inner, depth + 1)
                out += inner
                if bits:
                    out.append(f"{pad}    b += {bits}")
            else:
                out.append(f"{pad}{item} = {var}[{name!r}]")  # KeyError when missing: the reference explains
                const += self._child(child, item, out, depth)
        return const

    def _choice(self, node: _Choice, var: str, out: list[str], depth: int) -> int:
        pad = "    " * depth
        alt, inner = f"a{depth}", f"c{depth}"
        out.append(f"{pad}if type({var}) is not tuple or len({var}) != 2: raise _NotPlain")
        out.append(f"{pad}{alt}, {inner} = {var}")
        for k, (name, child) in enumerate(node.members):
            out.append(f"{pad}{'if' if k == 0 else 'elif'} {alt} == {name!r}:")
            body: list[str] = []
            bits = self._child(child, inner, body, depth + 1)
            out += body or [f"{pad}    pass"]
            if bits:
                out.append(f"{pad}    b += {bits}")
        out.append(f"{pad}else: raise _NotPlain" if node.members else f"{pad}raise _NotPlain")
        return node.index_bits
