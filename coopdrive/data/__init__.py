"""Driving logs: parallel, resumable collection to Parquet shards, and the imitation dataset.

    from coopdrive.data import LogDataset, plan_specs
    from coopdrive.data.collect import collect
    collect("logs/S", source, plan_specs("S", config, 100), workers=4)   # manifest + shards
    ds = LogDataset("logs/S", split="train", fraction=0.1)               # planner tensors

The row contract is :mod:`coopdrive.data.schema`; episode sources and their registry
are :mod:`coopdrive.data.sources`. Names are imported on first use, so collection
workers (which only need pyarrow and numpy) do not pay for torch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "SCHEMA_VERSION": "coopdrive.data.schema", "row_schema": "coopdrive.data.schema",
    "EpisodeSpec": "coopdrive.data.sources", "EpisodeSource": "coopdrive.data.sources",
    "ResolvedSource": "coopdrive.data.sources", "register_source": "coopdrive.data.sources",
    "get_source": "coopdrive.data.sources", "plan_specs": "coopdrive.data.sources",
    "episode_seed": "coopdrive.data.sources",
    "finalise_targets": "coopdrive.data.targets",
    "CollectResult": "coopdrive.data.collect",
    "load_manifest": "coopdrive.data.manifest",
    "verify_log": "coopdrive.data.verify", "CorruptShardError": "coopdrive.data.shards",
    "LogDataset": "coopdrive.data.dataset", "ReplayOptions": "coopdrive.data.replay",
    "precompute_features": "coopdrive.data.features", "backbone_fingerprint": "coopdrive.data.features",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'coopdrive.data' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
