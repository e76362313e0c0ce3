"""A scripted ego driver for benchmarks and tests: follow the route, keep a gap.

:class:`RouteFollower` writes plans in the planner's format ((6, 2) step-wise
displacements in the ego frame, 0.5 s apart) from ground truth: the route centreline
ahead, driven at an IDM speed profile behind the nearest road user in the ego's
corridor (anyone whose box comes within half a lane of the route ahead), back onto the
centreline from wherever the ego is. With ``obey_rules`` it also stops where the world's
traffic rules would stop a background vehicle (people on a crosswalk, a vehicle with
right of way): privileged knowledge, which is what a scripted driver is for.
"""

from __future__ import annotations

import numpy as np

from coopdrive.geometry import waypoints_to_displacements, world_to_frame
from coopdrive.conventions import FRAME_DT_S, PLAN_DT_S, PLAN_STEPS
from coopdrive.sim.truth import Snapshot

LOOK_AHEAD_M = 50.0  # [m] road users farther along the route are ignored
RETURN_S = 2.0  # [s] time to come back to the centreline
SUBSTEPS = int(round(PLAN_DT_S / FRAME_DT_S))  # [1] IDM steps per plan step (one per simulation frame)


class RouteFollower:
    """IDM along the route; parameters in SI units."""

    def __init__(self, cruise_mps: float | None = None, time_gap_s: float = 1.5, jam_m: float = 3.0,
                 accel: float = 2.0, decel: float = 3.0, corridor_m: float = 1.6, obey_rules: bool = True):
        self.cruise_mps = cruise_mps  # None = the scenario's speed limit
        self.time_gap_s, self.jam_m = time_gap_s, jam_m
        self.accel, self.decel = accel, decel
        self.corridor_m = corridor_m  # [m] half-width of the ego's corridor around the centreline
        self.obey_rules = obey_rules  # stop where the world's rules say (crosswalks, right of way)

    def plan(self, world, i: int, snapshot: Snapshot) -> np.ndarray:
        """(6, 2) displacements for ego ``i``."""
        route = world.route(i)
        row = snapshot.ego_rows[i]
        xy, heading = snapshot.position[row], float(snapshot.heading[row])
        v = float(np.hypot(*snapshot.velocity[row]))
        s0, lat0 = route.project(xy)
        v0 = self.cruise_mps or world.scenario.world.speed_limit_mps
        gap, v_lead = self._leader(route, s0, snapshot, row)
        hint = float(getattr(world.egos[i], "stop_gap", np.inf)) if self.obey_rules else np.inf
        if hint < gap:  # a crosswalk in use or a vehicle with right of way: a standing obstacle
            gap, v_lead = hint, 0.0
        s, speed, out_s = s0, v, []
        for _ in range(PLAN_STEPS):
            for _ in range(SUBSTEPS):  # IDM integrated frame by frame inside each plan step
                dt = PLAN_DT_S / SUBSTEPS
                free = 1.0 - (speed / max(v0, 0.1)) ** 4
                inter = 0.0
                if np.isfinite(gap):
                    s_star = self.jam_m + speed * self.time_gap_s + speed * (speed - v_lead) / (2 * np.sqrt(self.accel * self.decel))
                    inter = (max(s_star, 0.0) / max(gap, 0.1)) ** 2
                a = float(np.clip(self.accel * (free - inter), -2.5 * self.decel, self.accel))
                ds = max(speed * dt + 0.5 * a * dt * dt, 0.0)
                speed = max(speed + a * dt, 0.0)
                s += ds
                gap = gap - ds + v_lead * dt
            out_s.append(s)
        t = PLAN_DT_S * np.arange(1, PLAN_STEPS + 1)
        pts, head = route.pose_at(np.array(out_s))
        normal = np.stack([-np.sin(head), np.cos(head)], axis=-1)
        lat = lat0 * np.clip(1.0 - t / RETURN_S, 0.0, 1.0)
        world_pts = pts + lat[:, None] * normal
        return waypoints_to_displacements(world_to_frame(world_pts, xy, heading))

    def _leader(self, route, s0: float, snap: Snapshot, row: int) -> tuple[float, float]:
        """Gap [m] (bumper to bumper) and along-route speed [m/s] of the nearest road user
        in the corridor ahead; (inf, 0) if none."""
        others = np.array([k for k in range(len(snap)) if k != row], dtype=np.int64)
        if not len(others):
            return np.inf, 0.0
        near = np.hypot(*(snap.position[others] - snap.position[row]).T) < LOOK_AHEAD_M + 10
        best, v_best = np.inf, 0.0
        for k in others[near]:
            s, lat = route.project(snap.position[k])
            ahead = s - s0
            half = 0.5 * (snap.width[k] + snap.length[k] * abs(np.sin(snap.heading[k] - route.pose_at(s)[1])))
            if 0.0 < ahead < LOOK_AHEAD_M and abs(lat) < self.corridor_m + half:
                gap = ahead - 0.5 * (snap.length[row] + snap.length[k])
                if gap < best:
                    _, h = route.pose_at(s)
                    best = gap
                    v_best = float(max(snap.velocity[k] @ np.array([np.cos(h), np.sin(h)]), 0.0))
        return best, v_best
