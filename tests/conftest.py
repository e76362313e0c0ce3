"""Every test starts from the same random state, whatever ran before it.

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

GLOBAL_SEED = 0


@pytest.fixture(autouse=True)
def _seed_global_generators():
    random.seed(GLOBAL_SEED)
    np.random.seed(GLOBAL_SEED)
    torch = sys.modules.get("torch")  # seed torch only where a test module imported it (it costs ~1 s to import)
    if torch is not None:
        torch.manual_seed(GLOBAL_SEED)
    yield
