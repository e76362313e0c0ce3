"""Collision tests of one frame: vehicle-vehicle, vehicle-VRU and vehicle-occluder.

highway-env tests every pair of road objects in Python after each step; here a
bounding-circle filter over all pairs at once leaves a few candidates for an exact
separating-axis test, both in numpy.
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


def frame_contacts(xy: np.ndarray, heading: np.ndarray, size: np.ndarray,
                   occluders: tuple[list[np.ndarray], np.ndarray], vrus) -> Contacts:
    """All contacts of vehicles at world positions ``xy`` (V, 2) [m], headings (V,) [rad]
    and (length, width) ``size`` (V, 2) [m] with each other, with the occluders
    (polygons and their bounds) and with VRUs (``VruPopulation.state()`` or None)."""
    corners = box_corners(xy, heading, size[:, 0], size[:, 1])
    radius = 0.5 * np.hypot(size[:, 0], size[:, 1])
    ii, jj = box_pairs(corners, radius, corners, radius, same=True)
    into = np.flatnonzero(occluder_hits(corners, *occluders))
    struck = striking = np.zeros(0, dtype=np.int64)
    if vrus is not None:
        vxy, vh, _, vsize = vrus
        vc = box_corners(vxy, vh, vsize[:, 0], vsize[:, 1])
        a, b = box_pairs(corners, radius, vc, 0.5 * np.hypot(vsize[:, 0], vsize[:, 1]), same=False)
        struck, striking = np.unique(b), np.unique(a)
    return Contacts(list(zip(ii.tolist(), jj.tolist())), into, struck, striking)


def box_pairs(corners_a: np.ndarray, radius_a: np.ndarray, corners_b: np.ndarray, radius_b: np.ndarray,
              same: bool) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of overlapping boxes between set A (Na, 4, 2) and B (Nb, 4, 2).

    ``radius_*`` are bounding-circle radii [m]; with ``same`` (A is B) only i < j pairs.
    """
    if not len(corners_a) or not len(corners_b):
        e = np.zeros(0, dtype=np.int64)
        return e, e
    ca = 0.5 * (corners_a[:, 0] + corners_a[:, 2])  # box centres: midpoints of a diagonal
    cb = 0.5 * (corners_b[:, 0] + corners_b[:, 2])
    d = np.hypot(*(ca[:, None, :] - cb[None, :, :]).transpose(2, 0, 1))
    near = d <= radius_a[:, None] + radius_b[None, :]
    if same:
        near &= np.triu(np.ones_like(near), 1)
    ii, jj = np.nonzero(near)
    if not len(ii):
        return ii, jj
    hit = paired_boxes_overlap(corners_a[ii], corners_b[jj])
    return ii[hit], jj[hit]


def occluder_hits(corners: np.ndarray, polygons: list[np.ndarray], poly_bounds: np.ndarray) -> np.ndarray:
    """(N,) bool: box i (N, 4, 2) overlaps at least one occluder polygon.

    ``poly_bounds`` (O, 4) are the polygons' (x_min, y_min, x_max, y_max) [m]; boxes
    whose bounds miss them are rejected before the exact test.
    """
    out = np.zeros(len(corners), dtype=bool)
    if not len(corners) or not polygons:
        return out
    lo, hi = corners.min(axis=1), corners.max(axis=1)  # (N, 2)
    near = ((lo[:, None, 0] <= poly_bounds[None, :, 2]) & (hi[:, None, 0] >= poly_bounds[None, :, 0])
            & (lo[:, None, 1] <= poly_bounds[None, :, 3]) & (hi[:, None, 1] >= poly_bounds[None, :, 1]))  # (N, O)
    for o in np.flatnonzero(near.any(axis=0)):
        rows = np.flatnonzero(near[:, o])
        out[rows] |= convex_overlap(corners[rows], polygons[o][None])
    return out
