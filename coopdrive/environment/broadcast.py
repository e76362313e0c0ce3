"""What the environment's agents broadcast besides SDSMs: each ego's BSM (its own
state, so RSUs know where the egos are) and an RSU's MAP (the lane geometry).

Both are built from simulator state with the SI message types of :mod:`coopdrive.v2x`
and travel through the same :class:`~coopdrive.v2x.channel.Channel` as the SDSMs, so
their real UPER bytes are counted on the air.
"""

from __future__ import annotations

import math

import numpy as np

from coopdrive.sim.lanemap import LaneMap
from coopdrive.v2x.bsm import encode_bsm
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.mapdata import encode_map
from coopdrive.v2x.messages import Bsm, MapConnection, MapIntersection, MapLane, MapMessage

MAX_NODE_STEP_M = 300.0  # [m] longest node-to-node offset (J2735 node-XY6 reaches 327.67 m)
_MANEUVER_BIT = {"left": "maneuverLeftAllowed", "straight": "maneuverStraightAllowed",
                 "right": "maneuverRightAllowed"}


def ego_bsm(index: int, msg_count: int, time_s: float, xy: np.ndarray, heading: float, speed: float,
            length: float, width: float, origin: GeoOrigin, position_sigma_m: float) -> bytes:
    """The UPER MessageFrame of an ego's BSM core: position from its GNSS fix."""
    lat, lon, alt = origin.enu_to_geodetic(float(xy[0]), float(xy[1]), 0.0)
    bsm = Bsm(
        msg_count=msg_count % 128, temp_id=b"EGO" + bytes([index]), sec_mark_s=round(time_s % 60.0, 3),
        lat_deg=float(lat), lon_deg=float(lon), elev_m=float(alt), speed_mps=max(float(speed), 0.0),
        heading_rad=float(heading), length_m=float(length), width_m=float(width),
        semi_major_m=position_sigma_m, semi_minor_m=position_sigma_m,
    )
    return encode_bsm(bsm)


def _nodes(line: np.ndarray) -> tuple[tuple[float, float], ...]:
    """Centreline nodes with no offset longer than MAX_NODE_STEP_M."""
    out = [line[0]]
    for a, b in zip(line[:-1], line[1:]):
        pieces = max(1, math.ceil(float(np.hypot(*(b - a))) / MAX_NODE_STEP_M))
        out.extend(a + (b - a) * (k / pieces) for k in range(1, pieces + 1))
    return tuple((float(p[0]), float(p[1])) for p in out)


def map_message(lanes: LaneMap, origin: GeoOrigin, intersection_id: int = 1) -> bytes:
    """The UPER MessageFrame of a MAP describing every lane, reference point at the world
    origin (so node offsets are world coordinates)."""
    out = []
    for lane in lanes.lanes:
        connections = tuple(MapConnection(lane_id=target, maneuvers=(_MANEUVER_BIT[m],))
                            for target, m in lane.connects_to[:16])
        out.append(MapLane(
            lane_id=lane.lane_id, nodes_m=_nodes(lane.centreline), kind=lane.kind,
            ingress=lane.ingress_approach > 0, egress=lane.egress_approach > 0,
            ingress_approach=lane.ingress_approach or None, egress_approach=lane.egress_approach or None,
            connections=connections,
        ))
    speed = max(lane.speed_limit_mps for lane in lanes.lanes)
    intersection = MapIntersection(
        intersection_id=intersection_id, revision=0, ref_lat_deg=origin.lat_deg, ref_lon_deg=origin.lon_deg,
        ref_alt_m=origin.alt_m, lanes=tuple(out[:255]), lane_width_m=float(lanes.lanes[0].width_m),
        speed_limits=(("vehicleMaxSpeed", float(speed)),),
    )
    return encode_map(MapMessage(revision=0, intersections=(intersection,)))
