"""Walking paths of pedestrians and cyclists: sidewalks, corners and crosswalks.

A :class:`WalkPath` is a template polyline in the world frame: a lead-in along a
sidewalk, optionally a crossing from one kerb to the other, and a lead-out. The VRU
population (sim/vrus.py) picks templates with its seeded generator and trims their
ends, so that where people come from, where they go and when they cross all vary
with the seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import polyline_arclength, wrap_angle

LEAD_M = 40.0  # [m] length of the sidewalk lead-in and lead-out of each template


@dataclass(frozen=True)
class WalkPath:
    """One template path; arc lengths in metres from its first point."""

    points: np.ndarray  # (P, 2) [m] world frame
    crosswalk: int = -1  # id of the crosswalk it uses, -1 for a walk along the sidewalk
    s_kerb: float = float("nan")  # [m] where it waits at the kerb and the crossing starts
    s_far: float = float("nan")  # [m] where the crossing ends on the far kerb
    hidden_start: bool = False  # its lead-in comes from behind an occluder (it may step out)

    @property
    def arclength(self) -> np.ndarray:
        return polyline_arclength(self.points)

    @property
    def length(self) -> float:
        return float(self.arclength[-1])

    @property
    def crosses(self) -> bool:
        return self.crosswalk >= 0


def arc_points(center: np.ndarray, start: np.ndarray, end: np.ndarray, n: int) -> np.ndarray:
    """(n, 2) points from ``start`` to ``end`` on the shorter circular arc around ``center``."""
    a0 = np.arctan2(*(start - center)[::-1])
    a1 = np.arctan2(*(end - center)[::-1])
    da = wrap_angle(a1 - a0)
    r = float(np.hypot(*(start - center)))
    t = a0 + da * np.linspace(0.0, 1.0, n)
    return center + r * np.stack([np.cos(t), np.sin(t)], axis=-1)


def _path(parts: list[np.ndarray], **kw) -> WalkPath:
    pts = np.vstack(parts)
    keep = np.concatenate([[True], np.hypot(*np.diff(pts, axis=0).T) > 1e-6])  # drop repeated joints
    return WalkPath(points=pts[keep], **kw)


def _s_at(points: np.ndarray, target: np.ndarray) -> float:
    """Arc length of the path vertex equal to ``target``."""
    k = int(np.argmin(np.hypot(*(points - target).T)))
    return float(polyline_arclength(points)[k])


def intersection_walks(arm_out: np.ndarray, d_cross: float, offset: float, outer: float, lead: float = LEAD_M) -> list[WalkPath]:
    """Templates around a 4-way junction whose arm k points along ``arm_out[k]``.

    Crossings of arm k go from one kerb (``d_cross`` from the centre, ``offset`` to the
    side) to the other; the walk reaches the kerb along the arm or around the corner
    from the neighbouring arm (behind the corner building, if the scenario has one),
    and leaves the same two ways. Walks that do not cross go round one corner.
    """
    def left(u: np.ndarray) -> np.ndarray:
        return np.array([-u[1], u[0]])

    def around(corner: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return arc_points(corner, a, b, 7)

    paths: list[WalkPath] = []
    for k, u in enumerate(arm_out):
        n = left(u)
        for side in (1.0, -1.0):
            kerb, far = d_cross * u + side * offset * n, d_cross * u - side * offset * n
            # lead-ins to `kerb`, each with whether it comes round a corner
            u1 = side * n  # the neighbouring arm on this side
            c1 = outer * (u + u1)
            corner_in = [(outer + lead) * u1 + offset * u, outer * u1 + offset * u]
            corner_in = np.vstack([corner_in, around(c1, outer * u1 + offset * u, outer * u + offset * u1), kerb[None]])
            arm_in = np.array([(d_cross + lead) * u + side * offset * n, kerb])
            # lead-outs from `far`
            u2 = -side * n
            c2 = outer * (u + u2)
            arm_out_path = np.array([far, (d_cross + lead) * u - side * offset * n])
            corner_out = np.vstack([far[None], around(c2, outer * u + offset * u2, outer * u2 + offset * u),
                                    [(outer + lead) * u2 + offset * u]])
            for lead_in, hidden in ((arm_in, False), (corner_in, True)):
                for lead_out in (arm_out_path, corner_out):
                    pts = np.vstack([lead_in, lead_out])
                    p = _path([pts])
                    paths.append(WalkPath(p.points, crosswalk=k, s_kerb=_s_at(p.points, kerb),
                                          s_far=_s_at(p.points, far), hidden_start=hidden))
            if side > 0:  # one walk round each corner and back (each corner once per direction)
                walk = np.vstack([[(outer + lead) * u + offset * u1], around(c1, outer * u + offset * u1, outer * u1 + offset * u),
                                  [(outer + lead) * u1 + offset * u]])
                paths.append(_path([walk]))
                paths.append(_path([walk[::-1]]))
    return paths


def midblock_walks(kerb_y: float, walk_y: float, lead: float = LEAD_M) -> list[WalkPath]:
    """Templates for a mid-block crosswalk at x = 0 across a road along the x axis.

    People walk along the sidewalks at ``|y| = walk_y`` and cross between the kerbs at
    ``|y| = kerb_y``; parked vehicles line the kerb, so every approach is hidden.
    """
    paths = []
    for side in (1.0, -1.0):
        kerb, far = np.array([0.0, side * kerb_y]), np.array([0.0, -side * kerb_y])
        for x_in in (-lead, lead):
            for x_out in (-lead, lead):
                pts = np.array([[x_in, side * walk_y], [0.0, side * walk_y], kerb, far,
                                [0.0, -side * walk_y], [x_out, -side * walk_y]])
                paths.append(WalkPath(pts, crosswalk=0, s_kerb=_s_at(pts, kerb), s_far=_s_at(pts, far), hidden_start=True))
        for x0 in (-lead, lead):
            paths.append(WalkPath(np.array([[x0, side * walk_y], [-x0, side * walk_y]])))
    return paths
