"""The conventions have one home; the copies that must stay apart agree with it."""

from __future__ import annotations

import numpy as np

from coopdrive import conventions as C
from coopdrive.data import schema as S
from coopdrive.sim.config import WorldConfig
from coopdrive.v2x.config import TokenConfig
from coopdrive.v2x.tokens import TOKEN_DIM
from coopdrive.environment.ego_status import EGO_STATUS_DIM
from omniv2x.config import EGO_STATUS_DIM as PLANNER_EGO_STATUS_DIM
from omniv2x.config import V2X_TOKEN_DIM, PlannerConfig


def test_clock_and_plan():
    assert C.FRAME_DT_S * C.FRAMES_PER_STEP == C.STEP_DT_S == 0.5
    assert C.PLAN_STEPS * C.PLAN_DT_S == 3.0  # the plan covers 3 s
    assert C.ROUTE_AHEAD_POINTS * C.ROUTE_SPACING_M == 100.0  # the route ahead covers 100 m


def test_omniv2x_keeps_its_own_copies_and_they_agree():
    """omniv2x never imports coopdrive (it must train on any data yielding its tensors),
    so it states its defaults itself: they must be the gym's."""
    cfg = PlannerConfig()
    assert cfg.horizon == C.PLAN_STEPS
    assert V2X_TOKEN_DIM == TOKEN_DIM
    assert PLANNER_EGO_STATUS_DIM == EGO_STATUS_DIM
    assert cfg.max_objects == TokenConfig().max_tokens
    assert cfg.max_lanes == C.MAP_LANES


def test_the_log_schema_uses_the_conventions():
    shapes = S.shapes()
    assert shapes["target_disp"] == [C.PLAN_STEPS, 2] and shapes["route"] == [C.ROUTE_AHEAD_POINTS, 2]
    assert shapes["map_lanes"] == [C.MAP_LANES, C.MAP_POINTS, 2]


def test_the_default_geo_origin_is_the_world_configs():
    cfg = WorldConfig()
    assert cfg.geo_origin_deg == C.DEFAULT_GEO_ORIGIN_DEG and cfg.geo_origin_alt_m == C.DEFAULT_GEO_ORIGIN_ALT_M
    assert np.isclose(C.DEFAULT_GEO_ORIGIN_DEG[0], 42.30059) and np.isclose(C.DEFAULT_GEO_ORIGIN_DEG[1], -83.69826)


def test_standing_is_not_navsims_stopped():
    from coopdrive.metrics.rewards import NAVSIM_STOPPED_MPS

    assert NAVSIM_STOPPED_MPS < C.STANDING_MPS  # two thresholds, two names
