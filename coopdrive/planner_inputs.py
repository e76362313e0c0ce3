"""An ego observation, or a logged row, as the OmniV2X planner's input tensors.

The closed-loop ``omniv2x`` ego policy builds its batch from ``obs`` and ``LogDataset``
builds its items from logged rows here, so the planner sees the same tensors in the gym
as in training. One sample (no batch dimension; :func:`collate` stacks them):

    camera     (T=2, 3, H, W) uint8      front camera frames t - 0.5 s and t
    nav        () int64                  0 left, 1 straight, 2 right
    v2x        (M, 13) float32           SDSM object tokens, ego frame (with ``v2x_mask`` (M,) bool)
    map        (Nl, Np, 2) float32       MAP lanes, ego frame, resampled to Np = ``lane_points``
                                         by arc length (with ``map_mask`` (Nl,) bool)

Keys whose input is None are left out: a sample without ``v2x`` is ego-only, and the
planner runs the same weights on it (omniv2x/context.py has the batch contract).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch


def resample_lanes(lanes: np.ndarray, mask: np.ndarray, points: int) -> np.ndarray:
    """(Nl, Np, 2) polylines [m] -> (Nl, points, 2) float32, evenly spaced by arc length;
    rows where ``mask`` is False are zeros."""
    out = np.zeros((lanes.shape[0], points, 2), dtype=np.float32)
    u = np.linspace(0.0, 1.0, points)
    for i in np.flatnonzero(mask):
        seg = np.linalg.norm(np.diff(lanes[i], axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        if s[-1] <= 0:
            out[i] = lanes[i, 0]
            continue
        s /= s[-1]
        out[i, :, 0] = np.interp(u, s, lanes[i, :, 0])
        out[i, :, 1] = np.interp(u, s, lanes[i, :, 1])
    return out


def planner_inputs(camera: np.ndarray | None, nav: int, *, v2x: np.ndarray | None = None,
                   v2x_mask: np.ndarray | None = None, lanes: np.ndarray | None = None,
                   lane_mask: np.ndarray | None = None, lane_points: int | None = None,
                   ego_status: np.ndarray | None = None) -> dict[str, torch.Tensor]:
    """One sample's planner tensors (see the module docstring); copies, never views.

    ``v2x`` goes with ``v2x_mask`` and ``lanes`` with ``lane_mask`` (a value without its
    mask is a ValueError naming it); ``lane_points`` None keeps the lanes' own points.
    """
    for key, value, mask_key, mask in (("v2x", v2x, "v2x_mask", v2x_mask), ("lanes", lanes, "lane_mask", lane_mask)):
        if (value is None) != (mask is None):
            raise ValueError(f"planner_inputs: {key!r} and {mask_key!r} go together; got only "
                             f"{(key if mask is None else mask_key)!r}")
    out: dict[str, torch.Tensor] = {}
    if camera is not None:
        out["camera"] = torch.from_numpy(np.array(camera, dtype=np.uint8))  # (T, 3, H, W)
    out["nav"] = torch.tensor(int(nav), dtype=torch.int64)  # ()
    if v2x is not None:
        out["v2x"] = torch.from_numpy(np.array(v2x, dtype=np.float32))  # (M, 13)
        out["v2x_mask"] = torch.from_numpy(np.array(v2x_mask, dtype=bool))  # (M,)
    if lanes is not None:
        lane_mask = np.asarray(lane_mask, dtype=bool)
        if lane_points is not None and lane_points != lanes.shape[1]:
            lanes = resample_lanes(lanes, lane_mask, lane_points)
        out["map"] = torch.from_numpy(np.array(lanes, dtype=np.float32))  # (Nl, Np, 2)
        out["map_mask"] = torch.from_numpy(lane_mask.copy())  # (Nl,)
    if ego_status is not None:
        out["ego_status"] = torch.from_numpy(np.array(ego_status, dtype=np.float32))  # (2,) speed, acceleration
    return out


def collate(samples: Sequence[dict[str, torch.Tensor]], device: str | torch.device = "cpu") -> dict[str, torch.Tensor]:
    """Samples with the same keys -> one batch (batch dimension first) on ``device``."""
    if not samples:
        raise ValueError("collate: no samples")
    keys = list(samples[0])
    for i, s in enumerate(samples):
        if list(s) != keys:
            raise ValueError(f"collate: sample {i} has keys {sorted(s)}, sample 0 has {sorted(keys)}")
    return {k: torch.stack([s[k] for s in samples]).to(device) for k in keys}
