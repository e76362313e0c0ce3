"""RSU communication policies: which tracks go into the next SDSM.

A policy maps the RSU agent's observation (layouts in :mod:`coopdrive.layout`) to one
priority per track slot in [0, 1], exactly like a learned RSU agent does. The
environment then packs the highest-priority tracks that fit the link's byte budget, so
every action is legal. **Priority 0 means "do not send"**; among positive priorities
only the order matters (ties go to the lower slot index).

Every policy here is a baseline a learned policy must beat:

| name | sends |
|---|---|
| none | nothing |
| all | every track, nearest to the RSU first (the budget cuts the far ones) |
| nearest-k | the k tracks nearest to any ego |
| random-k | k tracks drawn at random each message |
| age-of-information | every track, longest-unsent first (round robin) |
| risk | tracks ranked by predicted conflict with each ego's route |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np

from coopdrive.config import check
from coopdrive.conventions import ROUTE_SPACING_M
from coopdrive.layout import EgoFeature, TrackFeature
from coopdrive.policies.registry import register

Observation = Mapping[str, np.ndarray]


def _tracks(obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    """(N, F) track features and (N,) bool mask."""
    return np.asarray(obs["tracks"], dtype=np.float64), np.asarray(obs["tracks_mask"], dtype=bool)


def _rank_priorities(order: np.ndarray, n_slots: int) -> np.ndarray:
    """Priorities in (0, 1] that decrease along ``order`` (slot indices); 0 elsewhere."""
    priorities = np.zeros(n_slots, dtype=np.float32)
    if order.size:
        priorities[order] = np.linspace(1.0, 1.0 / order.size, order.size, dtype=np.float32)
    return priorities


def _distance_to_egos(tracks: np.ndarray, obs: Observation) -> np.ndarray:
    """(N,) distance [m] from each track to its nearest ego; inf when no ego is known."""
    egos = np.asarray(obs["egos"], dtype=np.float64)[np.asarray(obs["egos_mask"], dtype=bool)]
    if egos.shape[0] == 0:
        return np.full(tracks.shape[0], np.inf)
    delta = tracks[:, None, TrackFeature.X : TrackFeature.Y + 1] - egos[None, :, EgoFeature.X : EgoFeature.Y + 1]
    return np.linalg.norm(delta, axis=-1).min(axis=1)  # (N,)


@dataclass(frozen=True)
class NoParams:
    """This policy has no parameters."""


@dataclass(frozen=True)
class KParams:
    k: int = 8  # [tracks] how many tracks each message carries at most

    def __post_init__(self) -> None:
        check(self.k >= 1, "k", self.k, ">= 1")


class RsuPolicy:
    """Base of the RSU policies: keeps its params; stateless unless a subclass says so."""

    def __init__(self, params) -> None:
        self.params = params

    def reset(self, rng: np.random.Generator) -> None:
        """Start an episode (policies that draw random numbers keep ``rng``)."""


@register("rsu", "none", NoParams)
class SendNothing(RsuPolicy):
    """Never sends: the no-V2X baseline with the RSU present."""

    def __call__(self, obs: Observation) -> np.ndarray:
        return np.zeros(len(obs["tracks_mask"]), dtype=np.float32)


@register("rsu", "all", NoParams)
class SendAllByRange(RsuPolicy):
    """Everything the budget allows, nearest to the RSU first."""

    def __call__(self, obs: Observation) -> np.ndarray:
        tracks, mask = _tracks(obs)
        rng_to_rsu = np.hypot(tracks[:, TrackFeature.X], tracks[:, TrackFeature.Y])
        valid = np.flatnonzero(mask)
        return _rank_priorities(valid[np.argsort(rng_to_rsu[valid], kind="stable")], mask.size)


@register("rsu", "nearest-k", KParams)
class NearestK(RsuPolicy):
    """The k tracks nearest to any ego (by its latest BSM)."""

    def __call__(self, obs: Observation) -> np.ndarray:
        tracks, mask = _tracks(obs)
        distance = _distance_to_egos(tracks, obs)
        valid = np.flatnonzero(mask)
        order = valid[np.argsort(distance[valid], kind="stable")]
        return _rank_priorities(order[: self.params.k], mask.size)


@register("rsu", "random-k", KParams)
class RandomK(RsuPolicy):
    """k tracks drawn uniformly without replacement for every message."""

    def __init__(self, params: KParams) -> None:
        super().__init__(params)
        self.rng = np.random.default_rng(0)

    def reset(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def __call__(self, obs: Observation) -> np.ndarray:
        _, mask = _tracks(obs)
        valid = np.flatnonzero(mask)
        order = self.rng.permutation(valid)[: self.params.k]
        return _rank_priorities(order, mask.size)


@register("rsu", "age-of-information", NoParams)
class AgeOfInformation(RsuPolicy):
    """Round robin: the track unsent for longest goes first, so under a tight budget
    every track is refreshed in turn and the age of information stays bounded."""

    def __call__(self, obs: Observation) -> np.ndarray:
        tracks, mask = _tracks(obs)
        valid = np.flatnonzero(mask)
        # Longest-unsent first; equal ages go nearest-to-an-ego first.
        keys = (_distance_to_egos(tracks, obs)[valid], -tracks[valid, TrackFeature.SINCE_SENT])
        return _rank_priorities(valid[np.lexsort(keys)], mask.size)


@dataclass(frozen=True)
class RiskParams:
    horizon_s: float = 5.0  # [s] how far ahead tracks and egos are predicted
    dt_s: float = 0.25  # [s] prediction time step
    meet_sigma_m: float = 3.0  # [m] spatial scale of a near miss between track and ego
    zone_width_m: float = 3.0  # [m] a track this close to an ego's route is in its conflict zone
    time_scale_s: float = 3.0  # [s] risk decays as exp(-t / time_scale_s) with the time to conflict
    min_ego_speed_mps: float = 3.0  # [m/s] floor on the ego's predicted speed: a waiting ego will move
    send_threshold: float = 0.0  # [1] tracks with risk below this are not sent at all

    def __post_init__(self) -> None:
        for name in ("horizon_s", "dt_s", "meet_sigma_m", "zone_width_m", "time_scale_s"):
            check(getattr(self, name) > 0, name, getattr(self, name), "> 0")
        check(self.dt_s <= self.horizon_s, "dt_s", self.dt_s, f"<= horizon_s ({self.horizon_s})")
        check(self.min_ego_speed_mps >= 0, "min_ego_speed_mps", self.min_ego_speed_mps, ">= 0")
        check(0 <= self.send_threshold < 1, "send_threshold", self.send_threshold, "0 <= x < 1")


@register("rsu", "risk", RiskParams)
class ConflictRisk(RsuPolicy):
    """Tracks ranked by predicted conflict with each ego's route.

    Tracks move at constant velocity; each ego moves along its route (the points in
    ``obs["routes"]``, ``ROUTE_SPACING_M`` apart, starting at the ego) at its BSM speed,
    floored at ``min_ego_speed_mps``. Two risks per (track, ego), each discounted by
    ``exp(-t / time_scale_s)`` at the time t it happens:
    - *meeting*: track and ego close at the same time, ``exp(-d^2 / 2 sigma^2)``;
    - *conflict zone*: the track enters the ego's route ahead within ``zone_width_m``
      (weighted 0.5: the ego may not be there at that moment).
    A track's risk is the maximum over egos and times; priorities are the risks, with
    a small floor so low-risk tracks still fill a budget that has room.
    """

    FLOOR = 1e-3  # [1] priority of a track that poses no predicted risk

    def __init__(self, params: RiskParams) -> None:
        super().__init__(params)
        self.times = np.arange(0.0, params.horizon_s + 1e-9, params.dt_s)  # (K,)

    def risk(self, obs: Observation) -> np.ndarray:
        """(N,) risk in [0, 1] per track slot (0 for empty slots)."""
        p = self.params
        tracks, mask = _tracks(obs)
        egos = np.asarray(obs["egos"], dtype=np.float64)
        ego_mask = np.asarray(obs["egos_mask"], dtype=bool)
        routes = np.asarray(obs["routes"], dtype=np.float64)  # (E, P, 2)
        risk = np.zeros(mask.size)
        if not mask.any() or not ego_mask.any():
            return risk
        t = self.times  # (K,)
        decay = np.exp(-t / p.time_scale_s)  # (K,)
        pos = tracks[:, None, TrackFeature.X : TrackFeature.Y + 1] + t[None, :, None] * tracks[:, None, TrackFeature.VX : TrackFeature.VY + 1]  # (N, K, 2)
        for e in np.flatnonzero(ego_mask):
            route = routes[e]  # (P, 2)
            speed = max(np.hypot(egos[e, EgoFeature.VX], egos[e, EgoFeature.VY]), p.min_ego_speed_mps)
            arc = np.arange(route.shape[0]) * ROUTE_SPACING_M  # (P,)
            s = np.clip(speed * t, 0.0, arc[-1])  # (K,)
            ego_pos = np.stack([np.interp(s, arc, route[:, 0]), np.interp(s, arc, route[:, 1])], -1)  # (K, 2)
            d_meet = np.linalg.norm(pos - ego_pos[None], axis=-1)  # (N, K)
            meet = np.exp(-0.5 * (d_meet / p.meet_sigma_m) ** 2) * decay  # (N, K)
            d_zone = np.linalg.norm(pos[:, :, None, :] - route[None, None], axis=-1).min(-1)  # (N, K)
            zone = 0.5 * (d_zone < p.zone_width_m) * decay  # (N, K)
            risk = np.maximum(risk, np.maximum(meet, zone).max(axis=1))
        return np.where(mask, risk, 0.0)

    def __call__(self, obs: Observation) -> np.ndarray:
        risk = self.risk(obs)
        mask = np.asarray(obs["tracks_mask"], dtype=bool)
        send = mask & (risk >= self.params.send_threshold)
        return np.where(send, self.FLOOR + (1 - self.FLOOR) * risk, 0.0).astype(np.float32)
