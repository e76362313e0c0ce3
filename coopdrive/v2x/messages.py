"""SI-unit contents of the V2X messages: what an SDSM, a BSM and a MAP carry, in the
project's conventions (metres, seconds, radians; headings counter-clockwise from east;
ENU offsets x east, y north, z up). ``None`` means "not available / not sent".

The codec alone converts these to J2735 integers (:mod:`coopdrive.v2x.sdsm`,
:mod:`coopdrive.v2x.bsm`, :mod:`coopdrive.v2x.mapdata`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime

from coopdrive.sim.truth import ObjectClass

__all__ = [
    "ObjectClass", "Acceleration4Way", "Attitude", "DetectedObject", "SdsmHeader", "Sdsm",
    "Bsm", "MapConnection", "MapLane", "MapIntersection", "MapMessage", "OBJECT_CLASS_NAMES",
]

OBJECT_CLASS_NAMES = {c: c.name.lower() for c in ObjectClass}  # ObjectClass -> "vehicle", ...


def object_class(value: ObjectClass | int | str) -> ObjectClass:
    """An :class:`ObjectClass` from itself, its number or its lower-case name."""
    if isinstance(value, str):
        try:
            return ObjectClass[value.upper()]
        except KeyError:
            names = ", ".join(OBJECT_CLASS_NAMES.values())
            raise ValueError(f"object class {value!r} is not one of {names}") from None
    return ObjectClass(value)


@dataclass(frozen=True)
class Acceleration4Way:
    """Accelerations in the object's own frame and its yaw rate (J2735 AccelerationSet4Way)."""

    long_mps2: float | None = None  # [m/s^2] along the heading; None: unavailable
    lat_mps2: float | None = None  # [m/s^2] to the left (J2735 counts to the right; the codec flips it)
    vert_mps2: float | None = None  # [m/s^2] up; None: unavailable
    yaw_rate_rps: float = 0.0  # [rad/s] counter-clockwise positive (J2735: clockwise; no "unavailable")
    long_sigma_mps2: float | None = None  # [m/s^2] 1-sigma of long_mps2
    lat_sigma_mps2: float | None = None  # [m/s^2] 1-sigma of lat_mps2
    vert_sigma_mps2: float | None = None  # [m/s^2] 1-sigma of vert_mps2
    yaw_rate_sigma_rps: float | None = None  # [rad/s] 1-sigma of yaw_rate_rps


@dataclass(frozen=True)
class Attitude:
    """A detected vehicle's pitch, roll and yaw (J3224 vehAttitude, 0.0125 deg steps)."""

    pitch_rad: float = 0.0  # [rad] within +-90 deg
    roll_rad: float = 0.0  # [rad] within +-180 deg
    yaw_rad: float = 0.0  # [rad] within +-180 deg


@dataclass(frozen=True)
class DetectedObject:
    """One object of an SDSM, as the sender measured it.

    Position is the offset from the message's reference position in the ENU frame at
    that position. Sizes are the box along (length) and across (width) the heading.
    Every ``*_sigma*`` is a 1-sigma value; the codec writes the J2735 confidence
    enumeration whose bound is the smallest not below it.
    """

    object_id: int  # [1] the sender's temporary id, 0..65535
    object_class: ObjectClass  # vehicle, pedestrian, cyclist, animal or unknown
    east_m: float  # [m] offset east of the reference position, |x| <= 3276.7
    north_m: float  # [m] offset north of the reference position
    up_m: float | None = None  # [m] offset up; None: not sent (offsetZ absent)
    speed_mps: float | None = None  # [m/s] ground speed; None: unavailable
    heading_rad: float | None = None  # [rad] counter-clockwise from east; None: unavailable
    length_m: float | None = None  # [m] None: not sent
    width_m: float | None = None  # [m]
    height_m: float | None = None  # [m]
    time_offset_s: float = 0.0  # [s] measurement time minus the message time stamp, within +-1.5 s
    class_confidence: float | None = None  # [1] in [0, 1]; None: 0 %
    pos_sigma_m: float | None = None  # [m] horizontal position 1-sigma
    up_sigma_m: float | None = None  # [m] vertical position 1-sigma
    speed_sigma_mps: float | None = None  # [m/s]
    heading_sigma_rad: float | None = None  # [rad]
    time_sigma_s: float | None = None  # [s] of the measurement time
    length_sigma_m: float | None = None  # [m]
    width_sigma_m: float | None = None  # [m]
    height_sigma_m: float | None = None  # [m]
    speed_up_mps: float | None = None  # [m/s] vertical speed magnitude (J3224 speedZ); None: not sent
    speed_up_sigma_mps: float | None = None  # [m/s]
    accel: Acceleration4Way | None = None  # None: not sent
    attitude: Attitude | None = None  # vehicles only; None: not sent
    vehicle_class: int | None = None  # J2735 BasicVehicleClass 0..255 (vehicles only)

    def __post_init__(self) -> None:
        if not isinstance(self.object_class, ObjectClass):
            object.__setattr__(self, "object_class", object_class(self.object_class))

    @property
    def velocity_en(self) -> tuple[float, float]:
        """[m/s] (east, north) velocity, assuming motion along the heading (0 if unknown)."""
        if self.speed_mps is None or self.heading_rad is None:
            return 0.0, 0.0
        return self.speed_mps * math.cos(self.heading_rad), self.speed_mps * math.sin(self.heading_rad)


@dataclass(frozen=True)
class SdsmHeader:
    """The header of an SDSM: who sent it, when, and from which reference position."""

    msg_count: int  # [1] 0..127, wraps
    source_id: bytes  # 4-byte temporary id of the sender
    time_utc: datetime | None  # message time stamp, ms resolution; None: not sent / incomplete
    ref_lat_deg: float  # [deg] reference position (the sender's surveyed position)
    ref_lon_deg: float  # [deg]
    ref_alt_m: float | None = None  # [m] ellipsoidal height; None: not sent
    equipment_type: str = "rsu"  # unknown, rsu, obu or vru
    semi_major_m: float | None = None  # [m] 1-sigma semi-major axis of refPos error; None: unavailable
    semi_minor_m: float | None = None  # [m]
    orientation_rad: float | None = None  # [rad] of the semi-major axis, CCW from east; None: unavailable
    elevation_sigma_m: float | None = None  # [m] refPosElConf; None: not sent
    utc_offset_min: int | None = None  # [min] DDateTime offset (local time = UTC + offset); None: not sent


@dataclass(frozen=True)
class Sdsm:
    """A Sensor Data Sharing Message in SI units."""

    header: SdsmHeader
    objects: tuple[DetectedObject, ...]  # 1..256 objects


@dataclass(frozen=True)
class Bsm:
    """The core data of a Basic Safety Message (the sender's own state) in SI units."""

    msg_count: int  # [1] 0..127
    temp_id: bytes  # 4-byte temporary id
    sec_mark_s: float | None  # [s] within the minute, ms resolution; None: unavailable
    lat_deg: float | None  # [deg] None: unavailable
    lon_deg: float | None  # [deg]
    elev_m: float | None  # [m] None: unavailable
    speed_mps: float | None  # [m/s]
    heading_rad: float | None  # [rad] counter-clockwise from east
    length_m: float  # [m] vehicle length
    width_m: float  # [m] vehicle width
    semi_major_m: float | None = None  # [m] 1-sigma position accuracy; None: unavailable
    semi_minor_m: float | None = None  # [m]
    orientation_rad: float | None = None  # [rad] CCW from east
    transmission: str = "unavailable"  # J2735 TransmissionState name
    steering_rad: float | None = None  # [rad] steering-wheel angle, positive to the left (J2735: right)
    accel: Acceleration4Way = Acceleration4Way()  # longitudinal, lateral, vertical, yaw rate
    wheel_brakes: tuple[bool, bool, bool, bool] | None = None  # (LF, LR, RF, RR) applied; None: unavailable
    traction: str = "unavailable"  # TractionControlStatus name
    abs: str = "unavailable"  # AntiLockBrakeStatus name
    scs: str = "unavailable"  # StabilityControlStatus name
    brake_boost: str = "unavailable"  # BrakeBoostApplied name
    aux_brakes: str = "unavailable"  # AuxiliaryBrakeStatus name


@dataclass(frozen=True)
class MapConnection:
    """Where a lane leads (J2735 Connection)."""

    lane_id: int  # [1] the connecting lane, 0..255
    maneuvers: tuple[str, ...] = ()  # AllowedManeuvers bit names; () with ``has_maneuver`` False: absent
    signal_group: int | None = None  # [1] 0..255
    connection_id: int | None = None  # [1] 0..255
    has_maneuver: bool = True  # whether the maneuver bit string is sent


@dataclass(frozen=True)
class MapLane:
    """A generic lane: its centre-line nodes and connections."""

    lane_id: int  # [1] 0..255
    nodes_m: tuple[tuple[float, float], ...]  # [m] centre-line points, ENU offsets from the refPoint
    kind: str = "vehicle"  # LaneTypeAttributes alternative: vehicle, crosswalk, bikeLane, ...
    ingress: bool = True  # directionalUse ingressPath (traffic enters the intersection along it)
    egress: bool = False  # directionalUse egressPath
    ingress_approach: int | None = None  # [1] 0..15
    egress_approach: int | None = None  # [1] 0..15
    maneuvers: tuple[str, ...] | None = None  # AllowedManeuvers bit names; None: not sent
    connections: tuple[MapConnection, ...] = ()


@dataclass(frozen=True)
class MapIntersection:
    """One intersection's geometry."""

    intersection_id: int  # [1] 0..65535
    revision: int  # [1] 0..127
    ref_lat_deg: float  # [deg] the refPoint
    ref_lon_deg: float  # [deg]
    lanes: tuple[MapLane, ...]  # 1..255 lanes
    ref_alt_m: float | None = None  # [m]
    region: int | None = None  # [1] RoadRegulatorID 0..65535
    lane_width_m: float | None = None  # [m] default lane width
    speed_limits: tuple[tuple[str, float], ...] = ()  # (SpeedLimitType name, [m/s])
    name: str | None = None  # up to 63 ASCII characters


@dataclass(frozen=True)
class MapMessage:
    """A MapData message with intersection geometry."""

    revision: int  # [1] msgIssueRevision 0..127
    intersections: tuple[MapIntersection, ...]
    minute_of_year: int | None = None  # [min] timeStamp; None: not sent
    layer_type: str | None = "intersectionData"  # LayerType name; None: not sent
    layer_id: int | None = None  # [1] 0..100
