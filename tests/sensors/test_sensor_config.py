"""Sensor configs: TOML loading, validation messages, presets."""

import pytest

from coopdrive.config import ConfigError, from_dict
from coopdrive.sensors.config import (PAPER_LOCALISATION_LEVELS, CameraConfig, GnssConfig,
                                      RsuSensorConfig, TrackerConfig)


@pytest.mark.parametrize("cls", [RsuSensorConfig, TrackerConfig, CameraConfig, GnssConfig])
def test_defaults_load_from_an_empty_table(cls):
    assert from_dict(cls, {}) == cls()


def test_toml_values_convert_by_type():
    c = from_dict(RsuSensorConfig, {"position_m": [3, -4], "fov_deg": 90, "vehicles_occlude": False})
    assert c.position_m == (3.0, -4.0) and c.fov_deg == 90.0 and c.vehicles_occlude is False


@pytest.mark.parametrize("cls, key, value", [
    (RsuSensorConfig, "fov_deg", 0.0), (RsuSensorConfig, "range_m", -1.0),
    (RsuSensorConfig, "heading_flip_prob", 1.5), (RsuSensorConfig, "class_detect_factor", (1.0, 1.0)),
    (TrackerConfig, "confirm_hits", 0), (TrackerConfig, "gate_probability", 1.0),
    (CameraConfig, "height", 4), (CameraConfig, "ground_supersample", 3),
    (GnssConfig, "position_sigma_m", -0.1),
])
def test_bad_values_name_the_field(cls, key, value):
    with pytest.raises(ConfigError, match=key):
        cls(**{key: value})


def test_unknown_key_is_rejected():
    with pytest.raises(ConfigError, match="fov"):
        from_dict(CameraConfig, {"fov": 90})


def test_presets():
    assert RsuSensorConfig.centerpoint() == RsuSensorConfig()
    perfect = RsuSensorConfig.perfect(range_m=50.0)
    assert perfect.position_sigma_long_m == 0 and perfect.false_alarms_per_scan == 0 and perfect.range_m == 50
    degraded = RsuSensorConfig().degraded(dropout=0.3, position_error_m=0.5)
    assert degraded.detect_prob_max == pytest.approx(0.7 * RsuSensorConfig().detect_prob_max)
    assert degraded.position_sigma_lat_m == 0.5
    assert GnssConfig.paper_level(0).position_sigma_m == 0.1
    assert GnssConfig.paper_level(5).heading_sigma_rad == 0.5
    assert len(PAPER_LOCALISATION_LEVELS) == 6
    with pytest.raises(ConfigError):
        GnssConfig.paper_level(6)
