"""Representative messages for size reports, benchmarks and tests.

UPER sizes of SDSM and BSM values do not depend on the values (every member has a
fixed width once its presence is fixed), so these samples give exact per-message
sizes; JSON sizes depend on the digits and are representative of an urban scene
(objects within 100 m of the RSU, speeds up to 15 m/s).
"""

from __future__ import annotations

import math
from datetime import datetime, timezone

from coopdrive.v2x.messages import (
    Acceleration4Way, Attitude, Bsm, DetectedObject, MapConnection, MapIntersection, MapLane,
    MapMessage, ObjectClass, Sdsm, SdsmHeader,
)

SAMPLE_TIME = datetime(2024, 6, 1, 12, 0, 7, 250000, tzinfo=timezone.utc)
_MIX = (ObjectClass.VEHICLE, ObjectClass.PEDESTRIAN, ObjectClass.CYCLIST, ObjectClass.VEHICLE)


def sample_object(i: int, object_class: ObjectClass = ObjectClass.VEHICLE) -> DetectedObject:
    """Object ``i`` of a representative scene, with every member this project can send."""
    size = {ObjectClass.VEHICLE: (4.6, 1.85, 1.5), ObjectClass.PEDESTRIAN: (0.5, 0.5, 1.75),
            ObjectClass.CYCLIST: (1.8, 0.6, 1.7)}.get(object_class, (1.0, 0.8, 0.9))
    return DetectedObject(
        object_id=100 + i,
        object_class=object_class,
        east_m=round(-60.0 + 7.3 * i, 1),
        north_m=round(35.0 - 4.1 * i, 1),
        up_m=0.4,
        speed_mps=round(2.0 + 0.8 * i, 2),
        heading_rad=round(-math.pi + 0.41 * i, 4),
        length_m=size[0], width_m=size[1], height_m=size[2],
        time_offset_s=-0.05 - 0.01 * (i % 5),
        class_confidence=0.9,
        pos_sigma_m=0.3, up_sigma_m=0.5, speed_sigma_mps=0.4, heading_sigma_rad=math.radians(2.0),
        time_sigma_s=0.01, length_sigma_m=0.3, width_sigma_m=0.15, height_sigma_m=0.2,
        accel=Acceleration4Way(long_mps2=0.6, lat_mps2=-0.2, vert_mps2=0.0, yaw_rate_rps=0.05,
                               long_sigma_mps2=0.5, lat_sigma_mps2=0.5, vert_sigma_mps2=1.0,
                               yaw_rate_sigma_rps=math.radians(1.0)),
        attitude=Attitude(0.0, 0.0, 0.0) if object_class == ObjectClass.VEHICLE else None,
        vehicle_class=11 if object_class == ObjectClass.VEHICLE else None,
    )


def sample_sdsm(n_objects: int = 16, mix: str = "vehicles") -> Sdsm:
    """An RSU's SDSM with ``n_objects`` objects: all vehicles, or a mixed scene."""
    classes = _MIX if mix == "mixed" else (ObjectClass.VEHICLE,)
    header = SdsmHeader(
        msg_count=7, source_id=b"RSU1", time_utc=SAMPLE_TIME,
        ref_lat_deg=42.2808256, ref_lon_deg=-83.7430378, ref_alt_m=256.3,
        semi_major_m=0.05, semi_minor_m=0.05, orientation_rad=None, elevation_sigma_m=0.1,
    )
    objs = tuple(sample_object(i, classes[i % len(classes)]) for i in range(n_objects))
    return Sdsm(header, objs)


def sample_bsm() -> Bsm:
    """An ego's Basic Safety Message core data."""
    return Bsm(
        msg_count=12, temp_id=b"EGO0", sec_mark_s=7.25, lat_deg=42.2809131, lon_deg=-83.7432077,
        elev_m=256.1, speed_mps=11.3, heading_rad=math.radians(95.0), length_m=4.7, width_m=1.9,
        semi_major_m=1.5, semi_minor_m=1.0, orientation_rad=math.radians(90.0),
        transmission="forwardGears", steering_rad=math.radians(-3.0),
        accel=Acceleration4Way(long_mps2=0.4, lat_mps2=0.1, vert_mps2=0.0, yaw_rate_rps=0.02),
        wheel_brakes=(False, False, False, False), traction="off", abs="off", scs="on",
        brake_boost="off", aux_brakes="off",
    )


def sample_map(lanes: int = 16, nodes: int = 3, connections: int = 2) -> MapMessage:
    """A four-armed intersection with ``lanes`` lanes of ``nodes`` nodes each."""
    out = []
    for i in range(lanes):
        arm = i % 4
        angle = arm * math.pi / 2
        offset = 1.8 + 3.6 * (i // 4)
        ux, uy = math.cos(angle), math.sin(angle)
        pts = tuple(
            (round(ux * (12.0 + 25.0 * k) - uy * offset, 2), round(uy * (12.0 + 25.0 * k) + ux * offset, 2))
            for k in range(nodes)
        )
        conns = tuple(
            MapConnection(lane_id=1 + (i + 3 + 4 * j) % lanes, maneuvers=("maneuverStraightAllowed",),
                          signal_group=2 * arm + 2, connection_id=j + 1)
            for j in range(connections)
        )
        out.append(MapLane(lane_id=i + 1, nodes_m=pts, ingress=i % 8 < 4, egress=i % 8 >= 4,
                           ingress_approach=arm + 1 if i % 8 < 4 else None,
                           egress_approach=arm + 1 if i % 8 >= 4 else None,
                           connections=conns if i % 8 < 4 else ()))
    inter = MapIntersection(intersection_id=1201, revision=3, ref_lat_deg=42.2808256,
                            ref_lon_deg=-83.7430378, ref_alt_m=256.3, lanes=tuple(out),
                            lane_width_m=3.6, speed_limits=(("vehicleMaxSpeed", 13.4),))
    return MapMessage(revision=3, intersections=(inter,), layer_type="intersectionData", layer_id=1)
