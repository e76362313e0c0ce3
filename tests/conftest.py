"""Every test starts from the same random state, whatever ran before it, and property
tests (hypothesis) draw the same examples on every run.

Tests should draw from their own seeded generators; this fixture is the safety net for
library code and tests that touch a global generator (``torch.randn`` without a
``generator``, ``np.random.rand``, ``random.random``). Seeding per test makes a test's
draws independent of the order tests run in (pytest-randomly shuffles it) and of which
other tests a worker ran (pytest-xdist).
"""

from __future__ import annotations

import random
import sys

import numpy as np
import pytest
from hypothesis import settings

GLOBAL_SEED = 0

# hypothesis draws its examples at random by default, so a property test could pass here
# and fail in CI on an example never seen before; derandomized, each test's examples
# follow from the test itself, the same on every run and machine
settings.register_profile("deterministic", derandomize=True)
settings.load_profile("deterministic")


@pytest.fixture(autouse=True)
def _seed_global_generators():
    random.seed(GLOBAL_SEED)
    np.random.seed(GLOBAL_SEED)
    torch = sys.modules.get("torch")  # seed torch only where a test module imported it (it costs ~1 s to import)
    if torch is not None:
        torch.manual_seed(GLOBAL_SEED)
    yield
