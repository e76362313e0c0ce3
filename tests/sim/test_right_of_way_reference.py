"""The sped-up right-of-way check equals the one it replaced bit for bit: stop points,
hard flags and yield decisions, on the calls a seeded world makes and on variants of
them that reach the rarer branches (someone standing in the way, decisions carried over,
equal priorities), with its two rounds of box tests forced either way."""

from __future__ import annotations

import numpy as np
import pytest
from rules_reference import reference_right_of_way

from coopdrive.scenario import load_scenario
from coopdrive.sim import rules
from coopdrive.sim.autopilot import RouteFollower
from coopdrive.sim.routes import RouteSet
from coopdrive.sim.world import World

# highway-env's intersection traffic (benchmarks/env_speed.py): busy enough to conflict
BUSY = ("traffic.initial_vehicles=10", "traffic.spawn_probability=0.6", "world.speed_limit_mps=10")
ARRAYS = ("progress", "speed", "position", "heading", "length", "width", "priority", "uid")


def _recorded_calls(monkeypatch, seed: int, steps: int) -> list[dict]:
    """The arguments of every right-of-way check of ``steps`` policy steps of a seeded world
    (``routes`` as the list of the vehicles' routes)."""
    calls = []
    checked = rules.right_of_way
    world = World(load_scenario("intersection-occluded", BUSY))

    def record(**kwargs):
        call = {k: (np.array(v, copy=True) if k in ARRAYS else v) for k, v in kwargs.items()}
        calls.append(dict(call, routes=[v.itinerary for v in world.road.vehicles]))  # the rows of its RouteSet
        return checked(**kwargs)

    monkeypatch.setattr(rules, "right_of_way", record)
    follower = RouteFollower()
    snap = world.reset(seed)
    for _ in range(steps):
        snap = world.step([follower.plan(world, i, snap) for i in range(len(world.egos))])
    monkeypatch.undo()
    return calls


def _variants(call: dict, rng: np.random.Generator) -> list[dict]:
    """The call, with a third of the vehicles standing, with the reference's decisions
    reversed as the previous ones, and with all priorities equal."""
    standing = dict(call, speed=np.where(rng.random(len(call["speed"])) < 0.33, 0.0, call["speed"]))
    _, _, decided = reference_right_of_way(**call)
    reversed_ = dict(call, previous=frozenset((b, a) for a, b in decided))
    level = dict(call, priority=np.zeros_like(call["priority"]))
    return [call, standing, reversed_, level]


@pytest.fixture(scope="module")
def calls():
    with pytest.MonkeyPatch.context() as mp:
        out = _recorded_calls(mp, seed=3, steps=24) + _recorded_calls(mp, seed=11, steps=24)
    rng = np.random.default_rng(0)
    return [v for c in out for v in _variants(c, rng)]


def _assert_equal(calls) -> tuple[int, int, int]:
    """Asserts both versions agree on every call; returns how many stop points, hard
    flags and decisions were compared (so a test can check the branches were reached)."""
    stops = hards = decisions = 0
    for call in calls:
        want = reference_right_of_way(**call)
        got = rules.right_of_way(**dict(call, routes=RouteSet(call["routes"])))
        np.testing.assert_array_equal(got[0], want[0])  # bit for bit: inf where none, exact floats
        assert got[0].dtype == want[0].dtype and got[1].dtype == want[1].dtype
        np.testing.assert_array_equal(got[1], want[1])
        assert got[2] == want[2]
        stops += int(np.isfinite(want[0]).sum())
        hards += int(want[1].sum())
        decisions += len(want[2])
    return stops, hards, decisions


def test_right_of_way_equals_the_reference(calls):
    stops, hards, decisions = _assert_equal(calls)
    assert stops > 50 and hards > 10 and decisions > 50  # the inputs reach every kind of outcome


@pytest.mark.parametrize("first_round_m", [0.0, 100.0])
def test_either_round_of_box_tests_gives_the_same_result(calls, monkeypatch, first_round_m):
    # 0 m: nearly every stop point needs the second round; 100 m: the first round tests all
    monkeypatch.setattr(rules, "FIRST_ROUND_M", first_round_m)
    _assert_equal(calls)


def test_right_of_way_from_a_list_of_routes(calls):
    call = next(c for c in calls if reference_right_of_way(**c)[2])  # one with a decision
    got, want = rules.right_of_way(**call), reference_right_of_way(**call)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
    assert got[2] == want[2]
