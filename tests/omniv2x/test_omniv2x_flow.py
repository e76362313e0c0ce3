"""Rectified-flow convention (t = 0 noise, t = 1 data), Euler sampling, K/V reuse."""

import pytest
import torch

import omniv2x
from omniv2x.sampling import euler, interpolate, time_grid
from omniv2x_fixtures import gen, make_batch, randomize, tiny_config

# A batched call and per-row calls reduce in a different order: on the randomized tiny
# planner (outputs of a few units) float32 differences reach 3.5e-5 over 60 seeds.
BATCHED_VS_PER_ROW = {"atol": 2e-4, "rtol": 1e-4}


def test_interpolation_convention():
    g = gen(1)
    x0, x1 = torch.randn(4, 6, 2, generator=g), torch.randn(4, 6, 2, generator=g)
    x_t, v = interpolate(x0, x1, torch.tensor([0.0, 1.0, 0.25, 0.5]))
    torch.testing.assert_close(x_t[0], x0[0])  # t = 0 is noise
    torch.testing.assert_close(x_t[1], x1[1])  # t = 1 is data
    torch.testing.assert_close(x_t[2], 0.25 * x1[2] + 0.75 * x0[2])
    torch.testing.assert_close(v, x1 - x0)  # the velocity points from noise to data


@pytest.mark.parametrize("steps", [1, 3, 20])
def test_euler_integrates_from_noise_at_t0_to_data_at_t1(steps):
    g = gen(2)
    x1 = torch.randn(2, 6, 2, generator=g)
    x0 = torch.randn(2, 6, 2, generator=g)
    grid = time_grid(steps)
    assert grid[0] == 0.0 and grid[-1] == (steps - 1) / steps
    seen = []

    def exact(x, k):  # the straight-line field towards x1: (x1 - x) / (1 - t)
        seen.append(k)
        return (x1 - x) / (1.0 - grid[k])

    torch.testing.assert_close(euler(exact, x0, steps), x1, atol=1e-5, rtol=1e-5)
    assert seen == list(range(steps))


def test_training_loss_uses_the_convention():
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg)
    batch = make_batch(cfg, B=5)
    x1 = model.normalizer.normalize(batch["disp"])
    g = gen(11)  # replay the loss's draws: noise first, then the time
    x0 = torch.randn(x1.shape, generator=g)
    t = torch.randint(0, cfg.train_time_steps, (5,), generator=g).float() / cfg.train_time_steps
    seen = {}

    def spy(x, cond, plan):
        seen["x_t"] = x[:, 0].clone()
        return torch.zeros_like(x)

    model.velocity = spy
    loss = model.loss(batch, generator=gen(11))["flow"]
    torch.testing.assert_close(seen["x_t"], t[:, None, None] * x1 + (1 - t[:, None, None]) * x0)
    torch.testing.assert_close(loss, ((x1 - x0) ** 2).mean())  # v = 0 against x1 - x0


def test_training_times_lie_on_the_fine_grid():
    model = omniv2x.build_planner(tiny_config(train_time_steps=100))
    t = model.train_time(4000, gen(), torch.device("cpu"))
    assert torch.allclose(t * 100, (t * 100).round()) and t.min() == 0 and t.max() == 0.99
    continuous = omniv2x.build_planner(tiny_config(train_time_steps=0))
    t = continuous.train_time(4000, gen(), torch.device("cpu"))
    assert not torch.allclose(t * 100, (t * 100).round()) and 0 <= t.min() and t.max() < 1


@pytest.mark.parametrize("steps", [1, 5, 20])
def test_kv_reuse_equals_recomputation(steps):
    cfg = tiny_config(use_map=True)
    model = randomize(omniv2x.build_planner(cfg)).eval()
    batch = make_batch(cfg, lanes=True)
    reused = model.sample(batch, steps=steps, generator=gen(3), reuse_kv=True)
    recomputed = model.sample(batch, steps=steps, generator=gen(3), reuse_kv=False)
    torch.testing.assert_close(reused, recomputed, atol=1e-6, rtol=0)


def test_grid_conditions_equal_per_row_conditions():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    plan = model.plan_context(make_batch(cfg))
    x = torch.randn(3, 1, cfg.horizon, 2, generator=gen(4))
    for k, cond in enumerate(model.grid_conditions(4, None)):
        shared = model.velocity(x, cond, plan)
        per_row = model.velocity(x, model.condition(torch.full((3,), k / 4)), plan)
        torch.testing.assert_close(shared, per_row, **BATCHED_VS_PER_ROW)


def test_states_per_context_fold_like_separate_calls():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    plan = model.plan_context(make_batch(cfg))
    x = torch.randn(3, 4, cfg.horizon, 2, generator=gen(5))  # S = 4 states per context
    t = torch.tensor([0.0, 0.25, 0.5, 0.75])
    together = model.velocity(x, model.condition(t.repeat(3)), plan)
    for s in range(4):
        alone = model.velocity_at(x[:, s], t[s], plan)
        torch.testing.assert_close(together[:, s], alone, **BATCHED_VS_PER_ROW)


def test_rope_makes_the_waypoint_order_matter():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    plan = model.plan_context(make_batch(cfg))
    x = torch.randn(3, cfg.horizon, 2, generator=gen(6))
    perm = torch.tensor([5, 4, 3, 2, 1, 0])
    v = model.velocity_at(x, 0.3, plan)
    v_perm = model.velocity_at(x[:, perm], 0.3, plan)
    assert not torch.allclose(v[:, perm], v_perm, atol=1e-4)  # not permutation-equivariant
    model.rope.rotation.fill_(1.0)  # no rotation: self-attention cannot tell positions apart
    torch.testing.assert_close(model.velocity_at(x, 0.3, plan)[:, perm],
                               model.velocity_at(x[:, perm], 0.3, plan), atol=1e-5, rtol=0)


def test_bad_steps_are_rejected():
    cfg = tiny_config()
    model = omniv2x.build_planner(cfg)
    with pytest.raises(ValueError, match="steps must be a positive int, got 0"):
        model.sample(make_batch(cfg), steps=0)


def test_given_noise_is_the_starting_state_a_generator_would_draw():
    cfg = tiny_config()
    model = randomize(omniv2x.build_planner(cfg)).eval()
    batch = make_batch(cfg, B=2, disp=False)
    drawn = model.sample(batch, steps=3, generator=gen(5))
    given = model.sample(batch, steps=3, noise=torch.randn((2, cfg.horizon, 2), generator=gen(5)))
    torch.testing.assert_close(drawn, given, rtol=0, atol=0)
    # rows from their own generators: each row plans as it would alone
    rows = torch.cat([torch.randn((1, cfg.horizon, 2), generator=gen(s)) for s in (1, 2)])
    both = model.sample(batch, steps=3, noise=rows)
    alone = model.sample({k: v[1:] for k, v in batch.items()}, steps=3, generator=gen(2))
    torch.testing.assert_close(both[1:], alone, **BATCHED_VS_PER_ROW)
    with pytest.raises(ValueError, match=r"noise must be \(B=2, 6, 2\), got \(1, 6, 2\)"):
        model.sample(batch, noise=rows[:1])
