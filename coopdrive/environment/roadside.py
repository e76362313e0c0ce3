"""One roadside unit inside the environment: its sensor and tracker, the observation
its agent sees, and the SDSM it writes from the agent's priorities.

Per policy step the environment calls :meth:`Roadside.scan` at the sensor's rate
(every 0.1 s frame by default), then :meth:`observation`, and on the next step
:meth:`send` with the agent's action. Track slots are stable while a track lives, so a
priority set for slot ``k`` applies to the track the agent saw in slot ``k``.
"""

from __future__ import annotations

import numpy as np

from coopdrive.layout import MAX_AGE_S, EgoFeature, TrackFeature
from coopdrive.sensors.config import RsuSensorConfig, TrackerConfig
from coopdrive.sensors.rsu import RsuSensor
from coopdrive.sim.truth import ObjectClass, Occluder, Snapshot
from coopdrive.tracking import Tracker, TrackSet
from coopdrive.v2x.channel import Channel, SendResult
from coopdrive.v2x.config import SdsmConfig
from coopdrive.v2x.geodesy import GeoOrigin
from coopdrive.v2x.messages import Bsm
from coopdrive.v2x.send_path import rsu_source_id, send_tracks, track_list
from coopdrive.v2x.writer import SdsmWriter

MAX_TRACKS = 32  # [1] track slots in the RSU observation and action
# the one-hot classes as plain ints: an enum member read off its class costs a lookup per read
_VEHICLE, _PEDESTRIAN, _CYCLIST = int(ObjectClass.VEHICLE), int(ObjectClass.PEDESTRIAN), int(ObjectClass.CYCLIST)


class Roadside:
    """An RSU agent's machinery. ``name`` is its agent name (``rsu_0``...)."""

    def __init__(self, name: str, index: int, sensor: RsuSensorConfig, tracker: TrackerConfig,
                 sdsm: SdsmConfig, origin: GeoOrigin, occluders: tuple[Occluder, ...]):
        self.name = name
        self.index = index
        self.config = sensor
        self.position = np.asarray(sensor.position_m, dtype=np.float64)  # (2,) [m]
        self.sensor = RsuSensor(sensor, occluders)
        self.tracker = Tracker(tracker)
        self.writer = SdsmWriter(sdsm, origin, (*sensor.position_m, sensor.mount_height_m), rsu_source_id(index))
        self._tracks: TrackSet | None = None  # confirmed tracks in range; None = build on the next read
        self.scanned = False
        self.slots = np.full(MAX_TRACKS, -1, dtype=np.int64)  # track id in each slot, -1 empty
        self.last_sent: dict[int, float] = {}  # track id -> time [s] it was last in an SDSM
        self.ego_bsm: dict[str, tuple[float, Bsm, np.ndarray]] = {}  # ego -> (arrival [s], BSM, world xy)
        self.last_frame: bytes | None = None  # the SDSM frame the last send() put on the air, if any

    def reset(self, occluders: tuple[Occluder, ...]) -> None:
        self.sensor = RsuSensor(self.config, occluders)
        self.tracker.reset()
        self._tracks, self.scanned = None, False
        self.slots[:] = -1
        self.last_sent.clear()
        self.ego_bsm.clear()
        self.last_frame = None
        self.writer.msg_count = 0

    # ------------------------------------------------------------------ perception
    def scan(self, snap: Snapshot, rng: np.random.Generator) -> None:
        """One detector scan and tracker update at the snapshot's time."""
        self.tracker.update(self.sensor.sense(snap, rng))
        self._tracks, self.scanned = None, True

    def confirmed(self) -> TrackSet | None:
        """Confirmed tracks still inside the sensor's range, as of the last scan (None
        before the first); built on the first read after a scan."""
        if self._tracks is None and self.scanned:
            # The tracker coasts a track that left coverage; an RSU does not report what it
            # can no longer see. Filtered once here: every reader this step shares it.
            self._tracks = self.tracker.track_set(within=(self.position, self.config.range_m))
        return self._tracks

    def _assign_slots(self, tracks: TrackSet) -> np.ndarray:
        """(T,) slot of each track: existing tracks keep theirs, new ones take free slots
        (lowest first); tracks beyond MAX_TRACKS get -1 (nearest to the RSU win)."""
        # on Python lists: a few dozen entries, where numpy's per-call cost would dominate
        ids = tracks.ids.tolist()
        alive = set(ids)
        slots = [tid if tid in alive else -1 for tid in self.slots.tolist()]
        slot_of = {tid: k for k, tid in enumerate(slots) if tid >= 0}
        free = iter([k for k, tid in enumerate(slots) if tid < 0])  # lowest first
        out = [-1] * len(ids)
        for j in np.argsort(np.hypot(*(tracks.position - self.position).T), kind="stable").tolist():
            k = slot_of.get(ids[j])
            if k is None:
                k = next(free, None)
                if k is None:
                    continue
                slots[k] = ids[j]
            out[j] = k
        self.slots[:] = slots
        return np.array(out, dtype=np.int64)

    # ------------------------------------------------------------------ observation
    def observation(self, now_s: float, ego_names: tuple[str, ...], routes_ahead: np.ndarray) -> dict[str, np.ndarray]:
        """The RSU agent's observation (layout in :mod:`coopdrive.layout`), RSU frame."""
        tracks_obs = np.zeros((MAX_TRACKS, len(TrackFeature)), np.float32)
        tracks_mask = np.zeros(MAX_TRACKS, bool)
        t = self.confirmed()
        if t is not None and len(t):
            slot = self._assign_slots(t)
            j = np.flatnonzero(slot >= 0)
            k = slot[j]
            cls = t.classes[j]
            sent = [self.last_sent.get(tid) for tid in t.ids[j].tolist()]
            # all rows at once, in float64 as the features are computed, cast to float32 on
            # the one assignment (TrackFeature's columns are 0..13 in this order)
            tracks_obs[k] = np.column_stack([
                t.position[j] - self.position, t.velocity[j],  # X, Y, VX, VY
                np.sin(t.heading[j]), np.cos(t.heading[j]), t.length[j], t.width[j],
                cls == _VEHICLE, cls == _PEDESTRIAN, cls == _CYCLIST,
                np.hypot(t.position_sigma[j, 0], t.position_sigma[j, 1]),  # POS_SIGMA
                [MAX_AGE_S if ts is None else min(now_s - ts, MAX_AGE_S) for ts in sent],  # SINCE_SENT
                np.minimum(t.age_s[j], MAX_AGE_S),  # AGE
            ])
            tracks_mask[k] = True
        egos = np.zeros((len(ego_names), len(EgoFeature)), np.float32)
        egos_mask = np.zeros(len(ego_names), bool)
        for e, name in enumerate(ego_names):
            if name not in self.ego_bsm:
                continue
            arrival, bsm, xy = self.ego_bsm[name]
            heading = bsm.heading_rad or 0.0
            speed = bsm.speed_mps or 0.0
            egos[e] = (*(xy - self.position), speed * np.cos(heading), speed * np.sin(heading),
                       np.sin(heading), np.cos(heading), min(now_s - arrival, MAX_AGE_S))
            egos_mask[e] = True
        routes = (routes_ahead - self.position).astype(np.float32) * egos_mask[:, None, None]
        return {"tracks": tracks_obs, "tracks_mask": tracks_mask, "egos": egos, "egos_mask": egos_mask,
                "routes": routes}

    # ------------------------------------------------------------------ sending
    def track_priorities(self, tracks: TrackSet, priorities: np.ndarray) -> np.ndarray:
        """(T,) the agent's priority for each track, through its slot (0 without a slot)."""
        slot_of_id = {int(tid): k for k, tid in enumerate(self.slots) if tid >= 0}
        return np.array([float(priorities[slot_of_id[int(i)]]) if int(i) in slot_of_id else 0.0
                         for i in tracks.ids])

    def send(self, now_s: float, priorities: np.ndarray, channel: Channel,
             receivers: dict[str, np.ndarray]) -> SendResult | None:
        """Write and send an SDSM of the tracks with positive priority, highest first;
        None when the link is not due (message rate) or nothing is chosen.

        The tracks take the send path of :mod:`coopdrive.v2x.send_path` (track list,
        ordering, SDSM objects), the one a log replay takes, so replaying a log with its
        own settings gives back the tokens the ego saw online.
        """
        self.last_frame = None
        if not channel.due(now_s, self.name):
            return None
        t = self.confirmed()
        if t is None or len(t) == 0:
            return None
        offered = track_list(t, self.index, now_s, self.track_priorities(t, priorities))
        result, order = send_tracks(channel, self.name, self.writer, offered, now_s, self.position, receivers)
        if result is not None and result.status == "sent":  # (the packer advanced the message counter)
            self.last_frame = result.frame
            for i in result.items:
                self.last_sent[int(offered["track_id"][order[i]])] = now_s
        return result
