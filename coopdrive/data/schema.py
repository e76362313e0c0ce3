"""The driving-log row contract: one pyarrow schema, one row per (ego, policy step).

A row is what one ego saw and did at one policy step (0.5 s), plus the references the
open-loop metrics need (L2 at 1/2/3 s, collision with future boxes). Frames: *world* =
x east, y north [m], heading counter-clockwise from east [rad]; *ego* = x forward, y left
[m] at the row's time. Fixed shapes come from the constants below and are also written into the
manifest and the Parquet schema metadata, so the shards open with no project code.

| column | arrow type | unit | frame | meaning |
|---|---|---|---|---|
| scenario | string | | | scenario preset name |
| seed | int64 | | | the episode's seed (``reset(seed)``) |
| episode | int32 | | | episode index within the collection |
| step | int32 | | | policy step index from 0 |
| agent | string | | | ``ego_0`` .. ``ego_{n-1}`` |
| time_s | float64 | s | | simulation time since reset |
| camera | fixed_size_binary[2*3*64*192] | uint8 | | frames (T=2, C=3, H=64, W=192), C order, T=0 is t-0.5 s |
| nav | int8 | | | navigation command 0 left, 1 straight, 2 right |
| pose_true | fixed_size_list<float64>[3] | m, m, rad | world | true ego pose [x, y, heading] |
| pose_gnss | fixed_size_list<float64>[3] | m, m, rad | world | GNSS ego pose the ego used |
| speed_mps | float32 | m/s | | true ego speed |
| ego_id | int64 | | | truth id of this ego (excluded from future_boxes) |
| ego_size | fixed_size_list<float32>[2] | m | | ego box [length, width] |
| sdsm_frames | list<binary> | UPER | | SDSM MessageFrames received this step; null = ego-only |
| v2x_tokens | fixed_size_list<fixed_size_list<float32>[13]>[16] | m, m/s | ego (GNSS pose) | object tokens as received; null = ego-only |
| v2x_mask | fixed_size_list<bool>[16] | | | True = real token; null = ego-only |
| rsu_tracks | list<struct TRACK_FIELDS> | see below | world | every RSU's confirmed tracks at its last send time; null = ego-only |
| map_lanes | fixed_size_list^3<float32>[32][20][2] | m | ego (GNSS pose) | MAP lane polylines in the observation; null = no MAP |
| map_mask | fixed_size_list<bool>[32] | | | True = real lane; null = no MAP |
| target_disp | fixed_size_list<fixed_size_list<float32>[2]>[6] | m | ego (true pose) | realised future step-wise displacements, 0.5 s apart (DAgger logs: the expert's plan at that state) |
| target_valid | fixed_size_list<bool>[6] | | | False past the episode's end |
| future_boxes | list<struct BOX_FIELDS> | see below | world | truth boxes of every other road user at plan steps k=1..6 |
| route | fixed_size_list<fixed_size_list<float32>[2]>[40] | m | world | route centreline ahead of the ego |
| drivable_ref | string | | | key ``scenario/seed`` from which metrics rebuild the drivable area |

``rsu_tracks`` struct (TRACK_FIELDS): rsu int8 (RSU index), send_time_s float64 [s],
track_id int64, cls int8 (ObjectClass), x, y float64 [m] world, z float32 [m],
vx, vy float32 [m/s] world, heading float32 [rad], length, width, height float32 [m],
sigma_x, sigma_y float32 [m], sigma_speed float32 [m/s], sigma_heading float32 [rad]
(1-sigma), age_s, since_update_s float32 [s], priority float32 (the RSU policy's
action for the track, NaN when none was logged).

``future_boxes`` struct (BOX_FIELDS): k int8 (plan step 1..6, time = time_s + 0.5 k),
id int64, cls int8, x, y float64 [m] world, heading float32 [rad], length, width
float32 [m], speed float32 [m/s]. A plan step past the episode's end has no entries
(``target_valid[k-1]`` is False).

Bump :data:`SCHEMA_VERSION` whenever a column is added, removed or changes meaning;
readers refuse a log whose version they do not know.
"""

from __future__ import annotations

import json

import pyarrow as pa

# Nl lanes of Np points; the target's plan steps (0.5 s apart); the route centreline ahead
from coopdrive.conventions import MAP_LANES, MAP_POINTS, PLAN_STEPS, ROUTE_AHEAD_POINTS
from coopdrive.v2x.send_path import TRACK_FIELDS as SEND_TRACK_FIELDS

SCHEMA_VERSION = 1  # bump on any change of columns, types or meaning

CAMERA_SHAPE = (2, 3, 64, 192)  # (T, C, H, W) frames t-0.5 s and t, uint8
NAV_COMMANDS = 3  # 0 left, 1 straight, 2 right
POSE_DIM = 3  # [x, y, heading]
V2X_TOKENS = 16  # M: object tokens per row
V2X_TOKEN_DIM = 13  # [x, y, z, l, w, h, sin, cos, vx, vy, c_veh, c_ped, c_cyc]

# (name, arrow type) of each rsu_tracks struct member: the V2X send path's track list,
# stored as it was sent (see the module table for units).
TRACK_FIELDS: tuple[tuple[str, pa.DataType], ...] = tuple(
    (name, pa.from_numpy_dtype(dtype)) for name, dtype in SEND_TRACK_FIELDS)
# (name, arrow type) of each future_boxes struct member.
BOX_FIELDS: tuple[tuple[str, pa.DataType], ...] = (
    ("k", pa.int8()), ("id", pa.int64()), ("cls", pa.int8()), ("x", pa.float64()),
    ("y", pa.float64()), ("heading", pa.float32()), ("length", pa.float32()),
    ("width", pa.float32()), ("speed", pa.float32()),
)

# Columns the env runner does not emit: finalise_targets computes them per episode.
TARGET_COLUMNS = ("target_disp", "target_valid", "future_boxes")
# Columns that are null in ego-only scenarios (no RSU) and when no MAP is available.
V2X_COLUMNS = ("sdsm_frames", "v2x_tokens", "v2x_mask", "rsu_tracks")
MAP_COLUMNS = ("map_lanes", "map_mask")
ID_COLUMNS = ("scenario", "seed", "episode", "step", "agent", "time_s")


def _fixed(item: pa.DataType, *shape: int) -> pa.DataType:
    """Nested fixed-size lists of ``item`` with the given shape (outermost first)."""
    t = item
    for n in reversed(shape):
        t = pa.list_(t, n)
    return t


def camera_bytes(camera_shape: tuple[int, ...] = CAMERA_SHAPE) -> int:
    """Bytes of one row's camera blob."""
    n = 1
    for d in camera_shape:
        n *= d
    return n


def shapes(camera_shape: tuple[int, ...] = CAMERA_SHAPE) -> dict[str, list[int]]:
    """The fixed shapes of the array columns, as written into the manifest."""
    return {
        "camera": list(camera_shape), "pose_true": [POSE_DIM], "pose_gnss": [POSE_DIM],
        "ego_size": [2], "v2x_tokens": [V2X_TOKENS, V2X_TOKEN_DIM], "v2x_mask": [V2X_TOKENS],
        "map_lanes": [MAP_LANES, MAP_POINTS, 2], "map_mask": [MAP_LANES],
        "target_disp": [PLAN_STEPS, 2], "target_valid": [PLAN_STEPS], "route": [ROUTE_AHEAD_POINTS, 2],
    }


def row_schema(camera_shape: tuple[int, ...] = CAMERA_SHAPE) -> pa.Schema:
    """The Arrow schema of a shard; its metadata carries the version and the shapes."""
    camera_shape = tuple(int(d) for d in camera_shape)
    if len(camera_shape) != 4 or camera_shape[:2] != CAMERA_SHAPE[:2]:
        raise ValueError(f"camera_shape={tuple(camera_shape)} must be (2, 3, H, W)")
    f64, f32 = pa.float64(), pa.float32()
    fields = [
        pa.field("scenario", pa.string(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("episode", pa.int32(), nullable=False),
        pa.field("step", pa.int32(), nullable=False),
        pa.field("agent", pa.string(), nullable=False),
        pa.field("time_s", f64, nullable=False),
        pa.field("camera", pa.binary(camera_bytes(camera_shape)), nullable=False),
        pa.field("nav", pa.int8(), nullable=False),
        pa.field("pose_true", _fixed(f64, POSE_DIM), nullable=False),
        pa.field("pose_gnss", _fixed(f64, POSE_DIM), nullable=False),
        pa.field("speed_mps", f32, nullable=False),
        pa.field("ego_id", pa.int64(), nullable=False),
        pa.field("ego_size", _fixed(f32, 2), nullable=False),
        pa.field("sdsm_frames", pa.list_(pa.binary())),
        pa.field("v2x_tokens", _fixed(f32, V2X_TOKENS, V2X_TOKEN_DIM)),
        pa.field("v2x_mask", _fixed(pa.bool_(), V2X_TOKENS)),
        pa.field("rsu_tracks", pa.list_(pa.struct(list(TRACK_FIELDS)))),
        pa.field("map_lanes", _fixed(f32, MAP_LANES, MAP_POINTS, 2)),
        pa.field("map_mask", _fixed(pa.bool_(), MAP_LANES)),
        pa.field("target_disp", _fixed(f32, PLAN_STEPS, 2), nullable=False),
        pa.field("target_valid", _fixed(pa.bool_(), PLAN_STEPS), nullable=False),
        pa.field("future_boxes", pa.list_(pa.struct(list(BOX_FIELDS))), nullable=False),
        pa.field("route", _fixed(f32, ROUTE_AHEAD_POINTS, 2), nullable=False),
        pa.field("drivable_ref", pa.string(), nullable=False),
    ]
    meta = {"coopdrive.schema_version": str(SCHEMA_VERSION),
            "coopdrive.shapes": json.dumps(shapes(camera_shape)),
            "coopdrive.camera_layout": "uint8 (T, C, H, W), C order"}
    return pa.schema(fields, metadata=meta)


COLUMNS = tuple(row_schema().names)
# What the env runner emits per row: every column except the targets, plus the truth.
EMITTED_COLUMNS = tuple(c for c in COLUMNS if c not in TARGET_COLUMNS)


def drivable_ref(scenario: str, seed: int) -> str:
    """The key from which the metrics rebuild a scenario's drivable area."""
    return f"{scenario}/{int(seed)}"
