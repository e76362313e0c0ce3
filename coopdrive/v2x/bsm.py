"""The J2735 Basic Safety Message core: SI :class:`~coopdrive.v2x.messages.Bsm` <->
J2735 values <-> UPER bytes (37 B payload, 40 B framed).

Axes: J2735 counts lateral acceleration, yaw rate and steering-wheel angle positive to
the right / clockwise (SAE J670); the SI message counts them to the left /
counter-clockwise; the signs flip here.
"""

from __future__ import annotations

from typing import Any

from coopdrive.v2x import codec, units as U
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.messages import Acceleration4Way, Bsm

_WHEELS = 4  # LF, LR, RF, RR: bits 1..4 of BrakeAppliedStatus; bit 0 is "unavailable"


def _neg(x: float | None) -> float | None:
    return None if x is None else -x


def _wheel_bits(wheels: tuple[bool, bool, bool, bool] | None) -> tuple[bytes, int]:
    if wheels is None:
        return (bytes([0x80]), 5)
    if len(wheels) != _WHEELS:
        raise V2XValueError(f"wheel_brakes has {len(wheels)} items; allowed 4", "brakes.wheelBrakes")
    byte = sum(0x80 >> (i + 1) for i, on in enumerate(wheels) if on)
    return (bytes([byte]), 5)


def _wheels_from_bits(bits: tuple[bytes, int]) -> tuple[bool, bool, bool, bool] | None:
    byte = bits[0][0] if bits[0] else 0
    if byte & 0x80:
        return None
    return tuple(bool(byte & (0x80 >> (i + 1))) for i in range(_WHEELS))  # type: ignore[return-value]


def bsm_to_j2735(b: Bsm) -> dict[str, Any]:
    """The J2735 BasicSafetyMessage value (core data only) of ``b``."""
    if not (isinstance(b.msg_count, int) and 0 <= b.msg_count <= 127):
        raise V2XValueError(f"coreData.msgCnt={b.msg_count!r} out of 0..127", "coreData.msgCnt")
    c = "coreData"
    a = b.accel
    core = {
        "msgCnt": b.msg_count,
        "id": bytes(b.temp_id),
        "secMark": U.DSECOND.to_j2735(b.sec_mark_s, f"{c}.secMark"),
        "lat": U.LATITUDE.to_j2735(b.lat_deg, f"{c}.lat"),
        "long": U.longitude_to_j2735(b.lon_deg, f"{c}.long"),
        "elev": U.ELEVATION.to_j2735(b.elev_m, f"{c}.elev"),
        "accuracy": {
            "semiMajor": U.SEMI_AXIS.to_j2735(b.semi_major_m, f"{c}.accuracy.semiMajor"),
            "semiMinor": U.SEMI_AXIS.to_j2735(b.semi_minor_m, f"{c}.accuracy.semiMinor"),
            "orientation": U.orientation_to_j2735(b.orientation_rad, f"{c}.accuracy.orientation"),
        },
        "transmission": b.transmission,
        "speed": U.SPEED.to_j2735(b.speed_mps, f"{c}.speed"),
        "heading": U.heading_to_j2735(b.heading_rad, f"{c}.heading"),
        "angle": U.STEERING_ANGLE.to_j2735(_neg(b.steering_rad), f"{c}.angle"),
        "accelSet": {
            "long": U.ACCELERATION.to_j2735(a.long_mps2, f"{c}.accelSet.long"),
            "lat": U.ACCELERATION.to_j2735(_neg(a.lat_mps2), f"{c}.accelSet.lat"),
            "vert": U.VERTICAL_ACCELERATION.to_j2735(a.vert_mps2, f"{c}.accelSet.vert"),
            "yaw": U.YAW_RATE.to_j2735(-a.yaw_rate_rps, f"{c}.accelSet.yaw"),
        },
        "brakes": {
            "wheelBrakes": _wheel_bits(b.wheel_brakes),
            "traction": b.traction,
            "abs": b.abs,
            "scs": b.scs,
            "brakeBoost": b.brake_boost,
            "auxBrakes": b.aux_brakes,
        },
        "size": {
            "width": U.VEHICLE_WIDTH.to_j2735(b.width_m, f"{c}.size.width"),
            "length": U.VEHICLE_LENGTH.to_j2735(b.length_m, f"{c}.size.length"),
        },
    }
    return {"coreData": core}


def bsm_from_j2735(value: dict[str, Any]) -> Bsm:
    """The SI core data of a J2735 BasicSafetyMessage value (validated first)."""
    codec.validate("bsm", value)
    return _bsm_of_valid(value)


def _bsm_of_valid(value: dict[str, Any]) -> Bsm:
    """The SI core data of a value the codec has validated (decoding validates)."""
    c = value["coreData"]
    acc, a, br = c["accuracy"], c["accelSet"], c["brakes"]
    steer = U.STEERING_ANGLE.from_j2735(c["angle"])
    return Bsm(
        msg_count=c["msgCnt"],
        temp_id=bytes(c["id"]),
        sec_mark_s=U.DSECOND.from_j2735(c["secMark"], "coreData.secMark"),
        lat_deg=U.LATITUDE.from_j2735(c["lat"], "coreData.lat"),
        lon_deg=U.LONGITUDE.from_j2735(c["long"], "coreData.long"),
        elev_m=U.ELEVATION.from_j2735(c["elev"]),
        speed_mps=U.SPEED.from_j2735(c["speed"]),
        heading_rad=U.heading_from_j2735(c["heading"]),
        length_m=c["size"]["length"] * U.VEHICLE_LENGTH.step,
        width_m=c["size"]["width"] * U.VEHICLE_WIDTH.step,
        semi_major_m=U.SEMI_AXIS.from_j2735(acc["semiMajor"]),
        semi_minor_m=U.SEMI_AXIS.from_j2735(acc["semiMinor"]),
        orientation_rad=U.orientation_from_j2735(acc["orientation"]),
        transmission=c["transmission"],
        steering_rad=_neg(steer),
        accel=Acceleration4Way(
            long_mps2=U.ACCELERATION.from_j2735(a["long"]),
            lat_mps2=_neg(U.ACCELERATION.from_j2735(a["lat"])),
            vert_mps2=U.VERTICAL_ACCELERATION.from_j2735(a["vert"]),
            yaw_rate_rps=-U.YAW_RATE.from_j2735(a["yaw"]),
        ),
        wheel_brakes=_wheels_from_bits(br["wheelBrakes"]),
        traction=br["traction"], abs=br["abs"], scs=br["scs"],
        brake_boost=br["brakeBoost"], aux_brakes=br["auxBrakes"],
    )


def encode_bsm(b: Bsm) -> bytes:
    """The UPER MessageFrame carrying ``b``."""
    return codec.encode("bsm", bsm_to_j2735(b))


def decode_bsm(frame: bytes) -> Bsm:
    """The SI core data carried by a UPER MessageFrame (raises V2XError on bad bytes)."""
    _, value = codec.decode(frame, "bsm")
    return _bsm_of_valid(value)
