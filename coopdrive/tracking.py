"""The RSU's multi-object tracker: one Kalman filter per track, Hungarian matching.

Motion model: constant velocity, state ``[x, y, vx, vy]`` (world frame, m and m/s),
white-noise acceleration. We chose the linear CV filter over filterpy's UKF with a
constant-turn-rate model because (1) at the detector's 10 Hz a turning car (10 m/s,
0.3 rad/s) departs from a straight line by ~1.5 cm per scan, far inside the process
noise; (2) pedestrians and stopped cars make CTRV's heading-from-velocity ill-posed;
(3) the linear filter is exact and cheap: with ~20 tracks it keeps the whole tracker
near a millisecond per scan, where a UKF's sigma points in Python cost ~10x that.
The measurement is the detection's position and (by default) its velocity, which
CenterPoint-class detectors regress directly.

Per scan (:meth:`Tracker.step`): predict every track to the scan time; gate detections
by the squared Mahalanobis distance of the innovation against the chi-square quantile;
assign with scipy's ``linear_sum_assignment`` on those distances; update matched
tracks; start a tentative track for each unmatched detection; confirm a tentative track
after ``confirm_hits`` detections; delete tentative tracks after more than
``max_tentative_misses`` consecutive misses and confirmed ones after ``coast_time_s``
without a detection. Heading (a circular moving average that undoes 180-degree flips),
box size (mean of the last detections) and class (majority vote) are smoothed beside
the filter; each carries a 1-sigma that goes into the SDSM confidences.

The filter is :class:`CvKalmanFilter`, filterpy's ``KalmanFilter`` predict/update
equations (Joseph-form covariance update) written out in the same numpy operations, so
its estimates equal filterpy's bit for bit (tested); ``TrackerConfig.kalman_backend =
"filterpy"`` runs filterpy's own class instead, as the reference. Importing filterpy
costs about a second (it imports ``scipy.stats``), most of a fresh env's first reset.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.special import gammaincinv

from coopdrive.sensors.config import N_CLASSES, TrackerConfig
from coopdrive.sensors.rsu import Detections

NO_MATCH_COST = 1e9  # assignment cost of a pair outside the gate [-]
MIN_SPEED_FOR_DIRECTION_MPS = 0.1  # below this the speed sigma uses the mean velocity variance [m/s]


def _wrap(angle: float) -> float:
    """A scalar angle wrapped to [-pi, pi) [rad] (plain floats: this runs per track per scan)."""
    return (angle + math.pi) % math.tau - math.pi


class CvKalmanFilter:
    """A linear Kalman filter with filterpy's ``KalmanFilter`` interface as the tracker
    uses it (``x``, ``P``, ``H``, ``R``; ``predict(F=, Q=)``, ``update(z)``), and its
    arithmetic: the same products in the same order, so the same floats."""

    def __init__(self, dim_x: int, dim_z: int):
        self.dim_z = dim_z
        self.x = np.zeros((dim_x, 1))
        self.P = np.eye(dim_x)
        self.H = np.zeros((dim_z, dim_x))
        self.R = np.eye(dim_z)
        self._I = np.eye(dim_x)

    def predict(self, F: np.ndarray, Q: np.ndarray) -> None:
        self.x = np.dot(F, self.x)
        self.P = np.dot(np.dot(F, self.P), F.T) + Q

    def update(self, z: np.ndarray) -> None:
        H, R = self.H, self.R
        y = np.asarray(z, dtype=float).reshape(self.dim_z, 1) - np.dot(H, self.x)
        PHT = np.dot(self.P, H.T)
        S = np.dot(H, PHT) + R
        K = np.dot(PHT, np.linalg.inv(S))
        self.x = self.x + np.dot(K, y)
        I_KH = self._I - np.dot(K, H)
        # Joseph form: stays symmetric positive definite for any gain
        self.P = np.dot(np.dot(I_KH, self.P), I_KH.T) + np.dot(np.dot(K, R), K.T)


def kalman_filter(backend: str, dim_x: int, dim_z: int):
    """A new filter of the configured backend ("numpy": :class:`CvKalmanFilter`; "filterpy")."""
    if backend == "filterpy":
        from filterpy.kalman import KalmanFilter  # the reference; imported only when chosen

        return KalmanFilter(dim_x=dim_x, dim_z=dim_z)
    return CvKalmanFilter(dim_x, dim_z)


class TrackStatus(enum.IntEnum):
    TENTATIVE = 0  # seen, not yet confirmed; never reported
    CONFIRMED = 1  # reported
    DELETED = 2  # gone; kept only in the tracker's last_deleted list


@dataclass(frozen=True)
class TrackSet:
    """The tracker's estimate at ``time_s``; all arrays have length T (row = track), by id."""

    time_s: float  # [s]
    ids: np.ndarray  # (T,) int64, unique within an episode, never reused
    status: np.ndarray  # (T,) int8, values of TrackStatus
    classes: np.ndarray  # (T,) int8, ObjectClass by majority vote over the track's detections
    position: np.ndarray  # (T, 2) float64 east/north [m]
    velocity: np.ndarray  # (T, 2) float64 east/north [m/s]
    heading: np.ndarray  # (T,) float64 [rad] counter-clockwise from east
    length: np.ndarray  # (T,) float64 [m]
    width: np.ndarray  # (T,) float64 [m]
    height: np.ndarray  # (T,) float64 [m]
    position_cov: np.ndarray  # (T, 2, 2) float64 [m^2]
    velocity_cov: np.ndarray  # (T, 2, 2) float64 [m^2/s^2]
    position_sigma: np.ndarray  # (T, 2) float64 1-sigma east, north [m]
    speed_sigma: np.ndarray  # (T,) float64 1-sigma of the speed [m/s]
    heading_sigma: np.ndarray  # (T,) float64 1-sigma of the heading [rad]
    size_sigma: np.ndarray  # (T, 3) float64 1-sigma of length, width, height [m]
    hits: np.ndarray  # (T,) int64 detections associated so far
    age_s: np.ndarray  # (T,) float64 time since the track was born [s]
    time_since_update_s: np.ndarray  # (T,) float64 time since its last detection [s]
    truth_id: np.ndarray  # (T,) int64 truth id of the last associated detection (privileged)

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    @property
    def speed(self) -> np.ndarray:
        """(T,) float64 [m/s]."""
        return np.hypot(self.velocity[:, 0], self.velocity[:, 1])


class _Track:
    """One track: its Kalman filter and the smoothed quantities beside it."""

    def __init__(self, track_id: int, kf: CvKalmanFilter, time_s: float, heading: float,
                 heading_var: float, size: np.ndarray, cls: int, truth_id: int, window: int):
        self.id = track_id
        self.kf = kf
        self.status = TrackStatus.TENTATIVE
        self.born_s = self.last_update_s = time_s
        self.hits, self.misses = 1, 0
        self.heading, self.heading_var = heading, heading_var
        self.sizes = np.zeros((window, 3))  # ring buffer of the last detections' sizes [m]
        self.sizes[0] = size
        self.n_sizes = 1
        self.class_votes = np.zeros(N_CLASSES, dtype=np.int64)
        self.class_votes[cls] += 1
        self.truth_id = truth_id


class Tracker:
    """Multi-object tracker for one RSU; feed it every scan in time order."""

    def __init__(self, config: TrackerConfig | None = None, first_id: int = 1):
        self.config = config or TrackerConfig()
        self.first_id = first_id
        self.dim_z = 4 if self.config.use_detected_velocity else 2
        self.H = np.eye(4)[: self.dim_z]  # (m, 4) measurement matrix
        var_p = self.config.measurement_position_sigma_m ** 2
        var_v = self.config.measurement_velocity_sigma_mps ** 2
        self.R = np.diag([var_p, var_p, var_v, var_v][: self.dim_z])  # (m, m)
        # squared Mahalanobis gate: the chi-square quantile, 2 gammaincinv(k/2, p) (= scipy.stats.chi2.ppf)
        self.gate = float(2.0 * gammaincinv(self.dim_z / 2, self.config.gate_probability))
        self._fq_cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.reset()

    def reset(self) -> None:
        """Forget every track; ids start again at ``first_id``."""
        self.tracks: list[_Track] = []
        self.last_deleted: list[int] = []  # ids deleted by the last step
        self.time_s: float | None = None
        self.next_id = self.first_id

    # ------------------------------------------------------------------ model matrices
    def _fq(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(4, 4) transition and process noise of the CV model over ``dt`` [s]."""
        key = round(dt, 9)
        if key not in self._fq_cache:
            f = np.eye(4)
            f[0, 2] = f[1, 3] = dt
            q1 = np.array([[dt ** 4 / 4, dt ** 3 / 2], [dt ** 3 / 2, dt ** 2]])
            q = np.zeros((4, 4))
            q[np.ix_([0, 2], [0, 2])] = q1
            q[np.ix_([1, 3], [1, 3])] = q1
            q *= self.config.process_accel_sigma_mps2 ** 2
            if len(self._fq_cache) > 64:  # irregular scan times: do not grow without bound
                self._fq_cache.clear()
            self._fq_cache[key] = (f, q)
        return self._fq_cache[key]

    # ------------------------------------------------------------------ one scan
    def step(self, detections: Detections) -> TrackSet:
        """Advance to ``detections.time_s``, absorb the scan, return the confirmed tracks."""
        t = float(detections.time_s)
        if self.time_s is not None and t < self.time_s - 1e-9:
            raise ValueError(f"scan time {t} s is before the tracker's time {self.time_s} s")
        dt = 0.0 if self.time_s is None else t - self.time_s
        self.time_s = t
        if dt > 0:
            f, q = self._fq(dt)
            for trk in self.tracks:
                trk.kf.predict(F=f, Q=q)
                trk.heading_var += (self.config.heading_drift_rad_per_s * dt) ** 2
        z = self._measurements(detections)  # (D, m)
        pairs = self._associate(z)
        matched_t = {i for i, _ in pairs}
        matched_d = {j for _, j in pairs}
        for i, j in pairs:
            self._update(self.tracks[i], detections, j, z[j], t)
        for i, trk in enumerate(self.tracks):
            if i not in matched_t:
                trk.misses += 1
        self._manage(t)
        for j in range(len(detections)):
            if j not in matched_d:
                self.tracks.append(self._birth(detections, j, z[j], t))
        return self.track_set()

    def _measurements(self, d: Detections) -> np.ndarray:
        if self.config.use_detected_velocity:
            return np.concatenate([d.position, d.velocity], axis=1)
        return d.position.copy()

    def _associate(self, z: np.ndarray) -> list[tuple[int, int]]:
        """Gated Hungarian assignment of detections to tracks: [(track row, detection row)]."""
        if not self.tracks or len(z) == 0:
            return []
        x = np.stack([trk.kf.x[:, 0] for trk in self.tracks])  # (T, 4)
        p = np.stack([trk.kf.P for trk in self.tracks])  # (T, 4, 4)
        s = self.H @ p @ self.H.T + self.R  # (T, m, m)
        innov = z[None, :, :] - (x @ self.H.T)[:, None, :]  # (T, D, m)
        d2 = np.einsum("tdm,tdm->td", innov, np.linalg.solve(s[:, None], innov[..., None])[..., 0])
        cost = np.where(d2 <= self.gate, d2, NO_MATCH_COST)
        rows, cols = linear_sum_assignment(cost)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if cost[r, c] < NO_MATCH_COST]

    def _update(self, trk: _Track, d: Detections, j: int, z: np.ndarray, t: float) -> None:
        c = self.config
        trk.kf.update(z)
        trk.hits += 1
        trk.misses = 0
        trk.last_update_s = t
        # heading: undo a 180-degree flip relative to the track, then a circular average
        h = float(d.heading[j])
        if abs(_wrap(h - trk.heading)) > np.pi / 2:
            h += np.pi
        g = c.heading_gain
        trk.heading = _wrap(trk.heading + g * _wrap(h - trk.heading))
        trk.heading_var = (1 - g) ** 2 * trk.heading_var + g ** 2 * c.measurement_heading_sigma_rad ** 2
        trk.heading = self._heading_along_motion(trk.heading, trk.kf.x[2:, 0])
        trk.sizes[trk.n_sizes % len(trk.sizes)] = (d.length[j], d.width[j], d.height[j])
        trk.n_sizes += 1
        trk.class_votes[int(d.classes[j])] += 1
        trk.truth_id = int(d.truth_id[j])
        if trk.status == TrackStatus.TENTATIVE and trk.hits >= c.confirm_hits:
            trk.status = TrackStatus.CONFIRMED

    def _heading_along_motion(self, heading: float, velocity: np.ndarray) -> float:
        """Flip ``heading`` by pi if a clearly moving target's velocity points the other way."""
        vx, vy = float(velocity[0]), float(velocity[1])
        if math.hypot(vx, vy) >= self.config.min_speed_for_heading_mps:
            if abs(_wrap(heading - math.atan2(vy, vx))) > math.pi / 2:
                return _wrap(heading + math.pi)
        return heading

    def _manage(self, t: float) -> None:
        """Delete tracks that missed too often, coasted too long or grew too uncertain."""
        c = self.config
        keep, self.last_deleted = [], []
        for trk in self.tracks:
            p = trk.kf.P
            too_vague = max(p[0, 0], p[1, 1]) > c.max_position_sigma_m ** 2
            if trk.status == TrackStatus.TENTATIVE:
                dead = trk.misses > c.max_tentative_misses or too_vague
            else:
                dead = t - trk.last_update_s > c.coast_time_s + 1e-9 or too_vague
            if dead:
                trk.status = TrackStatus.DELETED
                self.last_deleted.append(trk.id)
            else:
                keep.append(trk)
        self.tracks = keep

    def _birth(self, d: Detections, j: int, z: np.ndarray, t: float) -> _Track:
        c = self.config
        kf = kalman_filter(c.kalman_backend, 4, self.dim_z)
        kf.x = np.zeros((4, 1))
        kf.x[:2, 0] = d.position[j]
        kf.x[2:, 0] = d.velocity[j] if c.use_detected_velocity else 0.0
        var_v = (c.init_velocity_sigma_mps ** 2 if c.use_detected_velocity
                 else max(c.init_velocity_sigma_mps, 10.0) ** 2)  # no velocity seen: up to ~20 m/s at 2 sigma
        kf.P = np.diag([c.measurement_position_sigma_m ** 2] * 2 + [var_v] * 2)
        kf.H, kf.R = self.H, self.R
        track = _Track(self.next_id, kf, t, 0.0, c.measurement_heading_sigma_rad ** 2,
                       np.array([d.length[j], d.width[j], d.height[j]]), int(d.classes[j]),
                       int(d.truth_id[j]), c.size_window)
        track.heading = self._heading_along_motion(float(d.heading[j]), kf.x[2:, 0])
        self.next_id += 1
        if c.confirm_hits <= 1:
            track.status = TrackStatus.CONFIRMED
        return track

    # ------------------------------------------------------------------ output
    def track_set(self, include_tentative: bool = False) -> TrackSet:
        """The current tracks (confirmed only unless asked), sorted by id."""
        chosen = sorted((trk for trk in self.tracks
                         if include_tentative or trk.status == TrackStatus.CONFIRMED),
                        key=lambda trk: trk.id)
        t = 0.0 if self.time_s is None else self.time_s
        n = len(chosen)
        x = np.array([trk.kf.x[:, 0] for trk in chosen]).reshape(n, 4)
        p = np.array([trk.kf.P for trk in chosen]).reshape(n, 4, 4)
        n_sizes = np.array([min(trk.n_sizes, len(trk.sizes)) for trk in chosen], dtype=np.int64)
        size = np.array([trk.sizes[:k].mean(axis=0) for trk, k in zip(chosen, n_sizes)]).reshape(n, 3)
        vel, pv = x[:, 2:], p[:, 2:, 2:]
        speed = np.hypot(vel[:, 0], vel[:, 1])
        u = vel / np.maximum(speed, MIN_SPEED_FOR_DIRECTION_MPS)[:, None]
        along = np.einsum("ti,tij,tj->t", u, pv, u)
        speed_var = np.where(speed > MIN_SPEED_FOR_DIRECTION_MPS, along, np.trace(pv, axis1=1, axis2=2) / 2)
        size_sigma = (self.config.measurement_size_sigma_frac * size / np.sqrt(np.maximum(n_sizes, 1))[:, None])
        return TrackSet(
            time_s=t,
            ids=np.array([trk.id for trk in chosen], dtype=np.int64),
            status=np.array([trk.status for trk in chosen], dtype=np.int8),
            classes=np.array([int(np.argmax(trk.class_votes)) for trk in chosen], dtype=np.int8),
            position=x[:, :2].copy(), velocity=vel.copy(),
            heading=np.array([trk.heading for trk in chosen], dtype=np.float64),
            length=size[:, 0].copy(), width=size[:, 1].copy(), height=size[:, 2].copy(),
            position_cov=p[:, :2, :2].copy(), velocity_cov=pv.copy(),
            position_sigma=np.sqrt(np.stack([p[:, 0, 0], p[:, 1, 1]], axis=1)),
            speed_sigma=np.sqrt(np.maximum(speed_var, 0.0)),
            heading_sigma=np.sqrt(np.array([trk.heading_var for trk in chosen], dtype=np.float64)),
            size_sigma=size_sigma,
            hits=np.array([trk.hits for trk in chosen], dtype=np.int64),
            age_s=np.array([t - trk.born_s for trk in chosen], dtype=np.float64),
            time_since_update_s=np.array([t - trk.last_update_s for trk in chosen], dtype=np.float64),
            truth_id=np.array([trk.truth_id for trk in chosen], dtype=np.int64),
        )
