"""An ego's episode outcome: when it leaves the episode, whether a crash is its fault,
and how much of its route it drove.

The environment (its terminations and at-fault term), the closed-loop evaluation and
the expert's bare-world runner all judge an episode with these functions, so their
figures agree by construction. Conventions:

- an ego leaves the episode when it crashes, goes off the road or arrives
  (:func:`ego_done`); afterwards it brakes to a stop;
- a crash counts once, on the step it happens, and at-fault is judged on that step's
  snapshot (:func:`judge_crash`, rules in :func:`~coopdrive.metrics.rewards.at_fault`);
- route completion: the share of the route from the ego's start to its arrival point
  (``ARRIVED_MARGIN_M`` before the route's end) that it drove, clipped to [0, 1], 1 once
  arrived (CARLA-style, measured from the start, not from the route's origin).
"""

from __future__ import annotations

import numpy as np

from coopdrive.metrics.rewards import at_fault
from coopdrive.sim.ego import ARRIVED_MARGIN_M, EgoStatus
from coopdrive.sim.truth import Snapshot

FLAGS = ("collision", "at_fault", "off_road", "arrived")  # an episode's outcome flags, per ego


def ego_done(status: EgoStatus) -> bool:
    """Whether the ego leaves the episode now: it crashed, left the road or arrived."""
    return bool(status.crashed or status.off_road or status.arrived)


def judge_crash(snap: Snapshot, row: int, status: EgoStatus, crashed_before: bool) -> tuple[bool, bool]:
    """(a new crash this step, the ego is at fault for it) for the ego in ``row``;
    ``crashed_before``: whether its crash was already counted on an earlier step."""
    new = bool(status.crashed and not crashed_before)
    return new, bool(new and at_fault(snap, row, status.hit))


class EgoOutcome:
    """One ego's outcome over an episode: its flags (raised once, kept) and its progress."""

    def __init__(self, start_m: float, route_length_m: float):
        self.start_m, self.route_length_m = start_m, route_length_m  # [m] arc length at reset, route length
        self.end_m = start_m  # [m] arc length at the latest step
        self.flags = dict.fromkeys(FLAGS, False)

    def update(self, crashed: bool, at_fault: bool, off_road: bool, arrived: bool, progress_m: float) -> None:
        """One step: the ego's status flags, whether it was blamed for a crash this step,
        and its arc length along the route [m]."""
        self.end_m = float(progress_m)
        self.flags["collision"] |= bool(crashed)
        self.flags["at_fault"] |= bool(at_fault)
        self.flags["off_road"] |= bool(off_road)
        self.flags["arrived"] |= bool(arrived) and not bool(crashed)  # a crash at the end is no arrival

    def route_completion(self) -> float:
        """[1] share of the route from the start to the arrival point driven, in [0, 1]."""
        if self.flags["arrived"]:
            return 1.0
        span = max(self.route_length_m - ARRIVED_MARGIN_M - self.start_m, 1e-6)
        return float(np.clip((self.end_m - self.start_m) / span, 0.0, 1.0))

    def record(self) -> dict:
        """The flags, ``route_completion`` [1] and ``progress_m`` (metres driven)."""
        return {**self.flags, "route_completion": self.route_completion(), "progress_m": self.end_m - self.start_m}
