"""Collision tests of one frame: vehicle-vehicle, vehicle-VRU and vehicle-occluder.

highway-env tests every pair of road objects in Python after each step; here a
bounding-circle filter over all pairs at once leaves a few candidates for an exact
separating-axis test, both in numpy, vehicle-vehicle and vehicle-VRU pairs together.
"""

from __future__ import annotations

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


def frame_contacts(xy: np.ndarray, heading: np.ndarray, size: np.ndarray,
                   occluders: tuple[list[np.ndarray], np.ndarray], vrus) -> Contacts:
    """All contacts of vehicles at world positions ``xy`` (V, 2) [m], headings (V,) [rad]
    and (length, width) ``size`` (V, 2) [m] with each other, with the occluders
    (polygons and their bounds) and with VRUs (``VruPopulation.state()`` or None).

    One bounding-circle filter over every (vehicle, vehicle or VRU) pair, then one exact
    separating-axis test of the few candidates, both kinds together."""
    n = len(xy)
    corners = box_corners(xy, heading, size[:, 0], size[:, 1])
    radius = 0.5 * np.hypot(size[:, 0], size[:, 1])
    into = np.flatnonzero(occluder_hits(corners, *occluders))
    e = np.zeros(0, dtype=np.int64)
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
    near[:, :n] &= np.arange(n)[:, None] < np.arange(n)[None, :]  # vehicle pairs once, i < j
    ii, jj = np.nonzero(near)
    if len(ii):
        others = corners
        if vrus is not None and (jj >= n).any():
            others = np.concatenate([corners, box_corners(vxy, vh, vsize[:, 0], vsize[:, 1])])
        hit = paired_boxes_overlap(corners[ii], others[jj])
        ii, jj = ii[hit], jj[hit]
    veh = jj < n
    struck = striking = e
    if vrus is not None:
        struck, striking = np.unique(jj[~veh] - n), np.unique(ii[~veh])
    return Contacts(list(zip(ii[veh].tolist(), jj[veh].tolist())), into, struck, striking)


def occluder_hits(corners: np.ndarray, polygons: list[np.ndarray], poly_bounds: np.ndarray) -> np.ndarray:
    """(N,) bool: box i (N, 4, 2) overlaps at least one occluder polygon.

    ``poly_bounds`` (O, 4) are the polygons' (x_min, y_min, x_max, y_max) [m]; boxes
    whose bounds miss them are rejected before the exact test.
    """
    out = np.zeros(len(corners), dtype=bool)
    if not len(corners) or not polygons:
        return out
    c = corners
    lo = np.minimum(np.minimum(c[:, 0], c[:, 1]), np.minimum(c[:, 2], c[:, 3]))  # (N, 2): not .min(axis=1),
    hi = np.maximum(np.maximum(c[:, 0], c[:, 1]), np.maximum(c[:, 2], c[:, 3]))  # slow on a length-4 axis
    near = ((lo[:, None, 0] <= poly_bounds[None, :, 2]) & (hi[:, None, 0] >= poly_bounds[None, :, 0])
            & (lo[:, None, 1] <= poly_bounds[None, :, 3]) & (hi[:, None, 1] >= poly_bounds[None, :, 1]))  # (N, O)
    for o in np.flatnonzero(near.any(axis=0)):
        rows = np.flatnonzero(near[:, o])
        out[rows] |= convex_overlap(corners[rows], polygons[o][None])
    return out
