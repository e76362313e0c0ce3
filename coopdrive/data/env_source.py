"""The environment as a driving-log source: closed-loop episodes with preset policies.

:class:`EnvEpisodeSource` is the episode source ``coopdrive collect`` uses: it runs one
episode per :class:`~coopdrive.data.sources.EpisodeSpec` with a
:class:`~coopdrive.policies.team.PolicyTeam` (one ego preset for all egos, one RSU
preset for all RSUs) and yields one log row per (ego, step), with the RSU track lists
at send time and the priorities the RSU policy gave them, so a different budget or
policy can be replayed offline. :func:`env_source` registers it as the "env" source.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any, Iterator

import numpy as np

from coopdrive.config import ConfigError, jsonable, preset_names
from coopdrive.data import schema as S
from coopdrive.data.emit import merge_tracks
from coopdrive.data.targets import LABEL_KEY
from coopdrive.data.sources import EpisodeSpec, ResolvedSource, register_source
from coopdrive.conventions import ROUTE_SPACING_M
from coopdrive.environment.ego_status import ego_speed_mps
from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.policies import load_agent_spec, make_agent
from coopdrive.policies.team import PolicyTeam
from coopdrive.scenario import load_scenario
from coopdrive.v2x.send_path import ReplayContext, RsuSite, rsu_source_id, track_list


@functools.lru_cache(maxsize=4)
def _cached_env(scenario: str, overrides: tuple[str, ...], expert_labels: bool = False) -> CoopDriveEnv:
    """One env per worker process and scenario (building one costs ~0.3 s); with
    ``expert_labels`` the privileged expert plans beside the egos (``infos[ego]["expert_plan"]``)."""
    expert = make_agent("expert", role="ego").env_expert() if expert_labels else None
    return CoopDriveEnv(scenario, overrides=overrides, expert=expert)


@dataclass(frozen=True)
class EnvEpisodeSource:
    """Runs one logged episode per spec (picklable: workers rebuild the env lazily).

    ``expert_labels`` (DAgger): the privileged expert plans at every state the egos
    visit, and its plan, not the ego's realised future, becomes the row's target.
    """

    scenario: str
    ego: str
    rsu: str
    overrides: tuple[str, ...] = ()
    ego_overrides: tuple[str, ...] = ()
    expert_labels: bool = False

    def __call__(self, spec: EpisodeSpec) -> Iterator[dict[str, Any]]:
        env = _cached_env(self.scenario, self.overrides, self.expert_labels)
        team = PolicyTeam(env, self.ego, self.rsu, self.ego_overrides)
        obs, infos = team.reset(spec.seed)
        has_v2x = bool(env.rsu_names)
        step = 0
        while env.agents:
            actions = team.actions(obs)
            for i, name in enumerate(env.ego_names):
                if name in obs:
                    row = self._row(env, spec, step, i, name, obs[name], actions, has_v2x)
                    if self.expert_labels:
                        row[LABEL_KEY] = infos[name]["expert_plan"]
                    yield row
            obs, _, _, _, infos = env.step(actions)
            step += 1

    def _row(self, env: CoopDriveEnv, spec: EpisodeSpec, step: int, i: int, name: str, obs: dict,
             actions: dict, has_v2x: bool) -> dict[str, Any]:
        snap, row = env.snapshot, env.snapshot.ego_rows[i]
        ob = env.onboard[name]
        route = env.world.route(i)
        s = np.clip(env.progress[name] + ROUTE_SPACING_M * np.arange(S.ROUTE_AHEAD_POINTS), 0.0, route.length)
        out = {
            "scenario": spec.scenario, "seed": spec.seed, "episode": spec.episode, "step": step, "agent": name,
            "time_s": float(snap.time_s), "camera": obs["camera"], "nav": int(obs["nav"]),
            "pose_true": np.array([*snap.position[row], snap.heading[row]], dtype=np.float64),
            "pose_gnss": np.array([*ob.fix.position, ob.fix.heading], dtype=np.float64),
            "speed_mps": ego_speed_mps(snap, row), "ego_id": int(snap.ids[row]),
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
                parts.append(track_list(tracks, k, float(snap.time_s), prio))
            out.update({
                "sdsm_frames": list(ob.sdsm_frames), "v2x_tokens": obs["v2x"], "v2x_mask": obs["v2x_mask"],
                "rsu_tracks": merge_tracks(parts),
            })
        if env.map_frame is not None:
            out.update({"map_lanes": obs["map"], "map_mask": obs["map_mask"]})
        return out


def replay_context(scenario) -> dict | None:
    """What offline replay needs to rebuild a scenario's V2X path (None: ego-only)."""
    if not scenario.rsus:
        return None
    sites = tuple(RsuSite(position_m=(*r.position_m, r.mount_height_m), source_id=rsu_source_id(k).hex())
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
    return ResolvedSource(EnvEpisodeSource(scenario, ego, rsu), jsonable(resolved), "coopdrive.data.env_source",
                          replay_context(config))


def _spec_dict(spec) -> dict:
    return {"role": spec.role, "policy": spec.policy, "summary": spec.summary, "params": dataclasses.asdict(spec.params)}

