"""Planner configuration: one frozen dataclass, and the named presets.

The config describes the architecture only; the displacement normalisation statistics
are data, not architecture, and live in the checkpoint's weights (see targets.py).

Presets are registered by decorator (`@register_preset("name")`) and built by name with
`omniv2x.build_planner("paper")`. Two ship:

- `paper`: the paper's planner (section IV-A): D=384, 16 blocks, 8 heads, budgets of 16
  objects and 32 lanes, trained on a 100-step time grid and sampled with 20 steps.
- `small` (the defaults): D=128, 2 blocks, 4 heads, for CPU training (about 20k samples
  on 2 cores in well under an hour) and batch-1 plans in about 10 ms on one core.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

V2X_TOKEN_DIM = 13  # [x, y, z, l, w, h, sin, cos, vx, vy, c_veh, c_ped, c_cyc] (SAE J3224)
NUM_NAV_COMMANDS = 3  # 0 left, 1 straight, 2 right
EGO_STATUS_DIM = 2  # [speed m/s, longitudinal acceleration m/s^2], as odometry gives them


@dataclass(frozen=True)
class PlannerConfig:
    # --- widths of the shared hidden space and the planner transformer ---
    d_model: int = 128  # D: hidden width of every modality's tokens and of the planner
    n_blocks: int = 2  # planner blocks (flow: self-attn + cross-attn + MLP; AR: joint attn + MLP)
    n_heads: int = 4  # attention heads of planner blocks; must divide D, even head dim (RoPE)
    mlp_ratio: float = 2.0  # MLP hidden width = mlp_ratio * D
    dropout: float = 0.0  # dropout on attention weights and sub-layer outputs, in [0, 1)

    # --- trajectory ---
    horizon: int = 6  # H: waypoints per plan, 0.5 s apart (3 s)
    min_disp_std: float = 0.05  # m, floor on the per-step displacement std when fitting stats

    # --- camera / visual context ---
    num_frames: int = 2  # T: camera frames per sample (t - 0.5 s, t), concatenated on the sequence
    image_height: int = 64  # px, camera image height
    image_width: int = 192  # px, camera image width
    patch_size: int = 16  # px, stride of the default conv backbone; one patch token per cell
    feature_dim: int = 128  # F: frozen backbone's patch feature width (DINOv3-ViT-B: 768)
    backbone_channels: tuple[int, ...] = (16, 32, 64)  # hidden widths of the default conv backbone
    backbone_seed: int = 0  # seed of the default conv backbone's deterministic, frozen weights

    # --- V2X (SDSM objects) and map (MAP lanes) context ---
    max_objects: int = 16  # token budget: at most this many real V2X objects per sample
    max_lanes: int = 32  # token budget: at most this many real lanes per sample
    use_map: bool = False  # build the lane encoder and its reconstruction head
    lane_points: int = 20  # Np: points per lane polyline (the gym's MAP lanes and logs carry 20)
    infra_layers: int = 1  # layers of the lightweight transformer over objects (+ lanes)
    infra_heads: int = 4  # heads of that transformer
    pos_scale_m: float = 50.0  # m, divides positions and sizes of objects and lanes
    pos_freqs: int = 6  # Fourier features of x, y positions: this many wavelengths, doubling
    min_wavelength_m: float = 2.0  # m, the shortest of those wavelengths (2, 4, .., 64 m)
    vel_scale_mps: float = 10.0  # m/s, divides object velocities
    map_recon_weight: float = 0.1  # weight of the auxiliary lane reconstruction loss

    # --- ego status (not in the paper: off by default) ---
    # One context token from the batch key `ego_status` (B, 2): [speed m/s, longitudinal
    # acceleration m/s^2]. Without it the planner must infer its own motion from two
    # camera frames; with it, it has what odometry gives.
    ego_status: bool = False
    accel_scale_mps2: float = 2.0  # m/s^2, divides the acceleration (the speed: vel_scale_mps)

    # --- rectified flow ---
    train_time_steps: int = 100  # N: train t ~ Uniform{0, 1/N, .., (N-1)/N}; 0: t ~ U[0, 1)
    sample_steps: int = 20  # default Euler steps at inference

    def __post_init__(self) -> None:
        def check(ok: bool, message: str) -> None:
            if not ok:
                raise ValueError(f"PlannerConfig: {message}")

        for name in ("d_model", "n_blocks", "n_heads", "horizon", "num_frames", "image_height",
                     "image_width", "patch_size", "feature_dim", "max_objects", "max_lanes",
                     "lane_points", "infra_layers", "infra_heads", "sample_steps"):
            value = getattr(self, name)
            check(isinstance(value, int) and not isinstance(value, bool) and value >= 1,
                  f"{name} must be a positive int, got {value!r}")
        check(self.d_model % self.n_heads == 0,
              f"d_model={self.d_model} is not divisible by n_heads={self.n_heads}")
        check((self.d_model // self.n_heads) % 2 == 0,
              f"head dim d_model/n_heads={self.d_model // self.n_heads} must be even for RoPE")
        check(self.d_model % self.infra_heads == 0,
              f"d_model={self.d_model} is not divisible by infra_heads={self.infra_heads}")
        check(self.mlp_ratio > 0, f"mlp_ratio must be > 0, got {self.mlp_ratio!r}")
        check(0.0 <= self.dropout < 1.0, f"dropout must be in [0, 1), got {self.dropout!r}")
        check(self.min_disp_std > 0, f"min_disp_std must be > 0 m, got {self.min_disp_std!r}")
        check(self.image_height % self.patch_size == 0 and self.image_width % self.patch_size == 0,
              f"image {self.image_height}x{self.image_width} px is not a multiple of "
              f"patch_size={self.patch_size}")
        check(isinstance(self.backbone_channels, tuple) and len(self.backbone_channels) >= 1
              and all(isinstance(c, int) and c >= 1 for c in self.backbone_channels),
              f"backbone_channels must be a non-empty tuple of positive ints, "
              f"got {self.backbone_channels!r}")
        check(2 ** (len(self.backbone_channels) - 1) <= self.patch_size,
              f"{len(self.backbone_channels)} backbone stages need patch_size >= "
              f"{2 ** (len(self.backbone_channels) - 1)}, got {self.patch_size}")
        check(self.patch_size & (self.patch_size - 1) == 0,
              f"patch_size must be a power of two, got {self.patch_size}")
        check(self.pos_scale_m > 0, f"pos_scale_m must be > 0, got {self.pos_scale_m!r}")
        check(isinstance(self.pos_freqs, int) and self.pos_freqs >= 0,
              f"pos_freqs must be an int >= 0, got {self.pos_freqs!r}")
        check(self.min_wavelength_m > 0,
              f"min_wavelength_m must be > 0, got {self.min_wavelength_m!r}")
        check(self.vel_scale_mps > 0, f"vel_scale_mps must be > 0, got {self.vel_scale_mps!r}")
        check(isinstance(self.ego_status, bool),
              f"ego_status must be a bool, got {self.ego_status!r}")
        check(self.accel_scale_mps2 > 0,
              f"accel_scale_mps2 must be > 0, got {self.accel_scale_mps2!r}")
        check(self.map_recon_weight >= 0,
              f"map_recon_weight must be >= 0, got {self.map_recon_weight!r}")
        check(isinstance(self.train_time_steps, int) and self.train_time_steps >= 0,
              f"train_time_steps must be an int >= 0, got {self.train_time_steps!r}")

    @property
    def patches_per_frame(self) -> int:
        """P: patch tokens per frame, (image_height / patch_size) * (image_width / patch_size)."""
        return (self.image_height // self.patch_size) * (self.image_width // self.patch_size)

    @property
    def head_dim(self) -> int:
        return self.d_model // self.n_heads

    def to_dict(self) -> dict:
        """JSON-ready dict (tuples become lists)."""
        return {f.name: (list(v) if isinstance(v, tuple) else v)
                for f in dataclasses.fields(self) for v in [getattr(self, f.name)]}

    @classmethod
    def from_dict(cls, data: dict) -> "PlannerConfig":
        """Inverse of to_dict; unknown keys are an error that names them."""
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"PlannerConfig: unknown keys {unknown}; "
                             f"known keys are {sorted(known)}")
        values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
        return cls(**values)

    def diff(self, other: "PlannerConfig") -> dict[str, tuple]:
        """{field: (self's value, other's value)} for every field that differs."""
        return {f.name: (getattr(self, f.name), getattr(other, f.name))
                for f in dataclasses.fields(self)
                if getattr(self, f.name) != getattr(other, f.name)}


PRESETS: dict[str, Callable[[], PlannerConfig]] = {}


def register_preset(name: str):
    """Decorator: register a zero-argument function returning a PlannerConfig under `name`."""
    def wrap(fn: Callable[[], PlannerConfig]) -> Callable[[], PlannerConfig]:
        if name in PRESETS:
            raise ValueError(f"preset {name!r} is already registered")
        PRESETS[name] = fn
        return fn
    return wrap


def get_preset(name: str) -> PlannerConfig:
    if name not in PRESETS:
        raise KeyError(f"unknown planner preset {name!r}; known presets: {sorted(PRESETS)}")
    return PRESETS[name]()


@register_preset("paper")
def paper() -> PlannerConfig:
    """Section IV-A: D=384, 16 blocks, 8 heads, 16 objects, 32 lanes, 100 train / 20 sample steps.

    feature_dim=768 matches DINOv3-ViT-B/16 so offline DINOv3 features can drive it; the
    paper's headline model uses no map (`use_map=True` is its "w/ Map" variant).
    """
    return PlannerConfig(d_model=384, n_blocks=16, n_heads=8, mlp_ratio=4.0, feature_dim=768,
                         backbone_channels=(64, 128, 256, 512), infra_layers=2, infra_heads=8,
                         max_objects=16, max_lanes=32, train_time_steps=100, sample_steps=20)


@register_preset("small")
def small() -> PlannerConfig:
    """CPU-sized: D=128, 2 blocks, 4 heads, MLP ratio 2, a 1-layer object encoder, a light
    conv backbone with 128-dim features; 0.81 M trainable parameters.

    Sized for the batch-1 target (a 20-step plan under 10 ms on one CPU core): at these
    sizes the cost is mostly per-operation overhead, about 0.13 ms per block per ODE step,
    so depth is what costs; see benchmarks/planner.py.
    """
    return PlannerConfig(d_model=128, n_blocks=2, n_heads=4, mlp_ratio=2.0, feature_dim=128,
                         backbone_channels=(16, 32, 64), infra_layers=1, infra_heads=4,
                         max_objects=16, max_lanes=32, train_time_steps=100, sample_steps=20)
