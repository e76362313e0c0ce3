"""Closed-loop episodes with preset policies, and the driving-log source built on them.

:class:`PolicyTeam` drives every agent of a :class:`CoopDriveEnv` with agent presets
(one ego preset for all egos, one RSU preset for all RSUs). :class:`EnvEpisodeSource`
is the episode source ``coopdrive collect`` uses: it runs one episode per
:class:`~coopdrive.data.sources.EpisodeSpec` and yields one log row per (ego, step),
with the RSU track lists at send time and the priorities the RSU policy gave them, so
a different budget or policy can be replayed offline.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np

from coopdrive.config import ConfigError, jsonable, preset_names
from coopdrive.data.emit import merge_tracks, tracks_column
from coopdrive.data.v2x_pipeline import ReplayContext, RsuSite
from coopdrive.data.sources import EpisodeSpec, ResolvedSource, register_source
from coopdrive.environment.context import ROUTE_AHEAD_SPACING_M
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies import load_agent_spec, make_agent
from coopdrive.scenario import load_scenario

LOG_ROUTE_POINTS = 40  # route points in a log row (coopdrive.data.schema.ROUTE_POINTS)


class PolicyTeam:
    """Policies for every agent of ``env``: ``ego`` and ``rsu`` are agent preset names
    (or paths), with optional ``--set params.x=...`` overrides each."""

    def __init__(self, env: CoopDriveEnv, ego: str, rsu: str, ego_overrides: tuple[str, ...] = (),
                 rsu_overrides: tuple[str, ...] = ()):
        self.env = env
        self.egos = {name: make_agent(ego, role="ego", overrides=ego_overrides) for name in env.ego_names}
        self.rsus = {name: make_agent(rsu, role="rsu", overrides=rsu_overrides) for name in env.rsu_names}

    def reset(self, seed: int) -> tuple[dict, dict]:
        obs, infos = self.env.reset(seed=seed)
        # Policies draw from their own streams of the episode seed: the episode is fixed by it.
        streams = np.random.SeedSequence([seed, 1]).spawn(len(self.egos) + len(self.rsus))
        for policy, stream in zip([*self.egos.values(), *self.rsus.values()], streams):
            policy.reset(np.random.default_rng(stream))
        return obs, infos

    def actions(self, obs: dict[str, Any]) -> dict[str, np.ndarray]:
        out = {}
        for name in self.env.agents:
            if name in self.egos:
                policy = self.egos[name]
                out[name] = policy.plan(obs[name], self.env.ego_context(name, privileged=policy.privileged))
            else:
                out[name] = self.rsus[name](obs[name])
        return out


@functools.lru_cache(maxsize=4)
def _cached_env(scenario: str, overrides: tuple[str, ...]) -> CoopDriveEnv:
    """One env per worker process and scenario (building one costs ~0.3 s)."""
    return CoopDriveEnv(scenario, overrides=overrides)


@dataclass(frozen=True)
class EnvEpisodeSource:
    """Runs one logged episode per spec (picklable: workers rebuild the env lazily)."""

    scenario: str
    ego: str
    rsu: str
    overrides: tuple[str, ...] = ()

    def __call__(self, spec: EpisodeSpec) -> Iterator[dict[str, Any]]:
        env = _cached_env(self.scenario, self.overrides)
        team = PolicyTeam(env, self.ego, self.rsu)
        obs, _ = team.reset(spec.seed)
        has_v2x = bool(env.rsu_names)
        step = 0
        while env.agents:
            actions = team.actions(obs)
            for i, name in enumerate(env.ego_names):
                if name in obs:
                    yield self._row(env, spec, step, i, name, obs[name], actions, has_v2x)
            obs, *_ = env.step(actions)
            step += 1

    def _row(self, env: CoopDriveEnv, spec: EpisodeSpec, step: int, i: int, name: str, obs: dict,
             actions: dict, has_v2x: bool) -> dict[str, Any]:
        snap, row = env.snapshot, env.snapshot.ego_rows[i]
        ob = env.onboard[name]
        route = env.world.route(i)
        s = np.clip(env.progress[name] + ROUTE_AHEAD_SPACING_M * np.arange(LOG_ROUTE_POINTS), 0.0, route.length)
        out = {
            "scenario": spec.scenario, "seed": spec.seed, "episode": spec.episode, "step": step, "agent": name,
            "time_s": float(snap.time_s), "camera": obs["camera"], "nav": int(obs["nav"]),
            "pose_true": np.array([*snap.position[row], snap.heading[row]], dtype=np.float64),
            "pose_gnss": np.array([*ob.fix.position, ob.fix.heading], dtype=np.float64),
            "speed_mps": float(np.hypot(*snap.velocity[row])), "ego_id": int(snap.ids[row]),
            "ego_size": np.asarray(env.scenario.egos[i].size_m[:2], dtype=np.float32),
            "route": route.pose_at(s)[0].astype(np.float32), "drivable_ref": f"{spec.scenario}/{spec.seed}",
            "truth": snap,
        }
        if has_v2x:
            parts = []
            for k, (rsu_name, rs) in enumerate(env.roadside.items()):
                tracks = rs.confirmed()
                if tracks is None or not len(tracks):
                    continue
                prio = rs.track_priorities(tracks, actions[rsu_name]) if rsu_name in actions else None
                parts.append(tracks_column(tracks, k, float(snap.time_s), prio))
            out.update({
                "sdsm_frames": list(ob.sdsm_frames), "v2x_tokens": obs["v2x"], "v2x_mask": obs["v2x_mask"].astype(bool),
                "rsu_tracks": merge_tracks(parts),
            })
        if env.map_frame is not None:
            out.update({"map_lanes": obs["map"], "map_mask": obs["map_mask"].astype(bool)})
        return out


def replay_context(scenario) -> dict | None:
    """What offline replay needs to rebuild a scenario's V2X path (None: ego-only)."""
    if not scenario.rsus:
        return None
    sites = tuple(RsuSite(position_m=(*r.position_m, r.mount_height_m), source_id=f"RSU{k}".encode().hex())
                  for k, r in enumerate(scenario.rsus))
    return ReplayContext(geo_origin=(*scenario.world.geo_origin_deg, scenario.world.geo_origin_alt_m), rsus=sites,
                         channel=scenario.channel, sdsm=scenario.sdsm, tokens=scenario.tokens).to_dict()


@register_source("env")
def env_source(scenario: str, ego: str, rsu: str) -> ResolvedSource | None:
    """The simulator as the source of ``coopdrive collect`` (every shipped scenario)."""
    if scenario not in preset_names("envs") and not scenario.endswith(".toml"):
        return None
    config = load_scenario(scenario)
    ego_spec, rsu_spec = load_agent_spec(ego), load_agent_spec(rsu)
    if ego_spec.role != "ego" or rsu_spec.role != "rsu":
        raise ConfigError(f"--ego {ego!r} must be an ego preset and --rsu {rsu!r} an rsu preset")
    resolved = {"scenario": dataclasses.asdict(config), "ego": _spec_dict(ego_spec), "rsu": _spec_dict(rsu_spec)}
    return ResolvedSource(EnvEpisodeSource(scenario, ego, rsu), jsonable(resolved), "coopdrive.environment.episodes",
                          replay_context(config))


def _spec_dict(spec) -> dict:
    return {"role": spec.role, "policy": spec.policy, "summary": spec.summary, "params": dataclasses.asdict(spec.params)}

