"""Background traffic on highway-env's IDM/MOBIL vehicles, without its hot spots.

highway-env spends most of a step on two things the world does not need (a profile of
its step shows them): the closest-lane lookup over every lane after every vehicle step,
and the all-pairs right-of-way prediction. Here

- :class:`FastLaneMixin` replaces the lookup with a route-aware one: keep the current
  lane while the vehicle is on it, else look at its side lanes and the next lanes of
  its route, and search the whole network only when it is off all of those;
- :class:`WorldRoad` finds the vehicle ahead and behind from a per-frame index of who
  is on which lane (cached longitudinal positions), and skips highway-env's pairwise
  collision loop (the world tests collisions vectorised, sim/collisions.py);
- right of way is decided by sim/rules.py, vectorised, every 0.5 s.

IDM parameters are instance attributes set from the world's :class:`TrafficConfig`:
highway-env's intersection env assigns them on the IDMVehicle CLASS, which leaks into
every other env in the process; nothing here touches a highway-env class.
"""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle

from coopdrive.conventions import STANDING_MPS, STOP_JAM_M
from coopdrive.sim.config import TrafficConfig
from coopdrive.sim.routes import Route
from coopdrive.sim.rules import CROSSWALK_MARGIN_M

LaneIndex = tuple[str, str, int]

ON_LANE_MARGIN_M = 0.25  # [m] lateral slack before side lanes are considered
OFF_NETWORK_M = 3.0  # [m] beyond this distance from every candidate lane, search all lanes
SHORT_SUCCESSOR_M = 10.0  # [m] vehicles this far into a successor lane off the route still count as ahead
NEIGHBOUR_LATERAL_M = 1.0  # [m] highway-env's on_lane margin for neighbour search
BRAKE_MAX = 9.0  # [m/s^2] physical braking limit (dry road), used when IDM's ACC_MAX is not enough
ROUTE_END = ("<end>", "<end>")  # marker: the route ends on the lane searched
# [m] centre-to-axle distance of the bicycle model. highway-env uses half the length,
# which for a 10 m truck halves the yaw rate of a 5 m car: it swept wide through every
# turn, into cars waiting at the stop line. A rigid truck's wheelbase is ~6 m of its
# 10-12 m, so trucks steer like highway-env's cars and their box overhangs the axles.
MAX_HALF_WHEELBASE_M = 2.5


def next_road_of(vehicle, lane_index: LaneIndex):
    """The road after ``lane_index`` on the vehicle's route (ROUTE_END after its last road),
    or None when the lane is not on its route."""
    itinerary = getattr(vehicle, "itinerary", None)
    if itinerary is None:
        return None
    roads = itinerary.roads
    k = vehicle.route_k
    for j in (k, k + 1):
        if j < len(roads) and roads[j] == lane_index[:2]:
            return roads[j + 1] if j + 1 < len(roads) else ROUTE_END
    return None


class FastLaneMixin:
    """Route-aware lane tracking for highway-env vehicles (replaces ``on_state_update``).

    Keeps ``lane_s``/``lane_lat`` (position on the current lane, metres) and
    ``route_progress`` (metres along :attr:`itinerary`) for the road's neighbour index and the
    world's rules.
    """

    itinerary: Route | None = None
    route_k: int = 0
    lane_s: float = 0.0
    lane_lat: float = 0.0
    route_progress: float = 0.0

    @property
    def half_wheelbase(self) -> float:
        """[m] centre-to-axle distance of the bicycle model (see MAX_HALF_WHEELBASE_M)."""
        return min(self.LENGTH / 2, MAX_HALF_WHEELBASE_M)

    def kinematics_step(self, dt: float) -> None:
        """highway-env's ``Vehicle.step`` (the same bicycle equations and action clipping),
        in scalar math: numpy on scalars costs more than the arithmetic itself."""
        self.clip_actions()
        action = self.action
        beta = math.atan(0.5 * math.tan(action["steering"]))
        speed = self.speed
        # a Python float: lanes hand out numpy scalars, whose arithmetic is several times
        # slower than a float's for the same IEEE result
        heading = float(self.heading)
        h = heading + beta
        position = self.position
        x, y = position.tolist()
        position[0] = x + speed * math.cos(h) * dt
        position[1] = y + speed * math.sin(h) * dt
        if self.impact is not None:
            self.position += self.impact
            self.crashed = True
            self.impact = None
        self.heading = heading + speed * math.sin(beta) / self.half_wheelbase * dt
        self.speed = speed + action["acceleration"] * dt
        self.on_state_update()

    def on_state_update(self) -> None:
        if self.road is None:
            return
        lane = self.lane
        position = self.position
        s, lat = lane.local_coordinates(position)
        if not (0.0 <= s <= lane.length and abs(lat) <= lane.width_at(s) / 2 + ON_LANE_MARGIN_M):
            index = self._closest_candidate()
            if index != self.lane_index:
                self.lane_index = index
                self.lane = lane = self.road.network.get_lane(index)
                s, lat = lane.local_coordinates(position)
        self.lane_s = s = float(s)
        self.lane_lat = float(lat)
        itinerary = self.itinerary
        if itinerary is not None:
            progress, k = itinerary.progress_on_lane(self.lane_index, s, self.route_k)
            if k >= 0:
                self.route_k, self.route_progress = k, progress

    def _closest_candidate(self) -> LaneIndex:
        net: RoadNetwork = self.road.network
        cands = self.road.lane_candidates(self.lane_index)
        if self.itinerary is not None and self.route_k + 1 < len(self.itinerary.roads):
            # where lanes fork (a junction entry: the straight, left and right lanes start at
            # one point) the one its route takes; the closest by heading would be the
            # straight one, and on it the route progress would stand still through the turn
            after = self.itinerary.roads[self.route_k + 1]
            for c in cands:
                if c[:2] == after:
                    lane = net.get_lane(c)
                    s, lat = lane.local_coordinates(self.position)
                    if 0.0 <= s <= lane.length and abs(lat) <= lane.width_at(s) / 2 + ON_LANE_MARGIN_M:
                        return c
        dists = [net.get_lane(c).distance_with_heading(self.position, self.heading) for c in cands]
        k = int(np.argmin(dists))
        if dists[k] <= OFF_NETWORK_M:
            return cands[k]
        return net.get_closest_lane_index(self.position, self.heading)


class TrafficVehicle(FastLaneMixin, IDMVehicle):
    """An IDM/MOBIL vehicle with per-instance parameters, a size, and a stop target.

    ``stop_gap`` [m] is the distance from its front bumper to where it must stop (a
    crosswalk with people on it, or the point where it yields right of way); the IDM
    acceleration toward a standing obstacle there caps the IDM/MOBIL command.
    """

    def __init__(self, road: "WorldRoad", position: np.ndarray, heading: float, speed: float,
                 lane_index: LaneIndex, itinerary: Route, params: TrafficConfig, size: tuple[float, float, float],
                 desired_speed: float, uid: int):
        self.uid = uid
        self.LENGTH, self.WIDTH = float(size[0]), float(size[1])  # instance attributes, see module doc
        self.height = float(size[2])
        self.itinerary = itinerary
        super().__init__(road, position, heading, speed, target_lane_index=lane_index,
                         target_speed=desired_speed, route=[(a, b, None) for a, b, _ in itinerary.lanes])
        self.lane_index, self.lane = lane_index, road.network.get_lane(lane_index)
        self.target_lane_index = lane_index
        self.diagonal = float(np.hypot(self.LENGTH, self.WIDTH))
        self.DISTANCE_WANTED = params.distance_wanted_m + (self.LENGTH - 5.0)  # centre to centre
        self.TIME_WANTED = params.time_wanted_s
        self.COMFORT_ACC_MAX = params.comfort_acc_max
        self.COMFORT_ACC_MIN = params.comfort_acc_min
        self.POLITENESS = params.politeness
        self.desired_speed = float(desired_speed)
        self.stop_gap = np.inf  # [m] min of the two below (set by the world every frame)
        self.crosswalk_gap = self.yield_gap = np.inf
        self.yield_stop_s = np.inf  # [m] route arc length of a right-of-way stop point
        self.stop_hard = False  # that stop point is for someone standing in its way
        self.crashed_time_s = 0.0
        # (K, 2) route arc lengths [m] of the crosswalks and junctions along its route, in
        # order: it does not queue into one it cannot leave (set by the world)
        self.keep_clear = np.zeros((0, 2))
        self.on_state_update()

    def act(self, action=None) -> None:
        """IDMVehicle.act with the same models, computed with scalar math.

        highway-env evaluates IDM and its lateral controller with numpy calls on scalars
        (a dozen ``np.clip``/``np.power`` per vehicle and frame); this is the same
        arithmetic in ``math``. MOBIL is highway-env's own, run only where there is a
        side lane to change to. The free-road speed is looked up once per call: nothing
        it depends on (lane, route progress) changes before the vehicles move.
        """
        if self.crashed:
            return
        road = self.road
        lane_index = self.lane_index
        if self.target_lane_index != lane_index or self.lane_s > self.lane.length - self.lane.VEHICLE_LENGTH / 2:
            self.follow_road()
        if self.enable_lane_change and len(road.network.graph[lane_index[0]][lane_index[1]]) > 1:
            self.change_lane_policy()
        target = self.target_lane_index
        free = self.free_speed()
        steering = self._steering(target)
        front, gap = road.front_vehicle(self, lane_index)
        accel = self._idm(front, gap, free)
        if front is not None and len(self.keep_clear):
            accel = min(accel, self._keep_clear_accel(front, gap, free))
        if lane_index != target:
            front, gap = road.front_vehicle(self, target)
            accel = min(accel, self._idm(front, gap, free))
        acc_max = self.ACC_MAX
        floor = -acc_max
        stop_gap = self.stop_gap
        if stop_gap < math.inf:
            accel = min(accel, self.stop_acceleration(stop_gap, free))
            if self.stop_hard:
                # someone stands in its way: brake as hard as it takes to stop short of
                # them, beyond IDM's comfortable limit up to the physical one
                need = self.speed ** 2 / (2 * max(stop_gap, 0.1))
                floor = -min(BRAKE_MAX, max(acc_max, need))
        accel = max(floor, min(acc_max, accel))
        self.action = {"steering": steering, "acceleration": accel}

    def _keep_clear_accel(self, front, gap: float, free: float | None = None) -> float:
        """IDM acceleration that keeps it out of a crosswalk or junction it could not
        leave: behind a slow leader whose tail leaves no room for it past the end of one
        it has not entered yet, it stops before that one instead of queueing onto it
        ("don't block the box"; a car standing on a crosswalk holds the people on it, who
        in turn hold the traffic that waits for them)."""
        if front.speed >= STANDING_MPS:  # a leader that may stop where it is: leave the area behind it clear
            return math.inf
        s_front = self.route_progress + self.LENGTH / 2
        rest = self.route_progress + gap - front.LENGTH / 2 - STOP_JAM_M  # where its bumper would come to rest
        stop = rest
        for a, b in self.keep_clear[::-1]:  # from the far end: moving back may land on an earlier one
            line = a - CROSSWALK_MARGIN_M
            if stop > line and stop - self.LENGTH < b and s_front <= line + 0.5:
                stop = line
        return self.stop_acceleration(stop - s_front, free) if stop < rest else math.inf

    def _steering(self, target_lane_index: LaneIndex) -> float:
        """ControlledVehicle.steering_control: lateral P -> heading reference -> heading P."""
        if target_lane_index == self.lane_index:
            lane = self.lane
            s, lat = self.lane_s, self.lane_lat
        else:
            lane = self.road.network.get_lane(target_lane_index)
            s, lat = lane.local_coordinates(self.position)
        speed = self.speed
        v = speed if abs(speed) > 1e-2 else (1e-2 if speed >= 0 else -1e-2)
        future_heading = float(lane.heading_at(s + speed * self.TAU_PURSUIT))  # a float: see kinematics_step
        heading_cmd = math.asin(max(-1.0, min(1.0, -self.KP_LATERAL * lat / v)))
        heading_ref = future_heading + max(-math.pi / 4, min(math.pi / 4, heading_cmd))
        err = (heading_ref - self.heading + math.pi) % (2 * math.pi) - math.pi
        slip = math.asin(max(-1.0, min(1.0, self.half_wheelbase / v * self.KP_HEADING * err)))
        steering = math.atan(2 * math.tan(slip))
        return max(-self.MAX_STEERING_ANGLE, min(self.MAX_STEERING_ANGLE, steering))

    def free_speed(self) -> float:
        """[m/s] the speed it drives toward on a free road: its desired speed within the
        lane's limit and the bend ahead (highway-env takes its turns at the limit)."""
        target = self.target_speed
        if self.lane.speed_limit is not None:
            target = min(target, self.lane.speed_limit)
        if self.itinerary is not None:
            target = min(target, self.itinerary.curve_speed(self.route_progress))
        return max(0.0, target)

    def _idm(self, front, gap: float, free: float | None = None) -> float:
        """IDMVehicle.acceleration for this vehicle behind ``front`` at centre distance ``gap``
        [m]; ``free`` is :meth:`free_speed` when the caller has it already."""
        speed = self.speed
        v = max(speed, 0.0)
        target = max(self.free_speed() if free is None else free, 1e-2)
        acc = self.COMFORT_ACC_MAX
        accel = acc * (1.0 - (v / abs(target)) ** self.DELTA)
        if front is not None:
            heading, f_heading = self.heading, front.heading
            dv = speed - front.speed * (math.cos(f_heading) * math.cos(heading) + math.sin(f_heading) * math.sin(heading))
            ab = -acc * self.COMFORT_ACC_MIN
            d_star = self.DISTANCE_WANTED + speed * self.TIME_WANTED + speed * dv / (2 * math.sqrt(ab))
            d = gap if abs(gap) > 1e-2 else 1e-2
            accel -= acc * (d_star / d) ** 2
        return accel

    def step(self, dt: float) -> None:
        # IDM brakes a standing vehicle further when its gap is short, and highway-env's
        # bicycle happily drives backwards: stop at zero instead
        if self.speed + self.action["acceleration"] * dt < 0.0:
            self.action["acceleration"] = -self.speed / dt
        self.timer += dt  # IDMVehicle.step: the lane-change decision timer
        self.kinematics_step(dt)

    def stop_acceleration(self, gap: float, free: float | None = None) -> float:
        """IDM acceleration [m/s^2] toward a standing obstacle ``gap`` metres ahead of the
        bumper; ``free`` is :meth:`free_speed` when the caller has it already."""
        v = max(self.speed, 0.0)
        v0 = max(self.free_speed() if free is None else free, 0.1)
        ab = -self.COMFORT_ACC_MAX * self.COMFORT_ACC_MIN
        s_star = STOP_JAM_M + v * self.TIME_WANTED + v * v / (2 * math.sqrt(ab))
        return self.COMFORT_ACC_MAX * (1 - (v / v0) ** self.DELTA - (s_star / max(gap, 0.1)) ** 2)


class WorldRoad(Road):
    """highway-env's Road with an indexed neighbour search and no pairwise collision loop."""

    def __init__(self, network: RoadNetwork, np_random: np.random.Generator):
        super().__init__(network=network, vehicles=[], road_objects=[], np_random=np_random)
        self._by_lane: dict[LaneIndex, list] = defaultdict(list)
        # per lane, (vehicle, lane_s) of those within NEIGHBOUR_LATERAL_M of it (set by act)
        self._near_lane: dict[LaneIndex, list] = defaultdict(list)
        self._search_cache: dict = {}
        self._candidate_cache: dict = {}

    # ------------------------------------------------------------------ per frame
    def act(self) -> None:
        # nobody moves while the vehicles decide (road.step moves them all afterwards), so
        # who is on which lane, where, and within the neighbour search's lateral margin is
        # gathered once here: the search then scans (vehicle, lane_s) pairs, not vehicles
        by_lane: dict[LaneIndex, list] = defaultdict(list)
        near: dict[LaneIndex, list] = defaultdict(list)
        for v in self.vehicles:
            by_lane[v.lane_index].append(v)
            if abs(v.lane_lat) <= v.lane.width / 2 + NEIGHBOUR_LATERAL_M:
                near[v.lane_index].append((v, v.lane_s))
        self._by_lane, self._near_lane = by_lane, near
        for v in self.vehicles:
            v.act()

    def step(self, dt: float) -> None:
        for v in self.vehicles:
            v.step(dt)

    # ------------------------------------------------------------------ lane graph helpers
    def lane_candidates(self, index: LaneIndex) -> list[LaneIndex]:
        """Lanes a vehicle on ``index`` can move to in one frame: side lanes and next lanes."""
        out = self._candidate_cache.get(index)
        if out is None:
            _from, _to, _ = index
            out = list(self.network.all_side_lanes(index))
            for nxt in self.network.graph.get(_to, {}):
                out += self.network.all_side_lanes((_to, nxt, 0))
            self._candidate_cache[index] = out
        return out

    def _search_lanes(self, index: LaneIndex, next_road) -> list:
        """(lane, offset [m], cap [m]) triples searched for the vehicles ahead and behind.

        ``next_road`` is the road the vehicle's route takes next, :data:`ROUTE_END` if its
        route ends on this lane (nothing beyond counts), or None if unknown (all next lanes).
        """
        key = (index, next_road)
        out = self._search_cache.get(key)
        if out is not None:
            return out
        net = self.network
        _from, _to, _id = index
        lane = net.get_lane(index)
        out = [(index, 0.0, np.inf)]
        end = lane.position(lane.length, 0.0)
        for nxt in net.graph.get(_to, {}) if next_road is not ROUTE_END else ():
            nid, _ = net.next_lane_given_next_road(_from, _to, _id, nxt, None, end)
            on_route = next_road is None or next_road == (_to, nxt)
            out.append(((_to, nxt, int(nid)), lane.length, np.inf if on_route else SHORT_SUCCESSOR_M))
        start = lane.position(0.0, 0.0)
        for prev_from, tos in net.graph.items():
            if _from in tos:
                pid = min(range(len(tos[_from])), key=lambda i: tos[_from][i].distance(start))
                prev = tos[_from][pid]
                out.append(((prev_from, _from, pid), -prev.length, np.inf))
        self._search_cache[key] = out
        return out

    def _neighbours(self, vehicle, lane_index: LaneIndex):
        """(front, s_front - s, rear, s - s_rear) on ``lane_index`` and the lanes around it,
        among the vehicles that :meth:`act` found on their lanes."""
        if lane_index == vehicle.lane_index:
            s = vehicle.lane_s
        else:
            s = self.network.get_lane(lane_index).local_coordinates(vehicle.position)[0]
        front = rear = None
        s_front = s_rear = None
        near = self._near_lane
        # the lanes searched depend on the lane and the vehicle's place on its route only
        key = (lane_index, getattr(vehicle, "route_k", 0))
        itinerary = getattr(vehicle, "itinerary", None)
        cached = getattr(vehicle, "_search", None)
        if cached is not None and cached[0] == key and cached[1] is itinerary:
            search = cached[2]
        else:
            search = self._search_lanes(lane_index, next_road_of(vehicle, lane_index))
            vehicle._search = (key, itinerary, search)
        for index, offset, cap in search:
            for v, lane_s in near.get(index, ()):
                if v is vehicle or lane_s > cap:
                    continue
                sv = lane_s + offset
                if s <= sv and (s_front is None or sv <= s_front):
                    s_front, front = sv, v
                if sv < s and (s_rear is None or sv > s_rear):
                    s_rear, rear = sv, v
        return front, (s_front - s if front is not None else math.inf), rear, (s - s_rear if rear is not None else math.inf)

    def front_vehicle(self, vehicle, lane_index: LaneIndex):
        """The vehicle just ahead on ``lane_index`` (or the lanes after it) and the
        centre-to-centre distance to it along the lanes [m] (inf if none)."""
        front, gap, _, _ = self._neighbours(vehicle, lane_index)
        return front, gap

    def neighbour_vehicles(self, vehicle, lane_index: LaneIndex = None):
        """highway-env's interface (used by MOBIL): the vehicles just ahead and behind."""
        lane_index = lane_index or vehicle.lane_index
        if not lane_index:
            return None, None
        front, _, rear, _ = self._neighbours(vehicle, lane_index)
        return front, rear
