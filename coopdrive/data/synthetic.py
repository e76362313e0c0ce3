"""A synthetic episode source: small, seeded, deterministic, no simulator.

It exists to exercise the log layer end to end without the env (tests, the collection
benchmark, trying the pipeline): it follows the row contract exactly, with the real
V2X path for the V2X columns (:class:`~coopdrive.v2x.send_path.V2xPath`: tracks ->
UPER SDSM -> channel -> decoded tokens). The world is kinematic: every road user moves
at a constant speed and turn rate; the camera is a flat-shaded pinhole view of the
other users' boxes. ``step_cost_s`` burns CPU per step to stand in for the env's own
cost when measuring the writer's share and the worker scaling.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Iterator

import numpy as np

from coopdrive.conventions import STEP_DT_S
from coopdrive.data import schema as S
from coopdrive.data.sources import EpisodeSpec
from coopdrive.geometry import world_to_frame, wrap_angle
from coopdrive.v2x.send_path import ReplayContext, RsuSite, V2xPath

SIZES = {0: (4.5, 1.8, 1.5), 1: (0.5, 0.5, 1.7), 2: (1.8, 0.6, 1.7)}  # class -> (l, w, h) [m]
COLOURS = np.array([[200, 40, 40], [240, 200, 60], [60, 160, 220]], dtype=np.float64)  # per class
FOCAL_PX = 80.6  # [px] 192-px wide image, 100 deg horizontal field of view
CAMERA_HEIGHT_M = 1.5  # [m]
RSU_RANGE_M = 80.0  # [m] the synthetic RSU tracks road users this close to it


def _link_context(budget: float, latency: float) -> ReplayContext:
    from coopdrive.v2x.config import ChannelConfig, LinkConfig

    # no jitter, no loss: the channel's random draws cannot change what arrives, so a
    # replay with the logged settings reproduces the logged tokens exactly
    link = LinkConfig(budget_bytes_per_s=budget, burst_bytes=max(1, int(budget)), latency_s=latency,
                      jitter_s=0.0, loss="none", range_m=math.inf)
    return ReplayContext(rsus=(RsuSite((0.0, 0.0, 6.0), "53594e30"),), channel=ChannelConfig(default=link))


@dataclass(frozen=True)
class SyntheticSource:
    """Episodes of ``steps`` policy steps with ``egos`` egos and ``others`` road users."""

    steps: int = 12  # policy steps per episode
    egos: int = 1  # egos per episode (rows per step)
    others: int = 6  # other road users (vehicles, a pedestrian, a cyclist)
    v2x: bool = True  # an RSU with the SDSM path; False gives ego-only rows
    with_map: bool = False  # fill map_lanes / map_mask
    budget_bytes_per_s: float = 1408.0  # [B/s] the RSU link's budget
    latency_s: float = 0.1  # [s] the RSU link's latency
    step_delay_s: float = 0.0  # [s] sleep per step (lets a test interrupt a collection)
    step_cost_s: float = 0.0  # [s] CPU work per step standing in for the env's cost
    fail_episode: int = -1  # raise in this episode (error-path tests); -1 = never
    camera_shape: tuple[int, ...] = field(default=S.CAMERA_SHAPE)

    def replay_context(self) -> ReplayContext:
        return _link_context(self.budget_bytes_per_s, self.latency_s)

    def config(self) -> dict[str, Any]:
        """The 'resolved presets' of this source, for the manifest."""
        return {"source": "synthetic", "steps": self.steps, "egos": self.egos, "others": self.others,
                "v2x": self.v2x, "with_map": self.with_map, "budget_bytes_per_s": self.budget_bytes_per_s,
                "latency_s": self.latency_s}

    def __call__(self, spec: EpisodeSpec) -> Iterator[dict[str, Any]]:
        rng = np.random.default_rng(spec.seed)
        world = _World(rng, self.egos, self.others)
        path = None
        if self.v2x:
            path = V2xPath(self.replay_context(), rng=np.random.default_rng([spec.seed, 1]))
        previous: dict[int, np.ndarray] = {}
        for step in range(self.steps):
            if step == 3 and spec.episode == self.fail_episode:
                raise RuntimeError(f"synthetic failure in episode {spec.episode}")
            t = step * STEP_DT_S
            _spend(self.step_delay_s, self.step_cost_s)
            truth = world.truth()
            tracks = world.rsu_tracks(rng, t) if self.v2x else None
            egos_xy = {f"ego_{i}": world.pos[i] for i in range(self.egos)}
            if path is not None:
                path.send(t, 0, tracks, egos_xy)
            for i in range(self.egos):
                pose = np.array([world.pos[i, 0], world.pos[i, 1], world.heading[i]])
                gnss = pose + rng.normal(0.0, [0.05, 0.05, 0.005])
                frame = world.render(i, self.camera_shape)
                camera = np.stack([previous.get(i, frame), frame])
                previous[i] = frame
                row: dict[str, Any] = {
                    "scenario": spec.scenario, "seed": spec.seed, "episode": spec.episode, "step": step,
                    "agent": f"ego_{i}", "time_s": t, "camera": camera, "nav": world.nav(i),
                    "pose_true": pose, "pose_gnss": gnss, "speed_mps": float(world.speed[i]),
                    "ego_id": int(world.ids[i]), "ego_size": np.array(SIZES[0][:2], np.float32),
                    "route": world.route(i), "drivable_ref": S.drivable_ref(spec.scenario, spec.seed),
                    "truth": truth,
                }
                if path is not None:
                    frames, tok = path.receive(t, f"ego_{i}", gnss)
                    row.update(sdsm_frames=frames, v2x_tokens=tok.tokens, v2x_mask=tok.mask, rsu_tracks=tracks)
                if self.with_map:
                    row["map_lanes"], row["map_mask"] = _lanes_in_ego_frame(gnss)
                yield row
            world.advance()


def _spend(sleep_s: float, cpu_s: float) -> None:
    if sleep_s > 0:
        time.sleep(sleep_s)
    if cpu_s > 0:
        end = time.perf_counter() + cpu_s
        a = np.ones(64)
        while time.perf_counter() < end:
            a = np.sqrt(a + 1.0)  # busy work the OS schedules like the env's numpy code


class _World:
    """Constant speed and turn rate kinematics for egos (rows 0..E-1) and the others."""

    def __init__(self, rng: np.random.Generator, egos: int, others: int) -> None:
        n = egos + others
        self.egos = egos
        self.ids = np.concatenate([np.arange(1, egos + 1), 100 + np.arange(others)]).astype(np.int64)
        cls = np.zeros(n, dtype=np.int8)
        if others >= 2:
            cls[egos] = 1  # one pedestrian
            cls[egos + 1] = 2  # one cyclist
        self.classes = cls
        self.pos = np.zeros((n, 2))
        self.pos[:egos] = np.stack([-35.0 - 12.0 * np.arange(egos), -1.75 - 3.5 * np.arange(egos)], -1)
        self.pos[egos:] = rng.uniform(-50.0, 50.0, (others, 2))
        self.heading = np.concatenate([rng.normal(0.0, 0.05, egos), rng.uniform(-np.pi, np.pi, others)])
        speed = rng.uniform(3.0, 10.0, n)
        speed[cls == 1] = rng.uniform(1.0, 1.6, int((cls == 1).sum()))
        speed[cls == 2] = rng.uniform(3.0, 5.0, int((cls == 2).sum()))
        self.speed = speed
        self.yaw_rate = rng.uniform(-0.15, 0.15, n)  # [rad/s]
        self.size = np.array([SIZES[int(c)] for c in cls])  # (n, 3)

    def truth(self) -> dict[str, np.ndarray]:
        return {"ids": self.ids.copy(), "classes": self.classes.copy(), "position": self.pos.copy(),
                "heading": self.heading.copy(), "length": self.size[:, 0].copy(),
                "width": self.size[:, 1].copy(), "speed": self.speed.copy()}

    def advance(self) -> None:
        mid = self.heading + 0.5 * self.yaw_rate * STEP_DT_S
        self.pos = self.pos + STEP_DT_S * self.speed[:, None] * np.stack([np.cos(mid), np.sin(mid)], -1)
        self.heading = wrap_angle(self.heading + self.yaw_rate * STEP_DT_S)

    def nav(self, i: int) -> int:
        r = self.yaw_rate[i]
        return 0 if r > 0.05 else 2 if r < -0.05 else 1

    def route(self, i: int) -> np.ndarray:
        """(40, 2) world points 2 m apart along the ego's arc ahead."""
        s = 2.0 * np.arange(1, S.ROUTE_AHEAD_POINTS + 1)
        h = self.heading[i] + self.yaw_rate[i] / max(self.speed[i], 0.1) * s
        step = 2.0 * np.stack([np.cos(h), np.sin(h)], -1)
        return (self.pos[i] + np.cumsum(step, axis=0)).astype(np.float32)

    def rsu_tracks(self, rng: np.random.Generator, t: float) -> dict[str, np.ndarray]:
        near = np.flatnonzero(np.linalg.norm(self.pos, axis=1) <= RSU_RANGE_M)
        k = len(near)
        vel = self.speed[near, None] * np.stack([np.cos(self.heading[near]), np.sin(self.heading[near])], -1)
        ego_xy = self.pos[: self.egos]
        dist = np.min(np.linalg.norm(self.pos[near, None] - ego_xy[None], axis=-1), axis=1)
        xy = self.pos[near] + rng.normal(0.0, 0.1, (k, 2))
        v = vel + rng.normal(0.0, 0.2, (k, 2))
        return {
            "rsu": np.zeros(k, np.int8), "send_time_s": np.full(k, t), "track_id": 1000 + self.ids[near],
            "cls": self.classes[near], "x": xy[:, 0], "y": xy[:, 1], "z": np.zeros(k, np.float32),
            "vx": v[:, 0].astype(np.float32), "vy": v[:, 1].astype(np.float32),
            "heading": (self.heading[near] + rng.normal(0.0, 0.02, k)).astype(np.float32),
            "length": self.size[near, 0].astype(np.float32), "width": self.size[near, 1].astype(np.float32),
            "height": self.size[near, 2].astype(np.float32), "sigma_x": np.full(k, 0.15, np.float32),
            "sigma_y": np.full(k, 0.15, np.float32), "sigma_speed": np.full(k, 0.3, np.float32),
            "sigma_heading": np.full(k, 0.03, np.float32), "age_s": np.full(k, t + 3.0, np.float32),
            "since_update_s": np.zeros(k, np.float32), "priority": (1.0 / (1.0 + dist)).astype(np.float32),
        }

    def render(self, i: int, shape: tuple[int, ...]) -> np.ndarray:
        """(3, H, W) uint8: sky, ground, and the other users' boxes, far ones first."""
        _, _, h, w = shape
        horizon = h // 2
        img = np.empty((3, h, w), dtype=np.uint8)
        img[:, :horizon] = np.array([135, 170, 210], np.uint8)[:, None, None]
        img[:, horizon:] = np.array([90, 90, 90], np.uint8)[:, None, None]
        fwd, left = world_to_frame(self.pos, self.pos[i], float(self.heading[i])).T
        focal = FOCAL_PX * w / 192.0
        for j in np.argsort(-fwd):
            if j == i or fwd[j] < 1.0:
                continue
            col = w / 2 - focal * left[j] / fwd[j]
            half = max(1.0, focal * self.size[j, 1] / fwd[j] / 2)
            bottom = horizon + focal * CAMERA_HEIGHT_M / fwd[j]
            top = bottom - focal * self.size[j, 2] / fwd[j]
            c0, c1 = int(max(0, col - half)), int(min(w, col + half + 1))
            r0, r1 = int(max(0, top)), int(min(h, bottom + 1))
            if c0 < c1 and r0 < r1:
                shade = COLOURS[self.classes[j]] * max(0.3, 1.0 - fwd[j] / 150.0)
                img[:, r0:r1, c0:c1] = shade.astype(np.uint8)[:, None, None]
        return img


def _lanes_in_ego_frame(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eight straight lanes through the origin, in the ego frame of ``pose``, padded to 32."""
    u = np.linspace(-60.0, 60.0, S.MAP_POINTS)
    lanes = []
    for off in (-5.25, -1.75, 1.75, 5.25):
        lanes.append(np.stack([u, np.full_like(u, off)], -1))
        lanes.append(np.stack([np.full_like(u, off), u], -1))
    world = np.stack(lanes)  # (8, Np, 2)
    ego = world_to_frame(world, pose[:2], float(pose[2]))
    out = np.zeros((S.MAP_LANES, S.MAP_POINTS, 2), np.float32)
    out[: len(lanes)] = ego
    mask = np.zeros(S.MAP_LANES, bool)
    mask[: len(lanes)] = True
    return out, mask
