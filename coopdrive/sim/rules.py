"""Traffic rules for background vehicles: right of way at junctions and yielding to
people on crosswalks, both vectorised over all vehicles.

Right of way (every 0.5 s, as highway-env's ``RegulatedRoad``): every vehicle's box is
predicted 3 s ahead along its route at constant speed, slowed in the bends as traffic
drives them (``Route.curve_speed``), and at least ``CREEP_MPS`` (so a
vehicle waiting at a junction still claims the space it is about to enter). Two
vehicles on different roads conflict when their (enlarged) boxes meet at instants less
than ``TIME_GAP_S`` apart: a gap-acceptance test, which unlike highway-env's
same-instant test still flags a conflict when one of them changes speed a little.
Leader and follower on consecutive roads of a route are IDM's business, not a conflict.

Who yields: a vehicle that would drive into one standing in its way, however hard it
must brake (its stop point then lies just before the standing box, and it is flagged
``hard``: it brakes up to its physical limit, never commits); otherwise the lane
with the lower priority, or at equal priority the one behind (highway-env's rules),
unless it can no longer stop before the conflict (more than ``MAX_YIELD_DECEL``, or its
stop point already lies behind its front bumper: it is in the junction): then it is
committed and the other yields if it can. A yielding vehicle gets a stop point on
its route before its first conflicting position, which it brakes for with IDM until
the next check clears it. The world makes only traffic stop: yielding is the egos'
policy's job (their stop points are a hint for scripted drivers).

Crosswalks: a vehicle whose route crosses a crosswalk with someone on it stops before
it; for someone about to step out it stops only if it can do so comfortably.
"""

from __future__ import annotations

import numpy as np

from coopdrive.conventions import STANDING_MPS
from coopdrive.geometry import box_corners, paired_boxes_overlap
from coopdrive.sim.routes import RouteSet

HORIZON_S = 3.0  # [s] prediction horizon (highway-env: 3 s)
PRED_STEP_S = 0.25  # [s] (highway-env: 0.25 s)
CREEP_MPS = 3.0  # [m/s] speed assumed for slower vehicles' predictions
LENGTH_FACTOR, WIDTH_FACTOR = 1.5, 0.9  # highway-env's enlarged boxes for conflict tests
YIELD_MARGIN_M = 3.0  # [m] stop this far before the first conflicting position
TIME_GAP_S = 1.0  # [s] paths crossing less than this apart in time conflict
MAX_YIELD_DECEL = 5.0  # [m/s^2] a vehicle that would need harder braking to yield is committed
CROSSWALK_MARGIN_M = 1.0  # [m] stop line before a crosswalk's edge
COMFORT_DECEL = 4.0  # [m/s^2] the most a driver brakes for someone about to step out

TIMES = np.arange(0.0, HORIZON_S, PRED_STEP_S)  # (T,) [s], t = 0 included
STOP_SEARCH_M = 30.0  # [m] how far along its route a yielder looks for where to stop
STOP_SAMPLES_M = np.arange(0.0, STOP_SEARCH_M, 1.5)  # [m] offsets of those samples
BLOCK_SAMPLES_M = np.arange(0.0, STOP_SEARCH_M, 0.5)  # [m] finer: where a vehicle stops for a standing one
# [m] bumper-to-box clearance kept to a standing vehicle in the way (at 0.5 m, a car that
# crept up to an ego standing in the junction was clipped by it when it moved off on its turn)
BLOCK_MARGIN_M = 1.5
PAST_STOP_M = 1.0  # [m] a front bumper this far past its stop point is in the conflict: it clears it


_DT_OK = np.abs(TIMES[:, None] - TIMES[None, :]) <= TIME_GAP_S  # (T, T) instants close enough to conflict
# [m] slack on the bounding-circle filters: rounding of the corners never drops a touch
CIRCLE_SLACK_M = 1e-6


def _big_box_radius(length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """[m] bounding-circle radius (plus slack) of the enlarged boxes of the conflict tests."""
    return 0.5 * np.hypot(LENGTH_FACTOR * length, WIDTH_FACTOR * width) + CIRCLE_SLACK_M


def predict_boxes(routes, progress: np.ndarray, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, T, 2) [m] and headings (N, T) [rad] along each vehicle's route
    (``routes``: one per vehicle, a sequence or a :class:`RouteSet`), all in one call."""
    rs = routes if isinstance(routes, RouteSet) else RouteSet(routes)
    progress = np.asarray(progress, dtype=np.float64)
    s_all = np.zeros((len(rs), len(TIMES)))  # (N, T) [m] along the route: speed now, slowed in the bends
    s_all[:, 0] = progress
    v_now = np.maximum(speed, CREEP_MPS)
    if len(rs):
        s_all[:, 1:] = rs.slowed_for_bends(progress, progress[:, None] + v_now[:, None] * TIMES[1:], TIMES[1:],
                                           CREEP_MPS)
    return rs.pose_at(s_all)


def right_of_way(routes, progress: np.ndarray, speed: np.ndarray, position: np.ndarray, heading: np.ndarray,
                 length: np.ndarray, width: np.ndarray, priority: np.ndarray, road_key: list,
                 next_key: list, uid: np.ndarray, previous: frozenset = frozenset()
                 ) -> tuple[np.ndarray, np.ndarray, frozenset]:
    """Route arc length [m] of each vehicle's front-bumper stop point (inf = no need to
    yield), (N,) bool ``hard`` (it stops for someone standing in its way: brake as hard as
    needed), and the (yielder uid, other uid) decisions taken.

    Inputs are per vehicle (N,): its route (``routes``: a sequence or a :class:`RouteSet`), progress along it [m], speed [m/s], world
    position (N, 2) and heading [rad], box size [m], lane priority, current road and the
    next road of its route (any hashables), and its id. ``previous`` holds the last
    check's decisions: a conflict that persists keeps its yielder, so two vehicles do
    not take turns braking for each other.
    """
    n = len(routes)
    stop = np.full(n, np.inf)
    hard = np.zeros(n, dtype=bool)
    decisions: set[tuple[int, int]] = set()
    if n < 2:
        return stop, hard, frozenset()
    t = len(TIMES)
    routes = routes if isinstance(routes, RouteSet) else RouteSet(routes)  # every route query below is one call for all vehicles
    pos, head = predict_boxes(routes, progress, speed)
    pos[:, 0], head[:, 0] = position, heading  # t = 0 is where they are now
    v_pred = np.maximum(speed, CREEP_MPS)
    # pairs worth testing: vehicles on unrelated roads (i < j). Same road, or one road
    # leading into the other (the next road of a route, or any road starting where the
    # other ends): that is a leader and a follower, which IDM keeps apart
    names: dict = {}

    def code(x) -> int:  # a road or node name -> a small integer, for array comparisons
        return names.setdefault(x, len(names))

    a_from = np.array([code(r[0]) for r in road_key])
    a_to = np.array([code(r[1]) for r in road_key])
    road = np.array([code(r) for r in road_key])
    nxt = np.array([code(r) if r is not None else -1 for r in next_key])
    related = ((road[:, None] == road[None, :]) | (road[:, None] == nxt[None, :]) | (nxt[:, None] == road[None, :])
               | (a_from[:, None] == a_to[None, :]) | (a_to[:, None] == a_from[None, :]))
    reach = 0.5 * LENGTH_FACTOR * (length[:, None] + length[None, :]) + 0.5 * (width[:, None] + width[None, :])
    lo, hi = pos.min(axis=1), pos.max(axis=1)  # (N, 2) bounds of each predicted path
    apart = ((lo[:, None, :] - hi[None, :, :]) > reach[:, :, None]).any(-1) | (
        (lo[None, :, :] - hi[:, None, :]) > reach[:, :, None]).any(-1)
    pi_, pj_ = np.nonzero(np.triu(~related & ~apart, 1))
    if not len(pi_):
        return stop, hard, frozenset()
    # boxes whose bounding circles meet, at instants close enough in time: only those
    # get the exact box test (circles apart = boxes apart, so this changes no result)
    radius = _big_box_radius(length, width)
    meet = (radius[pi_] + radius[pj_])[:, None, None]
    gap = pos[pi_][:, :, None, :] - pos[pj_][:, None, :, :]  # (P, T, T, 2)
    cand = (gap[..., 0] ** 2 + gap[..., 1] ** 2 <= meet * meet) & _DT_OK[None]
    if not cand.any():
        return stop, hard, frozenset()
    big = box_corners(pos.reshape(-1, 2), head.reshape(-1), np.repeat(length * LENGTH_FACTOR, t),
                      np.repeat(width * WIDTH_FACTOR, t)).reshape(n, t, 4, 2)
    pk, ti, tj = np.nonzero(cand)
    ii, jj = pi_[pk], pj_[pk]
    hit = paired_boxes_overlap(big[ii, ti], big[jj, tj])
    ii, jj, ti, tj = ii[hit], jj[hit], ti[hit], tj[hit]
    first = np.full((n, n), t, dtype=np.int64)  # first[i, j]: i's first step meeting j's path
    np.minimum.at(first, (ii, jj), ti)
    np.minimum.at(first, (jj, ii), tj)
    now = box_corners(position, heading, length, width)  # (N, 4, 2) boxes as they stand
    stopped = speed < STANDING_MPS
    pi_, pj_ = np.nonzero(np.triu(first < t, 1))  # conflicting pairs
    if not len(pi_):
        return stop, hard, frozenset()
    # both directions of every pair at once: a = the one that might yield, b = the other
    a = np.concatenate([pi_, pj_])
    b = np.concatenate([pj_, pi_])
    s_stop = _stop_points(routes, progress, v_pred, length, width, big, first, a, b)  # (2P,)
    gap = s_stop - (progress[a] + length[a] / 2)
    # a stop point behind the bumper cannot be kept without parking in the conflict
    can_stop = (gap > -PAST_STOP_M) & (speed[a] ** 2 <= 2 * MAX_YIELD_DECEL * np.maximum(gap, 0.0) + 1e-9)  # (2P,)
    # does b stand in a's way: b stopped and a's predicted path meets b's box as it stands
    blocks = stopped[b]  # (a new array) only these directions need the box test
    if blocks.any():
        q = np.flatnonzero(blocks)
        blocks[q] = paired_boxes_overlap(big[a[q]].reshape(-1, 4, 2),
                                         np.repeat(now[b[q]], t, axis=0)).reshape(-1, t).any(1)
    s_block = np.full(len(a), np.inf)
    if blocks.any():
        s_block[blocks] = _block_points(routes, progress, length, width, now, a[blocks], b[blocks])
    n_pairs = len(pi_)
    for k in range(n_pairs):
        i, j = int(pi_[k]), int(pj_[k])
        fwd, back = k, k + n_pairs  # direction i-yields-to-j, and j-yields-to-i
        if blocks[back] != blocks[fwd]:  # never drive into someone standing in the way
            d = back if blocks[back] else fwd  # blocks[back]: i stands in j's way, so j yields
        elif (uid[i], uid[j]) in previous or (uid[j], uid[i]) in previous:
            d = fwd if (uid[i], uid[j]) in previous else back
        else:
            if priority[i] != priority[j]:
                d = fwd if priority[i] < priority[j] else back
            else:  # the one behind yields (highway-env's respect_priorities)
                ui = np.array([np.cos(heading[i]), np.sin(heading[i])])
                uj = np.array([np.cos(heading[j]), np.sin(heading[j])])
                d = fwd if ui @ (position[j] - position[i]) > uj @ (position[i] - position[j]) else back
            other_d = back if d == fwd else fwd
            if not can_stop[d] and can_stop[other_d]:
                d = other_d  # committed: the other one waits
        yielder, other = int(a[d]), int(b[d])
        if blocks[d] and np.isfinite(s_block[d]):
            # the standing one is not going to move out of the way: stop just before it,
            # whatever the braking (the comfortable point may already lie behind)
            stop[yielder] = min(stop[yielder], float(s_block[d]))
            hard[yielder] = True
        else:
            stop[yielder] = min(stop[yielder], float(s_stop[d]))
        decisions.add((int(uid[yielder]), int(uid[other])))
    return stop, hard, frozenset(decisions)


WATCH_BRAKE = 7.0  # [m/s^2] the braking the per-frame watch plans with (traffic.BRAKE_MAX is 9)
WATCH_MARGIN_M = 6.0  # [m] how far beyond that braking distance it looks
# [m] room it keeps beside a standing ego, each side: in a turn its corners leave the box on
# its route's tangent (a centre-steered 5 m car yaws ~15 deg off it in a 9 m turn), and an
# ego waiting at the junction edge has its front corner a few decimetres from that box
WATCH_SIDE_M = 0.5


def distance_to_standing(route, progress: float, speed: float, length: float, width: float,
                         boxes: np.ndarray) -> float:
    """[m] from a vehicle's front bumper to where it must stop short of the first of
    ``boxes`` (K, 4, 2) (slow vehicles as they stand) that its route runs into within
    its braking distance plus ``WATCH_MARGIN_M``; inf if none. The per-frame watch on
    the egos (TrafficRegulation.watch_egos): an ego is a policy that may stop anywhere at any
    moment, which the 0.5 s right-of-way check sees up to half a second late.
    One vehicle's :func:`distances_to_standing`."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4, 2)
    return float(distances_to_standing(RouteSet([route]), np.array([progress], dtype=np.float64),
                                       np.array([speed], dtype=np.float64), np.array([length], dtype=np.float64),
                                       np.array([width], dtype=np.float64), boxes,
                                       np.ones((1, len(boxes)), dtype=bool))[0])


def distances_to_standing(routes: RouteSet, progress: np.ndarray, speed: np.ndarray, length: np.ndarray,
                          width: np.ndarray, boxes: np.ndarray, watched: np.ndarray) -> np.ndarray:
    """(K,) :func:`distance_to_standing` of K vehicles at once [m]: vehicle k follows row
    k of ``routes``, is at ``progress[k]`` [m] with ``speed[k]`` [m/s] and box size
    ``length[k]``, ``width[k]`` [m], and watches the boxes ``boxes[watched[k]]`` of
    ``boxes`` (E, 4, 2); ``watched`` (K, E) bool."""
    k = len(progress)
    reach = speed * speed / (2 * WATCH_BRAKE) + WATCH_MARGIN_M  # (K,) [m]
    count = np.searchsorted(BLOCK_SAMPLES_M, reach, side="right")  # (K,) samples <= reach: a prefix each
    m = int(count.max(initial=0))
    if not k or not m or not len(boxes):
        return np.full(k, np.inf)
    ds = BLOCK_SAMPLES_M[:m]
    within = np.arange(m) < count[:, None]  # (K, m) the samples each one looks at
    pts, hd = routes.pose_at(progress[:, None] + ds)  # (K, m, 2)
    own_l, own_w = length + 2 * BLOCK_MARGIN_M, width + 2 * WATCH_SIDE_M  # (K,) [m]
    # bounding circles first (box centre = midpoint of its diagonal, radius = half of it):
    # only the few (vehicle, sample, box) triples whose circles meet get the exact test
    b_c = 0.5 * (boxes[:, 0] + boxes[:, 2])  # (E, 2)
    b_r = 0.5 * np.hypot(*(boxes[:, 0] - boxes[:, 2]).T)  # (E,)
    gap = pts[:, :, None, :] - b_c  # (K, m, E, 2)
    reach = 0.5 * np.hypot(own_l, own_w)[:, None, None] + b_r + 1e-6  # slack: rounding never drops a touch
    near = (gap[..., 0] ** 2 + gap[..., 1] ** 2 <= reach ** 2) & watched[:, None, :] & within[:, :, None]
    kk, mm, ee = np.nonzero(near)
    hit = np.zeros((k, m), dtype=bool)
    if len(kk):
        own = box_corners(pts[kk, mm], hd[kk, mm], own_l[kk], own_w[kk])
        touch = paired_boxes_overlap(own, boxes[ee])
        hit[kk[touch], mm[touch]] = True  # a sample is hit when any of its boxes touches it
    first = np.maximum(np.argmax(hit, axis=1) - 1, 0)
    return np.where(hit.any(axis=1), ds[first], np.inf)


def _block_points(routes: RouteSet, progress, length, width, now, a, b) -> np.ndarray:
    """Front-bumper stop points (route arc length [m]) of vehicles ``a[k]`` just before the
    box of ``b[k]`` as it stands: the last place along a's route (every 0.5 m) where its
    own box, lengthened by ``BLOCK_MARGIN_M``, stays clear of it (inf if none meets it
    within ``STOP_SEARCH_M``)."""
    m = len(BLOCK_SAMPLES_M)
    pts, hd = routes.pose_at(progress[a][:, None] + BLOCK_SAMPLES_M, which=a)  # (K, M, 2)
    own = box_corners(pts.reshape(-1, 2), hd.reshape(-1), np.repeat(length[a] + 2 * BLOCK_MARGIN_M, m),
                      np.repeat(width[a], m)).reshape(len(a), m, 4, 2)
    hit = paired_boxes_overlap(*np.broadcast_arrays(own, now[b][:, None]))  # (K, M)
    # the sample before the first touching one is clear; its front bumper is the stop
    first = np.maximum(np.argmax(hit, axis=1) - 1, 0)
    return np.where(hit.any(axis=1), progress[a] + BLOCK_SAMPLES_M[first] + length[a] / 2, np.inf)


def _stop_points(routes: RouteSet, progress, v_pred, length, width, big, first, a, b) -> np.ndarray:
    """Where each vehicle ``a[k]`` would stop for ``b[k]`` (route arc length [m]): before
    the first place along its route where its box meets the other's predicted path (at
    any time: a place, stable from one check to the next); the timed first meeting if
    that place lies beyond ``STOP_SEARCH_M``."""
    t = big.shape[1]
    m = len(STOP_SAMPLES_M)
    who = np.unique(a)
    own = np.zeros((len(routes), m, 4, 2))
    # each candidate yielder's route ahead, sampled every 1.5 m
    pts, hd = routes.pose_at(progress[who][:, None] + STOP_SAMPLES_M, which=who)  # (W, M, 2)
    own[who] = box_corners(pts.reshape(-1, 2), hd.reshape(-1), np.repeat(length[who] * LENGTH_FACTOR, m),
                           np.repeat(width[who] * WIDTH_FACTOR, m)).reshape(len(who), m, 4, 2)
    own_c = 0.5 * (own[:, :, 0] + own[:, :, 2])  # (N, M, 2) sample box centres
    big_c = 0.5 * (big[:, :, 0] + big[:, :, 2])  # (N, T, 2)
    radius = _big_box_radius(length, width)
    meet = (radius[a] + radius[b])[:, None, None]  # (2P, 1, 1) [m]
    gap = own_c[a][:, :, None] - big_c[b][:, None]  # (2P, M, T, 2)
    # only boxes whose bounding circles meet can touch
    kk, mm, tt = np.nonzero(gap[..., 0] ** 2 + gap[..., 1] ** 2 <= meet * meet)
    meet = np.zeros((len(a), m), dtype=bool)
    if len(kk):
        hit = paired_boxes_overlap(own[a[kk], mm], big[b[kk], tt])
        meet[kk[hit], mm[hit]] = True  # (2P, M)
    has = meet.any(axis=1)
    s_meet = np.where(has, progress[a] + STOP_SAMPLES_M[np.argmax(meet, axis=1)],
                      progress[a] + v_pred[a] * TIMES[np.minimum(first[a, b], t - 1)])
    return s_meet - YIELD_MARGIN_M


def crosswalk_gaps(front_s: np.ndarray, speed: np.ndarray, intervals: np.ndarray,
                   occupied: np.ndarray, ready: np.ndarray) -> np.ndarray:
    """(N,) distance [m] from each vehicle's front bumper to the crosswalk it must stop
    for (inf if none).

    ``front_s`` (N,) is the route arc length of each front bumper; ``intervals`` (N, K, 3)
    holds per vehicle up to K (crosswalk id, entry s, exit s) along its route, padded with
    id -1; ``occupied`` and ``ready`` (C,) say which crosswalks have someone on them or
    about to step out.
    """
    n = len(front_s)
    if not n or intervals.shape[1] == 0 or not (occupied.any() or ready.any()):
        return np.full(n, np.inf)
    cw = intervals[..., 0].astype(np.int64)  # (N, K)
    valid = cw >= 0
    cwc = np.where(valid, cw, 0)
    gap = intervals[..., 1] - CROSSWALK_MARGIN_M - front_s[:, None]  # (N, K)
    ahead = valid & (gap > -0.5)  # not yet onto it
    comfortable = speed[:, None] ** 2 <= 2 * COMFORT_DECEL * np.maximum(gap, 0.1)
    must = ahead & (occupied[cwc] | (ready[cwc] & comfortable))
    return np.where(must, np.maximum(gap, 0.0), np.inf).min(axis=1)
