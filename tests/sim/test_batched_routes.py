"""The batched route queries of the rules (sim/routes.py RouteSet, rules.distances_to_standing)
equal the per-vehicle ones bit for bit, on seeded random inputs and at the edges: no
vehicles, one vehicle, vehicles sharing a route, no boxes to watch."""

from __future__ import annotations

import numpy as np

from coopdrive.geometry import box_corners, paired_boxes_overlap
from coopdrive.sim import rules
from coopdrive.sim.roads import build_layout
from coopdrive.sim.routes import RouteBook, RouteSet

from sim_helpers import quiet


def _routes() -> list:
    layout = build_layout(quiet().world)
    book = RouteBook(layout)
    return [book.route(layout.entries[e], dest) for e in sorted(layout.entries)
            for dest in sorted(set(layout.exits[e].values()))]


ROUTES = _routes()


def test_route_set_poses_and_bend_slowing_equal_each_route_s_own():
    rng = np.random.default_rng(3)
    for n in (1, 2, 9, 30):
        picks = [ROUTES[i] for i in rng.integers(0, len(ROUTES), n)]  # shared routes too
        rs = RouteSet(picks)
        lengths = np.array([r.length for r in picks])
        s = rng.uniform(-0.2, 1.2, (n, 7)) * lengths[:, None]  # beyond both ends too
        s[:, 0] = 0.0
        s[:, 1] = lengths  # the last sample
        s[:, 2] = [r.arclength[int(rng.integers(len(r.arclength)))] for r in picks]  # on a sample
        xy, h = rs.pose_at(s)
        which = rng.integers(0, n, 4)
        xy_w, _ = rs.pose_at(s[which], which=which)
        s_now = rng.uniform(0.0, 1.0, n) * lengths
        v = rng.uniform(0.0, 12.0, n)
        times = rules.TIMES[1:]
        slowed = rs.slowed_for_bends(s_now, s_now[:, None] + v[:, None] * times, times, rules.CREEP_MPS)
        for k, r in enumerate(picks):
            xy_k, h_k = r.pose_at(s[k])
            np.testing.assert_array_equal(xy[k], xy_k)
            np.testing.assert_array_equal(h[k], h_k)
            np.testing.assert_array_equal(
                slowed[k], r.slowed_for_bends(s_now[k], s_now[k] + v[k] * times, times, rules.CREEP_MPS))
        np.testing.assert_array_equal(xy_w, xy[which])
    empty = RouteSet([])
    assert len(empty) == 0 and empty.pose_at(np.zeros((0, 3)))[0].shape == (0, 3, 2)
    assert rules.predict_boxes([], np.zeros(0), np.zeros(0))[0].shape == (0, len(rules.TIMES), 2)


def test_route_set_subset_equals_a_set_of_those_routes():
    rng = np.random.default_rng(5)
    picks = [ROUTES[i] for i in rng.integers(0, len(ROUTES), 12)]
    full = RouteSet(picks)
    which = np.array([7, 0, 3, 3, 11])
    sub, direct = full.subset(which), RouteSet([picks[i] for i in which])
    lengths = np.array([picks[i].length for i in which])
    s = rng.uniform(-0.2, 1.2, (len(which), 9)) * lengths[:, None]
    for a, b in zip(sub.pose_at(s), direct.pose_at(s)):
        np.testing.assert_array_equal(a, b)
    times = rules.TIMES[1:]
    s_now = rng.uniform(0.0, 1.0, len(which)) * lengths
    free = s_now[:, None] + 9.0 * times
    np.testing.assert_array_equal(sub.slowed_for_bends(s_now, free, times, rules.CREEP_MPS),
                                  direct.slowed_for_bends(s_now, free, times, rules.CREEP_MPS))
    assert len(full.subset(np.zeros(0, dtype=np.int64))) == 0


def _one_vehicle(route, progress, speed, length, width, boxes) -> float:
    """The per-vehicle path the batched watch replaced: its samples, its box, each box."""
    reach = speed * speed / (2 * rules.WATCH_BRAKE) + rules.WATCH_MARGIN_M
    ds = rules.BLOCK_SAMPLES_M[rules.BLOCK_SAMPLES_M <= reach]
    pts, hd = route.pose_at(progress + ds)
    own = box_corners(pts, hd, np.full(len(ds), length + 2 * rules.BLOCK_MARGIN_M),
                      np.full(len(ds), width + 2 * rules.WATCH_SIDE_M))
    hit = np.array([[bool(paired_boxes_overlap(o, b)) for b in boxes] for o in own]).reshape(len(ds), -1).any(axis=1)
    return float(ds[max(int(np.argmax(hit)) - 1, 0)]) if hit.any() else np.inf


def test_distances_to_standing_equal_one_vehicle_at_a_time():
    rng = np.random.default_rng(4)
    found = 0
    for n, e in ((1, 1), (6, 3), (12, 2), (5, 0)):
        picks = [ROUTES[i] for i in rng.integers(0, len(ROUTES), n)]
        progress = rng.uniform(0.0, 0.7, n) * np.array([r.length for r in picks])
        speed = rng.uniform(0.0, 14.0, n)
        length, width = rng.uniform(4.0, 11.0, n), rng.uniform(1.8, 2.6, n)
        # boxes standing on the routes ahead, some beside them
        ahead = [p.pose_at(np.array([s + rng.uniform(3.0, 30.0)])) for p, s in zip(picks[:e], progress[:e])]
        boxes = np.concatenate([np.zeros((0, 4, 2))] + [box_corners(xy + rng.normal(0.0, 1.0, 2), hd, 5.0, 2.0)
                                                         for xy, hd in ahead])
        watched = rng.random((n, e)) < 0.7
        got = rules.distances_to_standing(RouteSet(picks), progress, speed, length, width, boxes, watched)
        for k in range(n):
            args = (picks[k], float(progress[k]), float(speed[k]), float(length[k]), float(width[k]), boxes[watched[k]])
            assert got[k] == _one_vehicle(*args) == rules.distance_to_standing(*args)
        found += int(np.isfinite(got).sum())
    assert found >= 3  # the test is not vacuous: boxes were found in the way
    none = rules.distances_to_standing(RouteSet([]), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0),
                                       np.zeros((2, 4, 2)), np.zeros((0, 2), dtype=bool))
    assert none.shape == (0,)


def _slowed_reference(route, s_now, s_free, times, floor_mps=0.0):
    """Route.slowed_for_bends as first written: curve_speed per step, numpy's own floats."""
    out = np.empty(len(times))
    here, s_prev, t_prev = float(s_now), float(s_now), 0.0
    for k, (sk, t) in enumerate(zip(np.asarray(s_free, dtype=np.float64).tolist(), times.tolist())):
        here += min(sk - s_prev, max(route.curve_speed(here), floor_mps) * (t - t_prev))
        out[k], s_prev, t_prev = here, sk, t
    return out


def test_bend_slowing_of_sets_and_routes_equals_the_step_by_step_reference_at_the_edges():
    """From before the route start to past its end, standing and fast, with and without a
    floor, on uneven time steps; no rows, one row, rows sharing a route; RouteSet's cached
    tables per (floor, step) reused across calls and floors."""
    rng = np.random.default_rng(9)
    uneven = np.array([0.25, 0.5, 1.5, 1.6, 3.0])
    slowed_somewhere = False
    for times in (rules.TIMES[1:], uneven):
        for floor in (0.0, rules.CREEP_MPS, 0.0, 20.0):
            for n in (0, 1, 2, 13):
                picks = [ROUTES[i] for i in rng.integers(0, len(ROUTES), n)]
                lengths = np.array([r.length for r in picks]).reshape(n)
                s_now = rng.uniform(-0.1, 1.1, n) * lengths
                if n:
                    s_now[0] = -3.0  # before the start: the first table entry
                v = rng.uniform(0.0, 15.0, n)
                v[-1:] = 0.0  # standing: the floor decides nothing
                free = s_now[:, None] + v[:, None] * times
                got = RouteSet(picks).slowed_for_bends(s_now, free, times, floor)
                assert got.shape == (n, len(times)) and got.flags.c_contiguous
                for k, r in enumerate(picks):
                    want = _slowed_reference(r, s_now[k], free[k], times, floor)
                    assert got[k].tobytes() == want.tobytes()
                    assert r.slowed_for_bends(s_now[k], free[k], times, floor).tobytes() == want.tobytes()
                    slowed_somewhere |= bool((want < free[k]).any())
    assert slowed_somewhere  # some bend slowed someone: the table lookups are tested
