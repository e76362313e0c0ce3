"""Traffic regulation: every frame, where each vehicle of the world must stop.

The rules themselves (who yields to whom, how far a crosswalk's stop line lies, how far
a vehicle may roll toward someone standing in its way) are :mod:`coopdrive.sim.rules`'s
pure functions; this module applies them to the world's vehicles and writes the result
onto each one: ``yield_stop_s``, ``stop_hard``, ``crosswalk_gap``, ``yield_gap`` and
``stop_gap``. Traffic brakes for ``stop_gap``; egos only carry it (``EgoVehicle.stop_gap``)
as a hint for scripted drivers, their policy decides.
"""

from __future__ import annotations

import math

import numpy as np

from coopdrive.conventions import STANDING_MPS, STOP_JAM_M
from coopdrive.geometry import box_corners, wrap_angle
from coopdrive.sim import rules
from coopdrive.sim.routes import RouteSet
from coopdrive.sim.traffic import next_road_of

WATCH_CROSSING_DEG = 30.0  # [deg] an ego heading this far off a vehicle's heading crosses its path
_WATCH_CROSSING_RAD = float(np.deg2rad(WATCH_CROSSING_DEG))  # [rad], converted once


class TrafficRegulation:
    """The regulation of one :class:`~coopdrive.sim.world.World`, with the one piece of
    state it carries from check to check: the latest right-of-way decisions."""

    def __init__(self, world):
        self.world = world
        self.yields: frozenset = frozenset()  # (yielder uid, other uid) of the latest right-of-way check
        self._intervals: tuple[np.ndarray, np.ndarray] | None = None  # (vehicle uids, their crosswalks)
        self._routes: tuple[np.ndarray, RouteSet] | None = None  # (vehicle uids, their routes)

    def reset(self) -> None:
        self.yields = frozenset()
        self._intervals = None  # uids start again at 0 in the next episode
        self._routes = None

    def right_of_way(self) -> None:
        """Right-of-way stop points (every 0.5 s): ``yield_stop_s`` and ``stop_hard`` of
        every vehicle, from :func:`rules.right_of_way`."""
        world = self.world
        vs = world.road.vehicles
        if len(vs) < 2:
            return
        va = world._vehicle_arrays()
        stop, hard, self.yields = rules.right_of_way(
            routes=self._route_set(), progress=np.array([v.route_progress for v in vs]),
            speed=va.speed, position=va.xy, heading=va.heading, length=va.size[:, 0], width=va.size[:, 1],
            priority=np.array([v.lane.priority for v in vs]), road_key=[v.lane_index[:2] for v in vs],
            next_key=[next_road_of(v, v.lane_index) for v in vs], uid=va.uid, previous=self.yields,
        )
        for v, s, h in zip(vs, stop.tolist(), hard.tolist()):  # Python floats and bools
            if math.isfinite(s) and not h:
                s = float(self._before_crosswalk(v, s, v.route_progress + v.LENGTH / 2))
            v.yield_stop_s, v.stop_hard = s, h

    def _before_crosswalk(self, v, stop_s: float, front: float) -> float:
        """A right-of-way stop point (front bumper, route arc length [m]) moved back to
        before a crosswalk that the standing vehicle would cover: a car yielding at the
        junction edge otherwise waits on the crosswalk, where people walk into it. Left
        as it is once the bumper is already onto that crosswalk (backing up is no option)."""
        for _, entry, exit_ in self.world.routes.crosswalks(*v.cw_key):
            line = entry - rules.CROSSWALK_MARGIN_M
            if stop_s > line and stop_s - v.LENGTH - STOP_JAM_M < exit_ and front <= line + 0.5:
                return min(stop_s, line)
        return stop_s

    def stop_gaps(self) -> None:
        """Where each vehicle must stop: crosswalks in use and right-of-way points."""
        world = self.world
        vs = world.road.vehicles
        if not vs:
            return
        state = np.array([(v.route_progress, v.LENGTH, v.yield_stop_s, v.stop_hard) for v in vs], dtype=np.float64)
        front = state[:, 0] + state[:, 1] / 2
        if world.layout.crosswalks and world.scenario.traffic.crosswalk_yield:
            on, ready = world.vrus.crosswalk_state()
            cw = rules.crosswalk_gaps(front, world._vehicle_arrays().speed, self._crosswalk_intervals(), on, ready)
        else:
            cw = np.full(len(vs), np.inf)
        y = state[:, 2] - front
        # past its stop point it is in the conflict already: clear the junction rather
        # than park in the crossing path (slow or not); a hard stop (someone standing
        # in its way) is never skipped
        committed = (y < -rules.PAST_STOP_M) & (state[:, 3] == 0.0)
        yield_gap = np.where(committed, np.inf, np.maximum(y, 0.0))
        stop_gap = np.minimum(cw, yield_gap)
        for v, g, yg, sg in zip(vs, cw.tolist(), yield_gap.tolist(), stop_gap.tolist()):
            v.crosswalk_gap, v.yield_gap, v.stop_gap = g, yg, sg

    def _route_set(self) -> RouteSet:
        """The routes of ``road.vehicles``, one row each; rebuilt when the vehicles change."""
        uid = self.world._vehicle_arrays().uid
        if self._routes is None or not np.array_equal(self._routes[0], uid):
            self._routes = (uid, RouteSet([v.itinerary for v in self.world.road.vehicles]))
        return self._routes[1]

    def _crosswalk_intervals(self) -> np.ndarray:
        """(V, K, 3) the crosswalks along each vehicle's route, padded with id -1 (the
        ``intervals`` of :func:`rules.crosswalk_gaps`); rebuilt when the vehicles change."""
        uid = self.world._vehicle_arrays().uid
        if self._intervals is None or not np.array_equal(self._intervals[0], uid):
            vs = self.world.road.vehicles
            ivs = [self.world.routes.crosswalks(*v.cw_key) for v in vs]
            padded = np.full((len(vs), max(len(iv) for iv in ivs), 3), -1.0)
            for r, iv in enumerate(ivs):
                padded[r, :len(iv)] = iv
            self._intervals = (uid, padded)
        return self._intervals[1]

    def watch_egos(self) -> None:
        """Every frame, traffic checks that no ego stands in its way within braking
        distance, and brakes hard (``stop_hard``) to stop short of it, or does not move
        off into it. The right-of-way check does this for everyone every 0.5 s; egos get it
        each frame because they follow a policy, not the rules, and can stop anywhere
        between two checks. Watched: slow egos, and egos crossing its path at any speed
        (a following one is IDM's business)."""
        world = self.world
        if not world.egos or not world.traffic:
            return
        va = world._vehicle_arrays()
        first = len(world.egos)  # road.vehicles = egos, then traffic
        e_xy = va.xy[:first]
        speed = np.maximum(va.speed[first:], 0.0)  # (T,)
        length = va.size[first:, 0]
        reach = speed ** 2 / (2 * rules.WATCH_BRAKE) + rules.WATCH_MARGIN_M + 0.5 * length + 5.0
        dist = np.hypot(*(e_xy[None] - va.xy[first:, None]).transpose(2, 0, 1))  # (T, E)
        near = dist < reach[:, None]
        if not near.any():  # most frames: no ego within anyone's braking reach, nothing to watch
            return
        e_head = va.heading[:first]
        e_slow = va.speed[:first] < STANDING_MPS
        width = va.size[first:, 1]
        crossing = np.abs(wrap_angle(e_head[None] - va.heading[first:, None])) > _WATCH_CROSSING_RAD
        watched = near & (e_slow[None] | crossing)  # (T, E): the only pairs worth a path test
        rows = [k for k in np.flatnonzero(watched.any(axis=1)).tolist() if not world.traffic[k].crashed]
        if not rows:
            return
        near = [world.traffic[k] for k in rows]
        e_box = box_corners(e_xy, e_head, va.size[:first, 0], va.size[:first, 1])
        gaps = rules.distances_to_standing(self._route_set().subset(np.array(rows, dtype=np.int64) + first),
                                           np.array([v.route_progress for v in near]), speed[rows], length[rows],
                                           width[rows], e_box, watched[rows])
        for v, gap in zip(near, gaps.tolist()):
            if np.isfinite(gap):
                v.stop_gap = min(v.stop_gap, gap)
                v.stop_hard = True
