"""Settings of the RSU sensor, the tracker, the ego's front camera and its GNSS.

Frozen dataclasses read from the scenario TOML by :func:`coopdrive.config.from_dict`;
every field carries its unit, and ``__post_init__`` rejects values the code cannot use.
Angles in configs are in degrees where a person sets them by hand (mounting directions,
fields of view) and in radians where they are noise sigmas next to radian outputs.

Detector quality. The defaults of :class:`RsuSensorConfig` are the ``centerpoint``
preset: a roadside lidar with a CenterPoint-class detector. The paper (OmniV2X, Sec.
Experiments) reports its infrastructure detector as CenterPoint with vehicle AP 0.72 at
3D IoU 0.7 on DAIR-V2X. IoU 0.7 on a 4.5 x 1.8 m car allows only ~0.3 m of lateral and
~0.8 m of longitudinal offset, so the preset's AP comes from three parts, each a field
below: the detection probability over range (recall), the box noise (how many hits
clear IoU 0.7) and the false alarms with their scores (precision).
Measured on 8 seeded scenes of 30 cars (:func:`coopdrive.metrics.detection.measure_vehicle_ap`):
AP@0.7 = 0.72 (0.70..0.74 across seeds); AP@0.5 = 0.75; the same detection probabilities
with exact boxes give 0.79, so about 0.21 of the loss is recall (range fall-off, cars
hidden behind cars) and 0.07 is localisation. The detection probability of a fully visible
car is 0.96 out to 60 m, 0.88 at 80 m, 0.49 at 96 m. tests/metrics/test_detection.py keeps
the preset's AP within 0.72 +- 0.05.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from coopdrive.config import check

N_CLASSES = 5  # len(coopdrive.sim.truth.ObjectClass): vehicle, pedestrian, cyclist, animal, unknown
# TrackerConfig.kalman_backend: all tracks' filters as stacked arrays, or one filterpy
# KalmanFilter per track (the reference the batched filter is tested against)
KALMAN_BACKENDS = ("batched", "filterpy")


def _nonneg(name: str, value: float) -> None:
    check(value >= 0 and math.isfinite(value), name, value, "a finite number >= 0")


def _prob(name: str, value: float) -> None:
    check(0.0 <= value <= 1.0, name, value, "a probability in [0, 1]")


@dataclass(frozen=True)
class RsuSensorConfig:
    """One roadside sensor (lidar + detector); defaults are the ``centerpoint`` preset."""

    # --- mounting and coverage
    position_m: tuple[float, float] = (0.0, 0.0)  # sensor east, north in the world frame [m]
    mount_height_m: float = 6.0  # sensor height above ground [m]; sight lines start here
    facing_deg: float = 0.0  # centre of the field of view [deg], counter-clockwise from east
    fov_deg: float = 120.0  # horizontal field of view [deg], centred on facing_deg; 360 = all round
    range_m: float = 100.0  # nothing farther than this (sensor to box centre) is detected [m]
    scan_rate_hz: float = 10.0  # detector output rate [Hz]; the env calls sense() this often

    # --- detection probability: p(r) = detect_prob_max * class factor * visible fraction
    #     / (1 + exp((r - detect_half_range_m) / detect_falloff_m))
    detect_prob_max: float = 0.97  # probability of detecting a fully visible vehicle near the sensor
    detect_half_range_m: float = 96.0  # range where the probability has fallen to half [m]
    detect_falloff_m: float = 7.0  # width of the fall-off with range [m]; larger = gentler
    # per ObjectClass (vehicle, pedestrian, cyclist, animal, unknown): small targets return
    # fewer lidar points, so they are missed more often [multiplier, 0..1]
    class_detect_factor: tuple[float, float, float, float, float] = (1.0, 0.8, 0.85, 0.6, 0.5)
    # fraction of the target's 5 sample points (centre and 4 corners) that must be in line
    # of sight for a detection to be possible [0..1]; 0.2 = one point is enough
    min_visible_fraction: float = 0.2
    occluders_block: bool = True  # buildings and other Occluders cut sight lines
    vehicles_occlude: bool = True  # vehicle boxes cut sight lines too (3D test with their height)
    occluding_vehicle_min_height_m: float = 0.0  # only vehicles at least this tall occlude [m]

    # --- box noise, in the target's own frame (along / across its heading); sigmas grow
    #     linearly with range: sigma(r) = sigma * (1 + noise_growth_per_100m * r / 100 m)
    position_sigma_long_m: float = 0.12  # centre error along the target heading, 1 sigma [m]
    position_sigma_lat_m: float = 0.06  # centre error across the target heading, 1 sigma [m]
    noise_growth_per_100m: float = 1.0  # relative growth per 100 m of range of the position, heading and size sigmas [-]
    heading_sigma_rad: float = 0.025  # heading error, 1 sigma [rad]
    heading_flip_prob: float = 0.02  # probability the heading comes out reversed by pi [-]
    velocity_sigma_mps: float = 0.3  # error of each velocity component, 1 sigma [m/s]
    size_sigma_frac: float = 0.025  # relative error of length, width and height, 1 sigma [-]

    # --- confidence scores (used to rank detections for AP) and false alarms
    score_sigma: float = 0.08  # noise on a true detection's score around its p(r) [-]
    false_alarms_per_scan: float = 0.3  # mean number of false alarms per scan (Poisson) [1/scan]
    false_alarm_score_max: float = 0.6  # false-alarm scores are uniform in [0, this] [-]
    class_confusion_prob: float = 0.03  # probability a detection reports a wrong class [-]

    def __post_init__(self) -> None:
        check(len(self.position_m) == 2 and all(map(math.isfinite, self.position_m)),
              "position_m", self.position_m, "two finite numbers (east, north) [m]")
        _nonneg("mount_height_m", self.mount_height_m)
        check(math.isfinite(self.facing_deg), "facing_deg", self.facing_deg, "a finite angle [deg]")
        check(0.0 < self.fov_deg <= 360.0, "fov_deg", self.fov_deg, "in (0, 360] [deg]")
        check(self.range_m > 0, "range_m", self.range_m, "> 0 [m]")
        check(self.scan_rate_hz > 0, "scan_rate_hz", self.scan_rate_hz, "> 0 [Hz]")
        _prob("detect_prob_max", self.detect_prob_max)
        check(self.detect_half_range_m > 0, "detect_half_range_m", self.detect_half_range_m, "> 0 [m]")
        check(self.detect_falloff_m > 0, "detect_falloff_m", self.detect_falloff_m, "> 0 [m]")
        check(len(self.class_detect_factor) == N_CLASSES
              and all(0.0 <= f <= 1.0 for f in self.class_detect_factor),
              "class_detect_factor", self.class_detect_factor, f"{N_CLASSES} numbers in [0, 1]")
        _prob("min_visible_fraction", self.min_visible_fraction)
        _nonneg("occluding_vehicle_min_height_m", self.occluding_vehicle_min_height_m)
        for name in ("position_sigma_long_m", "position_sigma_lat_m", "noise_growth_per_100m",
                     "heading_sigma_rad", "velocity_sigma_mps", "size_sigma_frac",
                     "score_sigma", "false_alarms_per_scan"):
            _nonneg(name, getattr(self, name))
        check(self.size_sigma_frac < 0.3, "size_sigma_frac", self.size_sigma_frac,
              "< 0.3 (larger relative noise can make boxes vanish)")
        _prob("heading_flip_prob", self.heading_flip_prob)
        _prob("false_alarm_score_max", self.false_alarm_score_max)
        _prob("class_confusion_prob", self.class_confusion_prob)

    @classmethod
    def centerpoint(cls, **overrides) -> "RsuSensorConfig":
        """The CenterPoint-quality preset (vehicle AP ~0.72 at IoU 0.7); the defaults."""
        return cls(**overrides)

    @classmethod
    def perfect(cls, **overrides) -> "RsuSensorConfig":
        """An oracle: every target in coverage and line of sight, exact boxes, no false alarms."""
        exact = dict(detect_prob_max=1.0, detect_half_range_m=1e6, detect_falloff_m=1.0,
                     class_detect_factor=(1.0,) * N_CLASSES, position_sigma_long_m=0.0,
                     position_sigma_lat_m=0.0, heading_sigma_rad=0.0, heading_flip_prob=0.0,
                     velocity_sigma_mps=0.0, size_sigma_frac=0.0, score_sigma=0.0,
                     false_alarms_per_scan=0.0, class_confusion_prob=0.0)
        return cls(**{**exact, **overrides})

    def degraded(self, dropout: float = 0.3, position_error_m: float = 0.5) -> "RsuSensorConfig":
        """The paper's perception-degradation test: drop a fraction of objects, add box error.

        OmniV2X (Sec. Robustness) evaluates "a 30% object dropout and a 0.5 m detection
        error"; here the dropout scales the detection probability and the error becomes
        the 1-sigma centre noise along and across the heading.
        """
        check(0.0 <= dropout <= 1.0, "dropout", dropout, "in [0, 1]")
        _nonneg("position_error_m", position_error_m)
        return replace(self, detect_prob_max=self.detect_prob_max * (1.0 - dropout),
                       position_sigma_long_m=position_error_m, position_sigma_lat_m=position_error_m)


@dataclass(frozen=True)
class TrackerConfig:
    """The RSU's multi-object tracker: constant-velocity Kalman filters + Hungarian matching."""

    # --- filter noise; the measurement sigmas should match the sensor's (mid-range) noise
    measurement_position_sigma_m: float = 0.15  # detection centre noise, 1 sigma per axis [m]
    measurement_velocity_sigma_mps: float = 0.3  # detection velocity noise, 1 sigma per axis [m/s]
    use_detected_velocity: bool = True  # update with the detector's velocity as well as position
    process_accel_sigma_mps2: float = 3.0  # white-noise acceleration of the CV model, 1 sigma [m/s^2]
    init_velocity_sigma_mps: float = 3.0  # velocity uncertainty of a new track, 1 sigma [m/s]
    kalman_backend: str = "batched"  # "batched" (coopdrive.tracking.BatchedCvFilter) or "filterpy" (the reference)

    # --- association and track management
    gate_probability: float = 0.999  # chi-square gate: a true match falls inside with this probability
    confirm_hits: int = 3  # detections a tentative track needs to become confirmed [-]
    max_tentative_misses: int = 1  # a tentative track dies after more than this many misses in a row [-]
    coast_time_s: float = 2.0  # a confirmed track survives this long without detections [s]
    max_position_sigma_m: float = 6.0  # tracks whose position 1-sigma exceeds this are deleted [m]

    # --- smoothing of what the Kalman state does not carry
    heading_gain: float = 0.3  # weight of a new heading in the circular moving average [0..1]
    measurement_heading_sigma_rad: float = 0.035  # detector heading noise, 1 sigma [rad]
    heading_drift_rad_per_s: float = 0.2  # heading 1-sigma growth while a track coasts [rad/s]
    size_window: int = 20  # box size = mean of the last this-many detections [-]
    measurement_size_sigma_frac: float = 0.03  # detector size noise, relative 1 sigma [-]
    min_speed_for_heading_mps: float = 2.0  # above this speed the velocity resolves heading flips [m/s]

    def __post_init__(self) -> None:
        for name in ("measurement_position_sigma_m", "measurement_velocity_sigma_mps",
                     "process_accel_sigma_mps2", "init_velocity_sigma_mps", "coast_time_s",
                     "max_position_sigma_m", "measurement_heading_sigma_rad",
                     "heading_drift_rad_per_s", "measurement_size_sigma_frac",
                     "min_speed_for_heading_mps"):
            _nonneg(name, getattr(self, name))
        for name in ("measurement_position_sigma_m", "measurement_velocity_sigma_mps",
                     "process_accel_sigma_mps2", "max_position_sigma_m"):
            check(getattr(self, name) > 0, name, getattr(self, name), "> 0")
        check(0.5 < self.gate_probability < 1.0, "gate_probability", self.gate_probability,
              "in (0.5, 1)")
        check(self.confirm_hits >= 1, "confirm_hits", self.confirm_hits, ">= 1")
        check(self.max_tentative_misses >= 0, "max_tentative_misses", self.max_tentative_misses, ">= 0")
        check(0.0 < self.heading_gain <= 1.0, "heading_gain", self.heading_gain, "in (0, 1]")
        check(self.size_window >= 1, "size_window", self.size_window, ">= 1")
        check(self.kalman_backend in KALMAN_BACKENDS, "kalman_backend", self.kalman_backend,
              f"one of {list(KALMAN_BACKENDS)}" + ("; the per-track 'numpy' filter was replaced by"
                                                  " 'batched'" if self.kalman_backend == "numpy" else ""))


@dataclass(frozen=True)
class CameraConfig:
    """The ego's front pinhole camera, rendered by :class:`coopdrive.sensors.camera.FrontCamera`.

    The optical axis is horizontal (no pitch or roll), so each pixel column is a vertical
    plane through the camera; the renderer casts one ground-plane ray per column and is
    exact for upright boxes. ``horizon_row_frac`` moves the principal point instead of
    pitching the camera (a shift lens), which keeps that property.
    """

    height: int = 64  # image rows [px]
    width: int = 192  # image columns [px]
    fov_deg: float = 100.0  # horizontal field of view [deg]
    mount_height_m: float = 1.5  # optical centre above ground [m]
    forward_offset_m: float = 1.0  # optical centre ahead of the ego box centre [m]
    horizon_row_frac: float = 0.5  # horizon row as a fraction of the height from the top [-]
    max_depth_m: float = 150.0  # ground and boxes farther than this are drawn as haze [m]
    ground_resolution_m: float = 0.1  # cell size of the top-down ground texture [m]
    ground_supersample: int = 2  # ground samples per pixel along each axis (anti-aliasing) [-]
    min_visible_pixels: int = 4  # a road user with at least this many pixels counts as visible [px]

    def __post_init__(self) -> None:
        check(8 <= self.height <= 1024, "height", self.height, "in [8, 1024] [px]")
        check(8 <= self.width <= 2048, "width", self.width, "in [8, 2048] [px]")
        check(10.0 <= self.fov_deg <= 170.0, "fov_deg", self.fov_deg, "in [10, 170] [deg]")
        check(self.mount_height_m > 0, "mount_height_m", self.mount_height_m, "> 0 [m]")
        check(math.isfinite(self.forward_offset_m), "forward_offset_m", self.forward_offset_m,
              "a finite number [m]")
        check(0.0 < self.horizon_row_frac < 1.0, "horizon_row_frac", self.horizon_row_frac, "in (0, 1)")
        check(self.max_depth_m > 1.0, "max_depth_m", self.max_depth_m, "> 1 [m]")
        check(0.01 <= self.ground_resolution_m <= 1.0, "ground_resolution_m",
              self.ground_resolution_m, "in [0.01, 1] [m]")
        check(self.ground_supersample in (1, 2), "ground_supersample", self.ground_supersample,
              "1 or 2 (the renderer tabulates every combination of a pixel's sample labels)")
        check(self.min_visible_pixels >= 1, "min_visible_pixels", self.min_visible_pixels, ">= 1 [px]")


# The paper's localisation robustness sweep (OmniV2X Fig. "Robustness to ego localization
# error"): (position sigma [m], heading sigma [rad]) injected on the ego pose.
PAPER_LOCALISATION_LEVELS: tuple[tuple[float, float], ...] = (
    (0.1, 0.01), (0.2, 0.02), (0.5, 0.05), (1.0, 0.1), (2.0, 0.2), (5.0, 0.5),
)


@dataclass(frozen=True)
class GnssConfig:
    """The ego's pose fix: truth + bias + random walk + white noise, per axis.

    Error model of one fix, for the east and north axes alike and for heading:
    ``error = bias + walk + white``; ``bias`` = the fixed bias + a draw with
    ``*_bias_sigma`` made at reset; ``walk`` is a random walk (``random_walk_time_constant_s``
    = 0) or a mean-reverting Gauss-Markov process (> 0, steady 1-sigma
    ``rw * sqrt(tau / 2)``); ``white`` is drawn anew for each fix. Defaults: RTK/INS grade.
    """

    position_sigma_m: float = 0.05  # white position noise per axis, 1 sigma [m]
    heading_sigma_rad: float = 0.005  # white heading noise, 1 sigma [rad]
    position_bias_m: tuple[float, float] = (0.0, 0.0)  # fixed east, north bias [m]
    heading_bias_rad: float = 0.0  # fixed heading bias [rad]
    position_bias_sigma_m: float = 0.0  # per-episode random bias per axis, drawn at reset, 1 sigma [m]
    heading_bias_sigma_rad: float = 0.0  # per-episode random heading bias, 1 sigma [rad]
    position_random_walk_m_per_sqrt_s: float = 0.0  # random-walk density per axis [m/sqrt(s)]
    heading_random_walk_rad_per_sqrt_s: float = 0.0  # heading random-walk density [rad/sqrt(s)]
    random_walk_time_constant_s: float = 0.0  # 0 = pure random walk; > 0 = Gauss-Markov [s]

    def __post_init__(self) -> None:
        for name in ("position_sigma_m", "heading_sigma_rad", "position_bias_sigma_m",
                     "heading_bias_sigma_rad", "position_random_walk_m_per_sqrt_s",
                     "heading_random_walk_rad_per_sqrt_s", "random_walk_time_constant_s"):
            _nonneg(name, getattr(self, name))
        check(len(self.position_bias_m) == 2 and all(map(math.isfinite, self.position_bias_m)),
              "position_bias_m", self.position_bias_m, "two finite numbers (east, north) [m]")
        check(math.isfinite(self.heading_bias_rad), "heading_bias_rad", self.heading_bias_rad,
              "a finite angle [rad]")

    @classmethod
    def exact(cls) -> "GnssConfig":
        """No error at all: fixes equal the true pose."""
        return cls(position_sigma_m=0.0, heading_sigma_rad=0.0)

    @classmethod
    def paper_level(cls, level: int) -> "GnssConfig":
        """White noise at level 0..5 of the paper's sweep: 0.1 m/0.01 rad .. 5 m/0.5 rad."""
        check(0 <= level < len(PAPER_LOCALISATION_LEVELS), "level", level,
              f"an index 0..{len(PAPER_LOCALISATION_LEVELS) - 1} into PAPER_LOCALISATION_LEVELS")
        pos, head = PAPER_LOCALISATION_LEVELS[level]
        return cls(position_sigma_m=pos, heading_sigma_rad=head)
