"""Collision tests of one frame: vehicle-vehicle, vehicle-VRU and vehicle-occluder.

highway-env tests every pair of road objects in Python after each step; here a
bounding-circle filter over all pairs at once leaves a few candidates for an exact
separating-axis test, both in numpy, vehicle-vehicle and vehicle-VRU pairs together.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import box_corners, convex_overlap, paired_boxes_overlap


@dataclass(frozen=True)
class Contacts:
    """What touched what in one frame (indices into the frame's vehicle list / VRU rows)."""

    vehicle_pairs: list[tuple[int, int]]  # vehicles overlapping each other
    into_occluder: np.ndarray  # (K,) vehicles overlapping an occluder
    vrus_struck: np.ndarray  # (M,) VRU rows overlapping a vehicle
    vehicles_striking: np.ndarray  # (L,) vehicles overlapping a VRU


# [m] slack on the bounding-circle filter: rounding can never drop a pair that touches
BROAD_SLACK_M = 1e-6


@functools.lru_cache(maxsize=8)
def _upper(n: int) -> np.ndarray:
    """(n, n) bool, True above the diagonal (i < j); read-only, shared between frames."""
    out = np.arange(n)[:, None] < np.arange(n)[None, :]
    out.flags.writeable = False
    return out


def frame_contacts(xy: np.ndarray, heading: np.ndarray, size: np.ndarray,
                   occluders: tuple[list[np.ndarray], np.ndarray], vrus,
                   settled: np.ndarray | None = None) -> Contacts:
    """All contacts of vehicles at world positions ``xy`` (V, 2) [m], headings (V,) [rad]
    and (length, width) ``size`` (V, 2) [m] with each other, with the occluders
    (polygons and their (O, 4) bounds x_min, y_min, x_max, y_max [m]) and with VRUs
    (``VruPopulation.state()`` or None). ``settled`` (V,) bool, optional: vehicles whom
    one more vehicle contact changes nothing (wrecks already stopped); a pair of two of
    them is not tested, nor reported (a wreck pair stays in contact for seconds and would
    cost the exact test every frame).

    Bounding circles first: over every (vehicle, vehicle or VRU) pair at once, and
    against the occluders' bounds; only the few candidates get the exact
    separating-axis test, and box corners are computed only when there are any (most
    frames have none)."""
    n = len(xy)
    radius = 0.5 * np.hypot(size[:, 0], size[:, 1])
    if vrus is not None:
        vxy, vh, _, vsize = vrus
        o_xy = np.concatenate([xy, vxy])  # (V + M, 2) the others: vehicles, then VRUs
        o_r = np.concatenate([radius, 0.5 * np.hypot(vsize[:, 0], vsize[:, 1])])
    else:
        o_xy, o_r = xy, radius
    dx = o_xy[None, :, 0] - xy[:, None, 0]  # (V, V + M)
    dy = o_xy[None, :, 1] - xy[:, None, 1]
    reach = radius[:, None] + o_r[None, :] + BROAD_SLACK_M
    near = dx * dx + dy * dy <= reach * reach
    near[:, :n] &= _upper(n)  # vehicle pairs once, i < j
    if settled is not None:
        near[:, :n] &= ~(settled[:, None] & settled[None, :])
    ii, jj = np.nonzero(near)
    polygons, bounds = occluders
    at_occluder = np.zeros((n, 0), dtype=bool)
    if polygons:
        lo, hi = xy - (radius + BROAD_SLACK_M)[:, None], xy + (radius + BROAD_SLACK_M)[:, None]  # (V, 2)
        at_occluder = ((lo[:, None, 0] <= bounds[None, :, 2]) & (hi[:, None, 0] >= bounds[None, :, 0])
                       & (lo[:, None, 1] <= bounds[None, :, 3]) & (hi[:, None, 1] >= bounds[None, :, 1]))  # (V, O)
    into = np.zeros(n, dtype=bool)
    e = np.zeros(0, dtype=np.int64)
    if not len(ii) and not at_occluder.any():
        return Contacts([], e, e, e)
    corners = box_corners(xy, heading, size[:, 0], size[:, 1])
    for o in np.flatnonzero(at_occluder.any(axis=0)):
        rows = np.flatnonzero(at_occluder[:, o])
        into[rows] |= convex_overlap(corners[rows], polygons[o][None])
    if len(ii):
        others = corners
        if vrus is not None and (jj >= n).any():
            others = np.concatenate([corners, box_corners(vxy, vh, vsize[:, 0], vsize[:, 1])])
        hit = paired_boxes_overlap(corners[ii], others[jj])
        ii, jj = ii[hit], jj[hit]
    veh = jj < n
    struck = striking = e
    if vrus is not None and not veh.all():
        struck, striking = np.unique(jj[~veh] - n), np.unique(ii[~veh])
    return Contacts(list(zip(ii[veh].tolist(), jj[veh].tolist())), np.flatnonzero(into), struck, striking)
