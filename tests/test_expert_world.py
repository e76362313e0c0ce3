"""The world-only expert runner gives the environment's expert episodes, outcome for outcome."""

import pytest

from coopdrive.eval import evaluate
from coopdrive.environment.seeds import world_seed
from coopdrive.expert_world import evaluate_expert_world
from coopdrive.environment.parallel import CoopDriveEnv

KEYS = ("collision", "at_fault", "off_road", "arrived", "route_completion", "progress_m")


def test_world_seed_is_the_one_the_env_gives_its_world():
    env = CoopDriveEnv("intersection-occluded")
    env.reset(seed=7)
    a = env.world.snapshot()
    from coopdrive.scenario import load_scenario
    from coopdrive.sim.world import World

    b = World(load_scenario("intersection-occluded")).reset(world_seed(7))
    assert (a.ids == b.ids).all() and (a.position == b.position).all()


@pytest.mark.parametrize("scenario", ["intersection-occluded", "multi-cav-intersection"])
def test_world_only_episodes_equal_the_environment_ones(scenario):
    env = evaluate(scenario, "expert", "none", 2, seed=3, progress=False, max_steps=14)
    world = evaluate_expert_world(scenario, 2, seed=3, progress=False, max_steps=14)
    assert [r["seed"] for r in world["records"]] == [3, 4]
    for e, w in zip(env["records"], world["records"]):
        assert e["steps"] == w["steps"]
        for k in KEYS:
            assert e[k] == pytest.approx(w[k], abs=1e-9), k
    assert world["progress_m"]["mean"] > 5.0  # the egos did drive: the comparison is not of standing egos


def test_two_workers_give_the_same_records():
    one = evaluate_expert_world("midblock-crossing", 2, seed=0, progress=False, max_steps=8)
    two = evaluate_expert_world("midblock-crossing", 2, seed=0, progress=False, max_steps=8, workers=2)
    assert one["records"] == two["records"]


@pytest.mark.parametrize("kw, message", [(dict(episodes=0), "episodes=0"), (dict(workers=0), "workers=0")])
def test_bad_counts_are_named(kw, message):
    args = dict(scenario="intersection-occluded", episodes=1) | kw
    with pytest.raises(ValueError, match=message):
        evaluate_expert_world(**args, progress=False)
