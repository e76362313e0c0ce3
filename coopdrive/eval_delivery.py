"""What reached each ego in a closed-loop episode, read from the env after every step.

:class:`DeliveryProbe` feeds :class:`coopdrive.metrics.delivery.DeliveryLog` (hidden
road users on a conflicting path, and whether and how fresh the V2X inbox held them)
and sizes each SDSM the RSUs sent in its JSON form (X.697 JER, what a JSON-speaking
stack would put on the air) beside the UPER bytes the channel counts.

The probe is privileged and passive: it reads the ground truth (which road user an RSU
track follows) and the env's inboxes, and changes nothing, so an episode drives the
same with or without it.
"""

from __future__ import annotations

import numpy as np

from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.metrics.delivery import ROUTE_SAMPLE_M, DeliveryLog
from coopdrive.v2x import codec
from coopdrive.v2x.send_path import rsu_source_id
from coopdrive.v2x.tokens import message_time_s

OBJECT_ID_MODULUS = 65536  # an SDSM objectID is the tracker's id modulo 2^16 (J2735 ObjectID 0..65535)


class DeliveryProbe:
    """Call :meth:`after_reset` once and :meth:`after_step` after every env step;
    :meth:`ego_record` and :meth:`json_bytes_sent` give the episode's figures."""

    def __init__(self, env: CoopDriveEnv):
        self.env = env
        self._rsu_of_source = {rsu_source_id(rs.index): name for name, rs in env.roadside.items()}
        self.logs: dict[str, DeliveryLog] = {}
        self._sdsm_json = dict.fromkeys(env.rsu_names, 0)  # [B] per RSU, its SDSMs so far in JER
        self._map_json = 0  # [B] the scenario's MAP in JER (0: no MAP)
        if env.map_frame is not None:
            kind, value = codec.decode(env.map_frame)
            self._map_json = codec.json_bytes(kind, value)
        self._truth: dict[str, dict[int, int]] = {}  # per RSU: objectID -> truth id of its track
        # id(msg) -> (msg, [(truth id, measurement time or None)]): each received message, once
        self._message_truth: dict[int, tuple[object, list]] = {}

    def after_reset(self) -> None:
        env = self.env
        self.logs = {}
        for i, name in enumerate(env.ego_names):
            route = env.world.route(i)
            s = np.arange(0.0, route.length + ROUTE_SAMPLE_M, ROUTE_SAMPLE_M).clip(max=route.length)
            xy, _ = route.pose_at(s)
            self.logs[name] = DeliveryLog(xy, s)
        self._sdsm_json = dict.fromkeys(env.rsu_names, 0)
        self._truth = {n: {} for n in env.rsu_names}
        self._message_truth = {}
        self._observe(live=env.ego_names)
        self._learn_tracks()

    def after_step(self, live: list[str]) -> None:
        """``live``: the egos that took this step (an ego that left is no longer scored)."""
        env = self.env
        for name, rs in env.roadside.items():
            frame = rs.last_frame
            if frame is not None:
                kind, value = codec.decode(frame)
                self._sdsm_json[name] += codec.json_bytes(kind, value)
        self._observe(live)
        self._learn_tracks()

    def ego_record(self, name: str) -> dict:
        return self.logs[name].record()

    def json_bytes_sent(self) -> dict[str, int]:
        """[B] per RSU: its SDSMs and MAPs of the episode so far, in JER."""
        env, out = self.env, dict(self._sdsm_json)
        if env.map_frame is not None:
            for name in out:  # every MAP is the same frame: count them by the bytes of their link
                out[name] += env.channel.bytes_sent(f"{name}:map") // len(env.map_frame) * self._map_json
        return out

    # ------------------------------------------------------------------ internals
    def _learn_tracks(self) -> None:
        """Which road user each RSU track follows, as the next SDSM will carry it."""
        for name, rs in self.env.roadside.items():
            t = rs.confirmed()
            if t is not None and len(t):
                self._truth[name].update(zip((t.ids % OBJECT_ID_MODULUS).tolist(), t.truth_id.tolist()))

    def _message_users(self, msg, now_s: float, epoch) -> list[tuple[int, float]]:
        """(truth id, measurement time [s]) of each object of a received SDSM that follows a
        real road user, worked out the first time the message is seen: the tracks it was
        written from are those of the step before, and its objects never change after.
        A message with an incomplete time stamp is measured now (age 0, as the tokens take it)."""
        hit = self._message_truth.get(id(msg))
        if hit is not None and hit[0] is msg:
            users = hit[1]
        else:
            table = self._truth.get(self._rsu_of_source.get(msg.header.source_id, ""), {})
            stamp = message_time_s(msg, epoch)
            times = [None] * len(msg.columns.object_id) if stamp is None else \
                (stamp + msg.columns.time_offset_s).tolist()
            users = [(table[o], t) for o, t in zip(msg.columns.object_id, times) if table.get(o, -1) >= 0]
            self._message_truth[id(msg)] = (msg, users)
        return [(uid, now_s if t is None else t) for uid, t in users]

    def _observe(self, live) -> None:
        env = self.env
        snap = env.snapshot
        epoch = env.onboard[env.ego_names[0]].epoch if env.ego_names else None
        for i, name in enumerate(env.ego_names):
            if name not in live:
                continue
            row = snap.ego_rows[i]
            others = np.arange(len(snap)) != row
            ob = env.onboard[name]
            held: dict[int, float] = {}
            for _, msg in ob.inbox:
                for uid, t in self._message_users(msg, env.world.time_s, epoch):
                    if t > held.get(uid, -np.inf):
                        held[uid] = t
            self.logs[name].step(env.world.time_s, env.progress[name], snap.ids[others], snap.position[others],
                                 ob.visible[: len(snap)][others], held)
