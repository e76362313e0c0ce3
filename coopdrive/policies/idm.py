"""The route-following speed planner shared by every scripted ego (expert and baselines).

One planner, different knowledge: the privileged expert feeds it the ground truth
(occluded road users included, predicted along their true routes and walkways), the
baselines feed it what their camera sees (and what V2X tells them), predicted at
constant velocity. The comparison between them therefore measures knowledge, not
planner quality.

How a plan is made (every 0.5 s, in the ego frame, x forward, y left):

1. the path is the route centreline ahead (a :class:`~coopdrive.geometry.Polyline`); the ego drives along it and
   returns to it from a lateral offset within ``RETURN_S`` (and no less than
   ``RETURN_MIN_M`` of travel: creeping, a 2 s return would be a sideways lurch);
2. conflict zones: for every road user, the first place along the path where the
   ego's (enlarged) box would meet that user's predicted boxes (:mod:`.prediction`, made
   by the caller) at any time of the horizon gives a stop line in front of it;
3. proposals, as in NAVSIM's PDM-Closed: IDM speed profiles toward a few target speeds
   behind the leader in the ego's corridor, one IDM stop in front of each conflict
   zone, and an emergency stop; an optional rule hint (a standing obstacle, e.g. the
   expert's right-of-way stop point) applies to all of them;
4. every proposal is rolled out over ``horizon_s`` and checked against the predicted
   boxes at the same instants (time-space check, buffered by ``time_buffer_s``); the one
   with the most progress among the collision-free wins, else the one whose first
   conflict comes latest (the most braking on a tie);
5. the first 3 s become the 6 step-wise displacements of the plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.config import check
from coopdrive.conventions import PLAN_DT_S, PLAN_STEPS, STANDING_MPS, STOP_JAM_M
from coopdrive.geometry import Polyline, box_corners, curve_speeds, paired_boxes_overlap, wrap_angle
from coopdrive.policies.prediction import Obstacles

CHECK_DT_S = 0.25  # [s] resolution of the predictions and of the time-space check
IDM_DT_S = 0.05  # [s] integration step of the IDM rollouts
RETURN_S = 2.0  # [s] time to come back to the centreline from a lateral offset
RETURN_MIN_M = 8.0  # [m] but over at least this much travel
LEADER_RANGE_M = 60.0  # [m] road users farther along the path are not leaders
ZONE_SEARCH_M = 60.0  # [m] conflict zones are searched this far along the path
ZONE_STEP_M = 1.0  # [m] spacing of the path samples of that search
FOLLOWER_DEG = 60.0  # [deg] users behind the ego heading within this of its heading follow it
LEADER_COS = float(np.cos(np.deg2rad(60.0)))  # users ahead heading within 60 deg of the path lead it
MAX_ZONES = 4  # [1] stop proposals for the nearest conflict zones only
CLEARING_MPS = 3.0  # [m/s] a rollout ending slower than this on a keep-clear interval blocks it
MOVED_M = 0.3  # [m] a rollout this far from where the ego stands has moved (its conflicts are its own)
BEND_GRID_M = 0.5  # [m] spacing of the bend speed table along the path
BESIDE_CLEARANCE_M = 0.3  # [m] room kept to a walker waiting beside the ego (sim.vrus.VEHICLE_CLEARANCE_M)


@dataclass(frozen=True)
class IdmParams:
    """Speed control and safety margins of the shared planner (SI units)."""

    cruise_fraction: float = 1.0  # [1] cruise speed as a share of the speed limit
    time_gap_s: float = 1.5  # [s] IDM desired time gap to a leader
    jam_m: float = 2.5  # [m] IDM jam distance, bumper to bumper
    accel: float = 2.0  # [m/s^2] IDM maximum acceleration
    comfort_decel: float = 3.0  # [m/s^2] IDM comfortable deceleration
    max_decel: float = 6.0  # [m/s^2] the hardest braking any proposal uses
    horizon_s: float = 5.0  # [s] length of the rollouts checked for conflicts
    margin_lon_m: float = 1.0  # [m] added in front of the ego's box in the checks
    margin_lat_m: float = 0.4  # [m] added on each side of the ego's box in the checks
    time_buffer_s: float = 0.5  # [s] the ego at t conflicts with predicted boxes from t - this to t + this
    vru_pad_m: float = 0.75  # [m] extra room around pedestrians and cyclists
    corridor_m: float = 1.6  # [m] half-width of the corridor in which a road user is a leader
    speed_fractions: tuple[float, ...] = (1.0, 0.6, 0.3)  # [1] target speeds of the free proposals
    bend_lat_accel: float = 3.0  # [m/s^2] lateral acceleration it takes bends with (sim.routes.TURN_LAT_ACCEL)
    bend_decel: float = 2.0  # [m/s^2] how early it slows for them (sim.routes.TURN_DECEL)

    def __post_init__(self) -> None:
        check(0.0 < self.cruise_fraction <= 1.5, "cruise_fraction", self.cruise_fraction, "0 < f <= 1.5")
        for name in ("time_gap_s", "jam_m", "margin_lon_m", "margin_lat_m", "time_buffer_s", "vru_pad_m"):
            check(getattr(self, name) >= 0, name, getattr(self, name), ">= 0")
        for name in ("accel", "comfort_decel", "max_decel", "corridor_m", "bend_lat_accel", "bend_decel"):
            check(getattr(self, name) > 0, name, getattr(self, name), "> 0")
        check(self.max_decel >= self.comfort_decel, "max_decel", self.max_decel, ">= comfort_decel")
        check(PLAN_STEPS * PLAN_DT_S <= self.horizon_s <= 10.0, "horizon_s", self.horizon_s, "3..10 s")
        check(len(self.speed_fractions) >= 1 and all(0 < f <= 1 for f in self.speed_fractions),
              "speed_fractions", self.speed_fractions, "one or more values in (0, 1]")

    @property
    def times(self) -> np.ndarray:
        """(T,) [s] instants of the predictions and checks, CHECK_DT_S .. horizon_s."""
        return CHECK_DT_S * np.arange(1, int(round(self.horizon_s / CHECK_DT_S)) + 1)


def _ego_boxes(path: Polyline, s: np.ndarray, length: float, width: float, p: IdmParams,
               bare: bool = False) -> np.ndarray:
    """(..., 4, 2) the ego's enlarged boxes (``bare``: its own size) with its centre at
    path arc lengths ``s``."""
    lon, lat = (0.0, 0.0) if bare else (p.margin_lon_m, p.margin_lat_m)
    # the margin goes in front only: what crosses behind the rear bumper is not in the way
    xy, h = path.pose_at(np.asarray(s, dtype=np.float64) + 0.5 * lon)
    flat = box_corners(xy.reshape(-1, 2), h.reshape(-1), np.full(h.size, length + lon),
                       np.full(h.size, width + 2 * lat))
    return flat.reshape(*np.shape(s), 4, 2)


def _obstacle_boxes(ob: Obstacles, p: IdmParams, vru_pad_m: float | None = None) -> np.ndarray:
    """(K, T, 4, 2) predicted boxes; pedestrians and cyclists get ``vru_pad_m`` (default
    the params') more room all round (they change course and pace). Timing slack is the
    time-space check's (``time_buffer_s``), along the predicted paths, so curves stay curves."""
    k, t = ob.future.shape[:2]
    if k == 0:
        return np.zeros((0, t, 4, 2))
    pad = np.where(ob.vulnerable, p.vru_pad_m if vru_pad_m is None else vru_pad_m, 0.0)[:, None]  # (K, 1)
    length = np.broadcast_to(ob.length[:, None] + 2 * pad, (k, t))
    width = np.broadcast_to(ob.width[:, None] + 2 * pad, (k, t))
    corners = box_corners(ob.future.reshape(-1, 2), ob.future_heading.reshape(-1), length.reshape(-1),
                          width.reshape(-1))
    return corners.reshape(k, t, 4, 2)


def _beside(path: Polyline, ob: Obstacles, boxes: np.ndarray, length: float, width: float, p: IdmParams) -> np.ndarray:
    """(K,) bool: pedestrians and cyclists already inside the ego's safety envelope (its
    margins plus their pad) where it stands. They wait beside it (the world's people do
    not step into a vehicle's box): checked with the margins, every move, standing still
    included, would conflict with them, and ego and walker would wait for each other for
    good. The check uses the bare boxes for them (plus ``BESIDE_CLEARANCE_M``)."""
    if not len(ob):
        return np.zeros(0, dtype=bool)
    here = _ego_boxes(path, np.zeros(1), length, width, p)  # (1, 4, 2)
    return ob.vulnerable & paired_boxes_overlap(np.repeat(here, len(ob), axis=0), boxes[:, 0])


def _relevant(ob: Obstacles, length: float, width: float) -> np.ndarray:
    """(K,) bool: users that are not followers (behind the ego, heading its way)."""
    behind = ob.position[:, 0] < -0.5 * length
    same_way = np.abs(wrap_angle(ob.heading)) < np.deg2rad(FOLLOWER_DEG)
    beside = np.abs(ob.position[:, 1]) < width + 1.5
    return ~(behind & same_way & beside) | ob.vulnerable


def _leader(path: Polyline, ob: Obstacles, length: float, p: IdmParams) -> tuple[float, float]:
    """Bumper-to-bumper gap [m] and along-path speed [m/s] of the nearest road user in the
    corridor ahead; (inf, 0) if none."""
    if not len(ob):
        return np.inf, 0.0
    s, lat = path.project(ob.position)
    _, h = path.pose_at(s)
    dh = ob.heading - h
    half = 0.5 * (ob.width * np.abs(np.cos(dh)) + ob.length * np.abs(np.sin(dh)))
    along_len = 0.5 * (ob.length * np.abs(np.cos(dh)) + ob.width * np.abs(np.sin(dh)))
    # heading its way: one crossing or coming the other way is a conflict zone, not a leader (a
    # walker waiting beside the bumper, a car turning into the opposite lane would hold it for good)
    inside = (s > 0.0) & (s < LEADER_RANGE_M) & (np.abs(lat) < p.corridor_m + half) & (np.cos(dh) > LEADER_COS)
    if not inside.any():
        return np.inf, 0.0
    gap = s - 0.5 * length - along_len
    k = int(np.flatnonzero(inside)[np.argmin(gap[inside])])
    v = (ob.future[k, 0] - ob.position[k]) / CHECK_DT_S
    v_along = float(max(v @ np.array([np.cos(h[k]), np.sin(h[k])]), 0.0))
    return float(max(gap[k], 0.0)), v_along


def _conflict_zones(path: Polyline, boxes: np.ndarray, length: float, width: float, p: IdmParams) -> np.ndarray:
    """(K,) path arc length [m] of the ego centre's first sample whose box meets each
    user's predicted boxes at some time (inf: never within ZONE_SEARCH_M)."""
    k = boxes.shape[0]
    out = np.full(k, np.inf)
    if k == 0:
        return out
    s = np.arange(0.0, ZONE_SEARCH_M, ZONE_STEP_M)  # (S,)
    ego = _ego_boxes(path, s, length, width, p)  # (S, 4, 2)
    ego_c = ego.mean(axis=1)  # (S, 2)
    obs_c = boxes.mean(axis=2)  # (K, T, 2)
    reach = 0.5 * np.hypot(*(ego[0, 0] - ego[0, 2])) + 0.5 * np.hypot(*(boxes[..., 0, :] - boxes[..., 2, :]).T).T
    d = np.hypot(*(ego_c[:, None, None] - obs_c[None]).transpose(3, 0, 1, 2))  # (S, K, T)
    si, ki, ti = np.nonzero(d <= reach[None])
    if not len(si):
        return out
    hit = paired_boxes_overlap(ego[si], boxes[ki, ti])
    np.minimum.at(out, ki[hit], s[si[hit]])
    return out


def _bend_table(path: Polyline, p: IdmParams) -> list[float]:
    """[m/s] the bend speed limit every BEND_GRID_M along the path from the ego (inf on
    straights): the rollouts' target speed never exceeds it."""
    pts, _ = path.pose_at(np.arange(0.0, path.s[-1] + BEND_GRID_M, BEND_GRID_M))
    return curve_speeds(pts, p.bend_lat_accel, p.bend_decel).tolist()


def _rollout(v0: float, target: float, gap: float, v_lead: float, stop_gap: float, p: IdmParams,
             t_end: float, jam: float, bends: list[float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Arc length [m] and speed [m/s] at every CHECK_DT_S up to ``t_end`` of an IDM driver
    toward ``target`` (capped by the ``bends`` table) behind a leader (gap, v_lead) and a
    standing obstacle ``stop_gap`` metres ahead of the front bumper."""
    n_sub = int(round(CHECK_DT_S / IDM_DT_S))
    steps = int(round(t_end / CHECK_DT_S))
    s, v = 0.0, max(v0, 0.0)
    out_s, out_v = np.zeros(steps), np.zeros(steps)
    b = np.sqrt(p.accel * p.comfort_decel)
    for k in range(steps):
        for _ in range(n_sub):
            free = target if bends is None else min(target, bends[min(int(s / BEND_GRID_M), len(bends) - 1)])
            a = p.accel * (1.0 - (v / max(free, 0.1)) ** 4) if target > 0 else -p.comfort_decel
            for g, vl, j in ((gap - s + v_lead * k * CHECK_DT_S, v_lead, jam), (stop_gap - s, 0.0, STOP_JAM_M)):
                if np.isfinite(g):
                    s_star = j + v * p.time_gap_s + v * (v - vl) / (2 * b)
                    a -= p.accel * (max(s_star, 0.0) / max(g, 0.1)) ** 2
            a = float(np.clip(a, -p.max_decel, p.accel))
            ds = max(v * IDM_DT_S + 0.5 * a * IDM_DT_S ** 2, 0.0)
            v = max(v + a * IDM_DT_S, 0.0)
            s += ds
        out_s[k], out_v[k] = s, v
    return out_s, out_v


def _brake(v0: float, p: IdmParams, t_end: float) -> np.ndarray:
    t = CHECK_DT_S * np.arange(1, int(round(t_end / CHECK_DT_S)) + 1)
    t_stop = v0 / p.max_decel
    tt = np.minimum(t, t_stop)
    return v0 * tt - 0.5 * p.max_decel * tt ** 2


@dataclass(frozen=True)
class Decision:
    """What the planner chose (for tests and debugging)."""

    plan: np.ndarray  # (6, 2) float32 step-wise displacements [m], ego frame
    s: np.ndarray  # (T,) [m] chosen arc lengths at IdmParams.times
    name: str  # "cruise@1" (target speed share), "stop@12.0" (stop line [m]) or "brake"
    safe: bool  # the chosen rollout had no predicted conflict
    zones: np.ndarray  # (K,) [m] conflict zone per obstacle (inf = none)


def plan_along_path(route: np.ndarray, speed_mps: float, speed_limit_mps: float, length_m: float, width_m: float,
                    obstacles: Obstacles, params: IdmParams, stop_gap_m: float = np.inf,
                    keep_clear: np.ndarray | None = None) -> Decision:
    """The plan for an ego at the origin of its frame; ``route`` (P, 2) [m] is the route
    centreline ahead in that frame, ``stop_gap_m`` an optional standing obstacle [m]
    ahead of the front bumper that every proposal respects (a rule hint), ``keep_clear``
    (C, 2) [m] intervals of route arc length from the ego's projection where it must not
    stop (crosswalks): a stop line inside one moves back before it (once the ego is too
    close for that, it stays: stopping short of a conflict comes first)."""
    p = params
    times = p.times
    path = Polyline(route)
    s0, _ = path.project(np.zeros((1, 2)))
    s0 = float(max(s0[0], 0.0))
    path_here = Polyline(np.vstack([path.pose_at(np.array([s0]))[0], path.points[path.s > s0 + 1e-6]]))
    ob = obstacles.select(_relevant(obstacles, length_m, width_m))
    boxes = _obstacle_boxes(ob, p)  # (K, T, 4, 2)
    beside = _beside(path_here, ob, boxes, length_m, width_m, p)
    if beside.any():
        bare = _obstacle_boxes(ob, p, vru_pad_m=BESIDE_CLEARANCE_M)
        boxes = np.where(beside[:, None, None, None], bare, boxes)
    zones = _conflict_zones(path_here, boxes, length_m, width_m, p)
    gap, v_lead = _leader(path_here, ob, length_m, p)
    v_max = p.cruise_fraction * speed_limit_mps
    bends = _bend_table(path_here, p)
    if np.isfinite(stop_gap_m):  # a rule stop point on a crosswalk: stop before the crosswalk instead
        stop_gap_m = _clear_of(stop_gap_m - STOP_JAM_M, keep_clear, length_m, speed_mps, p) + STOP_JAM_M
    if keep_clear is not None and np.isfinite(gap) and v_lead < STANDING_MPS:
        # behind a slow leader, do not queue onto a crosswalk or into the junction that
        # its tail leaves no room to leave: wait before it (the traffic's rule too)
        rest = gap - p.jam_m  # [m] how much farther it would roll behind the leader
        line = _clear_of(rest, keep_clear, length_m, speed_mps, p)
        if line < rest:
            stop_gap_m = min(stop_gap_m, max(line, 0.0) + STOP_JAM_M)
    proposals: list[tuple[str, np.ndarray]] = []
    for f in p.speed_fractions:
        proposals.append((f"cruise@{f:g}", _rollout(speed_mps, f * v_max, gap, v_lead, stop_gap_m, p,
                                                     p.horizon_s, p.jam_m, bends)[0]))
    order = np.argsort(zones)[:MAX_ZONES]
    for k in order[np.isfinite(zones[order])]:
        line = _clear_of(float(zones[k]) - ZONE_STEP_M, keep_clear, length_m, speed_mps, p)  # last clear sample
        g = min(stop_gap_m, max(line, 0.0) + STOP_JAM_M)
        proposals.append((f"stop@{line:.1f}", _rollout(speed_mps, v_max, gap, v_lead, g, p, p.horizon_s, p.jam_m,
                                                       bends)[0]))
    if keep_clear is not None:  # wait in front of each keep-clear interval ahead that can still be kept clear
        for a, _ in np.asarray(keep_clear, dtype=np.float64).reshape(-1, 2):
            # before the junction, but not on the crosswalk just before it
            line = _clear_of(a - 0.5 * length_m - p.margin_lon_m, keep_clear, length_m, speed_mps, p)
            if line >= speed_mps * speed_mps / (2 * p.max_decel):
                g = min(stop_gap_m, line + STOP_JAM_M)
                proposals.append((f"stop@{line:.1f}", _rollout(speed_mps, v_max, gap, v_lead, g, p, p.horizon_s,
                                                               p.jam_m, bends)[0]))
    proposals.append(("brake", _brake(speed_mps, p, p.horizon_s)))
    best, best_key = None, None
    for name, s in proposals:
        first = _first_conflict(path_here, s, boxes, length_m, width_m, p, ob.vulnerable, beside)
        safe = not np.isfinite(first) or first > times[-1]
        key = (1, -_blocks(s, keep_clear, length_m), s[-1]) if safe else (0, first, -s[-1])
        if best_key is None or key > best_key:
            best, best_key = (name, s, safe), key
    name, s, safe = best
    plan_t = PLAN_DT_S * np.arange(1, PLAN_STEPS + 1)
    s_plan = np.interp(plan_t, np.concatenate([[0.0], times]), np.concatenate([[0.0], s]))
    pts, _ = path_here.pose_at(s_plan)
    offset = -path_here.points[0]  # the ego's offset from the centreline now
    back_m = max(RETURN_S * speed_mps, RETURN_MIN_M)
    pts = pts + offset[None] * np.clip(1.0 - s_plan / back_m, 0.0, 1.0)[:, None]
    disp = np.diff(np.vstack([[0.0, 0.0], pts]), axis=0)
    return Decision(disp.astype(np.float32), s, name, bool(safe), zones)


def _blocks(s: np.ndarray, keep_clear: np.ndarray | None, length: float) -> int:
    """How many keep-clear intervals (crosswalks, the junction) a rollout ends standing
    on (slower than ``CLEARING_MPS``) that the ego has not entered yet. Standing there
    blocks crossing traffic and people: enter only what you can clear ("don't block the
    box"). One it is already in does not count: there, progress is how it gets out; and
    when every choice blocks something (the front is on a crosswalk just before the
    junction), the one that blocks fewer, i.e. waits before the junction, wins."""
    if keep_clear is None or len(s) < 2 or (s[-1] - s[-2]) / CHECK_DT_S >= CLEARING_MPS:
        return 0
    kc = np.asarray(keep_clear, dtype=np.float64).reshape(-1, 2)
    on_end = (s[-1] + 0.5 * length > kc[:, 0]) & (s[-1] - 0.5 * length < kc[:, 1])
    entered = 0.5 * length > kc[:, 0]  # the front bumper is already past its start
    return int((on_end & ~entered).sum())


def _clear_of(line: float, keep_clear: np.ndarray | None, length: float, speed: float, p: IdmParams) -> float:
    """A stop line (ego centre, path arc length [m]) moved back so that the ego's box does
    not stand on a keep-clear interval, where the ego can still stop before it."""
    if keep_clear is None:
        return line
    reach = speed * speed / (2 * p.max_decel)  # [m] shortest stop
    for a, b in sorted(np.asarray(keep_clear, dtype=np.float64).reshape(-1, 2).tolist(), reverse=True):
        lo, hi = a - 0.5 * length - p.margin_lon_m, b + 0.5 * length
        if lo < line < hi and lo >= reach:
            line = lo
    return line


def _first_conflict(path: Polyline, s: np.ndarray, boxes: np.ndarray, length: float, width: float, p: IdmParams,
                    ob_vulnerable: np.ndarray | None = None, beside: np.ndarray | None = None) -> float:
    """[s] first check instant at which the ego's rollout box meets a predicted box within
    ``time_buffer_s`` of it (a late or early arrival is still a conflict); inf: none.
    Users flagged ``beside`` (see :func:`_beside`) are checked against the ego's bare box."""
    if boxes.shape[0] == 0:
        return np.inf
    ego = _ego_boxes(path, s, length, width, p)  # (T, 4, 2)
    n_t = len(s)
    lag = int(round(p.time_buffer_s / CHECK_DT_S))
    reach = 0.5 * np.hypot(*(ego[0, 0] - ego[0, 2])) + 0.5 * np.hypot(*(boxes[..., 0, :] - boxes[..., 2, :]).T).T
    centres = boxes.mean(axis=2)  # (K, T, 2)
    d = np.hypot(*(ego.mean(axis=1)[None, :, None] - centres[:, None]).transpose(3, 0, 1, 2))  # (K, Te, To)
    ti_grid, tj_grid = np.meshgrid(np.arange(n_t), np.arange(n_t), indexing="ij")
    near_t = np.abs(ti_grid - tj_grid) <= lag  # (Te, To)
    ki, ti, tj = np.nonzero((d <= reach[:, None, :]) & near_t[None])
    if not len(ki):
        return np.inf
    hit = paired_boxes_overlap(ego[ti], boxes[ki, tj])
    if beside is not None and beside[ki].any():
        b = beside[ki]
        hit[b] = paired_boxes_overlap(_ego_boxes(path, s, length, width, p, bare=True)[ti[b]], boxes[ki[b], tj[b]])
    # a vehicle that would run into the ego where it stands now is the other's business (the
    # traffic's rules never drive into a standing vehicle, NAVSIM's stopped-ego rule);
    # pedestrians and cyclists do not look out for it, so they always count
    if ob_vulnerable is not None:
        hit &= (s[ti] > MOVED_M) | ob_vulnerable[ki]
    if not hit.any():
        return np.inf
    return float(p.times[ti[hit].min()])
