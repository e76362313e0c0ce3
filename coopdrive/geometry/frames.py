"""Angles and frames: wrapping, rotations, world <-> ego frame, plan displacements.

Conventions (DESIGN.md): the world frame is x east, y north [m], headings counter-
clockwise from +x [rad]; an ego frame (or any frame at a pose) has x along the pose's
heading, y to its left, origin at the pose. highway-env's own y-down frame is not known
here: :mod:`coopdrive.sim.frames` is the one adapter to it.
"""

from __future__ import annotations

import numpy as np

EPS = 1e-12  # [m^2] cross products below this count as parallel


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Angles [rad] wrapped to [-pi, pi); a float for a scalar, else an array."""
    a = (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi
    return a if a.ndim else float(a)


def unit(heading: np.ndarray) -> np.ndarray:
    """(..., 2) unit vectors pointing along ``heading`` [rad]."""
    return np.stack([np.cos(heading), np.sin(heading)], axis=-1)


def cross2(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z component of the cross product of (..., 2) vectors (broadcasting)."""
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def rotation(angle: np.ndarray | float) -> np.ndarray:
    """(..., 2, 2) rotation matrices turning vectors counter-clockwise by ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], axis=-1), np.stack([s, c], axis=-1)], axis=-2)


def rotate(vectors: np.ndarray, angle: float) -> np.ndarray:
    """(..., 2) vectors turned counter-clockwise by the scalar ``angle`` [rad]."""
    c, s = np.cos(angle), np.sin(angle)
    v = np.asarray(vectors, dtype=np.float64)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def world_to_frame(points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """(..., 2) world points [m] in the frame at ``origin`` whose x axis points along
    ``heading`` [rad]. With an ego's pose this is the ego frame (x forward, y left).

    Written as the rotation by -heading with cos and sin of +heading (the same numbers:
    cos is even and sin odd, bit for bit), so every caller gets one rounding.
    """
    c, s = np.cos(heading), np.sin(heading)
    d = np.asarray(points, dtype=np.float64) - np.asarray(origin, dtype=np.float64)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def frame_to_world(points: np.ndarray, origin: np.ndarray, heading: float) -> np.ndarray:
    """Inverse of :func:`world_to_frame`: (..., 2) frame points [m] back in the world frame."""
    return rotate(points, heading) + np.asarray(origin, dtype=np.float64)


def heading_to_frame(heading: np.ndarray, frame_heading: float) -> np.ndarray | float:
    """World headings [rad] as seen in a frame whose x axis points along ``frame_heading``."""
    return wrap_angle(np.asarray(heading, dtype=np.float64) - frame_heading)


def displacements_to_waypoints(disp: np.ndarray) -> np.ndarray:
    """(..., T, 2) step-wise displacements -> (..., T, 2) cumulative waypoints (same frame)."""
    return np.cumsum(np.asarray(disp, dtype=np.float64), axis=-2)


def waypoints_to_displacements(waypoints: np.ndarray) -> np.ndarray:
    """(..., T, 2) waypoints relative to the origin -> (..., T, 2) step-wise displacements."""
    w = np.asarray(waypoints, dtype=np.float64)
    return np.diff(w, axis=-2, prepend=np.zeros_like(w[..., :1, :]))
