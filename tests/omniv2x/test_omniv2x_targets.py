"""Displacements <-> waypoints, and the displacement normalisation statistics."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import omniv2x
from omniv2x.targets import DisplacementNormalizer

floats = st.floats(-50.0, 50.0, allow_nan=False, width=32)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(floats, floats), min_size=1, max_size=8))
def test_waypoints_and_displacements_round_trip(points):
    waypoints = torch.tensor(points, dtype=torch.float64)[None]  # (1, H, 2)
    disp = omniv2x.waypoints_to_displacements(waypoints)
    torch.testing.assert_close(omniv2x.displacements_to_waypoints(disp), waypoints)
    torch.testing.assert_close(disp[0, 0], waypoints[0, 0])  # the first step starts at the ego
    torch.testing.assert_close(disp[0, 1:], waypoints[0, 1:] - waypoints[0, :-1])


def test_constant_speed_straight_line():
    disp = torch.tensor([[4.0, 0.0]]).repeat(6, 1)[None]  # 8 m/s for 3 s in 0.5 s steps
    waypoints = omniv2x.displacements_to_waypoints(disp)
    torch.testing.assert_close(waypoints[0, :, 0], torch.arange(1, 7) * 4.0)
    torch.testing.assert_close(waypoints[0, :, 1], torch.zeros(6))


def test_normalizer_fit_and_round_trip():
    g = torch.Generator().manual_seed(0)
    disp = torch.randn(500, 6, 2, generator=g) * torch.tensor([2.0, 0.5]) + torch.tensor([4.0, 0.0])
    disp[:, :, 1] *= torch.linspace(0.1, 1.0, 6)  # lateral spread grows with time
    norm = DisplacementNormalizer(6, min_std=0.05)
    norm.fit(disp)
    z = norm.normalize(disp)
    torch.testing.assert_close(z.mean(0), torch.zeros(6, 2), atol=1e-5, rtol=0)
    torch.testing.assert_close(z.std(0, unbiased=False), torch.ones(6, 2), atol=1e-4, rtol=0)
    torch.testing.assert_close(norm.denormalize(z), disp, atol=1e-5, rtol=0)


def test_normalizer_floor_and_errors():
    norm = DisplacementNormalizer(6, min_std=0.05)
    norm.fit(torch.zeros(10, 6, 2))  # a car that never moves: std floored, not zero
    assert torch.equal(norm.std, torch.full((6, 2), 0.05))
    with pytest.raises(ValueError, match=r"expects \(N, 6, 2\) displacements, got \(10, 5, 2\)"):
        norm.fit(torch.zeros(10, 5, 2))
    with pytest.raises(ValueError, match="NaN or inf"):
        norm.fit(torch.full((3, 6, 2), float("nan")))


def test_model_generates_in_metres_through_the_stats():
    cfg = omniv2x.PlannerConfig(d_model=32, n_heads=2, infra_heads=2, sample_steps=2)
    model = omniv2x.build_planner(cfg).eval()  # zero-initialised output: v = 0, x_1 = x_0
    two_plans = torch.tensor([[3.0, 0.0], [5.0, 0.0]])[:, None].repeat(1, 6, 1)  # (2, 6, 2)
    model.fit_normalizer(two_plans)
    batch = {"nav": torch.tensor([1])}
    g = torch.Generator().manual_seed(0)
    noise = torch.randn((1, 6, 2), generator=g)
    disp = model.sample(batch, generator=torch.Generator().manual_seed(0))
    expected = noise * model.normalizer.std + model.normalizer.mean
    torch.testing.assert_close(disp, expected)
    assert torch.allclose(model.normalizer.mean[:, 0], torch.full((6,), 4.0))
