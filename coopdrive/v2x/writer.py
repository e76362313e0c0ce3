"""An RSU's SDSM source: reference position, message counter and clock, and the packer
that fits the highest-priority objects into a byte budget with exact UPER sizes."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Sequence

import numpy as np

from coopdrive.v2x import codec, units as U
from coopdrive.v2x.config import SdsmConfig
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.fastcheck import fast_bits
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.messages import DetectedObject, ObjectClass, SdsmHeader
from coopdrive.v2x.schema import schema
from coopdrive.v2x.sdsm import header_to_j2735, object_to_j2735, utc_ms
from coopdrive.v2x.sdsm_columns import objects_to_j2735


def sim_epoch(config: SdsmConfig) -> datetime:
    """Wall-clock UTC time of simulation time 0 (``config.epoch_utc``), timezone-aware."""
    return utc_ms(datetime.fromisoformat(config.epoch_utc))


@dataclass(frozen=True)
class Packed:
    """A frame the packer built: its bytes and which offered objects it carries."""

    frame: bytes  # the UPER MessageFrame
    items: tuple[int, ...]  # indices into the offered (priority-ordered) list


class SdsmWriter:
    """An RSU's SDSM source: fixed reference position, message counter, clock.

    ``origin`` is the scenario's geo origin; ``position_m`` the sender's world (ENU)
    position, used as refPos after J2735 quantisation (offsets are computed from the
    transmitted refPos, so a receiver reconstructs the same points).
    """

    def __init__(self, config: SdsmConfig, origin: GeoOrigin, position_m: Sequence[float],
                 source_id: bytes, msg_count: int = 0) -> None:
        if len(source_id) != 4:
            raise V2XValueError(f"sourceID has {len(source_id)} bytes; allowed 4", "sourceID")
        self.config = config
        self.origin = origin
        self.source_id = bytes(source_id)
        self.msg_count = msg_count % 128
        self.epoch = sim_epoch(config)
        e, n, *rest = position_m
        lat, lon, alt = origin.enu_to_geodetic(e, n, rest[0] if rest else 0.0)
        qlat = U.LATITUDE.to_j2735(float(lat), "refPos.lat")
        qlon = U.longitude_to_j2735(float(lon), "refPos.long")
        qalt = U.ELEVATION.to_j2735(float(alt), "refPos.elevation")
        self.ref = GeoOrigin(qlat * 1e-7, qlon * 1e-7, qalt * 0.1)

    def utc(self, now_s: float) -> datetime:
        """Wall-clock time of simulation time ``now_s``."""
        return self.epoch + timedelta(seconds=now_s)

    def offsets(self, x, y, z=0.0):
        """(east, north, up) [m] offsets from refPos of world points (arrays allowed)."""
        return self.origin.enu_to_enu(self.ref, x, y, z)

    def header(self, now_s: float) -> SdsmHeader:
        """The header of a message sent at ``now_s`` (the current message count)."""
        sigma = self.config.ref_pos_sigma_m
        return SdsmHeader(
            msg_count=self.msg_count, source_id=self.source_id, time_utc=self.utc(now_s),
            ref_lat_deg=self.ref.lat_deg, ref_lon_deg=self.ref.lon_deg, ref_alt_m=self.ref.alt_m,
            equipment_type=self.config.equipment_type, semi_major_m=sigma, semi_minor_m=sigma,
            orientation_rad=None, elevation_sigma_m=self.config.ref_elevation_sigma_m,
        )

    def objects_from_world(self, now_s: float, ids, classes, position, velocity, heading, length,
                           width, height, measured_s=None, pos_sigma_m=None, speed_sigma_mps=None,
                           heading_sigma_rad=None, class_confidence=None) -> list[DetectedObject]:
        """Detected objects from world-frame tracks (arrays of N rows, priority order kept).

        ``position`` (N, 2) or (N, 3) [m]; ``velocity`` (N, 2) [m/s] east/north (its norm
        is the speed); ``heading`` (N,) [rad] CCW from east; sizes (N,) [m];
        ``measured_s`` (N,) simulation times of the measurements (default ``now_s``);
        sigmas and class confidence: scalars or (N,) arrays, None for unavailable.
        """
        pos = np.asarray(position, dtype=np.float64).reshape(len(ids), -1)  # (N, 2|3)
        z = pos[:, 2] if pos.shape[1] > 2 else np.zeros(len(pos))
        east, north, up = (np.atleast_1d(a) for a in self.offsets(pos[:, 0], pos[:, 1], z))
        vel = np.asarray(velocity, dtype=np.float64).reshape(len(ids), 2)  # (N, 2)
        speed = np.hypot(vel[:, 0], vel[:, 1])

        n = len(ids)

        def floats(v):
            """(N,) Python floats of a scalar or array (None stays None for every row);
            ``tolist`` gives the same values as ``float()`` of each element, at once."""
            if v is None:
                return [None] * n
            return np.broadcast_to(np.asarray(v, dtype=np.float64), (n,)).tolist()

        def ints(v):
            return [int(x) for x in np.asarray(v).reshape(n).tolist()]

        east, north, up, speed = (floats(a) for a in (east, north, up, speed))
        heading, length, width, height = (floats(a) for a in (heading, length, width, height))
        measured = [now_s] * n if measured_s is None else floats(measured_s)
        conf, pos_sig, speed_sig, heading_sig = (
            floats(a) for a in (class_confidence, pos_sigma_m, speed_sigma_mps, heading_sigma_rad))
        return [
            DetectedObject(
                object_id=object_id, object_class=ObjectClass(cls),
                east_m=east[i], north_m=north[i], up_m=up[i], speed_mps=speed[i], heading_rad=heading[i],
                length_m=length[i], width_m=width[i], height_m=height[i],
                time_offset_s=measured[i] - now_s, class_confidence=conf[i],
                pos_sigma_m=pos_sig[i], speed_sigma_mps=speed_sig[i], heading_sigma_rad=heading_sig[i],
            )
            for i, (object_id, cls) in enumerate(zip(ints(ids), ints(classes)))
        ]

    def packer(self, now_s: float, objects: Sequence[DetectedObject]) -> "SdsmPacker":
        """A packer for ``objects`` (highest priority first) at time ``now_s``."""
        content = self.config.content
        return SdsmPacker(self, now_s, [object_to_j2735(o, content, f"objects[{i}]") for i, o in enumerate(objects)])

    def packer_from_world(self, now_s: float, ids, classes, position, velocity, heading, length, width,
                          height, measured_s=None, pos_sigma_m=None, speed_sigma_mps=None,
                          heading_sigma_rad=None, class_confidence=None) -> "SdsmPacker":
        """``packer(now_s, objects_from_world(now_s, ...))`` (same arguments), the same
        values converted for all tracks at once (:mod:`coopdrive.v2x.sdsm_columns`); a
        track that path does not accept sends all of them the scalar way, which names
        the bad value."""
        n = len(ids)
        pos = np.asarray(position, dtype=np.float64).reshape(n, -1)  # (N, 2|3)
        z = pos[:, 2] if pos.shape[1] > 2 else np.zeros(n)
        east, north, up = (np.atleast_1d(a) for a in self.offsets(pos[:, 0], pos[:, 1], z))
        vel = np.asarray(velocity, dtype=np.float64).reshape(n, 2)
        measured = np.full(n, float(now_s)) if measured_s is None else np.asarray(measured_s, dtype=np.float64)
        values = objects_to_j2735(
            self.config.content, np.asarray(ids).reshape(n), classes, east, north, up,
            np.hypot(vel[:, 0], vel[:, 1]), heading, length, width, height, measured - now_s,
            class_confidence, pos_sigma_m, speed_sigma_mps, heading_sigma_rad)
        if values is None:
            return self.packer(now_s, self.objects_from_world(
                now_s, ids, classes, position, velocity, heading, length, width, height, measured_s,
                pos_sigma_m, speed_sigma_mps, heading_sigma_rad, class_confidence))
        # Every member the columns write is a fixed-width field, so objects of one class
        # (the same members present) take the same bits: measured once per class.
        bits_of: dict[tuple, int | None] = {}
        bits = [bits_of[k] if k in bits_of else bits_of.setdefault(k, _object_bits(v, f"objects[{i}]"))
                for i, (k, v) in enumerate((_members(v), v) for v in values)]
        return SdsmPacker(self, now_s, values, bits)


def _members(value: dict) -> tuple:
    """The members present in a DetectedObjectData value written by the columns path
    (its class and optional data), which decide its UPER size."""
    opt = value.get("detObjOptData")
    return (value["detObjCommon"]["objType"], len(value["detObjCommon"]["pos"]),
            None if opt is None else (opt[0], tuple(opt[1])))


def _object_bits(value: dict, path: str) -> int | None:
    """UPER bits of a DetectedObjectData value; the compiled fast path for a plainly valid
    one, else the schema's walk (which names the bad field). Ranges are checked when
    the chosen objects are encoded, as for any message."""
    bits = fast_bits("DetectedObjectData", value)
    return bits if bits is not None else schema().node("DetectedObjectData").check(value, path)


class SdsmPacker:
    """Packs the highest-priority objects that fit a byte budget into one SDSM frame.

    Objects are taken in priority order; one that does not fit is skipped and smaller
    later ones may still go in; at most ``config.max_objects``. Sizes are exact: the
    UPER bit count of the header plus each object's (UPER concatenates without
    alignment), checked against the final encoding.
    """

    def __init__(self, writer: SdsmWriter, now_s: float, values: list[dict],
                 bits: list[int] | None = None) -> None:
        """``values``: the offered objects' DetectedObjectData (J2735) values, highest
        priority first (:meth:`SdsmWriter.packer` builds them from DetectedObjects);
        ``bits``: their UPER sizes where the caller knows them (else measured here)."""
        self.writer = writer
        self.content = writer.config.content
        self.values = values
        self.bits = bits if bits is not None else [_object_bits(v, f"objects[{i}]") for i, v in enumerate(values)]
        self.header_value = header_to_j2735(writer.header(now_s))
        self.header_bits = 0  # bits of the message without its objects (list length included)
        if self.values:
            one = codec.validate("sdsm", {**self.header_value, "objects": self.values[:1]})
            self.header_bits = one - self.bits[0]

    def __len__(self) -> int:
        return len(self.values)

    def frame_size(self, items: Sequence[int]) -> int:
        """Exact bytes of the frame carrying the offered objects ``items``."""
        bits = self.header_bits + sum(self.bits[i] for i in items)
        return codec.frame_bytes(codec.payload_bytes_of(bits))

    def pack(self, max_bytes: float) -> Packed | None:
        """The frame with the best objects within ``max_bytes``, or None if none fits."""
        if not self.values:
            return None
        chosen: list[int] = []
        bits = self.header_bits
        for i, b in enumerate(self.bits):
            if len(chosen) == self.writer.config.max_objects:
                break
            if codec.frame_bytes(codec.payload_bytes_of(bits + b)) <= max_bytes:
                chosen.append(i)
                bits += b
        if not chosen:
            return None
        value = {**self.header_value, "msgCnt": self.writer.msg_count,
                 "objects": [self.values[i] for i in chosen]}
        frame = codec.encode("sdsm", value)
        expected = codec.frame_bytes(codec.payload_bytes_of(bits))
        if len(frame) != expected:
            raise RuntimeError(f"SDSM size {len(frame)} B differs from the computed {expected} B")
        self.writer.msg_count = (self.writer.msg_count + 1) % 128
        return Packed(frame, tuple(chosen))
