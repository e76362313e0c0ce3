"""The row contract: checks that name the column, the Arrow round trip, null V2X columns,
and shards that open with plain pyarrow/pandas."""

from __future__ import annotations

import io
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from coopdrive.data import schema as S
from coopdrive.data.rows import (
    RowError, camera_to_numpy, check_row, fixed_to_numpy, rows_to_table, struct_list_to_numpy,
)
from coopdrive.data.shards import encode_table
from coopdrive.data.sources import EpisodeSpec
from coopdrive.data.synthetic import SyntheticSource
from coopdrive.data.targets import finalise_targets
from coopdrive.v2x.send_path import TRACK_FIELDS as SEND_TRACK_FIELDS


@pytest.fixture(scope="module")
def rows() -> list[dict]:
    emitted = list(SyntheticSource(steps=8, egos=2, with_map=True)(EpisodeSpec("syn", 5, 0, {})))
    return finalise_targets(emitted)


def test_schema_columns_and_metadata():
    schema = S.row_schema()
    assert schema.metadata[b"coopdrive.schema_version"] == str(S.SCHEMA_VERSION).encode()
    assert set(S.TARGET_COLUMNS) <= set(schema.names)
    assert schema.field("camera").type.byte_width == 2 * 3 * 64 * 192
    for name in S.V2X_COLUMNS + S.MAP_COLUMNS:
        assert schema.field(name).nullable
    for name in S.ID_COLUMNS + ("camera", "target_disp", "route"):
        assert not schema.field(name).nullable
    doc = S.__doc__
    for name in schema.names:  # the docstring table documents every column
        assert f"| {name} |" in doc, name


def test_round_trip_is_exact(rows):
    table = rows_to_table(rows)
    back = pq.read_table(io.BytesIO(encode_table(table)))
    assert back.schema.remove_metadata().equals(S.row_schema().remove_metadata())
    assert back.schema.metadata == S.row_schema().metadata
    cam = camera_to_numpy(back["camera"], S.CAMERA_SHAPE)
    assert np.array_equal(cam, np.stack([r["camera"] for r in rows]))
    for key, shape in (("v2x_tokens", (16, 13)), ("map_lanes", (32, 20, 2)), ("target_disp", (6, 2)),
                       ("pose_gnss", (3,)), ("route", (40, 2))):
        values, valid = fixed_to_numpy(back[key], shape)
        assert valid.all()
        assert np.array_equal(values, np.stack([np.asarray(r[key], values.dtype) for r in rows])), key
    offsets, members, valid = struct_list_to_numpy(back["rsu_tracks"])
    i = 3
    assert np.array_equal(members["track_id"][offsets[i]:offsets[i + 1]], rows[i]["rsu_tracks"]["track_id"])
    assert back["sdsm_frames"].to_pylist() == [list(r["sdsm_frames"]) for r in rows]


def test_ego_only_rows_have_null_v2x_columns(rows):
    ego_only = [{k: v for k, v in r.items() if k not in S.V2X_COLUMNS + S.MAP_COLUMNS} for r in rows]
    table = rows_to_table(ego_only)
    for name in S.V2X_COLUMNS + S.MAP_COLUMNS:
        assert table[name].null_count == len(rows), name
    values, valid = fixed_to_numpy(table["v2x_tokens"], (16, 13))
    assert not valid.any() and not values.any()
    mixed = rows_to_table([ego_only[0], rows[1]])
    assert mixed["v2x_mask"].to_pylist()[0] is None and mixed["v2x_mask"].to_pylist()[1] is not None


def test_shards_open_in_pandas_without_project_code(v2x_log):
    (shard,) = sorted((v2x_log / "shards").glob("*.parquet"))[:1]
    df = pd.read_parquet(shard)
    assert {"scenario", "episode", "step", "agent", "camera", "v2x_tokens", "future_boxes"} <= set(df.columns)
    assert (df["scenario"] == "syn").all() and df["episode"].min() == 0
    assert len(df.iloc[0]["camera"]) == 2 * 3 * 64 * 192
    assert np.asarray(df.iloc[0]["pose_true"]).shape == (3,)
    # the shape of the camera blob is in the file itself
    meta = pq.read_schema(shard).metadata
    assert b"[2, 3, 64, 192]" in meta[b"coopdrive.shapes"]
    # a whole-folder read (what DuckDB / Ray Data do) sees every shard as one table
    whole = pd.read_parquet(v2x_log / "shards", columns=["episode", "step"])
    assert len(whole) == sum(pq.read_metadata(p).num_rows for p in (v2x_log / "shards").glob("*.parquet"))
    assert sorted(whole["episode"].unique()) == list(range(12))


@pytest.mark.parametrize("mutate, message", [
    (lambda r: r.pop("nav"), "missing keys ['nav']"),
    (lambda r: r.update(bogus=1), "unknown keys ['bogus']"),
    (lambda r: r.update(camera=np.zeros((2, 3, 64, 191), np.uint8)), "camera must be a uint8 array"),
    (lambda r: r.update(nav=3), "nav=3"),
    (lambda r: r.update(v2x_mask=None), "all set or all None"),
    (lambda r: r.update(pose_true=np.zeros(2)), "pose_true must have shape (3,)"),
    (lambda r: r.update(sdsm_frames=["not bytes"]), "sdsm_frames must be a list of bytes"),
])
def test_check_row_names_the_column(rows, mutate, message):
    row = dict(rows[0])
    mutate(row)
    with pytest.raises(RowError, match=re.escape(message)):
        check_row(row)


def test_rsu_tracks_from_a_trackset_keep_confirmed_tracks_as_sent():
    from coopdrive.data.emit import merge_tracks
    from coopdrive.tracking import TrackSet
    from coopdrive.v2x.send_path import track_list

    n = 3
    ts = TrackSet(
        time_s=2.0, ids=np.array([4, 5, 6]), status=np.array([1, 0, 1], np.int8), classes=np.array([0, 1, 0], np.int8),
        position=np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]), velocity=np.ones((n, 2)),
        heading=np.zeros(n), length=np.full(n, 4.5), width=np.full(n, 1.8), height=np.full(n, 1.5),
        position_cov=np.zeros((n, 2, 2)), velocity_cov=np.zeros((n, 2, 2)), position_sigma=np.full((n, 2), 0.2),
        speed_sigma=np.full(n, 0.3), heading_sigma=np.full(n, 0.05), size_sigma=np.zeros((n, 3)),
        hits=np.full(n, 5), age_s=np.full(n, 3.0), time_since_update_s=np.zeros(n), truth_id=np.arange(n))
    col = merge_tracks([track_list(ts, 0, 2.0, priority=[0.9, 0.5, 0.1]), track_list(ts, 1, 1.5)])
    assert col["track_id"].tolist() == [4, 6, 4, 6] and col["rsu"].tolist() == [0, 0, 1, 1]
    assert col["priority"][:2].tolist() == pytest.approx([0.9, 0.1]) and np.isnan(col["priority"][2:]).all()
    assert {k: v.dtype for k, v in col.items()}["x"] == np.float64
    # the log stores a track list at the precision it was sent with
    assert [(k, col[k].dtype) for k, _ in S.TRACK_FIELDS] == [(k, np.dtype(d)) for k, d in SEND_TRACK_FIELDS]
    row = dict(finalise_targets(SyntheticSource(steps=2)(EpisodeSpec("syn", 5, 0, {})))[0], rsu_tracks=col)
    check_row(row)
    assert rows_to_table([row])["rsu_tracks"].to_pylist()[0][1]["y"] == 6.0
