"""Pedestrians and cyclists: seeded, deterministic, and they wait, cross, hurry and dart."""

from __future__ import annotations

import numpy as np

from coopdrive.sim.config import VruConfig
from coopdrive.sim.roads import build_layout
from coopdrive.sim.config import WorldConfig
from coopdrive.sim.truth import ObjectClass
from coopdrive.sim.vrus import Phase, VruPopulation

LAYOUT = build_layout(WorldConfig(network="intersection"))
BUSY = VruConfig(initial_pedestrians=6, initial_cyclists=2, pedestrian_rate_hz=1.0, cyclist_rate_hz=0.3, max_vrus=30,
                 pedestrian_size_m=(0.5, 0.5, 1.75))


def _run(config: VruConfig, seed: int, frames: int = 200, vehicles=(np.zeros((0, 2)), np.zeros((0, 2)))):
    pop = VruPopulation(config, LAYOUT.walk_paths, len(LAYOUT.crosswalks))
    rng = np.random.default_rng(seed)
    counter = iter(range(10_000))
    centers = np.array([c.polygon.mean(axis=0) for c in LAYOUT.crosswalks])
    pop.reset(rng, lambda: next(counter))
    log = []
    for _ in range(frames):
        pop.step(0.1, rng, lambda: next(counter), centers, *vehicles)
        xy, h = pop.positions()
        log.append((pop.uid.copy(), xy.copy(), h.copy(), pop.phase.copy(), pop.current_speed().copy()))
    return pop, log


def test_same_seed_same_walks_other_seed_other_walks():
    _, a = _run(BUSY, 7)
    _, b = _run(BUSY, 7)
    _, c = _run(BUSY, 8)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            assert np.array_equal(u, v)
    assert any(len(x[0]) != len(y[0]) or not np.array_equal(x[1], y[1]) for x, y in zip(a, c))


def test_they_wait_cross_hurry_and_leave():
    _, log = _run(BUSY, 1, frames=400)
    phases = np.concatenate([x[3] for x in log])
    assert {Phase.APPROACH, Phase.WAIT, Phase.CROSS, Phase.LEAVE} <= set(phases.tolist())
    speeds = np.concatenate([x[4] for x in log])
    waiting = phases == Phase.WAIT
    assert np.all(speeds[waiting] == 0.0)  # they stand while they wait
    walking = speeds[(phases == Phase.APPROACH)]
    crossing = speeds[(phases == Phase.CROSS)]
    assert crossing.max() > BUSY.walk_speed_mps[1] * 1.2  # some hurry across
    assert walking.max() <= BUSY.ride_speed_mps[1] + 1e-9
    ids = [set(x[0].tolist()) for x in log]
    assert ids[0] - ids[-1] and ids[-1] - ids[0]  # people leave and new ones arrive


def test_darting_pedestrians_do_not_wait():
    pop = VruPopulation(BUSY, LAYOUT.walk_paths, len(LAYOUT.crosswalks))
    hidden = int(np.flatnonzero(pop.tpl_hidden & (pop.tpl_cw >= 0))[0])  # comes round a corner
    pop.add(0, ObjectClass.PEDESTRIAN, hidden, s=pop.tpl_kerb[hidden] - 0.5, speed=1.5, dart=True, wait_s=5.0)
    pop.add(1, ObjectClass.PEDESTRIAN, hidden, s=pop.tpl_kerb[hidden] - 0.5, speed=1.5, dart=False, wait_s=5.0)
    rng = np.random.default_rng(0)
    phases = []
    for _ in range(10):
        pop.step(0.1, rng, lambda: 99, np.zeros((4, 2)), np.zeros((0, 2)), np.zeros((0, 2)))
        phases.append(pop.phase[:2].copy())
    dart, careful = np.array(phases).T
    assert Phase.WAIT not in dart.tolist() and dart[-1] == Phase.CROSS  # steps straight out
    assert careful[-1] == Phase.WAIT  # the other one stands at the kerb


def test_waiting_pedestrian_lets_an_approaching_car_pass():
    pop = VruPopulation(VruConfig(initial_pedestrians=0, pedestrian_rate_hz=0.0), LAYOUT.walk_paths, len(LAYOUT.crosswalks))
    tpl = int(np.flatnonzero(pop.tpl_cw == 0)[0])  # a crossing of the south arm
    pop.add(0, ObjectClass.PEDESTRIAN, tpl, s=pop.tpl_kerb[tpl], wait_s=0.0)
    pop.phase[0] = Phase.WAIT
    centers = np.array([c.polygon.mean(axis=0) for c in LAYOUT.crosswalks])
    car = (np.array([[2.0, -30.0]]), np.array([[0.0, 9.0]]))  # 16 m away at 9 m/s: under 3 s
    rng = np.random.default_rng(0)
    pop.step(0.1, rng, lambda: 1, centers, *car)
    assert pop.phase[0] == Phase.WAIT
    pop.step(0.1, rng, lambda: 1, centers, np.array([[2.0, -30.0]]), np.array([[0.0, 0.0]]))  # it stopped
    assert pop.phase[0] == Phase.CROSS


def test_a_walker_held_up_by_a_vehicle_reports_standing_and_walks_on_once_it_has_gone():
    config = VruConfig(initial_pedestrians=0, pedestrian_rate_hz=0.0)
    pop = VruPopulation(config, LAYOUT.walk_paths, len(LAYOUT.crosswalks))
    tpl = int(np.flatnonzero(pop.tpl_cw == 0)[0])  # a crossing of the south arm
    pop.add(0, ObjectClass.PEDESTRIAN, tpl, s=pop.tpl_kerb[tpl] + 1.0, speed=1.4)  # on the crosswalk
    centers = np.array([c.polygon.mean(axis=0) for c in LAYOUT.crosswalks])
    rng = np.random.default_rng(0)
    xy, h = pop.positions()
    ahead = xy[0] + 2.0 * np.array([np.cos(h[0]), np.sin(h[0])])  # a car standing across its way
    car = (ahead[None], np.zeros((1, 2)), np.array([h[0] + np.pi / 2]), np.array([[4.5, 1.8]]))
    s_before = pop.s.copy()
    for _ in range(20):
        pop.step(0.1, rng, lambda: 1, centers, *car)
    assert pop.held[0] and pop.current_speed()[0] == 0.0 and pop.walking_speed()[0] == 1.4
    assert pop.s[0] - s_before[0] < 1.5  # it came up to the car and stopped there
    s_held = pop.s.copy()
    for _ in range(5):  # the car has gone
        pop.step(0.1, rng, lambda: 1, centers, np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)))
    assert not pop.held[0] and pop.current_speed()[0] == 1.4 and pop.s[0] > s_held[0] + 0.5


def test_box_broad_phase_never_drops_a_walker_the_box_test_would_hold():
    # VRUs of a busy crowd against cars scattered around them: wherever the exact box test
    # holds someone, the broad phase must have said "near" (and it also says "far" often)
    pop, _ = _run(BUSY, seed=3, frames=30)
    rng = np.random.default_rng(11)
    xy, _ = pop.positions()
    speed = pop.walking_speed()
    held = far = 0
    for _ in range(300):
        cars = xy[rng.integers(len(xy), size=3)] + rng.normal(0.0, 12.0, size=(3, 2))
        heading = rng.uniform(-np.pi, np.pi, 3)
        size = np.column_stack([rng.uniform(3.5, 12.0, 3), rng.uniform(1.6, 2.6, 3)])
        step = speed * rng.uniform(0.1, 2.0)
        into = pop._into_vehicle(pop.s + step, cars, heading, size)
        near = pop._near_vehicle(None, step, cars, size)
        assert near or not into.any()
        held += bool(into.any())
        far += not near
    assert held > 10 and far > 10  # both sides of the test were exercised
