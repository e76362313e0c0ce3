"""The RSU's multi-object tracker: a Kalman filter per track, batched; Hungarian matching.

Motion model: constant velocity, state ``[x, y, vx, vy]`` (world frame, m and m/s),
white-noise acceleration. We chose the linear CV filter over filterpy's UKF with a
constant-turn-rate model because (1) at the detector's 10 Hz a turning car (10 m/s,
0.3 rad/s) departs from a straight line by ~1.5 cm per scan, far inside the process
noise; (2) pedestrians and stopped cars make CTRV's heading-from-velocity ill-posed;
(3) the linear filter is exact and cheap. The measurement is the detection's position
and (by default) its velocity, which CenterPoint-class detectors regress directly.

Per scan (:meth:`Tracker.step`): predict every track to the scan time; gate detections
by the squared Mahalanobis distance of the innovation against the chi-square quantile;
assign with scipy's ``linear_sum_assignment`` on those distances; update matched
tracks; start a tentative track for each unmatched detection; confirm a tentative track
after ``confirm_hits`` detections; delete tentative tracks after more than
``max_tentative_misses`` consecutive misses and confirmed ones after ``coast_time_s``
without a detection. Heading (a circular moving average that undoes 180-degree flips),
box size (mean of the last detections) and class (majority vote) are smoothed beside
the filter; each carries a 1-sigma that goes into the SDSM confidences.

Layout: the tracks are rows of stacked arrays (:class:`_TrackTable` for the bookkeeping
and smoothing, a filter bank for ``x`` (T, 4) and ``P`` (T, 4, 4)), always in id order,
and every stage runs on all rows at once: a scan costs a fixed few dozen numpy calls
whatever the number of tracks. All tracks share the tracker's clock, so one ``dt``, one
``F`` and one ``Q`` predict them all. The default bank, :class:`BatchedCvFilter`, applies
filterpy's ``KalmanFilter`` predict and Joseph-form update equations to the stacks (and
reuses the gate's ``S^-1`` for the update); ``TrackerConfig.kalman_backend = "filterpy"``
keeps one filterpy ``KalmanFilter`` per track instead, as the reference: the two give
the same track sets to 1e-9 (tested; bit for bit where numpy's stacked ``matmul`` runs
the BLAS kernels of ``np.dot``, as on our machines). Importing filterpy costs about a
second (it imports ``scipy.stats``), so the default leaves it out.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, fields

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.special import gammaincinv

from coopdrive.sensors.config import N_CLASSES, TrackerConfig
from coopdrive.sensors.rsu import Detections

NO_MATCH_COST = 1e9  # assignment cost of a pair outside the gate [-]
MIN_SPEED_FOR_DIRECTION_MPS = 0.1  # below this the speed sigma uses the mean velocity variance [m/s]


def _wrap(angle: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi) [rad]; numpy's float ``%`` is Python's, so a scalar
    gives the same float as ``(a + pi) % tau - pi`` in plain Python."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _boxes(d: Detections) -> np.ndarray:
    """(D, 3) the detections' length, width, height [m] (one array built per scan)."""
    return np.array([d.length, d.width, d.height]).T


def _transposed(a: np.ndarray) -> np.ndarray:
    """The matrices of a (N, r, c) stack transposed, (N, c, r)."""
    return a.transpose(0, 2, 1)


class BatchedCvFilter:
    """The linear Kalman filters of all tracks as stacks: ``x`` (T, 4), ``P`` (T, 4, 4).

    filterpy's ``KalmanFilter`` predict and Joseph-form update, row by row the same
    products; ``H`` (m, 4) selects the measured components (position, or position and
    velocity) and ``R`` (m, m) is their noise covariance.
    """

    def __init__(self, H: np.ndarray, R: np.ndarray):
        self.H, self.R = H, R
        self.x = np.zeros((0, 4))
        self.P = np.zeros((0, 4, 4))
        self._I = np.eye(4)

    def __len__(self) -> int:
        return self.x.shape[0]

    def predict(self, F: np.ndarray, Q: np.ndarray) -> None:
        """Every track over one step with transition ``F`` and process noise ``Q`` (4, 4)."""
        self.x = (F @ self.x[:, :, None])[:, :, 0]  # a matrix-vector product per row, as filterpy's
        self.P = F @ self.P @ F.T + Q

    def update(self, rows: np.ndarray, z: np.ndarray, s_inv: np.ndarray) -> None:
        """Update track ``rows[k]`` with measurement ``z[k]`` (M, m); ``s_inv`` (M, m, m):
        the inverse innovation covariances of those rows at their current ``P`` (the
        gate computed them already)."""
        x, P, H, R = self.x[rows], self.P[rows], self.H, self.R
        y = z - x @ H.T  # (M, m)
        K = P @ H.T @ s_inv  # (M, 4, m)
        self.x[rows] = x + (K @ y[:, :, None])[:, :, 0]
        I_KH = self._I - K @ H
        # Joseph form: stays symmetric positive definite for any gain
        self.P[rows] = I_KH @ P @ _transposed(I_KH) + K @ R @ _transposed(K)

    def append(self, x: np.ndarray, P: np.ndarray) -> None:
        """New tracks (rows at the end): states (N, 4), covariances (N, 4, 4)."""
        self.x = np.concatenate([self.x, x])
        self.P = np.concatenate([self.P, P])

    def keep(self, mask: np.ndarray) -> None:
        """Drop the rows where ``mask`` (T,) is False."""
        self.x, self.P = self.x[mask], self.P[mask]


class FilterpyFilters:
    """The reference bank: one filterpy ``KalmanFilter`` per track, same interface as
    :class:`BatchedCvFilter` (``x`` and ``P`` are stacked on each read)."""

    def __init__(self, H: np.ndarray, R: np.ndarray):
        from filterpy.kalman import KalmanFilter  # the reference; imported only when chosen

        self._new = KalmanFilter
        self.H, self.R = H, R
        self.filters: list = []

    def __len__(self) -> int:
        return len(self.filters)

    @property
    def x(self) -> np.ndarray:
        return np.array([kf.x[:, 0] for kf in self.filters]).reshape(len(self), 4)

    @property
    def P(self) -> np.ndarray:
        return np.array([kf.P for kf in self.filters]).reshape(len(self), 4, 4)

    def predict(self, F: np.ndarray, Q: np.ndarray) -> None:
        for kf in self.filters:
            kf.predict(F=F, Q=Q)

    def update(self, rows: np.ndarray, z: np.ndarray, s_inv: np.ndarray) -> None:
        for i, zi in zip(rows, z):  # filterpy forms and inverts S itself; s_inv is not used
            self.filters[i].update(zi)

    def append(self, x: np.ndarray, P: np.ndarray) -> None:
        for xi, Pi in zip(x, P):
            kf = self._new(dim_x=4, dim_z=self.H.shape[0])
            kf.x, kf.P, kf.H, kf.R = xi.reshape(4, 1).copy(), Pi.copy(), self.H, self.R
            self.filters.append(kf)

    def keep(self, mask: np.ndarray) -> None:
        self.filters = [kf for kf, k in zip(self.filters, mask) if k]


def kalman_filters(backend: str, H: np.ndarray, R: np.ndarray) -> BatchedCvFilter | FilterpyFilters:
    """An empty filter bank of the configured backend ("batched" or "filterpy")."""
    return FilterpyFilters(H, R) if backend == "filterpy" else BatchedCvFilter(H, R)


class TrackStatus(enum.IntEnum):
    TENTATIVE = 0  # seen, not yet confirmed; never reported
    CONFIRMED = 1  # reported
    DELETED = 2  # gone; kept only in the tracker's last_deleted list


# The statuses as plain ints for the per-scan comparisons: an IntEnum member compares the
# same, but reading one off the class costs an enum lookup on every scan.
_TENTATIVE, _CONFIRMED = int(TrackStatus.TENTATIVE), int(TrackStatus.CONFIRMED)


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


@dataclass
class _TrackTable:
    """Everything about the tracks except the filter state; one row per track, in id order."""

    ids: np.ndarray  # (T,) int64
    status: np.ndarray  # (T,) int8 TrackStatus
    born_s: np.ndarray  # (T,) float64 [s]
    last_update_s: np.ndarray  # (T,) float64 time of the last detection [s]
    hits: np.ndarray  # (T,) int64 detections so far
    misses: np.ndarray  # (T,) int64 scans without a detection, in a row
    heading: np.ndarray  # (T,) float64 smoothed heading [rad]
    heading_var: np.ndarray  # (T,) float64 its variance [rad^2]
    sizes: np.ndarray  # (T, window, 3) float64 ring buffer of the last boxes' length, width, height [m]
    n_sizes: np.ndarray  # (T,) int64 boxes seen (slot of the next one: n_sizes % window)
    class_votes: np.ndarray  # (T, N_CLASSES) int64 detections per ObjectClass
    truth_id: np.ndarray  # (T,) int64 truth id of the last detection (privileged)

    @classmethod
    def empty(cls, window: int) -> _TrackTable:
        def rows(*shape, dtype=np.float64):  # a fresh (0, *shape) array per field: none aliased
            return np.zeros((0, *shape), dtype)

        i = np.int64
        return cls(rows(dtype=i), rows(dtype=np.int8), rows(), rows(), rows(dtype=i), rows(dtype=i),
                   rows(), rows(), rows(window, 3), rows(dtype=i), rows(N_CLASSES, dtype=i), rows(dtype=i))

    def __len__(self) -> int:
        return self.ids.shape[0]

    def append(self, new: _TrackTable) -> None:
        for name in _TABLE_FIELDS:
            setattr(self, name, np.concatenate([getattr(self, name), getattr(new, name)]))

    def keep(self, mask: np.ndarray) -> None:
        for name in _TABLE_FIELDS:
            setattr(self, name, getattr(self, name)[mask])


_TABLE_FIELDS = tuple(f.name for f in fields(_TrackTable))  # dataclasses.fields() is slow to call per scan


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
        c = self.config
        # Per-scan constants, computed once with the expressions the scan used to evaluate
        # each time (so the same floats): the heading filter's variance recursion
        # var' = keep * var + add, a newborn's covariance and heading variance.
        self._heading_var_keep = (1 - c.heading_gain) ** 2
        self._heading_var_add = c.heading_gain ** 2 * c.measurement_heading_sigma_rad ** 2
        self._birth_heading_var = c.measurement_heading_sigma_rad ** 2
        var_v = (c.init_velocity_sigma_mps ** 2 if c.use_detected_velocity
                 else max(c.init_velocity_sigma_mps, 10.0) ** 2)  # no velocity seen: up to ~20 m/s at 2 sigma
        self._birth_P = np.diag([c.measurement_position_sigma_m ** 2] * 2 + [var_v] * 2)  # (4, 4)
        self._no_match = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                          np.zeros((0, self.dim_z, self.dim_z)))  # read-only: indexed with, never written
        self.reset()

    def reset(self) -> None:
        """Forget every track; ids start again at ``first_id``."""
        self.tracks = _TrackTable.empty(self.config.size_window)
        self.filters = kalman_filters(self.config.kalman_backend, self.H, self.R)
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
        self.update(detections)
        return self.track_set()

    def update(self, detections: Detections) -> None:
        """Advance to ``detections.time_s`` and absorb the scan (:meth:`step` without
        building the track set: an RSU scanning at 10 Hz reads it once per 0.5 s)."""
        t = float(detections.time_s)
        if self.time_s is not None and t < self.time_s - 1e-9:
            raise ValueError(f"scan time {t} s is before the tracker's time {self.time_s} s")
        dt = 0.0 if self.time_s is None else t - self.time_s
        self.time_s = t
        if dt > 0 and len(self.tracks):
            self.filters.predict(*self._fq(dt))
            self.tracks.heading_var += (self.config.heading_drift_rad_per_s * dt) ** 2
        z = self._measurements(detections)  # (D, m)
        rows, cols, s_inv = self._associate(z)
        self.tracks.misses += 1  # a missed scan for all; _absorb resets the matched ones to 0
        boxes = None
        if len(rows):
            self.filters.update(rows, z[cols], s_inv)
            boxes = _boxes(detections)
            self._absorb(rows, detections, cols, t, boxes)
        self._manage(t)
        if len(cols) < len(detections):
            unmatched = np.ones(len(detections), dtype=bool)
            unmatched[cols] = False
            self._birth(detections, z, np.flatnonzero(unmatched), t, _boxes(detections) if boxes is None else boxes)

    def _measurements(self, d: Detections) -> np.ndarray:
        if self.config.use_detected_velocity:
            return np.concatenate([d.position, d.velocity], axis=1)
        return d.position.copy()

    def _associate(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gated Hungarian assignment of detections to tracks: matched track rows (M,),
        their detection rows (M,), and those tracks' inverse innovation covariances (M, m, m)."""
        if not len(self.tracks) or len(z) == 0:
            return self._no_match
        x, p, m = self.filters.x, self.filters.P, self.dim_z
        s_inv = np.linalg.inv(p[:, :m, :m] + self.R)  # (T, m, m): H P H^T + R, H selects the first m
        # innovations laid out (T, m, D), detections along the last axis: the subtraction
        # then runs in loops of D rather than of m (the values are the same either way)
        innov = np.ascontiguousarray(z.T)[None] - x[:, :m, None]
        # squared Mahalanobis distances (T, D): innov^T S^-1 innov as one stacked product
        # and a two-operand sum (a three-operand einsum costs 3x; d2 only decides the gate
        # and the assignment, and reaches no output)
        d2 = np.einsum("tmd,tmd->td", s_inv @ innov, innov)
        inside = d2 <= self.gate
        rows, cols = np.nonzero(inside)  # rows ascending, as linear_sum_assignment returns them
        r, c = rows.tolist(), cols.tolist()
        if len(set(r)) < len(r) or len(set(c)) < len(c):
            # Some track or detection has two candidates: solve the assignment. Otherwise the
            # gated pairs are the answer: every gated pair saves NO_MATCH_COST, so the optimal
            # assignment contains all of them when no two share a row or a column.
            cost = np.where(inside, d2, NO_MATCH_COST)
            rows, cols = linear_sum_assignment(cost)
            ok = cost[rows, cols] < NO_MATCH_COST
            rows, cols = rows[ok], cols[ok]
        return rows, cols, s_inv[rows]

    def _absorb(self, rows: np.ndarray, d: Detections, cols: np.ndarray, t: float, boxes: np.ndarray) -> None:
        """The bookkeeping and smoothing of tracks ``rows`` matched to detections ``cols``
        (their filters are already updated); ``boxes`` (D, 3) the detections' sizes."""
        c, tr = self.config, self.tracks
        hits = tr.hits[rows] + 1
        tr.hits[rows] = hits
        tr.misses[rows] = 0
        tr.last_update_s[rows] = t
        # heading: undo a 180-degree flip relative to the track, then a circular average
        old = tr.heading[rows]
        h = np.asarray(d.heading[cols], dtype=np.float64)
        dh = _wrap(h - old)
        flip = np.abs(dh) > np.pi / 2
        if flip.any():  # (else h and so dh stay as they are)
            h = np.where(flip, h + np.pi, h)
            dh = _wrap(h - old)
        smoothed = _wrap(old + c.heading_gain * dh)
        tr.heading_var[rows] = self._heading_var_keep * tr.heading_var[rows] + self._heading_var_add
        tr.heading[rows] = self._heading_along_motion(smoothed, self.filters.x[rows, 2:])
        n_sizes = tr.n_sizes[rows]
        tr.sizes[rows, n_sizes % tr.sizes.shape[1]] = boxes[cols]
        tr.n_sizes[rows] = n_sizes + 1
        tr.class_votes[rows, d.classes[cols].astype(np.int64)] += 1  # rows are unique
        tr.truth_id[rows] = d.truth_id[cols]
        tentative = tr.status[rows] == _TENTATIVE
        if tentative.any():  # (most scans match confirmed tracks only)
            tr.status[rows[tentative & (hits >= c.confirm_hits)]] = _CONFIRMED

    def _heading_along_motion(self, heading: np.ndarray, velocity: np.ndarray) -> np.ndarray:
        """``heading`` (N,) [rad], flipped by pi where a clearly moving target's velocity
        (N, 2) [m/s] points the other way."""
        vx, vy = velocity[:, 0], velocity[:, 1]
        against = ((np.hypot(vx, vy) >= self.config.min_speed_for_heading_mps)
                   & (np.abs(_wrap(heading - np.arctan2(vy, vx))) > np.pi / 2))
        return np.where(against, _wrap(heading + np.pi), heading) if against.any() else heading

    def _manage(self, t: float) -> None:
        """Delete tracks that missed too often, coasted too long or grew too uncertain."""
        c, tr = self.config, self.tracks
        p = self.filters.P
        too_vague = np.maximum(p[:, 0, 0], p[:, 1, 1]) > c.max_position_sigma_m ** 2
        dead = too_vague | np.where(tr.status == _TENTATIVE,
                                    tr.misses > c.max_tentative_misses,
                                    t - tr.last_update_s > c.coast_time_s + 1e-9)
        self.last_deleted = tr.ids[dead].tolist()
        if self.last_deleted:
            self.tracks.keep(~dead)
            self.filters.keep(~dead)

    def _birth(self, d: Detections, z: np.ndarray, cols: np.ndarray, t: float, boxes: np.ndarray) -> None:
        """A new tentative track (confirmed at once if ``confirm_hits`` is 1) per detection
        ``cols``; ``z`` (D, m) the measurements, ``boxes`` (D, 3) the detections' sizes."""
        c, n = self.config, len(cols)
        if self.dim_z == 4:  # the measurement is the state: position, then velocity
            x = np.asarray(z[cols], dtype=np.float64)
        else:  # position only: the velocity starts at 0
            x = np.zeros((n, 4))
            x[:, :2] = z[cols]
        self.filters.append(x, np.repeat(self._birth_P[None], n, axis=0))
        sizes = np.zeros((n, c.size_window, 3))
        sizes[:, 0] = boxes[cols]
        votes = np.zeros((n, N_CLASSES), np.int64)
        votes[np.arange(n), d.classes[cols].astype(np.int64)] = 1
        status = _CONFIRMED if c.confirm_hits <= 1 else _TENTATIVE
        ones, times = np.ones(n, np.int64), np.full(n, t)
        self.tracks.append(_TrackTable(
            ids=np.arange(self.next_id, self.next_id + n, dtype=np.int64),
            status=np.full(n, status, np.int8), born_s=times, last_update_s=times.copy(),
            hits=ones, misses=np.zeros(n, np.int64),
            heading=self._heading_along_motion(np.asarray(d.heading[cols], dtype=np.float64), x[:, 2:]),
            heading_var=np.full(n, self._birth_heading_var),
            sizes=sizes, n_sizes=ones.copy(), class_votes=votes,
            truth_id=np.asarray(d.truth_id[cols], dtype=np.int64)))
        self.next_id += n

    # ------------------------------------------------------------------ output
    def track_set(self, include_tentative: bool = False,
                  within: tuple[np.ndarray, float] | None = None) -> TrackSet:
        """The current tracks (confirmed only unless asked), sorted by id; with ``within``
        = (centre (2,) [m], radius [m]) only those whose position lies within ``radius``
        of ``centre`` (the same tracks and numbers as selecting them afterwards)."""
        tr = self.tracks
        rows = (np.arange(len(tr)) if include_tentative
                else np.flatnonzero(tr.status == _CONFIRMED))  # fancy indexing: copies
        t = 0.0 if self.time_s is None else self.time_s
        x, p = self.filters.x[rows], self.filters.P[rows]
        vel, pv = x[:, 2:], p[:, 2:, 2:]
        speed = np.hypot(vel[:, 0], vel[:, 1])
        u = vel / np.maximum(speed, MIN_SPEED_FOR_DIRECTION_MPS)[:, None]
        # over all the chosen tracks before ``within``: einsum's rounding for a row can
        # depend on how many rows it is given (one row takes another loop)
        along = np.einsum("ti,tij,tj->t", u, pv, u)
        speed_var = np.where(speed > MIN_SPEED_FOR_DIRECTION_MPS, along, np.trace(pv, axis1=1, axis2=2) / 2)
        if within is not None and len(rows):
            centre, radius = within
            keep = np.flatnonzero(np.hypot(*(x[:, :2] - centre).T) <= radius)
            rows, x, p, speed_var = rows[keep], x[keep], p[keep], speed_var[keep]
            vel, pv = x[:, 2:], p[:, 2:, 2:]
        n_sizes = np.minimum(tr.n_sizes[rows], tr.sizes.shape[1])
        # unfilled ring slots are zeros: summing all slots adds exact zeros
        size = tr.sizes[rows].sum(axis=1) / n_sizes[:, None]
        size_sigma = (self.config.measurement_size_sigma_frac * size / np.sqrt(np.maximum(n_sizes, 1))[:, None])
        return TrackSet(
            time_s=t, ids=tr.ids[rows], status=tr.status[rows],
            classes=np.argmax(tr.class_votes[rows], axis=1).astype(np.int8),
            position=x[:, :2].copy(), velocity=vel.copy(), heading=tr.heading[rows],
            length=size[:, 0].copy(), width=size[:, 1].copy(), height=size[:, 2].copy(),
            position_cov=p[:, :2, :2].copy(), velocity_cov=pv.copy(),
            position_sigma=np.sqrt(np.stack([p[:, 0, 0], p[:, 1, 1]], axis=1)),
            speed_sigma=np.sqrt(np.maximum(speed_var, 0.0)),
            heading_sigma=np.sqrt(tr.heading_var[rows]),
            size_sigma=size_sigma, hits=tr.hits[rows],
            age_s=t - tr.born_s[rows], time_since_update_s=t - tr.last_update_s[rows],
            truth_id=tr.truth_id[rows],
        )
