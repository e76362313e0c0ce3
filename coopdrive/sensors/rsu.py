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
_FALSE_ALARM_CDF = FALSE_ALARM_CLASS_WEIGHTS.cumsum()
_FALSE_ALARM_CDF /= _FALSE_ALARM_CDF[-1]  # as Generator.choice normalises it
TYPICAL_SIZE_M = np.array([[4.5, 1.9, 1.6], [0.6, 0.6, 1.7], [1.8, 0.6, 1.7]])
FALSE_ALARM_SPEED_SIGMA_MPS = 1.0  # clutter is mostly static; its velocity noise [m/s]
MIN_SIZE_M = 0.1  # no reported box dimension is smaller than this [m]
MIN_SCORE = 0.01  # scores are clipped to [MIN_SCORE, 1] [-]

# One scan's per-row draws lie in one buffer of _DRAWS_PER_ROW * N doubles, in stream
# order: u_detect (N) | noise_pos (N, 2), noise_head (N) | u_flip (N) | noise_vel (N, 2),
# noise_size (N, 3), noise_score (N) | u_confuse (N). _draw_index(N) says where each of a
# row's draws lies; its rows (named below) are the draws the noise model applies.
_DRAWS_PER_ROW = 12
# The rows are ordered so that the noise grown with range (size, position, heading) and
# the noise added to the truth (position, heading, velocity, score) are each one slice,
# laid out like the truth's rows (_T_*) they apply to.
_D_SIZE, _D_POS, _D_HEADING, _D_VEL, _D_SCORE, _D_FLIP = 0, 3, 5, 6, 8, 9  # (_D_POS: along, across)
# (block start in units of N, stride in the block, offset in the stride) of each row's draw
_DRAW_PLACES = ((7, 3, 0), (7, 3, 1), (7, 3, 2),  # noise_size: length, width, height
                (1, 2, 0), (1, 2, 1),  # noise_pos: along, across
                (3, 1, 0),  # noise_head
                (5, 2, 0), (5, 2, 1),  # noise_vel: east, north
                (10, 1, 0),  # noise_score
                (4, 1, 0),  # u_flip
                (11, 1, 0))  # u_confuse
# rows of the detected truth: length, width, height, position (2), heading, velocity (2),
# detection probability (the score's mean), range
_T_SIZE, _T_POS, _T_HEADING, _T_VEL, _T_SCORE, _T_RANGE = 0, 3, 5, 6, 8, 9
# _CONFUSED_AS[class, pick]: what a confused detection of ``class`` reports, one of the
# detected classes other than its own by ``pick`` (0 or 1); classes a detector does not
# report (animal, unknown) pick among all three, so pick 0 or 1 gives the first or second
_CONFUSED_AS = np.array([[c for c in DETECTED_CLASSES if c != k][:2] for k in range(len(ObjectClass))],
                        dtype=np.int8)
_draw_index_cache: dict[int, np.ndarray] = {}


def _draw_index(n: int) -> np.ndarray:
    """(11, n) int64: where each row's draws lie in a scan's buffer of n rows (cached per n)."""
    index = _draw_index_cache.get(n)
    if index is None:
        r = np.arange(n)
        index = np.array([block * n + stride * r + offset for block, stride, offset in _DRAW_PLACES],
                         dtype=np.int64).reshape(len(_DRAW_PLACES), n)
        _draw_index_cache[n] = index
    return index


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
        # (11, 1): each row of _draw_index's draws times this is the noise in its units
        # (position [m], heading [rad], size [-], velocity [m/s], score [-]; uniforms [-])
        self._draw_scale = np.array([config.size_sigma_frac] * 3
                                    + [config.position_sigma_long_m, config.position_sigma_lat_m,
                                       config.heading_sigma_rad, config.velocity_sigma_mps,
                                       config.velocity_sigma_mps, config.score_sigma, 1.0, 1.0])[:, None]
        self._uniform_thresholds = np.array([[config.heading_flip_prob], [config.class_confusion_prob]])  # (2, 1)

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
        n = len(snapshot)
        rows = np.flatnonzero(self._coverage(snapshot, ranges))
        if len(rows) == 0:
            return np.zeros(n)
        walls = self._static_sight
        if self.config.vehicles_occlude:  # the vehicle_walls() of this instant
            boxes = np.flatnonzero((snapshot.classes == ObjectClass.VEHICLE)
                                   & (snapshot.height >= self.config.occluding_vehicle_min_height_m))
            walls = SightWalls.concat(walls, SightWalls.of_boxes(corners.take(boxes, axis=0),
                                                                 snapshot.height.take(boxes), boxes, self.origin))
        k = N_SAMPLE_POINTS
        if len(walls) == 0:
            frac = np.zeros(n)
            frac[rows] = 1.0
            return frac
        points, height = sample_points(snapshot, corners), snapshot.height
        if len(rows) < n:  # (a 360-degree sensor often covers every row: nothing to gather)
            points, height = points.take(rows, axis=0), height.take(rows)
        # wall owners are Snapshot rows, and so are the rays' owners: a target's own
        # walls never block its sight lines
        blocked = blocked_sight_lines(self.origin, self.config.mount_height_m, points.reshape(-1, 2),
                                      np.repeat(TARGET_POINT_HEIGHT_FRAC * height, k), np.repeat(rows, k), walls)
        visible = 1.0 - blocked.reshape(-1, k).sum(axis=1) / k
        if len(rows) == n:
            return visible
        frac = np.zeros(n)
        frac[rows] = visible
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
        # random stream of the others (common random numbers across configs). The draws
        # go, in their stream order, into one buffer (see _draw_index): a Generator's doubles
        # and normals come one after another with nothing cached between calls, so one
        # call filling (n, 2) then (n,) equals one filling 3n (tests/sensors check it)
        draws = np.empty(_DRAWS_PER_ROW * n)
        rng.random(out=draws[:n])  # u_detect
        rng.standard_normal(out=draws[n:4 * n])  # noise_pos (n, 2), noise_head (n,)
        rng.random(out=draws[4 * n:5 * n])  # u_flip
        rng.standard_normal(out=draws[5 * n:11 * n])  # noise_vel (n, 2), noise_size (n, 3), noise_score (n,)
        rng.random(out=draws[11 * n:])  # u_confuse
        confuse_pick = rng.integers(0, 2, size=n)

        rows = np.flatnonzero(draws[:n] < p)
        # then the false alarms and the output shuffle: drawn here, before the noise is
        # applied (which draws nothing), so the stream is the same as drawing them after
        false = self._false_alarms(snapshot.time_s, rng)
        order = rng.permutation(len(rows) + (0 if false is None else len(false)))
        if false is None:  # nothing to join: compute the detections in their shuffled order directly
            rows = rows.take(order)
        d = len(rows)
        # The noise model in stacked form (each numpy call on tiny arrays costs more than
        # its arithmetic): the detected rows' truth in one (10, D) gather (rows _T_*),
        # their draws in one (11, D) gather (rows _D_*), each noise scaled by its sigma
        # in one multiply; every value is the same IEEE operation on the same operands as
        # the one-quantity-at-a-time model it replaced, so the output is bit for bit equal.
        # (Gathers use take, numpy's fast path along one axis, a few times faster than [].)
        truth = np.concatenate((snapshot.length[None], snapshot.width[None], snapshot.height[None],
                                snapshot.position.T, snapshot.heading[None], snapshot.velocity.T,
                                p[None], ranges[None])).take(rows, axis=1)  # (10, D), rows _T_*
        g = draws.take(_draw_index(n).take(rows, axis=1))  # (11, D) in _DRAW order
        g *= self._draw_scale
        heading = truth[_T_HEADING]
        # the box's along and across unit vectors, (cos, sin) of heading and heading + pi/2,
        # one trig call each for both angles
        angles = np.empty((2, d))
        angles[0] = heading
        np.add(heading, np.pi / 2, out=angles[1])
        trig = np.empty((2, 2, d))  # (cos, sin) x (along, across)
        np.cos(angles, out=trig[0])
        np.sin(angles, out=trig[1])
        # (east, north) offset = along noise * along unit + across noise * across unit,
        # written over the position noise, then grown with range with the heading and size noise
        terms = trig * g[_D_POS:_D_POS + 2]  # (2, 2, D)
        np.add(terms[:, 0], terms[:, 1], out=g[_D_POS:_D_POS + 2])
        g[_D_SIZE:_D_HEADING + 1] *= 1.0 + c.noise_growth_per_100m * truth[_T_RANGE] / 100.0
        # position, heading, velocity and score: truth + noise, in one add
        truth[_T_POS:_T_SCORE + 1] += g[_D_POS:_D_SCORE + 1]
        uniform_hits = g[_D_FLIP:] < self._uniform_thresholds  # (2, D): heading flipped, class confused
        det_heading = truth[_T_HEADING]
        det_heading += uniform_hits[0] * np.pi  # pi or 0
        det_heading += np.pi  # wrap_angle's (a + pi) % 2 pi - pi, spelt out to skip its checks
        det_heading %= 2.0 * np.pi
        det_heading -= np.pi
        size = truth[_T_SIZE:_T_SIZE + 3]  # (3, D) length, width, height: truth * (1 + noise)
        g[_D_SIZE:_D_SIZE + 3] += 1.0
        size *= g[_D_SIZE:_D_SIZE + 3]
        np.maximum(size, MIN_SIZE_M, out=size)
        score = truth[_T_SCORE]
        np.maximum(score, MIN_SCORE, out=score)
        np.minimum(score, 1.0, out=score)
        classes = snapshot.classes.take(rows)
        if uniform_hits[1].any():  # a confused class becomes one of the two other detected classes
            classes = np.where(uniform_hits[1], _CONFUSED_AS[classes, confuse_pick.take(rows)], classes)
        true = Detections(
            time_s=float(snapshot.time_s),
            position=truth[_T_POS:_T_POS + 2].T.copy(),  # (D, 2) C order, as every other (D, 2) array
            heading=det_heading,
            velocity=truth[_T_VEL:_T_VEL + 2].T.copy(),
            length=size[0], width=size[1], height=size[2],
            classes=classes.astype(np.int8, copy=False), score=score,
            truth_id=snapshot.ids.take(rows).astype(np.int64, copy=False),
        )
        return true if false is None else self._shuffle(self._concat(true, false), order)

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
        # Generator.choice(3, size=k, p=FALSE_ALARM_CLASS_WEIGHTS) is this search of k
        # uniforms in the weights' normalised CDF, after checks that cost more than the draw
        kind = _FALSE_ALARM_CDF.searchsorted(rng.random(k), side="right")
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
        return Detections(d.time_s, *(getattr(d, f).take(order, axis=0) for f in
                                      ("position", "heading", "velocity", "length", "width",
                                       "height", "classes", "score", "truth_id")))
