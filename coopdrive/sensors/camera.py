"""The ego's front camera: a deterministic pinhole renderer with exact occlusion.

The optical axis is horizontal, so every pixel column is a vertical plane through the
camera. One frame is:

1. ground: each pixel below the horizon (``ground_supersample``^2 samples) meets the
   ground at a fixed point of the camera frame, precomputed once; per frame those points
   go to the world and look up the :class:`GroundTexture` (road, lane lines, crosswalks);
2. boxes: road users and static occluders are upright prisms. One ground-plane ray per
   column meets their walls (``geometry.ray_hits``' arithmetic, for the columns within
   a prism's bearings); a prism entered at forward depth ``z_in`` and left at ``z_out``
   covers, in that column, the pixels whose ray hits its near wall (from the ground up
   to its height) or, when lower than the camera, its top (out to ``z_out``).
   Footprints do not overlap, so along a column the prism entered first is in front,
   and a nearer prism's foot is never above a farther one's: each prism shows from its
   top down to its foot or to the top of the nearest prism in front of it (an exact
   depth test, painted as row intervals), and nothing behind a building or a truck
   reaches the image;
3. shading: walls by a fixed sun direction, vehicle rears tinted (tail lights), tops
   brighter, everything hazed with depth.

:meth:`FrontCamera.render` returns the image and, per road user, its pixel count and a
visibility flag ("hidden from the ego's camera" = not visible).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import EPS, polygon_area, unit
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
# colour by class index: vehicles (row 0, overwritten by car/truck colour), pedestrians,
# cyclists, then every other class
_KIND_RGB = np.array([CAR_RGB[0], PEDESTRIAN_RGB, CYCLIST_RGB, OTHER_RGB], dtype=np.float64)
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


def _to_pixels(rgb: np.ndarray) -> np.ndarray:
    """Float RGB -> uint8, rounded to nearest (half to even) and clipped to 0..255."""
    return np.clip(np.rint(rgb), 0, 255).astype(np.uint8)


def _pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 RGB -> (...) little-endian uint32 with R in the first byte: a frame
    is filled one 4-byte pixel at a time and unpacked to channels once at the end."""
    packed = np.zeros(rgb.shape[:-1] + (4,), dtype=np.uint8)
    packed[..., :3] = rgb
    return packed.view("<u4")[..., 0]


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
        # all occluder vertices in one array, and which occluder each belongs to
        self.occluder_sizes = np.array([len(p) for p in self.occluder_polys], dtype=np.int64)
        self.occluder_vertices = np.concatenate(self.occluder_polys).reshape(-1, 2) if occluders else np.zeros((0, 2))
        self.occluder_vertex_owner = np.repeat(np.arange(len(self.occluder_polys)), self.occluder_sizes)
        self.occluder_first = np.r_[0, np.cumsum(self.occluder_sizes)[:-1]].astype(np.int64)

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
        # per frame the samples are read one sub-pixel plane at a time, (S, Hg, W) each
        # contiguous, and a frame is assembled from packed 4-byte pixels: every ground and
        # sky colour is rounded to uint8 once here (as the float frame used to be at its
        # end), not per frame
        # a sample's forward offset depends on its row only: (S, Hg, 1), so cos and sin
        # multiply it once per row (the same products, broadcast along the row)
        self.plane_forward = np.ascontiguousarray(self.g_forward.transpose(2, 0, 1)[:, :, :1])
        self.plane_left = np.ascontiguousarray(self.g_left.transpose(2, 0, 1))
        self.plane_off_ground = np.flatnonzero(~self.g_on.transpose(2, 0, 1))  # flat sample indices
        self.code_lut_rgbx = _pack_rgb(_to_pixels(self.code_lut))  # (Hg * codes,)

    def _init_sky(self) -> None:
        c = self.config
        t = np.clip((np.arange(c.height) + 0.5) / max(self.cy, 1.0), 0.0, 1.0)[:, None]  # 0 top .. 1 horizon
        sky = SKY_TOP_RGB[None] * (1 - t) + SKY_HORIZON_RGB[None] * t  # (H, 3)
        self.sky = np.broadcast_to(sky[:, None, :], (c.height, c.width, 3)).astype(np.float64)
        self.sky_rgbx = _pack_rgb(_to_pixels(self.sky))  # (H, W)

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
        img = self.sky_rgbx.copy()  # (H, W) packed pixels
        img[self.ground_row0:] = self._ground(origin, heading)
        instance = np.full((c.height, c.width), -1, dtype=np.int32)
        prisms = self._prisms(snapshot, exclude_row, origin, heading)
        if len(prisms[1]):
            self._draw_prisms(img, instance, *prisms, origin, heading)
        n = len(snapshot)
        rows = instance[instance >= 0]
        count = np.bincount(rows, minlength=n)[:n].astype(np.int64) if n else np.zeros(0, dtype=np.int64)
        image = np.ascontiguousarray(img.view(np.uint8).reshape(c.height, c.width, 4)[..., :3].transpose(2, 0, 1))
        return CameraFrame(image, instance, count, count >= c.min_visible_pixels)

    def _ground(self, origin: np.ndarray, heading: float) -> np.ndarray:
        """(Hg, W) packed ground colours (see ``_pack_rgb``) below the horizon."""
        cos, sin = np.cos(heading), np.sin(heading)
        wx = (origin[0] + cos * self.plane_forward) - sin * self.plane_left  # (S, Hg, W)
        wy = (origin[1] + sin * self.plane_forward) + cos * self.plane_left
        labels = np.take(self.texture.labels, self.texture.cells(wx, wy))  # (S, Hg, W) uint8
        labels.reshape(-1)[self.plane_off_ground] = HAZE_LABEL  # beyond max depth: haze
        # a pixel's S sample labels form one code; a per-row table maps codes to mean colours
        code = self.code_row_offset + labels[0]
        for plane, weight in zip(labels[1:], self.code_weights[1:]):
            code += plane * weight  # weight is an intp scalar: no uint8 overflow
        ground = np.take(self.code_lut_rgbx, code)  # (Hg, W)
        ground[self.ground_above] = self.sky_rgbx[self.ground_row0:][self.ground_above]
        return ground

    def _prisms(self, snapshot: Snapshot, exclude_row: int, origin: np.ndarray, heading: float):
        """The prisms with some part ahead of the camera and within max depth, road users
        (in row order) then occluders: (E, 2) footprint vertices, (P,) vertex counts,
        heights, (P, 3) colours, owners (row or -2) and rear-edge index (-1: none)."""
        users = np.flatnonzero(np.arange(len(snapshot)) != exclude_row)
        corners = snapshot.corners()[users]  # (U, 4, 2)
        # forward distance of every vertex (the x of world_to_frame, written out)
        cos, sin = np.cos(heading), np.sin(heading)
        d = corners - origin
        fwd = cos * d[..., 0] + sin * d[..., 1]  # (U, 4)
        keep = (fwd.max(axis=1) > NEAR_M) & (fwd.min(axis=1) < self.config.max_depth_m)
        users, corners = users[keep], corners[keep]
        keep = np.zeros(len(self.occluder_polys), dtype=bool)
        if len(keep):
            d = self.occluder_vertices - origin
            fwd = cos * d[:, 0] + sin * d[:, 1]
            keep = ((np.maximum.reduceat(fwd, self.occluder_first) > NEAR_M)
                    & (np.minimum.reduceat(fwd, self.occluder_first) < self.config.max_depth_m))
        occ = np.flatnonzero(keep)
        vertices = np.concatenate([corners.reshape(-1, 2), self.occluder_vertices[keep[self.occluder_vertex_owner]]])
        sizes = np.concatenate([np.full(len(users), 4, dtype=np.int64), self.occluder_sizes[occ]])
        heights = np.concatenate([snapshot.height[users], self.occluder_heights[occ]])
        rgb = np.concatenate([self._user_rgb(snapshot, users), self.occluder_rgb[occ]]).reshape(-1, 3)
        owner = np.concatenate([users.astype(np.int64), np.full(len(occ), -2, dtype=np.int64)])
        # corners go FL, RL, RR, FR: edge 1 (RL -> RR) is a road user's rear; occluders have none
        is_vehicle = snapshot.classes[users] == ObjectClass.VEHICLE
        rear = np.concatenate([np.where(is_vehicle, 1, -1), np.full(len(occ), -1)]).astype(np.int64)
        return vertices, sizes, heights, rgb, owner, rear

    @staticmethod
    def _user_rgb(snapshot: Snapshot, rows: np.ndarray) -> np.ndarray:
        """(len(rows), 3) colours: cars by id, trucks, pedestrians, cyclists, anything else."""
        cls = snapshot.classes[rows]
        kind = np.where((cls >= ObjectClass.VEHICLE) & (cls <= ObjectClass.CYCLIST), cls, len(_KIND_RGB) - 1)
        rgb = _KIND_RGB[kind]
        car = np.flatnonzero(cls == ObjectClass.VEHICLE)
        rgb[car] = np.where((snapshot.length[rows[car]] >= TRUCK_MIN_LENGTH_M)[:, None], TRUCK_RGB,
                            CAR_RGB[snapshot.ids[rows[car]] % len(CAR_RGB)])
        return rgb

    def _column_hits(self, start: np.ndarray, end: np.ndarray, sizes: np.ndarray, first: np.ndarray,
                     origin: np.ndarray, heading: float) -> tuple[np.ndarray, ...]:
        """Where pixel columns' ground-plane rays meet the prisms, for the (column, prism)
        pairs that can meet: (K,) column, prism, forward depth [m] at which the ray enters
        (inf: it misses) and leaves (-inf: it misses), and the edge (row of ``start``) it
        enters through (meaningful only where it enters). Pairs not listed miss.

        The depths are :func:`coopdrive.geometry.ray_hits`' entry by entry, computed only
        for the columns that can see a prism: a prism whose vertices are all at least
        ``NEAR_M`` ahead lies within the wedge of its vertices' bearings, so columns over
        one pixel outside their column span (exact to ~1e-6 px here) cannot meet it.
        """
        n_cols, n_prisms = len(self.col_dirs), len(sizes)
        cos, sin = np.cos(heading), np.sin(heading)
        # the column rays in the world, rows x and y (geometry.rotate's arithmetic); the
        # ray parameter is the forward depth
        ahead_x, ahead_y = self.col_dirs.T
        dirs = np.empty((2, n_cols))
        dirs[0] = cos * ahead_x - sin * ahead_y
        dirs[1] = sin * ahead_x + cos * ahead_y
        rel = start - np.asarray(origin, dtype=np.float64)  # (E, 2) vertices from the camera
        fwd, left = cos * rel[:, 0] + sin * rel[:, 1], cos * rel[:, 1] - sin * rel[:, 0]
        vertex_col = (self.cx - 0.5) - self.focal_px * left / np.maximum(fwd, NEAR_M)  # ray column through it
        ahead = np.minimum.reduceat(fwd, first) >= NEAR_M  # (P,) the span is valid
        col_lo = np.where(ahead, np.floor(np.minimum.reduceat(vertex_col, first)) - 1, 0)
        col_hi = np.where(ahead, np.ceil(np.maximum.reduceat(vertex_col, first)) + 1, n_cols - 1)
        col_lo = np.minimum(np.maximum(col_lo, 0), n_cols - 1).astype(np.int64)
        col_hi = np.minimum(np.maximum(col_hi, 0), n_cols - 1).astype(np.int64)
        # the (prism, column) pairs to test, prism by prism, and the edges of each pair
        n_span = col_hi - col_lo + 1  # (P,) >= 1
        pair_prism = np.repeat(np.arange(n_prisms), n_span)
        pair_col = np.arange(len(pair_prism)) - np.repeat(np.cumsum(n_span) - n_span - col_lo, n_span)
        n_edges = sizes[pair_prism]
        group = np.cumsum(n_edges) - n_edges  # first test of each pair
        test_pair = np.repeat(np.arange(len(pair_prism)), n_edges)
        test_edge = np.arange(len(test_pair)) - np.repeat(group - first[pair_prism], n_edges)
        # ray_hits term for term: e = end - start, q = start - origin, d = the column's ray
        terms = np.empty((5, len(start)))  # per edge: e (x, y), q (x, y), q x e
        np.subtract(end, start, out=terms[0:2].T)
        terms[2:4] = rel.T
        terms[4] = terms[2] * terms[1] - terms[3] * terms[0]
        dx, dy = np.take(dirs, pair_col[test_pair], axis=1)
        ex, ey, qx, qy, qe = np.take(terms, test_edge, axis=1)
        denom = dx * ey - dy * ex
        denom = np.where(np.abs(denom) > EPS, denom, np.nan)  # parallel: no crossing
        depth, u = qe / denom, (qx * dy - qy * dx) / denom
        depth = np.where((depth >= 0.0) & (u >= 0.0) & (u <= 1.0), depth, np.inf)
        enter = np.minimum.reduceat(depth, group)  # per pair
        leave = np.maximum.reduceat(np.where(np.isfinite(depth), depth, -np.inf), group)
        # the wall the column enters through: its colour (shade by the sun; rears tinted)
        entry = np.maximum.reduceat(np.where(depth == enter[test_pair], test_edge, -1), group)
        return pair_col, pair_prism, enter, leave, entry

    def _draw_prisms(self, img, instance, start, sizes, heights, rgb, owner, rear, origin, heading) -> None:
        """Paint the prisms (as :meth:`_prisms` gives them) into the packed frame ``img``
        (H, W) and their owners into ``instance`` (H, W)."""
        c = self.config
        first = np.cumsum(sizes) - sizes  # (P,) index of each prism's first edge
        edge_owner = np.repeat(np.arange(len(sizes)), sizes)  # (E,) prism of each edge
        nxt = np.arange(1, len(start) + 1)
        nxt[first + sizes - 1] = first  # each polygon's last vertex closes onto its first
        end = start[nxt]
        col, prism, z_in, z_out, entry_edge = self._column_hits(start, end, sizes, first, origin, heading)
        edge = end - start
        normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for counter-clockwise polygons
        # the Euclidean norm exactly as np.linalg.norm computes it, without its overhead
        normal /= np.maximum(np.sqrt(np.add.reduce(normal * normal, axis=1, keepdims=True)), 1e-12)
        shade = AMBIENT + DIFFUSE * np.clip(normal @ SUN_DIR, 0.0, 1.0)  # (E,)
        edge_rgb = rgb[edge_owner] * shade[:, None]
        local_edge = np.arange(len(start)) - first[edge_owner]
        is_rear = local_edge == rear[edge_owner]
        edge_rgb[is_rear] *= TAIL_TINT

        # from here on, only the (column, prism) pairs where the column's ray enters the prism
        hit = np.isfinite(z_in) & (z_in <= c.max_depth_m)
        if not hit.any():
            return
        col, prism, z_in, z_out, entry_edge = col[hit], prism[hit], z_in[hit], z_out[hit], entry_edge[hit]
        cam_h, f, cy = c.mount_height_m, self.focal_px, self.cy
        zi, zo = np.maximum(z_in, NEAR_M), np.maximum(z_out, NEAR_M)
        h = heights[prism]
        # pixel row r (centre at normalised yn_r = (r + 0.5 - cy) / f) shows the prism when
        # yn_top <= yn_r <= yn_bottom: from the wall's foot up to its top, or to a roof's far edge
        yn_wall_top = (cam_h - h) / zi
        yn_top = np.where(h < cam_h, (cam_h - h) / zo, yn_wall_top)
        n_cols, n_rows = len(self.col_dirs), c.height
        r_lo = np.ceil(np.clip(yn_top * f + cy - 0.5, -1, n_rows)).astype(np.int64)
        r_hi = np.floor(np.clip(cam_h / zi * f + cy - 0.5, -1, n_rows)).astype(np.int64) + 1
        r_wall = np.ceil(np.clip(yn_wall_top * f + cy - 0.5, -1, n_rows)).astype(np.int64)
        # per column, prisms by depth rank: nearest first, ties by prism index
        order = np.lexsort((prism, zi, col))
        col, prism, zi, entry_edge = col[order], prism[order], zi[order], entry_edge[order]
        lo = np.maximum(r_lo[order], 0)  # rows above the image are not drawn
        hi = np.minimum(r_hi[order], n_rows)
        split = r_wall[order]  # rows above it show the roof
        # Painter's algorithm (far to near, nearer overwrites) in closed form: a nearer
        # prism's foot row is never above a farther one's (r_hi falls as the entry depth
        # grows), so in each column a prism shows from its top row down to its foot or to
        # the top of the nearest prism in front of it, whichever comes first. That top is
        # a running minimum of lo over the column's earlier ranks (H for its first rank),
        # run over all columns at once by offsetting each column's values below the last's.
        shifted = np.empty_like(lo)
        shifted[0], shifted[1:] = n_rows, lo[:-1]
        shifted[np.flatnonzero(col[1:] != col[:-1]) + 1] = n_rows
        offset = (n_cols - col) * (n_rows + 1)
        in_front_top = np.minimum.accumulate(shifted + offset) - offset
        shown_hi = np.minimum(hi, in_front_top)
        # each shown (column, prism) is two row intervals, roof [lo, split) and wall
        # [split, shown_hi), either possibly empty
        starts = np.concatenate([lo, np.maximum(lo, split)])  # roof intervals, then wall ones
        ends = np.concatenate([np.minimum(split, shown_hi), shown_hi])
        drawn = np.flatnonzero(starts < ends)  # the M intervals drawn
        if len(drawn) == 0:
            return
        is_wall = drawn >= len(lo)
        pair = drawn - is_wall * len(lo)  # the (column, prism) of each interval
        col, prism = col[pair], prism[pair]
        # the intervals of one column are disjoint, so their start rows differ, and so do
        # their end rows: a cumulative sum over rows of +label at each start and -label at
        # each end is, per pixel, the label (1..M) of the interval it shows, or 0
        label = np.arange(1, len(col) + 1, dtype=np.int32)
        events = np.zeros((n_rows + 1, n_cols), dtype=np.int32)
        events[starts[drawn], col] = label
        events[ends[drawn], col] -= label
        code = np.cumsum(events[:n_rows], axis=0, dtype=np.int32).reshape(-1)  # (H * W,)
        pixel = np.flatnonzero(code)
        interval = code[pixel] - 1
        # colours per interval, hazed by the prism's entry depth in that column
        haze = (HAZE_MAX * np.clip(zi[pair] / c.max_depth_m, 0.0, 1.0) ** 1.5)[:, None]  # (M, 1)
        roof = np.minimum(rgb[prism] * TOP_BRIGHTEN, 255.0)
        wall = np.minimum(edge_rgb[np.maximum(entry_edge[pair], 0)], 255.0)
        colour = np.where(is_wall[:, None], wall, roof) * (1 - haze) + HAZE_RGB * haze  # (M, 3)
        # flat views of the frame and the instances (reshape raises rather than copy)
        np.reshape(img, -1, copy=False)[pixel] = _pack_rgb(_to_pixels(colour))[interval]
        np.reshape(instance, -1, copy=False)[pixel] = owner[prism][interval]
