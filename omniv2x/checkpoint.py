"""Checkpoints: a folder with `model.safetensors` (every weight and buffer, including the
frozen backbone and the displacement normalisation statistics) and `config.json` (format,
kind, the full PlannerConfig, and the normalisation statistics echoed for humans).

Loading reads JSON and safetensors only: nothing is ever unpickled. Files are written
to a temporary name and renamed, so a crash never leaves a half-written checkpoint.

Loading checks before it allocates: the config, then the safetensors header (every
tensor's dtype, shape and byte range against the file's size) against the shapes of the
planner the config describes, built on torch's meta device (shapes only, no memory);
only then is the planner built and the weights read, and every weight must be finite.
So a 1 KB config that asks for a huge planner is refused in milliseconds. Every
problem is a :class:`CheckpointError` naming the file.

`init_from_checkpoint` is the fine-tuning entry: it copies every weight a checkpoint has
into a planner built for a richer task (e.g. pretrained ego-only, fine-tuned with the MAP
encoder) and reports which modules start fresh.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from .config import PlannerConfig
from .planner import KINDS, PlannerBase, build_planner, resolve_config

FORMAT = "omniv2x-planner"
VERSION = 1
WEIGHTS_FILE = "model.safetensors"
CONFIG_FILE = "config.json"
HEADER_LENGTH_BYTES = 8  # a safetensors file opens with its JSON header's length, u64 little-endian
MAX_HEADER_BYTES = 100_000_000  # the safetensors library's own limit on the JSON header
DTYPE_BYTES = {"BOOL": 1, "U8": 1, "I8": 1, "F8_E4M3": 1, "F8_E5M2": 1, "I16": 2, "U16": 2, "F16": 2,
               "BF16": 2, "I32": 4, "U32": 4, "F32": 4, "I64": 8, "U64": 8, "F64": 8}  # bytes per element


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
    try:
        meta = json.loads(file.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{file}: not valid JSON ({err})") from None
    except OSError as err:
        raise CheckpointError(f"{file}: cannot be read ({err.strerror})") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{file}: must hold a JSON object, not a {type(meta).__name__}")
    if meta.get("format") != FORMAT or meta.get("version") != VERSION:
        raise CheckpointError(f"{file}: format {meta.get('format')!r} version "
                              f"{meta.get('version')!r}, expected {FORMAT!r} version {VERSION}")
    kind = meta.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise CheckpointError(f"{file}: kind {kind!r} is not a planner kind; known kinds: {sorted(KINDS)}")
    config = meta.get("config")
    if not isinstance(config, dict):
        raise CheckpointError(f"{file}: config must be a JSON object, not {type(config).__name__}")
    try:
        return kind, PlannerConfig.from_dict(config)
    except (TypeError, ValueError, ArithmeticError) as err:
        raise CheckpointError(f"{file}: bad config: {err}") from None


def read_weight_shapes(path: str | os.PathLike) -> dict[str, tuple[int, ...]]:
    """{tensor name: shape} from the safetensors header of the checkpoint folder `path`,
    after checking that every tensor's bytes lie inside the file (a truncated file fails
    here); reads the header only."""
    file = Path(path) / WEIGHTS_FILE
    if not file.is_file():
        raise CheckpointError(f"{file}: no such weights file")
    size = file.stat().st_size
    with open(file, "rb") as f:
        head = f.read(HEADER_LENGTH_BYTES)
        if len(head) < HEADER_LENGTH_BYTES:
            raise CheckpointError(f"{file}: not a safetensors file ({size} bytes)")
        n = int.from_bytes(head, "little")
        if n > min(size - HEADER_LENGTH_BYTES, MAX_HEADER_BYTES):
            raise CheckpointError(f"{file}: its header claims {n} bytes, the file has {size}: truncated, or "
                                  "not a safetensors file")
        raw = f.read(n)
    try:
        header = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise CheckpointError(f"{file}: garbled safetensors header ({err})") from None
    if not isinstance(header, dict):
        raise CheckpointError(f"{file}: garbled safetensors header (a {type(header).__name__}, not an object)")
    data_bytes = size - HEADER_LENGTH_BYTES - n
    shapes = {}
    for name, entry in header.items():
        if name == "__metadata__":
            continue
        ok = (isinstance(entry, dict) and entry.get("dtype") in DTYPE_BYTES
              and isinstance(entry.get("shape"), list) and isinstance(entry.get("data_offsets"), list)
              and all(isinstance(d, int) and d >= 0 for d in entry["shape"] + entry["data_offsets"])
              and len(entry["data_offsets"]) == 2)
        if not ok:
            raise CheckpointError(f"{file}: garbled safetensors header entry for tensor {name!r}: {entry!r}"[:300])
        begin, end = entry["data_offsets"]
        if not begin <= end <= data_bytes:
            raise CheckpointError(f"{file}: tensor {name!r} lies at bytes {begin}..{end} of a {data_bytes}-byte "
                                  "data section: the file is truncated")
        if end - begin != math.prod(entry["shape"]) * DTYPE_BYTES[entry["dtype"]]:
            raise CheckpointError(f"{file}: tensor {name!r} of shape {entry['shape']} {entry['dtype']} "
                                  f"does not fill its {end - begin} bytes")
        shapes[name] = tuple(entry["shape"])
    return shapes


def load_planner(path: str | os.PathLike, config: str | PlannerConfig | dict | None = None,
                 kind: str | None = None, backbone: nn.Module | None = None) -> PlannerBase:
    """Load a checkpoint folder into a new planner (returned in eval mode).

    `config` / `kind`, if given, are what the caller expects: any difference from the
    checkpoint is an error listing every differing key. `backbone` replaces the default
    conv backbone when the checkpoint was trained with a user backbone (its weights are
    in the checkpoint and are loaded into it).
    """
    saved_kind, saved_cfg = read_config(path)
    if kind is not None and kind != saved_kind:
        raise CheckpointError(f"{path}: checkpoint is a {saved_kind!r} planner, asked for {kind!r}")
    if config is not None:
        diff = saved_cfg.diff(resolve_config(config))
        if diff:
            lines = "\n".join(f"  {k}: checkpoint {a!r}, given {b!r}" for k, (a, b) in diff.items())
            raise CheckpointError(f"{path}: config mismatch in keys {sorted(diff)}:\n{lines}")

    file = Path(path) / WEIGHTS_FILE
    saved = read_weight_shapes(path)
    with torch.device("meta"):  # the config's shapes without allocating them
        expected = {k: tuple(v.shape) for k, v in
                    build_planner(saved_cfg, kind=saved_kind, backbone=backbone).state_dict().items()}
    missing = sorted(set(expected) - set(saved))
    unexpected = sorted(set(saved) - set(expected))
    wrong = sorted(k for k in set(saved) & set(expected) if saved[k] != expected[k])
    if missing or unexpected or wrong:
        raise CheckpointError(f"{path}: weights do not fit the config: missing {missing[:10]}, "
                              f"unexpected {unexpected[:10]}, wrong shape {wrong[:10]}")
    state = _finite_weights(file)
    model = build_planner(saved_cfg, kind=saved_kind, backbone=backbone)
    model.load_state_dict(state, strict=True)
    return model.eval()


@dataclass(frozen=True)
class InitReport:
    """What `init_from_checkpoint` did.

    loaded: state keys copied from the checkpoint (the normaliser's `normalizer.mean` and
    `normalizer.std` among them). fresh: the model's modules (or single tensors) the
    checkpoint lacks, which keep their fresh initialisation; each is the shortest dotted
    prefix all of whose tensors are fresh, e.g. "context.lane_decoder". unused: checkpoint
    tensors the model has no place for (e.g. the map encoder, loading into a model
    without use_map).
    """

    loaded: list[str]
    fresh: list[str]
    unused: list[str]


def _fresh_prefixes(fresh: set[str], all_keys: list[str]) -> list[str]:
    """The shortest dotted prefixes that cover `fresh` and nothing else of `all_keys`."""
    out: set[str] = set()
    for key in fresh:
        parts = key.split(".")
        for n in range(1, len(parts) + 1):
            prefix = ".".join(parts[:n])
            under = [k for k in all_keys if k == prefix or k.startswith(prefix + ".")]
            if all(k in fresh for k in under):
                out.add(prefix)
                break
    return sorted(out)


def _finite_weights(file: Path, keys=None) -> dict[str, torch.Tensor]:
    """The tensors of a weights file, checked readable and (those in ``keys``, default all) finite."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    try:
        state = load_file(str(file))
    except (SafetensorError, OSError) as err:
        raise CheckpointError(f"{file}: unreadable weights ({err})") from None
    not_finite = sorted(k for k in (state if keys is None else keys)
                        if state[k].is_floating_point() and not torch.isfinite(state[k]).all())
    if not_finite:
        more = f" (and {len(not_finite) - 1} more: {not_finite[1:6]})" if len(not_finite) > 1 else ""
        raise CheckpointError(f"{file}: tensor {not_finite[0]!r} holds NaN or inf{more}")
    return state


def init_from_checkpoint(model: PlannerBase, path: str | os.PathLike) -> InitReport:
    """Copy into `model` every weight and buffer of the checkpoint folder `path` it has a
    place for (the displacement normaliser included), leaving the rest freshly initialised.

    For fine-tuning from a planner trained on less (no MAP, no V2X). A tensor of the same
    name but another shape is a CheckpointError naming each such key with both shapes (a
    different d_model, horizon, ...); so is a checkpoint with no tensor in common.
    """

    read_config(path)  # a readable planner checkpoint, whatever its config
    file = Path(path) / WEIGHTS_FILE
    saved = read_weight_shapes(path)
    own = model.state_dict()
    wrong = sorted(k for k in set(saved) & set(own) if saved[k] != tuple(own[k].shape))
    if wrong:
        lines = "\n".join(f"  {k}: checkpoint {list(saved[k])}, model {list(own[k].shape)}" for k in wrong)
        raise CheckpointError(f"{path}: {len(wrong)} tensor(s) differ in shape from the model:\n{lines}")
    loaded = sorted(set(saved) & set(own))
    if not loaded:
        raise CheckpointError(f"{path}: the checkpoint shares no tensor name with the model "
                              f"(checkpoint has {sorted(saved)[:5]}..., model {sorted(own)[:5]}...)")
    state = _finite_weights(file, loaded)
    with torch.no_grad():
        for key in loaded:
            own[key].copy_(state[key])  # state_dict() tensors share storage with the model
    fresh = set(own) - set(saved)
    return InitReport(loaded=loaded, fresh=_fresh_prefixes(fresh, list(own)),
                      unused=sorted(set(saved) - set(own)))
