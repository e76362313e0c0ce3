"""The ego's front camera: a deterministic pinhole renderer with exact occlusion.

The optical axis is horizontal, so every pixel column is a vertical plane through the
camera. One frame is:

1. ground: each pixel below the horizon (``ground_supersample``^2 samples) meets the
   ground at a fixed point of the camera frame, precomputed once; per frame those points
   go to the world and look up the :class:`GroundTexture` (road, lane lines, crosswalks);
2. boxes: road users and static occluders are upright prisms. One ground-plane ray per
   column meets their walls (``geometry.ray_hits``); a prism entered at forward depth
   ``z_in`` and left at ``z_out`` covers, in that column, the pixels whose ray hits its
   near wall (from the ground up to its height) or, when lower than the camera, its top
   (out to ``z_out``). Footprints do not overlap, so along a column the prism entered
   first is in front: a per-pixel argmin over ``z_in`` is an exact depth test, and
   nothing behind a building or a truck reaches the image;
3. shading: walls by a fixed sun direction, vehicle rears tinted (tail lights), tops
   brighter, everything hazed with depth.

:meth:`FrontCamera.render` returns the image and, per road user, its pixel count and a
visibility flag ("hidden from the ego's camera" = not visible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import polygon_area, ray_hits, rotate, unit, world_to_frame
from coopdrive.sensors.config import CameraConfig
from coopdrive.sensors.ground import GroundLabel, GroundTexture
from coopdrive.sim.truth import GroundMap, ObjectClass, Occluder, Snapshot

__all__ = ["CameraFrame", "FrontCamera", "GroundTexture"]

# Colours (RGB 0..255) of the rendered world.
GROUND_RGB = {GroundLabel.OFF_ROAD: (96, 112, 74), GroundLabel.ROAD: (72, 72, 76),
              GroundLabel.LANE_MARKING: (228, 228, 222), GroundLabel.CROSSWALK: (236, 236, 232)}
SKY_TOP_RGB, SKY_HORIZON_RGB = np.array([110.0, 150.0, 205.0]), np.array([190.0, 205.0, 220.0])
HAZE_RGB = SKY_HORIZON_RGB  # far things fade into the horizon colour
CAR_RGB = np.array([[40, 70, 150], [170, 30, 30], [200, 200, 205], [30, 30, 34],
                    [120, 125, 130], [30, 110, 70]], dtype=np.float64)  # picked by id, stable per car
TRUCK_RGB = (215, 140, 40)
PEDESTRIAN_RGB = (230, 60, 170)
CYCLIST_RGB = (240, 210, 40)
OTHER_RGB = (160, 100, 60)
OCCLUDER_RGB = {"building": (150, 138, 124), "parked_truck": (225, 225, 228), "wall": (125, 120, 115)}
OCCLUDER_DEFAULT_RGB = (140, 140, 140)
TAIL_TINT = np.array([1.35, 0.45, 0.45])  # multiplies a vehicle's rear wall colour [-]
TOP_BRIGHTEN = 1.15  # multiplies the colour of a prism's top [-]
SUN_DIR = unit(np.deg2rad(-60.0))  # walls facing south-south-east are lit [unit vector]
AMBIENT, DIFFUSE = 0.6, 0.4  # wall shade = AMBIENT + DIFFUSE * max(0, normal . sun) [-]
HAZE_MAX = 0.7  # haze weight reached at max_depth_m [-]
TRUCK_MIN_LENGTH_M = 6.0  # vehicles at least this long are drawn as trucks/buses [m]
HAZE_LABEL = len(GroundLabel)  # sample label of ground beyond max_depth_m (drawn as haze)
NEAR_M = 0.05  # prisms nearer than this along the axis are clipped [m]


@dataclass(frozen=True)
class CameraFrame:
    """One rendered frame."""

    image: np.ndarray  # (3, H, W) uint8 RGB
    instance: np.ndarray  # (H, W) int32: Snapshot row of the road user seen, -1 ground/sky, -2 static occluder
    pixel_count: np.ndarray  # (N,) int64 pixels showing each road user
    visible: np.ndarray  # (N,) bool: pixel_count >= min_visible_pixels (the camera's own ego: False)


class FrontCamera:
    """A front camera on an ego; the ground and static occluders are fixed at construction."""

    def __init__(self, config: CameraConfig, ground: GroundMap | GroundTexture | None = None,
                 occluders: tuple[Occluder, ...] | list[Occluder] = ()):
        """``ground``: the map, or a :class:`GroundTexture` already built from it; the
        texture takes ~0.1-0.2 s and ~5 MB for an intersection, so build it once per
        scenario and share it between the egos' cameras."""
        self.config = c = config
        self.focal_px = (c.width / 2) / np.tan(np.deg2rad(c.fov_deg) / 2)  # square pixels
        self.cx, self.cy = c.width / 2, c.horizon_row_frac * c.height  # principal point [px]
        self.texture = ground if isinstance(ground, GroundTexture) else GroundTexture(ground, c.ground_resolution_m)
        self.palette = np.array([GROUND_RGB[GroundLabel(i)] for i in range(len(GroundLabel))], dtype=np.float64)
        # per pixel column: normalised x of its centre; the ray (1, -xn) in the ego frame
        self.col_xn = (np.arange(c.width) + 0.5 - self.cx) / self.focal_px  # (W,)
        self.row_yn = (np.arange(c.height) + 0.5 - self.cy) / self.focal_px  # (H,), > 0 below the horizon
        self.col_dirs = np.stack([np.ones(c.width), -self.col_xn], axis=1)  # (W, 2) ego-frame column rays
        self._init_ground_samples()
        self._init_sky()
        self.occluder_polys = [np.asarray(o.polygon, dtype=np.float64) for o in occluders]
        self.occluder_polys = [p if polygon_area(p) > 0 else p[::-1] for p in self.occluder_polys]
        self.occluder_heights = np.array([o.height for o in occluders], dtype=np.float64)
        self.occluder_rgb = np.array([OCCLUDER_RGB.get(o.kind, OCCLUDER_DEFAULT_RGB) for o in occluders],
                                     dtype=np.float64).reshape(-1, 3)

    # ------------------------------------------------------------------ static precomputation
    def _init_ground_samples(self) -> None:
        """Ground points (ego-frame offsets from the camera) of every sub-pixel sample."""
        c = self.config
        s = c.ground_supersample
        r0 = int(np.floor(self.cy))  # first row that can show ground
        self.ground_row0 = r0
        sub = (np.arange(s) + 0.5) / s
        v = (np.arange(r0, c.height)[:, None] + sub[None, :]).reshape(-1)  # (Hg*s,)
        u = (np.arange(c.width)[:, None] + sub[None, :]).reshape(-1)  # (W*s,)
        yn = (v - self.cy) / self.focal_px
        xn = (u - self.cx) / self.focal_px
        with np.errstate(divide="ignore"):
            z = np.where(yn > 0, c.mount_height_m / np.maximum(yn, 1e-12), np.inf)  # forward depth [m]
        hg, w = c.height - r0, c.width
        z = np.broadcast_to(z.reshape(hg, s, 1, 1), (hg, s, w, s))
        x = np.broadcast_to(xn.reshape(1, 1, w, s), (hg, s, w, s))
        on_ground = z <= c.max_depth_m
        zf = np.where(on_ground, z, c.max_depth_m)
        # (Hg, W, s*s) samples: forward and left offsets from the camera in the ego frame
        order = (0, 2, 1, 3)
        self.g_forward = zf.transpose(order).reshape(hg, w, s * s)
        self.g_left = (-x * zf).transpose(order).reshape(hg, w, s * s)
        self.g_on = on_ground.transpose(order).reshape(hg, w, s * s)
        # haze depends on the row only, so each row gets its own hazed palette; with
        # n_labels = L + 1 (last = haze) and S samples, a pixel's code sum(label_i * n^i)
        # indexes a per-row table of mean colours (n^S <= 625 codes for S = 4)
        haze = HAZE_MAX * np.clip(self.g_forward[:, 0, :].mean(axis=1) / c.max_depth_m, 0, 1) ** 1.5  # (Hg,)
        pal = np.concatenate([self.palette, HAZE_RGB[None]])  # (n, 3)
        row_pal = pal[None] * (1 - haze[:, None, None]) + HAZE_RGB * haze[:, None, None]  # (Hg, n, 3)
        n_lab, n_s = len(pal), s * s
        self.code_weights = n_lab ** np.arange(n_s, dtype=np.intp)  # (S,)
        digits = (np.arange(n_lab ** n_s)[:, None] // self.code_weights[None]) % n_lab  # (codes, S)
        self.code_lut = row_pal[:, digits].mean(axis=2).reshape(-1, 3)  # (Hg * codes, 3)
        self.code_row_offset = (np.arange(hg) * n_lab ** n_s)[:, None]  # (Hg, 1)
        self.ground_above = self.row_yn[r0:] <= 0  # (Hg,) the horizon row's upper half is sky

    def _init_sky(self) -> None:
        c = self.config
        t = np.clip((np.arange(c.height) + 0.5) / max(self.cy, 1.0), 0.0, 1.0)[:, None]  # 0 top .. 1 horizon
        sky = SKY_TOP_RGB[None] * (1 - t) + SKY_HORIZON_RGB[None] * t  # (H, 3)
        self.sky = np.broadcast_to(sky[:, None, :], (c.height, c.width, 3)).astype(np.float64)

    # ------------------------------------------------------------------ per frame
    def camera_pose(self, snapshot: Snapshot, ego_row: int) -> tuple[np.ndarray, float]:
        """Optical centre (2,) [m] and heading [rad] of the camera on road user ``ego_row``."""
        heading = float(snapshot.heading[ego_row])
        return snapshot.position[ego_row] + self.config.forward_offset_m * unit(heading), heading

    def render(self, snapshot: Snapshot, ego_row: int) -> CameraFrame:
        """The frame seen from road user ``ego_row`` (its own box is not drawn)."""
        origin, heading = self.camera_pose(snapshot, ego_row)
        return self.render_from(snapshot, origin, heading, exclude_row=ego_row)

    def render_from(self, snapshot: Snapshot, origin: np.ndarray, heading: float,
                    exclude_row: int = -1) -> CameraFrame:
        """The frame from a camera at ``origin`` (2,) [m] looking along ``heading`` [rad]."""
        c = self.config
        img = self.sky.copy()  # (H, W, 3) float
        img[self.ground_row0:] = self._ground(origin, heading)
        instance = np.full((c.height, c.width), -1, dtype=np.int32)
        polys, heights, rgb, owner, rear = self._prisms(snapshot, exclude_row)
        keep = self._cull(polys, origin, heading)
        if keep:
            self._draw_prisms(img, instance, [polys[i] for i in keep], heights[keep], rgb[keep],
                              owner[keep], rear[keep], origin, heading)
        n = len(snapshot)
        rows = instance[instance >= 0]
        count = np.bincount(rows, minlength=n)[:n].astype(np.int64) if n else np.zeros(0, dtype=np.int64)
        image = np.clip(np.rint(img), 0, 255).astype(np.uint8).transpose(2, 0, 1)
        return CameraFrame(np.ascontiguousarray(image), instance, count, count >= c.min_visible_pixels)

    def _ground(self, origin: np.ndarray, heading: float) -> np.ndarray:
        """(Hg, W, 3) ground colours below the horizon."""
        cos, sin = np.cos(heading), np.sin(heading)
        wx = origin[0] + cos * self.g_forward - sin * self.g_left
        wy = origin[1] + sin * self.g_forward + cos * self.g_left
        labels = np.where(self.g_on, self.texture.lookup(wx, wy), HAZE_LABEL)  # (Hg, W, S) uint8
        # a pixel's S sample labels form one code; a per-row table maps codes to mean colours
        code = labels.astype(np.intp) @ self.code_weights  # (Hg, W)
        ground = np.take(self.code_lut, code + self.code_row_offset, axis=0)  # (Hg, W, 3)
        ground[self.ground_above] = self.sky[self.ground_row0:][self.ground_above]
        return ground

    def _prisms(self, snapshot: Snapshot, exclude_row: int):
        """Footprints, heights, colours, owners (row or -2) and rear-edge index of all prisms."""
        rows = [i for i in range(len(snapshot)) if i != exclude_row]
        corners = snapshot.corners()
        polys = [corners[i] for i in rows] + self.occluder_polys
        heights = np.concatenate([snapshot.height[rows], self.occluder_heights])
        rgb = np.concatenate([self._user_rgb(snapshot, np.asarray(rows, dtype=np.int64)),
                              self.occluder_rgb]).reshape(-1, 3)
        owner = np.concatenate([np.asarray(rows, dtype=np.int64), np.full(len(self.occluder_polys), -2)])
        # corners go FL, RL, RR, FR: edge 1 (RL -> RR) is a road user's rear; occluders have none
        is_vehicle = snapshot.classes[rows] == ObjectClass.VEHICLE
        rear = np.concatenate([np.where(is_vehicle, 1, -1), np.full(len(self.occluder_polys), -1)]).astype(np.int64)
        return polys, heights, rgb, owner, rear

    @staticmethod
    def _user_rgb(snapshot: Snapshot, rows: np.ndarray) -> np.ndarray:
        cls = snapshot.classes[rows]
        rgb = CAR_RGB[snapshot.ids[rows] % len(CAR_RGB)].copy()
        rgb[(cls == ObjectClass.VEHICLE) & (snapshot.length[rows] >= TRUCK_MIN_LENGTH_M)] = TRUCK_RGB
        rgb[cls == ObjectClass.PEDESTRIAN] = PEDESTRIAN_RGB
        rgb[cls == ObjectClass.CYCLIST] = CYCLIST_RGB
        rgb[(cls != ObjectClass.VEHICLE) & (cls != ObjectClass.PEDESTRIAN) & (cls != ObjectClass.CYCLIST)] = OTHER_RGB
        return rgb

    def _cull(self, polys: list[np.ndarray], origin: np.ndarray, heading: float) -> list[int]:
        """Indices of prisms with some part ahead of the camera and within max depth."""
        if not polys:
            return []
        sizes = np.array([len(p) for p in polys])
        local = world_to_frame(np.concatenate(polys), origin, heading)  # (V, 2)
        fwd = np.maximum.reduceat(local[:, 0], np.r_[0, np.cumsum(sizes)[:-1]])
        near = np.minimum.reduceat(local[:, 0], np.r_[0, np.cumsum(sizes)[:-1]])
        return [i for i in range(len(polys)) if fwd[i] > NEAR_M and near[i] < self.config.max_depth_m]

    def _draw_prisms(self, img, instance, polys, heights, rgb, owner, rear, origin, heading) -> None:
        c = self.config
        sizes = np.array([len(p) for p in polys])
        first = np.r_[0, np.cumsum(sizes)[:-1]]  # (P,) index of each prism's first edge
        start = np.concatenate(polys)  # (E, 2)
        edge_owner = np.repeat(np.arange(len(polys)), sizes)  # (E,) prism of each edge
        nxt = np.arange(1, len(start) + 1)
        nxt[first + sizes - 1] = first  # each polygon's last vertex closes onto its first
        end = start[nxt]
        dirs = rotate(self.col_dirs, heading)  # (W, 2) world; ray parameter = forward depth
        s = ray_hits(origin, dirs, start, end)  # (W, E)
        z_in = np.minimum.reduceat(s, first, axis=1)  # (W, P)
        z_out = np.maximum.reduceat(np.where(np.isfinite(s), s, -np.inf), first, axis=1)
        # the wall the column enters through: its colour (shade by the sun; rears tinted)
        entry = np.where(s == z_in[:, edge_owner], np.arange(len(start))[None, :], -1)
        entry_edge = np.maximum.reduceat(entry, first, axis=1)  # (W, P)
        edge = end - start
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for counter-clockwise polygons
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)
        shade = AMBIENT + DIFFUSE * np.clip(normal @ SUN_DIR, 0.0, 1.0)  # (E,)
        edge_rgb = rgb[edge_owner] * shade[:, None]
        local_edge = np.arange(len(start)) - first[edge_owner]
        is_rear = local_edge == rear[edge_owner]
        edge_rgb[is_rear] *= TAIL_TINT

        cam_h, f, cy = c.mount_height_m, self.focal_px, self.cy
        hit = np.isfinite(z_in) & (z_in <= c.max_depth_m)  # (W, P)
        zi = np.where(hit, np.maximum(z_in, NEAR_M), 1.0)
        zo = np.where(hit, np.maximum(z_out, NEAR_M), 1.0)
        h = heights[None, :]  # (1, P)
        # pixel row r (centre at normalised yn_r = (r + 0.5 - cy) / f) shows the prism when
        # yn_top <= yn_r <= yn_bottom: from the wall's foot up to its top, or to a roof's far edge
        yn_wall_top = (cam_h - h) / zi
        yn_top = np.where(h < cam_h, (cam_h - h) / zo, yn_wall_top)
        r_lo = np.ceil(np.clip(yn_top * f + cy - 0.5, -1, c.height)).astype(np.int64)  # (W, P)
        r_hi = np.floor(np.clip(cam_h / zi * f + cy - 0.5, -1, c.height)).astype(np.int64) + 1
        r_wall = np.ceil(np.clip(yn_wall_top * f + cy - 0.5, -1, c.height)).astype(np.int64)
        # painter's algorithm per column, far to near by entry depth: exact because
        # footprints are disjoint; one pass per depth rank, not per prism
        order = np.argsort(np.where(hit, zi, np.inf), axis=1, kind="stable")  # (W, P)
        lo = np.where(np.take_along_axis(hit, order, axis=1), np.take_along_axis(r_lo, order, axis=1), c.height)
        hi = np.take_along_axis(r_hi, order, axis=1)  # (W, P) by depth rank; lo = H: no pixel
        rows = np.arange(c.height)[:, None]  # (H, 1)
        front = np.full((c.height, c.width), -1, dtype=np.int64)
        for k in range(int(hit.sum(axis=1).max()) - 1, -1, -1):
            mask = (rows >= lo[:, k]) & (rows < hi[:, k])  # (H, W)
            np.copyto(front, order[:, k], where=mask)
        r, col = np.nonzero(front >= 0)
        if r.size == 0:
            return
        p = front[r, col]
        # colours per (column, prism), hazed by entry depth, then gathered per pixel
        haze = (HAZE_MAX * np.clip(zi / c.max_depth_m, 0.0, 1.0) ** 1.5)[..., None]  # (W, P, 1)
        wall = edge_rgb[np.maximum(entry_edge, 0)]  # (W, P, 3)
        roof = np.minimum(rgb * TOP_BRIGHTEN, 255.0)[None]  # (1, P, 3)
        wall = np.minimum(wall, 255.0) * (1 - haze) + HAZE_RGB * haze
        roof = roof * (1 - haze) + HAZE_RGB * haze
        img[r, col] = np.where((r < r_wall[col, p])[:, None], roof[col, p], wall[col, p])
        instance[r, col] = owner[p]
