"""The one frame adapter: highway-env's y-down frame <-> the world's east-north frame.

A left turn is a left turn in both: counter-clockwise in the world (heading grows),
which in highway-env's numbers is a shrinking heading and a move toward -y, i.e. up
and to the left on its screen."""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.kinematics import Vehicle

from coopdrive.geometry import world_to_frame, wrap_angle
from coopdrive.sim import frames
from coopdrive.sim.roads import build_layout
from coopdrive.sim.routes import NavCommand, build_route
from coopdrive.sim.config import WorldConfig


def test_round_trips_and_signs():
    xy = np.array([[2.0, 111.0], [-3.5, -7.0]])
    assert np.array_equal(frames.world_to_hw_xy(frames.hw_to_world_xy(xy)), xy)
    assert np.array_equal(frames.hw_to_world_xy(xy)[:, 1], -xy[:, 1])
    for h in (-3.0, -0.4, 0.0, 1.2, 3.0):
        assert np.isclose(frames.world_to_hw_heading(frames.hw_to_world_heading(h)), wrap_angle(h))
    assert frames.hw_to_world_heading(-np.pi / 2) == np.pi / 2  # up the screen = north
    assert frames.world_to_hw_steering(0.2) == -0.2


def test_left_steering_turns_left_in_both_frames():
    v = Vehicle(None, frames.world_to_hw_xy(np.array([0.0, 0.0])), frames.world_to_hw_heading(0.0), 8.0)
    v.act({"steering": frames.world_to_hw_steering(0.3), "acceleration": 0.0})  # world: left
    for _ in range(10):
        v.step(0.1)
    world_xy, world_h = frames.hw_to_world_xy(v.position), frames.hw_to_world_heading(v.heading)
    assert world_h > 0.3 and world_xy[1] > 1.0  # counter-clockwise, now north of the start line
    assert v.heading < -0.3 and v.position[1] < -1.0  # highway-env: heading shrinks, y shrinks (up the screen)
    # and the ego frame agrees: the end point is on the left (y > 0) of the start pose
    assert world_to_frame(world_xy, np.zeros(2), 0.0)[1] > 1.0


def test_highway_env_left_turn_is_a_left_route():
    layout = build_layout(WorldConfig(network="intersection"))
    left = build_route(layout.network, layout.entries["south"], layout.exits["south"]["left"], layout.junction_roads)
    assert left.lanes[1] == ("ir0", "il1", 0)  # highway-env's left turn from the south arm
    assert left.maneuvers[0].command == NavCommand.LEFT and left.maneuvers[0].heading_change > 0
    start, end = left.points[0], left.points[-1]
    assert start[1] < -100 and end[0] < -100  # from the south arm out to the west arm
    right = build_route(layout.network, layout.entries["south"], layout.exits["south"]["right"], layout.junction_roads)
    assert right.maneuvers[0].command == NavCommand.RIGHT and right.points[-1][0] > 100
