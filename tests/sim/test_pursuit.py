"""The plan follower (pure pursuit + PI speed) on its own: on a feasible plan the executed path stays close.

Stated tolerance (also in docs/world.md): executed position within 0.35 m of every
waypoint at its time stamp and within 0.35 m laterally of the plan's polyline, for
plans a car can drive (arcs down to 25 m radius at 8 m/s, a 3.5 m lane change at
10 m/s, accelerating 5 -> 10 m/s, braking 8 -> 0 m/s), tracked open loop for 3 s.
"""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from coopdrive.sim import frames
from coopdrive.sim.config import ControllerConfig
from coopdrive.geometry import displacements_to_waypoints, frame_to_world, polyline_arclength, project_on_polyline
from coopdrive.sim.pursuit import PlanFollower, interp_scalar

WAYPOINT_TOL_M = 0.35
LATERAL_TOL_M = 0.35
T = np.arange(0.0, 3.01, 0.5)  # [s] plan time stamps, origin included


def _arc(v: float, radius: float) -> np.ndarray:
    th = v * T / radius
    return np.stack([radius * np.sin(th), radius * (1 - np.cos(th))], axis=-1)


PLANS = {
    "left arc": (_arc(8.0, 25.0), 8.0),
    "right arc": (_arc(8.0, 25.0) * [1, -1], 8.0),
    "tight arc": (_arc(5.0, 12.0), 5.0),
    "lane change": (np.stack([10 * T, 3.5 * (1 - np.cos(np.pi * T / 3)) / 2], axis=-1), 10.0),
    "accelerate": (np.stack([5 * T + 0.5 * (5 / 3) * T**2, 0 * T], axis=-1), 5.0),
    "brake to stop": (np.stack([np.where(T < 2.5, 8 * T - 1.6 * T**2, 10.0), 0 * T], axis=-1), 8.0),
}


def _execute(points: np.ndarray, v0: float, heading: float = 0.4, start=(3.0, -7.0)):
    veh = Vehicle(None, frames.world_to_hw_xy(np.array(start)), frames.world_to_hw_heading(heading), v0)
    trk = PlanFollower(ControllerConfig(), wheelbase_m=veh.LENGTH)
    disp = np.diff(points, axis=0)  # (6, 2) step-wise displacements, ego frame
    trk.set_plan(disp, np.array(start), heading, 0.0)
    wps = frame_to_world(displacements_to_waypoints(disp), np.array(start), heading)
    traj = []
    for k in range(30):
        st, acc = trk.control(frames.hw_to_world_xy(veh.position), frames.hw_to_world_heading(veh.heading), veh.speed, 0.1 * k)
        veh.act({"steering": frames.world_to_hw_steering(st), "acceleration": acc})
        veh.step(0.1)
        traj.append(frames.hw_to_world_xy(veh.position))
    return np.array(traj), wps, veh


@pytest.mark.parametrize("name", sorted(PLANS))
def test_feasible_plans_are_tracked_within_tolerance(name):
    points, v0 = PLANS[name]
    traj, wps, _ = _execute(points, v0)
    err = np.hypot(*(traj[4::5] - wps).T)  # frames 5, 10, ... are the waypoint times
    assert err.max() < WAYPOINT_TOL_M, err
    path = np.vstack([np.array([3.0, -7.0]), wps])
    lat = max(abs(project_on_polyline(p, path, polyline_arclength(path))[1]) for p in traj)
    assert lat < LATERAL_TOL_M


def test_standing_plan_holds_and_no_plan_brakes():
    traj, _, veh = _execute(np.zeros((7, 2)), 0.0)
    assert np.allclose(traj, traj[0]) and veh.speed == 0.0
    trk = PlanFollower(ControllerConfig(), wheelbase_m=5.0)
    steer, acc = trk.control(np.zeros(2), 0.0, 5.0, 0.0)
    assert steer == 0.0 and acc < 0


def test_bad_plan_shape_is_rejected():
    trk = PlanFollower(ControllerConfig(), wheelbase_m=5.0)
    with pytest.raises(ValueError, match=r"\(6, 2\)"):
        trk.set_plan(np.zeros((5, 2)), np.zeros(2), 0.0, 0.0)


def test_scalar_interpolation_equals_numpy_bit_for_bit():
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 9))
        xp = np.sort(rng.choice([0.0, 0.5, 1.0, 1.5, 3.0], n) if rng.random() < 0.3 else rng.normal(size=n) * 3)
        fp = rng.normal(size=n) * 10
        for x in [*rng.normal(size=6) * 4, *xp, xp[0] - 1.0, xp[-1] + 1.0]:  # exact samples, both sides
            assert interp_scalar(float(x), xp.tolist(), fp.tolist()) == float(np.interp(x, xp, fp))
