"""init_from_checkpoint: fine-tuning a richer planner from one trained on less."""

import pytest
import torch

import omniv2x
from omniv2x_fixtures import make_batch, randomize, tiny_config


def saved_planner(tmp_path, **overrides):
    torch.manual_seed(0)
    model = randomize(omniv2x.build_planner(tiny_config(**overrides)))
    model.fit_normalizer(make_batch(model.cfg, B=8, seed=1)["disp"])
    omniv2x.save_planner(model, tmp_path / "pretrained")
    return model


def test_a_planner_without_map_initialises_one_with_map_leaving_the_map_modules_fresh(tmp_path):
    pretrained = saved_planner(tmp_path)
    torch.manual_seed(1)
    model = omniv2x.build_planner(tiny_config(use_map=True))
    fresh_lane_embed = model.context.infra.lane_embed[0].weight.clone()
    report = omniv2x.init_from_checkpoint(model, tmp_path / "pretrained")
    assert report.fresh == ["context.infra.lane_embed", "context.lane_decoder"]
    assert report.unused == []
    assert "normalizer.mean" in report.loaded and "normalizer.std" in report.loaded
    assert model.normalizer_fitted
    assert torch.equal(model.normalizer.std, pretrained.normalizer.std)
    own, theirs = model.state_dict(), pretrained.state_dict()
    assert all(torch.equal(own[k], theirs[k]) for k in report.loaded)
    assert sorted(report.loaded) == sorted(theirs)
    assert torch.equal(model.context.infra.lane_embed[0].weight, fresh_lane_embed)
    model.loss(make_batch(model.cfg, B=2, lanes=True))  # the merged planner runs


def test_loading_a_map_planner_into_one_without_reports_the_unused_tensors(tmp_path):
    saved_planner(tmp_path, use_map=True)
    report = omniv2x.init_from_checkpoint(omniv2x.build_planner(tiny_config()), tmp_path / "pretrained")
    assert report.fresh == []
    assert any(k.startswith("context.lane_decoder.") for k in report.unused)


def test_a_different_width_is_a_checkpoint_error_naming_each_key(tmp_path):
    saved_planner(tmp_path)
    model = omniv2x.build_planner(tiny_config(d_model=64))
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with pytest.raises(omniv2x.CheckpointError, match=r"differ in shape") as info:
        omniv2x.init_from_checkpoint(model, tmp_path / "pretrained")
    message = str(info.value)
    assert "context.nav.embed.weight: checkpoint [3, 32], model [3, 64]" in message
    assert "context.segment: checkpoint [4, 32], model [4, 64]" in message
    assert all(torch.equal(v, before[k]) for k, v in model.state_dict().items())  # nothing half-loaded


def test_a_missing_checkpoint_is_a_checkpoint_error(tmp_path):
    with pytest.raises(omniv2x.CheckpointError, match=r"no such checkpoint config"):
        omniv2x.init_from_checkpoint(omniv2x.build_planner(tiny_config()), tmp_path / "nothing")
