"""Checkpoints: a folder with `model.safetensors` (every weight and buffer, including the
frozen backbone and the displacement normalisation statistics) and `config.json` (format,
kind, the full PlannerConfig, and the normalisation statistics echoed for humans).

Loading reads JSON and safetensors only: nothing is ever unpickled. Files are written
to a temporary name and renamed, so a crash never leaves a half-written checkpoint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from torch import nn

from .config import PlannerConfig
from .planner import PlannerBase, build_planner, resolve_config

FORMAT = "omniv2x-planner"
VERSION = 1
WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"


class CheckpointError(ValueError):
    """A checkpoint that does not match what the caller asked for, or is malformed."""


def _atomic_write(path: Path, write) -> None:
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    os.replace(tmp, path)


def save_planner(model: PlannerBase, path: str | os.PathLike) -> Path:
    """Write `model` to the folder `path` (created if needed); returns the folder."""
    from safetensors.torch import save_file

    folder = Path(path)
    folder.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous().clone() for k, v in model.state_dict().items()}
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "kind": model.kind,
        "config": model.cfg.to_dict(),
        "normalization": {"mean_m": model.normalizer.mean.tolist(),
                          "std_m": model.normalizer.std.tolist()},
    }
    _atomic_write(folder / WEIGHTS_FILE,
                  lambda p: save_file(state, str(p), metadata={"format": FORMAT,
                                                               "kind": model.kind}))
    _atomic_write(folder / CONFIG_FILE, lambda p: p.write_text(json.dumps(meta, indent=2)))
    return folder


def read_config(path: str | os.PathLike) -> tuple[str, PlannerConfig]:
    """(kind, config) of the checkpoint folder `path`."""
    file = Path(path) / CONFIG_FILE
    if not file.is_file():
        raise CheckpointError(f"{file}: no such checkpoint config")
    meta = json.loads(file.read_text())
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise CheckpointError(f"{file}: format {meta.get('format')!r} version "
                              f"{meta.get('version')!r}, expected {FORMAT!r} version {VERSION}")
    try:
        return meta["kind"], PlannerConfig.from_dict(meta["config"])
    except (KeyError, TypeError, ValueError) as err:
        raise CheckpointError(f"{file}: bad config: {err}") from err


def load_planner(path: str | os.PathLike, config: str | PlannerConfig | dict | None = None,
                 kind: str | None = None, backbone: nn.Module | None = None) -> PlannerBase:
    """Load a checkpoint folder into a new planner (returned in eval mode).

    `config` / `kind`, if given, are what the caller expects: any difference from the
    checkpoint is an error listing every differing key. `backbone` replaces the default
    conv backbone when the checkpoint was trained with a user backbone (its weights are
    in the checkpoint and are loaded into it).
    """
    from safetensors.torch import load_file

    saved_kind, saved_cfg = read_config(path)
    if kind is not None and kind != saved_kind:
        raise CheckpointError(f"{path}: checkpoint is a {saved_kind!r} planner, asked for {kind!r}")
    if config is not None:
        diff = saved_cfg.diff(resolve_config(config))
        if diff:
            lines = "\n".join(f"  {k}: checkpoint {a!r}, given {b!r}" for k, (a, b) in diff.items())
            raise CheckpointError(f"{path}: config mismatch in keys {sorted(diff)}:\n{lines}")
    model = build_planner(saved_cfg, kind=saved_kind, backbone=backbone)
    state = load_file(str(Path(path) / WEIGHTS_FILE))
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    wrong = sorted(k for k in set(state) & set(expected) if state[k].shape != expected[k].shape)
    if missing or unexpected or wrong:
        raise CheckpointError(f"{path}: weights do not fit the config: missing {missing}, "
                              f"unexpected {unexpected}, wrong shape {wrong}")
    model.load_state_dict(state, strict=True)
    return model.eval()
