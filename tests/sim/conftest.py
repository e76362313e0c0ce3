"""Fixtures for the simulator tests (helpers that build scenarios live in sim_helpers.py)."""

from __future__ import annotations

import pytest

from coopdrive.scenario import ScenarioConfig, load_scenario


@pytest.fixture(scope="session")
def occluded() -> ScenarioConfig:
    return load_scenario("intersection-occluded")
