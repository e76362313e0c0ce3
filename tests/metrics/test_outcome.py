"""One episode outcome for the env, closed-loop eval and the expert's bare-world runner:
when an ego leaves, a crash counted once with its at-fault verdict, route completion."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.metrics.outcome import FLAGS, EgoOutcome, ego_done, judge_crash
from coopdrive.sim.ego import ARRIVED_MARGIN_M, EgoStatus
from coopdrive.sim.routes import NavCommand
from coopdrive.sim.truth import ObjectClass, Snapshot


def status(crashed=False, off_road=False, arrived=False, hit="", progress_m=0.0) -> EgoStatus:
    return EgoStatus(crashed=crashed, hit=hit, off_road=off_road, arrived=arrived, progress_m=progress_m,
                     route_length_m=100.0, lateral_offset_m=0.0, nav=NavCommand.STRAIGHT)


def rear_end() -> Snapshot:
    """The ego (row 0, 10 m/s east) touching a car standing 4.5 m ahead: the ego's fault."""
    return Snapshot(time_s=0.0, ids=np.arange(2), classes=np.full(2, ObjectClass.VEHICLE, np.int8),
                    position=np.array([[0.0, 0.0], [4.5, 0.0]]), heading=np.zeros(2),
                    velocity=np.array([[10.0, 0.0], [0.0, 0.0]]), length=np.full(2, 4.0), width=np.full(2, 2.0),
                    height=np.full(2, 1.5), ego_rows=(0,))


@pytest.mark.parametrize("flags, done", [({}, False), ({"crashed": True}, True), ({"off_road": True}, True),
                                         ({"arrived": True}, True)])
def test_an_ego_leaves_when_it_crashes_leaves_the_road_or_arrives(flags, done):
    assert ego_done(status(**flags)) is done


def test_a_crash_counts_once_on_its_step_with_its_verdict():
    crashed = status(crashed=True, hit="vehicle")
    assert judge_crash(rear_end(), 0, crashed, crashed_before=False) == (True, True)
    assert judge_crash(rear_end(), 0, crashed, crashed_before=True) == (False, False)  # already counted
    assert judge_crash(rear_end(), 0, status(), crashed_before=False) == (False, False)  # no crash, no blame


def test_route_completion_is_measured_from_the_start_to_the_arrival_point():
    o = EgoOutcome(start_m=10.0, route_length_m=100.0)
    o.update(crashed=False, at_fault=False, off_road=False, arrived=False, progress_m=47.5)
    # (47.5 - 10) / (100 - 15 - 10) = 37.5 / 75
    assert ARRIVED_MARGIN_M == 15.0
    assert o.record() == {**dict.fromkeys(FLAGS, False), "route_completion": 0.5, "progress_m": 37.5}


def test_an_arrival_completes_the_route_unless_it_ends_in_a_crash():
    arrived = EgoOutcome(0.0, 100.0)
    arrived.update(False, False, False, True, 80.0)
    assert arrived.route_completion() == 1.0 and arrived.flags["arrived"]
    crashed = EgoOutcome(0.0, 100.0)
    crashed.update(True, True, False, True, 80.0)
    assert not crashed.flags["arrived"] and crashed.flags["collision"] and crashed.flags["at_fault"]
    assert crashed.route_completion() == pytest.approx(80.0 / 85.0)


def test_flags_stay_raised_and_completion_stays_in_zero_one():
    o = EgoOutcome(50.0, 100.0)
    o.update(False, False, True, False, 40.0)  # backwards and off the road
    o.update(False, False, False, False, 200.0)  # past the end without arriving
    assert o.flags["off_road"] and o.route_completion() == 1.0
    o.update(False, False, False, False, 20.0)
    assert o.route_completion() == 0.0 and o.record()["progress_m"] == -30.0
