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
from coopdrive.v2x.sdsm_received import ReceivedSdsm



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
# the two rules above as tables by ObjectClass value: (5, 3) sizes [m], one-hot column (-1: none)
_DEFAULT_SIZE = np.array([CLASS_DEFAULT_SIZE[c] for c in ObjectClass], dtype=np.float64)
_ONE_HOT_COLUMN = np.array([_ONE_HOT.get(c, -1) for c in ObjectClass], dtype=np.int64)


class ObjectTokens(NamedTuple):
    """Tokens of one receiver at one instant."""

    tokens: np.ndarray  # (M, 13) float32, nearest first, zero rows after the last object
    mask: np.ndarray  # (M,) bool, True for filled rows
    keys: tuple[tuple[bytes, int], ...]  # (sourceID, objectID) of the filled rows


def message_time_s(msg: Sdsm | ReceivedSdsm, epoch: datetime) -> float | None:
    """[s] simulation time of the message's time stamp (None if incomplete)."""
    if msg.header.time_utc is None:
        return None
    return (msg.header.time_utc - epoch).total_seconds()


def object_tokens(messages: Iterable[Sdsm | ReceivedSdsm], ego: Pose, origin: GeoOrigin, now_s: float,
                  config: TokenConfig, epoch: datetime) -> ObjectTokens:
    """Tokens of every object in ``messages`` for a receiver at pose ``ego``.

    ``messages`` are SI messages or, cheaper, the receiver's columns of them
    (:func:`coopdrive.v2x.sdsm_received.receive_sdsm`; the same tokens to the bit).
    ``origin`` is the scenario's geo origin (the world frame's); ``epoch`` the wall-clock
    time of simulation time 0 (``coopdrive.v2x.writer.sim_epoch(sdsm_config)``).

    All messages' objects are placed in one vectorised pass; the age, range and
    newest-measurement rules pick the rows, and only the kept ones become tokens (each
    row's numbers are the same operations whichever rows are computed with it).
    """
    msgs = [m if isinstance(m, ReceivedSdsm) else ReceivedSdsm.of_sdsm(m) for m in messages]
    msgs = [m for m in msgs if len(m)]
    tokens = np.zeros((config.max_tokens, TOKEN_DIM), dtype=np.float32)  # (M, 13)
    mask = np.zeros(config.max_tokens, dtype=bool)  # (M,)
    if not msgs:
        return ObjectTokens(tokens, mask, ())
    world = np.concatenate([m.world_enu(origin) for m in msgs])  # (K, 3) east, north, up [m]
    measured = np.concatenate([_measured_s(m, now_s, epoch) for m in msgs])  # (K,) [s]
    velocity = np.concatenate([m.columns.velocity_en for m in msgs])  # (K, 2) east, north [m/s]
    age = now_s - measured  # (K,) [s]
    xy = world[:, :2]
    if config.extrapolate:
        xy = xy + velocity * age[:, None]
    local = world_to_frame(xy, (ego.x_m, ego.y_m), ego.heading_rad)  # (K, 2) x forward, y left
    ranges = [math.hypot(x, y) for x, y in local.tolist()]  # math.hypot: its rounding, not np.hypot's
    ages, times = age.tolist(), measured.tolist()
    newest: dict[tuple[bytes, int], int] = {}  # key -> row of its newest measurement (the first of equals)
    j = 0
    for m in msgs:
        source = m.header.source_id
        for object_id in m.columns.object_id:
            if ages[j] <= config.max_age_s and ranges[j] <= config.max_range_m:
                key = (source, object_id)
                k = newest.get(key)
                if k is None or times[j] > times[k]:
                    newest[key] = j
            j += 1
    order = sorted(newest.items(), key=lambda kv: (ranges[kv[1]], kv[0]))[: config.max_tokens]
    rows = [j for _, j in order]
    if rows:
        classes = np.concatenate([m.columns.object_class for m in msgs])[rows]
        sizes = np.concatenate([m.columns.size_m for m in msgs])[rows]
        heading = np.concatenate([m.columns.heading_rad for m in msgs])[rows].tolist()
        absent = np.isnan(sizes) | (sizes == 0.0)  # a decoded size of 0 counts as absent
        rel = [0.0 if math.isnan(h) else h - ego.heading_rad for h in heading]
        table = np.zeros((len(rows), TOKEN_DIM), dtype=np.float64)
        table[:, TokenFeature.X:TokenFeature.Z] = local[rows]
        table[:, TokenFeature.Z] = world[rows, 2] - ego.z_m
        table[:, TokenFeature.LENGTH:TokenFeature.SIN_HEADING] = np.where(absent, _DEFAULT_SIZE[classes], sizes)
        table[:, TokenFeature.SIN_HEADING] = [math.sin(r) for r in rel]
        table[:, TokenFeature.COS_HEADING] = [math.cos(r) for r in rel]
        table[:, TokenFeature.VX:TokenFeature.IS_VEHICLE] = rotate(velocity[rows], -ego.heading_rad)
        hot = _ONE_HOT_COLUMN[classes]
        one_hot = np.flatnonzero(hot >= 0)
        table[one_hot, hot[one_hot]] = 1.0
        tokens[: len(rows)] = table
        mask[: len(rows)] = True
    return ObjectTokens(tokens, mask, tuple(k for k, _ in order))


def _measured_s(msg: ReceivedSdsm, now_s: float, epoch: datetime) -> np.ndarray:
    """(K,) [s] simulation time of each object's measurement (``now_s`` when the message's
    time stamp is incomplete: age 0)."""
    stamp = message_time_s(msg, epoch)
    return np.full(len(msg), now_s) if stamp is None else stamp + msg.columns.time_offset_s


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
