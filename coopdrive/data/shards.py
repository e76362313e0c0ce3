"""Parquet shards: their names, how they are written and how they are checked.

A shard holds the finalised rows of a few consecutive episodes of one scenario. It is
serialised in memory, hashed, then written to a temporary name, fsynced and renamed
(:mod:`coopdrive.data.atomic`), so a listed shard is always complete and its sha256 is
that of the bytes on disk. Writer settings: zstd compression (camera blobs of rendered
scenes compress several-fold at a small cost), dictionaries only for the string
columns, statistics only for the identifier columns (what DuckDB and Ray prune on).
"""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import pyarrow as pa
import pyarrow.parquet as pq

from coopdrive.data import schema as S
from coopdrive.data.atomic import atomic_write_bytes, sha256_bytes, sha256_file
from coopdrive.data.manifest import ShardRecord

SUFFIX = ".parquet"
SHARDS_DIR = "shards"  # shards live apart from manifest.json, so ``pd.read_parquet(<log>/shards)``
#                        and ``ray.data.read_parquet(<log>/shards)`` read the whole log as one table
COMPRESSION = "zstd"
COMPRESSION_LEVEL = 1  # zstd level: 1 keeps the writer well under 10 % of collection time
_SAFE = re.compile(r"[^A-Za-z0-9_.-]+")


class CorruptShardError(ValueError):
    """A shard's bytes do not match the manifest (missing, truncated, changed)."""

    def __init__(self, file: str, reason: str) -> None:
        super().__init__(f"shard {file!r} is corrupt: {reason}")
        self.file = file
        self.reason = reason


def shard_name(scenario: str, first_episode: int, last_episode: int) -> str:
    """``<scenario>-e000004-000007.parquet`` (scenario made file-name safe)."""
    return f"{_SAFE.sub('_', scenario)}-e{first_episode:06d}-{last_episode:06d}{SUFFIX}"


def shard_path(folder: Path, file: str) -> Path:
    """Where shard ``file`` of the log in ``folder`` lives."""
    return Path(folder) / SHARDS_DIR / file


def encode_table(table: pa.Table) -> bytes:
    """A table as Parquet file bytes, with the project's writer settings."""
    buf = io.BytesIO()
    pq.write_table(
        table, buf, compression=COMPRESSION, compression_level=COMPRESSION_LEVEL,
        use_dictionary=["scenario", "agent", "drivable_ref"],
        write_statistics=list(S.ID_COLUMNS),
        row_group_size=max(1, table.num_rows),  # one row group: shards are small
    )
    return buf.getvalue()


@dataclass(frozen=True)
class WrittenShard:
    file: str
    bytes: int
    sha256: str


def write_shard(folder: Path, name: str, table: pa.Table) -> WrittenShard:
    """Write ``table`` as shard ``name`` of the log in ``folder``, atomically; return size and hash."""
    data = encode_table(table)
    path = shard_path(folder, name)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, data)
    return WrittenShard(name, len(data), sha256_bytes(data))


def check_shard(folder: Path, record: ShardRecord, deep: bool = False,
                camera_shape: Sequence[int] = S.CAMERA_SHAPE, *, digest: bool = True) -> None:
    """Raise :class:`CorruptShardError` unless the file matches ``record``.

    Presence and size always; sha256 unless ``digest=False`` (a resumed collection's
    cheap check); ``deep`` also parses the file and compares its row count, camera
    shape and schema with what the manifest says.
    """
    path = shard_path(folder, record.file)
    if not path.is_file():
        raise CorruptShardError(record.file, "the file is missing")
    size = path.stat().st_size
    if size != record.bytes:
        raise CorruptShardError(record.file, f"{size} bytes on disk, the manifest says {record.bytes} (truncated?)")
    if not digest:
        return
    actual = sha256_file(path)
    if actual != record.sha256:
        raise CorruptShardError(record.file, f"sha256 {actual[:12]}... differs from the manifest's "
                                             f"{record.sha256[:12]}...")
    if deep:
        try:
            meta = pq.read_metadata(path)
            schema = pq.read_schema(path)
        except (pa.ArrowException, OSError) as e:
            raise CorruptShardError(record.file, f"not a readable Parquet file ({e})") from None
        if meta.num_rows != record.rows:
            raise CorruptShardError(record.file, f"{meta.num_rows} rows, the manifest says {record.rows}")
        check_camera_layout(record.file, schema, camera_shape)
        expected = S.row_schema(tuple(camera_shape))
        if not schema.remove_metadata().equals(expected.remove_metadata()):
            raise CorruptShardError(record.file, "its columns differ from the row schema")


def check_camera_layout(file: str, schema: pa.Schema, camera_shape: Sequence[int]) -> None:
    """Raise :class:`CorruptShardError` unless the shard's own record of its camera shape
    (the ``coopdrive.shapes`` schema metadata the writer stores) is ``camera_shape``, the
    manifest's: a manifest edited to another (H, W) of the same byte count would
    otherwise reshape every frame into noise without a word."""
    raw = (schema.metadata or {}).get(b"coopdrive.shapes")
    try:
        recorded = json.loads(raw)["camera"] if raw is not None else None
    except (ValueError, TypeError, KeyError):
        recorded = None
    if recorded is None:
        raise CorruptShardError(file, "its schema metadata holds no coopdrive.shapes camera entry")
    if list(recorded) != list(camera_shape):
        raise CorruptShardError(file, f"its camera frames are {list(recorded)} (T, C, H, W), the manifest's "
                                      f"shapes.camera says {list(camera_shape)}")


def read_shard(folder: Path, record: ShardRecord, columns: Sequence[str] | None = None) -> pa.Table:
    """The shard's table (only ``columns`` if given), after a plain Parquet read."""
    path = shard_path(folder, record.file)
    try:
        return pq.read_table(path, columns=list(columns) if columns is not None else None)
    except (pa.ArrowException, OSError) as e:
        raise CorruptShardError(record.file, f"Parquet read failed ({e})") from None
