"""Configuration: frozen dataclasses filled from TOML presets, with typed overrides.

Every part of the gym describes its settings as a ``@dataclass(frozen=True)`` with a
comment per field (units) and checks in ``__post_init__`` that call :func:`check`.
This module is the one place that turns TOML into those dataclasses:

- :func:`from_dict` builds a dataclass from a (parsed TOML) mapping, recursing into
  nested dataclasses and tuples of them, converting each value by the field's type
  hint and rejecting unknown keys and wrong types;
- :func:`load_preset` finds a preset by name in the shipped ``envs/`` or ``agents/``
  folders (or takes a path to the user's own TOML) and applies ``--set a.b=value``
  overrides, each parsed with the type of the field it targets;
- every failure is a :class:`ConfigError` whose message names the key, the file and
  the allowed values.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from pathlib import Path
from typing import Any, Literal, Sequence, TypeVar, Union

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

T = TypeVar("T")

PRESET_KINDS = ("envs", "agents")
PRESET_WORDS = {"envs": "scenario", "agents": "agent"}  # what a user calls a preset of each kind


class ConfigError(ValueError):
    """A configuration value, key, file or override is not acceptable."""


def check(ok: bool, name: str, value: Any, allowed: str) -> None:
    """Raise :class:`ConfigError` naming ``name``, the bad ``value`` and what is allowed.

    Meant for ``__post_init__``: ``check(self.rate_hz > 0, "rate_hz", self.rate_hz, "> 0")``.
    The loader adds the file and the section to the message.
    """
    if not ok:
        raise ConfigError(f"{name}={value!r} is not allowed; expected {allowed}")


# --------------------------------------------------------------------------- presets
def presets_dir(kind: str) -> Path:
    """The folder holding the presets of ``kind`` ("envs" or "agents").

    In a wheel the folders are packaged as ``coopdrive/presets/<kind>``; in a source
    checkout or an editable install they are the top-level folders of the repository.
    """
    if kind not in PRESET_KINDS:
        raise ConfigError(f"preset kind {kind!r} is unknown; expected one of {PRESET_KINDS}")
    packaged = Path(__file__).resolve().parent / "presets" / kind
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / kind


def preset_names(kind: str) -> list[str]:
    """Names of the shipped presets of ``kind``, sorted."""
    folder = presets_dir(kind)
    return sorted(p.stem for p in folder.glob("*.toml")) if folder.is_dir() else []


def resolve_preset(kind: str, name_or_path: str | Path) -> Path:
    """The TOML file for a preset name, or the given path if it names a file."""
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" or len(candidate.parts) > 1:
        if not candidate.is_file():
            raise ConfigError(f"config file {str(candidate)!r} does not exist")
        return candidate
    path = presets_dir(kind) / f"{name_or_path}.toml"
    if not path.is_file():
        raise ConfigError(
            f"no {PRESET_WORDS[kind]} named {str(name_or_path)!r}; available: "
            f"{', '.join(preset_names(kind)) or '(none)'} (or give a path to a .toml file)"
        )
    return path


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error, bytes that are not UTF-8 text (TOML's encoding)
    or an unreadable file becomes a :class:`ConfigError` naming the file."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not a TOML text file (byte {e.start} is not UTF-8: {e.reason})") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot be read ({e.strerror})") from None


def role_preset_names(role: str) -> list[str]:
    """The shipped agent presets whose ``role`` is ``role`` (``"train"``, ``"rl"``, ...)."""
    return [n for n in preset_names("agents") if read_toml(resolve_preset("agents", n)).get("role") == role]


def load_role_preset(cls: type[T], name_or_path: str, role: str, what: str, overrides: Sequence[str] = ()) -> T:
    """The agent preset ``name_or_path`` (``agents/<name>.toml`` or a path) as ``cls``, with
    ``--set`` overrides; a preset of another role is a :class:`ConfigError` naming the
    ones of ``role`` (``what`` says what one is: "a training recipe", "an RL preset")."""
    path = resolve_preset("agents", name_or_path)
    data = read_toml(path)
    if data.get("role") != role:
        raise ConfigError(f"{path}: role={data.get('role')!r}: not {what} (role = {role!r}); "
                          f"the presets with role = {role!r} are {', '.join(role_preset_names(role))}")
    return from_toml_data(cls, data, str(path), overrides)


def preset_summary(kind: str, name: str) -> str:
    """The one-line ``summary`` a preset declares at its top level."""
    data = read_toml(resolve_preset(kind, name))
    return str(data.get("summary", "")).strip()


def load_preset(
    cls: type[T], kind: str, name_or_path: str | Path, overrides: Sequence[str] = ()
) -> T:
    """Load preset ``name_or_path`` of ``kind`` into dataclass ``cls``.

    ``overrides`` are ``"section.key=value"`` strings (the CLI's ``--set``), applied in
    order on top of the file; list items are addressed by index (``rsus.0.range_m=80``).
    """
    path = resolve_preset(kind, name_or_path)
    return from_toml_data(cls, read_toml(path), str(path), overrides)


def from_toml_data(cls: type[T], data: dict[str, Any], source: str, overrides: Sequence[str] = ()) -> T:
    """``cls`` from a parsed TOML mapping read from ``source``, with ``--set`` overrides
    applied first (``data`` is changed in place); errors name the file and the overrides."""
    for item in overrides:
        apply_override(cls, data, item, source)
    return from_dict(cls, data, source=with_overrides(source, overrides))


def with_overrides(source: str, overrides: Sequence[str]) -> str:
    """How an error names a file read with ``--set`` overrides."""
    return f"{source} (with --set {' '.join(overrides)})" if overrides else source


def jsonable(value: Any) -> Any:
    """A config value (e.g. ``dataclasses.asdict`` of one) as strict JSON: tuples become
    lists and infinities the strings "inf"/"-inf" (TOML reads those back as floats)."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and value in (float("inf"), float("-inf")):
        return str(value)
    return value


# --------------------------------------------------------------------------- overrides
def apply_override(cls: type, data: dict[str, Any], item: str, source: str = "") -> None:
    """Apply one ``a.b.c=value`` override to the raw mapping ``data`` in place.

    The value is parsed with the type of the field the dotted key reaches, so
    ``world.duration_s=30`` gives a float and ``channel.loss=bursty`` a string.
    """
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError(f"override {item!r} must look like section.key=value")
    parts = key.split(".")
    hint: Any = cls
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[: depth + 1])
        if _is_dataclass_type(hint):
            hints = _field_hints(hint)
            if part not in hints:
                raise ConfigError(
                    f"--set {key}: unknown key {where!r} in {source or hint.__name__}; "
                    f"allowed keys: {', '.join(sorted(hints))}"
                )
            hint = hints[part]
            if last:
                node[part] = _parse_override_value(hint, text.strip(), key)
            else:
                node = node.setdefault(part, {} if _is_dataclass_type(_strip_optional(hint)) else [])
                hint = _strip_optional(hint)
        elif _tuple_item_type(hint) is not None:
            item_type = _tuple_item_type(hint)
            if not part.isdigit() or not isinstance(node, list) or int(part) >= len(node):
                size = len(node) if isinstance(node, list) else 0
                raise ConfigError(
                    f"--set {key}: {where!r} must index an existing item (0..{size - 1})"
                )
            if last:
                node[int(part)] = _parse_override_value(item_type, text.strip(), key)
            else:
                node = node[int(part)]
                hint = item_type
        else:
            raise ConfigError(f"--set {key}: {'.'.join(parts[:depth])!r} has no sub-keys")


def _parse_override_value(hint: Any, text: str, key: str) -> Any:
    """Turn the text of an override into a TOML-like value of the field's type."""
    if _strip_optional(hint) is str or _literal_values(hint) and all(
        isinstance(v, str) for v in _literal_values(hint)
    ):
        return text[1:-1] if len(text) >= 2 and text[0] == text[-1] and text[0] in "\"'" else text
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        raise ConfigError(
            f"--set {key}={text}: cannot parse {text!r} as {_type_name(hint)}"
        ) from None


# --------------------------------------------------------------------------- from_dict
def from_dict(cls: type[T], data: Any, *, source: str = "<dict>", prefix: str = "") -> T:
    """Build dataclass ``cls`` from mapping ``data``, converting values by type hint.

    ``source`` (a file name) and ``prefix`` (the dotted path of this table) only make
    error messages precise. Keys missing from ``data`` take the field's default.
    """
    where = f"[{prefix}]" if prefix else "top level"
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where} must be a table, got {type(data).__name__}")
    hints = _field_hints(cls)
    unknown = sorted(set(data) - set(hints))
    if unknown:
        raise ConfigError(
            f"{source}: unknown key {_dotted(prefix, unknown[0])!r} in {where}; "
            f"allowed keys: {', '.join(sorted(hints))}"
        )
    values = {
        name: _convert(hints[name], value, source, _dotted(prefix, name))
        for name, value in data.items()
    }
    try:
        return cls(**values)
    except ConfigError as e:
        raise ConfigError(f"{source}: in {where}: {e}") from None
    except TypeError as e:  # a required field is missing
        raise ConfigError(f"{source}: in {where}: {e}") from None


def _convert(hint: Any, value: Any, source: str, key: str) -> Any:
    """Convert one TOML value to the Python type ``hint`` or raise naming ``key``."""
    def fail(expected: str) -> ConfigError:
        return ConfigError(
            f"{source}: {key}={value!r} has the wrong type; expected {expected}"
        )

    origin = typing.get_origin(hint)
    if origin in (Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for option in options:
            if option is type(None):
                continue
            try:
                return _convert(option, value, source, key)
            except ConfigError as e:
                errors.append(e)
        raise errors[0] if len(errors) == 1 else fail(_type_name(hint))
    if origin is Literal:
        allowed = typing.get_args(hint)
        if value not in allowed or isinstance(value, bool) != any(
            isinstance(a, bool) for a in allowed
        ):
            raise ConfigError(
                f"{source}: {key}={value!r} is not allowed; expected one of "
                f"{', '.join(repr(a) for a in allowed)}"
            )
        return value
    if _is_dataclass_type(hint):
        return from_dict(hint, value, source=source, prefix=key)
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise fail(_type_name(hint))
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(
                _convert(args[0], v, source, f"{key}.{i}") for i, v in enumerate(value)
            )
        if len(value) != len(args):
            raise fail(f"{_type_name(hint)} ({len(args)} items, got {len(value)})")
        return tuple(_convert(a, v, source, f"{key}.{i}") for i, (a, v) in enumerate(zip(args, value)))
    if hint is bool:
        if not isinstance(value, bool):
            raise fail("true or false")
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail("an integer")
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise fail("a number")
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise fail("a string")
        return value
    if hint is Any:
        return value
    raise ConfigError(f"{source}: {key}: field type {_type_name(hint)} cannot be read from TOML")


# --------------------------------------------------------------------------- type helpers
def _field_hints(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.init}


def _is_dataclass_type(hint: Any) -> bool:
    return isinstance(hint, type) and dataclasses.is_dataclass(hint)


def _strip_optional(hint: Any) -> Any:
    if typing.get_origin(hint) in (Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return hint


def _tuple_item_type(hint: Any) -> Any:
    hint = _strip_optional(hint)
    if typing.get_origin(hint) is tuple:
        args = typing.get_args(hint)
        if len(args) == 2 and args[1] is Ellipsis:
            return args[0]
    return None


def _literal_values(hint: Any) -> tuple:
    hint = _strip_optional(hint)
    return typing.get_args(hint) if typing.get_origin(hint) is Literal else ()


def _type_name(hint: Any) -> str:
    return getattr(hint, "__name__", None) or str(hint).replace("typing.", "")


def _dotted(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name
