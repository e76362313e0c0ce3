"""One ego vehicle's on-board side inside the environment: its front camera with a
two-frame history, its GNSS, its radio inbox, and the observation its agent sees.

The ego knows the world only through these: SDSMs decoded from the bytes that reached
it, placed in its frame with its own (noisy) GNSS pose; MAP lanes the same way; and
the camera image, in which whatever hides behind a building or a truck is absent.

The RSU tracks the ego as well and sends it back; with the scenario's
``tokens.self_echo = "drop"`` (the default) the on-board unit recognises that echo, as a
real one matching received objects against its own pose does, and leaves it out of
``obs["v2x"]`` (:func:`coopdrive.v2x.tokens.drop_self_echo`).
"""

from __future__ import annotations

import numpy as np

from coopdrive.conventions import MAP_LANES, MAP_POINTS
from coopdrive.sensors.camera import FrontCamera
from coopdrive.sensors.config import GnssConfig
from coopdrive.sensors.gnss import Gnss, GnssFix
from coopdrive.sim.truth import Snapshot
from coopdrive.v2x.channel import Delivery
from coopdrive.v2x.codec import unwrap
from coopdrive.v2x.config import TokenConfig
from coopdrive.v2x.errors import V2XError
from coopdrive.v2x.geodesy import GeoOrigin, Pose
from coopdrive.v2x.mapdata import decode_map, lane_polylines
from coopdrive.v2x.messages import MapMessage
from coopdrive.v2x.sdsm_received import ReceivedSdsm, receive_sdsm
from coopdrive.v2x.tokens import object_tokens, tokens_as_received



class Onboard:
    """An ego agent's sensors and inbox. ``name`` is its agent name (``ego_0``...),
    ``size_m`` its own (length, width) [m], what it matches its echo against."""

    def __init__(self, name: str, gnss: GnssConfig, tokens: TokenConfig, origin: GeoOrigin, epoch,
                 size_m: tuple[float, float]):
        self.name = name
        self.length_m, self.width_m = float(size_m[0]), float(size_m[1])
        self.gnss = Gnss(gnss, np.random.default_rng(0))
        self.token_config = tokens
        self.origin = origin
        self.epoch = epoch
        self.camera: FrontCamera | None = None
        self.frames: list[np.ndarray] = []  # camera images, oldest first, at most 2
        self.visible = np.zeros(0, dtype=bool)  # (N,) rows of the last snapshot the camera sees
        # (arrival [s], decoded SDSM), newest last; as columns, the token builder's input
        # (an entry's .sdsm() is the SI message)
        self.inbox: list[tuple[float, ReceivedSdsm]] = []
        self.map: MapMessage | None = None
        self.fix: GnssFix | None = None
        self.bytes_received_step = 0  # [B] this step
        self.sdsm_frames: list[bytes] = []  # SDSM frames received this step
        self.bad_frames = 0  # frames that failed to decode (counted, never used)

    def reset(self, camera: FrontCamera, rng: np.random.Generator) -> None:
        self.camera = camera
        self.gnss.reset(rng)
        self.frames = []
        self.inbox = []
        self.map = None
        self.fix = None
        self.bad_frames = 0
        self.sdsm_frames = []
        self.bytes_received_step = 0

    # ------------------------------------------------------------------ radio
    def receive(self, now_s: float, deliveries: list[Delivery]) -> None:
        """Decode what arrived; keep the SDSMs young enough to matter and the newest MAP.

        Every SDSM of the last ``max_age_s`` stays in the inbox, not just each sender's
        newest: under a tight budget an RSU spreads its tracks over several messages
        (the age-of-information policy relies on it), and the token builder keeps each
        object's newest measurement. Older messages hold only objects the token builder
        drops anyway (measurement time <= arrival time).
        """
        self.bytes_received_step = sum(len(d.frame) for d in deliveries)
        self.sdsm_frames = []  # the SDSM frames of this step, as received (for logs)
        for d in deliveries:
            try:
                kind = unwrap(d.frame)[0].name
                if kind == "sdsm":
                    self.inbox.append((d.arrival_s, receive_sdsm(d.frame)))
                    self.sdsm_frames.append(d.frame)
                elif kind == "map":
                    self.map = decode_map(d.frame)
            except V2XError:
                self.bad_frames += 1  # a corrupt frame is dropped, as a radio stack would
        self.inbox = [(t, m) for t, m in self.inbox if t >= now_s - self.token_config.max_age_s]

    # ------------------------------------------------------------------ sensing
    def sense(self, snap: Snapshot, row: int, rng: np.random.Generator) -> None:
        """GNSS fix and camera frame at the snapshot's time."""
        self.fix = self.gnss.measure(snap.position[row], float(snap.heading[row]), snap.time_s, rng)
        frame = self.camera.render(snap, row)
        self.visible = frame.visible
        self.frames = (self.frames + [frame.image])[-2:]

    def observation(self, snap: Snapshot, nav: int, speed_mps: float | None) -> dict[str, np.ndarray]:
        """The ego agent's observation at the snapshot's time (after :meth:`sense`)."""
        pose = Pose(float(self.fix.position[0]), float(self.fix.position[1]), float(self.fix.heading))
        v2x, mask, _ = object_tokens([m for _, m in self.inbox], pose, self.origin, snap.time_s, self.token_config, self.epoch)
        v2x, mask = tokens_as_received(v2x, mask, self.length_m, self.width_m, self.token_config)
        if self.map is not None:
            lanes, lane_mask = lane_polylines(self.map, self.origin, pose, MAP_LANES, MAP_POINTS)
        else:
            lanes = np.zeros((MAP_LANES, MAP_POINTS, 2), np.float32)
            lane_mask = np.zeros(MAP_LANES, bool)
        frames = self.frames if len(self.frames) == 2 else [self.frames[0]] * 2  # first step: repeat
        obs = {
            "camera": np.stack(frames),  # (2, 3, H, W) uint8, t-0.5 s then t
            "nav": np.int64(nav),
            "v2x": v2x.astype(np.float32),  # (16, 13)
            "v2x_mask": mask.astype(bool),  # (16,) True = a real object
            "map": lanes.astype(np.float32),  # (32, 20, 2)
            "map_mask": lane_mask.astype(bool),  # (32,) True = a real lane
        }
        if speed_mps is not None:
            obs["speed"] = np.array([speed_mps], dtype=np.float32)
        return obs

