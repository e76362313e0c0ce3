"""frame_contacts: the ``settled`` pairs (two wrecks) are skipped, every other contact stays."""

from __future__ import annotations

import numpy as np

from coopdrive.sim.collisions import frame_contacts

NO_OCCLUDERS = ([], np.zeros((0, 4)))


def _three_overlapping_cars():
    xy = np.array([[0.0, 0.0], [3.0, 0.5], [6.0, 0.0]])  # 0 touches 1, 1 touches 2
    return xy, np.zeros(3), np.tile([4.5, 1.8], (3, 1))


def test_all_touching_pairs_without_settled():
    xy, heading, size = _three_overlapping_cars()
    assert frame_contacts(xy, heading, size, NO_OCCLUDERS, None).vehicle_pairs == [(0, 1), (1, 2)]


def test_a_pair_of_two_settled_vehicles_is_skipped_a_pair_with_one_is_kept():
    xy, heading, size = _three_overlapping_cars()
    settled = np.array([True, True, False])
    assert frame_contacts(xy, heading, size, NO_OCCLUDERS, None, settled=settled).vehicle_pairs == [(1, 2)]
    vrus = (np.array([[6.0, 1.0]]), np.zeros(1), np.zeros(1), np.array([[0.5, 0.5, 1.75]]))  # at car 2's side
    out = frame_contacts(xy, heading, size, NO_OCCLUDERS, vrus, settled=np.array([False, True, True]))
    assert out.vehicle_pairs == [(0, 1)]
    assert out.vrus_struck.tolist() == [0] and out.vehicles_striking.tolist() == [2]  # VRU contacts always count
