"""Pedestrians and cyclists: seeded walkers on the layout's sidewalk and crosswalk paths.

Each vulnerable road user (VRU) follows one :class:`~coopdrive.sim.walkways.WalkPath`
template between two arc lengths drawn at spawn. Its behaviour is a small state
machine, stepped for all VRUs at once in numpy:

- APPROACH: walk (or ride) along the lead-in to the kerb;
- WAIT: stand at the kerb for a drawn time, then keep waiting while a vehicle is
  about to reach the crosswalk (gap acceptance: time to arrival under ``GAP_S``);
- CROSS: cross the road, in a hurry for a drawn share of crossings;
- LEAVE: walk on to the end of the trimmed path and disappear;
- STRUCK: hit by a vehicle: stand still, removed after ``STRUCK_CLEAR_S``.

Nobody walks or rides into a vehicle: a VRU whose next step would take it within
``VEHICLE_CLEARANCE_M`` of a vehicle's box (a car waiting on or at its crosswalk) stays
where it is this frame and goes on once the way is clear.

Some VRUs whose lead-in comes from behind an occluder (a building corner, a row of
parked trucks) step out without waiting or looking: they skip WAIT. Every draw comes
from the generator passed to :meth:`VruPopulation.reset` and :meth:`VruPopulation.step`.
"""

from __future__ import annotations

import enum
from typing import Callable

import numpy as np

from coopdrive.sim.config import VruConfig
from coopdrive.sim.truth import ObjectClass
from coopdrive.sim.walkways import WalkPath

SAMPLES = 128  # points per resampled template path
GAP_S = 3.0  # [s] a waiting VRU does not start while a vehicle would reach the crosswalk sooner
GAP_RANGE_M = 40.0  # [m] vehicles farther than this from a crosswalk are ignored by waiting VRUs
GAP_LATERAL_M = 6.0  # [m] a vehicle is heading for the crosswalk if its course passes this close
STRUCK_CLEAR_S = 5.0  # [s] a struck VRU is removed after this long
READY_S = 1.0  # [s] a waiting VRU with less wait left than this is about to step out
DART_LEAD_M = (2.0, 8.0)  # [m] range of distances before the kerb where a darting VRU appears
VEHICLE_CLEARANCE_M = 0.3  # [m] a VRU does not step closer than this to a vehicle's box
_NEAR_SLACK_M = 1e-6  # [m^2] slack on the broad phase of the box test: rounding never drops a candidate


class Phase(enum.IntEnum):
    APPROACH = 0
    WAIT = 1
    CROSS = 2
    LEAVE = 3
    STRUCK = 4


# the phases as plain ints for the per-frame arrays: an IntEnum member lookup is a Python
# call, and a frame compares phases a dozen times
APPROACH, WAIT, CROSS, LEAVE, STRUCK = (int(p) for p in Phase)


_FIELDS = ("uid", "cls", "tpl", "s", "s_end", "speed", "phase", "wait_left", "hurry", "dart", "struck_s", "held")


class VruPopulation:
    """All pedestrians and cyclists of one world."""

    def __init__(self, config: VruConfig, templates: list[WalkPath], n_crosswalks: int):
        self.config = config
        self.templates = templates
        self.n_crosswalks = n_crosswalks
        t = len(templates)
        self.tpl_len = np.array([p.length for p in templates], dtype=np.float64)  # (T,)
        self.tpl_points = np.zeros((t, SAMPLES, 2))  # (T, M, 2) uniform in arc length
        for i, p in enumerate(templates):
            s = np.linspace(0.0, p.length, SAMPLES)
            self.tpl_points[i] = np.stack([np.interp(s, p.arclength, p.points[:, 0]),
                                           np.interp(s, p.arclength, p.points[:, 1])], axis=-1)
        self.tpl_kerb = np.array([p.s_kerb if p.crosses else np.inf for p in templates])  # (T,)
        self.tpl_far = np.array([p.s_far if p.crosses else np.inf for p in templates])  # (T,)
        self.tpl_cw = np.array([p.crosswalk for p in templates], dtype=np.int64)  # (T,)
        self.tpl_hidden = np.array([p.hidden_start for p in templates], dtype=bool)  # (T,)
        self.crossing_tpls = np.flatnonzero(self.tpl_cw >= 0)
        self.walking_tpls = np.flatnonzero(self.tpl_cw < 0)
        self._clear()

    # ------------------------------------------------------------------ state
    def _clear(self) -> None:
        self.uid = np.zeros(0, dtype=np.int64)
        self.cls = np.zeros(0, dtype=np.int8)
        self.tpl = np.zeros(0, dtype=np.int64)
        self.s = np.zeros(0)  # [m] along the template
        self.s_end = np.zeros(0)  # [m] where it leaves the scene
        self.speed = np.zeros(0)  # [m/s] its normal speed
        self.phase = np.zeros(0, dtype=np.int8)
        self.wait_left = np.zeros(0)  # [s]
        self.hurry = np.zeros(0, dtype=bool)
        self.dart = np.zeros(0, dtype=bool)
        self.struck_s = np.zeros(0)  # [s] since struck
        self.held = np.zeros(0, dtype=bool)  # a vehicle's box stood in its way at the last step

        self._derived = None
        self._rows = None

    def __len__(self) -> int:
        return int(self.uid.shape[0])

    def _per_row(self) -> dict[str, np.ndarray]:
        """Each VRU's template data and size, (N, ...) arrays gathered once per change of
        the population (not of its motion): kerb, far kerb, crosswalk, path length [m],
        sizes (N, 3) [m] and the reach of :meth:`_into_vehicle` [m]."""
        if self._rows is None:
            sizes = self.sizes()
            self._rows = dict(kerb=self.tpl_kerb[self.tpl], far=self.tpl_far[self.tpl], cw=self.tpl_cw[self.tpl],
                              length=self.tpl_len[self.tpl], sizes=sizes,
                              reach=0.5 * sizes[:, :2].max(axis=1) + VEHICLE_CLEARANCE_M)
        return self._rows

    def state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Positions (N, 2) [m], headings (N,) [rad], speeds (N,) [m/s] and sizes (N, 3) [m]
        (length, width, height) now; computed once per change."""
        if self._derived is None:
            xy, h = self.pose_at(self.s)
            self._derived = (xy, h, self.current_speed(), self._per_row()["sizes"].copy())
        return self._derived

    def reset(self, rng: np.random.Generator, new_uid: Callable[[], int]) -> None:
        """Remove everyone and place the initial VRUs at random points of their paths."""
        self._clear()
        c = self.config
        if not self.templates:
            return
        for kind, n in ((ObjectClass.PEDESTRIAN, c.initial_pedestrians), (ObjectClass.CYCLIST, c.initial_cyclists)):
            for _ in range(n):
                self._spawn(rng, new_uid, kind, initial=True)

    def _spawn(self, rng: np.random.Generator, new_uid: Callable[[], int], kind: ObjectClass, initial: bool) -> None:
        c = self.config
        if len(self) >= c.max_vrus:
            return
        crossing = len(self.crossing_tpls) > 0 and (rng.random() < c.cross_probability or not len(self.walking_tpls))
        tpl = int(rng.choice(self.crossing_tpls if crossing else self.walking_tpls))
        length, kerb, far = self.tpl_len[tpl], self.tpl_kerb[tpl], self.tpl_far[tpl]
        lo, hi = c.ride_speed_mps if kind == ObjectClass.CYCLIST else c.walk_speed_mps
        speed = float(rng.uniform(lo, hi))
        dart = bool(crossing and self.tpl_hidden[tpl] and rng.random() < c.dart_probability)
        hurry = bool(dart or (crossing and rng.random() < c.hurry_probability))
        wait = float(rng.uniform(*c.wait_s))
        if crossing:
            s_end = float(rng.uniform(min(far + 3.0, length), length))
            if dart:
                s0 = max(0.0, kerb - float(rng.uniform(*DART_LEAD_M)))
            elif initial:
                s0 = float(rng.uniform(0.0, s_end - 1.0))
            else:
                s0 = float(rng.uniform(0.0, max(kerb - 10.0, 0.0)))
        else:
            s_end = length
            s0 = float(rng.uniform(0.0, length - 1.0)) if initial else float(rng.uniform(0.0, 0.25 * length))
        self.add(new_uid(), kind, tpl, s0, s_end, speed, wait, hurry, dart)

    def add(self, uid: int, kind: ObjectClass, template: int, s: float, s_end: float | None = None,
            speed: float = 1.3, wait_s: float = 0.0, hurry: bool = False, dart: bool = False) -> None:
        """Place one VRU on ``template`` at arc length ``s`` [m]; its phase follows from ``s``."""
        kerb, far = self.tpl_kerb[template], self.tpl_far[template]
        if s < kerb:
            phase = Phase.APPROACH
        elif s < far:
            phase = Phase.CROSS
        else:
            phase = Phase.LEAVE
        row = dict(uid=uid, cls=int(kind), tpl=int(template), s=float(s),
                   s_end=float(self.tpl_len[template] if s_end is None else s_end), speed=float(speed),
                   phase=int(phase), wait_left=float(wait_s), hurry=bool(hurry), dart=bool(dart), struck_s=0.0,
                   held=False)
        for name in _FIELDS:
            arr = getattr(self, name)
            setattr(self, name, np.concatenate([arr, np.array([row[name]], dtype=arr.dtype)]))
        self._derived = self._rows = None

    def _keep(self, mask: np.ndarray) -> None:
        for name in _FIELDS:
            setattr(self, name, getattr(self, name)[mask])
        self._derived = self._rows = None

    # ------------------------------------------------------------------ geometry
    def pose_at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, ..., 2) and headings (N, ...) [rad] at arc lengths ``s`` (N, ...) [m]
        of each VRU's own template path (its pose now, or predicted ones), clamped to its ends."""
        s = np.asarray(s, dtype=np.float64)
        lead = (-1,) + (1,) * (s.ndim - 1)  # broadcast each VRU's row over the trailing axes of s
        u = np.clip(s / self._per_row()["length"].reshape(lead), 0.0, 1.0) * (SAMPLES - 1)
        k = np.minimum(u.astype(np.int64), SAMPLES - 2)
        f = (u - k)[..., None]
        tpl = self.tpl.reshape(lead)
        a, b = self.tpl_points[tpl, k], self.tpl_points[tpl, k + 1]
        d = b - a
        return a + f * d, np.arctan2(d[..., 1], d[..., 0])

    def positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 2) positions [m] and (N,) headings [rad], world frame."""
        return self.pose_at(self.s)

    def walking_speed(self) -> np.ndarray:
        """(N,) [m/s] the pace each would walk at now with nothing in its way (0 while it
        waits at the kerb or lies struck)."""
        moving = (self.phase != WAIT) & (self.phase != STRUCK)  # approaching, crossing or leaving
        factor = np.where((self.phase == CROSS) & self.hurry, self.config.hurry_factor, 1.0)
        return np.where(moving, self.speed * factor, 0.0)

    def current_speed(self) -> np.ndarray:
        """(N,) [m/s] speed along the path now: 0 for one a vehicle holds up (what the
        snapshot reports and a constant-velocity predictor sees)."""
        return np.where(self.held, 0.0, self.walking_speed())

    def sizes(self) -> np.ndarray:
        """(N, 3) length, width, height [m]."""
        ped, cyc = np.array(self.config.pedestrian_size_m), np.array(self.config.cyclist_size_m)
        return np.where((self.cls == ObjectClass.CYCLIST)[:, None], cyc[None], ped[None])

    def crosswalk_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Per crosswalk: (C,) someone is on it, (C,) someone is about to step onto it."""
        on = np.zeros(self.n_crosswalks, dtype=bool)
        ready = np.zeros(self.n_crosswalks, dtype=bool)
        if len(self):
            cw = self._per_row()["cw"]
            crossing = self.phase == CROSS
            waiting = (self.phase == WAIT) & (self.wait_left < READY_S)
            on[cw[crossing]] = True
            ready[cw[waiting]] = True
        return on, ready

    # ------------------------------------------------------------------ dynamics
    def step(self, dt: float, rng: np.random.Generator, new_uid: Callable[[], int],
             crosswalk_centers: np.ndarray, vehicle_xy: np.ndarray, vehicle_vel: np.ndarray,
             vehicle_heading: np.ndarray | None = None, vehicle_size: np.ndarray | None = None) -> None:
        """Advance every VRU by ``dt`` [s], then remove finished ones and spawn arrivals.

        ``vehicle_heading`` (V,) [rad] and ``vehicle_size`` (V, 2) length, width [m], when
        given, let VRUs wait instead of stepping into a vehicle's box."""
        c = self.config
        now_xy = self._derived[0] if self._derived is not None else None  # poses at self.s, if known
        self._derived = None
        if len(self):
            speed = self.walking_speed()
            self.held = np.zeros(len(self), dtype=bool)
            if (vehicle_heading is not None and vehicle_size is not None and len(vehicle_xy)
                    and self._near_vehicle(now_xy, speed * dt, vehicle_xy, vehicle_size)):
                self.held = self._into_vehicle(self.s + speed * dt, vehicle_xy, vehicle_heading, vehicle_size)
                speed = np.where(self.held, 0.0, speed)
            self.s = self.s + speed * dt
            ph = self.phase
            rows = self._per_row()
            arrive = (ph == APPROACH) & (self.s >= rows["kerb"])
            self.s = np.where(arrive, rows["kerb"], self.s)
            ph = np.where(arrive, np.where(self.dart, CROSS, WAIT), ph)
            self.wait_left = np.where(ph == WAIT, self.wait_left - dt, self.wait_left)
            ready = (ph == WAIT) & (self.wait_left <= 0)
            if ready.any():
                gap_ok = self._gaps(crosswalk_centers, vehicle_xy, vehicle_vel)
                ready &= gap_ok[rows["cw"]]
            ph = np.where(ready, CROSS, ph)
            ph = np.where((ph == CROSS) & (self.s >= rows["far"]), LEAVE, ph)
            self.phase = ph.astype(np.int8)
            self.struck_s = np.where(self.phase == STRUCK, self.struck_s + dt, self.struck_s)
            done = (self.s >= self.s_end) | (self.struck_s >= STRUCK_CLEAR_S)
            if done.any():
                self._keep(~done)
        if self.templates:
            for kind, rate in ((ObjectClass.PEDESTRIAN, c.pedestrian_rate_hz), (ObjectClass.CYCLIST, c.cyclist_rate_hz)):
                for _ in range(int(rng.poisson(rate * dt)) if rate > 0 else 0):
                    self._spawn(rng, new_uid, kind, initial=False)

    def _near_vehicle(self, now_xy: np.ndarray | None, step: np.ndarray, xy: np.ndarray, size: np.ndarray) -> bool:
        """Broad phase of :meth:`_into_vehicle`: could any VRU, moving ``step`` (N,) [m] along
        its path from ``now_xy`` (N, 2) [m] (its poses at ``self.s``; None: computed here),
        end up inside some vehicle's grown box? False means :meth:`_into_vehicle` would hold
        no one. A pose moves at most as far as its arc length does (the resampled path's
        chords are never longer than their arcs), and a point inside a box grown by
        ``reach`` lies within the grown box's half-diagonal of its centre."""
        if now_xy is None:
            now_xy = self.pose_at(self.s)[0]
        # the largest reach and step of anyone: a looser bound, but per vehicle, not per pair
        reach = float(self._per_row()["reach"].max()) + float(np.abs(step).max())
        grown_l, grown_w = 0.5 * size[:, 0] + reach, 0.5 * size[:, 1] + reach  # (V,)
        limit = grown_l * grown_l + grown_w * grown_w  # (V,) squared half-diagonals
        dx = now_xy[:, None, 0] - xy[None, :, 0]  # (N, V)
        dy = now_xy[:, None, 1] - xy[None, :, 1]
        return bool((dx * dx + dy * dy <= limit + _NEAR_SLACK_M).any())

    def _into_vehicle(self, s_next: np.ndarray, xy: np.ndarray, heading: np.ndarray, size: np.ndarray) -> np.ndarray:
        """(N,) bool: moving to ``s_next`` would take a VRU deeper into some vehicle's box
        grown by its own half-size and ``VEHICLE_CLEARANCE_M`` (moving out stays allowed,
        so one a vehicle has come up to is not held there)."""
        reach = self._per_row()["reach"]  # (N,)
        c, s = np.cos(heading), np.sin(heading)
        p = self.pose_at(np.stack([self.s, s_next], axis=1))[0]  # (N, 2, 2): now and next, one call
        rel = p[:, :, None, :] - xy[None, None, :, :]  # (N, 2, V, 2)
        along = np.abs(rel[..., 0] * c + rel[..., 1] * s)
        across = np.abs(-rel[..., 0] * s + rel[..., 1] * c)
        # (N, 2, V) > 0 inside the grown box
        depth = np.minimum(0.5 * size[:, 0] - along, 0.5 * size[:, 1] - across) + reach[:, None, None]
        now, nxt = depth[:, 0], depth[:, 1]
        return ((nxt > 0) & (nxt > now + 1e-9)).any(axis=1)

    def _gaps(self, centers: np.ndarray, xy: np.ndarray, vel: np.ndarray) -> np.ndarray:
        """(C,) bool: no vehicle heading for the crosswalk arrives within GAP_S."""
        if not len(xy):
            return np.ones(len(centers), dtype=bool)
        rel = centers[:, None, :] - xy[None, :, :]  # (C, V, 2)
        dist = np.hypot(rel[..., 0], rel[..., 1])
        speed = np.hypot(vel[:, 0], vel[:, 1])[None, :]  # (1, V)
        unit_v = vel / np.maximum(speed[0], 1e-6)[:, None]  # (V, 2)
        along = rel[..., 0] * unit_v[None, :, 0] + rel[..., 1] * unit_v[None, :, 1]
        across = np.abs(rel[..., 0] * unit_v[None, :, 1] - rel[..., 1] * unit_v[None, :, 0])
        coming = (dist < GAP_RANGE_M) & (along > 0) & (across < GAP_LATERAL_M) & (speed > 0.5)
        tta = along / np.maximum(speed, 1e-6)
        return ~(coming & (tta < GAP_S)).any(axis=1)

    def strike(self, rows: np.ndarray) -> None:
        """Mark VRUs (by row) as struck by a vehicle."""
        self.phase[rows] = Phase.STRUCK
        self._derived = None
