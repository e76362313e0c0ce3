"""The ego's GNSS/INS pose: truth + bias + random walk + white noise.

The paper's localisation robustness test perturbs the pose the ego uses to bring V2X
objects (world frame) into its own frame; :meth:`GnssFix.objects_to_ego` is that
transform, done with the noisy fix. The error model is in :class:`GnssConfig`'s
docstring. One :class:`Gnss` per ego: the bias and the walk are state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import heading_to_frame, rotate, world_to_frame, wrap_angle
from coopdrive.sensors.config import GnssConfig
from coopdrive.sim.truth import Snapshot


@dataclass(frozen=True)
class GnssFix:
    """One pose fix of an ego."""

    time_s: float  # [s]
    position: np.ndarray  # (2,) float64 east/north of the ego box centre [m]
    heading: float  # [rad] counter-clockwise from east
    position_sigma_m: float  # the receiver's reported white 1-sigma per axis [m]
    heading_sigma_rad: float  # reported heading 1-sigma [rad]

    def points_to_ego(self, points: np.ndarray) -> np.ndarray:
        """(..., 2) world points in this fix's ego frame (x forward, y left) [m]."""
        return world_to_frame(points, self.position, self.heading)

    def objects_to_ego(self, position: np.ndarray, heading: np.ndarray,
                       velocity: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """World-frame objects -> ego frame: positions (K, 2) [m], headings (K,) [rad] and
        velocities (K, 2) [m/s] (velocities are rotated, not offset: over-the-ground
        velocities expressed on the ego's axes)."""
        return (self.points_to_ego(position), heading_to_frame(heading, self.heading),
                rotate(velocity, -self.heading))


class Gnss:
    """A pose sensor for one ego; ``rng`` at construction draws the episode's bias."""

    def __init__(self, config: GnssConfig, rng: np.random.Generator):
        self.config = config
        self.reset(rng)

    def reset(self, rng: np.random.Generator) -> None:
        """Draw a new episode bias and restart the random walk at zero."""
        c = self.config
        self.bias = np.asarray(c.position_bias_m, dtype=np.float64) + rng.standard_normal(2) * c.position_bias_sigma_m
        self.heading_bias = float(c.heading_bias_rad + rng.standard_normal() * c.heading_bias_sigma_rad)
        self.walk = np.zeros(2)  # position random-walk state, east/north [m]
        self.heading_walk = 0.0  # heading random-walk state [rad]
        self.last_time_s: float | None = None

    def _advance_walk(self, time_s: float, w: np.ndarray) -> None:
        """Advance the walk to ``time_s`` with the standard normal draws ``w`` (3,)."""
        c = self.config
        dt = 0.0 if self.last_time_s is None else max(time_s - self.last_time_s, 0.0)
        self.last_time_s = time_s
        if dt == 0.0:
            return
        if c.position_random_walk_m_per_sqrt_s == 0.0 and c.heading_random_walk_rad_per_sqrt_s == 0.0:
            return  # no walk: a * 0 + gain * 0 * w is +0 for every draw, the state stays the zeros it is
        if c.random_walk_time_constant_s > 0:  # Gauss-Markov: decays to 0, steady sigma rw*sqrt(tau/2)
            a = float(np.exp(-dt / c.random_walk_time_constant_s))
            gain = math.sqrt(c.random_walk_time_constant_s / 2.0 * (1.0 - a * a))
        else:  # pure random walk: variance grows as rw^2 * t
            a, gain = 1.0, math.sqrt(dt)  # (sqrt is correctly rounded in math and numpy alike)
        self.walk = a * self.walk + gain * c.position_random_walk_m_per_sqrt_s * w[:2]
        self.heading_walk = a * self.heading_walk + gain * c.heading_random_walk_rad_per_sqrt_s * w[2]

    def measure(self, position: np.ndarray, heading: float, time_s: float,
                rng: np.random.Generator) -> GnssFix:
        """A fix of the true pose (``position`` (2,) [m], ``heading`` [rad]) at ``time_s``."""
        c = self.config
        # six draws per fix, whatever dt (so the stream does not depend on it): the walk's
        # three, then the white noise's three; one call gives the same numbers as two
        draws = rng.standard_normal(6)
        self._advance_walk(float(time_s), draws[:3])
        white = draws[3:]
        pos = np.asarray(position, dtype=np.float64) + self.bias + self.walk + white[:2] * c.position_sigma_m
        head = float(heading) + self.heading_bias + self.heading_walk + white[2] * c.heading_sigma_rad
        if not -np.pi <= head < np.pi:  # wrap only when needed: an exact GNSS returns the truth bit for bit
            head = float(wrap_angle(head))
        return GnssFix(float(time_s), pos, head, c.position_sigma_m, c.heading_sigma_rad)

    def measure_snapshot(self, snapshot: Snapshot, row: int, rng: np.random.Generator) -> GnssFix:
        """A fix of road user ``row`` of ``snapshot`` (an ego's row, see ``ego_rows``)."""
        return self.measure(snapshot.position[row], float(snapshot.heading[row]), snapshot.time_s, rng)
