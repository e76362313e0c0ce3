"""The one adapter between highway-env's frame and the project's frames.

highway-env draws its world with the y axis pointing DOWN the screen and measures
headings from +x toward +y, i.e. clockwise as seen on screen. The project's world frame
is right-handed: x east, y north, heading counter-clockwise from east. The picture is
the same; only the sign of y (and so of every heading and yaw rate) flips:

    world (x, y)   = (x_hw, -y_hw)
    world heading  = -heading_hw

Every value that crosses between highway-env objects and the rest of the project goes
through this module, so a left turn (counter-clockwise in the world) is a left turn
everywhere. The ego frame (x forward, y left) is defined relative to the world frame.
"""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap angles [rad] to [-pi, pi)."""
    a = (np.asarray(angle, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi
    return a if a.ndim else float(a)


# --------------------------------------------------------------------------- highway-env <-> world
def hw_to_world_xy(xy: np.ndarray) -> np.ndarray:
    """(..., 2) highway-env positions or vectors [m] -> world east/north [m]."""
    out = np.array(xy, dtype=np.float64, copy=True)
    out[..., 1] *= -1.0
    return out


def world_to_hw_xy(xy: np.ndarray) -> np.ndarray:
    """(..., 2) world east/north positions or vectors [m] -> highway-env [m]."""
    return hw_to_world_xy(xy)  # the flip is its own inverse


def hw_to_world_heading(heading: np.ndarray | float) -> np.ndarray | float:
    """highway-env heading [rad] (clockwise on screen) -> world heading [rad] (CCW from east)."""
    return wrap_angle(-np.asarray(heading, dtype=np.float64))


def world_to_hw_heading(heading: np.ndarray | float) -> np.ndarray | float:
    """World heading [rad] -> highway-env heading [rad]."""
    return hw_to_world_heading(heading)


def hw_to_world_steering(steering: float) -> float:
    """highway-env steering angle [rad] (positive turns toward +y_hw) -> world (positive = left)."""
    return -float(steering)


def world_to_hw_steering(steering: float) -> float:
    """World steering angle [rad] (positive = left) -> highway-env steering [rad]."""
    return -float(steering)


# --------------------------------------------------------------------------- world <-> ego frame
def world_to_ego(points: np.ndarray, pose_xy: np.ndarray, pose_heading: float) -> np.ndarray:
    """(..., 2) world points [m] -> ego frame (x forward, y left) of a pose [m]."""
    c, s = np.cos(pose_heading), np.sin(pose_heading)
    d = np.asarray(points, dtype=np.float64) - np.asarray(pose_xy, dtype=np.float64)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def ego_to_world(points: np.ndarray, pose_xy: np.ndarray, pose_heading: float) -> np.ndarray:
    """(..., 2) ego-frame points [m] -> world east/north [m]."""
    c, s = np.cos(pose_heading), np.sin(pose_heading)
    p = np.asarray(points, dtype=np.float64)
    return np.stack(
        [c * p[..., 0] - s * p[..., 1] + pose_xy[0], s * p[..., 0] + c * p[..., 1] + pose_xy[1]],
        axis=-1,
    )


def displacements_to_waypoints(disp: np.ndarray) -> np.ndarray:
    """(..., T, 2) step-wise displacements -> (..., T, 2) cumulative waypoints (same frame)."""
    return np.cumsum(np.asarray(disp, dtype=np.float64), axis=-2)


def waypoints_to_displacements(waypoints: np.ndarray) -> np.ndarray:
    """(..., T, 2) waypoints relative to the origin -> (..., T, 2) step-wise displacements."""
    w = np.asarray(waypoints, dtype=np.float64)
    return np.diff(w, axis=-2, prepend=np.zeros_like(w[..., :1, :]))
