"""Many SDSM DetectedObjects' J2735 values from columns (one array per member), in one
vectorised pass: the send path's fast equivalent of
``[sdsm.object_to_j2735(o, content) for o in objects]``.

An RSU writes ~20 objects per message and every object's ~15 members went through
:mod:`coopdrive.v2x.units` one Python call at a time (each with its own finiteness
check). Here each member is converted for all objects at once with the same float64
operations (so the integers are the same, bit for bit: a test compares both on
seeded random tracks and on the edge cases of every rounding), and the per-object
dicts are built only at the end.

Like the codec's fast paths this only ever *accepts*: :func:`objects_to_j2735` returns
None when any value is not finite, out of its J2735 range where it does not
saturate, a negative sigma, or an id / class the scalar path would reject; the caller
then takes the scalar path (:func:`coopdrive.v2x.sdsm.object_to_j2735`), which raises
the :class:`~coopdrive.v2x.errors.V2XValueError` naming the object and field exactly
as before.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from coopdrive.v2x import units as U
from coopdrive.v2x.messages import ObjectClass
from coopdrive.v2x.sdsm import _OBJ_TYPE, _VRU_TYPE, _level

_RAD_TO_DEG = 180.0 / math.pi  # the factor math.degrees multiplies by (CPython's radToDeg)


class _NotPlain(Exception):
    """A value the scalar path must see (it raises the error that names it)."""


def _round_half_away(q: np.ndarray) -> np.ndarray:
    """Element-wise :func:`coopdrive.v2x.units.round_half_away` (float64 in, float64 out)."""
    return np.where(q >= 0, np.floor(q + 0.5), -np.floor(-q + 0.5))


def _quantities(rows: list[tuple[U.Quantity, np.ndarray, np.ndarray | None]]) -> list[list[int]]:
    """Element-wise ``q.to_j2735`` of each (quantity, (N,) values, rows used or None for
    all) in one pass, as Python ints (unused rows give 0); raises _NotPlain where the
    scalar path raises on a used row (not finite, beyond a non-saturating end)."""
    if not rows:
        return []
    x = np.stack([v if used is None else np.where(used, v, 0.0) for _, v, used in rows])  # (K, N)
    if not np.isfinite(x).all():
        raise _NotPlain
    q = [r[0] for r in rows]
    v = _round_half_away(x / np.array([[r.step] for r in q]))
    lo = np.array([[r.lo] for r in q], dtype=np.float64)
    hi = np.array([[r.hi] for r in q], dtype=np.float64)
    v = np.clip(v, np.where([[r.saturate_lo] for r in q], lo, -np.inf),
                np.where([[r.saturate_hi] for r in q], hi, np.inf))
    if not ((v >= lo) & (v <= hi)).all():
        raise _NotPlain
    return v.astype(np.int64).tolist()


def _heading(theta: np.ndarray) -> np.ndarray:
    """Element-wise :func:`coopdrive.v2x.units.heading_to_j2735` of finite angles [rad]."""
    if not np.isfinite(theta).all():
        raise _NotPlain
    deg = np.mod(90.0 - theta * _RAD_TO_DEG, 360.0)
    return np.mod(_round_half_away(deg / 0.0125), U.HEADING_UNITS).astype(np.int64)


@functools.cache
def _confidence_table(scale: U.ConfidenceScale) -> tuple[np.ndarray, tuple[str, ...]]:
    """(ascending bounds, the name for each searchsorted index incl. beyond the last)."""
    bounds, index = scale._ascending
    return np.asarray(bounds, dtype=np.float64), tuple(scale.names[i] for i in index) + (scale.names[0],)


def _confidence(scale: U.ConfidenceScale, sigma: np.ndarray | None, n: int) -> list[str]:
    """Element-wise ``scale.from_sigma`` (None: every object unavailable)."""
    if sigma is None:
        return [scale.names[0]] * n
    if not (sigma >= 0).all():  # (also every NaN)
        raise _NotPlain
    bounds, names = _confidence_table(scale)
    return [names[k] for k in np.searchsorted(bounds, sigma, side="left").tolist()]


def objects_to_j2735(content: str, object_id, object_class, east_m, north_m, up_m, speed_mps,
                     heading_rad, length_m, width_m, height_m, time_offset_s, class_confidence=None,
                     pos_sigma_m=None, speed_sigma_mps=None, heading_sigma_rad=None) -> list[dict] | None:
    """DetectedObjectData values of N objects given as (N,) columns of
    :class:`~coopdrive.v2x.messages.DetectedObject` members (SI units as there; None for
    a member every object lacks; members not listed are None), at content level
    ``content``; None where the scalar path must decide (see the module docstring).
    """
    level = _level(content)
    ids = np.asarray(object_id)
    n = len(ids)
    if n == 0:
        return []

    def col(v):
        """(N,) float64 of a column or scalar; None stays None."""
        if v is None:
            return None
        a = np.asarray(v, dtype=np.float64)
        if a.size == n:
            return a.reshape(n)
        if a.size == 1:
            return np.full(n, a.item())
        raise _NotPlain  # (the scalar path reports the shape)

    try:
        if ids.dtype.kind not in "iu" or ((ids < 0) | (ids > 65535)).any():
            raise _NotPlain
        classes = [ObjectClass(c) for c in np.asarray(object_class).reshape(n).tolist()]
        if east_m is None or north_m is None:
            raise _NotPlain
        optional = [(U.OBJECT_DISTANCE, up_m), (U.SPEED, speed_mps), (U.CLASSIFICATION, class_confidence)]
        present = [(q, col(v), None) for q, v in optional if v is not None]
        size_rows, size_slots = _size_rows(level, classes, col(length_m), col(width_m), col(height_m))
        ints = iter(_quantities([(U.OBJECT_DISTANCE, col(east_m), None), (U.OBJECT_DISTANCE, col(north_m), None),
                                 (U.MEASUREMENT_TIME, col(time_offset_s), None), *present, *size_rows]))
        east, north, mtime = next(ints), next(ints), next(ints)
        up, speed, cfd = (None if v is None else next(ints) for _, v in optional)
        speed = [U.SPEED.unavailable] * n if speed is None else speed
        cfd = [0] * n if cfd is None else cfd
        sizes = _sizes(level, classes, {slot: next(ints) for slot in size_slots})
        heading = [U.HEADING_UNITS] * n if heading_rad is None else _heading(col(heading_rad)).tolist()
        time_conf = U.TIME_CONFIDENCE.names[0]
        elev_conf = U.ELEVATION_CONFIDENCE.names[0]
        pos_conf = _confidence(U.POSITION_CONFIDENCE, col(pos_sigma_m), n)
        speed_conf = _confidence(U.SPEED_CONFIDENCE, col(speed_sigma_mps), n)
        heading_conf = _confidence(U.HEADING_CONFIDENCE, col(heading_sigma_rad), n)
    except (_NotPlain, ValueError):  # ValueError: a class ObjectClass does not know
        return None
    out = []
    for i, (oid, cls) in enumerate(zip(ids.tolist(), classes)):
        pos = {"offsetX": east[i], "offsetY": north[i]}
        if level >= 1 and up is not None:
            pos["offsetZ"] = up[i]
        value: dict[str, Any] = {"detObjCommon": {
            "objType": _OBJ_TYPE[cls], "objTypeCfd": cfd[i], "objectID": oid, "measurementTime": mtime[i],
            "timeConfidence": time_conf, "pos": pos,
            "posConfidence": {"pos": pos_conf[i], "elevation": elev_conf},
            "speed": speed[i], "speedConfidence": speed_conf[i], "heading": heading[i],
            "headingConf": heading_conf[i],
        }}
        if level >= 1 and sizes[i] is not None:
            value["detObjOptData"] = sizes[i]
        out.append(value)
    return out


def _size_rows(level: int, classes: list[ObjectClass], length, width, height) -> tuple[list, list[str]]:
    """The size quantities :func:`_sizes` needs, as :func:`_quantities` rows (each only on
    the objects that carry it), and their names in that order."""
    if level < 1:
        return [], []
    sized = length is not None and width is not None
    is_vehicle = np.array([c == ObjectClass.VEHICLE for c in classes])
    is_other = np.array([c not in _VRU_TYPE and c != ObjectClass.VEHICLE for c in classes])
    wanted = [("v_width", U.VEHICLE_WIDTH, width, is_vehicle & sized),
              ("v_length", U.VEHICLE_LENGTH, length, is_vehicle & sized),
              ("v_height", U.VEHICLE_HEIGHT, height, is_vehicle),
              ("o_width", U.SIZE_VALUE, width, is_other & sized),
              ("o_length", U.SIZE_VALUE, length, is_other & sized),
              ("o_height", U.SIZE_VALUE, height, is_other & sized)]
    rows = [(name, (q, x, used)) for name, q, x, used in wanted if x is not None and used.any()]
    return [r for _, r in rows], [name for name, _ in rows]


def _sizes(level: int, classes: list[ObjectClass], ints: dict[str, list[int]]) -> list[tuple | None]:
    """Each object's detObjOptData (``sdsm._optional_data`` without attitude and vehicle
    class, which columns do not carry) from the size integers of :func:`_size_rows`;
    nothing below content level 1."""
    if level < 1:
        return [None] * len(classes)
    unavailable = U.SIZE_CONFIDENCE.names[0]
    v_width, v_length, v_height = ints.get("v_width"), ints.get("v_length"), ints.get("v_height")
    o_width, o_length, o_height = ints.get("o_width"), ints.get("o_length"), ints.get("o_height")
    out: list[tuple | None] = []
    for i, cls in enumerate(classes):
        if cls in _VRU_TYPE:
            out.append(("detVRU", {"basicType": _VRU_TYPE[cls]}))
        elif cls == ObjectClass.VEHICLE:
            veh: dict[str, Any] = {}
            if v_width is not None:
                veh["size"] = {"width": v_width[i], "length": v_length[i]}
            if v_height is not None:
                veh["height"] = v_height[i]
            if v_width is not None:
                conf = {"vehicleWidthConfidence": unavailable, "vehicleLengthConfidence": unavailable}
                if v_height is not None:
                    conf["vehicleHeightConfidence"] = unavailable
                veh["vehicleSizeConfidence"] = conf
            out.append(("detVeh", veh) if veh else None)
        elif o_width is None:
            out.append(None)
        else:
            size = {"width": o_width[i], "length": o_length[i]}
            conf = {"widthConfidence": unavailable, "lengthConfidence": unavailable}
            if o_height is not None:
                size["height"] = o_height[i]
                conf["heightConfidence"] = unavailable
            out.append(("detObst", {"obstSize": size, "obstSizeConfidence": conf}))
    return out
