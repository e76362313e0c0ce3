"""A learned RSU communication policy: a per-track scorer trained by PPO (``coopdrive rl``).

:class:`TrackScorer` reads the RSU observation and gives every track slot a score;
the priority the env takes is the score clamped to [0, 1], so a score <= 0 means "do
not send" and saves the bytes the team reward is charged for. It is the same network
for every track (permutation-equivariant), fed the track's own features and, through a
max over egos, how the track relates to each ego: its offset and relative velocity in
that ego's heading frame, and how close it comes to the ego's route ahead.

``learned`` (agents preset ``rsu-learned``'s policy) loads a scorer trained by
``coopdrive rl --preset ppo-rsu``: ``params.checkpoint`` is the run's ``rsu/`` folder,
or "" for the one that ships with the package (``coopdrive/checkpoints/rsu-learned``).
It acts with the mean score (no exploration noise).
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coopdrive.config import ConfigError
from coopdrive.layout import EgoFeature, TrackFeature
from coopdrive.policies.registry import register
from coopdrive.policies.rsu import RsuPolicy

SHIPPED_SCORER = Path(__file__).resolve().parent.parent / "checkpoints" / "rsu-learned"
SCORER_CONFIG = "scorer.json"
SCORER_WEIGHTS = "scorer.safetensors"
POSITION_SCALE_M = 50.0  # [m] offsets are divided by this
SPEED_SCALE_MPS = 10.0  # [m/s] velocities are divided by this
AGE_SCALE_S = 5.0  # [s] ages are divided by this (and capped at 1)


def track_scorer(hidden: int = 64):
    """A fresh :class:`TrackScorer` (torch is imported here, not with the registry)."""
    import torch
    from torch import nn

    class TrackScorer(nn.Module):
        """RSU observation tensors -> (B, M) scores; see the module docstring."""

        def __init__(self):
            super().__init__()
            self.hidden = hidden
            own, pair = len(TrackFeature), 7
            self.pair = nn.Sequential(nn.Linear(own + pair, hidden), nn.SiLU(), nn.Linear(hidden, hidden), nn.SiLU())
            self.head = nn.Sequential(nn.Linear(hidden, hidden), nn.SiLU(), nn.Linear(hidden, 1))
            nn.init.zeros_(self.head[-1].weight)
            nn.init.constant_(self.head[-1].bias, 0.5)  # every track starts at priority 0.5: "send what fits"

        def embed(self, tracks, tracks_mask, egos, egos_mask, routes):
            """(B, M, hidden) per-track embeddings, max-pooled over the live egos."""
            own = _track_features(tracks)  # (B, M, F)
            pair = _pair_features(tracks, egos, routes)  # (B, M, E, 7)
            x = torch.cat([own[:, :, None].expand(-1, -1, pair.shape[2], -1), pair], dim=-1)
            h = self.pair(x)  # (B, M, E, hidden)
            h = h.masked_fill(~egos_mask[:, None, :, None], -1e4).amax(dim=2)  # (B, M, hidden)
            has_ego = egos_mask.any(dim=1)[:, None, None]
            return torch.where(has_ego, h, torch.zeros_like(h)) * tracks_mask[..., None]

        def forward(self, tracks, tracks_mask, egos, egos_mask, routes):
            return self.head(self.embed(tracks, tracks_mask, egos, egos_mask, routes)).squeeze(-1)  # (B, M)

    def _track_features(tracks):
        t = tracks.clone()
        t[..., TrackFeature.X:TrackFeature.Y + 1] /= POSITION_SCALE_M
        t[..., TrackFeature.VX:TrackFeature.VY + 1] /= SPEED_SCALE_MPS
        t[..., TrackFeature.SINCE_SENT] = (t[..., TrackFeature.SINCE_SENT] / AGE_SCALE_S).clamp(max=1.0)
        t[..., TrackFeature.AGE] = (t[..., TrackFeature.AGE] / AGE_SCALE_S).clamp(max=1.0)
        return t

    def _pair_features(tracks, egos, routes):
        """(B, M, E, 7): offset and relative velocity in the ego's heading frame, the
        distance to its route ahead, and a closing-time cue."""
        sin, cos = egos[..., EgoFeature.SIN_HEADING], egos[..., EgoFeature.COS_HEADING]  # (B, E)
        d = tracks[:, :, None, TrackFeature.X:TrackFeature.Y + 1] - egos[:, None, :, EgoFeature.X:EgoFeature.Y + 1]
        v = tracks[:, :, None, TrackFeature.VX:TrackFeature.VY + 1] - egos[:, None, :, EgoFeature.VX:EgoFeature.VY + 1]

        def rotate(a):  # into the ego's frame: x forward, y left
            c, s = cos[:, None], sin[:, None]
            return torch.stack([c * a[..., 0] + s * a[..., 1], -s * a[..., 0] + c * a[..., 1]], dim=-1)

        d_ego, v_ego = rotate(d), rotate(v)
        to_route = (tracks[:, :, None, None, TrackFeature.X:TrackFeature.Y + 1] - routes[:, None]).norm(dim=-1)
        route_gap = to_route.amin(dim=-1)  # (B, M, E) [m]
        dist = d.norm(dim=-1)
        closing = -(d * v).sum(-1) / dist.clamp(min=1.0)  # [m/s] > 0 when approaching
        return torch.cat([d_ego / POSITION_SCALE_M, v_ego / SPEED_SCALE_MPS,
                          (route_gap / POSITION_SCALE_M)[..., None], (dist / POSITION_SCALE_M)[..., None],
                          (closing / SPEED_SCALE_MPS)[..., None]], dim=-1)

    return TrackScorer()


OBSERVATION_KEYS = ("tracks", "tracks_mask", "egos", "egos_mask", "routes")


def save_scorer(scorer, folder: Path) -> Path:
    """Write ``scorer`` to ``folder`` (its config and weights); returns the folder."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    save_file({k: v.detach().cpu().contiguous() for k, v in scorer.state_dict().items()}, folder / SCORER_WEIGHTS)
    (folder / SCORER_CONFIG).write_text(json.dumps({"format": "coopdrive-rsu-scorer", "hidden": scorer.hidden}))
    return folder


@functools.lru_cache(maxsize=4)
def _load_scorer(folder: str, stamp: tuple[int, int]):
    from safetensors.torch import load_file

    cfg = json.loads((Path(folder) / SCORER_CONFIG).read_text())
    scorer = track_scorer(int(cfg["hidden"]))
    scorer.load_state_dict(load_file(Path(folder) / SCORER_WEIGHTS))
    return scorer.eval()


def load_scorer(folder: str | Path):
    """The scorer saved in ``folder``, loaded once per process (reloaded when rewritten)."""
    folder = Path(folder).expanduser().resolve()
    weights = folder / SCORER_WEIGHTS
    if not (folder / SCORER_CONFIG).is_file() or not weights.is_file():
        raise ConfigError(f"learned RSU: no scorer in {folder} (expected {SCORER_CONFIG} and {SCORER_WEIGHTS}; "
                          f"train one with coopdrive rl --preset ppo-rsu and give its OUT/rsu folder)")
    stat = weights.stat()
    return _load_scorer(str(folder), (stat.st_mtime_ns, stat.st_size))


@dataclass(frozen=True)
class LearnedParams:
    checkpoint: str = ""  # a scorer folder (an RL run's rsu/); "" = the shipped one


@register("rsu", "learned", LearnedParams)
class LearnedRsu(RsuPolicy):
    """Priorities = the trained scorer's mean scores, clamped to [0, 1], empty slots 0."""

    def __init__(self, params: LearnedParams) -> None:
        super().__init__(params)
        self.scorer = load_scorer(params.checkpoint or SHIPPED_SCORER)

    def __call__(self, obs) -> np.ndarray:
        import torch

        with torch.no_grad():
            inputs = [torch.as_tensor(np.asarray(obs[k]))[None] for k in OBSERVATION_KEYS]
            scores = self.scorer(*inputs)[0].numpy()
        mask = np.asarray(obs["tracks_mask"], dtype=bool)
        return np.where(mask, np.clip(scores, 0.0, 1.0), 0.0).astype(np.float32)
