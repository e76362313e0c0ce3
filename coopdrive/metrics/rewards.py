"""Reward terms of the multi-agent environment, weighted by the scenario's ``[rewards]``.

Each ego's reward is a weighted sum of per-step terms, every one of which is reported
in ``infos[agent]["reward_terms"]`` (unweighted) so users can re-weight offline:

| term | unit | meaning |
|---|---|---|
| progress | m | arc length gained along the route this step |
| collision | 1 | 1 on the step the ego first hits anything |
| at_fault | 1 | 1 on that step if the ego is to blame (see :func:`at_fault`) |
| off_road | 1 | 1 on the step the ego first leaves the road |
| jerk | m/s^3 | mean absolute longitudinal jerk over the step's frames |
| lateral_accel | m/s^2 | mean absolute lateral acceleration over the frames |
| ttc | 1 | max(0, 1 - TTC / ttc_threshold_s): how close the nearest conflict is |

The RSU's reward is the team's: the mean over live egos of their safety and progress
terms, minus ``price_per_byte`` times the bytes the RSU put on the air this step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopdrive.config import check
from coopdrive.geometry import box_corners, paired_boxes_overlap
from coopdrive.sim.truth import Snapshot

TERMS = ("progress", "collision", "at_fault", "off_road", "jerk", "lateral_accel", "ttc")
NAVSIM_STOPPED_MPS = 0.05  # [m/s] an ego at or below this speed is stopped, never at fault (NAVSIM)
FROM_BEHIND_DEG = 150.0  # [deg] a hit whose bearing from the ego's heading exceeds this came from behind
TTC_HORIZON_S = 5.0  # [s] conflicts further ahead than this do not count
TTC_DT_S = 0.25  # [s] time resolution of the constant-velocity TTC projection


@dataclass(frozen=True)
class RewardConfig:
    """Weights of the reward terms (reward = sum of weight x term) and the byte price."""

    progress: float = 0.1  # [1/m] per metre along the route
    collision: float = -5.0  # [1] any collision
    at_fault: float = -5.0  # [1] extra when the ego is at fault
    off_road: float = -2.0  # [1] leaving the road
    jerk: float = -0.01  # [s^3/m] per m/s^3 of mean absolute jerk
    lateral_accel: float = -0.02  # [s^2/m] per m/s^2 of mean absolute lateral acceleration
    ttc: float = -0.5  # [1] per unit of the TTC term
    ttc_threshold_s: float = 2.0  # [s] a time to collision below this starts to cost
    price_per_byte: float = 1e-4  # [1/B] the RSU pays this for every byte it sends

    def __post_init__(self) -> None:
        check(self.progress >= 0, "progress", self.progress, ">= 0 (progress is a reward)")
        for name in ("collision", "at_fault", "off_road", "jerk", "lateral_accel", "ttc"):
            check(getattr(self, name) <= 0, name, getattr(self, name), "<= 0 (it is a penalty)")
        check(0 < self.ttc_threshold_s <= TTC_HORIZON_S, "ttc_threshold_s", self.ttc_threshold_s,
              f"0 < ttc_threshold_s <= {TTC_HORIZON_S}")
        check(self.price_per_byte >= 0, "price_per_byte", self.price_per_byte, ">= 0")

    def weighted(self, terms: dict[str, float]) -> float:
        return float(sum(getattr(self, name) * terms[name] for name in TERMS))


def nearest_other(snap: Snapshot, row: int) -> int:
    """Row of the road user nearest to ``row`` (box centres); -1 if alone."""
    d = np.hypot(*(snap.position - snap.position[row]).T)
    d[row] = np.inf
    return int(np.argmin(d)) if len(d) > 1 else -1


def at_fault(snap: Snapshot, row: int, hit_kind: str) -> bool:
    """Whether the ego in ``row`` is to blame for the collision it is in now.

    NAVSIM's rules, reduced to what a top-down simulator knows: never at fault when
    stopped or hit from behind; always at fault against an occluder or a standing road
    user; otherwise at fault when the other is in front of the ego (bearing within
    90 deg of its heading), i.e. the ego drove into it.
    """
    speed = float(np.hypot(*snap.velocity[row]))
    if speed <= NAVSIM_STOPPED_MPS:
        return False
    if hit_kind == "occluder":
        return True
    other = nearest_other(snap, row)
    if other < 0:
        return False
    delta = snap.position[other] - snap.position[row]
    bearing = math.degrees(abs(math.remainder(math.atan2(delta[1], delta[0]) - snap.heading[row], 2 * math.pi)))
    if bearing > FROM_BEHIND_DEG:
        return False
    if float(np.hypot(*snap.velocity[other])) <= 5e-3:
        return True
    return bearing < 90.0


def time_to_collision(snap: Snapshot, row: int) -> float:
    """[s] first time the ego's box, moved at constant velocity, overlaps another road
    user's box moved the same way; inf if not within ``TTC_HORIZON_S``."""
    others = np.flatnonzero(np.arange(len(snap)) != row)
    if not others.size:
        return math.inf
    t = np.arange(0.0, TTC_HORIZON_S + 1e-9, TTC_DT_S)  # (K,)
    ego_xy = snap.position[row] + t[:, None] * snap.velocity[row]  # (K, 2)
    pos = snap.position[others][None] + t[:, None, None] * snap.velocity[others][None]  # (K, N, 2)
    # broad phase: boxes whose centres lie farther apart than their half-diagonals summed
    # cannot overlap, so only the pairs within reach get the exact test (the same answer)
    reach = 0.5 * (math.hypot(snap.length[row], snap.width[row]) + np.hypot(snap.length[others], snap.width[others]))
    near_k, near_n = np.nonzero(np.hypot(*(pos - ego_xy[:, None]).transpose(2, 0, 1)) <= reach[None] + 1e-9)
    if not near_k.size:
        return math.inf
    m = near_k.size
    ego = box_corners(ego_xy[near_k], np.full(m, snap.heading[row]), np.full(m, snap.length[row]),
                      np.full(m, snap.width[row]))  # (M, 4, 2)
    n = others[near_n]
    them = box_corners(pos[near_k, near_n], snap.heading[n], snap.length[n], snap.width[n])  # (M, 4, 2)
    hit = paired_boxes_overlap(ego, them)  # (M,)
    return float(t[near_k[hit].min()]) if hit.any() else math.inf


def comfort_terms(speeds: np.ndarray, yaw_rates: np.ndarray, dt_s: float) -> tuple[float, float]:
    """(mean |jerk| [m/s^3], mean |lateral accel| [m/s^2]) from per-frame speed and yaw rate
    samples; the speed samples include the last frame of the previous step."""
    accel = np.diff(speeds) / dt_s  # (F,)
    jerk = np.diff(accel) / dt_s if accel.size > 1 else np.zeros(1)
    lateral = speeds[1:] * yaw_rates[-accel.size:] if accel.size else np.zeros(1)
    # sum / size is np.mean's own arithmetic (the same reduction, then one division),
    # without its per-call bookkeeping
    return float(np.abs(jerk).sum() / jerk.size), float(np.abs(lateral).sum() / lateral.size)
