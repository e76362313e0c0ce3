"""PDM-Closed-style reference proposals for PDMS's ego progress (EP).

NAVSIM divides the agent's progress by that of PDM-Closed: 15 proposals, an IDM along
the route centreline for each of 5 fractions of the speed limit and 3 lateral offsets
of the centreline, each tracked and scored by the PDMS rules, the best one kept. This
module makes the proposals' reference poses (ego frame, at 0.1 s): the IDM's leader
is the nearest other road user ahead whose box reaches into the offset path, at the
same time step (the others follow their recorded future).
"""

from __future__ import annotations

import numpy as np

from coopdrive.geometry import Polyline
from coopdrive.metrics.lqr_tracker import TRACKER_DT_S
from coopdrive.metrics.pdms_scene import Scene

SPEED_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)  # [1] of the speed limit
LATERAL_OFFSETS_M = (-1.0, 0.0, 1.0)  # [m] of the centreline, left positive
IDM_HEADWAY_S = 1.5  # [s]
IDM_MIN_GAP_M = 1.0  # [m]
IDM_ACCEL_MAX = 1.5  # [m/s^2]
IDM_DECEL_MAX = 3.0  # [m/s^2]
IDM_EXPONENT = 4.0  # [1] the IDM's free-road exponent
PROPOSALS = len(SPEED_FRACTIONS) * len(LATERAL_OFFSETS_M)  # 15


def idm_accel(v: np.ndarray, v0: np.ndarray, gap: np.ndarray, dv: np.ndarray) -> np.ndarray:
    """IDM acceleration [m/s^2], clipped to [-IDM_DECEL_MAX, IDM_ACCEL_MAX]: speed ``v``,
    desired speed ``v0``, bumper gap ``gap`` [m] to the leader (inf: none) and closing
    speed ``dv`` = v - v_leader [m/s]."""
    s_star = IDM_MIN_GAP_M + np.maximum(0.0, v * IDM_HEADWAY_S + v * dv / (2 * np.sqrt(IDM_ACCEL_MAX * IDM_DECEL_MAX)))
    free = 1.0 - (v / np.maximum(v0, 1e-3)) ** IDM_EXPONENT
    interaction = np.where(np.isfinite(gap), (s_star / np.maximum(gap, 1e-2)) ** 2, 0.0)
    return np.clip(IDM_ACCEL_MAX * (free - interaction), -IDM_DECEL_MAX, IDM_ACCEL_MAX)


def proposals(scene: Scene, steps: int, dt: float = TRACKER_DT_S) -> np.ndarray:
    """(15, steps + 1, 3) reference poses [x, y, heading] of the proposals, ego frame;
    proposal p = (speed fraction p // 3, lateral offset p % 3)."""
    line = Polyline(scene.route)
    s0 = float(line.project(np.zeros((1, 2)))[0][0])
    fr = np.repeat(np.asarray(SPEED_FRACTIONS), len(LATERAL_OFFSETS_M))
    off = np.tile(np.asarray(LATERAL_OFFSETS_M), len(SPEED_FRACTIONS))
    v0 = fr * scene.speed_limit_mps
    ag = scene.agents
    n = len(ag.ids)
    if n:
        s_a, lat_a = line.project(ag.xy.reshape(-1, 2))
        s_a, lat_a = s_a.reshape(-1, n), lat_a.reshape(-1, n)  # (T+1, N)
        along = np.cos(ag.heading - line.pose_at(s_a)[1])  # (T+1, N) share of its speed along the path
    half_ego_l, half_ego_w = scene.ego_size[0] / 2, scene.ego_size[1] / 2
    s = np.full(PROPOSALS, s0)
    v = np.full(PROPOSALS, max(scene.speed_mps, 0.0))
    path_s = np.empty((PROPOSALS, steps + 1))
    path_s[:, 0] = s
    for i in range(steps):
        gap = np.full(PROPOSALS, np.inf)
        dv = np.zeros(PROPOSALS)
        if n:
            live = ag.present[i]
            reach = (np.abs(lat_a[i][None] - off[:, None]) <= half_ego_w + ag.width[None] / 2) & live[None]
            bumper = s_a[i][None] - s[:, None] - half_ego_l - ag.length[None] / 2  # (P, N)
            ahead = reach & (s_a[i][None] > s[:, None])
            cand = np.where(ahead, np.maximum(bumper, 0.0), np.inf)
            j = np.argmin(cand, axis=1)
            gap = cand[np.arange(PROPOSALS), j]
            dv = np.where(np.isfinite(gap), v - ag.speed[i, j] * along[i, j], 0.0)
        a = idm_accel(v, v0, gap, dv)
        v_next = np.maximum(0.0, v + a * dt)
        s = s + 0.5 * (v + v_next) * dt
        v = v_next
        path_s[:, i + 1] = s
    xy, heading = line.pose_at(path_s)  # (P, T+1, 2), (P, T+1)
    normal = np.stack([-np.sin(heading), np.cos(heading)], -1)
    xy = xy + off[:, None, None] * normal
    return np.concatenate([xy, heading[..., None]], axis=-1)
