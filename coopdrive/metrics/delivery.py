"""What V2X delivered to an ego in time: hidden road users on a conflicting path.

An RSU's messages matter where the ego's camera fails: a road user the ego cannot see
that crosses the ego's path shortly before or after the ego gets there. Over one
episode, :class:`DeliveryLog` takes, step by step, the ego's arc length along its route,
every road user's position, which of them the camera sees, and which of them the ego's
V2X inbox holds (with the time each was measured), and :meth:`DeliveryLog.record`
scores it after the episode (privileged: for metrics only):

- **conflict**: a road user comes within ``CORRIDOR_M`` of the ego's route centreline
  at a route point at most ``NEAR_PATH_M`` ahead of the ego, the distance the ego needs
  to react and stop from 50 km/h. The first step it does is its **conflict time**.
  The test reads the route and the ego's position only, not what the ego did about
  the user, so a yielding ego and a reckless one see the same crossing traffic;
- **warning window**: the steps from ``LOOKBACK_S`` to ``WARNING_S`` before the
  conflict time: what the ego learns then still leaves it a decision step to act on.
  Conflicts with no step in the window (at the start of an episode) are left out;
- **hidden**: the camera saw the user at no step of the window;
- **delivered in time**: the ego's V2X inbox held an object of that user at some
  step of the window;
- **age**: at the last window step the inbox held the user, that step's time minus
  the measurement time of the newest object of it.

Counts are returned, not shares, so episodes and egos pool: the delivered share of a
set of episodes is ``sum(hidden_delivered) / sum(hidden_conflicts)``.
"""

from __future__ import annotations

import math

import numpy as np

CORRIDOR_M = 3.0  # [m] lateral reach of the ego's path: half a 4 m lane + a road user's half width
# [m] 1 s of reaction at 14 m/s (50 km/h) + a 7 m/s^2 stop (14 m): a user closer on the path needs an answer now
NEAR_PATH_M = 30.0
WARNING_S = 1.0  # [s] information must come at least this long (two 0.5 s decision steps) before the conflict
LOOKBACK_S = 5.0  # [s] the warning window starts this long before the conflict
ROUTE_SAMPLE_M = 1.0  # [m] spacing of the route points users are matched against


class DeliveryLog:
    """One ego's episode, step by step; :meth:`record` scores it.

    ``route_xy`` (M, 2) are world points of the ego's route every ``ROUTE_SAMPLE_M``
    from its start, ``route_s`` (M,) their arc lengths [m].
    """

    def __init__(self, route_xy: np.ndarray, route_s: np.ndarray):
        self.route_xy = np.asarray(route_xy, dtype=np.float64)
        self.route_s = np.asarray(route_s, dtype=np.float64)
        if self.route_xy.shape != (len(self.route_s), 2) or len(self.route_s) == 0:
            raise ValueError(f"route_xy {self.route_xy.shape} and route_s {self.route_s.shape}: "
                             "expected (M, 2) and (M,), M >= 1")
        self.times: list[float] = []
        self.ego_s: list[float] = []
        self.on_path: list[tuple[int, int, float]] = []  # (step, user id, route arc length [m]), step order
        self.seen: list[set[int]] = []  # per step: ids the camera sees
        self.held: list[dict[int, float]] = []  # per step: id -> newest measurement time [s] in the inbox

    def step(self, time_s: float, ego_s: float, ids: np.ndarray, xy: np.ndarray, visible: np.ndarray,
             held: dict[int, float]) -> None:
        """One step: the ego at arc length ``ego_s`` [m]; ``ids`` (N,) the other road
        users, ``xy`` (N, 2) their world positions, ``visible`` (N,) whether the camera
        sees each; ``held`` user id -> measurement time [s] of the newest object of it
        in the ego's inbox."""
        k = len(self.times)
        self.times.append(float(time_s))
        self.ego_s.append(float(ego_s))
        ids = np.asarray(ids, dtype=np.int64)
        self.seen.append(set(ids[np.asarray(visible, dtype=bool)].tolist()))
        self.held.append(dict(held))
        lo, hi = np.searchsorted(self.route_s, [ego_s, ego_s + NEAR_PATH_M])
        if hi <= lo or len(ids) == 0:
            return
        pts = self.route_xy[lo:hi]
        d2 = ((np.asarray(xy, dtype=np.float64)[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)  # (N, P)
        nearest = d2.argmin(axis=1)
        close = d2[np.arange(len(ids)), nearest] <= CORRIDOR_M ** 2
        for j in np.flatnonzero(close):
            self.on_path.append((k, int(ids[j]), float(self.route_s[lo + nearest[j]])))

    def conflict_times(self) -> dict[int, float]:
        """User id -> the first time [s] it was on the ego's near path."""
        out: dict[int, float] = {}
        for k, uid, _ in self.on_path:
            out.setdefault(uid, self.times[k])
        return out

    def record(self) -> dict:
        """Counts and ages of the episode (see the module doc):
        ``conflicts`` (users with a warning window), ``hidden_conflicts``,
        ``hidden_delivered``, ``info_age_sum_s`` (sum over delivered users) and the
        derived ``delivered_share`` and ``info_age_s`` (NaN when there is nothing to divide)."""
        times = np.asarray(self.times)
        conflicts = hidden = delivered = 0
        age_sum = 0.0
        for uid, t_conflict in self.conflict_times().items():
            window = np.flatnonzero((times >= t_conflict - LOOKBACK_S - 1e-9) & (times <= t_conflict - WARNING_S + 1e-9))
            if len(window) == 0:
                continue
            conflicts += 1
            if any(uid in self.seen[k] for k in window):
                continue
            hidden += 1
            held_at = [k for k in window if uid in self.held[k]]
            if held_at:
                delivered += 1
                k = held_at[-1]
                age_sum += self.times[k] - self.held[k][uid]
        return {"conflicts": conflicts, "hidden_conflicts": hidden, "hidden_delivered": delivered,
                "info_age_sum_s": age_sum,
                "delivered_share": delivered / hidden if hidden else math.nan,
                "info_age_s": age_sum / delivered if delivered else math.nan}
