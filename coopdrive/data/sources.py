"""Episode sources: the interface between whatever runs episodes and the log writer.

An *episode source* is a picklable callable ``source(spec) -> Iterator[row dict]``
that runs one closed-loop episode and yields one row per (ego, policy step), in step
order. Rows follow :mod:`coopdrive.data.schema` minus the target columns, plus a
``truth`` entry (the world's Snapshot at that step); the collector calls
:func:`coopdrive.data.targets.finalise_targets` at the episode's end. Workers are
separate processes started with 'spawn', so the source must be a module-level function
or an instance of a module-level class, and it must build its env inside the call (or
lazily, once per process), never at import time.

Determinism: a source must produce the same rows for the same spec, bit for bit.

Which source serves ``coopdrive collect --scenario S --ego E --rsu R`` is decided by
factories registered here::

    @register_source("env")
    def env_source(scenario: str, ego: str, rsu: str) -> ResolvedSource | None:
        ...  # None: this factory does not handle the combination

Factories are asked in registration order; the first non-None answer wins. Modules
that register factories are listed in :data:`SOURCE_MODULES` and imported on the first
:func:`get_source` call, so the CLI needs no import of the env at start-up.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass, field
from typing import Any, Callable, Iterator

import numpy as np

EpisodeRow = dict[str, Any]


@dataclass(frozen=True)
class EpisodeSpec:
    """One episode to run."""

    scenario: str  # scenario preset name (rows carry it in their ``scenario`` column)
    seed: int  # the seed for ``reset(seed)``; derived from the collection seed, see episode_seed
    episode: int  # episode index within the collection, >= 0
    config: dict = field(default_factory=dict)  # resolved scenario and agent presets, JSON-able

    def __post_init__(self) -> None:
        if not self.scenario or not isinstance(self.scenario, str):
            raise ValueError(f"EpisodeSpec.scenario={self.scenario!r} must be a non-empty string")
        if self.episode < 0:
            raise ValueError(f"EpisodeSpec.episode={self.episode!r} must be >= 0")
        try:
            json.dumps(self.config)
        except TypeError as e:
            raise ValueError(f"EpisodeSpec.config must be JSON-able: {e}") from None


EpisodeSource = Callable[[EpisodeSpec], Iterator[EpisodeRow]]


@dataclass(frozen=True)
class ResolvedSource:
    """What a factory returns: the source and the configuration it resolved."""

    source: EpisodeSource  # picklable, see the module docstring
    config: dict  # full resolved presets (scenario, ego, rsu, ...), JSON-able; goes to the manifest
    name: str = ""  # human name for the manifest, e.g. "coopdrive.env.runner"
    replay: dict | None = None  # ReplayContext.to_dict() for V2X scenarios (offline replay); None = ego-only


SourceFactory = Callable[[str, str, str], "ResolvedSource | None"]

# Modules imported before the registry is searched; the env runner's module goes here.
SOURCE_MODULES: tuple[str, ...] = ("coopdrive.data.env_source",)

_FACTORIES: dict[str, SourceFactory] = {}
_imported = False


class SourceNotFound(ValueError):
    """No registered factory serves the requested (scenario, ego, rsu)."""


def register_source(name: str) -> Callable[[SourceFactory], SourceFactory]:
    """Decorator: register ``factory(scenario, ego, rsu) -> ResolvedSource | None``."""
    def wrap(factory: SourceFactory) -> SourceFactory:
        if name in _FACTORIES:
            raise ValueError(f"episode source {name!r} is already registered")
        _FACTORIES[name] = factory
        return factory
    return wrap


def unregister_source(name: str) -> None:
    """Remove a factory (tests register temporary ones)."""
    _FACTORIES.pop(name, None)


def registered_sources() -> list[str]:
    """Names of the registered factories, in the order they are asked."""
    _import_modules()
    return list(_FACTORIES)


def _import_modules() -> None:
    global _imported
    if _imported:
        return
    for module in SOURCE_MODULES:
        importlib.import_module(module)
    _imported = True


def get_source(scenario: str, ego: str, rsu: str) -> ResolvedSource:
    """The source for a combination, or :class:`SourceNotFound` naming it."""
    _import_modules()
    for factory in _FACTORIES.values():
        found = factory(scenario, ego, rsu)
        if found is not None:
            if not isinstance(found, ResolvedSource):
                raise TypeError(f"episode source factory {factory!r} returned {type(found).__name__}, "
                                "expected ResolvedSource or None")
            return found
    names = ", ".join(_FACTORIES) or "none"
    raise SourceNotFound(
        f"no episode source is registered for scenario={scenario!r}, ego={ego!r}, rsu={rsu!r} "
        f"(registered factories: {names}); the env's episode runner registers itself in "
        "coopdrive.data.sources")


def episode_seed(base_seed: int, episode: int) -> int:
    """The seed of episode ``episode`` of a collection started with ``base_seed``.

    numpy's SeedSequence decorrelates neighbouring episodes; the value fits in 63 bits
    so every consumer (numpy, torch, highway-env) accepts it.
    """
    state = np.random.SeedSequence([int(base_seed), int(episode)]).generate_state(2, dtype=np.uint32)
    return int((int(state[0]) << 31) ^ int(state[1])) & ((1 << 63) - 1)


def plan_specs(scenario: str, config: dict, episodes: int, base_seed: int = 0) -> list[EpisodeSpec]:
    """The specs of episodes 0..episodes-1, with seeds from :func:`episode_seed`."""
    if episodes < 1:
        raise ValueError(f"episodes={episodes} must be >= 1")
    return [EpisodeSpec(scenario, episode_seed(base_seed, e), e, config) for e in range(episodes)]
