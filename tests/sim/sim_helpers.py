"""Small scenarios built in code for the simulator tests."""

from __future__ import annotations

import dataclasses

from coopdrive.scenario import ScenarioConfig
from coopdrive.sim.autopilot import RouteFollower
from coopdrive.sim.config import EgoConfig, OccluderConfig, TrafficConfig, VruConfig, WorldConfig

CORNER_BUILDINGS = (OccluderConfig(kind="building", center=(35.0, 35.0), size=(50.0, 50.0), height_m=15.0,
                                   mirror="corners"),)


def quiet(**changes) -> ScenarioConfig:
    """The intersection with no traffic, no pedestrians, one ego from the south."""
    base = ScenarioConfig(
        world=WorldConfig(network="intersection"),
        traffic=TrafficConfig(initial_vehicles=0, spawn_probability=0.0, warmup_s=0.0),
        vrus=VruConfig(initial_pedestrians=0, initial_cyclists=0, pedestrian_rate_hz=0.0, cyclist_rate_hz=0.0),
        egos=(EgoConfig(entry="south", maneuver="straight", spawn_s_m=(50.0, 50.0), speed_mps=(8.0, 8.0)),),
    )
    return dataclasses.replace(base, **changes)


def drive(world, seed: int, steps: int) -> list:
    """Snapshots of ``steps`` policy steps after ``reset(seed)``, egos driven by RouteFollower."""
    follower = RouteFollower()
    snap = world.reset(seed)
    out = [snap]
    for _ in range(steps):
        snap = world.step([follower.plan(world, i, snap) for i in range(len(world.egos))])
        out.append(snap)
    return out
