"""Static occluders: buildings, parked trucks, walls, as convex polygons with heights.

They block sight lines (the sensors read them from the world's ``occluders``) and are
solid: a vehicle whose box touches one has crashed into it (sim/collisions.py). A
configured occluder is an oriented box or explicit vertices, optionally mirrored
(``mirror = "corners"`` places one on each corner of a symmetric junction) and
optionally shifted along its heading by a seeded draw at each reset (parked vehicles
are not always in the same spot).
"""

from __future__ import annotations

import numpy as np

from coopdrive.config import ConfigError
from coopdrive.sim.config import OccluderConfig
from coopdrive.geometry import box_corners, points_in_convex
from coopdrive.sim.truth import Occluder

MIRRORS = {
    "none": ((1.0, 1.0),),
    "x": ((1.0, 1.0), (-1.0, 1.0)),  # mirrored across the north-south axis (x -> -x)
    "y": ((1.0, 1.0), (1.0, -1.0)),
    "xy": ((1.0, 1.0), (-1.0, -1.0)),
    "corners": ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)),
}


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    return poly if area > 0 else poly[::-1].copy()


def _is_convex(poly: np.ndarray) -> bool:
    e = np.roll(poly, -1, axis=0) - poly
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    return bool((cross >= -1e-9).all())


def base_polygon(cfg: OccluderConfig, index: int) -> np.ndarray:
    """(V, 2) counter-clockwise vertices [m] of configured occluder ``index``."""
    if cfg.polygon:
        poly = _ccw(np.array(cfg.polygon, dtype=np.float64))
    else:
        poly = box_corners(np.array(cfg.center), np.deg2rad(cfg.heading_deg), cfg.size[0], cfg.size[1])[0]
    if not _is_convex(poly):
        raise ConfigError(f"occluders.{index}: polygon {poly.tolist()} is not convex; split it into convex parts")
    return poly


def place_occluders(configs: tuple[OccluderConfig, ...], rng: np.random.Generator | None) -> tuple[Occluder, ...]:
    """The episode's occluders: mirrored copies, each jittered along its own heading."""
    out = []
    for i, cfg in enumerate(configs):
        poly = base_polygon(cfg, i)
        along = np.array([np.cos(np.deg2rad(cfg.heading_deg)), np.sin(np.deg2rad(cfg.heading_deg))])
        for sx, sy in MIRRORS[cfg.mirror]:
            p = _ccw(poly * np.array([sx, sy]))
            if cfg.jitter_m > 0 and rng is not None:
                p = p + float(rng.uniform(-cfg.jitter_m, cfg.jitter_m)) * along * np.array([sx, sy])
            out.append(Occluder(polygon=p, height=float(cfg.height_m), kind=cfg.kind))
    return tuple(out)


def densify(points: np.ndarray, spacing: float = 0.5) -> np.ndarray:
    """Points every ``spacing`` metres along a polyline (P, 2)."""
    parts = [np.linspace(a, b, max(2, int(np.hypot(*(b - a)) / spacing) + 1)) for a, b in zip(points[:-1], points[1:])]
    return np.concatenate(parts) if parts else points


def path_blocked(points: np.ndarray, occluders: tuple[Occluder, ...]) -> bool:
    """Whether a polyline runs through any occluder (such walking paths are dropped)."""
    dense = densify(points)
    return any(points_in_convex(dense, o.polygon).any() for o in occluders)


def check_off_lanes(occluders: tuple[Occluder, ...], lanes: list[tuple[object, np.ndarray]]) -> None:
    """Occluders must stand off the lanes: one on a lane centreline (``lanes`` = (key,
    centreline) pairs) is a configuration error naming it."""
    lines = [(key, densify(line)) for key, line in lanes]
    for k, o in enumerate(occluders):
        for key, dense in lines:
            if points_in_convex(dense, o.polygon).any():
                raise ConfigError(f"occluders: occluder {k} ({o.kind}) stands on lane {key}; move it off the road")
