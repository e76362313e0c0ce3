"""The policy registry and agent presets (``agents/*.toml``).

A policy class registers itself with ``@register(role, name, ParamsClass)``; an agent
preset names it and sets its parameters:

```toml
summary = "The 8 tracks nearest to any ego"
role = "rsu"            # "rsu" or "ego"
policy = "nearest-k"    # a registered name
[params]                # fields of the policy's params dataclass
k = 8
```

:func:`make_agent` loads a preset by name or path, applies ``--set params.k=4``
overrides and returns the policy instance. Unknown roles, policies and parameters are
:class:`~coopdrive.config.ConfigError` naming the file and what is allowed.

Names: a preset is named by its file (``rsu-risk``); an RSU preset also answers to its
short name without the ``rsu-`` prefix (``risk``). :func:`agent_preset` is the one
place that rule lives; every command and constructor goes through it.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

from pathlib import Path

from coopdrive.config import ConfigError, from_toml_data, preset_names, read_toml, resolve_preset

ROLES = ("ego", "rsu")
RSU_PREFIX = "rsu-"  # RSU presets are named rsu-<short name>

# (role, name) -> (policy class, params dataclass)
POLICIES: dict[tuple[str, str], tuple[type, type]] = {}


def register(role: str, name: str, params_cls: type) -> Callable[[type], type]:
    """Class decorator: make ``cls(params)`` available to presets as ``policy = name``."""
    if role not in ROLES:
        raise ValueError(f"role {role!r} is unknown; expected one of {ROLES}")

    def decorate(cls: type) -> type:
        if (role, name) in POLICIES:
            raise ValueError(f"{role} policy {name!r} is registered twice")
        POLICIES[(role, name)] = (cls, params_cls)
        cls.policy_name = name
        return cls

    return decorate


def policy_names(role: str) -> list[str]:
    return sorted(name for r, name in POLICIES if r == role)


def short_name(preset: str) -> str | None:
    """The short name an agent preset also answers to (``rsu-risk`` -> ``risk``), or None."""
    return preset[len(RSU_PREFIX):] if preset.startswith(RSU_PREFIX) else None


def agent_preset(name_or_path: str | Path) -> str:
    """The one name of an agent preset given by name, short name or path.

    ``rsu-risk`` and ``risk`` both give ``rsu-risk``; a path to a TOML is returned as
    it is (after checking it exists). Anything else is a :class:`ConfigError` listing
    the names allowed.
    """
    text = str(name_or_path)
    names = preset_names("agents")
    if text in names:
        return text
    if RSU_PREFIX + text in names:
        return RSU_PREFIX + text
    try:
        resolve_preset("agents", text)  # a path to the user's own TOML, or the error
    except ConfigError:
        shorts = [s for s in map(short_name, names) if s]
        raise ConfigError(
            f"no agent named {text!r}; available: {', '.join(names)} "
            f"(RSU presets also by short name: {', '.join(shorts)}; or give a path to a .toml file)"
        ) from None
    return text


def load_agent_spec(name_or_path: str, overrides: Sequence[str] = ()) -> Any:
    """The preset (name, short name or path) as a frozen dataclass ``(summary, role, policy, params)``."""
    path = resolve_preset("agents", agent_preset(name_or_path))
    data = read_toml(path)
    role, policy = data.get("role"), data.get("policy")
    if role not in ROLES:
        hint = {"train": "; a role = 'train' preset is a training recipe for coopdrive train --recipe",
                "rl": "; a role = 'rl' preset is an RL setting for coopdrive rl --preset"}.get(role, "")
        raise ConfigError(f"{path}: role={role!r} is not allowed; expected one of {', '.join(ROLES)}{hint}")
    if (role, policy) not in POLICIES:
        raise ConfigError(
            f"{path}: policy={policy!r} is not a registered {role} policy; "
            f"expected one of {', '.join(policy_names(role))}"
        )
    _, params_cls = POLICIES[(role, policy)]
    spec_cls = dataclasses.make_dataclass(
        "AgentSpec",
        [
            ("role", str),
            ("policy", str),
            ("summary", str, ""),
            ("params", params_cls, dataclasses.field(default_factory=params_cls)),
        ],
        frozen=True,
    )
    return from_toml_data(spec_cls, data, str(path), overrides)


def make_agent(name_or_path: str, role: str | None = None, overrides: Sequence[str] = ()) -> Any:
    """Build the policy an agent preset describes; ``role`` checks it is the right kind."""
    spec = load_agent_spec(name_or_path, overrides)
    if role is not None and spec.role != role:
        raise ConfigError(f"agent preset {name_or_path!r} is an {spec.role} policy, not an {role} policy")
    cls, _ = POLICIES[(spec.role, spec.policy)]
    return cls(spec.params)
