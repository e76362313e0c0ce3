"""PDMS (NAVSIM v1.1), adapted to a 3 s plan of 6 waypoints.

    PDMS = NC * DAC * (5 * TTC + 5 * EP + 2 * C) / 12, per sample, then averaged

(never from averaged sub-scores). The plan is interpolated to 0.1 s and tracked for
its own 3 s (30 steps; NAVSIM's 4 s would repeat the last pose and fake a stop) by the
LQR tracker on a kinematic bicycle (:mod:`.lqr_tracker`); the others follow their
recorded future (:mod:`.pdms_scene`). At every step of the simulated trajectory:

- **NC**, no at-fault collision: the ego box against every other road user present at
  that step and every static obstacle. Each road user is judged at its first contact,
  in nuPlan's order: ego stopped (<= 0.05 m/s) -> not at fault; the other stopped
  (<= 5e-3 m/s) or static -> at fault; the other behind the ego (> 150 deg off its
  heading) -> not at fault; the ego's front bumper touches it -> at fault; otherwise a
  lateral contact, at fault only when the ego is in several lanes or off the drivable
  area. At fault with a vehicle, pedestrian or cyclist -> 0, with a static obstacle ->
  0.5; the minimum over contacts (1 without any).
- **DAC**: 0 when a box corner leaves the drivable area at any step, else 1.
- **EP**: progress along the route centreline (final minus start arc length, >= 0) over
  the reference's, the best (highest PDMS) of 15 PDM-Closed-style IDM proposals
  (:mod:`.reference_planner`) tracked and scored by the same rules, its progress
  counted only when its NC * DAC > 0 (NAVSIM's max over multiplier-weighted progress):
  min(1, agent / reference) when the reference's exceeds 5 m, else 1; 0 when NC or DAC
  is 0.
- **TTC**: at each step with ego speed >= 5e-3 m/s, the ego box moved on at constant
  velocity by 0, 0.3, 0.6, 0.9 s against the others at those times (road users it
  already hit are left out); a hit is a violation when the other is ahead (within 20
  deg of the heading), or the ego is in several lanes, off-road or in a junction and the
  other is not behind. 0 on any violation, else 1.
- **C**, comfort: 1 only if at every step, on Savitzky-Golay-smoothed signals (order 2;
  window 8 for accelerations, 15 for derivatives, nuPlan's), -4.05 < a_lon < 2.40 m/s^2,
  |a_lat| < 4.89, |jerk| < 8.37 m/s^3, |jerk_lon| < 4.13, |yaw accel| < 1.93 rad/s^2,
  |yaw rate| < 0.95 rad/s. a_lon is the bicycle's acceleration, a_lat = v * yaw rate,
  jerk the derivative of |a|.

"In several lanes": the box's corners touch more than one lane surface and no lane
holds all four (NAVSIM's test); "in a junction": a corner lies on a junction lane.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.signal import savgol_filter

from coopdrive.conventions import PLAN_DT_S
from coopdrive.geometry import (Polyline, box_corners, convex_overlap, displacements_to_waypoints, frame_to_world,
                                paired_boxes_overlap, points_in_convex, segments_intersect, world_to_frame)
from coopdrive.metrics.lqr_tracker import TRACKER_DT_S, Tracked, interpolate_plan, track
from coopdrive.metrics.pdms_scene import SIM_STEPS, Scene
from coopdrive.metrics.planning import plan_headings
from coopdrive.metrics.reference_planner import PROPOSALS, proposals

WEIGHTS = {"ttc": 5.0, "ep": 5.0, "c": 2.0}  # NAVSIM v1.1's weighted average
EGO_STOPPED_MPS = 0.05  # [m/s] a stopped ego is never at fault
OTHER_STOPPED_MPS = 5e-3  # [m/s] hitting a stopped road user is at fault
BEHIND_DEG = 150.0  # [deg] a road user this far off the ego's heading is behind it
AHEAD_DEG = 20.0  # [deg] a road user within this of the ego's heading is ahead of it
STATIC_SCORE = 0.5  # NC after an at-fault contact with a static obstacle
EP_MIN_PROGRESS_M = 5.0  # [m] below this reference progress, EP is 1
TTC_STEPS = (0, 3, 6, 9)  # [steps of 0.1 s] the constant-velocity look-ahead times
TTC_STOPPED_MPS = 5e-3  # [m/s] no TTC test for a standing ego
COMFORT = {"a_lon_min": -4.05, "a_lon_max": 2.40, "a_lat": 4.89, "jerk": 8.37, "jerk_lon": 4.13,
           "yaw_accel": 1.93, "yaw_rate": 0.95}  # NAVSIM's bounds [m/s^2, m/s^3, rad/s^2, rad/s]
SAVGOL_ORDER = 2
SAVGOL_SIGNAL_WINDOW = 8  # [samples] smoothing of accelerations
SAVGOL_DERIVATIVE_WINDOW = 15  # [samples] derivatives (jerk, yaw rate, yaw acceleration)
SUBSCORES = ("nc", "dac", "ep", "ttc", "c")


@dataclass(frozen=True)
class Footprint:
    """A simulated trajectory's boxes and their place on the road, (M, T+1) per step."""

    corners: np.ndarray  # (M, T+1, 4, 2) ego frame, counter-clockwise from the front-left
    off_road: np.ndarray  # a corner leaves the drivable area
    multi_lane: np.ndarray  # in several lanes
    junction: np.ndarray  # a corner on a junction lane


def footprint(scene: Scene, tr: Tracked) -> Footprint:
    m, n1 = tr.x.shape
    corners = box_corners(np.stack([tr.x, tr.y], -1).reshape(-1, 2), tr.heading.reshape(-1),
                          np.full(m * n1, scene.ego_size[0]), np.full(m * n1, scene.ego_size[1])).reshape(m, n1, 4, 2)
    world = frame_to_world(corners, scene.pose[:2], float(scene.pose[2]))
    hits = scene.road.lane_hits(world)  # (M, T+1, 4, L)
    on = scene.road.on_road(world, hits)
    touched = hits.any(axis=2)  # (M, T+1, L)
    multi = (touched.sum(-1) > 1) & ~hits.all(axis=2).any(-1)
    junction = (touched & scene.road.junction[None, None]).any(-1)
    return Footprint(corners=corners, off_road=~on.all(-1), multi_lane=multi, junction=junction)


def _relative_deg(tr: Tracked, m: int, i: int, xy: np.ndarray) -> np.ndarray:
    """|angle| [deg] between the ego's heading at step i and the directions to points xy."""
    d = xy - np.array([tr.x[m, i], tr.y[m, i]])
    ang = np.arctan2(d[..., 1], d[..., 0]) - tr.heading[m, i]
    return np.degrees(np.abs((ang + np.pi) % (2 * np.pi) - np.pi))


def _agent_corners(scene: Scene) -> np.ndarray:
    """(T+1, N, 4, 2) the others' boxes at every step (ego frame)."""
    ag = scene.agents
    n1, n = ag.present.shape
    lengths, widths = np.broadcast_to(ag.length, (n1, n)), np.broadcast_to(ag.width, (n1, n))
    return box_corners(ag.xy.reshape(-1, 2), ag.heading.reshape(-1), lengths.reshape(-1),
                       widths.reshape(-1)).reshape(n1, n, 4, 2)


def _static_in_ego(scene: Scene) -> list[np.ndarray]:
    return [world_to_frame(p, scene.pose[:2], float(scene.pose[2])) for p in scene.road.static]


def _overlaps(ego: np.ndarray, others: np.ndarray, present: np.ndarray) -> np.ndarray:
    """(M, T+1, N) bool: ego boxes (M, T+1, 4, 2) overlap the others (T+1, N, 4, 2) present then."""
    out = np.zeros(ego.shape[:2] + (others.shape[1],), bool)
    if others.shape[1] == 0:
        return out
    # bounding circles first: the separating-axis test runs only on pairs that may touch
    ce, co = ego.mean(axis=-2), others.mean(axis=-2)  # (M, T+1, 2), (T+1, N, 2)
    re = np.linalg.norm(ego[..., 0, :] - ce, axis=-1)  # (M, T+1)
    ro = np.linalg.norm(others[..., 0, :] - co, axis=-1)  # (T+1, N)
    gap = np.linalg.norm(ce[:, :, None] - co[None], axis=-1)  # (M, T+1, N)
    near = (gap <= re[..., None] + ro[None] + 1e-9) & present[None]
    m, i, j = np.nonzero(near)
    if len(m):
        out[m, i, j] = paired_boxes_overlap(ego[m, i], others[i, j])
    return out


def no_collision(scene: Scene, tr: Tracked, fp: Footprint) -> tuple[np.ndarray, list[set[int]]]:
    """(M,) NC scores and, per trajectory, the ids of the road users it touched."""
    m_count = tr.x.shape[0]
    ag = scene.agents
    others = _agent_corners(scene)
    hits = _overlaps(fp.corners, others, ag.present)  # (M, T+1, N)
    scores = np.ones(m_count)
    touched: list[set[int]] = [set() for _ in range(m_count)]
    for m in range(m_count):
        for j in np.flatnonzero(hits[m].any(axis=0)):
            i = int(np.argmax(hits[m, :, j]))  # judged at the first contact
            touched[m].add(int(ag.ids[j]))
            if abs(tr.speed[m, i]) <= EGO_STOPPED_MPS:
                continue
            if ag.speed[i, j] <= OTHER_STOPPED_MPS:
                fault = True
            elif _relative_deg(tr, m, i, ag.xy[i, j]) > BEHIND_DEG:
                fault = False
            elif _front_touches(fp.corners[m, i], others[i, j]):
                fault = True
            else:
                fault = bool(fp.multi_lane[m, i] or fp.off_road[m, i])
            if fault:
                scores[m] = 0.0
    for poly in _static_in_ego(scene):
        hit = convex_overlap(fp.corners, poly[None, None])  # (M, T+1)
        for m in np.flatnonzero(hit.any(axis=1)):
            i = int(np.argmax(hit[m]))
            if abs(tr.speed[m, i]) > EGO_STOPPED_MPS:
                scores[m] = min(scores[m], STATIC_SCORE)
    return scores, touched


def _front_touches(ego: np.ndarray, other: np.ndarray) -> bool:
    """Whether the ego's front bumper (front-left to front-right) touches the box ``other``."""
    fl, fr = ego[0], ego[3]
    if points_in_convex(np.stack([fl, fr]), other, tolerance=1e-9).any():
        return True
    edges0, edges1 = other, np.roll(other, -1, axis=0)
    return bool(segments_intersect(fl[None], fr[None], edges0, edges1).any())


def time_to_collision(scene: Scene, tr: Tracked, fp: Footprint, touched: list[set[int]]) -> np.ndarray:
    """(M,) TTC scores."""
    m_count, n1 = tr.x.shape
    ag = scene.agents
    scores = np.ones(m_count)
    if not len(ag.ids):
        return scores
    others = _agent_corners(scene)
    skip = np.stack([np.isin(ag.ids, list(t)) for t in touched])  # (M, N)
    moving = tr.speed >= TTC_STOPPED_MPS  # (M, T+1)
    wide = fp.junction | fp.multi_lane | fp.off_road
    vel = tr.speed[..., None] * np.stack([np.cos(tr.heading), np.sin(tr.heading)], -1)  # (M, T+1, 2)
    for d in TTC_STEPS:
        steps = n1 - d  # ego steps i whose look-ahead time i + d is inside the horizon
        ego = fp.corners[:, :steps] + (vel[:, :steps] * d * TRACKER_DT_S)[:, :, None]
        hit = _overlaps(ego, others[d:], ag.present[d:]) & ~skip[:, None] & moving[:, :steps, None]
        for m, i, j in zip(*np.nonzero(hit)):
            if scores[m] == 0.0:
                continue
            rel = _relative_deg(tr, m, i, ag.xy[i + d, j])
            if rel <= AHEAD_DEG or (wide[m, i] and rel <= BEHIND_DEG):
                scores[m] = 0.0
    return scores


def comfort_signals(tr: Tracked, dt: float = TRACKER_DT_S) -> dict[str, np.ndarray]:
    """(M, T+1) smoothed a_lon, a_lat [m/s^2], jerk, jerk_lon [m/s^3], yaw rate [rad/s],
    yaw acceleration [rad/s^2] of simulated trajectories."""
    n1 = tr.x.shape[1]
    w_sig = min(SAVGOL_SIGNAL_WINDOW, n1)
    w_der = min(SAVGOL_DERIVATIVE_WINDOW, n1 if n1 % 2 else n1 - 1)
    heading = np.unwrap(tr.heading, axis=1)
    yaw_rate = savgol_filter(heading, w_der, SAVGOL_ORDER, deriv=1, delta=dt, axis=1)
    yaw_accel = savgol_filter(heading, w_der, SAVGOL_ORDER, deriv=2, delta=dt, axis=1)
    a_lon = savgol_filter(tr.accel, w_sig, SAVGOL_ORDER, axis=1)
    a_lat = savgol_filter(tr.speed * yaw_rate, w_sig, SAVGOL_ORDER, axis=1)
    jerk_lon = savgol_filter(tr.accel, w_der, SAVGOL_ORDER, deriv=1, delta=dt, axis=1)
    jerk = savgol_filter(np.hypot(tr.accel, tr.speed * yaw_rate), w_der, SAVGOL_ORDER, deriv=1, delta=dt, axis=1)
    return {"a_lon": a_lon, "a_lat": a_lat, "jerk": jerk, "jerk_lon": jerk_lon, "yaw_rate": yaw_rate,
            "yaw_accel": yaw_accel}


def comfort(tr: Tracked) -> np.ndarray:
    """(M,) C: 1 where every smoothed signal stays inside NAVSIM's bounds at every step."""
    s = comfort_signals(tr)
    ok = ((s["a_lon"] > COMFORT["a_lon_min"]) & (s["a_lon"] < COMFORT["a_lon_max"])
          & (np.abs(s["a_lat"]) < COMFORT["a_lat"]) & (np.abs(s["jerk"]) < COMFORT["jerk"])
          & (np.abs(s["jerk_lon"]) < COMFORT["jerk_lon"]) & (np.abs(s["yaw_accel"]) < COMFORT["yaw_accel"])
          & (np.abs(s["yaw_rate"]) < COMFORT["yaw_rate"]))
    return ok.all(axis=1).astype(np.float64)


def progress(scene: Scene, tr: Tracked) -> np.ndarray:
    """(M,) [m] arc length gained along the route centreline, clipped >= 0."""
    line = Polyline(scene.route)
    s_end, _ = line.project(np.stack([tr.x[:, -1], tr.y[:, -1]], -1))
    s_start, _ = line.project(np.stack([tr.x[:, 0], tr.y[:, 0]], -1))
    return np.maximum(0.0, s_end - s_start)


def score_tracked(scene: Scene, tr: Tracked) -> dict[str, np.ndarray]:
    """(M,) NC, DAC, TTC, C and raw progress [m] of M simulated trajectories of a scene."""
    fp = footprint(scene, tr)
    nc, touched = no_collision(scene, tr, fp)
    return {"nc": nc, "dac": (~fp.off_road.any(axis=1)).astype(np.float64),
            "ttc": time_to_collision(scene, tr, fp, touched), "c": comfort(tr), "progress_m": progress(scene, tr)}


def combine(s: dict[str, np.ndarray], reference_m: np.ndarray | float) -> dict[str, np.ndarray]:
    """EP and PDMS from NC, DAC, TTC, C and progress, against a reference progress [m]."""
    mult = s["nc"] * s["dac"]
    ref = np.asarray(reference_m, np.float64)
    ep = np.where(ref > EP_MIN_PROGRESS_M, np.minimum(1.0, s["progress_m"] / np.maximum(ref, 1e-9)), 1.0)
    ep = np.where(mult > 0, ep, 0.0)
    pdms = mult * (WEIGHTS["ttc"] * s["ttc"] + WEIGHTS["ep"] * ep + WEIGHTS["c"] * s["c"]) / sum(WEIGHTS.values())
    return dict(s, ep=ep, pdms=pdms)


def simulate_plans(plans: np.ndarray, scenes: Sequence[Scene]) -> Tracked:
    """Track (B, 6, 2) step-wise ego-frame plans from each scene's ego state."""
    w = displacements_to_waypoints(plans)
    ref = interpolate_plan(w, plan_headings(w), PLAN_DT_S)
    speed = np.array([s.speed_mps for s in scenes])
    length = np.array([s.ego_size[0] for s in scenes])
    return track(ref, speed, length, start=np.zeros(3))


def _rows(tr: Tracked, rows: slice | np.ndarray) -> Tracked:
    return Tracked(**{k: getattr(tr, k)[rows] for k in Tracked.__dataclass_fields__})


def pdms(plans: np.ndarray, scenes: Sequence[Scene]) -> dict[str, np.ndarray]:
    """Per-sample PDMS of (B, 6, 2) step-wise plans: keys ``pdms``, ``nc``, ``dac``,
    ``ep``, ``ttc``, ``c``, ``progress_m``, ``reference_progress_m`` -> (B,) and
    ``tracked`` (the agent's simulated :class:`Tracked`, (B, 31))."""
    plans = np.asarray(plans, dtype=np.float64)
    if plans.ndim != 3 or plans.shape[1:] != (6, 2) or len(plans) != len(scenes):
        raise ValueError(f"plans must be (B, 6, 2) with B = {len(scenes)} scenes; got {plans.shape}")
    agent = simulate_plans(plans, scenes)
    props = np.concatenate([proposals(s, SIM_STEPS) for s in scenes])  # (B * 15, 31, 3)
    speed = np.repeat([s.speed_mps for s in scenes], PROPOSALS)
    length = np.repeat([s.ego_size[0] for s in scenes], PROPOSALS)
    ref_tr = track(props, speed, length, start=np.zeros(3))
    out = {k: np.zeros(len(scenes)) for k in ("pdms",) + SUBSCORES + ("progress_m", "reference_progress_m")}
    for b, scene in enumerate(scenes):
        ref = score_tracked(scene, _rows(ref_tr, slice(b * PROPOSALS, (b + 1) * PROPOSALS)))
        gated = ref["progress_m"] * ref["nc"] * ref["dac"]
        best = int(np.argmax(combine(ref, gated.max())["pdms"]))  # PDM-Closed keeps its best-scored proposal
        own = score_tracked(scene, _rows(agent, slice(b, b + 1)))
        reference_m = float(gated[best])
        scored = combine(own, reference_m)
        for k in out:
            out[k][b] = reference_m if k == "reference_progress_m" else float(scored[k][0])
    out["tracked"] = agent
    return out


def summarise_pdms(per_sample: dict[str, np.ndarray]) -> dict[str, float]:
    """Means over samples of PDMS (of the per-sample scores) and of each sub-score."""
    return {k: float(np.mean(per_sample[k])) for k in ("pdms",) + SUBSCORES}
