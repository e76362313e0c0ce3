"""The visual backbone is frozen, pluggable, seeded; precomputed features drive the same planner."""

import pytest
import torch
from torch import nn

import omniv2x
from omniv2x.backbone import ConvPatchEncoder
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config


class UserBackbone(nn.Module):
    """A stand-in for e.g. DINOv3: uint8 images -> (N, P, F) with dropout and batch norm."""

    def __init__(self, cfg):
        super().__init__()
        self.conv = nn.Conv2d(3, cfg.feature_dim, cfg.patch_size, cfg.patch_size)
        self.norm = nn.BatchNorm2d(cfg.feature_dim)
        self.drop = nn.Dropout(0.5)

    def forward(self, images):
        x = self.drop(self.norm(self.conv(images.float() / 255.0)))
        return x.flatten(2).transpose(1, 2)


@pytest.mark.parametrize("kind", ["flow", "ar"])
@pytest.mark.parametrize("user", [False, True])
def test_backbone_never_receives_gradients(kind, user):
    cfg = tiny_config()
    backbone = UserBackbone(cfg) if user else None
    model = randomize(omniv2x.build_planner(cfg, kind=kind, backbone=backbone))
    model.train()
    frozen = model.context.visual.backbone
    assert not frozen.training  # model.train() leaves the backbone in eval mode
    before = {k: v.clone() for k, v in frozen.state_dict().items()}
    proj_before = model.context.visual.proj.weight.clone()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-2, weight_decay=0.1)
    for step in range(3):
        opt.zero_grad()
        model.loss(make_batch(cfg, seed=step), generator=gen(step))["loss"].backward()
        assert all(p.grad is None and not p.requires_grad for p in frozen.parameters())
        opt.step()
    after = frozen.state_dict()
    assert all(torch.equal(before[k], after[k]) for k in before)  # BN running stats too
    assert not torch.equal(proj_before, model.context.visual.proj.weight)  # the projection trains


def test_features_from_camera_equal_precomputed_features():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    batch = make_batch(cfg)
    feats = model.context.visual.features(batch["camera"])
    assert feats.shape == (3, cfg.num_frames, cfg.patches_per_frame, cfg.feature_dim)
    pre = {k: v for k, v in batch.items() if k != "camera"}
    pre["camera_features"] = feats
    torch.testing.assert_close(model.sample(pre, generator=gen(1)),
                               model.sample(batch, generator=gen(1)))


def test_dinov3_sized_features_drive_the_paper_preset():
    cfg = omniv2x.get_preset("paper")
    assert cfg.feature_dim == 768  # DINOv3-ViT-B/16 width
    model = omniv2x.build_planner(cfg)
    batch = make_batch(cfg, B=1, camera="features")
    assert model.sample(batch, steps=1).shape == (1, 6, 2)


def test_feature_shape_mismatch_is_a_clear_error():
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg)
    batch = make_batch(cfg, camera="none")
    batch["camera_features"] = torch.randn(3, cfg.num_frames, cfg.patches_per_frame, 7)
    with pytest.raises(ValueError, match=r"\(T, P, F\) = \(2, 8, 7\), config expects \(2, 8, 16\)"):
        model.loss(batch)


def test_default_backbone_is_deterministic_from_its_seed():
    cfg = tiny_config()
    a = ConvPatchEncoder(cfg.backbone_channels, cfg.feature_dim, cfg.patch_size, seed=3)
    b = ConvPatchEncoder(cfg.backbone_channels, cfg.feature_dim, cfg.patch_size, seed=3)
    c = ConvPatchEncoder(cfg.backbone_channels, cfg.feature_dim, cfg.patch_size, seed=4)
    for (k, va), vb in zip(a.state_dict().items(), b.state_dict().values(), strict=True):
        assert torch.equal(va, vb), k
    assert not torch.equal(a.net[0].weight, c.net[0].weight)
    torch.manual_seed(123)  # the global RNG plays no part
    d = ConvPatchEncoder(cfg.backbone_channels, cfg.feature_dim, cfg.patch_size, seed=3)
    assert torch.equal(a.net[-1].weight, d.net[-1].weight)


def test_backbone_output_shape_and_input_range():
    enc = ConvPatchEncoder((4, 8), 16, 16, seed=0)
    black = torch.zeros(2, 3, 32, 64, dtype=torch.uint8)
    white = torch.full((2, 3, 32, 64), 255, dtype=torch.uint8)
    assert enc(black).shape == (2, 8, 16)
    # pixels map to [-1, 1]: black and white are mirror images through the first conv
    first = enc.net[0]
    bias = first.bias[:, None, None]
    torch.testing.assert_close(first(black.float().div(127.5).sub(1.0)) - bias,
                               -(first(white.float().div(127.5).sub(1.0)) - bias))
