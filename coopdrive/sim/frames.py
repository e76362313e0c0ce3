"""The one adapter between highway-env's frame and the project's frames.

highway-env draws its world with the y axis pointing DOWN the screen and measures
headings from +x toward +y, i.e. clockwise as seen on screen. The project's world frame
is right-handed: x east, y north, heading counter-clockwise from east. The picture is
the same; only the sign of y (and so of every heading and yaw rate) flips:

    world (x, y)   = (x_hw, -y_hw)
    world heading  = -heading_hw

Every value that crosses between highway-env objects and the rest of the project goes
through this module, so a left turn (counter-clockwise in the world) is a left turn
everywhere. Frames relative to the world frame (the ego frame: x forward, y left) are
:mod:`coopdrive.geometry`'s.
"""

from __future__ import annotations

import numpy as np

from coopdrive.geometry import wrap_angle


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
