"""Open-loop planning metrics: L2 error and collision of a 3 s plan against the log.

A plan is ``PLAN_STEPS`` = 6 waypoints ``PLAN_DT_S`` = 0.5 s apart in the ego frame
(x forward, y left, origin at the ego's box centre at the row's time), given as
step-wise displacements (B, 6, 2) [m] like a log's ``target_disp``. Every figure names
its convention:

- **L2, "UniAD convention"** (point-wise; UniV2X, UniMM-V2X and the OmniV2X table):
  L2@1s is the error of the waypoint at 1.0 s (index 1), @2s index 3, @3s index 5;
- **L2, "VAD convention"** (running mean): L2@ts is the mean error over the waypoints
  up to t (indices 0..1, 0..3, 0..5);
- both: avg = mean of the three horizons. Future steps without ground truth
  (``target_valid`` False) are masked out, never counted as 0 error: a sample enters a
  horizon's mean only when that horizon has a valid step (point-wise: the step itself;
  running mean: at least one step up to t, averaged over its valid ones).
- **collision**: at each waypoint time the ego box (its own length and width, heading
  from consecutive waypoints, the first from the origin to waypoint 0, kept when a step
  does not move) is tested against the ground-truth boxes of every other road user,
  vehicles and vulnerable road users alike, at the same time. Rate at t = share of
  samples with a collision at or before t. Two skip rules, both reported: ``all`` counts
  every step; ``skip-gt`` (UniV2X's rule) ignores a step where the logged future itself
  collides with some road user at that time, and the number of such steps is reported.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from coopdrive.conventions import PLAN_DT_S
from coopdrive.geometry import (box_corners, boxes_overlap, displacements_to_waypoints, heading_to_frame,
                                world_to_frame)

HORIZONS_S = (1.0, 2.0, 3.0)  # [s] the horizons every open-loop metric is reported at
HORIZON_INDEX = tuple(int(round(t / PLAN_DT_S)) - 1 for t in HORIZONS_S)  # (1, 3, 5): the waypoint at t
L2_CONVENTIONS = {
    "uniad": "point-wise (UniAD convention): error of the waypoint at t (indices 1, 3, 5); avg = mean of the three",
    "vad": "running mean (VAD convention): mean error over the waypoints up to t; avg = mean of the three",
}
SKIP_RULES = {
    "all": "every step counts",
    "skip-gt": "a step where the logged future itself collides is skipped (UniV2X's rule); skipped steps counted",
}
MOVE_EPS_M = 1e-3  # [m] a step shorter than this keeps the previous heading (a standing plan has none)


def l2_errors(plan: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(B, 6) Euclidean distance [m] between the plan's and the target's waypoints;
    both (B, 6, 2) step-wise displacements in the same ego frame."""
    diff = displacements_to_waypoints(plan) - displacements_to_waypoints(target)
    return np.hypot(diff[..., 0], diff[..., 1])


def l2_per_sample(errors: np.ndarray, valid: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-sample L2 at 1/2/3 s in both conventions: keys ``uniad``/``vad`` -> (B, 3) [m],
    NaN where the horizon has no valid step. ``errors`` (B, 6) from :func:`l2_errors`,
    ``valid`` (B, 6) bool (None: all valid)."""
    errors = np.asarray(errors, dtype=np.float64)
    valid = np.ones(errors.shape, bool) if valid is None else np.asarray(valid, bool)
    point = np.where(valid, errors, np.nan)[:, list(HORIZON_INDEX)]
    masked = np.where(valid, errors, 0.0)
    count = np.cumsum(valid, axis=1)[:, list(HORIZON_INDEX)]
    total = np.cumsum(masked, axis=1)[:, list(HORIZON_INDEX)]
    running = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return {"uniad": point, "vad": running}


def summarise_l2(per_sample: Mapping[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Mean over the samples valid at each horizon: {convention: {"1s", "2s", "3s", "avg",
    "n_1s", ...}}; avg = mean of the three horizon means."""
    out = {}
    for name, values in per_sample.items():
        row: dict[str, float] = {}
        for j, t in enumerate(HORIZONS_S):
            col = values[:, j]
            ok = ~np.isnan(col)
            row[f"{t:g}s"] = float(col[ok].mean()) if ok.any() else float("nan")
            row[f"n_{t:g}s"] = int(ok.sum())
        row["avg"] = float(np.mean([row[f"{t:g}s"] for t in HORIZONS_S]))
        out[name] = row
    return out


def plan_headings(waypoints: np.ndarray) -> np.ndarray:
    """(..., T) heading [rad] of each waypoint of (..., T, 2) ego-frame waypoints: the
    direction from the previous waypoint (the origin for the first), kept from the
    previous step (0 = straight ahead before the first move) when a step is shorter than
    ``MOVE_EPS_M``."""
    w = np.asarray(waypoints, dtype=np.float64)
    prev = np.concatenate([np.zeros_like(w[..., :1, :]), w[..., :-1, :]], axis=-2)
    d = w - prev
    moved = np.hypot(d[..., 0], d[..., 1]) > MOVE_EPS_M
    raw = np.arctan2(d[..., 1], d[..., 0])
    out = np.zeros(w.shape[:-1])
    last = np.zeros(w.shape[:-2])
    for k in range(w.shape[-2]):
        last = np.where(moved[..., k], raw[..., k], last)
        out[..., k] = last
    return out


def boxes_in_ego_frame(future_boxes: Mapping[str, np.ndarray], pose: np.ndarray) -> dict[str, np.ndarray]:
    """A row's ``future_boxes`` (world frame, struct of arrays with k, x, y, heading,
    length, width, ...) moved into the ego frame of ``pose`` = [x, y, heading]: adds
    ``xy`` (N, 2) [m] and ``yaw`` (N,) [rad] in that frame; other fields kept."""
    out = dict(future_boxes)
    xy = np.stack([np.asarray(future_boxes["x"], np.float64), np.asarray(future_boxes["y"], np.float64)], -1)
    out["xy"] = world_to_frame(xy.reshape(-1, 2), pose[:2], float(pose[2]))
    out["yaw"] = np.asarray(heading_to_frame(np.asarray(future_boxes["heading"], np.float64), float(pose[2])))
    return out


def collision_steps(plan: np.ndarray, ego_size: np.ndarray, boxes: Mapping[str, np.ndarray]) -> np.ndarray:
    """(6,) bool: does the ego box on the plan overlap any other road user at step k?

    ``plan`` (6, 2) step-wise displacements [m], ``ego_size`` [length, width] [m],
    ``boxes`` from :func:`boxes_in_ego_frame` (``k`` = 1..6 is the plan step of each box).
    """
    w = displacements_to_waypoints(plan)
    ego = box_corners(w, plan_headings(w), np.full(len(w), ego_size[0]), np.full(len(w), ego_size[1]))
    hit = np.zeros(len(w), bool)
    k = np.asarray(boxes["k"], dtype=np.int64)
    if k.size == 0:
        return hit
    others = box_corners(boxes["xy"], boxes["yaw"], boxes["length"], boxes["width"])  # (N, 4, 2)
    overlap = boxes_overlap(ego, others)  # (6, N)
    same_time = (k[None, :] - 1) == np.arange(len(w))[:, None]
    return (overlap & same_time).any(axis=1)


def collision_per_sample(plan_hits: np.ndarray, target_hits: np.ndarray, valid: np.ndarray | None = None
                         ) -> dict[str, np.ndarray]:
    """Per sample and horizon (B, 3) bool "collided at or before t", under both skip
    rules, from (B, 6) per-step hits of the plan and of the logged future (``target``);
    invalid steps (``valid`` False) never count. Also ``gt_steps`` (B, 6): the steps the
    logged future collides on (skipped by ``skip-gt``)."""
    plan_hits = np.asarray(plan_hits, bool)
    valid = np.ones(plan_hits.shape, bool) if valid is None else np.asarray(valid, bool)
    gt = np.asarray(target_hits, bool) & valid
    out = {}
    for rule, counted in (("all", plan_hits & valid), ("skip-gt", plan_hits & valid & ~gt)):
        out[rule] = np.logical_or.accumulate(counted, axis=1)[:, list(HORIZON_INDEX)]
    out["gt_steps"] = gt
    return out


def summarise_collisions(per_sample: Mapping[str, np.ndarray]) -> dict[str, dict[str, float]]:
    """Rates (share of samples, in [0, 1]) at 1/2/3 s per skip rule, avg = mean of the
    three, plus how many steps and samples ``skip-gt`` skipped."""
    out: dict[str, dict[str, float]] = {}
    for rule in SKIP_RULES:
        hits = per_sample[rule]
        row = {f"{t:g}s": float(hits[:, j].mean()) if len(hits) else float("nan") for j, t in enumerate(HORIZONS_S)}
        row["avg"] = float(np.mean([row[f"{t:g}s"] for t in HORIZONS_S]))
        out[rule] = row
    gt = per_sample["gt_steps"]
    out["skip-gt"]["skipped_steps"] = int(gt.sum())
    out["skip-gt"]["skipped_samples"] = int(gt.any(axis=1).sum())
    return out

