"""The multi-agent environment: a native PettingZoo ``ParallelEnv`` with ego and RSU agents.

One :meth:`CoopDriveEnv.step` is a policy step of 0.5 s. In order:

1. each RSU writes an SDSM from its confirmed tracks, the highest action priorities
   first, and the channel packs what fits the byte budget (priority 0 = not sent);
2. each ego broadcasts its BSM (from its GNSS fix); RSUs with ``map_rate_hz`` their MAP;
3. the world runs 5 frames of 0.1 s, egos tracking their new 6-waypoint plans, RSU
   sensors scanning and tracking at their scan rate;
4. the channel delivers what has arrived by the step's end; egos decode their SDSMs
   and MAPs and place them with their own GNSS pose; the cameras render;
5. rewards (each term in ``infos[agent]["term_<name>"]``), terminations and truncations.

Infos hold only numbers and arrays, with the same keys at reset and at every step, so
TorchRL's PettingZooWrapper can stack them.

Agents: ``ego_0..`` and ``rsu_0..`` as the scenario defines (``possible_agents`` fixed).
Observations, actions and the per-agent spaces are documented in docs/env.md; the RSU
layouts are in :mod:`coopdrive.layout`.
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from coopdrive.conventions import (FRAME_DT_S, MAP_LANES, MAP_POINTS, PLAN_STEPS, ROUTE_AHEAD_POINTS,
                                   ROUTE_SPACING_M)
from coopdrive.environment.context import EgoContext, VisibleObjects
from coopdrive.environment.ego_status import EGO_STATUS_DIM, ego_speed_mps, ego_status
from coopdrive.geometry import box_corners, rotate, world_to_frame, wrap_angle
from coopdrive.environment.broadcast import ego_bsm, map_message
from coopdrive.environment.checks import checked_action, checked_seed
from coopdrive.environment.onboard import Onboard
from coopdrive.environment.roadside import MAX_TRACKS, Roadside
from coopdrive.environment.seeds import episode_seeds
from coopdrive.layout import RSU_ROUTE_POINTS, EgoFeature, TrackFeature
from coopdrive.metrics.outcome import ego_done, judge_crash
from coopdrive.metrics.rewards import TERMS, TTC_HORIZON_S, comfort_terms, time_to_collision
from coopdrive.scenario import ScenarioConfig, load_scenario
from coopdrive.sensors.camera import FrontCamera
from coopdrive.sensors.ground import GroundTexture
from coopdrive.sim.render import Overlays
from coopdrive.sim.truth import Snapshot
from coopdrive.sim.world import World
from coopdrive.v2x.bsm import decode_bsm
from coopdrive.v2x.channel import Channel, FixedFrame
from coopdrive.v2x.errors import V2XError
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.tokens import TOKEN_DIM
from coopdrive.v2x.writer import sim_epoch

ACTION_LOW = np.array([-5.0, -10.0], dtype=np.float32)  # [m] per 0.5 s step: (forward, left)
ACTION_HIGH = np.array([20.0, 10.0], dtype=np.float32)  # 20 m per 0.5 s = 40 m/s, the engine's top speed
STATE_ROWS = 64  # road users in ``state()``
STATE_FEATURES = 9  # x, y, vx, vy, sin, cos, length, width, class
HIDDEN_RADIUS_M = 40.0  # [m] road users this close to an ego count for "hidden but tracked"
# Route points ahead of an ego, sampled once per step for both readers: the ego's context
# takes the first ROUTE_AHEAD_POINTS, the RSU observation the first RSU_ROUTE_POINTS
# (np.interp is elementwise, so a prefix of the longer sampling is the shorter one).
AHEAD_POINTS = max(ROUTE_AHEAD_POINTS, RSU_ROUTE_POINTS)


def _heading_steps(headings: np.ndarray) -> np.ndarray:
    """(F,) [rad] the steps between consecutive headings (F + 1,), unwrapped: equal to
    ``np.diff(np.unwrap(headings))``, without np.unwrap's dozen calls where no step
    reaches pi (then np.unwrap corrects nothing; a correction-free unwrap differs from
    the input only in the sign of a zero, which no reward term sees)."""
    steps = np.diff(headings)
    if (np.abs(steps) < np.pi).all():
        return steps
    return np.diff(np.unwrap(headings))


def _mask_space(n: int) -> spaces.Box:
    """(n,) bool, True = a real entry: masks reach the planner as the bool it takes."""
    return spaces.Box(0, 1, (n,), np.bool_)


class CoopDriveEnv(ParallelEnv):
    """``coopdrive.parallel_env(scenario, **overrides)`` builds one; see the module doc.

    Keyword options: ``render_mode`` ("rgb_array" or None); ``observe_speed`` (add the
    ego's true speed to its observation; off by default, as in the paper, to avoid the
    kinematic shortcut); ``observe_ego_status`` (add ``ego_status``, the ego's [speed,
    acceleration] as odometry gives them, defined in :mod:`.ego_status`; off by default
    for the same reason); ``expert`` (a privileged planner with ``plan(world, i, snap)``
    whose plan goes into ``infos[ego]["expert_plan"]``); ``overrides`` (``--set``
    strings for the scenario).
    """

    metadata = {"name": "coopdrive_v0", "render_modes": ["rgb_array"], "render_fps": 2, "is_parallelizable": True}

    def __init__(self, scenario: str | ScenarioConfig = "intersection-occluded", *, render_mode: str | None = None,
                 observe_speed: bool = False, observe_ego_status: bool = False, expert=None,
                 overrides: tuple[str, ...] = ()):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r} is not supported; use 'rgb_array' or None")
        self.scenario = scenario if isinstance(scenario, ScenarioConfig) else load_scenario(scenario, overrides)
        sc = self.scenario
        self.render_mode = render_mode
        self.observe_speed = observe_speed
        self.observe_ego_status = observe_ego_status
        self.expert = expert
        self.world = World(sc)
        self.ego_names = sc.ego_names
        self.rsu_names = sc.rsu_names
        self.possible_agents = [*self.ego_names, *self.rsu_names]
        self.agents: list[str] = []
        self.origin = GeoOrigin(*sc.world.geo_origin_deg, sc.world.geo_origin_alt_m)
        epoch = sim_epoch(sc.sdsm)
        self.texture = GroundTexture(self.world.ground_map, sc.camera.ground_resolution_m)
        self.onboard = {n: Onboard(n, sc.gnss, sc.tokens, self.origin, epoch, sc.egos[i].size_m[:2])
                        for i, n in enumerate(self.ego_names)}
        self.roadside = {n: Roadside(n, k, cfg, sc.tracker, sc.sdsm, self.origin, self.world.occluders)
                         for k, (n, cfg) in enumerate(zip(self.rsu_names, sc.rsus))}
        self.map_frame = map_message(self.world.lane_map, self.origin) if sc.map_rate_hz > 0 and sc.rsus else None
        self._obs_spaces = {a: self._observation_space(a) for a in self.possible_agents}
        self._act_spaces = {a: self._action_space(a) for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, (STATE_ROWS, STATE_FEATURES), np.float32)
        self.snapshot: Snapshot | None = None

    # ------------------------------------------------------------------ spaces
    def _observation_space(self, agent: str) -> spaces.Dict:
        sc = self.scenario
        if agent in self.ego_names:
            c = sc.camera
            keys = {
                "camera": spaces.Box(0, 255, (2, 3, c.height, c.width), np.uint8),
                "nav": spaces.Discrete(3),
                "v2x": spaces.Box(-np.inf, np.inf, (sc.tokens.max_tokens, TOKEN_DIM), np.float32),
                "v2x_mask": _mask_space(sc.tokens.max_tokens),
                "map": spaces.Box(-np.inf, np.inf, (MAP_LANES, MAP_POINTS, 2), np.float32),
                "map_mask": _mask_space(MAP_LANES),
            }
            if self.observe_speed:
                keys["speed"] = spaces.Box(0.0, 40.0, (1,), np.float32)
            if self.observe_ego_status:
                keys["ego_status"] = spaces.Box(np.array([0.0, -np.inf], np.float32), np.full(EGO_STATUS_DIM, np.inf,
                                                np.float32), (EGO_STATUS_DIM,), np.float32)
            return spaces.Dict(keys)
        e = len(self.ego_names)
        return spaces.Dict({
            "tracks": spaces.Box(-np.inf, np.inf, (MAX_TRACKS, len(TrackFeature)), np.float32),
            "tracks_mask": _mask_space(MAX_TRACKS),
            "egos": spaces.Box(-np.inf, np.inf, (e, len(EgoFeature)), np.float32),
            "egos_mask": _mask_space(e),
            "routes": spaces.Box(-np.inf, np.inf, (e, RSU_ROUTE_POINTS, 2), np.float32),
        })

    def _action_space(self, agent: str) -> spaces.Box:
        if agent in self.ego_names:
            return spaces.Box(np.tile(ACTION_LOW, (PLAN_STEPS, 1)), np.tile(ACTION_HIGH, (PLAN_STEPS, 1)),
                              dtype=np.float32)
        return spaces.Box(0.0, 1.0, (MAX_TRACKS,), np.float32)

    def observe_odometry(self) -> None:
        """Add ``ego_status`` to the egos' observations from the next one on (what a
        policy whose planner reads odometry asks for; :class:`PolicyTeam` calls it)."""
        if not self.observe_ego_status:
            self.observe_ego_status = True
            self._obs_spaces = {a: self._observation_space(a) for a in self.possible_agents}

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]  # built once in __init__: the same object every call

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict | None = None):
        seeds = episode_seeds(checked_seed(seed))
        self.snapshot = self.world.reset(seeds.world_int())
        self.rng_sense = np.random.default_rng(seeds.sense)
        self.rng_gnss = np.random.default_rng(seeds.gnss)
        self.rng_camera = np.random.default_rng(seeds.camera)
        self.channel = Channel(self.scenario.channel, np.random.default_rng(seeds.radio))
        self.agents = list(self.possible_agents)
        self.done_egos: set[str] = set()
        self.crashed: set[str] = set()  # egos whose collision was already rewarded
        self.ttc = {n: TTC_HORIZON_S for n in self.ego_names}  # [s] each ego's latest time to collision
        self.bsm_count = 0
        self.last_map_s = -np.inf
        self.delivered: list[tuple[np.ndarray, np.ndarray]] = []
        occluders = self.world.occluders
        for ob in self.onboard.values():
            ob.reset(FrontCamera(self.scenario.camera, self.texture, occluders), self.rng_gnss)
        for rs in self.roadside.values():
            rs.reset(occluders)
            rs.scan(self.snapshot, self.rng_sense)
        self._statuses = self._ego_statuses()
        self.progress = {n: self._statuses[i].progress_m for i, n in enumerate(self.ego_names)}
        self._ahead: dict[int, tuple[float, np.ndarray]] = {}  # ego index -> (progress [m], route points ahead)
        self.motion = {n: [self._speed_heading(i)] for i, n in enumerate(self.ego_names)}
        # (this policy step's speed, the previous step's) per ego [m/s]: its ego status
        self.ego_speeds = {n: (ego_speed_mps(self.snapshot, self.snapshot.ego_rows[i]), None)
                           for i, n in enumerate(self.ego_names)}
        self._sense_egos()
        obs = {a: self._observe(a) for a in self.agents}
        infos = {a: self._info(a, dict.fromkeys(TERMS, 0.0), 0) for a in self.agents}
        return obs, infos

    # ------------------------------------------------------------------ step
    def step(self, actions: dict[str, Any]):
        if self.snapshot is None:
            raise RuntimeError("step() called before reset(); call reset() first")
        if not self.agents:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            dead = [a for a in unknown if a in self.possible_agents]
            why = f" ({dead} already left the episode)" if dead else ""
            raise KeyError(f"actions for unknown agents {unknown}{why}; live agents: {self.agents}")
        missing = sorted(set(self.agents) - set(actions))
        if missing:
            raise KeyError(f"no action for live agents {missing}")
        plans = [np.zeros((PLAN_STEPS, 2)) for _ in self.ego_names]  # finished egos brake to a stop
        for i, name in enumerate(self.ego_names):
            if name in actions:
                plans[i] = self._checked(name, actions[name])
        priorities = {n: self._checked(n, actions[n]) for n in self.rsu_names if n in actions}
        t0 = self.world.time_s
        sent_bytes = self._transmit(t0, priorities)

        def on_frame(snap: Snapshot) -> None:
            frame = int(round(snap.time_s / FRAME_DT_S))
            for rs in self.roadside.values():
                every = max(1, int(round(1.0 / (rs.config.scan_rate_hz * FRAME_DT_S))))
                if frame % every == 0:
                    rs.scan(snap, self.rng_sense)
            for i, name in enumerate(self.ego_names):
                self.motion[name].append(self._speed_heading(i))

        for name in self.ego_names:
            self.motion[name] = self.motion[name][-1:]
        self.snapshot = self.world.step(plans, on_frame=on_frame)
        t1 = self.world.time_s
        for i, name in enumerate(self.ego_names):
            v = ego_speed_mps(self.snapshot, self.snapshot.ego_rows[i])
            self.ego_speeds[name] = (v, self.ego_speeds[name][0])
        self._statuses = self._ego_statuses()
        self._receive(t1)
        self._sense_egos()
        return self._outcome(sent_bytes)

    def _checked(self, agent: str, action: Any) -> np.ndarray:
        """The action as float64, checked by :func:`.checks.checked_action`; out-of-range
        clamped with a warning (every finite action is legal)."""
        space = self._act_spaces[agent]
        a = checked_action(agent, action, space)
        clipped = np.clip(a, space.low, space.high)
        if not np.array_equal(clipped, a):
            warnings.warn(f"action of {agent} outside its space was clamped to [{space.low.min()}, "
                          f"{space.high.max()}]", RuntimeWarning, stacklevel=3)
        return clipped

    def _transmit(self, now: float, priorities: dict[str, np.ndarray]) -> dict[str, int]:
        """SDSMs (and MAPs) from the RSUs, BSMs from the egos; bytes each RSU sent."""
        ego_xy = {n: self.snapshot.position[self.snapshot.ego_rows[i]] for i, n in enumerate(self.ego_names)
                  if n not in self.done_egos}
        rsu_xy = {n: rs.position for n, rs in self.roadside.items()}
        map_due = self.map_frame is not None and now - self.last_map_s >= 1.0 / self.scenario.map_rate_hz - 1e-9
        if map_due:
            self.last_map_s = now
        sent = {}
        for name, rs in self.roadside.items():
            # A MAP goes on a link of its own ("rsu_0:map"): J2735 sends it beside the SDSMs.
            before = self.channel.bytes_sent(name) + self.channel.bytes_sent(f"{name}:map")
            rs.send(now, priorities.get(name, np.zeros(MAX_TRACKS)), self.channel, ego_xy)
            if map_due:
                self.channel.send(now, f"{name}:map", FixedFrame(self.map_frame), rs.position, ego_xy)
            sent[name] = self.channel.bytes_sent(name) + self.channel.bytes_sent(f"{name}:map") - before
        for i, name in enumerate(self.ego_names):
            if name in self.done_egos or not rsu_xy:
                continue
            fix = self.onboard[name].fix
            _, _, speed = self.world.ego_pose(i)
            frame = ego_bsm(i, self.bsm_count, now, fix.position, fix.heading, speed,
                            *self.scenario.egos[i].size_m[:2], self.origin, fix.position_sigma_m)
            self.channel.send(now, name, FixedFrame(frame), fix.position, rsu_xy)
        self.bsm_count += 1
        return sent

    def _receive(self, now: float) -> None:
        self.delivered = []
        for name, ob in self.onboard.items():
            deliveries = self.channel.deliver(now, name)
            ob.receive(now, deliveries)
            row = self.snapshot.ego_rows[self.ego_names.index(name)]
            self.delivered += [(self.roadside[d.sender.split(":")[0]].position, self.snapshot.position[row])
                               for d in deliveries if d.sender.split(":")[0] in self.roadside]
        for name, rs in self.roadside.items():
            for d in self.channel.deliver(now, name):
                try:
                    bsm = decode_bsm(d.frame)
                except V2XError:
                    continue
                e = self.origin.geodetic_to_enu(bsm.lat_deg, bsm.lon_deg, 0.0)
                rs.ego_bsm[d.sender] = (d.arrival_s, bsm, np.array([float(e[0]), float(e[1])]))

    def _ego_statuses(self) -> list:
        """Every ego's :class:`~coopdrive.sim.ego.EgoStatus` now (route projection: computed
        once per step, read by the outcome, the observations and the infos)."""
        return [self.world.ego_status(i) for i in range(len(self.ego_names))]

    def _sense_egos(self) -> None:
        for i, name in enumerate(self.ego_names):
            self.onboard[name].sense(self.snapshot, self.snapshot.ego_rows[i], self.rng_gnss)

    def _speed_heading(self, i: int) -> tuple[float, float]:
        _, heading, speed = self.world.ego_pose(i)
        return speed, heading

    # ------------------------------------------------------------------ outcome
    def _outcome(self, sent_bytes: dict[str, int]):
        rw = self.scenario.rewards
        rewards, terms_of, terminations, truncations = {}, {}, {}, {}
        timeout = self.world.done
        for i, name in enumerate(self.ego_names):
            if name not in self.agents:
                continue
            status = self._statuses[i]
            row = self.snapshot.ego_rows[i]
            speeds, headings = (np.array(v) for v in zip(*self.motion[name]))
            yaw = _heading_steps(headings) / FRAME_DT_S
            jerk, lateral = comfort_terms(speeds, yaw, FRAME_DT_S)
            ttc = time_to_collision(self.snapshot, row)
            self.ttc[name] = ttc
            new_crash, blamed = judge_crash(self.snapshot, row, status, name in self.crashed)
            if status.crashed:
                self.crashed.add(name)
            terms = {
                "progress": status.progress_m - self.progress[name],
                "collision": float(new_crash),
                "at_fault": float(blamed),
                "off_road": float(status.off_road),
                "jerk": jerk,
                "lateral_accel": lateral,
                "ttc": max(0.0, 1.0 - ttc / rw.ttc_threshold_s),
            }
            self.progress[name] = status.progress_m
            terms_of[name] = terms
            rewards[name] = rw.weighted(terms)
            terminations[name] = ego_done(status)
            truncations[name] = bool(timeout and not terminations[name])
        live = [n for n in terms_of]
        team = float(np.mean([rewards[n] for n in live])) if live else 0.0
        episode_over = timeout or all(terminations.get(n, True) for n in self.ego_names if n in self.agents)
        for name in self.rsu_names:
            terms_of[name] = {"team": team, "bytes": float(sent_bytes.get(name, 0))}
            rewards[name] = team - rw.price_per_byte * sent_bytes.get(name, 0)
            terminations[name] = bool(episode_over and not timeout)
            truncations[name] = bool(timeout)
        obs = {a: self._observe(a) for a in self.agents}
        infos = {a: self._info(a, terms_of[a], sent_bytes.get(a, 0)) for a in self.agents}
        self.done_egos |= {n for n in self.ego_names if terminations.get(n) or truncations.get(n)}
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        return obs, rewards, terminations, truncations, infos

    def _observe(self, agent: str) -> dict[str, np.ndarray]:
        if agent in self.onboard:
            i = self.ego_names.index(agent)
            speed = self.world.ego_pose(i)[2] if self.observe_speed else None
            obs = self.onboard[agent].observation(self.snapshot, int(self._statuses[i].nav), speed)
            if self.observe_ego_status:
                obs["ego_status"] = ego_status(*self.ego_speeds[agent])  # (2,) float32
            return obs
        routes = np.array([self._route_ahead(i)[:RSU_ROUTE_POINTS] for i in range(len(self.ego_names))])
        return self.roadside[agent].observation(self.world.time_s, self.ego_names, routes.reshape(-1, RSU_ROUTE_POINTS, 2))

    def _route_ahead(self, i: int) -> np.ndarray:
        """(AHEAD_POINTS, 2) world points every ROUTE_SPACING_M along ego i's route from its
        current arc length (clamped to the route): its intent for the RSUs, its route for
        its context. Sampled once per progress value: the RSU observation and the ego's
        context of a step share one sampling."""
        s0 = self.progress[self.ego_names[i]]
        cached = self._ahead.get(i)
        if cached is None or cached[0] != s0:
            route = self.world.route(i)
            pts, _ = route.pose_at(np.clip(s0 + ROUTE_SPACING_M * np.arange(AHEAD_POINTS), 0.0, route.length))
            cached = self._ahead[i] = (s0, pts)
        return cached[1]

    def _info(self, agent: str, terms: dict[str, float], sent: int) -> dict[str, Any]:
        """Per-agent info; the same keys at reset and every step (TorchRL drops keys that
        appear only in step)."""
        if agent in self.roadside:
            stats = self.channel.link(agent).stats
            return {"term_team": float(terms.get("team", 0.0)), "term_bytes": float(terms.get("bytes", 0.0)),
                    "bytes_sent": int(sent), "bytes_sent_total": int(stats.bytes_sent),
                    "messages_sent": int(stats.messages_sent)}
        i = self.ego_names.index(agent)
        status = self._statuses[i]
        hidden, hidden_tracked = self._hidden_counts(i)
        info = {
            **{f"term_{k}": float(terms[k]) for k in TERMS},
            "bytes_received": int(self.onboard[agent].bytes_received_step),
            "bytes_received_total": int(self.channel.bytes_received(agent)),
            "hidden": hidden, "hidden_tracked": hidden_tracked,
            "ttc_s": float(min(self.ttc[agent], TTC_HORIZON_S)),  # capped at the projection horizon
            "crashed": bool(status.crashed), "off_road": bool(status.off_road), "arrived": bool(status.arrived),
            "progress_m": float(status.progress_m), "route_length_m": float(status.route_length_m),
        }
        if self.expert is not None:
            info["expert_plan"] = np.asarray(self.expert.plan(self.world, i, self.snapshot), dtype=np.float32)
        return info

    def _hidden_counts(self, i: int) -> tuple[int, int]:
        """Road users within HIDDEN_RADIUS_M of ego i that its camera does not see, and
        how many of those some RSU tracks (privileged: for metrics only)."""
        snap, row = self.snapshot, self.snapshot.ego_rows[i]
        near = np.hypot(*(snap.position - snap.position[row]).T) <= HIDDEN_RADIUS_M
        near[row] = False
        visible = self.onboard[self.ego_names[i]].visible
        hidden_ids = snap.ids[near & ~visible[: len(snap)]].tolist()
        if not hidden_ids:
            return 0, 0
        tracked_ids = set()
        for rs in self.roadside.values():
            t = rs.confirmed()
            if t is not None:
                tracked_ids.update(x for x in t.truth_id.tolist() if x >= 0)  # < 0: a false alarm's track
        return len(hidden_ids), sum(1 for x in hidden_ids if x in tracked_ids)

    def ego_context(self, agent: str, privileged: bool = False) -> EgoContext:
        """What a scripted policy for ``agent`` may know (see :mod:`.context`); the
        ground truth only with ``privileged`` (the expert)."""
        if agent not in self.onboard:
            raise KeyError(f"{agent!r} is not an ego; egos are {list(self.ego_names)}")
        i = self.ego_names.index(agent)
        snap, row, ob = self.snapshot, self.snapshot.ego_rows[i], self.onboard[agent]
        route = self.world.route(i)
        s0 = self.progress[agent]
        pts = self._route_ahead(i)[:ROUTE_AHEAD_POINTS]
        fix = ob.fix
        heading = float(snap.heading[row])
        seen = np.flatnonzero(ob.visible[: len(snap)])
        visible = VisibleObjects(
            ids=snap.ids[seen], classes=snap.classes[seen],
            position=world_to_frame(snap.position[seen], snap.position[row], heading),
            velocity=rotate(snap.velocity[seen], -heading),
            heading=wrap_angle(snap.heading[seen] - heading),
            length=snap.length[seen], width=snap.width[seen],
        )
        cfg = self.scenario.egos[i]
        return EgoContext(
            route=world_to_frame(pts, fix.position, fix.heading), route_end_m=float(route.length - s0),
            speed_mps=float(self.world.ego_pose(i)[2]), speed_limit_mps=self.scenario.world.speed_limit_mps,
            length_m=float(cfg.size_m[0]), width_m=float(cfg.size_m[1]), visible=visible,
            world=self.world if privileged else None, index=i if privileged else -1,
            snapshot=snap if privileged else None,
        )

    # ------------------------------------------------------------------ state, render
    def state(self) -> np.ndarray:
        """(64, 9) float32 ground truth of the road users nearest the first ego:
        x, y [m], vx, vy [m/s], sin, cos of heading, length, width [m], class."""
        snap = self.snapshot
        out = np.zeros((STATE_ROWS, STATE_FEATURES), np.float32)
        order = np.argsort(np.hypot(*(snap.position - snap.position[snap.ego_rows[0]]).T), kind="stable")
        order = order[:STATE_ROWS]
        out[: len(order)] = np.column_stack([
            snap.position[order], snap.velocity[order], np.sin(snap.heading[order]), np.cos(snap.heading[order]),
            snap.length[order], snap.width[order], snap.classes[order]])
        return out

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array'")
            return None
        snap = self.snapshot
        seen = {n: snap.ids[np.flatnonzero(ob.visible[: len(snap)])] for n, ob in self.onboard.items()}
        tracks = []
        for rs in self.roadside.values():
            t = rs.confirmed()
            if t is not None and len(t):
                tracks.append(box_corners(t.position, t.heading, t.length, t.width))
        return self.world.render(Overlays(seen=seen, tracks=tracks, messages=self.delivered))

    def close(self) -> None:
        self.agents = []
