"""An ego's status as its odometry gives it: [speed m/s, longitudinal acceleration m/s^2].

The one definition behind the env's ``ego_status`` observation (``observe_ego_status=True``)
and ``LogDataset(ego_status=True)``, so that a planner trained on logs sees in closed
loop exactly what it was trained on (the planner's batch key ``ego_status``,
omniv2x/context.py):

- speed: the magnitude of the ego's true velocity at the policy step, which is what a
  log row's ``speed_mps`` holds (:func:`ego_speed_mps`);
- acceleration: (v_t - v_{t-0.5 s}) / 0.5 s between consecutive policy steps of the same
  ego in the same episode; 0 at the episode's first step, which has no previous speed.

Both are computed in float32 from float32 speeds (a log stores ``speed_mps`` as
float32), so the env and a log of the same episode give bit-identical values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from coopdrive.conventions import STEP_DT_S
from coopdrive.sim.truth import Snapshot

EGO_STATUS_DIM = 2  # [speed m/s, longitudinal acceleration m/s^2]


def ego_speed_mps(snap: Snapshot, row: int) -> float:
    """[m/s] speed of the road user in ``row`` of the snapshot: |velocity|."""
    return float(np.hypot(*snap.velocity[row]))


def ego_status(speed_mps: float, previous_speed_mps: float | None) -> np.ndarray:
    """(2,) float32 [speed m/s, acceleration m/s^2] from this policy step's speed and the
    previous step's (None at the episode's first step: acceleration 0)."""
    v = np.float32(speed_mps)
    if previous_speed_mps is None:
        accel = np.float32(0.0)
    else:
        accel = (v - np.float32(previous_speed_mps)) / np.float32(STEP_DT_S)
    return np.array([v, accel], dtype=np.float32)


def ego_status_of_rows(episode: Sequence[int], agent: Sequence[str], step: Sequence[int],
                       speed_mps: Sequence[float]) -> np.ndarray:
    """(n, 2) float32 :func:`ego_status` of n log rows, each from its own speed and that of
    the row of the same (episode, agent) one step earlier, found among the same n rows.

    Raises ValueError naming the row when a step > 0 has no previous row.
    """
    keys = [(int(e), str(a), int(s)) for e, a, s in zip(episode, agent, step)]
    index = {key: r for r, key in enumerate(keys)}
    out = np.empty((len(keys), EGO_STATUS_DIM), dtype=np.float32)
    for r, (e, a, s) in enumerate(keys):
        previous = None
        if s > 0:
            p = index.get((e, a, s - 1))
            if p is None:
                raise ValueError(f"episode {e}, {a}: no row for step {s - 1}, whose speed the "
                                 f"acceleration at step {s} needs")
            previous = speed_mps[p]
        out[r] = ego_status(speed_mps[r], previous)
    return out
