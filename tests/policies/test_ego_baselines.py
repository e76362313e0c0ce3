"""The non-privileged baselines: constant velocity, camera-only IDM, camera + V2X IDM."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.environment.context import VisibleObjects
from coopdrive.policies.ego import ConstantVelocity, IdmCamera, IdmV2x, V2xParams
from coopdrive.policies.idm import IdmParams, plan_along_path
from coopdrive.policies.prediction import Obstacles, constant_velocity
from coopdrive.policies.registry import make_agent

ROUTE = np.stack([np.arange(40) * 2.5, np.zeros(40)], axis=-1)  # straight ahead, 100 m


def _nothing_visible() -> VisibleObjects:
    z = np.zeros(0)
    return VisibleObjects(ids=np.zeros(0, np.int64), classes=np.zeros(0, np.int8), position=np.zeros((0, 2)),
                          velocity=np.zeros((0, 2)), heading=z, length=z, width=z)


def _ctx(speed: float = 8.0, visible: VisibleObjects | None = None):
    return SimpleNamespace(route=ROUTE, route_end_m=97.5, speed_mps=speed, speed_limit_mps=10.0, length_m=5.0,
                           width_m=2.0, visible=visible or _nothing_visible(), world=None, index=-1, snapshot=None)


def _obs(tokens: list[list[float]] = ()):
    v2x = np.zeros((16, 13), np.float32)
    mask = np.zeros(16, bool)
    for k, t in enumerate(tokens):
        v2x[k], mask[k] = t, True
    return {"v2x": v2x, "v2x_mask": mask}


def _token(x, y, vx, vy, cls=10, length=4.5, width=1.8):
    t = [x, y, 0.0, length, width, 1.5, 0.0, 1.0, vx, vy, 0.0, 0.0, 0.0]
    t[cls] = 1.0
    return t


def test_constant_velocity_extrapolates_exactly():
    plan = ConstantVelocity().plan(None, _ctx(speed=7.3))
    assert plan.shape == (6, 2) and plan.dtype == np.float32
    waypoints = np.cumsum(plan, axis=0)
    np.testing.assert_allclose(waypoints[:, 0], 7.3 * 0.5 * np.arange(1, 7), rtol=1e-6)
    assert np.all(waypoints[:, 1] == 0.0)


def test_idm_cruises_on_an_empty_road_and_stays_in_the_action_space():
    policy = IdmCamera()
    plan = policy.plan(_obs(), _ctx(speed=8.0))
    assert policy.last.name == "cruise@1" and policy.last.safe
    steps = plan[:, 0]
    assert np.all(np.diff(steps) >= -1e-6) and steps[-1] <= 10.0 * 0.5 + 1e-6  # speeds up toward the limit
    assert np.allclose(plan[:, 1], 0.0, atol=1e-6)


def test_idm_stops_behind_a_standing_car_in_its_lane():
    ob = constant_velocity([[20.0, 0.0]], [[0.0, 0.0]], [0.0], [4.5], [1.8], IdmParams().times)
    d = plan_along_path(ROUTE, 8.0, 10.0, 5.0, 2.0, ob, IdmParams())
    reach = np.cumsum(d.plan[:, 0])[-1]
    assert d.safe and reach < 20.0 - 2.5 - 2.25  # stays behind the car's rear bumper
    assert d.plan[-1, 0] < d.plan[0, 0]  # braking


def test_idm_yields_to_a_crossing_car_it_knows_about():
    # a car 30 m ahead crossing from the right at 10 m/s: it meets the ego's path in ~2.5 s
    ob = constant_velocity([[30.0, -25.0]], [[0.0, 10.0]], [np.pi / 2], [4.5], [1.8], IdmParams().times)
    free = plan_along_path(ROUTE, 10.0, 10.0, 5.0, 2.0, Obstacles.empty(len(IdmParams().times)), IdmParams())
    yielding = plan_along_path(ROUTE, 10.0, 10.0, 5.0, 2.0, ob, IdmParams())
    assert np.isfinite(yielding.zones).any()
    assert yielding.plan[:, 0].sum() < free.plan[:, 0].sum() - 3.0


def test_v2x_idm_yields_to_a_car_only_v2x_reports_and_camera_idm_does_not():
    crossing = _token(30.0, -25.0, 0.0, 10.0)
    camera, v2x = IdmCamera(), IdmV2x()
    plan_camera = camera.plan(_obs([crossing]), _ctx(speed=10.0))
    plan_v2x = v2x.plan(_obs([crossing]), _ctx(speed=10.0))
    assert camera.last.name == "cruise@1"
    assert plan_v2x[:, 0].sum() < plan_camera[:, 0].sum() - 3.0


def test_v2x_idm_drops_its_own_echo_and_camera_duplicates():
    vis = VisibleObjects(ids=np.array([7]), classes=np.zeros(1, np.int8), position=np.array([[40.0, 3.5]]),
                         velocity=np.zeros((1, 2)), heading=np.zeros(1), length=np.array([4.5]),
                         width=np.array([1.8]))
    tokens = [_token(0.3, 0.1, 8.0, 0.0), _token(40.8, 3.2, 0.0, 0.0), _token(60.0, -20.0, 0.0, 0.0, cls=11)]
    ob = IdmV2x().obstacles(_obs(tokens), _ctx(visible=vis))
    assert len(ob) == 2  # the camera's car + the pedestrian; the ego's echo and the duplicate are gone
    assert ob.vulnerable.tolist() == [False, True]


def test_presets_build_the_registered_policies_and_reject_unknown_params():
    assert isinstance(make_agent("constant-velocity", role="ego"), ConstantVelocity)
    assert type(make_agent("idm-camera", role="ego")) is IdmCamera
    v2x = make_agent("idm-v2x", role="ego", overrides=["params.duplicate_m=3.0"])
    assert isinstance(v2x, IdmV2x) and v2x.params.duplicate_m == 3.0
    assert make_agent("expert", role="ego").privileged and not v2x.privileged
    with pytest.raises(ConfigError, match="speed_fraction"):
        make_agent("idm-camera", role="ego", overrides=["params.speed_fraction=2"])
    with pytest.raises(ConfigError, match="duplicate_m"):
        V2xParams(duplicate_m=-1.0)


def _leader(x: float, v: float = 0.0) -> Obstacles:
    return constant_velocity([[x, 0.0]], [[v, 0.0]], [0.0], [4.5], [1.8], IdmParams().times)


def test_idm_waits_before_a_crosswalk_the_slow_leader_leaves_no_room_behind():
    keep_clear = np.array([[12.0, 16.0]])  # a crosswalk 12..16 m ahead of the ego's centre
    # the leader stands just past it: queueing behind it would stop the ego on the crosswalk
    d = plan_along_path(ROUTE, 6.0, 10.0, 5.0, 2.0, _leader(22.0), IdmParams(), keep_clear=keep_clear)
    assert d.s[-1] + 2.5 <= 12.0 + 1e-6  # front bumper before the crosswalk
    # with room for the ego past the crosswalk it queues up behind the leader as usual
    d = plan_along_path(ROUTE, 6.0, 10.0, 5.0, 2.0, _leader(30.0), IdmParams(), keep_clear=keep_clear)
    assert d.s[-1] - 2.5 > 16.0
    # and behind a leader that drives on it does not wait at all
    d = plan_along_path(ROUTE, 6.0, 10.0, 5.0, 2.0, _leader(22.0, v=8.0), IdmParams(), keep_clear=keep_clear)
    assert d.s[-1] > 20.0


def test_blocks_counts_only_keep_clear_intervals_not_entered_yet():
    from coopdrive.policies.idm import _blocks

    kc = np.array([[1.0, 5.0], [6.0, 20.0]])  # a crosswalk the front bumper (2.5 m) is on, then the junction
    standing_on_both = np.array([7.9, 8.0])  # ends at 8 m, slow: its box covers 5.5..10.5
    assert _blocks(standing_on_both, kc, 5.0) == 1  # the junction only: the crosswalk is entered already
    assert _blocks(np.array([3.0, 3.0]), kc, 5.0) == 0  # ends on the crosswalk it is on: nothing new
    assert _blocks(np.array([7.0, 8.0]), kc, 5.0) == 0  # 4 m/s: it is clearing it


def _walker(x: float, y: float, heading: float) -> Obstacles:
    return constant_velocity([[x, y]], [[0.0, 0.0]], [heading], [0.5], [0.5], IdmParams().times, vulnerable=[True])


def test_idm_moves_off_past_a_walker_waiting_beside_its_bumper():
    # a pedestrian held up by the standing ego, 1.2 m beside its front corner: inside the
    # ego's margins plus the walker's pad, so with those every move (standing included)
    # conflicts; the bare boxes clear by 0.5 m and the ego drives on (and releases it)
    d = plan_along_path(ROUTE, 0.0, 10.0, 5.0, 2.0, _walker(2.5, 2.2, -np.pi / 2), IdmParams())
    assert d.safe and d.s[-1] > 5.0
    # one standing in front of the bumper still stops it
    d = plan_along_path(ROUTE, 0.0, 10.0, 5.0, 2.0, _walker(3.5, 0.5, -np.pi / 2), IdmParams())
    assert d.s[-1] < 0.5


def test_only_users_heading_its_way_lead_the_ego():
    from coopdrive.geometry import Polyline
    from coopdrive.policies.idm import _leader

    same = constant_velocity([[20.0, 0.5]], [[0.0, 0.0]], [0.2], [4.5], [1.8], IdmParams().times)
    gap, _ = _leader(Polyline(ROUTE), same, 5.0, IdmParams())
    assert gap == pytest.approx(20.0 - 2.5 - 0.5 * (4.5 * np.cos(0.2) + 1.8 * np.sin(0.2)), abs=1e-6)
    # turning into the opposite lane, or crossing: a conflict zone, not a car to queue behind
    for heading in (np.pi, 0.6 * np.pi, -np.pi / 2):
        other = constant_velocity([[20.0, 0.5]], [[0.0, 0.0]], [heading], [4.5], [1.8], IdmParams().times)
        assert _leader(Polyline(ROUTE), other, 5.0, IdmParams())[0] == np.inf


def test_idm_slows_for_a_bend_to_its_lateral_acceleration_limit():
    lead = np.stack([np.arange(0.0, 15.0, 2.5), np.zeros(6)], axis=-1)
    t = np.linspace(0.0, np.pi / 2, 12)[1:]
    arc = lead[-1] + 2.5 + np.stack([9.0 * np.sin(t), -9.0 * (1 - np.cos(t))], axis=-1) - [2.5, 0.0]
    route = np.vstack([lead, arc, arc[-1] + np.stack([np.zeros(20), -2.5 * np.arange(1, 21)], axis=-1)])
    p = IdmParams(horizon_s=6.0)
    d = plan_along_path(route, 12.0, 14.0, 5.0, 2.0, Obstacles.empty(len(p.times)), p)
    speed = np.diff(np.concatenate([[0.0], d.s])) / 0.25
    on_arc = (d.s > 12.5 + 3.0) & (d.s < 12.5 + 9.0 * np.pi / 2 - 3.0)
    assert on_arc.any()
    assert np.all(speed[on_arc] ** 2 / 9.0 < 1.2 * p.bend_lat_accel)  # ~5.2 m/s, not the 14 m/s limit
