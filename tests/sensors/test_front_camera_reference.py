"""The front camera's vectorised painting against what it replaced: the column/prism
depths equal the dense ray_hits answers, and frames of seeded scenes equal, bit for bit,
those the per-depth-rank painter drew (digests recorded with it)."""

import hashlib

import numpy as np
import pytest

from coopdrive.geometry import ray_hits, rotate
from coopdrive.sensors.camera import FrontCamera
from coopdrive.sensors.config import CameraConfig
from coopdrive.sim.truth import GroundMap, ObjectClass, Occluder, Snapshot


def _scene(seed: int):
    """A seeded street: road users of every class around a crossing, 3 occluders, a map."""
    rng = np.random.default_rng(seed)
    n = 25
    classes = rng.choice([0, 1, 2, 3], n, p=[0.6, 0.2, 0.15, 0.05]).astype(np.int8)
    size = np.where((classes == ObjectClass.VEHICLE)[:, None], [4.5, 1.9, 1.5], [0.7, 0.7, 1.7])
    size[rng.random(n) < 0.2] = [12.0, 2.5, 3.4]
    snap = Snapshot(0.0, np.arange(n, dtype=np.int64), classes, rng.uniform(-45.0, 45.0, (n, 2)),
                    rng.uniform(-np.pi, np.pi, n), np.zeros((n, 2)), size[:, 0].copy(), size[:, 1].copy(),
                    size[:, 2].copy(), (0,))
    box = lambda x0, y0, x1, y1: np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
    occluders = [Occluder(box(-30, -30, -10, -10), 12.0, "building"), Occluder(box(10, 10, 25, 40)[::-1], 2.0, "wall"),
                 Occluder(np.array([[-40.0, 15.0], [-20.0, 15.0], [-25.0, 25.0], [-35.0, 22.0], [-42.0, 18.0]]), 5.0,
                          "parked_truck")]
    road = (box(-60, -5, 60, 5), box(-5, -60, 5, 60))
    lines = (np.array([[-60.0, 0.0], [60.0, 0.0]]), np.array([[0.0, -60.0], [0.0, 60.0]]))
    ground = GroundMap(road_polygons=road, lane_lines=lines, lane_line_dashed=(True, False),
                       crosswalks=(box(6, -5, 9, 5),))
    return snap, occluders, ground


def _dense_hits(camera, start, sizes, origin, heading):
    """(W, P) entry depth, exit depth and entry edge from every column against every edge,
    as the camera computed them before testing only the columns that can see a prism."""
    first = np.cumsum(sizes) - sizes
    nxt = np.arange(1, len(start) + 1)
    nxt[first + sizes - 1] = first
    s = ray_hits(origin, rotate(camera.col_dirs, heading), start, start[nxt])
    z_in = np.minimum.reduceat(s, first, axis=1)
    z_out = np.maximum.reduceat(np.where(np.isfinite(s), s, -np.inf), first, axis=1)
    entry = np.where(s == z_in[:, np.repeat(np.arange(len(sizes)), sizes)], np.arange(len(start))[None, :], -1)
    return z_in, z_out, np.maximum.reduceat(entry, first, axis=1), first, start[nxt]


@pytest.mark.parametrize("seed", range(5))
def test_column_hits_equal_every_column_against_every_edge(seed):
    snap, occluders, _ = _scene(seed)
    camera = FrontCamera(CameraConfig(max_depth_m=80.0), None, occluders)
    rng = np.random.default_rng(100 + seed)
    hits = 0
    for _ in range(6):  # poses inside the street, some next to (or inside) a box
        origin = snap.position[rng.integers(len(snap))] + rng.normal(scale=3.0, size=2)
        heading = float(rng.uniform(-np.pi, np.pi))
        start, sizes, *_ = camera._prisms(snap, -1, origin, heading)
        if len(sizes) == 0:
            continue
        z_in, z_out, entry, first, end = _dense_hits(camera, start, sizes, origin, heading)
        col, prism, enter, leave, through = camera._column_hits(start, end, sizes, first, origin, heading)
        tested = np.zeros(z_in.shape, dtype=bool)
        tested[col, prism] = True
        assert np.isinf(z_in[~tested]).all()  # the pairs left out all miss
        np.testing.assert_array_equal(enter, z_in[col, prism])
        np.testing.assert_array_equal(leave, z_out[col, prism])
        entered = np.isfinite(enter)
        np.testing.assert_array_equal(through[entered], entry[col, prism][entered])
        hits += int(entered.sum())
    assert hits > 100


# sha256 of image + instance bytes for _scene(seed) seen from road user 0, 3 and 7; drawn
# by the per-depth-rank painter on a float frame rounded at the end (before vectorising)
FRAME_DIGESTS = {0: ["2090394331ee6553", "acddff0a51593784", "4f6742c6f1ca5fe7"],
                 1: ["7fdb841e428a00a3", "c76916ea2bbf1ec8", "427175f55b54e3c0"],
                 2: ["a978a9ac4cddb471", "10ea45dacf066dc8", "95a485a73fe77f7a"]}


def _digest(frame) -> str:
    return hashlib.sha256(frame.image.tobytes() + frame.instance.tobytes()).hexdigest()[:16]


@pytest.mark.parametrize("seed", range(3))
def test_frames_equal_those_of_the_per_rank_painter(seed):
    snap, occluders, ground = _scene(seed)
    camera = FrontCamera(CameraConfig(), ground, occluders)
    frames = [camera.render(snap, row) for row in (0, 3, 7)]
    assert [_digest(f) for f in frames] == FRAME_DIGESTS[seed]
    assert sum(int(f.pixel_count.sum()) for f in frames) > 500  # the scenes show road users
