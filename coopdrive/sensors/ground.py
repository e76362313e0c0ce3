"""The ground the camera sees: the top-down label texture of the world's painted ground.

:class:`~coopdrive.sim.truth.GroundMap` is what the simulator hands the camera: road
surface polygons, lane-line polylines and crosswalk polygons in the world frame (x east,
y north, m). :class:`GroundTexture` rasterises it once per scenario into a north-up grid of labels
(off-road, road, lane marking, crosswalk stripe) with Pillow's polygon and line fills;
each camera frame then only looks labels up at the ground points of its pixels.
"""

from __future__ import annotations

import enum

import numpy as np
from PIL import Image, ImageDraw

from coopdrive.sim.truth import GroundMap

TEXTURE_MARGIN_M = 2.0  # texture beyond the map's extent [m]: room for line widths; lookups
# farther out clip onto the off-road border
MAX_TEXTURE_CELLS = 16_000_000  # above this the cell size grows (memory: 1 byte per cell)
DASH_SAMPLE_M = 0.25  # polylines are resampled at this spacing to cut dashes [m]


class GroundLabel(enum.IntEnum):
    OFF_ROAD = 0
    ROAD = 1
    LANE_MARKING = 2
    CROSSWALK = 3


def _dashes(line: np.ndarray, on: float, off: float) -> list[np.ndarray]:
    """The painted pieces of a dashed polyline, each a (P, 2) polyline."""
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return []
    t = np.arange(0.0, s[-1] + DASH_SAMPLE_M, DASH_SAMPLE_M).clip(max=s[-1])
    pts = np.stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])], axis=1)
    painted = (t % (on + off)) < on
    pieces, start = [], None
    for i, p in enumerate(painted):
        if p and start is None:
            start = i
        if (not p or i == len(t) - 1) and start is not None:
            end = i + 1 if p else i
            if end - start >= 2:
                pieces.append(pts[start:end])
            start = None
    return pieces


class GroundTexture:
    """A north-up label grid of a :class:`GroundMap`; ``labels[row, col]`` is a GroundLabel."""

    def __init__(self, ground: GroundMap | None, resolution_m: float):
        bounds = ground.bounds() if ground is not None else None
        if bounds is None:  # nothing painted: a 1-cell world of off-road ground
            self.x0, self.y1, self.res = 0.0, 0.0, 1.0
            self.labels = np.zeros((1, 1), dtype=np.uint8)
            return
        x0, y0, x1, y1 = bounds
        x0, y0, x1, y1 = x0 - TEXTURE_MARGIN_M, y0 - TEXTURE_MARGIN_M, x1 + TEXTURE_MARGIN_M, y1 + TEXTURE_MARGIN_M
        cells = (x1 - x0) * (y1 - y0) / resolution_m ** 2
        res = resolution_m * max(1.0, float(np.sqrt(cells / MAX_TEXTURE_CELLS)))  # a huge map: coarser cells
        self.x0, self.y1, self.res = x0, y1, res
        width, height = int(np.ceil((x1 - x0) / res)), int(np.ceil((y1 - y0) / res))
        img = Image.new("L", (width, height), int(GroundLabel.OFF_ROAD))
        draw = ImageDraw.Draw(img)
        for poly in ground.road_polygons:
            draw.polygon(self._pixel_xy(poly), fill=int(GroundLabel.ROAD))
        labels = np.array(img, dtype=np.uint8)
        for poly in ground.crosswalks:
            self._paint_crosswalk(labels, np.asarray(poly, dtype=np.float64), ground.crosswalk_stripe_m)
        img = Image.fromarray(labels)
        draw = ImageDraw.Draw(img)
        line_px = max(1, int(round(ground.lane_line_width_m / res)))
        dashed = ground.lane_line_dashed or (False,) * len(ground.lane_lines)
        for line, is_dashed in zip(ground.lane_lines, dashed):
            line = np.asarray(line, dtype=np.float64)
            pieces = _dashes(line, ground.dash_length_m, ground.dash_gap_m) if is_dashed else [line]
            for piece in pieces:
                draw.line(self._pixel_xy(piece), fill=int(GroundLabel.LANE_MARKING), width=line_px, joint="curve")
        labels = np.array(img, dtype=np.uint8)  # (rows, cols), row 0 = north edge
        labels[[0, -1], :] = labels[:, [0, -1]] = int(GroundLabel.OFF_ROAD)  # lookup() clips onto this border
        self.labels = labels

    def _pixel_xy(self, pts: np.ndarray) -> list[tuple[float, float]]:
        """World points -> Pillow's (column, row) pixel coordinates (pixel centres at +0.5)."""
        p = np.asarray(pts, dtype=np.float64)
        return [(float(x), float(y)) for x, y in
                zip((p[:, 0] - self.x0) / self.res - 0.5, (self.y1 - p[:, 1]) / self.res - 0.5)]

    def _paint_crosswalk(self, labels: np.ndarray, poly: np.ndarray, stripe_m: float) -> None:
        """Zebra stripes inside ``poly``, alternating along its longest edge."""
        mask_img = Image.new("L", (labels.shape[1], labels.shape[0]), 0)
        ImageDraw.Draw(mask_img).polygon(self._pixel_xy(poly), fill=1)
        rows, cols = np.nonzero(np.array(mask_img, dtype=bool))
        if rows.size == 0:
            return
        edges = np.roll(poly, -1, axis=0) - poly
        axis = edges[np.argmax(np.linalg.norm(edges, axis=1))]
        axis = axis / np.linalg.norm(axis)
        x = self.x0 + (cols + 0.5) * self.res
        y = self.y1 - (rows + 0.5) * self.res
        along = (x - poly[0, 0]) * axis[0] + (y - poly[0, 1]) * axis[1]
        white = np.floor(along / stripe_m).astype(np.int64) % 2 == 0
        labels[rows[white], cols[white]] = int(GroundLabel.CROSSWALK)

    def lookup(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Labels at world points (any shape); off-road outside the texture."""
        return np.take(self.labels, self.cells(x, y))

    def cells(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Flat indices into ``labels`` of the cells holding world points (any shape)."""
        h, w = self.labels.shape
        # the texture's outermost cells are off-road (the margin), so clipping = off-road
        # outside; maximum/minimum clip as np.clip does, with less call overhead
        col = np.minimum(np.maximum((x - self.x0) * (1.0 / self.res), 0), w - 1).astype(np.intp)
        row = np.minimum(np.maximum((self.y1 - y) * (1.0 / self.res), 0), h - 1).astype(np.intp)
        row *= w
        row += col
        return row
