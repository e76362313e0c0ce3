"""Config checks and batch-contract errors name the offending value."""

import pytest
import torch

import omniv2x
from omniv2x.config import PlannerConfig, register_preset
from omniv2x_fixtures import make_batch, tiny_config


@pytest.mark.parametrize("kwargs, message", [
    (dict(d_model=100, n_heads=8), "d_model=100 is not divisible by n_heads=8"),
    (dict(d_model=96, n_heads=32), "head dim d_model/n_heads=3 must be even"),
    (dict(n_blocks=0), "n_blocks must be a positive int, got 0"),
    (dict(horizon=2.5), "horizon must be a positive int, got 2.5"),
    (dict(dropout=1.0), r"dropout must be in \[0, 1\), got 1.0"),
    (dict(image_width=200), "image 64x200 px is not a multiple of patch_size=16"),
    (dict(backbone_channels=(8, 8, 8, 8, 8, 8)), "6 backbone stages need patch_size >= 32, got 16"),
    (dict(backbone_channels=[16, 32]), r"backbone_channels must be a non-empty tuple"),
    (dict(train_time_steps=-1), "train_time_steps must be an int >= 0, got -1"),
    (dict(pos_scale_m=0.0), "pos_scale_m must be > 0, got 0.0"),
])
def test_bad_config_values_are_printed(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PlannerConfig(**kwargs)


def test_config_is_frozen_and_round_trips_through_json_dicts():
    cfg = tiny_config(use_map=True)
    with pytest.raises(AttributeError):
        cfg.d_model = 7
    assert PlannerConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match=r"unknown keys \['depth'\]"):
        PlannerConfig.from_dict({**cfg.to_dict(), "depth": 3})
    assert cfg.diff(tiny_config(use_map=False)) == {"use_map": (True, False)}


def test_presets_register_by_decorator():
    assert {"paper", "small"} <= set(omniv2x.PRESETS)
    with pytest.raises(ValueError, match="preset 'small' is already registered"):
        register_preset("small")(lambda: PlannerConfig())


@pytest.mark.parametrize("edit, message", [
    (lambda b: b.pop("nav"), r"'nav' \(B,\) int64 is required"),
    (lambda b: b.update(nav=torch.tensor([0, 1, 3])),
     r"'nav' values must be in \{0, 1, 2\}, got \[0, 1, 3\]"),
    (lambda b: b.update(nav=torch.zeros(3)),
     r"'nav' must be \(B,\) int64, got \(3,\) torch.float32"),
    (lambda b: b.update(camera_features=torch.zeros(3, 2, 8, 16)), "not both"),
    (lambda b: b.update(camera=b["camera"].float()), r"'camera' must be \(3, 2, 3, 32, 64\) uint8"),
    (lambda b: b.pop("v2x_mask"), r"'v2x' needs 'v2x_mask'"),
    (lambda b: b.update(v2x=torch.zeros(3, 16, 12)), r"'v2x' must be \(B=3, N, 13\) float"),
    (lambda b: b.update(v2x_mask=b["v2x_mask"].int()), r"'v2x_mask' must be \(3, 16\) bool"),
    (lambda b: b.update(map=torch.zeros(3, 4, 4, 2), map_mask=torch.ones(3, 4, dtype=torch.bool)),
     "batch has 'map' but the config has use_map=False"),
    (lambda b: b.update(disp=torch.zeros(3, 5, 2)), r"'disp' must be \(B=3, 6, 2\) float"),
    (lambda b: b.update(speed=torch.zeros(3)), r"unknown keys \['speed'\]"),
])
def test_batch_contract_errors(edit, message):
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg)
    batch = make_batch(cfg)
    edit(batch)
    with pytest.raises(ValueError, match=message):
        model.loss(batch)


def test_loss_needs_the_target():
    cfg = tiny_config()
    with pytest.raises(ValueError, match="loss needs the target 'disp'"):
        omniv2x.build_planner(cfg).loss(make_batch(cfg, disp=False))
