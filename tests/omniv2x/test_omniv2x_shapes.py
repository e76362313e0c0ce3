"""Shapes and interfaces of every preset and kind, and the parameter budgets."""

import dataclasses

import pytest
import torch

import omniv2x
from omniv2x_fixtures import gen, make_batch, tiny_config


@pytest.mark.parametrize("preset", ["small", "paper"])
@pytest.mark.parametrize("kind", ["flow", "ar"])
def test_preset_loss_and_sample_shapes(preset, kind):
    torch.manual_seed(0)
    model = omniv2x.build_planner(preset, kind=kind, use_map=True)
    cfg = model.cfg
    batch = make_batch(cfg, B=2, lanes=True)
    losses = model.loss(batch, generator=gen(1))
    assert "loss" in losses and "map_recon" in losses
    assert all(v.ndim == 0 and torch.isfinite(v) for v in losses.values())
    losses["loss"].backward()
    model.eval()
    disp = model.sample(batch, steps=2, generator=gen(2))
    assert disp.shape == (2, cfg.horizon, 2) and disp.dtype == torch.float32
    assert torch.isfinite(disp).all()


@pytest.mark.parametrize("kind", ["flow", "ar"])
@pytest.mark.parametrize("camera", ["images", "features", "none"])
@pytest.mark.parametrize("v2x", [True, False])
def test_modalities_may_be_absent(kind, camera, v2x):
    cfg = tiny_config(use_map=True)
    model = omniv2x.build_planner(cfg, kind=kind)
    for lanes in (True, False):
        batch = make_batch(cfg, camera=camera, v2x=v2x, lanes=lanes)
        assert torch.isfinite(model.loss(batch, generator=gen())["loss"])
        assert model.sample(batch, generator=gen()).shape == (3, cfg.horizon, 2)


def test_context_length_counts_the_present_tokens():
    cfg = tiny_config(use_map=True)
    model = omniv2x.build_planner(cfg)
    full = model.encode(make_batch(cfg, lanes=True))
    P = cfg.num_frames * cfg.patches_per_frame
    assert full.tokens.shape == (3, P + 1 + cfg.max_objects + cfg.max_lanes, cfg.d_model)
    assert full.mask.shape == full.tokens.shape[:2] and full.mask.dtype == torch.bool
    ego = model.encode(make_batch(cfg, v2x=False))
    assert ego.tokens.shape[1] == P + 1 and bool(ego.mask.all())


def test_sample_waypoints_is_the_cumulative_sum():
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg).eval()
    batch = make_batch(cfg, disp=False)
    disp = model.sample(batch, generator=gen(5))
    waypoints = model.sample_waypoints(batch, generator=gen(5))
    torch.testing.assert_close(waypoints, torch.cumsum(disp, dim=1))


def test_sample_is_an_ordinary_tensor_and_seeded():
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg).eval()
    batch = make_batch(cfg)
    a = model.sample(batch, generator=gen(3))
    b = model.sample(batch, generator=gen(3))
    c = model.sample(batch, generator=gen(4))
    torch.testing.assert_close(a, b)
    assert not torch.allclose(a, c)
    assert not a.is_inference()


def test_parameter_counts():
    paper = omniv2x.build_planner("paper")
    # the paper: 44 M trainable (its 130 M total includes the frozen DINOv3-ViT-B)
    assert 42e6 < paper.num_parameters() < 46e6
    small = omniv2x.build_planner("small")
    assert small.num_parameters() < 2e6
    frozen = small.num_parameters(trainable_only=False) - small.num_parameters()
    backbone = sum(p.numel() for p in small.context.visual.backbone.parameters())
    assert frozen == backbone > 0


def test_build_planner_accepts_config_dict_and_overrides():
    cfg = tiny_config()
    assert omniv2x.build_planner(cfg.to_dict()).cfg == cfg
    assert omniv2x.build_planner("small", n_blocks=1).cfg.n_blocks == 1
    assert omniv2x.build_planner(cfg, kind="ar").kind == "ar"
    with pytest.raises(KeyError, match="unknown planner kind 'diffusion'"):
        omniv2x.build_planner(cfg, kind="diffusion")
    with pytest.raises(KeyError, match="unknown planner preset 'huge'"):
        omniv2x.build_planner("huge")
    with pytest.raises(ValueError, match=r"unknown config overrides \['n_layers'\]"):
        omniv2x.build_planner("small", n_layers=3)


def test_presets_match_the_paper_and_the_issue():
    paper = omniv2x.get_preset("paper")
    assert (paper.d_model, paper.n_blocks, paper.n_heads) == (384, 16, 8)
    assert (paper.max_objects, paper.max_lanes) == (16, 32)
    assert (paper.train_time_steps, paper.sample_steps) == (100, 20)
    assert dataclasses.replace(paper) == paper
