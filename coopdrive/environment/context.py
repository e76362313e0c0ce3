"""What a scripted ego policy may know beyond its observation, made explicit.

A learned planner sees only its observation. Scripted baselines need a little more,
and each says which level it uses:

- ``route`` and ``speed_mps``: the route ahead from the map and the ego's GNSS pose,
  and wheel odometry. Every ego has these (a navigation system and a speedometer).
- ``visible``: the road users the ego's camera sees, measured relative to the ego:
  a perception oracle limited to what the camera can see. This is what an ego
  *without* V2X knows about other road users.
- ``world``, ``index``, ``snapshot``: the whole ground truth, occluded road users
  included. Only the privileged expert reads these (``env.ego_context(a, privileged=True)``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np



@dataclass(frozen=True)
class VisibleObjects:
    """Road users in the ego's camera, ego frame (x forward, y left); K rows."""

    ids: np.ndarray  # (K,) int64 truth ids (stable within an episode; for bookkeeping)
    classes: np.ndarray  # (K,) int8 ObjectClass
    position: np.ndarray  # (K, 2) [m]
    velocity: np.ndarray  # (K, 2) [m/s] ground velocity, rotated into the ego frame
    heading: np.ndarray  # (K,) [rad] relative to the ego's heading
    length: np.ndarray  # (K,) [m]
    width: np.ndarray  # (K,) [m]

    def __len__(self) -> int:
        return int(self.ids.shape[0])


@dataclass(frozen=True)
class EgoContext:
    """Everything a scripted ego policy may use besides the observation."""

    route: np.ndarray  # (ROUTE_AHEAD_POINTS, 2) [m] route centreline ahead, ego frame via GNSS
    route_end_m: float  # [m] route length left (the route points stop there)
    speed_mps: float  # [m/s] own speed (odometry)
    speed_limit_mps: float  # [m/s] of the scenario
    length_m: float  # [m] own size
    width_m: float  # [m]
    visible: VisibleObjects  # what the camera sees
    world: Any = None  # privileged: the World (None unless requested)
    index: int = -1  # privileged: the ego's index in the world
    snapshot: Any = None  # privileged: ground truth now
