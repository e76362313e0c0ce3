"""Shared fixtures of the V2X tests: the interop vectors copied from US DOT V2X-Hub."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="session")
def sdsm_vectors() -> list[bytes]:
    return [bytes.fromhex(line) for line in (DATA / "sdsm-v2xhub.hex").read_text().split()]


@pytest.fixture(scope="session")
def sdsm_expected() -> list[dict]:
    return json.loads((DATA / "sdsm-v2xhub-expected.json").read_text())


@pytest.fixture(scope="session")
def map_vector() -> bytes:
    return bytes.fromhex((DATA / "map-v2xhub.hex").read_text().strip())
