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

import math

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
# [m] the first round of the stop-point box tests: this far past the first sample that may touch
FIRST_ROUND_M = 4.5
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


_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # n -> the (i, j) index pairs i < j, row-major


def _upper_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(i, j) of every pair i < j of n vehicles, in row-major order (np.triu_indices, cached)."""
    if n not in _PAIRS:
        _PAIRS[n] = np.triu_indices(n, 1)
    return _PAIRS[n]


def _unrelated_near_pairs(pos: np.ndarray, length: np.ndarray, width: np.ndarray, road_key: list,
                          next_key: list) -> tuple[np.ndarray, np.ndarray]:
    """(i, j), i < j in row-major order, of the pairs worth a conflict test: vehicles on
    unrelated roads whose predicted paths ``pos`` (N, T, 2) [m] come within box reach.
    Same road, or one road leading into the other (the next road of a route, or any road
    starting where the other ends): that is a leader and a follower, which IDM keeps apart."""
    ids: dict = {}  # a road or node name -> a small integer, for array comparisons
    codes = np.array([(ids.setdefault(r, len(ids)), -1 if nx is None else ids.setdefault(nx, len(ids)),
                       ids.setdefault(r[0], len(ids)), ids.setdefault(r[1], len(ids)))
                      for r, nx in zip(road_key, next_key)]).T  # (4, N): road, next road, from node, to node
    pi_, pj_ = _upper_pairs(len(road_key))
    lo, hi = pos.min(axis=1), pos.max(axis=1)  # (N, 2) bounds of each predicted path
    reach = (0.5 * LENGTH_FACTOR * (length[pi_] + length[pj_]) + 0.5 * (width[pi_] + width[pj_]))[:, None]
    ci, cj = codes[:, pi_], codes[:, pj_]  # (4, P)
    far = (lo[pi_] - hi[pj_] > reach) | (lo[pj_] - hi[pi_] > reach)  # (P, 2)
    keep = ~((ci[0] == cj[0]) | (ci[0] == cj[1]) | (ci[1] == cj[0]) | (ci[2] == cj[3]) | (ci[3] == cj[2])
             | far[:, 0] | far[:, 1])
    return pi_[keep], pj_[keep]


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
    if n < 2:
        return np.full(n, np.inf), np.zeros(n, dtype=bool), frozenset()
    routes = routes if isinstance(routes, RouteSet) else RouteSet(routes)  # every route query below is one call for all vehicles
    pos, head = predict_boxes(routes, progress, speed)
    pos[:, 0], head[:, 0] = position, heading  # t = 0 is where they are now
    pi_, pj_ = _unrelated_near_pairs(pos, length, width, road_key, next_key)
    conflicts = _first_meetings(pos, head, length, width, pi_, pj_) if len(pi_) else None
    if conflicts is None:
        return np.full(n, np.inf), np.zeros(n, dtype=bool), frozenset()
    ci, cj, first_i, first_j, big = conflicts
    # both directions of every pair at once: a = the one that might yield, b = the other
    a = np.concatenate([ci, cj])
    b = np.concatenate([cj, ci])
    s_stop, blocks, s_block = _stop_points(routes, progress, speed, position, heading, length, width, big,
                                           np.concatenate([first_i, first_j]), a, b)  # (2P,) each
    gap = s_stop - (progress[a] + length[a] / 2)
    # a stop point behind the bumper cannot be kept without parking in the conflict
    can_stop = ((gap > -PAST_STOP_M) & (speed[a] ** 2 <= 2 * MAX_YIELD_DECEL * np.maximum(gap, 0.0) + 1e-9)).tolist()
    return _decide(ci.tolist(), cj.tolist(), a.tolist(), b.tolist(), blocks.tolist(), can_stop, s_stop.tolist(),
                   s_block.tolist(), n, priority.tolist(), uid.tolist(), position, heading, previous)


def _first_meetings(pos, head, length, width, pi_, pj_):
    """The candidate pairs (i, j) that conflict: their enlarged boxes meet at instants less
    than ``TIME_GAP_S`` apart. Returns (i, j, i's first step meeting j's path, j's first
    step meeting i's path), each (C,) in the order of the candidates, and the enlarged
    boxes (N, T, 4, 2) of the predicted paths ``pos`` (N, T, 2) [m], ``head`` (N, T)
    [rad]; None when no pair conflicts."""
    n, t = head.shape
    # boxes whose bounding circles meet, at instants close enough in time: only those
    # get the exact box test (circles apart = boxes apart, so this changes no result)
    radius = _big_box_radius(length, width)
    meet = (radius[pi_] + radius[pj_])[:, None, None]
    px, py = pos[..., 0], pos[..., 1]
    dx = px[pi_][:, :, None] - px[pj_][:, None, :]  # (P, T, T)
    dy = py[pi_][:, :, None] - py[pj_][:, None, :]
    pk, ti, tj = np.nonzero((dx * dx + dy * dy <= meet * meet) & _DT_OK)
    if not len(pk):
        return None
    big = box_corners(pos.reshape(-1, 2), head.reshape(-1), np.repeat(length * LENGTH_FACTOR, t),
                      np.repeat(width * WIDTH_FACTOR, t)).reshape(n, t, 4, 2)
    hit = paired_boxes_overlap(big[pi_[pk], ti], big[pj_[pk], tj])
    pk, ti, tj = pk[hit], ti[hit], tj[hit]
    if not len(pk):
        return None
    # np.nonzero runs row-major: a pair's hits are contiguous, in increasing ti
    start = np.flatnonzero(np.concatenate([[True], pk[1:] != pk[:-1]]))
    pair = pk[start]
    return pi_[pair], pj_[pair], ti[start], np.minimum.reduceat(tj, start), big


def _decide(ci, cj, a, b, blocks, can_stop, s_stop, s_block, n, priority, uid, position, heading, previous):
    """Who yields in each conflicting pair (``ci[k]``, ``cj[k]``): the stop points, hard
    flags and decisions that :func:`right_of_way` returns. Directions k (i yields to j)
    and k + C (j yields to i) index ``a``, ``b``, ``blocks``, ``can_stop``, ``s_stop``
    and ``s_block`` (Python lists, as ``priority`` and ``uid``)."""
    stop = [np.inf] * n
    hard = [False] * n
    decisions: set[tuple[int, int]] = set()
    n_pairs = len(ci)
    for k in range(n_pairs):
        i, j = ci[k], cj[k]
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
        yielder, other = a[d], b[d]
        if blocks[d] and math.isfinite(s_block[d]):
            # the standing one is not going to move out of the way: stop just before it,
            # whatever the braking (the comfortable point may already lie behind)
            stop[yielder] = min(stop[yielder], s_block[d])
            hard[yielder] = True
        else:
            stop[yielder] = min(stop[yielder], s_stop[d])
        decisions.add((uid[yielder], uid[other]))
    return np.array(stop), np.array(hard), frozenset(decisions)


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


_NO_INDEX = np.zeros(0, dtype=np.int64)


def _first_few(near: np.ndarray, spacing_m: float) -> np.ndarray:
    """(G, S) bool: the samples (spacing ``spacing_m`` [m]) at most ``FIRST_ROUND_M``
    past the first one of each row of ``near`` (G, S) bool, those the first round tests."""
    first = np.argmax(near, axis=1)  # (G,) 0 where none: that row has nothing to test
    return np.arange(near.shape[1]) <= (first + int(FIRST_ROUND_M / spacing_m))[:, None]


def _stop_points(routes: RouteSet, progress, speed, position, heading, length, width, big, first, a, b):
    """Where each vehicle ``a[k]`` would stop for ``b[k]`` (route arc length [m] of its
    front bumper), with ``first[k]`` a's first step meeting b's predicted path and ``big``
    (N, T, 4, 2) the enlarged predicted boxes. Returns, each (K,):

    - the comfortable stop point: before the first place along a's route where its box
      meets b's predicted path (at any time: a place, stable from one check to the next);
      the timed first meeting if that place lies beyond ``STOP_SEARCH_M``;
    - whether b stands in a's way: b is stopped and a's predicted path meets b's box as
      it stands;
    - the stop point short of that box: the last place along a's route (every 0.5 m)
      where its own box, lengthened by ``BLOCK_MARGIN_M``, stays clear of it (inf if none
      meets it within ``STOP_SEARCH_M``, or b does not stand in a's way).

    Only boxes whose bounding circles meet get the exact box test, and since only the
    first touching sample along a's route matters, in two rounds: first the samples up
    to ``FIRST_ROUND_M`` past the first candidate, then the rest for the directions that
    found no touch there (the same boxes, tested the same way: the same result). Each
    round's box tests are one :func:`paired_boxes_overlap` call, and a's route ahead is
    posed in one call: at a few hundred boxes a call's fixed cost outweighs theirs."""
    m, mb = len(STOP_SAMPLES_M), len(BLOCK_SAMPLES_M)
    # directions whose other one is stopped: a's predicted boxes, and its lengthened
    # boxes along its route, against b's box as it stands
    q = np.flatnonzero(speed[b] < STANDING_MPS)
    aq, bq = a[q], b[q]
    # a's route ahead every 1.5 m, and where b is stopped every 0.5 m, in one call
    s_ahead = np.concatenate([(progress[a][:, None] + STOP_SAMPLES_M).ravel(),
                              (progress[aq][:, None] + BLOCK_SAMPLES_M).ravel()])
    pts, hd = routes.pose_at(s_ahead, which=np.concatenate([np.repeat(a, m), np.repeat(aq, mb)]))
    own = box_corners(pts[:len(a) * m], hd[:len(a) * m], np.repeat(length[a] * LENGTH_FACTOR, m),
                      np.repeat(width[a] * WIDTH_FACTOR, m)).reshape(len(a), m, 4, 2)
    pts, hd = pts[len(a) * m:].reshape(len(q), mb, 2), hd[len(a) * m:].reshape(len(q), mb)  # (Q, MB)
    own_c = 0.5 * (own[:, :, 0] + own[:, :, 2])  # (K, M, 2) sample box centres
    big_c = 0.5 * (big[:, :, 0] + big[:, :, 2])  # (N, T, 2)
    radius = _big_box_radius(length, width)
    reach = (radius[a] + radius[b])[:, None, None]  # (K, 1, 1) [m]
    gap = own_c[:, :, None] - big_c[b][:, None]  # (K, M, T, 2)
    near = gap[..., 0] ** 2 + gap[..., 1] ** 2 <= reach * reach  # (K, M, T) a's sample boxes and b's path
    soon = _first_few(near.any(axis=2), STOP_SAMPLES_M[1])[:, :, None]
    kk, mm, tt = np.nonzero(near & soon)  # the first round: (direction, sample, step)
    meet = np.zeros((len(a), m), dtype=bool)  # a's sample box meets b's path
    blocks_q = np.zeros(len(q), dtype=bool)
    touch = np.zeros((len(q), mb), dtype=bool)  # a's lengthened box meets b's
    qb = tb = qc = mc = _NO_INDEX
    if len(q):
        now = box_corners(position[bq], heading[bq], length[bq], width[bq])  # (Q, 4, 2)
        now_c = 0.5 * (now[:, 0] + now[:, 2])  # (Q, 2)
        now_r = 0.5 * np.hypot(length[bq], width[bq])  # (Q,) [m]
        gap = big_c[aq] - now_c[:, None]  # (Q, T, 2)
        reach = (radius[aq] + now_r)[:, None]
        qb, tb = np.nonzero(gap[..., 0] ** 2 + gap[..., 1] ** 2 <= reach * reach)  # (q, step)
        clear_l, clear_w = length[aq] + 2 * BLOCK_MARGIN_M, width[aq]  # (Q,) [m]
        gap = pts - now_c[:, None]  # (Q, MB, 2)
        reach = (0.5 * np.hypot(clear_l, clear_w) + now_r + CIRCLE_SLACK_M)[:, None]
        near_q = gap[..., 0] ** 2 + gap[..., 1] ** 2 <= reach * reach  # (Q, MB)
        soon_q = _first_few(near_q, BLOCK_SAMPLES_M[1])
        qc, mc = np.nonzero(near_q & soon_q)  # the first round: (q, sample)
    for last_round in (False, True):
        side_a, side_b = [own[kk, mm]], [big[b[kk], tt]]
        if len(qb):
            side_a.append(big[aq[qb], tb])
            side_b.append(now[qb])
        if len(qc):
            side_a.append(box_corners(pts[qc, mc], hd[qc, mc], clear_l[qc], clear_w[qc]))
            side_b.append(now[qc])
        hit = paired_boxes_overlap(np.concatenate(side_a), np.concatenate(side_b))
        h1, h2 = len(kk), len(kk) + len(qb)
        meet[kk[hit[:h1]], mm[hit[:h1]]] = True
        blocks_q[qb[hit[h1:h2]]] = True
        touch[qc[hit[h2:]], mc[hit[h2:]]] = True
        if last_round:
            break
        # the second round: the rest, for the directions without a touch in the first
        kk, mm, tt = np.nonzero(near & ~soon & ~meet.any(axis=1)[:, None, None])
        qb = tb = _NO_INDEX
        if len(q):
            qc, mc = np.nonzero(near_q & ~soon_q & (blocks_q & ~touch.any(axis=1))[:, None])
        if not (len(kk) or len(qc)):
            break
    s_meet = np.where(meet.any(axis=1), progress[a] + STOP_SAMPLES_M[np.argmax(meet, axis=1)],
                      progress[a] + np.maximum(speed[a], CREEP_MPS) * TIMES[first])
    blocks = np.zeros(len(a), dtype=bool)
    blocks[q] = blocks_q
    # the sample before the first touching one is clear; its front bumper is the stop
    before = np.maximum(np.argmax(touch, axis=1) - 1, 0)
    s_block = np.full(len(a), np.inf)
    s_block[q] = np.where(blocks_q & touch.any(axis=1), progress[aq] + BLOCK_SAMPLES_M[before] + length[aq] / 2,
                          np.inf)
    return s_meet - YIELD_MARGIN_M, blocks, s_block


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
