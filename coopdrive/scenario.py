"""Scenario configuration: one frozen dataclass composing every part's settings.

A scenario preset (``envs/<name>.toml``) is one :class:`ScenarioConfig`: the world
(road network, clock), background traffic, static occluders, pedestrians and cyclists,
the ego vehicles, the roadside units with their sensors, the ego's camera and GNSS, the
RSU tracker, the radio channel and the SDSM content. A scenario file must set its road
(``[world] network``) and at least one ``[[egos]]`` table, so that an empty or truncated
file is an error, not a default scenario; other unset keys take the defaults below, which
are the ``intersection-occluded`` preset's values. Unknown keys, wrong types and values
the road does not have (an ego's entry or maneuver) are errors naming the key and the
file when it is loaded, not when the world is built.

``load_scenario("intersection-occluded", ["traffic.initial_vehicles=20"])`` loads a
shipped preset by name (or a path to the user's own TOML) with ``--set`` overrides.
"""

from __future__ import annotations

import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from coopdrive.config import ConfigError, check, from_toml_data, preset_names, read_toml, resolve_preset, with_overrides
from coopdrive.metrics.rewards import RewardConfig
from coopdrive.sensors.config import CameraConfig, GnssConfig, RsuSensorConfig, TrackerConfig
from coopdrive.sim.config import EgoConfig, NetworkKind, OccluderConfig, TrafficConfig, VruConfig, WorldConfig
from coopdrive.v2x.config import ChannelConfig, SdsmConfig, TokenConfig

MAX_EGOS = 8  # [1] agents ego_0 .. ego_7
MAX_RSUS = 8  # [1] agents rsu_0 .. rsu_7


@dataclass(frozen=True)
class ScenarioConfig:
    """Everything one scenario preset sets; each section is its part's own config."""

    summary: str = ""  # one line, shown by `coopdrive scenarios`
    world: WorldConfig = field(default_factory=WorldConfig)
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    occluders: tuple[OccluderConfig, ...] = ()  # buildings, parked trucks, walls
    vrus: VruConfig = field(default_factory=VruConfig)  # pedestrians and cyclists
    egos: tuple[EgoConfig, ...] = (EgoConfig(),)  # ego_0, ego_1, ... in order
    rsus: tuple[RsuSensorConfig, ...] = ()  # rsu_0, rsu_1, ...: each one's sensor (position_m, facing_deg, ...)
    camera: CameraConfig = field(default_factory=CameraConfig)  # every ego's front camera
    gnss: GnssConfig = field(default_factory=GnssConfig)  # every ego's pose fix
    tracker: TrackerConfig = field(default_factory=TrackerConfig)  # every RSU's multi-object tracker
    channel: ChannelConfig = field(default_factory=ChannelConfig)  # the shared radio channel
    sdsm: SdsmConfig = field(default_factory=SdsmConfig)  # what RSUs put in their SDSMs
    tokens: TokenConfig = field(default_factory=TokenConfig)  # how egos turn SDSMs into tokens
    map_rate_hz: float = 0.0  # [Hz] each RSU broadcasts a J2735 MAP this often; 0 = never
    rewards: RewardConfig = field(default_factory=RewardConfig)  # reward weights of the environment

    def __post_init__(self) -> None:
        check(1 <= len(self.egos) <= MAX_EGOS, "egos", len(self.egos), f"1..{MAX_EGOS} ego vehicles")
        check(0.0 <= self.map_rate_hz <= 10.0, "map_rate_hz", self.map_rate_hz, "0..10 [Hz]")
        check(len(self.rsus) <= MAX_RSUS, "rsus", len(self.rsus), f"at most {MAX_RSUS} roadside units")

    @property
    def ego_names(self) -> tuple[str, ...]:
        return tuple(f"ego_{i}" for i in range(len(self.egos)))

    @property
    def rsu_names(self) -> tuple[str, ...]:
        return tuple(f"rsu_{i}" for i in range(len(self.rsus)))


def load_scenario(name_or_path: str | Path, overrides: Sequence[str] = ()) -> ScenarioConfig:
    """A shipped scenario preset by name (``envs/<name>.toml``) or a user's TOML by path,
    with ``section.key=value`` overrides applied in order."""
    path = resolve_preset("envs", name_or_path)
    data = read_toml(path)
    config = from_toml_data(ScenarioConfig, data, str(path), overrides)
    source = with_overrides(str(path), overrides)
    check_required_keys(data, source)
    check_on_the_road(config, source)
    return config


def check_required_keys(data: dict[str, Any], source: str) -> None:
    """A scenario names its road network and its egos; without them it is not a scenario."""
    missing = []
    if not isinstance(data.get("world"), dict) or "network" not in data["world"]:
        missing.append(f"world.network (one of {', '.join(map(repr, typing.get_args(NetworkKind)))})")
    if not data.get("egos"):
        missing.append("at least one [[egos]] table")
    if missing:
        raise ConfigError(f"{source}: a scenario must set {' and '.join(missing)}")


def check_on_the_road(config: ScenarioConfig, source: str) -> None:
    """Every ego's entry and maneuver exist on the scenario's road network (the names
    depend on the network, so this builds its layout: a few ms)."""
    # imported here, not at the top: highway-env loads only once a scenario is loaded,
    # not for listing presets
    from coopdrive.sim.ego import check_egos
    from coopdrive.sim.roads import build_layout

    try:
        check_egos(config.egos, build_layout(config.world))
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None


def scenario_names() -> list[str]:
    """Names of the shipped scenario presets."""
    return preset_names("envs")
