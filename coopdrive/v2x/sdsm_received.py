"""A received SDSM as columns: the receive side's fast equivalent of
:func:`coopdrive.v2x.sdsm.decode_sdsm` for what the token builder reads.

An ego decodes every SDSM that reaches it, and the token builder reads ~10 members of
each object. :func:`decode_sdsm` builds a :class:`~coopdrive.v2x.messages.DetectedObject`
per object, every member through :mod:`coopdrive.v2x.units` one Python call at a time
(some 50 calls per object). :func:`receive_sdsm` instead reads the token builder's
members of every object into one integer table and converts each column for all
objects at once, with the same float64 operations as the scalar path (``v * step``,
``math.radians`` as ``x * (pi / 180)``, Python's float ``%`` as ``np.remainder``), so
the values are the scalar path's to the last bit (a test compares both on seeded
messages and on the interop recordings). The SI objects themselves are built only when
someone asks for them (:attr:`ReceivedSdsm.objects`), from the same decoded value.

Malformed frames fail in :func:`coopdrive.v2x.codec.decode`, before anything here runs,
so :func:`receive_sdsm` raises exactly the errors :func:`decode_sdsm` raises; a value the
codec validated is one the scalar conversion accepts, so nothing here raises.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple, Sequence

import numpy as np

from coopdrive.v2x import codec, units as U
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.messages import DetectedObject, ObjectClass, Sdsm, SdsmHeader
from coopdrive.v2x.sdsm import header_from_j2735, object_from_j2735

_OBJ_TYPE_CLASS = {"vehicle": ObjectClass.VEHICLE, "vru": ObjectClass.PEDESTRIAN,
                   "animal": ObjectClass.ANIMAL, "unknown": ObjectClass.UNKNOWN}
_VRU_BASIC_CLASS = {"aPEDALCYCLIST": ObjectClass.CYCLIST, "anANIMAL": ObjectClass.ANIMAL}
_ABSENT = -(1 << 62)  # a raw integer no J2735 member takes: the member was not sent
# [m] per LSB of (length, width, height) by the optional data that carries the size
_SIZE_STEPS = {"detVeh": (U.VEHICLE_LENGTH.step, U.VEHICLE_WIDTH.step, U.VEHICLE_HEIGHT.step),
               "detObst": (U.SIZE_VALUE.step,) * 3}
_NO_SIZE_STEPS = (math.nan,) * 3


class ObjectColumns(NamedTuple):
    """The token builder's members of K objects, one array each, in message order; NaN
    marks a member that was not sent or is unavailable (``None`` on a DetectedObject)."""

    object_id: list[int]  # [1] the sender's ids, Python ints (they key the token table)
    object_class: np.ndarray  # (K,) int8, ObjectClass values
    east_m: np.ndarray  # (K,) float64 [m] offset from the reference position
    north_m: np.ndarray  # (K,) float64 [m]
    up_m: np.ndarray  # (K,) float64 [m]; NaN: offsetZ not sent
    speed_mps: np.ndarray  # (K,) float64 [m/s]; NaN: unavailable
    heading_rad: np.ndarray  # (K,) float64 [rad] CCW from east, in [-pi, pi); NaN: unavailable
    time_offset_s: np.ndarray  # (K,) float64 [s] measurement time minus the time stamp
    size_m: np.ndarray  # (K, 3) float64 [m] length, width, height; NaN: not sent
    velocity_en: np.ndarray  # (K, 2) float64 [m/s] DetectedObject.velocity_en (0 if unknown)

    @staticmethod
    def of_objects(objects: Sequence[DetectedObject]) -> "ObjectColumns":
        """The columns of SI objects (an :class:`Sdsm` built by hand or by decode_sdsm)."""
        def nan(x: float | None) -> float:
            return math.nan if x is None else x

        return ObjectColumns(
            object_id=[o.object_id for o in objects],
            object_class=np.array([o.object_class for o in objects], dtype=np.int8),
            east_m=np.array([o.east_m for o in objects], dtype=np.float64),
            north_m=np.array([o.north_m for o in objects], dtype=np.float64),
            up_m=np.array([nan(o.up_m) for o in objects], dtype=np.float64),
            speed_mps=np.array([nan(o.speed_mps) for o in objects], dtype=np.float64),
            heading_rad=np.array([nan(o.heading_rad) for o in objects], dtype=np.float64),
            time_offset_s=np.array([o.time_offset_s for o in objects], dtype=np.float64),
            size_m=np.array([(nan(o.length_m), nan(o.width_m), nan(o.height_m)) for o in objects],
                            dtype=np.float64).reshape(-1, 3),
            velocity_en=np.array([o.velocity_en for o in objects], dtype=np.float64).reshape(-1, 2),
        )


def _raw_members(value: dict[str, Any]) -> tuple:
    """One validated DetectedObjectData's raw integers: objectID, class, offsetX, offsetY,
    offsetZ, speed, heading, measurementTime, length, width, height (_ABSENT: not sent),
    and the (length, width, height) LSB steps of the optional data that carries them."""
    c = value["detObjCommon"]
    pos = c["pos"]
    cls = _OBJ_TYPE_CLASS[c["objType"]]
    length = width = height = _ABSENT
    steps = _NO_SIZE_STEPS
    opt = value.get("detObjOptData")
    if opt is not None:
        name, data = opt
        if name == "detVRU":
            cls = _VRU_BASIC_CLASS.get(data.get("basicType"), cls)
        elif name == "detVeh":
            steps = _SIZE_STEPS[name]
            if "size" in data:
                length, width = data["size"]["length"], data["size"]["width"]
            height = data.get("height", _ABSENT)
        elif name == "detObst":
            steps = _SIZE_STEPS[name]
            size = data["obstSize"]
            length, width, height = size["length"], size["width"], size.get("height", _ABSENT)
    return (c["objectID"], cls, pos["offsetX"], pos["offsetY"], pos.get("offsetZ", _ABSENT), c["speed"],
            c["heading"], c["measurementTime"], length, width, height) + steps


def object_columns(values: Sequence[dict[str, Any]]) -> ObjectColumns:
    """The columns of validated J2735 DetectedObjectData values: per member the
    operation :func:`coopdrive.v2x.sdsm.object_from_j2735` applies, for all objects at once."""
    # one table of every raw integer and LSB step: the integers are far below 2**53 and
    # _ABSENT a power of two, so float64 holds each exactly
    f = np.array([_raw_members(v) for v in values], dtype=np.float64).reshape(-1, 14)  # (K, 14)
    raw = f[:, :11]  # the members, as _raw_members orders them
    steps = f[:, 11:]  # (K, 3) [m] per LSB
    sent_z = raw[:, 4] != _ABSENT
    speed = raw[:, 5] != U.SPEED.unavailable
    heading = raw[:, 6] != U.HEADING_UNITS
    # heading_from_j2735: wrap_angle(math.radians(90 - v * 0.0125)); math.radians is
    # x * (pi / 180), as np.radians, and Python's float % is np.remainder's
    theta = np.radians(90.0 - f[:, 6] * 0.0125)
    theta = (theta + math.pi) % (2.0 * math.pi) - math.pi
    heading_rad = np.where(heading, theta, math.nan)
    speed_mps = np.where(speed, f[:, 5] * U.SPEED.step, math.nan)
    sizes = raw[:, 8:11]
    size_m = np.where(sizes != _ABSENT, f[:, 8:11] * steps, math.nan)
    # DetectedObject.velocity_en, with its own math.cos and math.sin (numpy's may differ
    # in the last bit)
    velocity = [(s * math.cos(h), s * math.sin(h)) if known else (0.0, 0.0)
                for s, h, known in zip(speed_mps.tolist(), heading_rad.tolist(), (speed & heading).tolist())]
    return ObjectColumns(
        object_id=raw[:, 0].astype(np.int64).tolist(),
        object_class=raw[:, 1].astype(np.int8),
        east_m=f[:, 2] * U.OBJECT_DISTANCE.step,
        north_m=f[:, 3] * U.OBJECT_DISTANCE.step,
        up_m=np.where(sent_z, f[:, 4] * U.OBJECT_DISTANCE.step, math.nan),
        speed_mps=speed_mps,
        heading_rad=heading_rad,
        time_offset_s=f[:, 7] * U.MEASUREMENT_TIME.step,
        size_m=size_m,
        velocity_en=np.array(velocity, dtype=np.float64).reshape(-1, 2),
    )


class ReceivedSdsm:
    """An SDSM as a receiver holds it: the SI :attr:`header`, the token builder's
    :attr:`columns`, and the SI :attr:`objects` built on first use.

    Also keeps, for the last geo origin asked, its objects' positions in that origin's
    ENU frame (:meth:`world_enu`): a message stays in an inbox for several steps and its
    objects do not move between them.
    """

    __slots__ = ("header", "columns", "_values", "_objects", "_world")

    def __init__(self, header: SdsmHeader, columns: ObjectColumns, values: Sequence[dict] | None = None,
                 objects: tuple[DetectedObject, ...] | None = None):
        self.header = header
        self.columns = columns
        self._values = values  # the validated J2735 objects, until the SI objects are built
        self._objects = objects
        self._world: tuple[GeoOrigin, np.ndarray] | None = None

    @staticmethod
    def of_sdsm(msg: Sdsm) -> "ReceivedSdsm":
        return ReceivedSdsm(msg.header, ObjectColumns.of_objects(msg.objects), objects=msg.objects)

    @property
    def objects(self) -> tuple[DetectedObject, ...]:
        if self._objects is None:
            self._objects = tuple(object_from_j2735(o) for o in self._values)
            self._values = None
        return self._objects

    def sdsm(self) -> Sdsm:
        """The SI message, as :func:`coopdrive.v2x.sdsm.decode_sdsm` returns it."""
        return Sdsm(self.header, self.objects)

    def __len__(self) -> int:
        return len(self.columns.object_id)

    def world_enu(self, origin: GeoOrigin) -> np.ndarray:
        """(K, 3) east, north, up [m] of the objects in ``origin``'s ENU frame (an offsetZ
        not sent counts as 0; a reference altitude not sent as ``origin``'s)."""
        if self._world is not None and self._world[0] is origin:
            return self._world[1]
        h, c = self.header, self.columns
        ref = GeoOrigin(h.ref_lat_deg, h.ref_lon_deg, origin.alt_m if h.ref_alt_m is None else h.ref_alt_m)
        up = np.where(np.isnan(c.up_m), 0.0, c.up_m)
        world = np.stack([np.atleast_1d(a) for a in ref.enu_to_enu(origin, c.east_m, c.north_m, up)], axis=-1)
        self._world = (origin, world)
        return world


def receive_sdsm(frame: bytes) -> ReceivedSdsm:
    """The SDSM carried by a UPER MessageFrame, as columns (raises what decode_sdsm raises)."""
    _, value = codec.decode(frame, "sdsm")
    objects = value["objects"]
    return ReceivedSdsm(header_from_j2735(value), object_columns(objects), values=objects)
