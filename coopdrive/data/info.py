"""What ``coopdrive logs info`` reports: counts, size on disk, per-scenario breakdown,
feature caches, and one sample row described column by column."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pyarrow as pa

from coopdrive.data.manifest import load_manifest
from coopdrive.data.shards import read_shard


def _size_on_disk(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def _describe_value(value: Any, arrow_type: pa.DataType) -> str:
    """A short text for one cell: scalars as they are, arrays by shape, lists by length."""
    if value is None:
        return "null"
    if pa.types.is_fixed_size_binary(arrow_type):
        return f"{len(value)} bytes"
    if pa.types.is_fixed_size_list(arrow_type):
        shape, t = [], arrow_type
        while pa.types.is_fixed_size_list(t):
            shape.append(t.list_size)
            t = t.value_type
        return f"{t} {tuple(shape)}"
    if pa.types.is_list(arrow_type):
        if pa.types.is_binary(arrow_type.value_type):
            return f"{len(value)} frames, {sum(len(v) for v in value)} B"
        return f"{len(value)} entries"
    if isinstance(value, float):
        return f"{value:.3f}"
    return str(value)


def log_info(folder: str | Path) -> dict[str, Any]:
    """The figures ``logs info`` prints, as a JSON-able dict."""
    folder = Path(folder)
    m = load_manifest(folder)
    per: dict[str, dict[str, int]] = {}
    for s in m.shards:
        d = per.setdefault(s.scenario, {"shards": 0, "episodes": 0, "rows": 0, "bytes": 0})
        d["shards"] += 1
        d["episodes"] += len(s.episodes)
        d["rows"] += s.rows
        d["bytes"] += s.bytes
    features = []
    for meta in sorted((folder / ".features").glob("*/meta.json")):
        try:
            d = json.loads(meta.read_text())
        except (OSError, json.JSONDecodeError):
            continue
        features.append({"fingerprint": d.get("fingerprint", "")[:16], "backbone": d.get("backbone"),
                         "dtype": d.get("dtype"), "shape": d.get("shape"), "shards": len(d.get("shards", {}))})
    sample = None
    if m.shards:
        table = read_shard(folder, m.shards[0]).slice(0, 1)
        row = table.to_pylist()[0]
        sample = {"shard": m.shards[0].file,
                  "columns": {f.name: _describe_value(row[f.name], f.type) for f in table.schema}}
    totals = m.totals()
    return {
        "folder": str(folder), "schema_version": m.schema_version, "package_version": m.package_version,
        "source": m.source, "request": m.request, "totals": totals,
        "samples_per_episode": totals["rows"] / totals["episodes"] if totals["episodes"] else 0.0,
        "bytes_per_sample": totals["bytes"] / totals["rows"] if totals["rows"] else 0.0,
        "size_on_disk": _size_on_disk(folder), "scenarios": per, "camera_shape": list(m.camera_shape),
        "v2x_replay": sorted(m.replay), "feature_caches": features, "sample_row": sample,
    }


def _mb(n: int) -> str:
    return f"{n / 1e6:.2f} MB"


def format_info(info: dict[str, Any]) -> str:
    t = info["totals"]
    lines = [
        f"log {info['folder']} (schema v{info['schema_version']}, coopdrive {info['package_version']}"
        + (f", source {info['source']}" if info["source"] else "") + ")",
        f"  {t['episodes']} episodes, {t['rows']} samples in {t['shards']} shards; "
        f"{info['samples_per_episode']:.1f} samples/episode, {info['bytes_per_sample']:.0f} B/sample",
        f"  size on disk {_mb(info['size_on_disk'])} (shards {_mb(t['bytes'])}); camera uint8 {tuple(info['camera_shape'])}",
        "  per scenario:",
    ]
    width = max([8] + [len(s) for s in info["scenarios"]])
    lines.append(f"    {'scenario':<{width}}  episodes  samples  shards        size")
    for name, d in sorted(info["scenarios"].items()):
        lines.append(f"    {name:<{width}}  {d['episodes']:>8}  {d['rows']:>7}  {d['shards']:>6}  {_mb(d['bytes']):>10}")
    if info["v2x_replay"]:
        lines.append(f"  V2X replay context for: {', '.join(info['v2x_replay'])}")
    for f in info["feature_caches"]:
        lines.append(f"  feature cache {f['fingerprint']}: {f['backbone']} {f['dtype']} {f['shape']}, "
                     f"{f['shards']} shards")
    if info["sample_row"]:
        lines.append(f"  sample row ({info['sample_row']['shard']}, row 0):")
        cols = info["sample_row"]["columns"]
        w = max(len(c) for c in cols)
        lines += [f"    {c:<{w}}  {v}" for c, v in cols.items()]
    return "\n".join(lines)
