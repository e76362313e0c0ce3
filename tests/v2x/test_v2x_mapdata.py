"""MapData: the smallest NodeOffsetPointXY alternative, SI round trips within half a
centimetre, lane polylines for the planner."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from coopdrive.v2x import codec
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.mapdata import (
    decode_map, encode_map, lane_polylines, map_to_j2735, nodes_from_j2735, nodes_to_j2735,
)
from coopdrive.v2x.messages import MapConnection, MapIntersection, MapLane, MapMessage
from coopdrive.v2x.samples import sample_map

REF = GeoOrigin(42.0, -83.0, 0.0)
EARTH_RADIUS_M = 6.371e6  # [m] mean radius, for the curvature term of a tolerance


@pytest.mark.parametrize("step_m, alternative, bits", [
    (5.11, "node-XY1", 20), (-5.12, "node-XY1", 20), (5.12, "node-XY2", 22), (10.24, "node-XY3", 24),
    (20.48, "node-XY4", 26), (40.96, "node-XY5", 28), (81.92, "node-XY6", 32), (-327.68, "node-XY6", 32),
    (327.68, "node-LatLon", 63),
])
def test_smallest_alternative_that_fits(step_m, alternative, bits):
    nodes = nodes_to_j2735([(0.0, 0.0), (step_m, 0.0)], REF, "nodes")
    assert nodes[1]["delta"][0] == alternative
    # NodeXY: extension bit + attributes bit + 3-bit choice index + the alternative's bits
    from coopdrive.v2x.schema import schema
    assert schema().node("NodeXY").check(nodes[1], "") == 1 + 1 + 3 + bits


def test_every_alternative_round_trips_within_half_a_centimetre():
    # steps of 1, 8, 15, 30, 60, 200, 400 and 7 m
    pts = [(1.0, 0.0), (9.0, 0.0), (24.0, -0.5), (54.0, 0.0), (114.0, 3.0), (314.0, 0.0), (714.0, -1.0),
           (714.0, 6.0)]
    nodes = nodes_to_j2735(pts, REF, "nodes")
    assert [n["delta"][0] for n in nodes] == [
        "node-XY1", "node-XY2", "node-XY3", "node-XY4", "node-XY5", "node-XY6", "node-LatLon", "node-XY2"]
    back = nodes_from_j2735(nodes, REF, "nodes")
    for node, (x, y), (bx, by) in zip(nodes, pts, back):
        # half a centimetre; half of 1e-7 deg (0.56 cm in latitude) for an absolute node
        tol = 0.0056 if node["delta"][0] == "node-LatLon" else 0.005 + 1e-9
        assert abs(bx - x) <= tol and abs(by - y) <= tol


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-2000, 2000), st.floats(-2000, 2000)), min_size=2, max_size=63))
def test_nodes_never_accumulate_rounding(points):
    nodes = nodes_to_j2735(points, REF, "n")
    back = nodes_from_j2735(nodes, REF, "n")
    for node, (x, y), (bx, by) in zip(nodes, points, back):
        # an absolute node: half of 1e-7 deg in latitude (at most 0.559 cm), plus the
        # height the flat point has above the ellipsoid (d^2 / 2R, dropped by the 2-D
        # node) seen along the horizontal (x d / R): d^3 / 2R^2, 0.03 cm at 2.8 km
        d = math.hypot(x, y)
        tol = 0.00559 + d ** 3 / (2 * EARTH_RADIUS_M ** 2) if node["delta"][0] == "node-LatLon" else 0.005 + 1e-6
        assert max(abs(bx - x), abs(by - y)) <= tol


def test_si_map_round_trip():
    m = sample_map(12, 4, 2)
    back = decode_map(encode_map(m))
    (a,), (b,) = m.intersections, back.intersections
    assert (b.intersection_id, b.revision, b.speed_limits[0][0]) == (1201, 3, "vehicleMaxSpeed")
    assert b.speed_limits[0][1] == pytest.approx(13.4, abs=0.01)
    for la, lb in zip(a.lanes, b.lanes):
        assert (la.lane_id, la.ingress, la.egress, la.connections) == (lb.lane_id, lb.ingress, lb.egress, lb.connections)
        assert np.allclose(la.nodes_m, lb.nodes_m, atol=0.005 + 1e-9)


def test_lane_errors_name_the_field():
    lane = MapLane(lane_id=1, nodes_m=((0.0, 0.0),))
    m = MapMessage(1, (MapIntersection(1, 1, 42.0, -83.0, (lane,)),))
    with pytest.raises(V2XValueError, match=r"^intersections\[0\]\.laneSet\[0\]\.nodeList\.nodes has 1 nodes; allowed 2\.\.63$"):
        map_to_j2735(m)
    lane = MapLane(lane_id=1, nodes_m=((0.0, 0.0), (1.0, 0.0)), maneuvers=("fly",))
    m = MapMessage(1, (MapIntersection(1, 1, 42.0, -83.0, (lane,)),))
    with pytest.raises(V2XValueError, match=r"^intersections\[0\]\.laneSet\[0\]\.maneuvers: 'fly' is not one of "):
        map_to_j2735(m)
    lane = MapLane(lane_id=300, nodes_m=((0.0, 0.0), (1.0, 0.0)))
    m = MapMessage(1, (MapIntersection(1, 1, 42.0, -83.0, (lane,)),))
    with pytest.raises(V2XValueError, match=r"^intersections\[0\]\.laneSet\[0\]\.laneID: expected an integer between 0 and 255, but got 300$"):
        encode_map(m)


def test_maneuver_bits():
    lane = MapLane(lane_id=1, nodes_m=((0.0, 0.0), (1.0, 0.0)), maneuvers=("maneuverLeftAllowed", "caution"),
                   connections=(MapConnection(2, ("maneuverStraightAllowed",), 3, 1),))
    value = map_to_j2735(MapMessage(1, (MapIntersection(1, 1, 42.0, -83.0, (lane,)),)))
    g = value["intersections"][0]["laneSet"][0]
    assert g["maneuvers"] == (bytes([0b01000000, 0b00100000]), 12)  # bits 1 and 10
    assert g["connectsTo"][0]["connectingLane"]["maneuver"] == (bytes([0x80, 0x00]), 12)
    assert decode_map(codec.encode("map", value)).intersections[0].lanes[0].maneuvers == (
        "maneuverLeftAllowed", "caution")


def test_lane_polylines_in_the_ego_frame():
    m = sample_map(8, 3, 1)
    inter = m.intersections[0]
    origin = GeoOrigin(inter.ref_lat_deg, inter.ref_lon_deg, inter.ref_alt_m)
    lanes, mask = lane_polylines(m, origin, Pose(0.0, 0.0, math.pi / 2), max_lanes=32, points=5)
    assert lanes.shape == (32, 5, 2) and mask.sum() == 8 and not lanes[8:].any()
    # lane 1 runs east from (12, 1.8): for an ego facing north that is to the right (y < 0)
    first = next(l for l in inter.lanes if l.lane_id == 1)
    (x0, y0) = first.nodes_m[0]
    found = [j for j in range(8) if np.allclose(lanes[j, 0], (y0, -x0), atol=1e-3)]
    assert found and np.allclose(lanes[found[0], -1], (first.nodes_m[-1][1], -first.nodes_m[-1][0]), atol=1e-3)
