"""Bad scenario files are errors naming the file when they are loaded: a binary file, an
empty one or one without its road or egos, and a value the road does not have (an
ego's entry or maneuver, also through ``--set``)."""

from __future__ import annotations

import re

import pytest

from coopdrive.config import ConfigError, read_toml, resolve_preset
from coopdrive.scenario import load_scenario, scenario_names

NETWORKS = "'intersection', 'midblock', 'highway', 'merge', 'roundabout'"


def test_every_shipped_preset_meets_the_load_time_checks():
    for name in scenario_names():
        assert load_scenario(name).egos


def test_a_binary_file_is_named(tmp_path):
    path = tmp_path / "image.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR\xff\xfe")
    for read in (read_toml, load_scenario):
        with pytest.raises(ConfigError, match=rf"^{path}: not a TOML text file \(byte 0 is not UTF-8: "
                                              r"invalid start byte\)$"):
            read(path)


@pytest.mark.parametrize("text, missing", [
    ("", rf"world.network \(one of {NETWORKS}\) and at least one \[\[egos\]\] table$"),
    ('summary = "mine"\n[traffic]\ninitial_vehicles = 3\n', r"world.network .* and at least one \[\[egos\]\]"),
    ('[world]\nnetwork = "highway"\n', r"at least one \[\[egos\]\] table$"),
    ('[world]\nduration_s = 10.0\n[[egos]]\nentry = "south"\n', rf"world.network \(one of {NETWORKS}\)$"),
])
def test_a_file_without_its_road_or_egos_is_not_a_default_scenario(tmp_path, text, missing):
    path = tmp_path / "mine.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=rf"^{path}: a scenario must set {missing}"):
        load_scenario(path)


def test_a_minimal_file_with_road_and_egos_loads(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('[world]\nnetwork = "highway"\nlanes = 2\n[[egos]]\nentry = "lane1"\nmaneuver = "straight"\n')
    config = load_scenario(path)
    assert config.world.network == "highway" and config.egos[0].entry == "lane1"


@pytest.mark.parametrize("overrides, message", [
    (['egos.0.entry="mars"'], r"egos\.0: entry 'mars' is not one of \['east', 'north', 'south', 'west'\] of the "
                              r"'intersection' network \(or 'random'\)"),
    (["egos.0.entry=lane3"], r"egos\.0: entry 'lane3' is not one of \['east', 'north', 'south', 'west'\] of the "
                             r"'intersection' network \(or 'random'\)"),
    (["world.network=highway"], r"egos\.0: entry 'south' is not one of \['lane0'\] of the 'highway' network "
                                r"\(or 'random'\)"),
])
def test_an_entry_the_road_does_not_have_names_file_key_and_allowed_values(overrides, message):
    source = f"{resolve_preset('envs', 'intersection-occluded')} (with --set {overrides[0]})"
    with pytest.raises(ConfigError, match=rf"^{re.escape(source)}: {message}$"):
        load_scenario("intersection-occluded", overrides)


def test_a_maneuver_the_road_does_not_have_is_named_at_load(tmp_path):
    path = tmp_path / "hw.toml"
    path.write_text('[world]\nnetwork = "highway"\n[[egos]]\nentry = "lane0"\nmaneuver = "left"\n')
    with pytest.raises(ConfigError, match=rf"^{path}: egos\.0: maneuver 'left' is not possible from \['lane0'\]; "
                                          r"possible: \['straight'\]"):
        load_scenario(path)
