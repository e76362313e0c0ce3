"""The generic TOML -> frozen dataclass loader: types, unknown keys, ranges, overrides."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import pytest

from coopdrive.config import (
    ConfigError,
    apply_override,
    check,
    from_dict,
    load_preset,
    preset_names,
    presets_dir,
    resolve_preset,
)


@dataclass(frozen=True)
class Link:
    rate_hz: float = 2.0  # [Hz]
    loss: Literal["none", "independent", "bursty"] = "none"

    def __post_init__(self):
        check(0 < self.rate_hz <= 100, "rate_hz", self.rate_hz, "0 < rate_hz <= 100")


@dataclass(frozen=True)
class Rsu:
    position: tuple[float, float] = (0.0, 0.0)  # [m]
    range_m: float = 100.0  # [m]


@dataclass(frozen=True)
class Top:
    summary: str = ""
    steps: int = 10
    verbose: bool = False
    link: Link = field(default_factory=Link)
    rsus: tuple[Rsu, ...] = ()
    tag: str | None = None


def test_nested_tables_lists_and_defaults():
    cfg = from_dict(
        Top,
        {"steps": 3, "link": {"rate_hz": 5}, "rsus": [{"position": [1, 2]}, {"range_m": 50}]},
    )
    assert cfg.steps == 3
    assert cfg.link == Link(rate_hz=5.0, loss="none")
    assert isinstance(cfg.link.rate_hz, float)
    assert cfg.rsus == (Rsu(position=(1.0, 2.0)), Rsu(range_m=50.0))
    assert cfg.tag is None and cfg.verbose is False
    assert dataclasses.is_dataclass(cfg) and isinstance(cfg.rsus, tuple)


def test_unknown_key_names_key_file_and_allowed_keys():
    with pytest.raises(ConfigError) as e:
        from_dict(Top, {"link": {"rate": 5}}, source="envs/x.toml")
    msg = str(e.value)
    assert "envs/x.toml" in msg and "'link.rate'" in msg
    assert "allowed keys: loss, rate_hz" in msg


def test_wrong_types_are_named():
    with pytest.raises(ConfigError, match=r"f\.toml: steps='3' has the wrong type; expected an integer"):
        from_dict(Top, {"steps": "3"}, source="f.toml")
    with pytest.raises(ConfigError, match="verbose=1 has the wrong type; expected true or false"):
        from_dict(Top, {"verbose": 1})
    with pytest.raises(ConfigError, match=r"steps=True has the wrong type"):
        from_dict(Top, {"steps": True})
    with pytest.raises(ConfigError, match=r"rsus\.0\.position=\[1\] has the wrong type"):
        from_dict(Top, {"rsus": [{"position": [1]}]})
    with pytest.raises(ConfigError, match=r"\[link\] must be a table"):
        from_dict(Top, {"link": 3})


def test_out_of_range_names_section_value_and_bounds():
    with pytest.raises(ConfigError) as e:
        from_dict(Top, {"link": {"rate_hz": 0}}, source="s.toml")
    assert str(e.value) == (
        "s.toml: in [link]: rate_hz=0.0 is not allowed; expected 0 < rate_hz <= 100"
    )


def test_literal_lists_allowed_values():
    with pytest.raises(ConfigError, match="link.loss='gilbert' is not allowed; expected one of 'none', 'independent', 'bursty'"):
        from_dict(Top, {"link": {"loss": "gilbert"}})


def test_overrides_are_parsed_with_the_field_type():
    data = {"rsus": [{"range_m": 50}]}
    for item in ("steps=7", "link.rate_hz=4", "link.loss=bursty", "rsus.0.range_m=80.5",
                 "rsus.0.position=[3, 4]", "tag=north", "verbose=true"):
        apply_override(Top, data, item)
    cfg = from_dict(Top, data)
    assert cfg.steps == 7 and cfg.link == Link(4.0, "bursty") and cfg.verbose is True
    assert cfg.rsus == (Rsu(position=(3.0, 4.0), range_m=80.5),)
    assert cfg.tag == "north"


@pytest.mark.parametrize(
    "item, message",
    [
        ("link.rate=3", "unknown key 'link.rate'"),
        ("nokey", "must look like section.key=value"),
        ("rsus.2.range_m=1", r"'rsus.2' must index an existing item \(0..-1\)"),
        ("steps.x=1", "'steps' has no sub-keys"),
        ("steps=[1,", r"cannot parse '\[1,' as int"),
    ],
)
def test_bad_overrides(item, message):
    with pytest.raises(ConfigError, match=message):
        apply_override(Top, {}, item)


def test_load_preset_from_path_with_overrides(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('summary = "mine"\nsteps = 4\n[link]\nrate_hz = 10\n')
    cfg = load_preset(Top, "envs", path, overrides=["link.rate_hz=20"])
    assert cfg.summary == "mine" and cfg.steps == 4 and cfg.link.rate_hz == 20.0
    with pytest.raises(ConfigError, match=r"with --set link.rate_hz=200\).*rate_hz=200.0"):
        load_preset(Top, "envs", path, overrides=["link.rate_hz=200"])


def test_bad_toml_and_missing_files_are_named(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("steps = = 3\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: not valid TOML"):
        load_preset(Top, "envs", bad)
    with pytest.raises(ConfigError, match="does not exist"):
        resolve_preset("envs", tmp_path / "nothere.toml")
    with pytest.raises(ConfigError, match="no scenario named 'no-such-scenario'; available: "):
        resolve_preset("envs", "no-such-scenario")
    with pytest.raises(ConfigError, match="preset kind 'maps' is unknown"):
        presets_dir("maps")


def test_shipped_preset_folders_are_found_from_the_checkout():
    assert presets_dir("envs").name == "envs" and presets_dir("envs").is_dir()
    assert presets_dir("agents").is_dir()
    assert preset_names("envs") == sorted(preset_names("envs"))
