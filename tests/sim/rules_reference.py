"""The right-of-way check as it was before it was sped up (issue 13), kept verbatim as
the reference that :mod:`coopdrive.sim.rules`' faster version must equal bit for bit
(tests/sim/test_right_of_way_reference.py). Only its name changed; constants and
``predict_boxes`` come from the module itself."""

from __future__ import annotations

import numpy as np

from coopdrive.conventions import STANDING_MPS
from coopdrive.geometry import box_corners, paired_boxes_overlap
from coopdrive.sim.routes import RouteSet
from coopdrive.sim.rules import (
    _DT_OK,
    BLOCK_MARGIN_M,
    BLOCK_SAMPLES_M,
    CREEP_MPS,
    LENGTH_FACTOR,
    MAX_YIELD_DECEL,
    PAST_STOP_M,
    STOP_SAMPLES_M,
    TIMES,
    WIDTH_FACTOR,
    YIELD_MARGIN_M,
    _big_box_radius,
    predict_boxes,
)


def reference_right_of_way(routes, progress: np.ndarray, speed: np.ndarray, position: np.ndarray, heading: np.ndarray,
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
