"""Checkpoints: safetensors + JSON, no pickle, exact round trips, clear mismatch errors."""

import json
import pickle

import pytest
import torch

import omniv2x
from omniv2x.checkpoint import CONFIG_FILE, WEIGHTS_FILE
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config


@pytest.mark.parametrize("kind", ["flow", "ar"])
def test_round_trip_reproduces_the_plans(tmp_path, kind, monkeypatch):
    cfg = tiny_config(use_map=True)
    model = randomize(omniv2x.build_planner(cfg, kind=kind))
    model.fit_normalizer(make_batch(cfg, B=50, seed=2)["disp"])
    batch = make_batch(cfg, lanes=True)
    expected = model.eval().sample(batch, generator=gen(4))
    folder = omniv2x.save_planner(model, tmp_path / "ckpt")
    assert sorted(p.name for p in folder.iterdir()) == sorted([WEIGHTS_FILE, CONFIG_FILE])

    def no_unpickling(*args, **kwargs):
        raise AssertionError("checkpoint loading must never unpickle")

    monkeypatch.setattr(pickle, "load", no_unpickling)
    monkeypatch.setattr(pickle, "loads", no_unpickling)
    monkeypatch.setattr(torch, "load", no_unpickling)
    loaded = omniv2x.load_planner(folder)
    assert loaded.kind == kind and loaded.cfg == cfg and not loaded.training
    torch.testing.assert_close(loaded.normalizer.std, model.normalizer.std)
    torch.testing.assert_close(loaded.sample(batch, generator=gen(4)), expected)
    meta = json.loads((folder / CONFIG_FILE).read_text())
    assert meta["normalization"]["mean_m"] == model.normalizer.mean.tolist()


def test_mismatched_config_lists_every_differing_key(tmp_path):
    cfg = tiny_config()
    omniv2x.save_planner(omniv2x.build_planner(cfg), tmp_path)
    other = tiny_config(d_model=64, n_blocks=3)
    with pytest.raises(omniv2x.CheckpointError) as err:
        omniv2x.load_planner(tmp_path, config=other)
    message = str(err.value)
    assert "['d_model', 'n_blocks']" in message
    assert "d_model: checkpoint 32, given 64" in message
    assert "n_blocks: checkpoint 2, given 3" in message
    assert omniv2x.load_planner(tmp_path, config=cfg).cfg == cfg  # the same config loads


def test_kind_mismatch_and_malformed_checkpoints(tmp_path):
    cfg = tiny_config()
    omniv2x.save_planner(omniv2x.build_planner(cfg, kind="ar"), tmp_path / "ar")
    with pytest.raises(omniv2x.CheckpointError, match="is a 'ar' planner, asked for 'flow'"):
        omniv2x.load_planner(tmp_path / "ar", kind="flow")
    meta_file = tmp_path / "ar" / CONFIG_FILE
    meta = json.loads(meta_file.read_text())
    meta["config"]["n_layers"] = 4
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(omniv2x.CheckpointError, match=r"unknown keys \['n_layers'\]"):
        omniv2x.load_planner(tmp_path / "ar")
    meta["format"] = "something-else"
    meta_file.write_text(json.dumps(meta))
    with pytest.raises(omniv2x.CheckpointError, match="format 'something-else'"):
        omniv2x.load_planner(tmp_path / "ar")
    with pytest.raises(omniv2x.CheckpointError, match="no such checkpoint config"):
        omniv2x.load_planner(tmp_path / "missing")


def test_weights_that_do_not_fit_are_named(tmp_path):
    from safetensors.torch import load_file, save_file

    cfg = tiny_config()
    folder = omniv2x.save_planner(omniv2x.build_planner(cfg), tmp_path)
    state = load_file(str(folder / WEIGHTS_FILE))
    state.pop("out_proj.bias")
    state["in_proj.weight"] = torch.zeros(3, 3)
    save_file(state, str(folder / WEIGHTS_FILE))
    with pytest.raises(omniv2x.CheckpointError,
                       match=r"missing \['out_proj.bias'\].*wrong shape \['in_proj.weight'\]"):
        omniv2x.load_planner(folder)


def test_frozen_backbone_and_stats_are_in_the_weights(tmp_path):
    from safetensors.torch import load_file

    folder = omniv2x.save_planner(omniv2x.build_planner(tiny_config()), tmp_path)
    keys = load_file(str(folder / WEIGHTS_FILE)).keys()
    assert "normalizer.mean" in keys and "normalizer.std" in keys
    assert any(k.startswith("context.visual.backbone.") for k in keys)
    assert not any("rope" in k for k in keys)  # derived from the config, not stored
