"""Sweep cells: each condition becomes scenario overrides that load and do what they say."""

from __future__ import annotations

import pytest

from coopdrive.scenario import load_scenario
from coopdrive.sensors.config import GnssConfig
from coopdrive.sweep.cells import AXES, budget_cells, budget_overrides, parse_axes, robustness_cells, toml_value


def test_per_rsu_and_shared_budgets_reach_the_rsu_links_only():
    sc = load_scenario("multi-cav-intersection")
    each = load_scenario("multi-cav-intersection", budget_overrides(sc, 300.0, "per-rsu"))
    shared = load_scenario("multi-cav-intersection", budget_overrides(sc, 300.0, "shared"))
    for name in ("rsu_0", "rsu_1"):
        assert each.channel.link_for(name).budget_bytes_per_s == 300.0
        assert shared.channel.link_for(name).budget_bytes_per_s == 150.0
        # every other setting of the link is the scenario's default link
        assert each.channel.link_for(name).latency_s == sc.channel.default.latency_s
    assert each.channel.link_for("ego_0") == sc.channel.default  # the BSMs keep their link


def test_budget_cells_run_the_silent_policy_once():
    cells = budget_cells(["intersection-occluded"], "idm-v2x", ["rsu-none", "rsu-risk"], [150.0, 600.0])
    assert [(c.rsu, c.value) for c in cells] == [("rsu-none", 0.0), ("rsu-risk", 150.0), ("rsu-risk", 600.0)]
    assert cells[0].overrides == ()
    assert len({c.key for c in cells}) == 3 and all("/" not in c.key for c in cells)


def test_robustness_axes_change_what_they_name():
    sc = load_scenario("intersection-occluded")
    cfg = lambda axis, v: load_scenario("intersection-occluded", AXES[axis].overrides(sc, v))  # noqa: E731
    assert cfg("gnss_level", 3).gnss.position_sigma_m == GnssConfig.paper_level(3).position_sigma_m
    assert cfg("latency_s", 0.2).channel.default.latency_s == 0.2
    lossy = cfg("loss", 0.3).channel.default
    assert lossy.loss == "independent" and lossy.mean_loss == 0.3
    bursty = cfg("burst_loss", 0.3).channel.default
    assert bursty.loss == "gilbert_elliott" and bursty.mean_loss == pytest.approx(0.3, abs=1e-12)
    assert bursty.gilbert_elliott.p_bad_to_good == sc.channel.default.gilbert_elliott.p_bad_to_good  # same bursts
    assert cfg("dropout", 0.3).rsus[0].detect_prob_max == pytest.approx(0.7 * sc.rsus[0].detect_prob_max)
    err = cfg("detection_error_m", 0.5).rsus[0]
    assert (err.position_sigma_long_m, err.position_sigma_lat_m) == (0.5, 0.5)
    cells = robustness_cells(["intersection-occluded"], "idm-v2x", ["rsu-risk"], {"loss": (0.0, 0.5)})
    assert [c.value for c in cells] == [0.0, 0.5] and cells[0].key != cells[1].key


def test_axes_parse_with_and_without_levels():
    assert parse_axes("latency_s=0:0.25,loss") == {"latency_s": (0.0, 0.25), "loss": AXES["loss"].levels}
    assert set(parse_axes("all")) == set(AXES)


@pytest.mark.parametrize("text, message", [
    ("speed", "unknown robustness axis 'speed'"),
    ("loss=a:b", "levels 'a:b' must be numbers"),
    (",", "no robustness axis"),
])
def test_bad_axes_are_named(text, message):
    with pytest.raises(ValueError, match=message):
        parse_axes(text)


def test_bad_levels_and_budgets_are_named():
    sc = load_scenario("intersection-occluded")
    with pytest.raises(ValueError, match="burst loss 0.9"):
        AXES["burst_loss"].overrides(sc, 0.9)
    with pytest.raises(ValueError, match="gnss level 1.5"):
        AXES["gnss_level"].overrides(sc, 1.5)
    with pytest.raises(ValueError, match="budget -1"):
        budget_overrides(sc, -1.0)
    with pytest.raises(ValueError, match="budget scope 'all'"):
        budget_overrides(sc, 100.0, "all")


def test_toml_values_read_back():
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib

    value = {"a": [1, 2.5, float("inf")], "b": {"c": "x\"y", "d": True}}
    assert tomllib.loads(f"v = {toml_value(value)}")["v"] == value
