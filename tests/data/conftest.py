"""Shared fixtures of the log-layer tests: small synthetic logs, collected once per session."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from data_fixtures import EGO_ONLY_SOURCE, V2X_SOURCE, make_log


@pytest.fixture(scope="session")
def v2x_log(tmp_path_factory) -> Path:
    """12 episodes, 2 egos, V2X and MAP columns, 6 shards."""
    out = tmp_path_factory.mktemp("logs") / "v2x"
    make_log(out, V2X_SOURCE, 12)
    return out


@pytest.fixture(scope="session")
def ego_only_log(tmp_path_factory) -> Path:
    """4 episodes of one ego, no RSU: V2X columns null."""
    out = tmp_path_factory.mktemp("logs") / "ego"
    make_log(out, EGO_ONLY_SOURCE, 4, scenario="ego-only")
    return out


@pytest.fixture
def v2x_log_copy(v2x_log, tmp_path) -> Path:
    """A private copy of the V2X log that a test may damage."""
    out = tmp_path / "copy"
    shutil.copytree(v2x_log, out)
    return out
