"""The world simulator on highway-env: roads, IDM/MOBIL traffic, occluders, pedestrians
and cyclists, and plan-following egos, stepped on the project's own 10 Hz loop.

Entry point: :class:`coopdrive.sim.world.World`, built from a
:class:`coopdrive.scenario.ScenarioConfig`. Its outputs are world-frame ground truth
(:class:`coopdrive.sim.truth.Snapshot`), per-ego routes and navigation commands, the
lane geometry for MAP messages and the camera's ground map.

The names below are imported on first use, so that ``coopdrive.sim.truth`` (the
contract every sensor reads) stays light and does not pull in highway-env.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "World": "coopdrive.sim.world", "RouteFollower": "coopdrive.sim.autopilot", "EgoStatus": "coopdrive.sim.ego",
    "LaneMap": "coopdrive.sim.lanemap", "MapLane": "coopdrive.sim.lanemap", "Overlays": "coopdrive.sim.render",
    "NavCommand": "coopdrive.sim.routes", "Route": "coopdrive.sim.routes", "PlanFollower": "coopdrive.sim.pursuit",
    "ObjectClass": "coopdrive.sim.truth", "Occluder": "coopdrive.sim.truth", "Snapshot": "coopdrive.sim.truth",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'coopdrive.sim' has no attribute {name!r}")
