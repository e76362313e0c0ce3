"""Broken checkpoints: every one is a CheckpointError naming the file (never a
SafetensorError, FileNotFoundError, JSONDecodeError, AttributeError or KeyError); a
small config that asks for a huge planner is refused from the weights' header before
anything is allocated; non-finite weights are refused by name."""

import json

import numpy as np
import pytest
import torch

import omniv2x
import omniv2x.checkpoint as checkpoint
from omniv2x.checkpoint import CONFIG_FILE, WEIGHTS_FILE, CheckpointError
from omniv2x_fixtures import tiny_config


@pytest.fixture
def folder(tmp_path):
    torch.manual_seed(0)
    return omniv2x.save_planner(omniv2x.build_planner(tiny_config()), tmp_path / "ckpt")


def _load_fails(folder, file_name: str, message: str) -> None:
    with pytest.raises(CheckpointError, match=message) as err:
        omniv2x.load_planner(folder)
    assert str(err.value).startswith(str(folder / file_name))


def _random_bytes(n: int, seed: int = 0) -> bytes:
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


def test_a_truncated_weights_file_is_named(folder):
    path = folder / WEIGHTS_FILE
    data = path.read_bytes()
    path.write_bytes(data[:-100])
    _load_fails(folder, WEIGHTS_FILE, r"lies at bytes \d+\.\.\d+ of a \d+-byte data section: the file is truncated")
    path.write_bytes(data[:200])  # inside the header
    _load_fails(folder, WEIGHTS_FILE, r"its header claims \d+ bytes, the file has 200: truncated")
    path.write_bytes(data[:5])
    _load_fails(folder, WEIGHTS_FILE, r"not a safetensors file \(5 bytes\)")


def test_garbled_weights_files_are_named(folder):
    path = folder / WEIGHTS_FILE
    data = bytearray(path.read_bytes())
    n = int.from_bytes(data[:8], "little")
    garbled = data[:8] + _random_bytes(n) + data[8 + n:]  # a header of noise, the right length
    path.write_bytes(bytes(garbled))
    _load_fails(folder, WEIGHTS_FILE, "garbled safetensors header")
    path.write_bytes(_random_bytes(len(data), seed=1))  # noise throughout: the length is absurd
    _load_fails(folder, WEIGHTS_FILE, "its header claims")
    header = json.loads(data[8:8 + n])
    name = sorted(k for k in header if k != "__metadata__")[0]
    header[name]["shape"] = [3, 3, 3]  # a header that parses but does not describe its bytes
    text = json.dumps(header).encode()
    path.write_bytes(len(text).to_bytes(8, "little") + text + data[8 + n:])
    _load_fails(folder, WEIGHTS_FILE, rf"tensor '{name}' of shape \[3, 3, 3\] F32 does not fill its \d+ bytes")


def test_a_missing_weights_file_is_named(folder):
    (folder / WEIGHTS_FILE).unlink()
    _load_fails(folder, WEIGHTS_FILE, "no such weights file")


@pytest.mark.parametrize("content, message", [
    (b'{"format": "omniv2x-planner", ', r"not valid JSON"),
    (b"[1, 2, 3]", r"must hold a JSON object, not a list"),
    (b"\xff\xfe\x00\x81binary", r"not valid JSON"),
    (None, r"no such checkpoint config"),
])
def test_an_unreadable_config_is_named(folder, content, message):
    path = folder / CONFIG_FILE
    if content is None:
        path.unlink()
    else:
        path.write_bytes(content)
    _load_fails(folder, CONFIG_FILE, message)


@pytest.mark.parametrize("edit, message", [
    (lambda m: m.update(kind="diffusion"), r"kind 'diffusion' is not a planner kind; known kinds: \['ar', 'flow'\]"),
    (lambda m: m.update(kind=["flow"]), r"kind \['flow'\] is not a planner kind"),
    (lambda m: m.pop("kind"), r"kind None is not a planner kind"),
    (lambda m: m.update(config=[1, 2]), r"config must be a JSON object, not list"),
    (lambda m: m.pop("config"), r"config must be a JSON object, not NoneType"),
    (lambda m: m["config"].update(d_model="32"), r"bad config: PlannerConfig: d_model must be a positive int"),
    (lambda m: m["config"].update(mlp_ratio="2"), r"bad config: .*'>' not supported"),
    (lambda m: m["config"].update(dropout=None), r"bad config"),
    (lambda m: m["config"].update(backbone_channels=4), r"backbone_channels must be a non-empty tuple"),
])
def test_a_config_of_the_wrong_types_is_named(folder, edit, message):
    path = folder / CONFIG_FILE
    meta = json.loads(path.read_text())
    edit(meta)
    path.write_text(json.dumps(meta))
    _load_fails(folder, CONFIG_FILE, message)


def test_a_config_asking_for_a_huge_planner_is_refused_from_the_header_alone(folder, monkeypatch):
    path = folder / CONFIG_FILE
    meta = json.loads(path.read_text())
    meta["config"]["d_model"] = 32768  # 16 GB of float32 in the MLPs alone, from a 1 KB file
    path.write_text(json.dumps(meta))
    assert path.stat().st_size < 2048
    devices = []
    real_build = checkpoint.build_planner

    def recording_build(*args, **kwargs):
        model = real_build(*args, **kwargs)
        devices.append(next(model.parameters()).device.type)
        return model

    monkeypatch.setattr(checkpoint, "build_planner", recording_build)
    with pytest.raises(CheckpointError, match=r"weights do not fit the config: .*wrong shape \['"):
        omniv2x.load_planner(folder)
    assert devices == ["meta"]  # no planner of real tensors was built


def test_non_finite_weights_are_refused_by_name(folder):
    from safetensors.torch import load_file, save_file

    path = folder / WEIGHTS_FILE
    state = load_file(str(path))
    state["out_proj.bias"][1] = float("nan")
    state["normalizer.std"][0] = float("inf")
    save_file(state, str(path))
    _load_fails(folder, WEIGHTS_FILE, r"tensor 'normalizer.std' holds NaN or inf \(and 1 more: \['out_proj.bias'\]\)")


def test_a_sound_checkpoint_still_loads_its_exact_weights(folder):
    from safetensors.torch import load_file

    loaded = omniv2x.load_planner(folder)
    saved = load_file(str(folder / WEIGHTS_FILE))
    for name, value in loaded.state_dict().items():
        torch.testing.assert_close(value, saved[name], rtol=0, atol=0)
