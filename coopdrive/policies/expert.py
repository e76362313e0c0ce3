"""The privileged expert ego: the imitation teacher.

It drives with the shared planner (:mod:`.idm`) and knows everything the simulator
knows:

- every road user, occluded or not (the ground-truth :class:`Snapshot`);
- their intent: vehicles are predicted along their own routes at their current speed,
  up to the stop point the world's rules gave them (a yield or a crosswalk); pedestrians
  and cyclists along their walkways, up to the kerb unless they are about to dart out;
- the world's rules for itself (``rule_hints``): ``EgoVehicle.stop_gap`` says where the
  traffic rules would stop a background vehicle in its place (someone on or about to
  step onto a crosswalk; a vehicle with right of way). Following it keeps the expert
  consistent with the traffic's own right-of-way decisions, so nobody is surprised.

:class:`Expert` is an ego policy (``plan(obs, ctx)`` with a privileged context) and, via
:meth:`Expert.env_expert`, the ``expert=`` object of :class:`CoopDriveEnv`
(``plan(world, i, snapshot)``) so the log collector can record its plans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.conventions import ROUTE_AHEAD_POINTS, ROUTE_SPACING_M
from coopdrive.geometry import world_to_frame, wrap_angle
from coopdrive.policies.idm import Decision, IdmParams, plan_along_path
from coopdrive.policies.prediction import Obstacles
from coopdrive.policies.registry import register
from coopdrive.sim.truth import ObjectClass, Snapshot
from coopdrive.sim.vrus import Phase

POSE_FADE_M = 15.0  # [m] of travel over which a predicted vehicle's pose offset from its route fades out


@dataclass(frozen=True)
class ExpertParams(IdmParams):
    """The shared planner's parameters plus what privileged knowledge the expert uses."""

    rule_hints: bool = True  # stop where the world's rules would stop traffic (crosswalks, right of way)
    intent: bool = True  # predict along true routes and walkways (False: constant velocity)


@register("ego", "expert", ExpertParams)
class Expert:
    """Privileged route-following IDM with conflict-zone yielding on ground truth."""

    privileged = True

    def __init__(self, params: ExpertParams = ExpertParams()):
        self.params = params
        self.last: Decision | None = None  # the latest decision, for tests and debugging

    def reset(self, rng: np.random.Generator) -> None:
        self.last = None

    def plan(self, obs, ctx) -> np.ndarray:
        """(6, 2) float32 plan from a privileged :class:`EgoContext`."""
        if ctx.world is None or ctx.snapshot is None:
            raise ValueError("the expert needs a privileged context: env.ego_context(agent, privileged=True)")
        return self.plan_world(ctx.world, ctx.index, ctx.snapshot)

    def plan_world(self, world, i: int, snap: Snapshot) -> np.ndarray:
        """(6, 2) float32 plan for ego ``i`` of ``world`` at ``snap``."""
        row = snap.ego_rows[i]
        xy, heading = snap.position[row], float(snap.heading[row])
        route = world.route(i)
        s0, _ = route.project(xy)
        pts, _ = route.pose_at(np.clip(s0 + ROUTE_SPACING_M * np.arange(ROUTE_AHEAD_POINTS), 0.0, route.length))
        ego_route = world_to_frame(pts, xy, heading)
        obstacles = self.predict(world, snap, row, xy, heading)
        ego = world.egos[i]
        junctions = np.array([(m.s_start, m.s_end) for m in route.maneuvers]).reshape(-1, 2) - s0
        hint = self._hint(world, ego, junctions, float(snap.length[row])) if self.params.rule_hints else np.inf
        self.last = plan_along_path(ego_route, float(snap.speed[row]), world.scenario.world.speed_limit_mps,
                                    float(snap.length[row]), float(snap.width[row]), obstacles, self.params, hint,
                                    keep_clear=world.keep_clear(route) - s0)
        return self.last.plan

    @staticmethod
    def _hint(world, ego, junctions: np.ndarray, length: float) -> float:
        """[m] the rules' stop point ahead of the front bumper that the expert keeps.

        Inside the junction none but for another ego: the rules' "stop here" (a slow
        vehicle past its stop point) would leave it standing in the crossing traffic's
        way; it clears the junction instead. Before the junction, a crosswalk stop on the
        far side of it (people on the exit's crosswalk) is left to the expert's own
        predictions of those people: the rules would hold it at the junction until the crosswalk is empty,
        which with a steady stream of walkers is most of an episode, while the planner
        goes when they will have crossed by the time it gets there and never stops in
        the junction to wait for them (``keep_clear``)."""
        if ego.lane_index[:2] in world.layout.junction_roads:
            # except where the rules make it give way to another ego: every ego's expert
            # takes the same rules' decision, so exactly one of two egos waits
            egos = {e.uid for e in world.egos}
            gives_way = any(y == ego.uid and o in egos for y, o in world.right_of_way_decisions)
            return float(ego.yield_gap) if gives_way else np.inf
        cw = float(ego.crosswalk_gap)
        ahead = junctions[junctions[:, 1] > 0.0]
        if np.isfinite(cw) and len(ahead) and 0.5 * length + cw > ahead[0, 0]:
            return float(ego.yield_gap)
        return float(ego.stop_gap)

    def env_expert(self) -> "EnvExpert":
        """This expert with the environment's ``expert=`` interface."""
        return EnvExpert(self)

    # ------------------------------------------------------------------ predictions
    def predict(self, world, snap: Snapshot, row: int, xy: np.ndarray, heading: float) -> Obstacles:
        """Every other road user with its predicted boxes, in the ego frame."""
        times = self.params.times
        others = np.flatnonzero(np.arange(len(snap)) != row)
        pos = snap.position[others]  # (K, 2) world
        head = snap.heading[others]
        future = pos[:, None] + snap.velocity[others][:, None] * times[None, :, None]  # (K, T, 2)
        future_h = np.repeat(head[:, None], len(times), axis=1)
        if self.params.intent:
            self._along_routes(world, snap, others, times, future, future_h)
            self._along_walkways(world, snap, others, times, future, future_h)
        return Obstacles(
            position=world_to_frame(pos, xy, heading), heading=wrap_angle(head - heading),
            length=snap.length[others].astype(np.float64), width=snap.width[others].astype(np.float64),
            future=world_to_frame(future, xy, heading), future_heading=wrap_angle(future_h - heading),
            vulnerable=snap.classes[others] != ObjectClass.VEHICLE,
        )

    @staticmethod
    def _along_routes(world, snap, others, times, future, future_h) -> None:
        """Vehicles (traffic and other egos) along their routes at their current speed,
        no farther than their rule stop point."""
        by_uid = {int(v.uid): v for v in world.road.vehicles}
        for k, r in enumerate(others):
            if snap.classes[r] != ObjectClass.VEHICLE:
                continue
            v = by_uid.get(int(snap.ids[r]))
            route = getattr(v, "itinerary", None)
            if route is None or v.crashed:
                continue
            s_now = float(v.route_progress)
            v0 = max(float(v.speed), 0.0)
            gap = float(getattr(v, "stop_gap", np.inf))
            traffic = not hasattr(v, "follower")  # egos carry a plan follower; traffic drives by its rules
            if traffic and not np.isfinite(gap) and v0 < v.target_speed:
                # nothing holds it: IDM takes it up to its desired speed (one waiting at a
                # junction that its rules have just released is about to move off)
                a = float(v.COMFORT_ACC_MAX)
                tc = np.minimum(times, (v.target_speed - v0) / a)
                s = s_now + v0 * times + 0.5 * a * tc ** 2 + a * tc * (times - tc)
            else:
                s = s_now + v0 * times  # (T,)
            s = route.slowed_for_bends(s_now, s, times)
            if np.isfinite(gap) and traffic:  # traffic obeys its stop point
                s = np.minimum(s, s_now + max(gap, 0.0))
            pts, h = route.pose_at(np.minimum(s, route.length))
            # the route's centreline is where the vehicle will be; it gets there from its pose
            # now (lateral offset, and a long vehicle's yaw off the tangent in a turn) over
            # POSE_FADE_M of travel: one standing still stays exactly as it stands
            here, h_here = route.pose_at(np.array([s_now]))
            fade = np.clip(1.0 - (s - s_now) / POSE_FADE_M, 0.0, 1.0)
            future[k] = pts + (snap.position[r] - here[0])[None] * fade[:, None]
            future_h[k] = h + wrap_angle(snap.heading[r] - h_here[0]) * fade

    @staticmethod
    def _along_walkways(world, snap, others, times, future, future_h) -> None:
        """Pedestrians and cyclists along their walkway templates at their own pace, a
        waiting one from the end of its wait: whether it will accept the gap in front of
        the ego is its choice, so the expert assumes it will not wait for the ego."""
        vr = world.vrus
        n = len(vr)
        if n == 0:
            return
        first = len(snap) - n  # VRUs are the snapshot's last rows, in population order
        speed = vr.current_speed()  # (N,)
        s_fut = vr.s[:, None] + np.maximum(speed, 0.0)[:, None] * times[None]  # (N, T)
        walking_speed = np.where(vr.hurry & (vr.phase == Phase.CROSS), vr.speed * vr.config.hurry_factor, vr.speed)
        waiting = vr.phase == Phase.WAIT
        # a walker that will step out soon: assume it goes at its own pace once its wait is over
        start = np.maximum(vr.wait_left, 0.0)[:, None]
        s_fut = np.where(waiting[:, None], vr.s[:, None] + walking_speed[:, None] * np.maximum(times[None] - start, 0.0),
                         s_fut)
        s_fut = np.minimum(s_fut, vr.s_end[:, None])
        xy, h = vr.pose_at(s_fut)
        index = {int(r): k for k, r in enumerate(others)}
        for j in range(n):
            k = index.get(first + j)
            if k is not None and vr.phase[j] != Phase.STRUCK:  # struck VRUs stand where they are
                future[k], future_h[k] = xy[j], h[j]


class EnvExpert:
    """Adapter: ``CoopDriveEnv(expert=EnvExpert(Expert()))`` puts the expert's plan into
    ``infos[ego]["expert_plan"]`` (the environment calls ``plan(world, i, snapshot)``)."""

    def __init__(self, expert: Expert):
        self.expert = expert

    def plan(self, world, i: int, snapshot: Snapshot) -> np.ndarray:
        return self.expert.plan_world(world, i, snapshot)
