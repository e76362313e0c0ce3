"""The SAE J3224 Sensor Data Sharing Message: SI objects <-> J2735 values <-> bytes.
(:mod:`coopdrive.v2x.writer` turns an RSU's tracks into budget-sized messages.)

Content levels (which members each object carries; sizes are UPER bits):

========  ==================================================================  ======
level     members beyond the mandatory ones                                   vehicle
========  ==================================================================  ======
minimal   none (offsetX/Y, speed, heading, their confidences, time, class)    128
vehicle   offsetZ; detVeh size, height, size confidences (vehicles);          199
          detVRU basicType (pedestrians, cyclists); detObst size (others)
full      vehicle + speedZ (if known), accel4way and its four confidences,   318
          vehAttitude, vehicleClass and classConf
========  ==================================================================  ======

A member whose SI value is ``None`` and which has no "unavailable" code is left out.
Members the SI objects do not model (lights, vehAttitudeConfidence, vehAngVel, VRU
propulsion/attachment/radius) are read by the codec but not carried into SI objects.
Pedestrian and cyclist are told apart only by detVRU basicType, so at ``minimal`` both
decode as pedestrians. Axes: J2735 counts lateral acceleration and yaw rate positive to
the right / clockwise (SAE J670); the SI objects count them to the left /
counter-clockwise; this module flips the signs.
"""

from __future__ import annotations

from datetime import datetime, timedelta, timezone
from typing import Any

from coopdrive.v2x import codec, units as U
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.messages import (
    Acceleration4Way, Attitude, DetectedObject, ObjectClass, Sdsm, SdsmHeader,
)

CONTENT_LEVELS = ("minimal", "vehicle", "full")

_OBJ_TYPE = {
    ObjectClass.VEHICLE: "vehicle", ObjectClass.PEDESTRIAN: "vru", ObjectClass.CYCLIST: "vru",
    ObjectClass.ANIMAL: "animal", ObjectClass.UNKNOWN: "unknown",
}
_VRU_TYPE = {ObjectClass.PEDESTRIAN: "aPEDESTRIAN", ObjectClass.CYCLIST: "aPEDALCYCLIST"}


def _level(content: str) -> int:
    if content not in CONTENT_LEVELS:
        raise V2XValueError(f"content={content!r} is not one of {', '.join(CONTENT_LEVELS)}", "content")
    return CONTENT_LEVELS.index(content)


def _neg(x: float | None) -> float | None:
    return None if x is None else -x


# --------------------------------------------------------------------------- objects
def object_to_j2735(obj: DetectedObject, content: str = "full", path: str = "object") -> dict[str, Any]:
    """The J2735 DetectedObjectData value of ``obj`` at content level ``content``."""
    level = _level(content)
    c = f"{path}.detObjCommon"
    pos = {
        "offsetX": U.OBJECT_DISTANCE.to_j2735(obj.east_m, f"{c}.pos.offsetX"),
        "offsetY": U.OBJECT_DISTANCE.to_j2735(obj.north_m, f"{c}.pos.offsetY"),
    }
    if level >= 1 and obj.up_m is not None:
        pos["offsetZ"] = U.OBJECT_DISTANCE.to_j2735(obj.up_m, f"{c}.pos.offsetZ")
    if not (isinstance(obj.object_id, int) and 0 <= obj.object_id <= 65535):
        raise V2XValueError(f"{c}.objectID={obj.object_id!r} out of 0..65535", f"{c}.objectID")
    common: dict[str, Any] = {
        "objType": _OBJ_TYPE[obj.object_class],
        "objTypeCfd": U.classification_to_j2735(obj.class_confidence, f"{c}.objTypeCfd"),
        "objectID": obj.object_id,
        "measurementTime": U.MEASUREMENT_TIME.to_j2735(obj.time_offset_s, f"{c}.measurementTime"),
        "timeConfidence": U.TIME_CONFIDENCE.from_sigma(obj.time_sigma_s, f"{c}.timeConfidence"),
        "pos": pos,
        "posConfidence": {
            "pos": U.POSITION_CONFIDENCE.from_sigma(obj.pos_sigma_m, f"{c}.posConfidence.pos"),
            "elevation": U.ELEVATION_CONFIDENCE.from_sigma(obj.up_sigma_m, f"{c}.posConfidence.elevation"),
        },
        "speed": U.SPEED.to_j2735(obj.speed_mps, f"{c}.speed"),
        "speedConfidence": U.SPEED_CONFIDENCE.from_sigma(obj.speed_sigma_mps, f"{c}.speedConfidence"),
        "heading": U.heading_to_j2735(obj.heading_rad, f"{c}.heading"),
        "headingConf": U.HEADING_CONFIDENCE.from_sigma(obj.heading_sigma_rad, f"{c}.headingConf"),
    }
    if level >= 2 and obj.speed_up_mps is not None:
        common["speedZ"] = U.SPEED.to_j2735(obj.speed_up_mps, f"{c}.speedZ")
        common["speedConfidenceZ"] = U.SPEED_CONFIDENCE.from_sigma(obj.speed_up_sigma_mps, f"{c}.speedConfidenceZ")
    if level >= 2 and obj.accel is not None:
        common.update(_accel_to_j2735(obj.accel, c))
    out: dict[str, Any] = {"detObjCommon": common}
    if level >= 1:
        opt = _optional_data(obj, level, f"{path}.detObjOptData")
        if opt is not None:
            out["detObjOptData"] = opt
    return out


def _accel_to_j2735(a: Acceleration4Way, c: str) -> dict[str, Any]:
    return {
        "accel4way": {
            "long": U.ACCELERATION.to_j2735(a.long_mps2, f"{c}.accel4way.long"),
            "lat": U.ACCELERATION.to_j2735(_neg(a.lat_mps2), f"{c}.accel4way.lat"),
            "vert": U.VERTICAL_ACCELERATION.to_j2735(a.vert_mps2, f"{c}.accel4way.vert"),
            "yaw": U.YAW_RATE.to_j2735(-a.yaw_rate_rps, f"{c}.accel4way.yaw"),
        },
        "accCfdX": U.ACCELERATION_CONFIDENCE.from_sigma(a.long_sigma_mps2, f"{c}.accCfdX"),
        "accCfdY": U.ACCELERATION_CONFIDENCE.from_sigma(a.lat_sigma_mps2, f"{c}.accCfdY"),
        "accCfdZ": U.ACCELERATION_CONFIDENCE.from_sigma(a.vert_sigma_mps2, f"{c}.accCfdZ"),
        "accCfdYaw": U.YAW_RATE_CONFIDENCE.from_sigma(a.yaw_rate_sigma_rps, f"{c}.accCfdYaw"),
    }


def _optional_data(obj: DetectedObject, level: int, p: str) -> tuple[str, dict] | None:
    cls = obj.object_class
    if cls in _VRU_TYPE:
        return ("detVRU", {"basicType": _VRU_TYPE[cls]})
    sized = obj.length_m is not None and obj.width_m is not None
    if cls == ObjectClass.VEHICLE:
        p = f"{p}.detVeh"
        veh: dict[str, Any] = {}
        if level >= 2 and obj.attitude is not None:
            a = obj.attitude
            veh["vehAttitude"] = {
                "pitch": U.PITCH.to_j2735(a.pitch_rad, f"{p}.vehAttitude.pitch"),
                "roll": U.ROLL.to_j2735(a.roll_rad, f"{p}.vehAttitude.roll"),
                "yaw": U.YAW.to_j2735(a.yaw_rad, f"{p}.vehAttitude.yaw"),
            }
        if sized:
            veh["size"] = {
                "width": U.VEHICLE_WIDTH.to_j2735(obj.width_m, f"{p}.size.width"),
                "length": U.VEHICLE_LENGTH.to_j2735(obj.length_m, f"{p}.size.length"),
            }
        if obj.height_m is not None:
            veh["height"] = U.VEHICLE_HEIGHT.to_j2735(obj.height_m, f"{p}.height")
        if sized:
            conf = {
                "vehicleWidthConfidence": U.SIZE_CONFIDENCE.from_sigma(obj.width_sigma_m),
                "vehicleLengthConfidence": U.SIZE_CONFIDENCE.from_sigma(obj.length_sigma_m),
            }
            if obj.height_m is not None:
                conf["vehicleHeightConfidence"] = U.SIZE_CONFIDENCE.from_sigma(obj.height_sigma_m)
            veh["vehicleSizeConfidence"] = conf
        if level >= 2 and obj.vehicle_class is not None:
            if not (isinstance(obj.vehicle_class, int) and 0 <= obj.vehicle_class <= 255):
                raise V2XValueError(f"{p}.vehicleClass={obj.vehicle_class!r} out of 0..255", f"{p}.vehicleClass")
            veh["vehicleClass"] = obj.vehicle_class
            veh["classConf"] = U.classification_to_j2735(obj.class_confidence, f"{p}.classConf")
        return ("detVeh", veh) if veh else None
    if not sized:
        return None
    p = f"{p}.detObst.obstSize"
    size = {
        "width": U.SIZE_VALUE.to_j2735(obj.width_m, f"{p}.width"),
        "length": U.SIZE_VALUE.to_j2735(obj.length_m, f"{p}.length"),
    }
    conf = {
        "widthConfidence": U.SIZE_CONFIDENCE.from_sigma(obj.width_sigma_m),
        "lengthConfidence": U.SIZE_CONFIDENCE.from_sigma(obj.length_sigma_m),
    }
    if obj.height_m is not None:
        size["height"] = U.SIZE_VALUE.to_j2735(obj.height_m, f"{p}.height")
        conf["heightConfidence"] = U.SIZE_CONFIDENCE.from_sigma(obj.height_sigma_m)
    return ("detObst", {"obstSize": size, "obstSizeConfidence": conf})


def object_from_j2735(value: dict[str, Any]) -> DetectedObject:
    """The SI object of a (validated) J2735 DetectedObjectData value."""
    c = value["detObjCommon"]
    opt_name, opt = value.get("detObjOptData", (None, {}))
    cls = {"vehicle": ObjectClass.VEHICLE, "vru": ObjectClass.PEDESTRIAN,
           "animal": ObjectClass.ANIMAL, "unknown": ObjectClass.UNKNOWN}[c["objType"]]
    if opt_name == "detVRU":
        basic = opt.get("basicType")
        if basic == "aPEDALCYCLIST":
            cls = ObjectClass.CYCLIST
        elif basic == "anANIMAL":
            cls = ObjectClass.ANIMAL
    fields: dict[str, Any] = dict(
        object_id=c["objectID"],
        object_class=cls,
        east_m=c["pos"]["offsetX"] * U.OBJECT_DISTANCE.step,
        north_m=c["pos"]["offsetY"] * U.OBJECT_DISTANCE.step,
        up_m=c["pos"]["offsetZ"] * U.OBJECT_DISTANCE.step if "offsetZ" in c["pos"] else None,
        speed_mps=U.SPEED.from_j2735(c["speed"]) if c["speed"] != 8191 else None,
        heading_rad=U.heading_from_j2735(c["heading"]),
        time_offset_s=c["measurementTime"] * U.MEASUREMENT_TIME.step,
        class_confidence=U.classification_from_j2735(c["objTypeCfd"]),
        pos_sigma_m=U.POSITION_CONFIDENCE.to_sigma(c["posConfidence"]["pos"]),
        up_sigma_m=U.ELEVATION_CONFIDENCE.to_sigma(c["posConfidence"]["elevation"]),
        speed_sigma_mps=U.SPEED_CONFIDENCE.to_sigma(c["speedConfidence"]),
        heading_sigma_rad=U.HEADING_CONFIDENCE.to_sigma(c["headingConf"]),
        time_sigma_s=U.TIME_CONFIDENCE.to_sigma(c["timeConfidence"]),
    )
    if "speedZ" in c:
        fields["speed_up_mps"] = U.SPEED.from_j2735(c["speedZ"]) if c["speedZ"] != 8191 else None
        fields["speed_up_sigma_mps"] = U.SPEED_CONFIDENCE.to_sigma(c.get("speedConfidenceZ", "unavailable"))
    if "accel4way" in c:
        a = c["accel4way"]
        fields["accel"] = Acceleration4Way(
            long_mps2=U.ACCELERATION.from_j2735(a["long"]),
            lat_mps2=_neg(U.ACCELERATION.from_j2735(a["lat"])),
            vert_mps2=U.VERTICAL_ACCELERATION.from_j2735(a["vert"]),
            yaw_rate_rps=-U.YAW_RATE.from_j2735(a["yaw"]),
            long_sigma_mps2=U.ACCELERATION_CONFIDENCE.to_sigma(c.get("accCfdX", "unavailable")),
            lat_sigma_mps2=U.ACCELERATION_CONFIDENCE.to_sigma(c.get("accCfdY", "unavailable")),
            vert_sigma_mps2=U.ACCELERATION_CONFIDENCE.to_sigma(c.get("accCfdZ", "unavailable")),
            yaw_rate_sigma_rps=U.YAW_RATE_CONFIDENCE.to_sigma(c.get("accCfdYaw", "unavailable")),
        )
    if opt_name == "detVeh":
        if "size" in opt:
            fields["width_m"] = opt["size"]["width"] * U.VEHICLE_WIDTH.step
            fields["length_m"] = opt["size"]["length"] * U.VEHICLE_LENGTH.step
        if "height" in opt:
            fields["height_m"] = opt["height"] * U.VEHICLE_HEIGHT.step
        conf = opt.get("vehicleSizeConfidence", {})
        fields["width_sigma_m"] = U.SIZE_CONFIDENCE.to_sigma(conf.get("vehicleWidthConfidence", "unavailable"))
        fields["length_sigma_m"] = U.SIZE_CONFIDENCE.to_sigma(conf.get("vehicleLengthConfidence", "unavailable"))
        fields["height_sigma_m"] = U.SIZE_CONFIDENCE.to_sigma(conf.get("vehicleHeightConfidence", "unavailable"))
        if "vehAttitude" in opt:
            att = opt["vehAttitude"]
            fields["attitude"] = Attitude(
                pitch_rad=U.PITCH.from_j2735(att["pitch"]),
                roll_rad=U.ROLL.from_j2735(att["roll"]),
                yaw_rad=U.YAW.from_j2735(att["yaw"]),
            )
        fields["vehicle_class"] = opt.get("vehicleClass")
    elif opt_name == "detObst":
        size, conf = opt["obstSize"], opt["obstSizeConfidence"]
        fields["width_m"] = size["width"] * U.SIZE_VALUE.step
        fields["length_m"] = size["length"] * U.SIZE_VALUE.step
        fields["height_m"] = size["height"] * U.SIZE_VALUE.step if "height" in size else None
        fields["width_sigma_m"] = U.SIZE_CONFIDENCE.to_sigma(conf["widthConfidence"])
        fields["length_sigma_m"] = U.SIZE_CONFIDENCE.to_sigma(conf["lengthConfidence"])
        fields["height_sigma_m"] = U.SIZE_CONFIDENCE.to_sigma(conf.get("heightConfidence", "unavailable"))
    return DetectedObject(**fields)


# --------------------------------------------------------------------------- header
def utc_ms(t: datetime) -> datetime:
    """``t`` as timezone-aware UTC rounded to the millisecond (naive times are UTC)."""
    if t.tzinfo is None:
        t = t.replace(tzinfo=timezone.utc)
    t = t.astimezone(timezone.utc)
    ms = (t.microsecond + 500) // 1000
    return t.replace(microsecond=0) + timedelta(milliseconds=ms)


def header_to_j2735(h: SdsmHeader) -> dict[str, Any]:
    """The SDSM value without its ``objects`` member."""
    if not (isinstance(h.msg_count, int) and 0 <= h.msg_count <= 127):
        raise V2XValueError(f"msgCnt={h.msg_count!r} out of 0..127", "msgCnt")
    stamp: dict[str, int] = {}
    if h.time_utc is not None:
        t = utc_ms(h.time_utc)
        if h.utc_offset_min is not None:
            t = t + timedelta(minutes=h.utc_offset_min)
        stamp = {"year": t.year, "month": t.month, "day": t.day, "hour": t.hour,
                 "minute": t.minute, "second": t.second * 1000 + t.microsecond // 1000}
    if h.utc_offset_min is not None:
        stamp["offset"] = h.utc_offset_min
    ref: dict[str, Any] = {
        "lat": U.LATITUDE.to_j2735(h.ref_lat_deg, "refPos.lat"),
        "long": U.longitude_to_j2735(h.ref_lon_deg, "refPos.long"),
    }
    if h.ref_alt_m is not None:
        ref["elevation"] = U.ELEVATION.to_j2735(h.ref_alt_m, "refPos.elevation")
    value: dict[str, Any] = {
        "msgCnt": h.msg_count,
        "sourceID": bytes(h.source_id),
        "equipmentType": h.equipment_type,
        "sDSMTimeStamp": stamp,
        "refPos": ref,
        "refPosXYConf": {
            "semiMajor": U.SEMI_AXIS.to_j2735(h.semi_major_m, "refPosXYConf.semiMajor"),
            "semiMinor": U.SEMI_AXIS.to_j2735(h.semi_minor_m, "refPosXYConf.semiMinor"),
            "orientation": U.orientation_to_j2735(h.orientation_rad, "refPosXYConf.orientation"),
        },
    }
    if h.elevation_sigma_m is not None:
        value["refPosElConf"] = U.ELEVATION_CONFIDENCE.from_sigma(h.elevation_sigma_m, "refPosElConf")
    return value


def header_from_j2735(v: dict[str, Any]) -> SdsmHeader:
    """The SI header of a (validated) SDSM value."""
    s = v["sDSMTimeStamp"]
    time_utc = None
    if all(k in s for k in ("year", "month", "day", "hour", "minute", "second")) and s["second"] < 60000:
        try:
            local = datetime(s["year"], s["month"], s["day"], s["hour"], s["minute"],
                             s["second"] // 1000, (s["second"] % 1000) * 1000, tzinfo=timezone.utc)
            time_utc = local - timedelta(minutes=s.get("offset", 0))
        except (ValueError, OverflowError):
            time_utc = None
    ref, acc = v["refPos"], v["refPosXYConf"]
    return SdsmHeader(
        msg_count=v["msgCnt"],
        source_id=bytes(v["sourceID"]),
        time_utc=time_utc,
        ref_lat_deg=ref["lat"] * 1e-7,
        ref_lon_deg=ref["long"] * 1e-7,
        ref_alt_m=U.ELEVATION.from_j2735(ref["elevation"]) if "elevation" in ref else None,
        equipment_type=v["equipmentType"],
        semi_major_m=U.SEMI_AXIS.from_j2735(acc["semiMajor"]),
        semi_minor_m=U.SEMI_AXIS.from_j2735(acc["semiMinor"]),
        orientation_rad=U.orientation_from_j2735(acc["orientation"]),
        elevation_sigma_m=(U.ELEVATION_CONFIDENCE.to_sigma(v["refPosElConf"])
                           if "refPosElConf" in v else None),
        utc_offset_min=s.get("offset"),
    )


# --------------------------------------------------------------------------- messages
def sdsm_to_j2735(msg: Sdsm, content: str = "full") -> dict[str, Any]:
    """The J2735 SDSM value of ``msg`` (validated by the codec when encoded)."""
    value = header_to_j2735(msg.header)
    value["objects"] = [object_to_j2735(o, content, f"objects[{i}]") for i, o in enumerate(msg.objects)]
    return value


def sdsm_from_j2735(value: dict[str, Any]) -> Sdsm:
    """The SI message of a J2735 SDSM value (validated first)."""
    codec.validate("sdsm", value)
    return Sdsm(header_from_j2735(value), tuple(object_from_j2735(o) for o in value["objects"]))


def encode_sdsm(msg: Sdsm, content: str = "full") -> bytes:
    """The UPER MessageFrame carrying ``msg``."""
    return codec.encode("sdsm", sdsm_to_j2735(msg, content))


def decode_sdsm(frame: bytes) -> Sdsm:
    """The SI message carried by a UPER MessageFrame (raises V2XError on bad bytes)."""
    _, value = codec.decode(frame, "sdsm")
    return Sdsm(header_from_j2735(value), tuple(object_from_j2735(o) for o in value["objects"]))
