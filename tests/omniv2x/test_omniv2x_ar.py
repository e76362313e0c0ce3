"""The autoregressive baseline: prefix-LM mask, cached decoding, the shared interface."""

import torch

import omniv2x
from omniv2x.ar import prefix_lm_mask
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config


def test_prefix_lm_mask_structure():
    ctx_mask = torch.tensor([[True, True, False]])
    m = prefix_lm_mask(ctx_mask, 3)[0, 0].int()
    expected = torch.tensor([
        [1, 1, 0, 0, 0, 0],  # context rows: the real context, no waypoints
        [1, 1, 0, 0, 0, 0],
        [1, 1, 0, 0, 0, 0],
        [1, 1, 0, 1, 0, 0],  # waypoint i: the real context and waypoints <= i
        [1, 1, 0, 1, 1, 0],
        [1, 1, 0, 1, 1, 1],
    ])
    assert torch.equal(m, expected)


def test_cached_decoding_equals_the_teacher_forced_pass():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg, kind="ar")).eval()
    model.fit_normalizer(make_batch(cfg, B=32, seed=4)["disp"])
    batch = make_batch(cfg, disp=False)
    disp = model.sample(batch)  # cached, one step at a time
    with torch.no_grad():
        ctx = model.encode(batch)
        x = model.normalizer.normalize(disp)
        # the joint O((L+H)^2) pass, fed its own outputs, predicts the same displacements
        torch.testing.assert_close(model.predict(ctx.tokens, ctx.mask, x), x, atol=1e-4, rtol=1e-4)  # float32 reordering


def test_each_prediction_depends_only_on_earlier_steps():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg, kind="ar")).eval()
    batch = make_batch(cfg)
    with torch.no_grad():
        ctx = model.encode(batch)
        x = model.normalizer.normalize(batch["disp"])
        base = model.predict(ctx.tokens, ctx.mask, x)
        changed = x.clone()
        changed[:, 3] += 10.0
        after = model.predict(ctx.tokens, ctx.mask, changed)
    torch.testing.assert_close(after[:, :4], base[:, :4])  # step 3's input feeds step 4 on
    assert not torch.allclose(after[:, 4:], base[:, 4:])


def test_ar_is_deterministic_and_learns():
    torch.manual_seed(0)
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg, kind="ar")
    batch = make_batch(cfg, B=16)
    model.fit_normalizer(batch["disp"])
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    first = model.loss(batch)["regression"].item()
    for _ in range(150):
        opt.zero_grad()
        model.loss(batch)["loss"].backward()
        opt.step()
    assert model.loss(batch)["regression"].item() < 0.3 * first
    model.eval()
    torch.testing.assert_close(model.sample(batch, generator=gen(1)),
                               model.sample(batch, generator=gen(2)))
