"""The V2X settings load from TOML-like dicts and reject bad values naming them."""

from __future__ import annotations

import math

import pytest

from coopdrive.config import ConfigError, from_dict
from coopdrive.v2x.config import (
    ChannelConfig, GilbertElliottConfig, LinkConfig, SdsmConfig, SenderLinkConfig, TokenConfig,
)


def test_nested_channel_config():
    cfg = from_dict(ChannelConfig, {
        "default": {"rate_hz": 2.0, "budget_bytes_per_s": 1408, "loss": "gilbert_elliott",
                    "gilbert_elliott": {"p_good_to_bad": 0.1, "p_bad_to_good": 0.4, "loss_bad": 0.5}},
        "per_sender": [{"sender": "rsu_1", "link": {"range_m": math.inf, "loss": "none"}}],
    }, source="scene.toml")
    assert cfg.default.budget_bytes_per_s == 1408.0
    assert cfg.default.mean_loss == pytest.approx(0.2 * 0.5)
    assert cfg.link_for("rsu_1").range_m == math.inf and cfg.link_for("rsu_0") is cfg.default


@pytest.mark.parametrize("cls, data, message", [
    (LinkConfig, {"rate_hz": 0}, "rate_hz=0.0 is not allowed; expected 0 < rate_hz <= 100"),
    (LinkConfig, {"loss_prob": 1.5}, "loss_prob=1.5 is not allowed; expected 0 <= loss_prob <= 1"),
    (LinkConfig, {"burst_bytes": 0}, "burst_bytes=0 is not allowed; expected > 0"),
    (LinkConfig, {"loss": "bursty"}, "is not allowed; expected one of 'none', 'independent', 'gilbert_elliott'"),
    (LinkConfig, {"jiter_s": 0.1}, "unknown key 'jiter_s'"),
    (GilbertElliottConfig, {"p_good_to_bad": 0.0, "p_bad_to_good": 0.0}, "p_good_to_bad + p_bad_to_good=0.0"),
    (SdsmConfig, {"content": "everything"}, "expected one of 'minimal', 'vehicle', 'full'"),
    (SdsmConfig, {"max_objects": 300}, "max_objects=300 is not allowed; expected 1..256"),
    (SdsmConfig, {"epoch_utc": "yesterday"}, "epoch_utc='yesterday' is not allowed"),
    (TokenConfig, {"max_tokens": 0}, "max_tokens=0 is not allowed; expected 1..256"),
])
def test_bad_values_name_the_key(cls, data, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)").replace("+", r"\+")):
        from_dict(cls, data, source="scene.toml")


def test_duplicate_senders_are_rejected():
    with pytest.raises(ConfigError, match=r"per_sender=\['rsu_0'\] is not allowed"):
        ChannelConfig(per_sender=(SenderLinkConfig("rsu_0"), SenderLinkConfig("rsu_0")))
