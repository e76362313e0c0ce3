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


def _finite(x: np.ndarray) -> np.ndarray:
    if not np.isfinite(x).all():
        raise _NotPlain
    return x


def _quantity(q: U.Quantity, x: np.ndarray) -> np.ndarray:
    """Element-wise ``q.to_j2735`` of finite values, as int64; raises _NotPlain where the
    scalar path raises (beyond a non-saturating end)."""
    v = _round_half_away(_finite(x) / q.step)
    if q.saturate_lo:
        v = np.maximum(v, q.lo)
    if q.saturate_hi:
        v = np.minimum(v, q.hi)
    if not ((v >= q.lo) & (v <= q.hi)).all():
        raise _NotPlain
    return v.astype(np.int64)


def _heading(theta: np.ndarray) -> np.ndarray:
    """Element-wise :func:`coopdrive.v2x.units.heading_to_j2735` of finite angles [rad]."""
    deg = np.mod(90.0 - _finite(theta) * _RAD_TO_DEG, 360.0)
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
    if (_finite(sigma) < 0).any():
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
        east, north, up = (_quantity(U.OBJECT_DISTANCE, col(a)).tolist() if a is not None else None
                           for a in (east_m, north_m, up_m))
        if east is None or north is None:
            raise _NotPlain
        speed = ([U.SPEED.unavailable] * n if speed_mps is None
                 else _quantity(U.SPEED, col(speed_mps)).tolist())
        heading = [U.HEADING_UNITS] * n if heading_rad is None else _heading(col(heading_rad)).tolist()
        cfd = [0] * n if class_confidence is None else _quantity(U.CLASSIFICATION, col(class_confidence)).tolist()
        mtime = _quantity(U.MEASUREMENT_TIME, col(time_offset_s)).tolist()
        time_conf = U.TIME_CONFIDENCE.names[0]
        elev_conf = U.ELEVATION_CONFIDENCE.names[0]
        pos_conf = _confidence(U.POSITION_CONFIDENCE, col(pos_sigma_m), n)
        speed_conf = _confidence(U.SPEED_CONFIDENCE, col(speed_sigma_mps), n)
        heading_conf = _confidence(U.HEADING_CONFIDENCE, col(heading_sigma_rad), n)
        sizes = _sizes(level, classes, col(length_m), col(width_m), col(height_m))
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


def _sizes(level: int, classes: list[ObjectClass], length, width, height) -> list[tuple | None]:
    """Each object's detObjOptData (``sdsm._optional_data`` without attitude and vehicle
    class, which columns do not carry); nothing below content level 1."""
    n = len(classes)
    if level < 1:
        return [None] * n
    sized = length is not None and width is not None
    is_vehicle = np.array([c == ObjectClass.VEHICLE for c in classes])
    is_other = np.array([c not in _VRU_TYPE and c != ObjectClass.VEHICLE for c in classes])
    unavailable = U.SIZE_CONFIDENCE.names[0]

    def where(q: U.Quantity, x, rows: np.ndarray) -> list[int] | None:
        """``q`` of ``x`` on ``rows`` only (other rows' values need not be in its range)."""
        if x is None or not rows.any():
            return None
        return _quantity(q, np.where(rows, x, 0.0)).tolist()

    v_width, v_length = (where(q, x, is_vehicle & sized) for q, x in
                         ((U.VEHICLE_WIDTH, width), (U.VEHICLE_LENGTH, length)))
    v_height = where(U.VEHICLE_HEIGHT, height, is_vehicle)
    o_width, o_length, o_height = (where(U.SIZE_VALUE, x, is_other & sized) for x in (width, length, height))
    out: list[tuple | None] = []
    for i, cls in enumerate(classes):
        if cls in _VRU_TYPE:
            out.append(("detVRU", {"basicType": _VRU_TYPE[cls]}))
        elif cls == ObjectClass.VEHICLE:
            veh: dict[str, Any] = {}
            if sized:
                veh["size"] = {"width": v_width[i], "length": v_length[i]}
            if v_height is not None:
                veh["height"] = v_height[i]
            if sized:
                conf = {"vehicleWidthConfidence": unavailable, "vehicleLengthConfidence": unavailable}
                if v_height is not None:
                    conf["vehicleHeightConfidence"] = unavailable
                veh["vehicleSizeConfidence"] = conf
            out.append(("detVeh", veh) if veh else None)
        elif not sized:
            out.append(None)
        else:
            size = {"width": o_width[i], "length": o_length[i]}
            conf = {"widthConfidence": unavailable, "lengthConfidence": unavailable}
            if o_height is not None:
                size["height"] = o_height[i]
                conf["heightConfidence"] = unavailable
            out.append(("detObst", {"obstSize": size, "obstSizeConfidence": conf}))
    return out
