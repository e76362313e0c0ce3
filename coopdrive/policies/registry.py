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
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

from coopdrive.config import ConfigError, from_toml_data, read_toml, resolve_preset

ROLES = ("ego", "rsu")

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


def load_agent_spec(name_or_path: str, overrides: Sequence[str] = ()) -> Any:
    """The preset as a frozen dataclass ``(summary, role, policy, params)``."""
    path = resolve_preset("agents", name_or_path)
    data = read_toml(path)
    role, policy = data.get("role"), data.get("policy")
    if role not in ROLES:
        raise ConfigError(f"{path}: role={role!r} is not allowed; expected one of {', '.join(ROLES)}")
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
