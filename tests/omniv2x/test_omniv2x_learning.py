"""The planner learns to use V2X tokens: stop when an object lies on the path.

Synthetic task: the ego drives straight at 8 m/s (4 m per 0.5 s step) unless the RSU
reports an object in the lane ahead (|y| < 1.5 m, 5 m < x < 28 m), then it stops (zero
displacements). Off-path distractor objects are always present. Nothing but the V2X
tokens says which case holds, so with them removed the planner can only guess.
"""

import torch

import omniv2x
from omniv2x_fixtures import tiny_config

GO = torch.tensor([4.0, 0.0])  # m per 0.5 s step


def stop_task(n: int, seed: int) -> dict:
    g = torch.Generator().manual_seed(seed)
    M = 4
    sign = torch.where(torch.rand(n, M, generator=g) < 0.5, -1.0, 1.0)
    x = torch.rand(n, M, generator=g) * 50.0 - 10.0  # distractors: anywhere along the road,
    y = sign * (3.5 + torch.rand(n, M, generator=g) * 11.5)  # but off the ego lane
    blocked = torch.rand(n, generator=g) < 0.5
    x[:, 0] = torch.where(blocked, 5.0 + torch.rand(n, generator=g) * 23.0, x[:, 0])
    y[:, 0] = torch.where(blocked, torch.rand(n, generator=g) * 3.0 - 1.5, y[:, 0])
    heading = torch.rand(n, M, generator=g) * 6.2832
    v2x = torch.zeros(n, M, 13)
    v2x[..., 0], v2x[..., 1] = x, y
    v2x[..., 3:6] = torch.tensor([4.5, 1.8, 1.5])
    v2x[..., 6], v2x[..., 7] = heading.sin(), heading.cos()
    v2x[..., 10] = 1.0  # vehicles
    mask = torch.rand(n, M, generator=g) < 0.7
    mask[:, 0] = True
    perm = torch.argsort(torch.rand(n, M, generator=g), dim=1)  # the blocker is in any slot
    v2x = torch.gather(v2x, 1, perm[..., None].expand(-1, -1, 13))
    mask = torch.gather(mask, 1, perm)
    disp = torch.where(blocked[:, None, None], torch.zeros(2), GO).expand(n, 6, 2).clone()
    disp = disp + 0.05 * torch.randn(n, 6, 2, generator=g)
    return {"nav": torch.ones(n, dtype=torch.int64), "v2x": v2x, "v2x_mask": mask,
            "disp": disp, "blocked": blocked}


def stopped(model, batch) -> torch.Tensor:
    travelled = model.sample_waypoints(batch, steps=10, generator=torch.Generator().manual_seed(0))
    return travelled[:, -1, 0] < 12.0  # halfway between stopping (0 m) and going (24 m)


def test_planner_uses_v2x_tokens_to_stop():
    torch.manual_seed(0)
    cfg = tiny_config(d_model=64, n_blocks=2, n_heads=2, infra_layers=1, infra_heads=2)
    model = omniv2x.build_planner(cfg)
    train = stop_task(4096, seed=1)
    model.fit_normalizer(train["disp"])
    opt = torch.optim.AdamW(model.parameters(), lr=2e-3, weight_decay=0.0)
    g = torch.Generator().manual_seed(2)
    for _ in range(250):
        idx = torch.randint(0, 4096, (64,), generator=g)
        batch = {k: v[idx] for k, v in train.items() if k != "blocked"}
        opt.zero_grad()
        model.loss(batch, generator=g)["loss"].backward()
        opt.step()
    model.eval()
    test = stop_task(400, seed=3)
    truth = test.pop("blocked")
    test.pop("disp")
    with_v2x = (stopped(model, test) == truth).float().mean().item()
    ego_only = {"nav": test["nav"]}
    without = (stopped(model, ego_only) == truth).float().mean().item()
    assert with_v2x > 0.95, with_v2x
    assert without < 0.65, without  # chance level: the task is 50/50
