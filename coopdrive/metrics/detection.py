"""Detector quality: average precision of the RSU sensor model, as a detector is scored.

Used to calibrate :class:`RsuSensorConfig`'s ``centerpoint`` preset against the paper's
figure (CenterPoint, vehicle AP 0.72 at 3D IoU 0.7). :func:`average_precision` is the
usual all-point interpolated AP (area under the precision envelope over recall) with
greedy score-ordered matching per frame; :func:`measure_vehicle_ap` runs the sensor on
seeded random scenes of parked-or-moving cars spread uniformly over the coverage area.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import box_corners, box_iou, boxes_overlap, unit
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sensors.rsu import Detections, RsuSensor
from coopdrive.sim.truth import ObjectClass, Snapshot

CAR_LENGTH_M = (4.2, 5.0)  # calibration cars: uniform length range [m]
CAR_WIDTH_M = (1.75, 2.0)  # uniform width range [m]
CAR_HEIGHT_M = (1.4, 1.7)  # uniform height range [m]
CAR_SPEED_MPS = 12.0  # calibration cars' speeds are uniform in [0, this] [m/s]


@dataclass(frozen=True)
class ApFrame:
    """One frame for AP: the detections and the ground-truth boxes of the class scored."""

    detections: Detections
    truth_corners: np.ndarray  # (G, 4, 2) [m]
    truth_height: np.ndarray  # (G,) [m]


def average_precision(frames: list[ApFrame], iou_threshold: float = 0.7,
                      cls: int = ObjectClass.VEHICLE, three_d: bool = True) -> float:
    """All-point interpolated AP of the detections of class ``cls`` over ``frames``.

    Within a frame, detections are matched in descending score order to the unmatched
    truth box of highest IoU; a match needs IoU >= ``iou_threshold`` (3D IoU of boxes
    standing on the ground when ``three_d``, else bird's-eye).
    """
    scores, tp = [], []
    n_truth = 0
    for f in frames:
        d = f.detections
        keep = np.flatnonzero(d.classes == cls)
        n_truth += len(f.truth_height)
        if keep.size == 0:
            continue
        keep = keep[np.argsort(-d.score[keep], kind="stable")]
        if len(f.truth_height):
            iou = box_iou(d.corners()[keep], f.truth_corners,
                          d.height[keep] if three_d else None, f.truth_height if three_d else None)
        else:
            iou = np.zeros((keep.size, 0))
        taken = np.zeros(len(f.truth_height), dtype=bool)
        for i in range(keep.size):
            cand = np.where(taken, -1.0, iou[i])
            j = int(np.argmax(cand)) if cand.size else -1
            hit = j >= 0 and cand[j] >= iou_threshold
            if hit:
                taken[j] = True
            tp.append(hit)
        scores.extend(d.score[keep])
    if n_truth == 0 or not scores:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    hits = np.asarray(tp, dtype=np.float64)[order]
    cum_tp = np.cumsum(hits)
    precision = cum_tp / np.arange(1, len(hits) + 1)
    recall = cum_tp / n_truth
    envelope = np.maximum.accumulate(precision[::-1])[::-1]  # best precision at >= each recall
    return float(np.sum(np.diff(np.concatenate([[0.0], recall])) * envelope))


def calibration_snapshot(config: RsuSensorConfig, rng: np.random.Generator,
                         n_vehicles: int = 30, time_s: float = 0.0) -> Snapshot:
    """Cars spread uniformly (per unit area) over the sensor's coverage, not overlapping."""
    origin = np.asarray(config.position_m, dtype=np.float64)
    half = np.pi if config.fov_deg >= 360 else np.deg2rad(config.fov_deg) / 2
    boxes, rows = [], []
    for _ in range(n_vehicles * 20):  # rejection sampling of overlaps; bounded tries
        if len(rows) == n_vehicles:
            break
        r = config.range_m * np.sqrt(rng.uniform(0.0025, 1.0))  # no car on top of the mast
        bearing = np.deg2rad(config.facing_deg) + rng.uniform(-half, half)
        row = (origin + r * unit(bearing), rng.uniform(-np.pi, np.pi), rng.uniform(*CAR_LENGTH_M),
               rng.uniform(*CAR_WIDTH_M), rng.uniform(*CAR_HEIGHT_M), rng.uniform(0, CAR_SPEED_MPS))
        c = box_corners(row[0][None], np.array([row[1]]), np.array([row[2]]), np.array([row[3]]))
        if boxes and boxes_overlap(c, np.concatenate(boxes)).any():
            continue
        boxes.append(c)
        rows.append(row)
    n = len(rows)
    pos = np.array([r[0] for r in rows]).reshape(n, 2)
    heading = np.array([r[1] for r in rows])
    return Snapshot(time_s=time_s, ids=np.arange(n, dtype=np.int64), classes=np.zeros(n, dtype=np.int8),
                    position=pos, heading=heading,
                    velocity=unit(heading) * np.array([r[5] for r in rows])[:, None],
                    length=np.array([r[2] for r in rows]), width=np.array([r[3] for r in rows]),
                    height=np.array([r[4] for r in rows]), ego_rows=())


def measure_vehicle_ap(config: RsuSensorConfig, seed: int = 0, n_frames: int = 40,
                       n_vehicles: int = 30, iou_threshold: float = 0.7) -> float:
    """Vehicle AP (3D IoU ``iou_threshold``) of the sensor model on seeded random scenes.

    The ground truth is every car in coverage, seen or not, as in a labelled data set.
    """
    rng = np.random.default_rng(seed)
    sensor = RsuSensor(config)
    frames = []
    for k in range(n_frames):
        snap = calibration_snapshot(config, rng, n_vehicles, time_s=0.1 * k)
        frames.append(ApFrame(sensor.sense(snap, rng), snap.corners(), snap.height))
    return average_precision(frames, iou_threshold)
