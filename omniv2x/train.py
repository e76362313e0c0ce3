"""The imitation training loop: a planner, in-memory tensors, and a resumable output folder.

    data = omniv2x.stack_samples(dataset)              # {key: (N, ...)} from tensor dicts
    model = omniv2x.build_planner("small")
    model.fit_normalizer(data["disp"])                 # the training split's targets
    result = omniv2x.train(model, data, TrainConfig(steps=20_000), "runs/x")

The loop, per step: a batch of `batch_size` rows from a seeded permutation of the N
rows (an epoch is one pass; its last partial batch is dropped so every batch has the
same size), `model.loss(batch, generator=...)` with the flow-time and noise draws from a
second seeded generator, AdamW (weight decay on the matrices only, not on biases,
norms' gains or 1-D tables), the gradient norm clipped to `grad_clip`, a linear warm-up
then cosine learning rate, and an exponential moving average (EMA) of the weights. The
EMA copy is the planner that is validated and saved.

The output folder:

    planner/       the EMA planner (save_planner): at every checkpoint and at the end
    state/         what resuming needs: the trained and EMA weights (safetensors), the
                   optimiser, scheduler, step, both generators and the global torch
                   generators (dropout), the epoch's permutation and position
                   (trainer.pt, loadable with torch.load(weights_only=True)), and
                   meta.json (the config and data fingerprint it was written for)
    metrics.csv    one row per log / validation step: step, loss (+ its parts), lr,
                   grad_norm, samples_per_s, val_* columns
    tb/            the same scalars as TensorBoard events, when tensorboard is installed
    train.json     config, data size and keys, device, final metrics, paths

`state/` is replaced atomically: written to a temporary folder, fsynced, then swapped in
by two renames (a kill between them leaves the complete previous state as `.state.old`,
which the next run puts back). So a kill at any instant leaves one complete state.
Resuming (`resume=True`, the default) continues bit for bit: the weights after a killed
and resumed run equal those of an uninterrupted one (same device and thread count).
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import hashlib
import io
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import nn

from .checkpoint import save_planner
from .planner import PlannerBase

STATE_DIR = "state"
STATE_TMP = ".state.tmp"
STATE_OLD = ".state.old"
PLANNER_DIR = "planner"
METRICS_FILE = "metrics.csv"
TRAIN_JSON = "train.json"
TB_DIR = "tb"
STATE_FORMAT = "omniv2x-train-state"
STATE_VERSION = 1
BASE_COLUMNS = ["step", "loss", "flow", "lr", "grad_norm", "samples_per_s"]
# TrainConfig fields that only say how often to report or where to run: a resume may
# change them; every other field shapes the weights and must match the saved state.
CADENCE_FIELDS = ("log_every", "val_every", "checkpoint_every", "device")
EMA_WARMUP = 10  # the EMA's decay at update k is min(ema_decay, (1 + k) / (EMA_WARMUP + k))


class TrainingError(RuntimeError):
    """Training stopped: a non-finite loss or gradient, or a state that does not fit."""


@dataclass(frozen=True)
class TrainConfig:
    """How to train. lr in 1/step units of AdamW; steps count optimiser steps."""

    steps: int  # optimiser steps in all
    batch_size: int = 64  # rows per step
    lr: float = 1e-3  # peak learning rate, reached at the end of the warm-up
    weight_decay: float = 0.01  # AdamW's decoupled weight decay, matrices only
    warmup_steps: int = 200  # linear warm-up from lr / warmup_steps to lr
    min_lr_ratio: float = 0.05  # the cosine ends at lr * min_lr_ratio
    grad_clip: float = 1.0  # max global gradient L2 norm; math.inf: measure only
    ema_decay: float = 0.999  # per-step decay of the weights' moving average
    seed: int = 0  # batches draw from Generator(seed), the flow's draws from seed + 1
    log_every: int = 50  # steps between metrics rows (and the progress bar's numbers)
    val_every: int = 500  # steps between `validate` calls (when given)
    checkpoint_every: int = 500  # steps between planner/ and state/ writes
    device: str = "auto"  # "auto" (cuda if available, else cpu), "cpu", "cuda", "cuda:1", ...

    def __post_init__(self) -> None:
        def fail(name: str, expected: str) -> None:
            raise ValueError(f"TrainConfig: {name}={getattr(self, name)!r}, expected {expected}")

        for name in ("steps", "batch_size", "log_every", "val_every", "checkpoint_every"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                fail(name, "an int >= 1")
        for name in ("warmup_steps", "seed"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                fail(name, "an int >= 0")
        for name in ("lr", "weight_decay", "min_lr_ratio", "grad_clip", "ema_decay"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or math.isnan(value):
                fail(name, "a number")
        if not 0 < self.lr < math.inf:
            fail("lr", "a finite number > 0")
        if not 0 <= self.weight_decay < math.inf:
            fail("weight_decay", "a finite number >= 0")
        if not 0 <= self.min_lr_ratio <= 1:
            fail("min_lr_ratio", "a number in [0, 1]")
        if not self.grad_clip > 0:
            fail("grad_clip", "a number > 0 (math.inf to measure without clipping)")
        if not 0 <= self.ema_decay < 1:
            fail("ema_decay", "a number in [0, 1)")
        if not isinstance(self.device, str) or not (
                self.device in ("auto", "cpu", "cuda") or self.device.startswith(("cuda:", "mps"))):
            fail("device", "'auto', 'cpu', 'cuda' or 'cuda:N'")

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class TrainResult:
    """What `train` did. metrics: the last logged training numbers and the last validation
    (val_* keys). ema_model: the EMA planner (what planner/ holds), in eval mode.
    resumed_from: the step the run resumed at (0 for a fresh start)."""

    steps: int
    metrics: dict[str, float]
    out_dir: Path
    planner: Path
    state: Path
    metrics_csv: Path
    train_json: Path
    tensorboard: Path | None
    resumed_from: int
    seconds: float
    ema_model: PlannerBase | None = None
    paths: dict[str, str | None] = field(default_factory=dict)


# --------------------------------------------------------------------------- data


def stack_samples(dataset: Any) -> dict[str, torch.Tensor]:
    """A Dataset of tensor dicts (or a list of dicts) -> one dict of stacked (N, ...) tensors.

    Every item must have the same keys and, per key, the same shape and dtype.
    """
    n = len(dataset)
    if n == 0:
        raise ValueError("stack_samples: the dataset is empty")
    first = dataset[0]
    if not isinstance(first, Mapping):
        raise TypeError(f"stack_samples: items must be dicts of tensors, item 0 is a {type(first).__name__}")
    keys = sorted(first)
    columns: dict[str, list[torch.Tensor]] = {k: [] for k in keys}
    for i in range(n):
        item = first if i == 0 else dataset[i]
        if sorted(item) != keys:
            missing, extra = sorted(set(keys) - set(item)), sorted(set(item) - set(keys))
            raise ValueError(f"stack_samples: item {i} has keys {sorted(item)}, item 0 has {keys} "
                             f"(missing {missing}, extra {extra})")
        for k in keys:
            value = item[k]
            if not isinstance(value, torch.Tensor):
                raise TypeError(f"stack_samples: item {i} key {k!r} is a {type(value).__name__}, not a tensor")
            ref = columns[k][0] if columns[k] else value
            if value.shape != ref.shape or value.dtype != ref.dtype:
                raise ValueError(f"stack_samples: item {i} key {k!r} is {tuple(value.shape)} {value.dtype}, "
                                 f"item 0 has {tuple(ref.shape)} {ref.dtype}")
            columns[k].append(value)
    return {k: torch.stack(v) for k, v in columns.items()}


def _check_data(data: Mapping[str, torch.Tensor], batch_size: int) -> int:
    if not isinstance(data, Mapping) or not data:
        raise ValueError("train: data must be a non-empty dict of (N, ...) tensors (see stack_samples)")
    bad = sorted(k for k, v in data.items() if not isinstance(v, torch.Tensor) or v.ndim == 0)
    if bad:
        raise ValueError(f"train: data[{bad[0]!r}] is not an (N, ...) tensor")
    sizes = {k: int(v.shape[0]) for k, v in data.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"train: data tensors disagree on N: {sizes}")
    if "disp" not in data:
        raise ValueError(f"train: data needs the target 'disp' (N, H, 2); it has {sorted(data)}")
    n = next(iter(sizes.values()))
    if n < batch_size:
        raise ValueError(f"train: {n} rows cannot fill one batch of batch_size={batch_size}")
    return n


def data_fingerprint(data: Mapping[str, torch.Tensor]) -> dict:
    """Size, per-key shapes and dtypes, and a sha256 of the targets: what a saved state
    must have been trained on (hashing `disp` alone keeps it cheap on image data)."""
    disp = data["disp"].detach().cpu().contiguous()
    return {"rows": int(disp.shape[0]),
            "keys": {k: [str(v.dtype).removeprefix("torch."), *map(int, v.shape[1:])]
                     for k, v in sorted(data.items())},
            "disp_sha256": hashlib.sha256(disp.numpy().tobytes()).hexdigest()}


# --------------------------------------------------------------------------- schedule, EMA


def lr_factor(step: int, cfg: TrainConfig) -> float:
    """Learning rate at optimiser step `step` (0-based) over cfg.lr: (step + 1) / warmup_steps
    during the warm-up, then a cosine from 1 down to min_lr_ratio, reached at step cfg.steps."""
    if step < cfg.warmup_steps:
        return (step + 1) / cfg.warmup_steps
    progress = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
    return cfg.min_lr_ratio + (1.0 - cfg.min_lr_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


def lr_at(step: int, cfg: TrainConfig) -> float:
    """The learning rate that optimiser step `step` (0-based) uses."""
    return cfg.lr * lr_factor(step, cfg)


class EMA:
    """A shadow copy of a model whose floating-point weights track an exponential moving
    average: after update k (0-based), w_ema <- d_k w_ema + (1 - d_k) w with
    d_k = min(decay, (1 + k) / (EMA_WARMUP + k)), so early updates follow the model closely
    instead of keeping the initial weights for ~1 / (1 - decay) steps. Buffers (the
    normaliser's statistics) and integer tensors are copied as they are.
    """

    def __init__(self, model: nn.Module, decay: float) -> None:
        self.decay = decay
        self.updates = 0
        self.model = copy.deepcopy(model).requires_grad_(False).eval()

    def decay_at(self, k: int) -> float:
        return min(self.decay, (1 + k) / (EMA_WARMUP + k))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        d = self.decay_at(self.updates)
        source = dict(model.named_parameters())
        pairs = [(shadow, source[name].detach()) for name, shadow in self.model.named_parameters()
                 if source[name].requires_grad]
        if pairs:  # shadow + (1 - d)(live - shadow), one fused call over every tensor
            torch._foreach_lerp_([s for s, _ in pairs], [w for _, w in pairs], 1.0 - d)
        live_buffers = dict(model.named_buffers())
        for name, shadow in self.model.named_buffers():
            shadow.copy_(live_buffers[name])
        self.updates += 1


# --------------------------------------------------------------------------- files


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_synced(path: Path, payload: bytes) -> None:
    with open(path, "wb") as f:
        f.write(payload)
        f.flush()
        os.fsync(f.fileno())


def write_bytes_atomic(path: Path, payload: bytes) -> None:
    """Write ``path`` through a synced temporary file and a rename: a kill leaves the old file or the new."""
    tmp = path.with_name(path.name + ".tmp")
    _write_synced(tmp, payload)
    os.replace(tmp, path)


def write_json_atomic(path: Path, obj: Any) -> None:
    write_bytes_atomic(path, json.dumps(obj, indent=2).encode())


def _cpu(obj: Any) -> Any:
    """A copy of a nested dict / list / tuple with every tensor moved to the CPU."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu().clone()
    if isinstance(obj, dict):
        return {k: _cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_cpu(v) for v in obj)
    return obj


def _weights_bytes(module: nn.Module) -> bytes:
    from safetensors.torch import save

    return save({k: v.detach().cpu().contiguous().clone() for k, v in module.state_dict().items()})


def recover_state(out_dir: Path) -> Path | None:
    """The complete state folder of `out_dir`, after finishing a swap a kill interrupted."""
    state, old, tmp = out_dir / STATE_DIR, out_dir / STATE_OLD, out_dir / STATE_TMP
    if not state.is_dir() and old.is_dir():
        os.replace(old, state)  # killed between the two renames: the old state is complete
    if old.is_dir():
        shutil.rmtree(old)
    if tmp.is_dir():
        shutil.rmtree(tmp)  # killed while writing: never swapped in
    return state if state.is_dir() else None


def write_state(out_dir: Path, files: dict[str, bytes]) -> Path:
    """Replace out_dir/state/ by a folder holding `files`, atomically (module docstring)."""
    state, old, tmp = out_dir / STATE_DIR, out_dir / STATE_OLD, out_dir / STATE_TMP
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    for name, payload in files.items():
        _write_synced(tmp / name, payload)
    _fsync_dir(tmp)
    if state.exists():
        os.replace(state, old)
    os.replace(tmp, state)
    _fsync_dir(out_dir)
    if old.exists():
        shutil.rmtree(old)
    return state


class MetricsLog:
    """metrics.csv: appended row by row; new columns (a loss part or validation metric seen
    for the first time) rewrite the file with the wider header."""

    def __init__(self, path: Path, keep_until: int | None, columns: Sequence[str] = BASE_COLUMNS) -> None:
        self.path = path
        self.columns = list(columns)
        self.rows: list[dict[str, str]] = []
        if keep_until is not None and path.is_file():
            with open(path, newline="") as f:
                reader = csv.DictReader(f)
                self.columns += [c for c in (reader.fieldnames or []) if c not in self.columns]
                self.rows = [r for r in reader if r.get("step") and int(r["step"]) <= keep_until]
        self._rewrite()

    def _rewrite(self) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        with open(tmp, "w", newline="") as f:
            writer = csv.DictWriter(f, self.columns, restval="")
            writer.writeheader()
            writer.writerows(self.rows)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def append(self, row: dict[str, float]) -> None:
        text = {k: (str(v) if isinstance(v, int) else repr(float(v))) for k, v in row.items()}
        self.rows.append(text)
        new = [k for k in row if k not in self.columns]
        if new:
            self.columns += new
            self._rewrite()
            return
        with open(self.path, "a", newline="") as f:
            csv.DictWriter(f, self.columns, restval="").writerow(text)


def tensorboard_writer(path: Path):
    """A TensorBoard SummaryWriter on ``path``, or None when tensorboard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # the optional extra coopdrive[tensorboard]
        return None
    return SummaryWriter(str(path))


class _Progress:
    """A tqdm bar on stderr: step/total, loss, samples/s and tqdm's own ETA."""

    def __init__(self, total: int, initial: int, enabled: bool) -> None:
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="step", desc="train", file=sys.stderr,
                            dynamic_ncols=True, mininterval=0.5)

    def update(self, metrics: dict[str, float] | None) -> None:
        if self.bar is None:
            return
        if metrics:
            self.bar.set_postfix(loss=f"{metrics['loss']:.4f}", samples_s=f"{metrics['samples_per_s']:.0f}",
                                 refresh=False)
        self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


# --------------------------------------------------------------------------- the loop


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:
        raise ValueError(f"TrainConfig: device={name!r} is not a torch device") from None
    if device.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"TrainConfig: device={name!r}, but torch sees no CUDA device")
    return device


def _param_groups(model: nn.Module, weight_decay: float) -> list[dict]:
    decay, no_decay = [], []
    for p in model.parameters():
        if p.requires_grad:
            (decay if p.ndim >= 2 else no_decay).append(p)
    return [{"params": decay, "weight_decay": weight_decay}, {"params": no_decay, "weight_decay": 0.0}]


def _meta(model: PlannerBase, cfg: TrainConfig, fingerprint: dict) -> dict:
    return {"format": STATE_FORMAT, "version": STATE_VERSION, "kind": model.kind,
            "planner_config": model.cfg.to_dict(),
            "train_config": {k: v for k, v in cfg.to_dict().items() if k not in CADENCE_FIELDS},
            "data": fingerprint}


def _differences(saved: Any, now: Any, prefix: str = "") -> list[str]:
    if isinstance(saved, dict) and isinstance(now, dict):
        out = []
        for k in sorted(set(saved) | set(now)):
            out += _differences(saved.get(k, "<absent>"), now.get(k, "<absent>"), f"{prefix}{k}.")
        return out
    return [] if saved == now else [f"{prefix[:-1]}: state {saved!r}, now {now!r}"]


class _Trainer:
    def __init__(self, model: PlannerBase, data: Mapping[str, torch.Tensor], cfg: TrainConfig,
                 out_dir: Path, device: torch.device) -> None:
        self.cfg, self.out_dir, self.device = cfg, out_dir, device
        self.data = {k: v.detach() for k, v in data.items()}
        self.n = _check_data(self.data, cfg.batch_size)
        self.fingerprint = data_fingerprint(self.data)
        self.model = model.to(device).train()
        self.ema = EMA(self.model, cfg.ema_decay)
        self.optimizer = torch.optim.AdamW(_param_groups(self.model, cfg.weight_decay), lr=cfg.lr)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lambda s: lr_factor(s, cfg))
        self.batch_gen = torch.Generator().manual_seed(cfg.seed)
        self.loss_gen = torch.Generator(device=device).manual_seed(cfg.seed + 1)
        self.step = 0
        self.perm = torch.randperm(self.n, generator=self.batch_gen)
        self.pos = 0
        self.window = {"sums": {}, "steps": 0, "rows": 0, "grad_norm": 0.0}

    # --- state ---

    def state_files(self) -> dict[str, bytes]:
        trainer = {
            "step": self.step, "optimizer": _cpu(self.optimizer.state_dict()),
            "scheduler": self.scheduler.state_dict(), "ema_updates": self.ema.updates,
            "batch_generator": self.batch_gen.get_state(), "loss_generator": self.loss_gen.get_state().cpu(),
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_initialized() else [],
            "perm": self.perm.clone(), "pos": self.pos,
            "window_sums": dict(self.window["sums"]), "window_steps": self.window["steps"],
            "window_rows": self.window["rows"], "window_grad_norm": self.window["grad_norm"],
        }
        buffer = io.BytesIO()
        torch.save(trainer, buffer)
        meta = _meta(self.model, self.cfg, self.fingerprint) | {"step": self.step}
        return {"model.safetensors": _weights_bytes(self.model), "ema.safetensors": _weights_bytes(self.ema.model),
                "trainer.pt": buffer.getvalue(), "meta.json": json.dumps(meta, indent=2).encode()}

    def load_state(self, folder: Path) -> None:
        from safetensors.torch import load_file

        meta = json.loads((folder / "meta.json").read_text())
        expected = _meta(self.model, self.cfg, self.fingerprint)
        diff = _differences({k: meta.get(k) for k in expected}, expected)
        if diff:
            raise TrainingError(f"{folder}: the saved training state was written for another run; "
                                "differences:\n  " + "\n  ".join(diff)
                                + "\n(use another out_dir, or resume=False to start over)")
        self.model.load_state_dict(load_file(str(folder / "model.safetensors"), device=str(self.device)))
        self.ema.model.load_state_dict(load_file(str(folder / "ema.safetensors"), device=str(self.device)))
        trainer = torch.load(folder / "trainer.pt", weights_only=True, map_location="cpu")
        self.optimizer.load_state_dict(trainer["optimizer"])
        self.scheduler.load_state_dict(trainer["scheduler"])
        self.ema.updates = int(trainer["ema_updates"])
        self.batch_gen.set_state(trainer["batch_generator"])
        self.loss_gen.set_state(trainer["loss_generator"])
        torch.set_rng_state(trainer["torch_rng"])
        if trainer["cuda_rng"] and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(trainer["cuda_rng"])
        self.perm, self.pos, self.step = trainer["perm"], int(trainer["pos"]), int(trainer["step"])
        self.window = {"sums": dict(trainer["window_sums"]), "steps": int(trainer["window_steps"]),
                       "rows": int(trainer["window_rows"]), "grad_norm": float(trainer["window_grad_norm"])}

    # --- steps ---

    def next_batch(self) -> dict[str, torch.Tensor]:
        if self.pos + self.cfg.batch_size > self.n:  # drop the partial tail: a new epoch
            self.perm = torch.randperm(self.n, generator=self.batch_gen)
            self.pos = 0
        idx = self.perm[self.pos:self.pos + self.cfg.batch_size]
        self.pos += self.cfg.batch_size
        non_blocking = self.device.type == "cuda"
        return {k: v[idx].to(self.device, non_blocking=non_blocking) for k, v in self.data.items()}

    def train_step(self) -> None:
        batch = self.next_batch()
        losses = self.model.loss(batch, generator=self.loss_gen)
        values = {k: float(v.detach()) for k, v in losses.items()}
        if not all(math.isfinite(v) for v in values.values()):
            raise TrainingError(f"step {self.step + 1}: non-finite loss {values}; stopped, the last good "
                                f"checkpoint is in {self.out_dir}")
        self.optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        params = [p for group in self.optimizer.param_groups for p in group["params"]]
        grad_norm = float(torch.nn.utils.clip_grad_norm_(params, self.cfg.grad_clip))
        if not math.isfinite(grad_norm):
            raise TrainingError(f"step {self.step + 1}: non-finite gradient norm {grad_norm} (loss {values}); "
                                f"stopped, the last good checkpoint is in {self.out_dir}")
        self.optimizer.step()
        self.scheduler.step()
        self.ema.update(self.model)
        self.step += 1
        for k, v in values.items():
            self.window["sums"][k] = self.window["sums"].get(k, 0.0) + v
        self.window["steps"] += 1
        self.window["rows"] += self.cfg.batch_size
        self.window["grad_norm"] += grad_norm

    def take_window(self, seconds: float) -> dict[str, float]:
        w, steps = self.window, max(1, self.window["steps"])
        metrics = {k: v / steps for k, v in w["sums"].items()}
        metrics |= {"lr": lr_at(self.step - 1, self.cfg), "grad_norm": w["grad_norm"] / steps,
                    "samples_per_s": w["rows"] / seconds if seconds > 0 else 0.0}
        self.window = {"sums": {}, "steps": 0, "rows": 0, "grad_norm": 0.0}
        return metrics


def train(model: PlannerBase, data: Mapping[str, torch.Tensor], cfg: TrainConfig, out_dir: str | os.PathLike,
          *, validate: Callable[[PlannerBase], Mapping[str, float]] | None = None, resume: bool = True,
          progress: bool = True, until: int | None = None) -> TrainResult:
    """Train `model` in place on `data` ({key: (N, ...)}, e.g. from `stack_samples`) and
    write the output folder `out_dir` (module docstring); returns a TrainResult.

    `model` must have its target normaliser fitted on the training split. `validate(ema)`
    gets the EMA planner in eval mode every `val_every` steps and at the end and returns
    named numbers (logged as val_<name>). `resume`: continue from out_dir/state/ when it
    exists (it must come from the same config and data); False starts over. `until`: stop
    after this step (a checkpoint is written there) so a later call resumes; None runs to
    cfg.steps.
    """
    if not isinstance(model, PlannerBase):
        raise TypeError(f"train: model must be an omniv2x planner, got {type(model).__name__}")
    if not model.normalizer_fitted:
        raise ValueError("train: the model's target normaliser is the identity: fit the target normaliser "
                         "on the training split first (model.fit_normalizer(disp))")
    if until is not None and not (isinstance(until, int) and 1 <= until <= cfg.steps):
        raise ValueError(f"train: until={until!r}, expected an int in [1, steps={cfg.steps}] or None")
    stop = cfg.steps if until is None else until
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(cfg.device)
    trainer = _Trainer(model, data, cfg, out, device)
    state = recover_state(out)
    if not resume and state is not None:
        shutil.rmtree(state)
        state = None
    if state is not None:
        trainer.load_state(state)
    resumed_from = trainer.step
    log = MetricsLog(out / METRICS_FILE, keep_until=resumed_from if state is not None else None)
    tb = tensorboard_writer(out / TB_DIR)
    bar = _Progress(cfg.steps, resumed_from, progress)
    start = time.perf_counter()
    window_start = start
    last: dict[str, float] = {}
    if log.rows:
        last = {k: float(v) for k, v in log.rows[-1].items() if v and k != "step"}

    def checkpoint() -> None:
        save_planner(trainer.ema.model, out / PLANNER_DIR)
        write_state(out, trainer.state_files())

    def run_validation() -> dict[str, float]:
        metrics = validate(trainer.ema.model.eval())
        result = {}
        for k, v in metrics.items():
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                raise TypeError(f"validate returned {k!r}: {v!r}, expected a number")
            result[f"val_{k}"] = float(v)
        return result

    try:
        while trainer.step < stop:
            trainer.train_step()
            step, row = trainer.step, {}
            if step % cfg.log_every == 0 or step == cfg.steps:
                if device.type == "cuda":
                    torch.cuda.synchronize(device)
                now = time.perf_counter()
                row |= trainer.take_window(now - window_start)
                window_start = now
            if validate is not None and (step % cfg.val_every == 0 or step == cfg.steps):
                row |= run_validation()
                window_start = time.perf_counter()  # validation time is not training time
            if row:
                last |= row
                log.append({"step": step, **row})
                if tb is not None:
                    for k, v in row.items():
                        tb.add_scalar(k, v, step)
            bar.update(row if "loss" in row else None)
            if step % cfg.checkpoint_every == 0 or step == stop:
                checkpoint()
        if trainer.step == stop and not (out / PLANNER_DIR).is_dir():
            checkpoint()  # resumed at the end: still leave the planner
    finally:
        bar.close()
        if tb is not None:
            tb.close()
    seconds = time.perf_counter() - start
    paths = {"planner": str(out / PLANNER_DIR), "state": str(out / STATE_DIR),
             "metrics_csv": str(out / METRICS_FILE), "train_json": str(out / TRAIN_JSON),
             "tensorboard": str(out / TB_DIR) if tb is not None else None}
    summary = {"config": cfg.to_dict(), "kind": model.kind, "planner_config": model.cfg.to_dict(),
               "data": trainer.fingerprint, "device": str(device), "steps": trainer.step,
               "finished": trainer.step == cfg.steps, "resumed_from": resumed_from,
               "seconds_this_run": seconds, "metrics": last, "paths": paths}
    write_json_atomic(out / TRAIN_JSON, summary)
    trainer.ema.model.eval()
    return TrainResult(steps=trainer.step, metrics=last, out_dir=out, planner=out / PLANNER_DIR,
                       state=out / STATE_DIR, metrics_csv=out / METRICS_FILE, train_json=out / TRAIN_JSON,
                       tensorboard=out / TB_DIR if tb is not None else None, resumed_from=resumed_from,
                       seconds=seconds, ema_model=trainer.ema.model, paths=paths)
