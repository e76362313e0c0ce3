"""Frozen-backbone features, computed once into a cache next to the log.

The planner's image backbone never trains (omniv2x/backbone.py), so its features of a
logged frame are a fixed function of the frame: computing them once is exact and saves
the backbone's forward pass in every epoch. The cache lives in
``<log>/.features/<fingerprint[:16]>/``: one ``.npy`` of (rows, T, P, F) per shard and a
``meta.json`` naming the backbone's fingerprint and each shard's sha256. The fingerprint
is a sha256 of the backbone's class, its repr (layer hyper-parameters), its ``config``
if it has one, and every state-dict tensor's name, dtype, shape and bytes; another
backbone (other weights, other seed, other layers) has another fingerprint, so a cache
is never used for a backbone it was not made with. A re-collected shard (new sha256)
has its features recomputed.
"""

from __future__ import annotations

import contextlib

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import torch
from torch import nn

from coopdrive.data.atomic import atomic_write_bytes, atomic_write_text, remove_stale_temps
from coopdrive.data.manifest import ShardRecord, load_manifest
from coopdrive.data.rows import camera_to_numpy
from coopdrive.data.shards import check_camera_layout, check_shard, read_shard

FEATURES_DIR = ".features"
META_NAME = "meta.json"
LOCK_NAME = ".lock"  # held while a run computes the cache: two trainings on one log take turns
DTYPES = ("float32", "float16")


def backbone_fingerprint(backbone: nn.Module) -> str:
    """Hex sha256 identifying ``backbone``'s function: class, layers, config and weights."""
    h = hashlib.sha256()
    h.update(f"{type(backbone).__module__}.{type(backbone).__qualname__}\n{backbone!r}\n".encode())
    config = getattr(backbone, "config", None)
    if config is not None:
        h.update(repr(config).encode())
    for name, tensor in sorted(backbone.state_dict().items()):
        t = tensor.detach().cpu().contiguous().reshape(-1)
        h.update(f"{name}:{t.dtype}:{tuple(tensor.shape)}\n".encode())
        h.update(t.view(torch.uint8).numpy().tobytes())
    return h.hexdigest()


@dataclass
class FeatureCache:
    """Cached features of a log for one backbone: ``get(shard_file, row)`` -> (T, P, F)."""

    folder: Path
    fingerprint: str
    shape: tuple[int, int, int]  # (T, P, F)
    dtype: str
    arrays: dict[str, np.ndarray]  # shard file -> (rows, T, P, F), memory-mapped

    def get(self, shard_file: str, row: int) -> np.ndarray:
        return self.arrays[shard_file][row]


def _cache_dir(log_dir: Path, fingerprint: str) -> Path:
    return log_dir / FEATURES_DIR / fingerprint[:16]


def _read_meta(folder: Path) -> dict[str, Any]:
    try:
        return json.loads((folder / META_NAME).read_text())
    except (OSError, json.JSONDecodeError):
        return {}


@torch.no_grad()
def _features_of(backbone: nn.Module, camera: np.ndarray, batch_size: int, dtype: str) -> np.ndarray:
    """(n, T, 3, H, W) uint8 -> (n, T, P, F) features."""
    n, T = camera.shape[:2]
    device = next((p.device for p in backbone.parameters()), torch.device("cpu"))
    out = []
    for start in range(0, n, batch_size):
        images = torch.from_numpy(np.ascontiguousarray(camera[start:start + batch_size])).to(device)
        b = images.shape[0]
        patches = backbone(images.flatten(0, 1))  # (b*T, P, F)
        if patches.ndim != 3:
            raise ValueError(f"backbone must return (N, P, F) patch features, got {tuple(patches.shape)}")
        out.append(patches.reshape(b, T, *patches.shape[1:]).float().cpu().numpy().astype(dtype))
    return np.concatenate(out) if out else np.zeros((0, T, 0, 0), dtype)


def precompute_features(log_dir: str | Path, backbone: nn.Module, *, dtype: str = "float32",
                        batch_size: int = 64, keep_others: bool = False,
                        records: Sequence[ShardRecord] | None = None, verify: bool = True) -> FeatureCache:
    """Make (or complete) the feature cache of ``backbone`` for the log's shards.

    ``records``: only these shards (default: every shard of the manifest). Shards are
    checked against their sha256 before they are read (``verify=False``: the caller
    has just checked them). ``dtype`` float32
    keeps the features exact; float16 halves the cache. ``keep_others``: keep caches
    of other backbones (by default they are removed, being stale for this one).
    """
    if dtype not in DTYPES:
        raise ValueError(f"dtype={dtype!r} is not one of {DTYPES}")
    log_dir = Path(log_dir)
    manifest = load_manifest(log_dir)
    fingerprint = backbone_fingerprint(backbone)
    folder = _cache_dir(log_dir, fingerprint)
    folder.mkdir(parents=True, exist_ok=True)
    with _exclusive(folder / LOCK_NAME):  # a second run on the same log waits, then finds the cache made
        return _precompute(log_dir, manifest, backbone, fingerprint, folder, dtype, batch_size, keep_others,
                           records, verify)


@contextlib.contextmanager
def _exclusive(lock_path: Path):
    """Hold an exclusive lock on ``lock_path`` (POSIX ``flock``; no lock where there is none)."""
    try:
        import fcntl
    except ImportError:  # Windows: one writer at a time is the caller's to ensure
        yield
        return
    with open(lock_path, "a") as f:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)


def _precompute(log_dir: Path, manifest, backbone: nn.Module, fingerprint: str, folder: Path, dtype: str,
                batch_size: int, keep_others: bool, records, verify: bool) -> FeatureCache:
    remove_stale_temps(folder)
    meta = _read_meta(folder)
    if meta.get("fingerprint") != fingerprint or meta.get("dtype") != dtype:
        meta = {"fingerprint": fingerprint, "backbone": f"{type(backbone).__module__}.{type(backbone).__qualname__}",
                "dtype": dtype, "shape": None, "shards": {}}
    was_training = backbone.training
    backbone.eval()  # frozen: batch norm / dropout in eval, as in the planner
    try:
        for record in (manifest.shards if records is None else records):
            entry = meta["shards"].get(record.file)
            npy = folder / (Path(record.file).stem + ".npy")
            if entry and entry.get("sha256") == record.sha256 and npy.is_file():
                continue
            if verify:
                check_shard(log_dir, record, camera_shape=manifest.camera_shape)
            table = read_shard(log_dir, record, columns=["camera"])
            check_camera_layout(record.file, table.schema, manifest.camera_shape)
            feats = _features_of(backbone, camera_to_numpy(table["camera"], manifest.camera_shape),
                                 batch_size, dtype)
            buf = io.BytesIO()
            np.save(buf, feats)
            atomic_write_bytes(npy, buf.getvalue())
            meta["shape"] = list(feats.shape[1:])
            meta["shards"][record.file] = {"sha256": record.sha256, "rows": record.rows, "npy": npy.name}
            atomic_write_text(folder / META_NAME, json.dumps(meta, indent=1) + "\n")
    finally:
        backbone.train(was_training)
    if not keep_others:
        for other in (log_dir / FEATURES_DIR).iterdir():
            if other.is_dir() and other != folder:
                for p in other.iterdir():
                    p.unlink(missing_ok=True)
                other.rmdir()
    if records is not None and not records:
        return FeatureCache(folder, fingerprint, (0, 0, 0), dtype, {})  # nothing of this log is read
    cache = load_features(log_dir, fingerprint=fingerprint, records=records)
    if cache is None:
        raise RuntimeError(f"feature cache in {folder} is incomplete right after computing it")
    return cache


def load_features(log_dir: str | Path, backbone: nn.Module | None = None, *, fingerprint: str | None = None,
                  records: Sequence[ShardRecord] | None = None) -> FeatureCache | None:
    """The current cache for ``backbone`` (or ``fingerprint``) if it covers ``records``
    (default: every shard of the log), else None."""
    log_dir = Path(log_dir)
    fingerprint = fingerprint or backbone_fingerprint(backbone)
    folder = _cache_dir(log_dir, fingerprint)
    meta = _read_meta(folder)
    if meta.get("fingerprint") != fingerprint or not meta.get("shape"):
        return None
    if records is None:
        records = load_manifest(log_dir).shards
    arrays: dict[str, np.ndarray] = {}
    shape = tuple(meta["shape"])
    for record in records:
        entry = meta["shards"].get(record.file)
        if not entry or entry.get("sha256") != record.sha256:
            return None  # missing or made from an older version of this shard
        try:
            arr = np.load(folder / entry["npy"], mmap_mode="r")
        except (OSError, ValueError):
            return None
        if arr.shape != (record.rows, *shape) or arr.dtype != np.dtype(meta["dtype"]):
            return None
        arrays[record.file] = arr
    return FeatureCache(folder, fingerprint, shape, meta["dtype"], arrays)  # type: ignore[arg-type]
