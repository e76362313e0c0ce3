"""The roadside unit's sensor: a lidar with a 3D object detector, modelled statistically.

One call of :meth:`RsuSensor.sense` turns a ground-truth :class:`Snapshot` into the
detector's output for one scan:

1. coverage: box centre within ``range_m`` and the horizontal field of view;
2. line of sight: the fraction of 5 sample points (centre, 4 corners) visible past the
   static occluders and (optionally) vehicle boxes, tested in 3D from the mount height
   (:mod:`coopdrive.sensors.line_of_sight`);
3. detection with probability ``p_max * class factor * visible fraction * logistic(range)``;
4. box noise in the target's frame, growing with range; heading flips; velocity and
   size noise; a score around the detection probability;
5. class confusion among vehicle / pedestrian / cyclist;
6. Poisson false alarms spread uniformly over the covered sector.

The output is a :class:`Detections` in the world frame, shuffled so that nothing
downstream can learn from the order. ``truth_id`` is privileged (for metrics and
tests only; never put it in a message).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import box_corners, unit, wrap_angle
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.line_of_sight import (N_SAMPLE_POINTS, TARGET_POINT_HEIGHT_FRAC, SightWalls, Walls,
                                             blocked_sight_lines, occluder_walls, sample_points, vehicle_walls)
from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot

# Classes a detector reports and confuses; false alarms are drawn among them with these
# weights [-] and typical (length, width, height) [m] (clutter most often looks like a car).
DETECTED_CLASSES = np.array([ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST], dtype=np.int8)
FALSE_ALARM_CLASS_WEIGHTS = np.array([0.6, 0.3, 0.1])
TYPICAL_SIZE_M = np.array([[4.5, 1.9, 1.6], [0.6, 0.6, 1.7], [1.8, 0.6, 1.7]])
FALSE_ALARM_SPEED_SIGMA_MPS = 1.0  # clutter is mostly static; its velocity noise [m/s]
MIN_SIZE_M = 0.1  # no reported box dimension is smaller than this [m]
MIN_SCORE = 0.01  # scores are clipped to [MIN_SCORE, 1] [-]


@dataclass(frozen=True)
class Detections:
    """One scan of detector output; every array has length D (row = detection)."""

    time_s: float  # [s] of the scan (the truth's time)
    position: np.ndarray  # (D, 2) float64, box centre east/north [m]
    heading: np.ndarray  # (D,) float64 [rad], counter-clockwise from east
    velocity: np.ndarray  # (D, 2) float64, east/north [m/s]
    length: np.ndarray  # (D,) float64 [m]
    width: np.ndarray  # (D,) float64 [m]
    height: np.ndarray  # (D,) float64 [m]
    classes: np.ndarray  # (D,) int8, values of ObjectClass
    score: np.ndarray  # (D,) float64 detector confidence in [0.01, 1]
    truth_id: np.ndarray  # (D,) int64 id of the road user detected, -1 for a false alarm (privileged)

    def __len__(self) -> int:
        return int(self.score.shape[0])

    @property
    def speed(self) -> np.ndarray:
        """(D,) float64 [m/s]."""
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])

    def corners(self) -> np.ndarray:
        """(D, 4, 2) box corners, counter-clockwise from the front-left [m]."""
        return box_corners(self.position, self.heading, self.length, self.width)

    @staticmethod
    def empty(time_s: float) -> "Detections":
        z = np.zeros(0)
        return Detections(time_s, np.zeros((0, 2)), z, np.zeros((0, 2)), z, z, z,
                          np.zeros(0, dtype=np.int8), z, np.zeros(0, dtype=np.int64))


class RsuSensor:
    """A roadside lidar + detector at a fixed pose; see the module docstring for the model."""

    def __init__(self, config: RsuSensorConfig, occluders: tuple[Occluder, ...] | list[Occluder] = ()):
        self.config = config
        self.origin = np.asarray(config.position_m, dtype=np.float64)  # (2,) [m]
        self.facing_rad = float(np.deg2rad(config.facing_deg))
        self.half_fov_rad = float(np.deg2rad(config.fov_deg) / 2)
        # static walls are fixed for the scenario: build them, and their terms as seen
        # from the sensor, once
        self.static_walls = occluder_walls(occluders) if config.occluders_block else occluder_walls(())
        self._static_sight = SightWalls.seen_from(self.static_walls, self.origin)
        self._class_factor = np.asarray(config.class_detect_factor, dtype=np.float64)  # by ObjectClass value

    # ------------------------------------------------------------------ deterministic parts
    def ranges(self, snapshot: Snapshot) -> np.ndarray:
        """(N,) distance from the sensor to each box centre [m]."""
        d = snapshot.position - self.origin
        return np.hypot(d[:, 0], d[:, 1])

    def in_coverage(self, snapshot: Snapshot) -> np.ndarray:
        """(N,) bool: box centre within range and the horizontal field of view."""
        return self._coverage(snapshot, self.ranges(snapshot))

    def _coverage(self, snapshot: Snapshot, ranges: np.ndarray) -> np.ndarray:
        in_range = ranges <= self.config.range_m
        if self.config.fov_deg >= 360.0:  # every bearing is in view: skip the angles
            return in_range
        d = snapshot.position - self.origin
        bearing = np.arctan2(d[:, 1], d[:, 0])
        return in_range & (np.abs(wrap_angle(bearing - self.facing_rad)) <= self.half_fov_rad + 1e-12)

    def walls(self, snapshot: Snapshot) -> Walls:
        """Static occluder walls plus, if configured, this instant's vehicle boxes."""
        if not self.config.vehicles_occlude:
            return self.static_walls
        return Walls.concat(self.static_walls,
                            vehicle_walls(snapshot, self.config.occluding_vehicle_min_height_m))

    def visible_fraction(self, snapshot: Snapshot) -> np.ndarray:
        """(N,) fraction of each road user's sample points in line of sight, 0 outside coverage."""
        return self._visible_fraction(snapshot, self.ranges(snapshot), snapshot.corners())

    def _visible_fraction(self, snapshot: Snapshot, ranges: np.ndarray, corners: np.ndarray) -> np.ndarray:
        """:meth:`visible_fraction` given the snapshot's ranges and (N, 4, 2) box corners."""
        frac = np.zeros(len(snapshot))
        rows = np.flatnonzero(self._coverage(snapshot, ranges))
        if len(rows) == 0:
            return frac
        walls = self._static_sight
        if self.config.vehicles_occlude:  # the vehicle_walls() of this instant
            boxes = np.flatnonzero((snapshot.classes == ObjectClass.VEHICLE)
                                   & (snapshot.height >= self.config.occluding_vehicle_min_height_m))
            walls = SightWalls.concat(walls, SightWalls.of_boxes(corners[boxes], snapshot.height[boxes], boxes,
                                                                 self.origin))
        k = N_SAMPLE_POINTS
        if len(walls) == 0:
            frac[rows] = 1.0
            return frac
        # wall owners are Snapshot rows, and so are the rays' owners: a target's own
        # walls never block its sight lines
        blocked = blocked_sight_lines(self.origin, self.config.mount_height_m,
                                      sample_points(snapshot, corners)[rows].reshape(-1, 2),
                                      np.repeat(TARGET_POINT_HEIGHT_FRAC * snapshot.height[rows], k),
                                      np.repeat(rows, k), walls)
        frac[rows] = 1.0 - blocked.reshape(-1, k).sum(axis=1) / k
        return frac

    def visible(self, snapshot: Snapshot) -> np.ndarray:
        """(N,) bool: the detector could report this road user (covered and enough in sight)."""
        return self.visible_fraction(snapshot) >= max(self.config.min_visible_fraction, 1e-9)

    def detection_probability(self, snapshot: Snapshot, visible_frac: np.ndarray | None = None) -> np.ndarray:
        """(N,) probability that each road user is detected in one scan."""
        ranges = self.ranges(snapshot)
        frac = (self._visible_fraction(snapshot, ranges, snapshot.corners()) if visible_frac is None
                else visible_frac)
        return self._detection_probability(snapshot, ranges, frac)

    def _detection_probability(self, snapshot: Snapshot, ranges: np.ndarray, frac: np.ndarray) -> np.ndarray:
        c = self.config
        logistic = 1.0 / (1.0 + np.exp((ranges - c.detect_half_range_m) / c.detect_falloff_m))
        factor = self._class_factor[snapshot.classes]
        p = c.detect_prob_max * factor * frac * logistic
        return np.where(frac >= max(c.min_visible_fraction, 1e-9), p, 0.0)

    # ------------------------------------------------------------------ one scan
    def sense(self, snapshot: Snapshot, rng: np.random.Generator) -> Detections:
        """The detector's output for one scan of ``snapshot``; all randomness from ``rng``."""
        c = self.config
        n = len(snapshot)
        ranges = self.ranges(snapshot)  # once per scan: coverage, detection and noise all use them
        p = self._detection_probability(snapshot, ranges,
                                        self._visible_fraction(snapshot, ranges, snapshot.corners()))
        # draw for every row, detected or not, so one target's fate does not shift the
        # random stream of the others (common random numbers across configs)
        u_detect = rng.random(n)
        noise_pos = rng.standard_normal((n, 2))
        noise_head = rng.standard_normal(n)
        u_flip = rng.random(n)
        noise_vel = rng.standard_normal((n, 2))
        noise_size = rng.standard_normal((n, 3))
        noise_score = rng.standard_normal(n)
        u_confuse = rng.random(n)
        confuse_pick = rng.integers(0, 2, size=n)

        rows = np.flatnonzero(u_detect < p)
        # then the false alarms and the output shuffle: drawn here, before the noise is
        # applied (which draws nothing), so the stream is the same as drawing them after
        false = self._false_alarms(snapshot.time_s, rng)
        order = rng.permutation(len(rows) + (0 if false is None else len(false)))
        if false is None:  # nothing to join: compute the detections in their shuffled order directly
            rows = rows[order]
        d = len(rows)
        grow = 1.0 + c.noise_growth_per_100m * ranges[rows] / 100.0
        heading = snapshot.heading[rows]
        # the box's along and across unit vectors, (cos, sin) of heading and heading + pi/2,
        # one trig call each for both angles
        angles = np.empty((2, d))
        angles[0] = heading
        np.add(heading, np.pi / 2, out=angles[1])
        cos, sin = np.cos(angles), np.sin(angles)  # (2, D): along, across
        noise_long = noise_pos[rows, 0] * c.position_sigma_long_m
        noise_lat = noise_pos[rows, 1] * c.position_sigma_lat_m
        position = np.empty((d, 2))
        position[:, 0] = (noise_long * cos[0] + noise_lat * cos[1]) * grow
        position[:, 1] = (noise_long * sin[0] + noise_lat * sin[1]) * grow
        position += snapshot.position[rows]
        det_heading = heading + noise_head[rows] * c.heading_sigma_rad * grow
        det_heading = wrap_angle(det_heading + np.where(u_flip[rows] < c.heading_flip_prob, np.pi, 0.0))
        size = np.empty((d, 3))
        size[:, 0], size[:, 1], size[:, 2] = snapshot.length[rows], snapshot.width[rows], snapshot.height[rows]
        size = np.maximum(size * (1.0 + noise_size[rows] * c.size_sigma_frac * grow[:, None]), MIN_SIZE_M)
        score = np.minimum(np.maximum(p[rows] + noise_score[rows] * c.score_sigma, MIN_SCORE), 1.0)
        classes = self._confuse(snapshot.classes[rows], u_confuse[rows] < c.class_confusion_prob,
                                confuse_pick[rows])
        true = Detections(
            time_s=float(snapshot.time_s),
            position=position,
            heading=det_heading,
            velocity=snapshot.velocity[rows] + noise_vel[rows] * c.velocity_sigma_mps,
            length=size[:, 0], width=size[:, 1], height=size[:, 2],
            classes=classes, score=score, truth_id=snapshot.ids[rows].astype(np.int64),
        )
        return true if false is None else self._shuffle(self._concat(true, false), order)

    @staticmethod
    def _confuse(classes: np.ndarray, confused: np.ndarray, pick: np.ndarray) -> np.ndarray:
        """Replace confused classes by one of the two other detected classes."""
        out = classes.astype(np.int8)  # a copy
        if not confused.any():
            return out
        for i in np.flatnonzero(confused):
            others = DETECTED_CLASSES[DETECTED_CLASSES != out[i]]
            out[i] = others[pick[i] % len(others)]
        return out

    def _false_alarms(self, time_s: float, rng: np.random.Generator) -> Detections | None:
        """Poisson-many phantom boxes, uniform over the covered sector's area; None when
        there are none (most scans: nothing to build or join)."""
        c = self.config
        k = int(rng.poisson(c.false_alarms_per_scan))
        if k == 0:
            return None
        r = c.range_m * np.sqrt(rng.random(k))  # sqrt: uniform per unit area, not per metre
        half = np.pi if c.fov_deg >= 360.0 else self.half_fov_rad
        bearing = self.facing_rad + (rng.random(k) * 2.0 - 1.0) * half
        kind = rng.choice(len(DETECTED_CLASSES), size=k, p=FALSE_ALARM_CLASS_WEIGHTS)
        size = TYPICAL_SIZE_M[kind] * (1.0 + 0.1 * rng.standard_normal((k, 3)))
        return Detections(
            time_s=float(time_s),
            position=self.origin + r[:, None] * unit(bearing),
            heading=wrap_angle(rng.random(k) * 2.0 * np.pi),
            velocity=rng.standard_normal((k, 2)) * FALSE_ALARM_SPEED_SIGMA_MPS,
            length=np.maximum(size[:, 0], MIN_SIZE_M), width=np.maximum(size[:, 1], MIN_SIZE_M),
            height=np.maximum(size[:, 2], MIN_SIZE_M), classes=DETECTED_CLASSES[kind],
            score=np.clip(rng.random(k) * c.false_alarm_score_max, MIN_SCORE, 1.0),
            truth_id=np.full(k, -1, dtype=np.int64),
        )

    @staticmethod
    def _concat(a: Detections, b: Detections) -> Detections:
        return Detections(a.time_s, *(np.concatenate([getattr(a, f), getattr(b, f)]) for f in
                                      ("position", "heading", "velocity", "length", "width",
                                       "height", "classes", "score", "truth_id")))

    @staticmethod
    def _shuffle(d: Detections, order: np.ndarray) -> Detections:
        return Detections(d.time_s, *(getattr(d, f)[order] for f in
                                      ("position", "heading", "velocity", "length", "width",
                                       "height", "classes", "score", "truth_id")))
