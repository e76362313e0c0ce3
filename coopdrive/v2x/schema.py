"""The project's ASN.1 modules as data: where they are, the one parse of them, and the
exact UPER bit counter the channel's packer fills a byte budget with.

Validation is split between two checkers, each doing what the other does not:

- asn1tools' own constraints checker (``check_constraints``, run by
  :mod:`coopdrive.v2x.codec` before encoding and after decoding) checks every value
  range, SIZE and permitted alphabet;
- :class:`Schema` walks a value (in asn1tools' representation: SEQUENCE -> dict,
  SEQUENCE OF -> list, CHOICE -> ``(name, value)``, ENUMERATED -> name, OCTET STRING ->
  bytes, BIT STRING -> ``(bytes, number_of_bits)``) for what asn1tools leaves to chance:
  Python types (``True`` is not an INTEGER, ``"7"`` is not one either), missing and
  unknown members, enumeration and alternative names, and the extension values a
  decoder could not name. It raises :class:`~coopdrive.v2x.errors.V2XValueError`
  naming the field path (with list indices) of the first bad value, and returns the
  number of bits of the value's UPER encoding (X.691 unaligned). For a value outside a
  range or size the count is meaningless; the constraints check rejects that value.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
from importlib import resources
from pathlib import Path
from typing import Any

from coopdrive.v2x.errors import V2XValueError

MODULE_FILES = ("common.asn", "sdsm.asn", "bsm.asn", "map.asn", "frame.asn")


def module_paths() -> list[Path]:
    """Paths of the project's ASN.1 modules, shipped as package data in ``asn1/``."""
    folder = resources.files("coopdrive.v2x").joinpath("asn1")
    return [Path(str(folder.joinpath(name))) for name in MODULE_FILES]


CACHE_ENV = "COOPDRIVE_CACHE_DIR"  # overrides where the parsed modules are cached


@functools.cache
def parsed_modules() -> dict[str, Any]:
    """The modules parsed once (asn1tools' dictionary form, pre-processed).

    Parsing is the slow step (asn1tools' pyparsing grammar takes about a second); the
    UPER and JSON codecs (:func:`coopdrive.v2x.codec.uper`, :func:`~coopdrive.v2x.codec.jer`)
    and this module's checker are all built from this one dictionary. It is
    pre-processed here (asn1tools' ``pre_process_dict``, which each compile repeats
    idempotently) so every user sees the same form whatever order they are built in.

    The result is cached on disk (:func:`cache_path`), keyed by the modules' text and
    asn1tools' version, as a Python literal read back with ``ast.literal_eval`` (data
    only, no code runs); a missing, stale or unreadable cache is parsed again, and a
    cache that cannot be written is skipped. So a fresh process pays the parse once per
    installation, not once per command.
    """
    import asn1tools

    texts = [p.read_bytes() for p in module_paths()]
    return load_modules(cache_path(texts, asn1tools.__version__))


def load_modules(path: Path | None) -> dict[str, Any]:
    """The parsed modules from the cache file ``path`` if it holds them, else parsed
    (and written to ``path``, when given). The file records its own name, so a file
    copied or renamed from another key is parsed again rather than trusted."""
    import asn1tools

    if path is not None:
        try:
            cached = ast.literal_eval(path.read_text(encoding="ascii"))
            if isinstance(cached, dict) and cached.get("key") == path.stem and isinstance(cached.get("modules"), dict):
                return cached["modules"]
        except (OSError, ValueError, SyntaxError, MemoryError, RecursionError, UnicodeDecodeError):
            pass  # no cache yet, or a damaged one: parse and rewrite it
    modules = asn1tools.pre_process_dict(asn1tools.parse_files([str(p) for p in module_paths()]))
    if path is not None:
        _write_cache(path, repr({"key": path.stem, "modules": modules}))
    return modules


def cache_path(texts: list[bytes], asn1tools_version: str) -> Path | None:
    """The cache file of the parsed modules (``$COOPDRIVE_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/coopdrive``, else ``~/.cache/coopdrive``); None without a home."""
    folder = os.environ.get(CACHE_ENV)
    if not folder:
        base = os.environ.get("XDG_CACHE_HOME")
        if not base:
            home = os.path.expanduser("~")
            if home == "~":  # no home directory to cache in
                return None
            base = os.path.join(home, ".cache")
        folder = os.path.join(base, "coopdrive")
    key = hashlib.sha256(asn1tools_version.encode() + b"\0" + b"\0".join(texts)).hexdigest()[:32]
    return Path(folder) / f"asn1-parsed-{key}.literal"


def _write_cache(path: Path, text: str) -> None:
    """Write atomically (a rename), so a concurrent reader sees all of it or nothing."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(text, encoding="ascii")
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only home: every process parses, which is slower but correct


@functools.cache
def schema() -> "Schema":
    """The checker for every type of the project's modules, built once per process."""
    return Schema(parsed_modules())


# --------------------------------------------------------------------------- helpers
def _bounds(spec: list | None) -> tuple[int | None, int | None, bool]:
    """(lowest, highest, extensible) of an asn1tools 'restricted-to' or 'size' list."""
    if not spec:
        return None, None, False
    lows, highs, ext = [], [], False
    for item in spec:
        if item is None:
            ext = True
            continue
        lo, hi = item if isinstance(item, tuple) else (item, item)
        lows.append(lo if isinstance(lo, int) else None)
        highs.append(hi if isinstance(hi, int) else None)
    lo = None if not lows or None in lows else min(lows)
    hi = None if not highs or None in highs else max(highs)
    return lo, hi, ext


def _field_bits(count: int) -> int:
    """Bits of a constrained whole number with ``count`` possible values (X.691 10.5)."""
    return (count - 1).bit_length() if count > 1 else 0


def _length_bits(n: int) -> int | None:
    """Bits of an unconstrained length determinant for ``n`` (None if fragmented)."""
    if n < 128:
        return 8
    if n < 16384:
        return 16
    return None


def _sized_length_bits(n: int, lo: int | None, hi: int | None, ext: bool) -> int | None:
    """Bits of the length part of a SIZE-constrained string or list of ``n`` items."""
    in_root = (lo is None or n >= lo) and (hi is None or n <= hi)
    prefix = 1 if ext else 0
    if not in_root:
        bits = _length_bits(n)
        return None if bits is None else prefix + bits
    if hi is not None and hi < 65536:
        return prefix + _field_bits(hi - (lo or 0) + 1)
    bits = _length_bits(n)
    return None if bits is None else prefix + bits


def _add(a: int | None, b: int | None) -> int | None:
    return None if a is None or b is None else a + b


def _where(path: str, name: str) -> str:
    return path or name


# --------------------------------------------------------------------------- nodes
class _Node:
    """One ASN.1 type; ``check`` validates ``value`` at ``path`` and returns its UPER bits
    (None where the size is not a plain sum, i.e. extension additions are present)."""

    name = ""

    def check(self, value: Any, path: str) -> int | None:  # pragma: no cover - interface
        raise TypeError(f"{type(self).__name__} must define check")

    def fail(self, path: str, text: str) -> V2XValueError:
        where = _where(path, self.name)
        return V2XValueError(f"{where}{text}", where)


class _Integer(_Node):
    def __init__(self, lo: int | None, hi: int | None, ext: bool) -> None:
        self.lo, self.hi, self.ext = lo, hi, ext
        self.root_bits = (
            _field_bits(hi - lo + 1) if lo is not None and hi is not None else None
        )

    def check(self, value: Any, path: str) -> int | None:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f": expected an integer, got {type(value).__name__} {value!r}")
        in_root = (self.lo is None or value >= self.lo) and (self.hi is None or value <= self.hi)
        prefix = 1 if self.ext else 0
        if in_root and self.root_bits is not None:
            return prefix + self.root_bits
        # semi-constrained or unconstrained: a length octet and the minimal octets
        if self.lo is not None and in_root:
            octets = max(1, ((value - self.lo).bit_length() + 7) // 8)
        else:
            octets = max(1, (value.bit_length() + 8) // 8)  # two's complement
        return prefix + 8 + 8 * octets


class _Boolean(_Node):
    def check(self, value: Any, path: str) -> int | None:
        if not isinstance(value, bool):
            raise self.fail(path, f": expected true or false, got {value!r}")
        return 1


class _Null(_Node):
    def check(self, value: Any, path: str) -> int | None:
        if value is not None:
            raise self.fail(path, f": expected null, got {value!r}")
        return 0


class _Enumerated(_Node):
    def __init__(self, root: list[str], additions: list[str], ext: bool) -> None:
        self.root, self.additions, self.ext = root, additions, ext
        self.index = {n: i for i, n in enumerate(root)}
        self.bits = (1 if ext else 0) + _field_bits(len(root))

    def check(self, value: Any, path: str) -> int | None:
        if value is None:
            raise self.fail(path, ": unknown extension value (not in this module's root)")
        if isinstance(value, str) and value in self.index:
            return self.bits
        if isinstance(value, str) and value in self.additions:
            return None
        raise self.fail(path, f"={value!r} is not one of {', '.join(self.root)}")


class _Octets(_Node):
    """OCTET STRING, BIT STRING and IA5String: a sized sequence of units."""

    def __init__(self, kind: str, lo: int | None, hi: int | None, ext: bool) -> None:
        self.kind, self.lo, self.hi, self.ext = kind, lo, hi, ext
        self.named_bits = False  # a BIT STRING with named bits (set by the schema)
        self.unit_bits = {"OCTET STRING": 8, "BIT STRING": 1, "IA5String": 7}[kind]

    def _count(self, value: Any, path: str) -> int:
        if self.kind == "OCTET STRING":
            if not isinstance(value, (bytes, bytearray)):
                raise self.fail(path, f": expected bytes, got {type(value).__name__} {value!r}")
            return len(value)
        if self.kind == "IA5String":
            if not isinstance(value, str):
                raise self.fail(path, f": expected a string, got {type(value).__name__} {value!r}")
            return len(value)
        ok = (
            isinstance(value, tuple) and len(value) == 2
            and isinstance(value[0], (bytes, bytearray)) and isinstance(value[1], int)
            and not isinstance(value[1], bool) and 0 <= value[1] <= 8 * len(value[0])
        )
        if not ok:
            raise self.fail(path, f": expected a (bytes, number_of_bits) bit string, got {value!r}")
        return value[1]

    def check(self, value: Any, path: str) -> int | None:
        n = self._count(value, path)
        in_root = (self.lo is None or n >= self.lo) and (self.hi is None or n <= self.hi)
        if not in_root:  # an extension size (measured by encoding), or a size the constraints check rejects
            return None
        return _add(_sized_length_bits(n, self.lo, self.hi, self.ext), n * self.unit_bits)


class _ObjectIdentifier(_Node):
    def check(self, value: Any, path: str) -> int | None:
        parts = value.split(".") if isinstance(value, str) else []
        if len(parts) < 2 or not all(p.isdigit() for p in parts):
            raise self.fail(path, f"={value!r} is not a dotted object identifier")
        return None


class _SequenceOf(_Node):
    def __init__(self, element: _Node | None, lo: int | None, hi: int | None, ext: bool) -> None:
        self.element, self.lo, self.hi, self.ext = element, lo, hi, ext

    def check(self, value: Any, path: str) -> int | None:
        if not isinstance(value, list):
            raise self.fail(path, f": expected a list, got {type(value).__name__}")
        n = len(value)
        in_root = (self.lo is None or n >= self.lo) and (self.hi is None or n <= self.hi)
        bits = _sized_length_bits(n, self.lo, self.hi, self.ext) if in_root else None
        where = _where(path, self.name)
        for i, item in enumerate(value):
            bits = _add(bits, self.element.check(item, f"{where}[{i}]"))
        return bits


class _Sequence(_Node):
    def __init__(self) -> None:
        self.members: list[tuple[str, _Node, bool]] = []  # root members: (name, node, optional)
        self.additions: list[tuple[str, _Node]] = []  # extension additions (all optional)
        self.ext = False

    def finish(self) -> None:
        self.names = {m[0] for m in self.members} | {a[0] for a in self.additions}
        self.preamble = (1 if self.ext else 0) + sum(1 for m in self.members if m[2])

    def check(self, value: Any, path: str) -> int | None:
        if not isinstance(value, dict):
            raise self.fail(path, f": expected a mapping of members, got {type(value).__name__}")
        unknown = [k for k in value if k not in self.names]
        if unknown:
            raise self.fail(
                path, f": unknown member {unknown[0]!r}; allowed: {', '.join(sorted(self.names))}"
            )
        prefix = f"{path}." if path else ""
        bits: int | None = self.preamble
        for name, node, optional in self.members:
            if name in value:
                bits = _add(bits, node.check(value[name], prefix + name))
            elif not optional:
                raise self.fail(path, f": missing member {name!r}")
        for name, node in self.additions:
            if name in value:
                node.check(value[name], prefix + name)
                bits = None
        return bits


class _Choice(_Node):
    def __init__(self) -> None:
        self.members: list[tuple[str, _Node]] = []
        self.additions: list[tuple[str, _Node]] = []
        self.ext = False

    def finish(self) -> None:
        self.root = {name: (i, node) for i, (name, node) in enumerate(self.members)}
        self.extra = dict(self.additions)
        self.index_bits = (1 if self.ext else 0) + _field_bits(len(self.members))

    def check(self, value: Any, path: str) -> int | None:
        if not (isinstance(value, tuple) and len(value) == 2):
            raise self.fail(path, f": expected a (alternative, value) pair, got {value!r}")
        name, inner = value
        where = _where(path, self.name)
        if name is None:
            raise self.fail(path, ": unknown extension alternative (not in this module's root)")
        if name in self.root:
            return _add(self.index_bits, self.root[name][1].check(inner, f"{where}.{name}"))
        if name in self.extra:
            self.extra[name].check(inner, f"{where}.{name}")
            return None
        raise self.fail(path, f": alternative {name!r} is not one of {', '.join(self.root)}")


# --------------------------------------------------------------------------- schema
class Schema:
    """Checkers for every named type of the parsed modules (type names are unique)."""

    def __init__(self, modules: dict[str, Any]) -> None:
        self._descriptors: dict[str, dict] = {}
        for module in modules.values():
            for name, desc in module["types"].items():
                if name in self._descriptors:
                    raise ValueError(f"ASN.1 type {name} is defined twice")
                self._descriptors[name] = desc
        self._nodes: dict[str, _Node] = {}

    def type_names(self) -> list[str]:
        return sorted(self._descriptors)

    def node(self, type_name: str) -> _Node:
        """The checker of named type ``type_name``, built on first use."""
        node = self._nodes.get(type_name)
        if node is None:
            if type_name not in self._descriptors:
                raise KeyError(f"no ASN.1 type named {type_name!r}")
            node = self._build(self._descriptors[type_name])
            node.name = node.name or type_name
            self._nodes[type_name] = node
        return node

    def check(self, type_name: str, value: Any) -> int | None:
        """Check the types and members of ``value`` as ``type_name``; return its UPER size in bits.

        Raises :class:`V2XValueError` naming the path of the first bad value. Ranges and
        sizes are asn1tools' to check (:func:`coopdrive.v2x.codec.validate` runs both).
        The size is exact for values within their constraints and without extension
        additions (all values this project writes); None for extension additions.
        """
        return self.node(type_name).check(value, "")

    def _build(self, desc: dict) -> _Node:
        kind = desc["type"]
        if kind == "INTEGER":
            return _Integer(*_bounds(desc.get("restricted-to")))
        if kind == "BOOLEAN":
            return _Boolean()
        if kind == "NULL":
            return _Null()
        if kind == "ENUMERATED":
            values = desc["values"]
            ext = None in values
            cut = values.index(None) if ext else len(values)
            root = [v[0] for v in sorted(values[:cut], key=lambda v: v[1])]
            return _Enumerated(root, [v[0] for v in values[cut + 1:] if v], ext)
        if kind in ("OCTET STRING", "BIT STRING", "IA5String"):
            node = _Octets(kind, *_bounds(desc.get("size")))
            node.named_bits = bool(desc.get("named-bits"))  # asn1tools strips a named BIT STRING's trailing zeros
            return node
        if kind == "OBJECT IDENTIFIER":
            return _ObjectIdentifier()
        if kind == "SEQUENCE OF":
            return _SequenceOf(self._build(desc["element"]), *_bounds(desc.get("size")))
        if kind in ("SEQUENCE", "CHOICE"):
            node = _Sequence() if kind == "SEQUENCE" else _Choice()
            in_ext = False
            for member in desc["members"]:
                if member is None:
                    node.ext = in_ext = True
                    continue
                if isinstance(member, list):  # an extension addition group
                    for item in member:
                        node.additions.append((item["name"], self._build(item)))
                    continue
                child = self._build(member)
                if in_ext:
                    node.additions.append((member["name"], child))
                elif kind == "SEQUENCE":
                    optional = bool(member.get("optional")) or "default" in member
                    node.members.append((member["name"], child, optional))
                else:
                    node.members.append((member["name"], child))
            node.finish()
            return node
        return self.node(kind)  # a reference to a named type


def enum_names(type_name: str) -> tuple[str, ...]:
    """Root names of ENUMERATED ``type_name``, in order of their numbers."""
    node = schema().node(type_name)
    if not isinstance(node, _Enumerated):
        raise KeyError(f"ASN.1 type {type_name!r} is not an ENUMERATED")
    return tuple(node.root)
