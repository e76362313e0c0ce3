"""J2735 / J3224 integers <-> SI values.

Every data element is a :class:`Quantity`: an LSB step in SI units, the integer range
of real values, an optional "unavailable" code and which ends saturate (the standard
says e.g. Speed 8190 means "163.8 m/s or more"). Conversion rounds to the nearest
step (half away from zero); a value beyond a saturating end is clamped to it; a value
beyond any other end is an error naming the field. ``None`` means unavailable.

Confidences are enumerations of bounds (e.g. PositionConfidence a1m = 1 m). This
project treats the bound as a 1-sigma value: :meth:`ConfidenceScale.from_sigma` picks
the smallest bound that is not below the sigma (never claiming better than it is);
a sigma beyond the largest bound, or ``None``, is "unavailable";
:meth:`ConfidenceScale.to_sigma` returns the bound.

Angles: SI headings are radians counter-clockwise from east (the world frame); J2735
headings are 0.0125 deg units clockwise from north. :func:`heading_to_j2735` and
:func:`heading_from_j2735` are the one place that converts.
"""

from __future__ import annotations

import bisect
import functools
import math
from dataclasses import dataclass

from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.schema import enum_names

STANDARD_GRAVITY = 9.80665  # [m/s^2], the G of VerticalAcceleration


def round_half_away(x: float) -> int:
    """Round half away from zero."""
    return int(math.floor(x + 0.5)) if x >= 0 else -int(math.floor(-x + 0.5))


def _finite(x: float, field: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise V2XValueError(f"{field}: expected a number, got {type(x).__name__} {x!r}", field)
    if not math.isfinite(x):
        raise V2XValueError(f"{field}={x} is not a finite number", field)
    return float(x)


@dataclass(frozen=True)
class Quantity:
    """A J2735 data element with a linear scale."""

    name: str  # the J2735 / J3224 data element
    step: float  # [SI unit] per LSB
    lo: int  # lowest integer that is a value (not the unavailable code)
    hi: int  # highest integer that is a value
    unit: str  # the SI unit of ``step``, for messages
    unavailable: int | None = None  # the integer meaning "unavailable", if any
    saturate_lo: bool = False  # ``lo`` means "lo * step or less"
    saturate_hi: bool = False  # ``hi`` means "hi * step or more"

    def to_j2735(self, x: float | None, field: str = "") -> int:
        """The integer for SI value ``x`` (``None`` -> the unavailable code)."""
        field = field or self.name
        if x is None:
            if self.unavailable is None:
                raise V2XValueError(f"{field}: a value is required ({self.name} has no 'unavailable')", field)
            return self.unavailable
        v = round_half_away(_finite(x, field) / self.step)
        if v < self.lo:
            if self.saturate_lo:
                return self.lo
            raise self._range_error(x, field)
        if v > self.hi:
            if self.saturate_hi:
                return self.hi
            raise self._range_error(x, field)
        return v

    def from_j2735(self, v: int, field: str = "") -> float | None:
        """The SI value of integer ``v`` (None for the unavailable code)."""
        field = field or self.name
        if v == self.unavailable:
            return None
        if isinstance(v, bool) or not isinstance(v, int) or not self.lo <= v <= self.hi:
            raise V2XValueError(f"{field}={v!r} out of {self.lo}..{self.hi}", field)
        return v * self.step

    def _range_error(self, x: float, field: str) -> V2XValueError:
        return V2XValueError(
            f"{field}={x:g} {self.unit} out of {self.lo * self.step:g}..{self.hi * self.step:g} "
            f"{self.unit} ({self.name} {self.lo}..{self.hi})",
            field,
        )


DEG = math.pi / 180.0

# Positions and distances
LATITUDE = Quantity("Latitude", 1e-7, -900000000, 900000000, "deg", unavailable=900000001)
LONGITUDE = Quantity("Longitude", 1e-7, -1799999999, 1800000000, "deg", unavailable=1800000001)
ELEVATION = Quantity("Elevation", 0.1, -4095, 61439, "m", -4096, True, True)
OBJECT_DISTANCE = Quantity("ObjectDistance", 0.1, -32767, 32767, "m")
SEMI_AXIS = Quantity("SemiMajorAxisAccuracy", 0.05, 0, 254, "m", 255, saturate_hi=True)
# Kinematics
SPEED = Quantity("Speed", 0.02, 0, 8190, "m/s", 8191, saturate_hi=True)
ACCELERATION = Quantity("Acceleration", 0.01, -2000, 2000, "m/s^2", 2001, True, True)
VERTICAL_ACCELERATION = Quantity(
    "VerticalAcceleration", 0.02 * STANDARD_GRAVITY, -126, 127, "m/s^2", -127, True, True
)
YAW_RATE = Quantity("YawRate", 0.01 * DEG, -32767, 32767, "rad/s")
ANGULAR_RATE = Quantity("PitchRate", 0.01 * DEG, -32767, 32767, "rad/s")
STEERING_ANGLE = Quantity("SteeringWheelAngle", 1.5 * DEG, -126, 126, "rad", 127, True, True)
PITCH = Quantity("PitchDetected", 0.0125 * DEG, -7200, 7200, "rad")
ROLL = Quantity("RollDetected", 0.0125 * DEG, -14400, 14400, "rad")
YAW = Quantity("YawDetected", 0.0125 * DEG, -14400, 14400, "rad")
# Sizes
VEHICLE_WIDTH = Quantity("VehicleWidth", 0.01, 0, 1023, "m")
VEHICLE_LENGTH = Quantity("VehicleLength", 0.01, 0, 4095, "m")
VEHICLE_HEIGHT = Quantity("VehicleHeight", 0.05, 0, 127, "m")
SIZE_VALUE = Quantity("SizeValue", 0.1, 0, 1023, "m")
ATTACHMENT_RADIUS = Quantity("AttachmentRadius", 0.1, 0, 200, "m")
LANE_WIDTH = Quantity("LaneWidth", 0.01, 0, 32767, "m")
NODE_OFFSET = 0.01  # [m] per LSB of every Offset-B* of a MAP node
# Time
MEASUREMENT_TIME = Quantity("MeasurementTimeOffset", 0.001, -1500, 1500, "s")
DSECOND = Quantity("DSecond", 0.001, 0, 60999, "s", unavailable=65535)  # 60000.. = leap second
# Percent
CLASSIFICATION = Quantity("ClassificationConfidence", 0.01, 0, 100, "")


def classification_from_j2735(v: int, field: str = "objTypeCfd") -> float | None:
    """[0, 1] from ClassificationConfidence percent; 101 (beyond 100 %) is read as unavailable."""
    return None if v == 101 else CLASSIFICATION.from_j2735(v, field)


def classification_to_j2735(p: float | None, field: str = "objTypeCfd") -> int:
    """ClassificationConfidence percent from a probability in [0, 1] (None -> 0)."""
    return 0 if p is None else CLASSIFICATION.to_j2735(p, field)


# --------------------------------------------------------------------------- angles
HEADING_UNITS = 28800  # 360 deg / 0.0125 deg; also the "unavailable" code of Heading
ORIENTATION_UNITS = 65535  # SemiMajorAxisOrientation: 360/65535 deg per LSB, 65535 = unavailable


def wrap_angle(theta: float) -> float:
    """``theta`` wrapped to [-pi, pi)."""
    return (theta + math.pi) % (2.0 * math.pi) - math.pi


def heading_to_j2735(theta_rad: float | None, field: str = "heading") -> int:
    """J2735 Heading (0.0125 deg, clockwise from north) of a world heading
    (radians, counter-clockwise from east); None -> 28800 (unavailable)."""
    if theta_rad is None:
        return HEADING_UNITS
    deg = (90.0 - math.degrees(_finite(theta_rad, field))) % 360.0
    return round_half_away(deg / 0.0125) % HEADING_UNITS


def heading_from_j2735(v: int, field: str = "heading") -> float | None:
    """World heading (radians CCW from east, in [-pi, pi)) of J2735 Heading ``v``."""
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= HEADING_UNITS:
        raise V2XValueError(f"{field}={v!r} out of 0..{HEADING_UNITS}", field)
    if v == HEADING_UNITS:
        return None
    return wrap_angle(math.radians(90.0 - v * 0.0125))


def orientation_to_j2735(theta_rad: float | None, field: str = "orientation") -> int:
    """SemiMajorAxisOrientation (360/65535 deg, clockwise from north) of a world angle."""
    if theta_rad is None:
        return ORIENTATION_UNITS
    deg = (90.0 - math.degrees(_finite(theta_rad, field))) % 360.0
    return round_half_away(deg * ORIENTATION_UNITS / 360.0) % ORIENTATION_UNITS


def orientation_from_j2735(v: int, field: str = "orientation") -> float | None:
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= ORIENTATION_UNITS:
        raise V2XValueError(f"{field}={v!r} out of 0..{ORIENTATION_UNITS}", field)
    if v == ORIENTATION_UNITS:
        return None
    return wrap_angle(math.radians(90.0 - v * 360.0 / ORIENTATION_UNITS))


def longitude_to_j2735(lon_deg: float | None, field: str = "long") -> int:
    """Longitude in 1e-7 deg; the longitude is first wrapped to (-180, 180]."""
    if lon_deg is None:
        return LONGITUDE.to_j2735(None, field)
    lon = (_finite(lon_deg, field) + 180.0) % 360.0 - 180.0
    v = round_half_away(lon / 1e-7)
    return 1800000000 if v <= -1800000000 else v


# --------------------------------------------------------------------------- confidences
@dataclass(frozen=True)
class ConfidenceScale:
    """A J2735 confidence enumeration: index 0 is unavailable, index i >= 1 a bound."""

    type_name: str  # the ASN.1 ENUMERATED type
    bounds: tuple[float, ...]  # [SI unit] bound of indices 1..n
    unit: str

    # The lookups below are computed once per scale (cached_property writes the
    # instance's __dict__ directly, which a frozen dataclass allows): these run for
    # every confidence of every object sent and received.
    @functools.cached_property
    def names(self) -> tuple[str, ...]:
        return enum_names(self.type_name)

    @functools.cached_property
    def _ascending(self) -> tuple[list[float], list[int]]:
        """The bounds in ascending order and their indices (the first index among equal bounds)."""
        pairs = sorted((bound, i) for i, bound in enumerate(self.bounds, start=1))
        return [b for b, _ in pairs], [i for _, i in pairs]

    @functools.cached_property
    def _bound_of(self) -> dict[str, float | None]:
        return {name: (None if i == 0 else self.bounds[i - 1]) for i, name in enumerate(self.names)}

    def from_sigma(self, sigma: float | None, field: str = "") -> str:
        """The enumeration name for a 1-sigma value (None -> unavailable): the smallest
        bound that is not below ``sigma``."""
        if sigma is None:
            return self.names[0]
        sigma = _finite(sigma, field or self.type_name)
        if sigma < 0:
            raise V2XValueError(f"{field or self.type_name}={sigma:g} {self.unit} is negative", field)
        bounds, index = self._ascending
        k = bisect.bisect_left(bounds, sigma)
        return self.names[index[k] if k < len(bounds) else 0]

    def to_sigma(self, name: str, field: str = "") -> float | None:
        """The bound of enumeration ``name`` (None for unavailable)."""
        try:
            return self._bound_of[name]
        except (KeyError, TypeError):  # TypeError: an unhashable value
            raise V2XValueError(f"{field or self.type_name}={name!r} is not one of {', '.join(self.names)}",
                                field) from None


_DISTANCE_BOUNDS = (500, 200, 100, 50, 20, 10, 5, 2, 1, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01)
POSITION_CONFIDENCE = ConfidenceScale("PositionConfidence", _DISTANCE_BOUNDS, "m")
ELEVATION_CONFIDENCE = ConfidenceScale("ElevationConfidence", _DISTANCE_BOUNDS, "m")
TIME_CONFIDENCE = ConfidenceScale(
    "TimeConfidence",
    (100, 50, 20, 10, 2, 1, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.002, 0.001)
    + tuple(m * 10.0 ** -e for e in range(4, 12) for m in (5, 2, 1)),
    "s",
)
SPEED_CONFIDENCE = ConfidenceScale("SpeedConfidence", (100, 10, 5, 1, 0.1, 0.05, 0.01), "m/s")
HEADING_CONFIDENCE = ConfidenceScale(
    "HeadingConfidence", tuple(d * DEG for d in (10, 5, 1, 0.1, 0.05, 0.01, 0.0125)), "rad"
)
ACCELERATION_CONFIDENCE = ConfidenceScale(
    "AccelerationConfidence", (100, 10, 5, 1, 0.1, 0.05, 0.01), "m/s^2"
)
YAW_RATE_CONFIDENCE = ConfidenceScale(
    "YawRateConfidence", tuple(d * DEG for d in (100, 10, 5, 1, 0.1, 0.05, 0.01)), "rad/s"
)
ANGULAR_RATE_CONFIDENCE = ConfidenceScale(
    "PitchRateConfidence", tuple(d * DEG for d in (100, 10, 5, 1, 0.1, 0.05, 0.01)), "rad/s"
)
SIZE_CONFIDENCE = ConfidenceScale(
    "SizeValueConfidence", (100, 50, 20, 10, 5, 2, 1, 0.5, 0.2, 0.1, 0.05, 0.02, 0.01), "m"
)
