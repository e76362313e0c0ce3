"""Row dicts <-> Arrow tables: the checks an env runner's rows must pass, the column-wise
conversion to a shard's table, and the reverse view of a table as numpy arrays.

A row dict holds one value per column of :mod:`coopdrive.data.schema` (numpy arrays
or Python scalars). Variable-length columns are *struct of arrays*: ``rsu_tracks`` and
``future_boxes`` are dicts mapping each struct member to a 1-D array of that row's
entries. V2X and MAP columns may be omitted or None (ego-only rows, no MAP).
Conversion stacks each column across rows once (no per-element Python work), which
keeps the writer's share of collection time small.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import pyarrow as pa

from coopdrive.data import schema as S


class RowError(ValueError):
    """A row dict does not follow the row contract; the message names the column."""


# Shape and dtype of every fixed-shape array column (camera is checked separately).
_FIXED = {
    "pose_true": ((S.POSE_DIM,), np.float64), "pose_gnss": ((S.POSE_DIM,), np.float64),
    "ego_size": ((2,), np.float32),
    "v2x_tokens": ((S.V2X_TOKENS, S.V2X_TOKEN_DIM), np.float32), "v2x_mask": ((S.V2X_TOKENS,), np.bool_),
    "map_lanes": ((S.MAP_LANES, S.MAP_POINTS, 2), np.float32), "map_mask": ((S.MAP_LANES,), np.bool_),
    "target_disp": ((S.PLAN_STEPS, 2), np.float32), "target_valid": ((S.PLAN_STEPS,), np.bool_),
    "route": ((S.ROUTE_AHEAD_POINTS, 2), np.float32),
}
_SCALARS = {"seed": np.int64, "episode": np.int32, "step": np.int32, "time_s": np.float64,
            "nav": np.int8, "speed_mps": np.float32, "ego_id": np.int64}
_STRINGS = ("scenario", "agent", "drivable_ref")
_STRUCTS = {"rsu_tracks": S.TRACK_FIELDS, "future_boxes": S.BOX_FIELDS}
_OPTIONAL = S.V2X_COLUMNS + S.MAP_COLUMNS


def check_row(row: Mapping[str, Any], camera_shape: tuple[int, ...] = S.CAMERA_SHAPE,
              final: bool = True, extra: Iterable[str] = ()) -> None:
    """Raise :class:`RowError` naming the first column of ``row`` that breaks the contract.

    ``final``: the row must carry the target columns (after :func:`finalise_targets`);
    otherwise it must not. ``extra``: further keys allowed (e.g. ``truth`` before
    finalising).
    """
    where = f"row (episode={row.get('episode')!r}, step={row.get('step')!r}, agent={row.get('agent')!r})"
    expected = set(S.COLUMNS if final else S.EMITTED_COLUMNS)
    unknown = sorted(set(row) - expected - set(extra))
    if unknown:
        raise RowError(f"{where}: unknown keys {unknown}; the row contract is coopdrive.data.schema")
    missing = sorted(expected - set(row) - set(_OPTIONAL))
    if missing:
        raise RowError(f"{where}: missing keys {missing}")
    for key in _STRINGS:
        if not isinstance(row[key], str) or not row[key]:
            raise RowError(f"{where}: {key}={row[key]!r} must be a non-empty string")
    for key in _SCALARS:
        value = row[key]
        if isinstance(value, (bool, np.bool_)) or not np.isscalar(value) and np.ndim(value) != 0:
            raise RowError(f"{where}: {key}={value!r} must be a number")
    if not 0 <= int(row["nav"]) < S.NAV_COMMANDS:
        raise RowError(f"{where}: nav={row['nav']!r} must be 0 left, 1 straight or 2 right")
    cam = row["camera"]
    if not isinstance(cam, np.ndarray) or cam.dtype != np.uint8 or cam.shape != tuple(camera_shape):
        got = (getattr(cam, "shape", None), getattr(cam, "dtype", type(cam).__name__))
        raise RowError(f"{where}: camera must be a uint8 array of shape {tuple(camera_shape)}, got {got}")
    for key, (shape, _) in _FIXED.items():
        if key not in expected:
            continue
        value = row.get(key)
        if value is None:
            if key not in _OPTIONAL:
                raise RowError(f"{where}: {key} is None; it is required")
            continue
        if np.shape(value) != shape:
            raise RowError(f"{where}: {key} must have shape {shape}, got {np.shape(value)}")
    v2x = [row.get(k) is not None for k in S.V2X_COLUMNS]
    if any(v2x) and not all(v2x):
        given = [k for k, g in zip(S.V2X_COLUMNS, v2x) if g]
        raise RowError(f"{where}: V2X columns {list(S.V2X_COLUMNS)} are all set or all None; got only {given}")
    maps = [row.get(k) is not None for k in S.MAP_COLUMNS]
    if any(maps) and not all(maps):
        raise RowError(f"{where}: map_lanes and map_mask are both set or both None")
    if v2x[0] and not all(isinstance(f, (bytes, bytearray)) for f in row["sdsm_frames"]):
        raise RowError(f"{where}: sdsm_frames must be a list of bytes (UPER MessageFrames)")
    for key, fields in _STRUCTS.items():
        if key in expected and row.get(key) is not None:
            _check_struct(where, key, row[key], fields)


def _check_struct(where: str, key: str, value: Any, fields: Sequence[tuple[str, pa.DataType]]) -> None:
    if not isinstance(value, Mapping):
        raise RowError(f"{where}: {key} must be a dict of 1-D arrays with keys {[f for f, _ in fields]}")
    names = [f for f, _ in fields]
    if sorted(value) != sorted(names):
        raise RowError(f"{where}: {key} has keys {sorted(value)}; expected {sorted(names)}")
    lengths = {name: np.shape(value[name]) for name in names}
    if len({s for s in lengths.values()}) != 1 or len(next(iter(lengths.values()))) != 1:
        raise RowError(f"{where}: {key} members must be 1-D arrays of one length, got shapes {lengths}")


# numpy dtype of each Arrow type the structs use (Arrow's own to_pandas_dtype imports pandas)
_NUMPY = {pa.int8(): np.int8, pa.int64(): np.int64, pa.float32(): np.float32, pa.float64(): np.float64,
          pa.bool_(): np.bool_}


def numpy_dtype(arrow_type: pa.DataType) -> type:
    return _NUMPY[arrow_type]


def empty_struct(fields: Sequence[tuple[str, pa.DataType]]) -> dict[str, np.ndarray]:
    """A struct-of-arrays value with no entries (an RSU that tracks nothing)."""
    return {name: np.zeros(0, dtype=numpy_dtype(t)) for name, t in fields}


def concat_struct(parts: Sequence[Mapping[str, np.ndarray]],
                  fields: Sequence[tuple[str, pa.DataType]]) -> dict[str, np.ndarray]:
    """Concatenate struct-of-arrays values (e.g. the track lists of several RSUs)."""
    if not parts:
        return empty_struct(fields)
    return {name: np.concatenate([np.asarray(p[name], dtype=numpy_dtype(t)) for p in parts])
            for name, t in fields}


# --------------------------------------------------------------------------- rows -> table
def _fixed_array(values: np.ndarray, shape: tuple[int, ...], arrow_item: pa.DataType,
                 valid: np.ndarray | None) -> pa.Array:
    """(n, *shape) numpy -> nested fixed-size lists; ``valid`` False rows become null."""
    arr: pa.Array = pa.array(values.reshape(-1), type=arrow_item)
    for size in reversed(shape[1:]):
        arr = pa.FixedSizeListArray.from_arrays(arr, size)
    mask = None if valid is None else pa.array(~valid)
    return pa.FixedSizeListArray.from_arrays(arr, shape[0], mask=mask)


def _struct_list(values: Sequence[Mapping[str, np.ndarray] | None],
                 fields: Sequence[tuple[str, pa.DataType]]) -> pa.Array:
    counts = np.array([0 if v is None else len(v[fields[0][0]]) for v in values], dtype=np.int64)
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
    present = [v for v in values if v is not None]
    children = [pa.array(np.concatenate([np.asarray(v[name]) for v in present]).astype(numpy_dtype(t))
                         if present else np.zeros(0, numpy_dtype(t)), type=t)
                for name, t in fields]
    struct = pa.StructArray.from_arrays(children, names=[name for name, _ in fields])
    nulls = np.array([v is None for v in values])
    return pa.ListArray.from_arrays(pa.array(offsets), struct,
                                    mask=pa.array(nulls) if nulls.any() else None)


def rows_to_table(rows: Sequence[Mapping[str, Any]],
                  camera_shape: tuple[int, ...] = S.CAMERA_SHAPE) -> pa.Table:
    """Finalised rows -> a table with exactly :func:`schema.row_schema` (columns in order)."""
    schema = S.row_schema(camera_shape)
    n = len(rows)
    cols: dict[str, pa.Array] = {}
    for key in _STRINGS:
        cols[key] = pa.array([r[key] for r in rows], type=pa.string())
    for key, dtype in _SCALARS.items():
        cols[key] = pa.array(np.array([r[key] for r in rows], dtype=dtype))
    cam = np.stack([r["camera"] for r in rows]) if n else np.zeros((0, *camera_shape), np.uint8)
    width = S.camera_bytes(camera_shape)
    cols["camera"] = pa.FixedSizeBinaryArray.from_buffers(
        pa.binary(width), n, [None, pa.py_buffer(np.ascontiguousarray(cam).tobytes())])
    for key, (shape, dtype) in _FIXED.items():
        present = np.array([r.get(key) is not None for r in rows], dtype=bool)
        stacked = np.zeros((n, *shape), dtype=dtype)
        for i in np.flatnonzero(present):
            stacked[i] = rows[i][key]
        item = schema.field(key).type
        while pa.types.is_fixed_size_list(item):
            item = item.value_type
        cols[key] = _fixed_array(stacked, shape, item, None if present.all() else present)
    frames = [r.get("sdsm_frames") for r in rows]
    cols["sdsm_frames"] = pa.array([None if f is None else [bytes(b) for b in f] for f in frames],
                                   type=pa.list_(pa.binary()))
    for key, fields in _STRUCTS.items():
        cols[key] = _struct_list([r.get(key) for r in rows], fields)
    return pa.Table.from_arrays([cols[name] for name in schema.names], schema=schema)


# --------------------------------------------------------------------------- table -> numpy
def _array(col: pa.ChunkedArray | pa.Array) -> pa.Array:
    return col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col


def fixed_to_numpy(col: pa.ChunkedArray | pa.Array, shape: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
    """A nested fixed-size-list column -> ((n, *shape) array, (n,) bool valid); null rows are 0."""
    arr = _array(col)
    n = len(arr)
    valid = np.ones(n, dtype=bool) if arr.null_count == 0 else ~arr.is_null().to_numpy(zero_copy_only=False)
    child: pa.Array = arr
    for size in shape:
        child = child.values.slice(child.offset * size, len(child) * size)
    fill = False if pa.types.is_boolean(child.type) else 0
    if child.null_count:
        child = child.fill_null(fill)
    values = child.to_numpy(zero_copy_only=False).reshape(n, *shape)
    if not valid.all():
        values = values.copy()
        values[~valid] = fill
    return values, valid


def camera_to_numpy(col: pa.ChunkedArray | pa.Array, camera_shape: Sequence[int]) -> np.ndarray:
    """The camera column -> (n, T, C, H, W) uint8, a view on the Arrow buffer (no copy)."""
    arr = _array(col)
    width = S.camera_bytes(tuple(camera_shape))
    data = np.frombuffer(arr.buffers()[1], dtype=np.uint8)
    return data[arr.offset * width:(arr.offset + len(arr)) * width].reshape(len(arr), *camera_shape)


def struct_list_to_numpy(col: pa.ChunkedArray | pa.Array) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray]:
    """A list<struct> column -> (offsets (n+1,), member arrays, (n,) bool valid).

    Row i's entries are ``member[offsets[i]:offsets[i+1]]``; a null row has none.
    """
    arr = _array(col)
    n = len(arr)
    valid = np.ones(n, dtype=bool) if arr.null_count == 0 else ~arr.is_null().to_numpy(zero_copy_only=False)
    offsets = arr.offsets.to_numpy().astype(np.int64)
    start = offsets[0]
    struct = arr.values.slice(start, offsets[-1] - start)
    members = {struct.type.field(i).name: struct.field(i).to_numpy(zero_copy_only=False)
               for i in range(struct.type.num_fields)}
    lengths = np.diff(offsets)
    lengths[~valid] = 0  # a null list may still span entries in some writers
    out_offsets = np.concatenate([[0], np.cumsum(lengths)])
    if (lengths != np.diff(offsets)).any():
        keep = np.concatenate([np.arange(a, b) for a, b, v in zip(offsets[:-1] - start, offsets[1:] - start, valid) if v]
                              or [np.zeros(0, np.int64)]).astype(np.int64)
        members = {k: v[keep] for k, v in members.items()}
    return out_offsets, members, valid
