"""The delivered-in-time measure on constructed drives: which road users are conflicts,
which are hidden, which were delivered in time, and how old their information was."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coopdrive.metrics.delivery import CORRIDOR_M, NEAR_PATH_M, DeliveryLog

DT = 0.5


def _straight_route(length=200.0):
    s = np.arange(0.0, length + 1.0)
    return np.column_stack([s, np.zeros_like(s)]), s  # along +x from the origin


def _drive(users, steps=30, ego_speed=5.0, visible=lambda k, uid: False, held=lambda k, t: {}):
    """The ego drives the straight route at ego_speed from s = 0; ``users`` maps id ->
    f(t) -> (x, y). Returns the record."""
    log = DeliveryLog(*_straight_route())
    for k in range(steps):
        t = k * DT
        ids = np.array(sorted(users))
        xy = np.array([users[u](t) for u in ids])
        log.step(t, ego_speed * t, ids, xy, np.array([visible(k, u) for u in ids]), held(k, t))
    return log.record()


def crossing(t0, x=40.0):
    """A user crossing the route at x, on it (|y| <= 1) from t0 to t0 + 1 s."""
    return lambda t: (x, 4.0 * (t - t0) - 2.0)


def test_a_crossing_user_hidden_and_delivered():
    # the ego is at 20 m at t=4; the user crosses at x=40 (20 m ahead) from t=4: a conflict at t=4.
    # The inbox holds it from t=2 on, measured 0.5 s before each step.
    rec = _drive({7: crossing(4.0)}, held=lambda k, t: {7: t - 0.5} if t >= 2.0 else {})
    assert (rec["conflicts"], rec["hidden_conflicts"], rec["hidden_delivered"]) == (1, 1, 1)
    assert rec["delivered_share"] == 1.0 and rec["info_age_s"] == pytest.approx(0.5)


def test_information_after_the_warning_window_is_too_late():
    # the conflict is at t=4 (user enters the path 20 m ahead); the window ends at 3 s. Held from 3.5 s: too late
    rec = _drive({7: crossing(4.0)}, held=lambda k, t: {7: t} if t >= 3.5 else {})
    assert (rec["hidden_conflicts"], rec["hidden_delivered"]) == (1, 0)
    assert rec["delivered_share"] == 0.0 and math.isnan(rec["info_age_s"])
    # held exactly at the window's end (conflict - 1 s) counts, with the age at that step
    rec = _drive({7: crossing(4.0)}, held=lambda k, t: {7: 1.0} if t == 3.0 else {})
    assert rec["hidden_delivered"] == 1 and rec["info_age_s"] == pytest.approx(2.0)


def test_a_user_the_camera_saw_in_the_window_is_not_hidden():
    rec = _drive({7: crossing(4.0)}, visible=lambda k, uid: k == 4)  # seen at t=2 s
    assert (rec["conflicts"], rec["hidden_conflicts"]) == (1, 0)
    assert math.isnan(rec["delivered_share"])
    # seen only at the conflict step itself (too late to count as a warning): hidden
    assert _drive({7: crossing(4.0)}, visible=lambda k, uid: k == 8)["hidden_conflicts"] == 1


def test_users_off_the_path_behind_or_too_far_ahead_are_no_conflicts():
    users = {
        1: lambda t: (60.0, CORRIDOR_M + 1.0),  # a parked car beside the road, next to the route
        2: lambda t: (max(5.0 * t - 10.0, 0.0), 0.0),  # a follower 10 m behind the ego
        3: lambda t: (5.0 * t + NEAR_PATH_M + 15.0, 0.0),  # a lead car 45 m ahead, driving away
    }
    rec = _drive(users)
    assert rec["conflicts"] == 0 and rec["hidden_conflicts"] == 0


def test_a_conflict_with_no_step_before_it_is_left_out():
    # on the path 10 m ahead from t=0: no warning window exists
    rec = _drive({5: lambda t: (10.0, 0.0)}, steps=4)
    assert rec["conflicts"] == 0


def test_counts_pool_over_users():
    users = {1: crossing(4.0), 2: crossing(6.0, x=50.0), 3: crossing(5.0, x=45.0)}
    held = lambda k, t: {1: t, 3: t - 1.0} if t >= 1.0 else {}  # noqa: E731
    rec = _drive(users, held=held, visible=lambda k, uid: uid == 2)
    assert (rec["conflicts"], rec["hidden_conflicts"], rec["hidden_delivered"]) == (3, 2, 2)
    assert rec["info_age_sum_s"] == pytest.approx(0.0 + 1.0) and rec["info_age_s"] == pytest.approx(0.5)


def test_bad_route_shapes_are_named():
    with pytest.raises(ValueError, match=r"expected \(M, 2\) and \(M,\)"):
        DeliveryLog(np.zeros((3, 2)), np.zeros(4))
