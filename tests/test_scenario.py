"""Scenario presets: every shipped preset loads and runs; bad keys and values are
errors naming the key and the file; overrides reach the right field."""

from __future__ import annotations

import numpy as np
import pytest

from coopdrive.config import ConfigError, preset_summary, resolve_preset
from coopdrive.scenario import ScenarioConfig, load_scenario, scenario_names
from coopdrive.sensors.config import RsuSensorConfig
from coopdrive.sim.autopilot import RouteFollower
from coopdrive.sim.world import World

REQUIRED = {"intersection-occluded", "intersection-dense", "midblock-crossing", "multi-cav-intersection",
            "highway-ego", "merge-ego", "roundabout-ego", "intersection-ego"}


def test_the_required_presets_ship():
    assert REQUIRED <= set(scenario_names())


@pytest.mark.parametrize("name", scenario_names())
def test_every_preset_loads_and_runs(name):
    cfg = load_scenario(name)
    assert isinstance(cfg, ScenarioConfig) and cfg.summary == preset_summary("envs", name) and cfg.summary
    assert all(isinstance(r, RsuSensorConfig) for r in cfg.rsus)
    world = World(cfg)
    ap = RouteFollower()
    snap = world.reset(0)
    for _ in range(4):
        snap = world.step([ap.plan(world, i, snap) for i in range(len(world.egos))])
    assert len(snap.ego_rows) == len(cfg.egos) and np.isfinite(snap.position).all()


def test_presets_say_what_they_are():
    occ = load_scenario("intersection-occluded")
    assert occ.world.network == "intersection" and len(occ.occluders) == 1 and occ.occluders[0].mirror == "corners"
    assert len(occ.rsus) == 1 and occ.rsus[0].position_m == (-7.5, -7.5)
    assert load_scenario("intersection-dense").traffic.truck_share > occ.traffic.truck_share
    assert len(load_scenario("multi-cav-intersection").egos) in (2, 3, 4)
    assert 1 <= len(load_scenario("multi-cav-intersection").rsus) <= 2
    for name in ("highway-ego", "merge-ego", "roundabout-ego", "intersection-ego"):
        cfg = load_scenario(name)
        assert cfg.rsus == () and cfg.occluders == ()


def test_seed_randomises_spawns_routes_and_pedestrians():
    world = World(load_scenario("intersection-occluded"))
    starts = set()
    for seed in range(8):
        snap = world.reset(seed)
        starts.add((round(float(snap.position[0, 1]), 3), world.route(0).destination, len(snap)))
    assert len(starts) >= 6


def test_unknown_key_names_key_and_file(tmp_path):
    path = tmp_path / "mine.toml"
    text = resolve_preset("envs", "intersection-occluded").read_text()
    assert "\n[world]\n" in text
    path.write_text(text.replace("\n[world]\n", "\n[world]\nduraton = 3\n", 1))
    with pytest.raises(ConfigError) as e:
        load_scenario(path)
    assert "world.duraton" in str(e.value) and str(path) in str(e.value)
    bad_rsu = tmp_path / "rsu.toml"
    bad_rsu.write_text('summary = "x"\n[[rsus]]\nposition = [0, 0]\n')
    with pytest.raises(ConfigError, match=r"rsu\.toml.*unknown key 'rsus\.0\.position'"):
        load_scenario(bad_rsu)


def test_bad_values_name_the_section():
    with pytest.raises(ConfigError, match=r"\[traffic\].*spawn_probability=1\.5"):
        load_scenario("intersection-occluded", ["traffic.spawn_probability=1.5"])
    with pytest.raises(ConfigError, match="network='motorway' is not allowed"):
        load_scenario("intersection-occluded", ["world.network=motorway"])
    with pytest.raises(ConfigError, match=r"egos\.0: entry 'nowhere' is not one of \['east', 'north', 'south', 'west'\]"):
        World(load_scenario("intersection-occluded", ["egos.0.entry=nowhere"]))
    with pytest.raises(ConfigError, match=r"egos\.0: maneuver 'left' is not possible"):
        World(load_scenario("highway-ego", ["egos.0.maneuver=left"]))


def test_overrides_reach_their_fields():
    cfg = load_scenario("intersection-occluded", ["traffic.initial_vehicles=3", "rsus.0.range_m=60",
                                                  "egos.0.maneuver=left", "channel.default.loss_prob=0.1"])
    assert cfg.traffic.initial_vehicles == 3 and cfg.rsus[0].range_m == 60.0
    assert cfg.egos[0].maneuver == "left" and cfg.channel.default.loss_prob == 0.1
