"""The optional ego-status segment: one token from [speed, acceleration], off by default."""

import pytest
import torch

import omniv2x
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config


def ego_batch(cfg, B: int = 3, seed: int = 0) -> dict:
    batch = make_batch(cfg, B=B, seed=seed)
    g = torch.Generator().manual_seed(seed + 100)
    speed = torch.rand(B, generator=g) * 15.0  # m/s
    accel = torch.randn(B, generator=g) * 2.0  # m/s^2
    batch["ego_status"] = torch.stack([speed, accel], dim=1)  # (B, 2) float32
    return batch


def test_presets_leave_it_off_and_the_default_planner_has_no_ego_weights():
    assert omniv2x.get_preset("paper").ego_status is False
    assert omniv2x.get_preset("small").ego_status is False
    names = omniv2x.build_planner(tiny_config()).state_dict().keys()
    assert not any("ego_status" in n for n in names)


@pytest.mark.parametrize("kind", ["flow", "ar"])
def test_a_planner_with_ego_status_trains_a_step(kind):
    cfg = tiny_config(ego_status=True)
    model = randomize(omniv2x.build_planner(cfg, kind=kind))  # the flow's zero gates opened
    batch = ego_batch(cfg)
    model.fit_normalizer(batch["disp"])
    losses = model.loss(batch, generator=gen(1))
    assert torch.isfinite(losses["loss"])
    losses["loss"].backward()
    grads = [p.grad for n, p in model.named_parameters() if n.startswith("context.ego_status.")]
    assert len(grads) == 4  # the MLP's two weights and two biases
    assert all(g is not None and g.abs().sum() > 0 for g in grads)
    segment = model.context.ego_status_segment.grad
    assert segment is not None and segment.abs().sum() > 0


@pytest.mark.parametrize("kind", ["flow", "ar"])
def test_the_plan_depends_on_the_ego_status(kind):
    cfg = tiny_config(ego_status=True)
    model = randomize(omniv2x.build_planner(cfg, kind=kind)).eval()
    batch = ego_batch(cfg)
    faster = dict(batch, ego_status=batch["ego_status"] + torch.tensor([5.0, 1.0]))
    a = model.sample(batch, generator=gen(2))
    b = model.sample(faster, generator=gen(2))
    assert (a - b).abs().max() > 1e-4


def test_a_missing_key_names_it():
    cfg = tiny_config(ego_status=True)
    model = omniv2x.build_planner(cfg)
    with pytest.raises(KeyError, match="'ego_status' .* is required"):
        model.loss(make_batch(cfg))


def test_a_wrong_shape_names_the_key():
    cfg = tiny_config(ego_status=True)
    batch = ego_batch(cfg)
    batch["ego_status"] = batch["ego_status"][:, :1]
    with pytest.raises(ValueError, match=r"'ego_status' must be \(B=3, 2\) float"):
        omniv2x.build_planner(cfg).loss(batch)


def test_the_key_is_ignored_when_the_config_is_off():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    batch = ego_batch(cfg)
    without = {k: v for k, v in batch.items() if k != "ego_status"}
    torch.testing.assert_close(model.sample(batch, generator=gen(3)),
                               model.sample(without, generator=gen(3)))


def test_the_flag_travels_with_the_checkpoint(tmp_path):
    cfg = tiny_config(ego_status=True)
    model = randomize(omniv2x.build_planner(cfg))
    batch = ego_batch(cfg)
    model.fit_normalizer(batch["disp"])
    expected = model.eval().sample(batch, generator=gen(5))
    folder = omniv2x.save_planner(model, tmp_path / "ckpt")
    _, saved = omniv2x.read_config(folder)
    assert saved.ego_status is True
    loaded = omniv2x.load_planner(folder)
    torch.testing.assert_close(loaded.sample(batch, generator=gen(5)), expected)
    with pytest.raises(omniv2x.CheckpointError, match="ego_status: checkpoint True, given False"):
        omniv2x.load_planner(folder, config=tiny_config())


def test_config_validation():
    with pytest.raises(ValueError, match="ego_status must be a bool"):
        tiny_config(ego_status=1)
    with pytest.raises(ValueError, match="accel_scale_mps2 must be > 0"):
        tiny_config(accel_scale_mps2=0.0)
