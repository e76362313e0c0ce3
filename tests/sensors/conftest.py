"""Constructed scenes for the sensor tests: Snapshots built by hand, no simulator."""

import numpy as np
import pytest

from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot

CAR = (4.5, 1.9, 1.5)  # length, width, height [m]


def build_snapshot(rows, time_s=0.0, ego_rows=(0,)):
    """rows: (x, y, heading, cls, (l, w, h), (vx, vy)) tuples; ids are 10, 11, ..."""
    n = len(rows)
    size = np.array([r[4] for r in rows], dtype=np.float64).reshape(n, 3)
    return Snapshot(
        time_s=time_s, ids=np.arange(10, 10 + n, dtype=np.int64),
        classes=np.array([r[3] for r in rows], dtype=np.int8),
        position=np.array([r[:2] for r in rows], dtype=np.float64).reshape(n, 2),
        heading=np.array([r[2] for r in rows], dtype=np.float64),
        velocity=np.array([r[5] for r in rows], dtype=np.float64).reshape(n, 2),
        length=size[:, 0], width=size[:, 1], height=size[:, 2], ego_rows=ego_rows,
    )


def car(x, y, heading=0.0, velocity=(0.0, 0.0), size=CAR):
    return (x, y, heading, ObjectClass.VEHICLE, size, velocity)


def building(x0, y0, x1, y1, height=20.0, kind="building"):
    poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    return Occluder(poly, height, kind)


@pytest.fixture
def scene():
    """Helpers: scene.snapshot(rows), scene.car(...), scene.building(...)."""

    class Scene:
        snapshot = staticmethod(build_snapshot)
        car = staticmethod(car)
        building = staticmethod(building)

    return Scene
