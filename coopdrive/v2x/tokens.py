"""The planner's V2X input: 13-dim object tokens in the receiver's frame.

Each decoded SDSM object becomes

    v = [x, y, z, l, w, h, sin(theta), cos(theta), vx, vy, c_veh, c_ped, c_cyc]

in the receiver (ego) frame: x forward, y left, z up [m]; l, w, h [m]; theta the
object's heading relative to the ego's; (vx, vy) the object's ground velocity [m/s]
rotated into the ego frame; a one-hot class (animal and unknown objects have all three
zeros). The ego places objects with its *own* pose estimate (e.g. noisy GNSS), so its
pose error shows up in the tokens, as it would on a real vehicle:

    refPos + offsets (ENU at refPos) -> world ENU (pymap3d, exact) -> minus ego position,
    rotated by minus ego heading.

Rules (documented defaults):

- sizes absent from the message take :data:`CLASS_DEFAULT_SIZE` of the object's class
  (a decoded size of 0 counts as absent);
- an unavailable speed counts as 0 and an unavailable heading as the ego's heading;
- with ``extrapolate``, positions move by the velocity over the object's age
  ``now - (time stamp + measurementTime)``; a message without a complete time stamp has
  age 0; objects older than ``max_age_s`` or farther than ``max_range_m`` are dropped;
- the same (sender, objectID) seen in several messages keeps its newest measurement;
- the ``max_tokens`` nearest objects are kept, nearest first; rows after them are
  zeros with ``mask`` False.

The receiver's own echo (the RSU tracks the ego and sends it back) is recognised by
:func:`drop_self_echo`, the one home of that rule: the environment's on-board unit,
``LogDataset`` and the ``idm-v2x`` policy all call it.
"""

from __future__ import annotations

import enum
import math
from datetime import datetime
from typing import Iterable, NamedTuple

import numpy as np

from coopdrive.geometry import rotate, world_to_frame
from coopdrive.v2x.config import TokenConfig
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.messages import ObjectClass, Sdsm



class TokenFeature(enum.IntEnum):
    """Columns of an object token (``obs["v2x"]`` (M, len(TokenFeature))), receiver (ego) frame."""

    X = 0  # [m] forward of the receiver
    Y = 1  # [m] left of the receiver
    Z = 2  # [m] up, relative to the receiver
    LENGTH = 3  # [m]
    WIDTH = 4  # [m]
    HEIGHT = 5  # [m]
    SIN_HEADING = 6  # heading relative to the receiver's
    COS_HEADING = 7
    VX = 8  # [m/s] ground velocity, rotated into the receiver frame
    VY = 9  # [m/s]
    IS_VEHICLE = 10  # one-hot class; all zero for animal/unknown
    IS_PEDESTRIAN = 11
    IS_CYCLIST = 12


TOKEN_FEATURES = ("x", "y", "z", "l", "w", "h", "sin", "cos", "vx", "vy", "c_veh", "c_ped", "c_cyc")  # the paper's names
TOKEN_DIM = len(TokenFeature)  # 13

CLASS_DEFAULT_SIZE: dict[ObjectClass, tuple[float, float, float]] = {
    ObjectClass.VEHICLE: (4.5, 1.8, 1.5),  # [m] length, width, height of a passenger car
    ObjectClass.PEDESTRIAN: (0.5, 0.5, 1.7),
    ObjectClass.CYCLIST: (1.8, 0.6, 1.7),
    ObjectClass.ANIMAL: (1.2, 0.5, 1.0),
    ObjectClass.UNKNOWN: (1.0, 1.0, 1.0),
}
_ONE_HOT = {ObjectClass.VEHICLE: TokenFeature.IS_VEHICLE, ObjectClass.PEDESTRIAN: TokenFeature.IS_PEDESTRIAN,
            ObjectClass.CYCLIST: TokenFeature.IS_CYCLIST}


class ObjectTokens(NamedTuple):
    """Tokens of one receiver at one instant."""

    tokens: np.ndarray  # (M, 13) float32, nearest first, zero rows after the last object
    mask: np.ndarray  # (M,) bool, True for filled rows
    keys: tuple[tuple[bytes, int], ...]  # (sourceID, objectID) of the filled rows


def message_time_s(msg: Sdsm, epoch: datetime) -> float | None:
    """[s] simulation time of the message's time stamp (None if incomplete)."""
    if msg.header.time_utc is None:
        return None
    return (msg.header.time_utc - epoch).total_seconds()


def object_tokens(messages: Iterable[Sdsm], ego: Pose, origin: GeoOrigin, now_s: float,
                  config: TokenConfig, epoch: datetime) -> ObjectTokens:
    """Tokens of every object in ``messages`` for a receiver at pose ``ego``.

    ``origin`` is the scenario's geo origin (the world frame's); ``epoch`` the wall-clock
    time of simulation time 0 (``coopdrive.v2x.writer.sim_epoch(sdsm_config)``).
    """
    parts = [_message_rows(msg, ego, origin, now_s, config, epoch) for msg in messages if msg.objects]
    keys = [k for p in parts for k in p[0]]
    measured = np.concatenate([p[1] for p in parts]) if parts else np.zeros(0)
    table = np.concatenate([p[2] for p in parts]) if parts else np.zeros((0, TOKEN_DIM))
    newest: dict[tuple[bytes, int], int] = {}  # key -> row of its newest measurement (the first of equals)
    for j, key in enumerate(keys):
        if key not in newest or measured[j] > measured[newest[key]]:
            newest[key] = j
    order = sorted(newest.items(), key=lambda kv: (math.hypot(table[kv[1], TokenFeature.X],
                                                              table[kv[1], TokenFeature.Y]), kv[0]))
    order = order[: config.max_tokens]
    tokens = np.zeros((config.max_tokens, TOKEN_DIM), dtype=np.float32)  # (M, 13)
    mask = np.zeros(config.max_tokens, dtype=bool)  # (M,)
    tokens[: len(order)] = table[[j for _, j in order]]
    mask[: len(order)] = True
    return ObjectTokens(tokens, mask, tuple(k for k, _ in order))


def _message_rows(msg: Sdsm, ego: Pose, origin: GeoOrigin, now_s: float, config: TokenConfig,
                  epoch: datetime) -> tuple[list[tuple[bytes, int]], np.ndarray, np.ndarray]:
    """One message's objects within age and range: their keys, measurement times (K,) [s]
    and float64 tokens (K, 13), in message order."""
    h = msg.header
    ref = GeoOrigin(h.ref_lat_deg, h.ref_lon_deg, origin.alt_m if h.ref_alt_m is None else h.ref_alt_m)
    objs = msg.objects
    east = np.array([o.east_m for o in objs])
    north = np.array([o.north_m for o in objs])
    up = np.array([0.0 if o.up_m is None else o.up_m for o in objs])
    wx, wy, wz = (np.atleast_1d(a) for a in ref.enu_to_enu(origin, east, north, up))
    stamp = message_time_s(msg, epoch)
    measured = np.array([now_s if stamp is None else stamp + o.time_offset_s for o in objs])  # (K,) [s]
    age = now_s - measured  # (K,) [s]
    velocity = np.array([o.velocity_en for o in objs], dtype=np.float64).reshape(-1, 2)  # (K, 2) east, north
    world = np.stack([wx, wy], axis=-1)  # (K, 2)
    if config.extrapolate:
        world = world + velocity * age[:, None]
    local = world_to_frame(world, (ego.x_m, ego.y_m), ego.heading_rad)  # (K, 2) x forward, y left
    local_v = rotate(velocity, -ego.heading_rad)  # (K, 2) ground velocity in the ego frame
    keep = [i for i in range(len(objs)) if age[i] <= config.max_age_s
            and math.hypot(float(local[i, 0]), float(local[i, 1])) <= config.max_range_m]
    table = np.zeros((len(keep), TOKEN_DIM), dtype=np.float64)
    if keep:
        kept = [objs[i] for i in keep]
        sizes = np.array([[o.length_m or d[0], o.width_m or d[1], o.height_m or d[2]]
                          for o, d in ((o, CLASS_DEFAULT_SIZE[o.object_class]) for o in kept)])
        rel = [0.0 if o.heading_rad is None else o.heading_rad - ego.heading_rad for o in kept]
        table[:, TokenFeature.X:TokenFeature.Z] = local[keep]
        table[:, TokenFeature.Z] = wz[keep] - ego.z_m
        table[:, TokenFeature.LENGTH:TokenFeature.SIN_HEADING] = sizes
        table[:, TokenFeature.SIN_HEADING] = [math.sin(r) for r in rel]
        table[:, TokenFeature.COS_HEADING] = [math.cos(r) for r in rel]
        table[:, TokenFeature.VX:TokenFeature.IS_VEHICLE] = local_v[keep]
        for row, o in enumerate(kept):
            if o.object_class in _ONE_HOT:
                table[row, _ONE_HOT[o.object_class]] = 1.0
    return [(h.source_id, objs[i].object_id) for i in keep], measured[keep], table


def self_echo_rows(tokens: np.ndarray, length_m: float, width_m: float, margin_m: float) -> np.ndarray:
    """(M,) bool: rows of ``tokens`` (M, 13), receiver frame, whose position lies inside the
    receiver's own box (``length_m`` x ``width_m``, centred on its origin, axes along its
    frame) grown by ``margin_m`` on every side: the receiver itself, as the RSU saw it."""
    x = np.asarray(tokens[:, TokenFeature.X], dtype=np.float64)
    y = np.asarray(tokens[:, TokenFeature.Y], dtype=np.float64)
    return (np.abs(x) < 0.5 * length_m + margin_m) & (np.abs(y) < 0.5 * width_m + margin_m)


def drop_self_echo(tokens: np.ndarray, mask: np.ndarray, length_m: float, width_m: float,
                   margin_m: float) -> tuple[np.ndarray, np.ndarray]:
    """``(tokens, mask)`` without the receiver's own echo: real rows inside its grown box
    (:func:`self_echo_rows`) are removed, the others move up in their order (nearest
    first) and the freed rows at the end are zeros with mask False.

    ``tokens`` (M, 13) float, ``mask`` (M,) in the receiver frame of its own pose estimate;
    returns copies of the same shapes and dtypes, ``mask`` as bool. Idempotent, so a log
    whose tokens were filtered when they were recorded can be filtered again on read.
    """
    tokens = np.asarray(tokens)
    mask = np.asarray(mask, dtype=bool)
    keep = mask & ~self_echo_rows(tokens, length_m, width_m, margin_m)
    out = np.zeros_like(tokens)
    n = int(keep.sum())
    out[:n] = tokens[keep]
    out_mask = np.zeros(mask.shape, dtype=bool)
    out_mask[:n] = True
    return out, out_mask


def tokens_as_received(tokens: np.ndarray, mask: np.ndarray, length_m: float, width_m: float,
                       config: TokenConfig) -> tuple[np.ndarray, np.ndarray]:
    """``(tokens, mask)`` as the on-board unit hands them on under ``config.self_echo``:
    without the receiver's own echo ("drop", margin ``config.self_echo_margin_m``) or as
    they came ("keep"; copies, mask bool)."""
    if config.self_echo == "drop":
        return drop_self_echo(tokens, mask, length_m, width_m, config.self_echo_margin_m)
    return np.array(tokens), np.array(mask, dtype=bool)
