"""The centerpoint preset reproduces the paper's detector quality (vehicle AP 0.72 @ IoU 0.7)."""

import numpy as np
import pytest

from coopdrive.geometry import box_corners
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.metrics.detection import ApFrame, average_precision, measure_vehicle_ap
from coopdrive.sensors.rsu import Detections


def test_centerpoint_preset_ap_is_the_papers():
    ap = np.mean([measure_vehicle_ap(RsuSensorConfig.centerpoint(), seed=s, n_frames=30) for s in range(2)])
    assert ap == pytest.approx(0.72, abs=0.05)


def test_ap_orders_the_presets():
    perfect = measure_vehicle_ap(RsuSensorConfig.perfect(), n_frames=10)
    degraded = measure_vehicle_ap(RsuSensorConfig().degraded(), n_frames=10)
    assert perfect > 0.85 and degraded < 0.3


def _dets(xs, scores):
    n = len(xs)
    return Detections(0.0, np.column_stack([xs, np.zeros(n)]), np.zeros(n), np.zeros((n, 2)),
                      np.full(n, 4.0), np.full(n, 2.0), np.full(n, 1.5), np.zeros(n, np.int8),
                      np.asarray(scores, float), np.zeros(n, np.int64))


def test_average_precision_by_hand():
    truth = box_corners(np.array([[0.0, 0.0], [10.0, 0.0]]), np.zeros(2), np.full(2, 4.0), np.full(2, 2.0))
    frame = lambda d: ApFrame(d, truth, np.full(2, 1.5))
    assert average_precision([frame(_dets([0.0, 10.0], [0.9, 0.8]))]) == pytest.approx(1.0)
    # a false alarm ranked first: precision 1/2 at recall 1/2, 2/3 at recall 1
    assert average_precision([frame(_dets([50.0, 0.0, 10.0], [0.95, 0.9, 0.8]))]) == pytest.approx(2 / 3)
    # one box 1.5 m off (IoU 0.45) fails at 0.7, counts at 0.3
    off = _dets([0.0, 11.5], [0.9, 0.8])
    assert average_precision([frame(off)], 0.7) == pytest.approx(0.5)
    assert average_precision([frame(off)], 0.3) == pytest.approx(1.0)
