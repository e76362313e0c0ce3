"""Re-applying communication and noise offline, from the logged track lists and poses.

Two paths, chosen by what :class:`ReplayOptions` changes:

- only ``localisation_noise``: the logged tokens and MAP lanes are moved rigidly from
  the ego frame of the logged GNSS pose into the ego frame of a new noisy pose
  (``pose_true`` + Gaussian noise). Exact: the channel's losses and latencies stay the
  logged ones.
- any of ``budget_bytes_per_s``, ``latency_s``, ``object_dropout``,
  ``detection_noise_m``: the whole episode's V2X path is run again
  (:class:`~coopdrive.v2x.send_path.V2xPath`): each RSU's logged track list, thinned
  and perturbed, is packed into real UPER SDSMs within the new budget, sent over a
  channel with the new latency, decoded and turned into tokens at the ego's pose (the
  logged GNSS pose, or the new noisy one). The channel keeps state across steps (token
  bucket, messages in flight), so an episode is replayed from its first step.

Randomness is drawn per (options.seed, episode seed, step, who), so every row's result
is deterministic and independent of the order in which rows are read.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from coopdrive.data import schema as S
from coopdrive.geometry import frame_to_world, rotate, world_to_frame, wrap_angle
from coopdrive.v2x.tokens import TokenFeature as T

_LOCALISATION, _DETECTION, _CHANNEL = 1, 2, 3  # stream tags of the per-row generators


@dataclass(frozen=True)
class ReplayOptions:
    """What to change relative to the log; None / 0 = as logged."""

    budget_bytes_per_s: float | None = None  # [B/s] every RSU link's byte budget
    latency_s: float | None = None  # [s] fixed part of the delivery latency
    object_dropout: float = 0.0  # [1] probability each track is left out of a send
    detection_noise_m: float = 0.0  # [m] extra 1-sigma position noise per axis on each sent track
    localisation_noise: tuple[float, float] | None = None  # ([m] per axis, [rad]) 1-sigma ego pose error
    seed: int = 0  # seed of every draw above

    def __post_init__(self) -> None:
        if self.budget_bytes_per_s is not None and not self.budget_bytes_per_s > 0:
            raise ValueError(f"budget_bytes_per_s={self.budget_bytes_per_s!r} must be > 0 (inf allowed)")
        if self.latency_s is not None and not (0 <= self.latency_s <= 10):
            raise ValueError(f"latency_s={self.latency_s!r} must be in [0, 10] s")
        if not 0.0 <= self.object_dropout <= 1.0:
            raise ValueError(f"object_dropout={self.object_dropout!r} must be in [0, 1]")
        if not (self.detection_noise_m >= 0 and math.isfinite(self.detection_noise_m)):
            raise ValueError(f"detection_noise_m={self.detection_noise_m!r} must be finite and >= 0")
        if self.localisation_noise is not None:
            pos, head = self.localisation_noise
            if not (pos >= 0 and head >= 0 and math.isfinite(pos) and math.isfinite(head)):
                raise ValueError(f"localisation_noise={self.localisation_noise!r} must be (m >= 0, rad >= 0)")

    @property
    def reruns_channel(self) -> bool:
        return (self.budget_bytes_per_s is not None or self.latency_s is not None
                or self.object_dropout > 0 or self.detection_noise_m > 0)

    @property
    def active(self) -> bool:
        return self.reruns_channel or self.localisation_noise is not None


def _agent_index(agent: str) -> int:
    tail = agent.rsplit("_", 1)[-1]
    return int(tail) if tail.isdigit() else int.from_bytes(agent.encode()[:4].ljust(4, b"\0"), "little")


def _rng(options: ReplayOptions, episode_seed: int, step: int, who: int, tag: int) -> np.random.Generator:
    return np.random.default_rng([options.seed, int(episode_seed), int(step), int(who), tag])


def noisy_poses(options: ReplayOptions, episode_seed: int, steps: np.ndarray, agents: list[str],
                pose_true: np.ndarray, pose_gnss: np.ndarray) -> np.ndarray:
    """(n, 3) the pose each row's ego uses: new noise on the truth, or the logged GNSS pose."""
    if options.localisation_noise is None:
        return pose_gnss.copy()
    pos, head = options.localisation_noise
    out = pose_true.astype(np.float64).copy()
    for i, (step, agent) in enumerate(zip(steps, agents)):
        e = _rng(options, episode_seed, step, _agent_index(agent), _LOCALISATION).standard_normal(3)
        out[i] += e * (pos, pos, head)
    out[:, 2] = wrap_angle(out[:, 2])
    return out


def _to_world(xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return frame_to_world(xy, pose[:2], float(pose[2]))


def _to_ego(xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    return world_to_frame(xy, pose[:2], float(pose[2]))


def move_tokens(tokens: np.ndarray, mask: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(M, 13) tokens in the ego frame of pose ``old`` -> the ego frame of pose ``new``."""
    out = tokens.copy()
    if not mask.any():
        return out
    t = tokens[mask].astype(np.float64)
    out_xy = _to_ego(_to_world(t[:, [T.X, T.Y]], old), new)
    dh = old[2] - new[2]  # a heading relative to the ego changes by the change of the ego's heading
    c, s = math.cos(dh), math.sin(dh)
    sin_h, cos_h = t[:, T.SIN_HEADING], t[:, T.COS_HEADING]
    sin_r, cos_r = sin_h * c + cos_h * s, cos_h * c - sin_h * s
    v = rotate(t[:, [T.VX, T.VY]], dh)
    t[:, [T.X, T.Y]], t[:, T.SIN_HEADING], t[:, T.COS_HEADING], t[:, [T.VX, T.VY]] = out_xy, sin_r, cos_r, v
    out[mask] = t.astype(np.float32)
    return out


def move_lanes(lanes: np.ndarray, mask: np.ndarray, old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(Nl, Np, 2) lanes in the ego frame of pose ``old`` -> the ego frame of pose ``new``."""
    out = lanes.copy()
    if mask.any():
        out[mask] = _to_ego(_to_world(lanes[mask].astype(np.float64), old), new).astype(np.float32)
    return out


def _thin(tracks: dict[str, np.ndarray], options: ReplayOptions, rng: np.random.Generator) -> dict[str, np.ndarray]:
    n = len(tracks["track_id"])
    keep = rng.random(n) >= options.object_dropout  # drawn even at 0: stable streams
    noise = rng.standard_normal((n, 2)) * options.detection_noise_m
    out = {k: np.asarray(v)[keep] for k, v in tracks.items()}
    out["x"] = out["x"] + noise[keep, 0]
    out["y"] = out["y"] + noise[keep, 1]
    return out


def _changed_link(link, options: ReplayOptions):
    changes = {}
    if options.budget_bytes_per_s is not None:
        budget = float(options.budget_bytes_per_s)
        # keep the logged bucket depth in seconds of budget, so a burst means the same
        depth_s = link.burst_bytes / link.budget_bytes_per_s if math.isfinite(link.budget_bytes_per_s) else 1.0
        changes["budget_bytes_per_s"] = budget
        changes["burst_bytes"] = max(1, int(round(budget * depth_s))) if math.isfinite(budget) else link.burst_bytes
    if options.latency_s is not None:
        changes["latency_s"] = float(options.latency_s)
    return dataclasses.replace(link, **changes)


def replay_channel(context, options: ReplayOptions):
    """The logged channel with the options' budget and latency on every link."""
    channel = context.channel
    return dataclasses.replace(
        channel, default=_changed_link(channel.default, options),
        per_sender=tuple(dataclasses.replace(s, link=_changed_link(s.link, options)) for s in channel.per_sender))


def replay_episode(context, options: ReplayOptions, episode_seed: int, time_s: np.ndarray,
                   steps: np.ndarray, agents: list[str], pose_true: np.ndarray, poses: np.ndarray,
                   tracks: list[Mapping[str, np.ndarray] | None]) -> tuple[np.ndarray, np.ndarray]:
    """Tokens (n, M, 13) and masks (n, M) of one episode's rows after rerunning the V2X path.

    Rows are in any order; they are replayed in (time, agent) order. ``poses``: the pose
    each row's ego places objects with; ``tracks[i]``: row i's rsu_tracks (None for an
    ego-only row, which gets no tokens).
    """
    from coopdrive.v2x.send_path import V2xPath, split_by_rsu

    n = len(steps)
    tokens = np.zeros((n, S.V2X_TOKENS, S.V2X_TOKEN_DIM), np.float32)
    masks = np.zeros((n, S.V2X_TOKENS), bool)
    path = V2xPath(context, replay_channel(context, options),
                   rng=np.random.default_rng([options.seed, int(episode_seed), _CHANNEL]))
    offered: dict[int, float] = {}  # rsu -> send time of the last list offered
    order = sorted(range(n), key=lambda i: (time_s[i], steps[i], agents[i]))
    by_step: dict[int, list[int]] = {}
    for i in order:
        by_step.setdefault(int(steps[i]), []).append(i)
    for step, rows in by_step.items():
        now = float(time_s[rows[0]])
        lists = next((tracks[i] for i in rows if tracks[i] is not None), None)
        if lists is not None:
            egos = {agents[i]: pose_true[i, :2] for i in rows}
            for rsu, own in split_by_rsu(dict(lists)).items():
                sent_at = float(np.max(own["send_time_s"])) if len(own["send_time_s"]) else now
                if offered.get(rsu) == sent_at:
                    continue  # the same list as last step: the RSU has not sent again
                offered[rsu] = sent_at
                thinned = _thin(own, options, _rng(options, episode_seed, step, 1000 + rsu, _DETECTION))
                path.send(now, rsu, thinned, egos)
        for i in rows:
            if tracks[i] is None:
                continue
            _, tok = path.receive(now, agents[i], poses[i])
            tokens[i], masks[i] = tok.tokens, tok.mask
    return tokens, masks
