"""One sample's scene for PDMS: the ego at the row's time, the others' recorded future
at 0.1 s, the route and the road, in the ego frame (x forward, y left, origin at the
ego's box centre) except the road area, which stays in the world frame.

The log records the other road users at the plan steps (0.5 s ... 3 s). PDMS simulates
at 0.1 s, so :func:`agent_timeline` fills the times between: linear in position and
heading between two recorded steps of the same road user, and before the first step
(0 ... 0.5 s) its recorded state moved back at its speed along its heading. Past 3 s
nothing is known, and nothing is tested (the plan's own horizon, unlike NAVSIM's 4 s).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from coopdrive.conventions import PLAN_DT_S, PLAN_STEPS
from coopdrive.geometry import heading_to_frame, world_to_frame, wrap_angle
from coopdrive.metrics.lqr_tracker import TRACKER_DT_S
from coopdrive.metrics.road_area import RoadArea

SIM_STEPS = int(round(PLAN_STEPS * PLAN_DT_S / TRACKER_DT_S))  # [1] 30 steps of 0.1 s = the plan's 3 s


@dataclass(frozen=True)
class Agents:
    """Other road users at the simulation times 0, 0.1, ... 3.0 s: (T+1, N) arrays, ego
    frame; ``present`` False where a user is not known at that time."""

    ids: np.ndarray  # (N,) int64
    cls: np.ndarray  # (N,) int8 ObjectClass
    length: np.ndarray  # (N,) [m]
    width: np.ndarray  # (N,) [m]
    present: np.ndarray  # (T+1, N) bool
    xy: np.ndarray  # (T+1, N, 2) [m]
    heading: np.ndarray  # (T+1, N) [rad]
    speed: np.ndarray  # (T+1, N) [m/s]


@dataclass(frozen=True)
class Scene:
    """What PDMS needs of one sample; ``pose`` [x, y, heading] is the ego's world pose
    (it carries the ego frame into the road area's world frame)."""

    pose: np.ndarray  # (3,) world
    speed_mps: float  # [m/s] the ego's speed at the row's time
    ego_size: np.ndarray  # (2,) [length, width] [m]
    route: np.ndarray  # (P, 2) [m] route centreline ahead, ego frame
    agents: Agents
    road: RoadArea  # world frame
    speed_limit_mps: float  # [m/s] the reference planner's top speed


def agent_timeline(boxes: Mapping[str, np.ndarray], pose: np.ndarray, steps: int = SIM_STEPS,
                   dt: float = TRACKER_DT_S) -> Agents:
    """:class:`Agents` from a row's ``future_boxes`` (world frame, plan steps k = 1..6)."""
    ids_all = np.asarray(boxes["id"], np.int64)
    ids, first = np.unique(ids_all, return_index=True)
    n = len(ids)
    t = dt * np.arange(steps + 1)
    present = np.zeros((steps + 1, n), bool)
    xy = np.zeros((steps + 1, n, 2))
    heading = np.zeros((steps + 1, n))
    speed = np.zeros((steps + 1, n))
    k = np.asarray(boxes["k"], np.int64)
    wxy = world_to_frame(np.stack([np.asarray(boxes["x"], np.float64), np.asarray(boxes["y"], np.float64)], -1)
                         .reshape(-1, 2), pose[:2], float(pose[2]))
    wh = np.asarray(heading_to_frame(np.asarray(boxes["heading"], np.float64), float(pose[2]))).reshape(-1)
    ws = np.asarray(boxes["speed"], np.float64)
    for j, uid in enumerate(ids):
        rows = np.flatnonzero(ids_all == uid)
        rows = rows[np.argsort(k[rows])]
        kt = PLAN_DT_S * k[rows]  # [s] the recorded times
        # before the first record: its state moved back along its heading at its speed
        r0 = rows[0]
        back = t < kt[0] - 1e-9
        if k[r0] == 1:
            lag = (kt[0] - t[back])[:, None]
            xy[back, j] = wxy[r0] - lag * ws[r0] * np.array([np.cos(wh[r0]), np.sin(wh[r0])])
            heading[back, j], speed[back, j], present[back, j] = wh[r0], ws[r0], True
        for a, b in zip(rows, rows[1:]):
            ta, tb = PLAN_DT_S * k[a], PLAN_DT_S * k[b]
            if k[b] != k[a] + 1:
                continue  # a gap: the user was not seen in between
            sel = (t >= ta - 1e-9) & (t <= tb + 1e-9)
            u = ((t[sel] - ta) / (tb - ta))[:, None]
            xy[sel, j] = (1 - u) * wxy[a] + u * wxy[b]
            heading[sel, j] = wh[a] + u[:, 0] * wrap_angle(wh[b] - wh[a])
            speed[sel, j] = (1 - u[:, 0]) * ws[a] + u[:, 0] * ws[b]
            present[sel, j] = True
        for r in rows:  # the recorded times themselves, also for a user seen once
            at = np.abs(t - PLAN_DT_S * k[r]) < 1e-9
            xy[at, j], heading[at, j], speed[at, j], present[at, j] = wxy[r], wh[r], ws[r], True
    first_rows = first
    return Agents(ids=ids, cls=np.asarray(boxes["cls"], np.int8)[first_rows],
                  length=np.asarray(boxes["length"], np.float64)[first_rows],
                  width=np.asarray(boxes["width"], np.float64)[first_rows],
                  present=present, xy=xy, heading=np.asarray(wrap_angle(heading)).reshape(steps + 1, n), speed=speed)
