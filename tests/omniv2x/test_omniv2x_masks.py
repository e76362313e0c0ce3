"""Padding never changes the output: masked tokens are junk the planner must not see."""

import pytest
import torch

import omniv2x
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config

ATOL = 1e-4  # float32 reordering only: a leak of the junk (1e6, NaN) would be huge


def append_junk(batch: dict, key: str, mask_key: str, n: int, value: float) -> dict:
    out = dict(batch)
    x, mask = batch[key], batch[mask_key]
    junk = torch.full((x.shape[0], n, *x.shape[2:]), value)
    out[key] = torch.cat([x, junk], dim=1)
    out[mask_key] = torch.cat([mask, torch.zeros(x.shape[0], n, dtype=torch.bool)], dim=1)
    return out


def scramble_padding(batch: dict, key: str, mask_key: str, value: float) -> dict:
    out = dict(batch)
    pad = ~batch[mask_key]
    out[key] = batch[key].masked_fill(pad.view(*pad.shape, *[1] * (batch[key].ndim - 2)), value)
    return out


@pytest.fixture(params=["flow", "ar"])
def model(request):
    torch.manual_seed(0)
    model = omniv2x.build_planner(tiny_config(use_map=True), kind=request.param)
    return randomize(model).eval()


@pytest.mark.parametrize("value", [1e6, float("nan"), -3.0])
def test_appended_masked_objects_and_lanes_change_nothing(model, value):
    batch = make_batch(model.cfg, lanes=True)
    reference = model.sample(batch, generator=gen(7))
    junk = append_junk(batch, "v2x", "v2x_mask", 5, value)
    junk = append_junk(junk, "map", "map_mask", 3, value)
    torch.testing.assert_close(model.sample(junk, generator=gen(7)), reference, atol=ATOL, rtol=0)
    torch.testing.assert_close(model.loss(junk, generator=gen(8))["loss"],
                               model.loss(batch, generator=gen(8))["loss"], atol=ATOL, rtol=0)


def test_content_of_padded_slots_changes_nothing(model):
    batch = make_batch(model.cfg, lanes=True)
    reference = model.sample(batch, generator=gen(7))
    junk = scramble_padding(batch, "v2x", "v2x_mask", float("inf"))
    junk = scramble_padding(junk, "map", "map_mask", -1e9)
    torch.testing.assert_close(model.sample(junk, generator=gen(7)), reference, atol=ATOL, rtol=0)


def test_all_masked_v2x_equals_an_ego_only_batch(model):
    batch = make_batch(model.cfg)
    batch["v2x_mask"] = torch.zeros_like(batch["v2x_mask"])
    ego = {k: v for k, v in batch.items() if k not in ("v2x", "v2x_mask")}
    torch.testing.assert_close(model.sample(batch, generator=gen(1)),
                               model.sample(ego, generator=gen(1)), atol=ATOL, rtol=0)


def test_real_v2x_tokens_do_change_the_plan(model):
    batch = make_batch(model.cfg)
    moved = dict(batch, v2x=batch["v2x"] + 5.0)
    assert not torch.allclose(model.sample(batch, generator=gen(1)),
                              model.sample(moved, generator=gen(1)), atol=1e-4)


def test_object_order_does_not_matter(model):
    batch = make_batch(model.cfg)
    perm = torch.randperm(batch["v2x"].shape[1], generator=gen(3))
    shuffled = dict(batch, v2x=batch["v2x"][:, perm], v2x_mask=batch["v2x_mask"][:, perm])
    torch.testing.assert_close(model.sample(shuffled, generator=gen(2)),
                               model.sample(batch, generator=gen(2)), atol=ATOL, rtol=0)


def test_samples_in_a_batch_are_independent(model):
    batch = make_batch(model.cfg, B=4, lanes=True)
    together = model.encode(batch)
    alone = model.encode({k: v[1:2] for k, v in batch.items()})
    torch.testing.assert_close(together.tokens[1:2], alone.tokens, atol=ATOL, rtol=0)


def test_budget_counts_real_tokens_only():
    cfg = tiny_config(max_objects=4)
    model = omniv2x.build_planner(cfg)
    batch = make_batch(cfg, n_objects=10)
    batch["v2x_mask"] = torch.zeros(3, 10, dtype=torch.bool)
    batch["v2x_mask"][:, :4] = True
    model.loss(batch)  # 10 slots, 4 real: within budget
    batch["v2x_mask"][0, 4] = True
    with pytest.raises(ValueError, match="5 real 'v2x' tokens in one sample exceed the budget"):
        model.loss(batch)
