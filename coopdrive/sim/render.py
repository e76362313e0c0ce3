"""Debug top-down render of the world (north up), drawn with Pillow.

Shows the ground (lanes, painted lines, crosswalks, sidewalks), occluders (darker =
taller), every road user (egos red, cars blue, trucks orange, pedestrians magenta,
cyclists yellow), each RSU with its field of view, and whatever the caller passes in
:class:`Overlays`: which road users each agent sees, RSU tracks, V2X messages on the
air, the egos' current plans. The renderer draws what it is given; it computes no
visibility itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from PIL import Image, ImageDraw

from coopdrive.sim.truth import ObjectClass

GRASS = (96, 112, 74)
SIDEWALK = (170, 168, 160)
ROAD = (72, 72, 76)
LINE = (225, 225, 215)
CROSSWALK = (236, 236, 232)
EGO = (220, 40, 40)
CAR = (50, 90, 190)
TRUCK = (225, 140, 40)
PEDESTRIAN = (230, 60, 170)
CYCLIST = (240, 210, 40)
OTHER = (160, 100, 60)
TRACK = (0, 230, 230)
SEEN = (60, 240, 90)
MESSAGE = (255, 255, 255)
PLAN = (255, 120, 120)
FOV = (255, 230, 80, 60)  # RGBA: translucent
OCCLUDER = {"building": (150, 138, 124), "parked_truck": (205, 205, 210), "parked_car": (180, 180, 190),
            "wall": (125, 120, 115), "hedge": (60, 110, 60)}
TRUCK_MIN_LENGTH_M = 6.0  # [m] vehicles at least this long are drawn as trucks


@dataclass
class Overlays:
    """Things the caller wants drawn on top of the world; all world frame."""

    rsu_fov: list[tuple[np.ndarray, float, float, float]] | None = None  # (position [m], facing [rad], fov [rad], range [m]); None = from the scenario
    seen: dict[str, np.ndarray] = field(default_factory=dict)  # agent -> ids of road users it sees
    tracks: list[np.ndarray] = field(default_factory=list)  # per RSU: (T, 4, 2) track box corners [m]
    messages: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (sender xy, receiver xy) [m]
    plans: dict[int, np.ndarray] = field(default_factory=dict)  # ego index -> (6, 2) world waypoints [m]


class _View:
    """World metres -> image pixels, north up."""

    def __init__(self, center: np.ndarray, view_m: float, size_px: int):
        self.c, self.scale, self.half = np.asarray(center, dtype=np.float64), size_px / view_m, size_px / 2

    def __call__(self, pts: np.ndarray) -> list[tuple[float, float]]:
        p = (np.asarray(pts, dtype=np.float64).reshape(-1, 2) - self.c) * self.scale
        return [(float(x + self.half), float(self.half - y)) for x, y in p]


def _default_view(world) -> tuple[np.ndarray, float]:
    name = world.layout.name
    if name in ("intersection", "roundabout"):
        return np.zeros(2), 120.0
    if name == "midblock":
        return np.zeros(2), 100.0
    ego = world.egos[0].world_xy if world.egos else np.zeros(2)
    return ego + np.array([40.0, 0.0]), 160.0


def render_world(world, overlays: Overlays | None = None, size_px: int = 600, view_m: float | None = None,
                 center: tuple[float, float] | None = None) -> np.ndarray:
    """(size_px, size_px, 3) uint8 RGB image of the world now."""
    ov = overlays or Overlays()
    c0, v0 = _default_view(world)
    view = _View(np.asarray(center) if center is not None else c0, view_m or v0, size_px)
    img = Image.new("RGB", (size_px, size_px), GRASS)
    draw = ImageDraw.Draw(img)
    for poly in world.layout.sidewalks:
        draw.polygon(view(poly), fill=SIDEWALK)
    g = world.ground_map
    for poly in g.road_polygons:
        draw.polygon(view(poly), fill=ROAD)
    for poly in g.crosswalks:
        draw.polygon(view(poly), fill=CROSSWALK)
    for line in g.lane_lines:
        draw.line(view(line), fill=LINE, width=1)
    for o in world.occluders:
        base = np.array(OCCLUDER.get(o.kind, (140, 140, 140)), dtype=np.float64)
        shade = tuple(int(v) for v in base * float(np.clip(1.1 - o.height / 60.0, 0.6, 1.0)))
        draw.polygon(view(o.polygon), fill=shade, outline=(40, 40, 40))
    _draw_fovs(img, world, ov, view)
    draw = ImageDraw.Draw(img)
    snap = world.snapshot()
    corners = snap.corners()
    ego_rows = set(snap.ego_rows)
    for r in range(len(snap)):
        cls = int(snap.classes[r])
        if r in ego_rows:
            color = EGO
        elif cls == ObjectClass.VEHICLE:
            color = TRUCK if snap.length[r] >= TRUCK_MIN_LENGTH_M else CAR
        else:
            color = {ObjectClass.PEDESTRIAN: PEDESTRIAN, ObjectClass.CYCLIST: CYCLIST}.get(cls, OTHER)
        pts = view(corners[r])
        draw.polygon(pts, fill=color)
        draw.line([pts[0], pts[3]], fill=(255, 255, 255), width=1)  # the front edge
    seen_ids = set(int(i) for ids in ov.seen.values() for i in np.asarray(ids).reshape(-1))
    for r in np.flatnonzero(np.isin(snap.ids, list(seen_ids))):
        pts = view(corners[r])
        draw.line(pts + pts[:1], fill=SEEN, width=2)
    for boxes in ov.tracks:
        for box in np.asarray(boxes).reshape(-1, 4, 2):
            pts = view(box)
            draw.line(pts + pts[:1], fill=TRACK, width=1)
    for a, b in ov.messages:
        draw.line(view(np.array([a, b])), fill=MESSAGE, width=1)
    for i, wp in ov.plans.items():
        start = snap.position[snap.ego_rows[i]][None]
        draw.line(view(np.vstack([start, wp])), fill=PLAN, width=2)
    for fov in _fovs(world, ov):
        x, y = view(fov[0])[0]
        draw.ellipse([x - 3, y - 3, x + 3, y + 3], fill=(255, 230, 80), outline=(0, 0, 0))
    return np.asarray(img, dtype=np.uint8)


def _fovs(world, ov: Overlays) -> list[tuple[np.ndarray, float, float, float]]:
    if ov.rsu_fov is not None:
        return ov.rsu_fov
    return [(np.asarray(r.position_m, dtype=np.float64), float(np.deg2rad(r.facing_deg)),
             float(np.deg2rad(r.fov_deg)), float(r.range_m)) for r in world.scenario.rsus]


def _draw_fovs(img: Image.Image, world, ov: Overlays, view: _View) -> None:
    fovs = _fovs(world, ov)
    if not fovs:
        return
    layer = Image.new("RGBA", img.size, (0, 0, 0, 0))
    d = ImageDraw.Draw(layer)
    for pos, facing, fov, rng in fovs:
        half = min(fov, 2 * np.pi) / 2
        a = facing + np.linspace(-half, half, 48)
        arc = pos + rng * np.stack([np.cos(a), np.sin(a)], axis=-1)
        pts = arc if fov >= 2 * np.pi - 1e-9 else np.vstack([pos[None], arc])
        d.polygon(view(pts), fill=FOV)
    img.paste(Image.alpha_composite(img.convert("RGBA"), layer).convert("RGB"))
