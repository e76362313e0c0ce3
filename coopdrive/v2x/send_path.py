"""The RSU -> ego send path: an RSU's track list, the order it is offered in, the SDSM
objects written from it, the channel and the ego's tokens.

The environment's roadside units and the offline replay of a driving log both send
through this module, so "replaying a log with its own settings gives back the tokens
the ego saw online" holds by construction (a test checks it):

    TrackSet -> track list (struct of arrays at send precision, :func:`track_list`)
      -> :func:`order_tracks` (the RSU policy's priorities, highest first)
      -> DetectedObjectData values, offsets from the RSU's refPos, converted for all
         tracks at once (``SdsmWriter.packer_from_world``; the same values as the
         DetectedObjects of :func:`tracks_to_objects` give)
      -> SdsmPacker (exact UPER sizes, highest priority first, within the bucket)
      -> Channel (rate slots, token bucket, latency, loss) -> ego inbox
      -> receive_sdsm (columns) -> object_tokens (ego frame of the ego's pose estimate)

A driving log stores each RSU's track list exactly as :data:`TRACK_FIELDS` lays it out
(its ``rsu_tracks`` column), so a different budget, latency, object dropout or detection
noise can be applied offline. :class:`ReplayContext` is what the path needs to know
about a scenario (geo origin, RSU sites, channel, SDSM and token settings); it goes
into a log's manifest under ``replay``, so offline replay needs no simulator.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from coopdrive.config import from_dict, jsonable
from coopdrive.conventions import DEFAULT_GEO_ORIGIN_ALT_M, DEFAULT_GEO_ORIGIN_DEG
from coopdrive.v2x.config import ChannelConfig, SdsmConfig, TokenConfig

# The codec, channel and token modules are imported where they are used: reading a log
# without replay never needs them (nor the ASN.1 compile they trigger).

WORLD_GEO_ORIGIN = (*DEFAULT_GEO_ORIGIN_DEG, DEFAULT_GEO_ORIGIN_ALT_M)  # (lat deg, lon deg, alt m): WorldConfig's default

# (name, numpy dtype) of each array of a track list (one entry per track). The float32
# members are the precision at which a track is sent and logged: the env sends what a
# log can store, so replaying the log reproduces the SDSMs bit for bit.
TRACK_FIELDS: tuple[tuple[str, type], ...] = (
    ("rsu", np.int8),  # index of the RSU that tracks it
    ("send_time_s", np.float64),  # [s] simulation time of the send
    ("track_id", np.int64),  # the tracker's id
    ("cls", np.int8),  # ObjectClass
    ("x", np.float64), ("y", np.float64),  # [m] world east, north
    ("z", np.float32),  # [m] height above the ground plane
    ("vx", np.float32), ("vy", np.float32),  # [m/s] world east, north
    ("heading", np.float32),  # [rad] counter-clockwise from east
    ("length", np.float32), ("width", np.float32), ("height", np.float32),  # [m]
    ("sigma_x", np.float32), ("sigma_y", np.float32),  # [m] 1-sigma east, north
    ("sigma_speed", np.float32),  # [m/s] 1-sigma
    ("sigma_heading", np.float32),  # [rad] 1-sigma
    ("age_s", np.float32),  # [s] since the track was born
    ("since_update_s", np.float32),  # [s] since its last detection
    ("priority", np.float32),  # the RSU policy's action for the track; NaN when none was given
)


def rsu_source_id(index: int) -> bytes:
    """The SDSM sourceID (4-byte temporary id) of the scenario's RSU ``index``: "RSU0", .."""
    return f"RSU{index}".encode()


@dataclass(frozen=True)
class RsuSite:
    """One RSU as the SDSM path sees it."""

    position_m: tuple[float, float, float] = (0.0, 0.0, 6.0)  # world east, north, up of the refPos [m]
    source_id: str = rsu_source_id(0).hex()  # its 4-byte temporary id, hex

    def __post_init__(self) -> None:
        if len(self.position_m) != 3:
            raise ValueError(f"RsuSite.position_m={self.position_m!r} must be (east, north, up) [m]")
        if len(bytes.fromhex(self.source_id)) != 4:
            raise ValueError(f"RsuSite.source_id={self.source_id!r} must be 4 bytes in hex")


@dataclass(frozen=True)
class ReplayContext:
    """A scenario's V2X settings, as JSON in the manifest (``replay.<scenario>``)."""

    geo_origin: tuple[float, float, float] = WORLD_GEO_ORIGIN  # (lat [deg], lon [deg], alt [m]) of the world origin
    rsus: tuple[RsuSite, ...] = (RsuSite(),)  # RSU i of rsu_tracks.rsu == i, sender name "rsu_i"
    channel: ChannelConfig = field(default_factory=ChannelConfig)  # the scenario's links as logged
    sdsm: SdsmConfig = field(default_factory=SdsmConfig)  # what the RSUs write
    tokens: TokenConfig = field(default_factory=TokenConfig)  # how the ego builds tokens

    def to_dict(self) -> dict[str, Any]:
        return jsonable(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "ReplayContext":
        return from_dict(cls, _from_json(dict(data)), source="manifest.json replay")


def _from_json(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _from_json(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_from_json(v) for v in x]
    if x in ("inf", "-inf"):
        return float(x)
    return x


def track_list(tracks: Any, rsu: int, send_time_s: float, priority: Sequence[float] | None = None,
               z: Sequence[float] | float = 0.0) -> dict[str, np.ndarray]:
    """One RSU's confirmed tracks (a :class:`~coopdrive.tracking.TrackSet`, or anything with
    its arrays) as a track list laid out as :data:`TRACK_FIELDS`, in the tracker's order.

    ``priority``: the RSU policy's action per track (same order), NaN when absent;
    ``z``: track heights above the ground plane [m] (the tracker is planar).
    """
    from coopdrive.tracking import TrackStatus  # (lazily: reading a log needs no tracker)

    n = len(tracks.ids)
    status = getattr(tracks, "status", None)
    keep = np.ones(n, bool) if status is None else np.asarray(status) == TrackStatus.CONFIRMED  # only these are sent
    if not keep.any():
        return {name: np.zeros(0, dtype=dtype) for name, dtype in TRACK_FIELDS}
    prio = np.full(n, np.nan) if priority is None else np.asarray(priority, dtype=np.float64)
    if prio.shape != (n,):
        raise ValueError(f"priority has shape {prio.shape}; expected one value per track ({n},)")
    position = np.asarray(tracks.position, dtype=np.float64)
    velocity = np.asarray(tracks.velocity, dtype=np.float64)
    sigma = np.asarray(tracks.position_sigma, dtype=np.float64).reshape(n, 2)
    values = {
        "rsu": np.full(n, rsu), "send_time_s": np.full(n, float(send_time_s)), "track_id": tracks.ids,
        "cls": tracks.classes, "x": position[:, 0], "y": position[:, 1], "z": np.broadcast_to(z, (n,)),
        "vx": velocity[:, 0], "vy": velocity[:, 1], "heading": tracks.heading, "length": tracks.length,
        "width": tracks.width, "height": tracks.height, "sigma_x": sigma[:, 0], "sigma_y": sigma[:, 1],
        "sigma_speed": tracks.speed_sigma, "sigma_heading": tracks.heading_sigma, "age_s": tracks.age_s,
        "since_update_s": tracks.time_since_update_s, "priority": prio,
    }
    return {name: np.asarray(values[name])[keep].astype(dtype) for name, dtype in TRACK_FIELDS}


def order_tracks(tracks: Mapping[str, np.ndarray], ego_xy: np.ndarray) -> np.ndarray:
    """Indices of the tracks to offer, highest priority first.

    The logged priority (the RSU policy's action) decides and priority 0 means "do not
    send"; tracks without one (NaN) come last; ties go to the track nearest to any ego,
    then the smaller track id.
    """
    n = len(tracks["track_id"])
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    prio = np.asarray(tracks["priority"], dtype=np.float64)
    prio = np.where(np.isnan(prio), -np.inf, prio)
    xy = np.stack([tracks["x"], tracks["y"]], axis=-1)  # (n, 2)
    ego_xy = np.asarray(ego_xy, dtype=np.float64).reshape(-1, 2)
    dist = np.min(np.linalg.norm(xy[:, None, :] - ego_xy[None], axis=-1), axis=1) if len(ego_xy) else np.zeros(n)
    order = np.lexsort((np.asarray(tracks["track_id"]), dist, -prio))
    return order[prio[order] != 0]


def tracks_to_objects(tracks: Mapping[str, np.ndarray], order: Sequence[int], writer: Any,
                      send_time_s: float) -> list:
    """A track list (:data:`TRACK_FIELDS`, world frame) -> SDSM DetectedObjects in ``order``,
    by the writer's own conversion (``SdsmWriter.objects_from_world``)."""
    if len(order) == 0:
        return []
    return writer.objects_from_world(send_time_s, **_world_columns(tracks, order))


def _world_columns(tracks: Mapping[str, np.ndarray], order: Sequence[int]) -> dict[str, np.ndarray]:
    """The arguments of ``SdsmWriter.objects_from_world`` (and ``packer_from_world``)
    for the tracks ``order`` of a track list."""
    t = {k: np.asarray(v)[np.asarray(order, dtype=np.int64)] for k, v in tracks.items()}
    return dict(
        ids=t["track_id"] % 65536, classes=t["cls"],
        position=np.stack([t["x"], t["y"], t["z"]], -1), velocity=np.stack([t["vx"], t["vy"]], -1),
        heading=t["heading"], length=t["length"], width=t["width"], height=t["height"],
        measured_s=t["send_time_s"], pos_sigma_m=np.maximum(t["sigma_x"], t["sigma_y"]),
        speed_sigma_mps=t["sigma_speed"], heading_sigma_rad=t["sigma_heading"])


def send_tracks(channel: Any, sender: str, writer: Any, tracks: Mapping[str, np.ndarray], now_s: float,
                sender_xy: Sequence[float], receivers: Mapping[str, Sequence[float]]) -> tuple[Any, np.ndarray]:
    """Offer one RSU's track list to ``channel`` as ``sender``: ordered by
    :func:`order_tracks` towards the ``receivers`` (name -> world position), written as
    SDSM objects by ``writer`` and packed within the link's budget.

    Returns (the channel's ``SendResult``, the offered order). When no track has a
    positive priority nothing is offered and the channel is not asked (None): the
    channel draws on every send, so the online RSU and a log replay must skip alike.
    """
    ego_xy = np.array([np.asarray(p, np.float64)[:2] for p in receivers.values()]).reshape(-1, 2)
    order = order_tracks(tracks, ego_xy)
    if not order.size:
        return None, order
    packer = writer.packer_from_world(now_s, **_world_columns(tracks, order))  # = packer(tracks_to_objects(..))
    return channel.send(now_s, sender, packer, sender_xy, receivers), order


class V2xPath:
    """One episode's RSU -> ego path replayed from track lists: writers, channel and each
    ego's inbox (the environment runs the same steps with its live RSUs and egos).

    Call :meth:`send` for each RSU's new track list, then :meth:`receive` for each ego,
    once per step, in time order.
    """

    def __init__(self, context: ReplayContext, channel: ChannelConfig | None = None,
                 rng: np.random.Generator | None = None) -> None:
        from coopdrive.v2x.channel import Channel
        from coopdrive.v2x.geodesy import GeoOrigin
        from coopdrive.v2x.writer import SdsmWriter

        self.context = context
        self.channel_config = channel or context.channel
        lat, lon, alt = context.geo_origin
        self.origin = GeoOrigin(float(lat), float(lon), float(alt))
        self.channel = Channel(self.channel_config, rng if rng is not None else np.random.default_rng(0))
        self.writers = [SdsmWriter(context.sdsm, self.origin, site.position_m, bytes.fromhex(site.source_id))
                        for site in context.rsus]
        self.inbox: dict[str, list[tuple[float, Any]]] = {}  # ego -> (arrival time, ReceivedSdsm)

    def send(self, now_s: float, rsu: int, tracks: Mapping[str, np.ndarray],
             egos: Mapping[str, np.ndarray]) -> bytes | None:
        """Offer RSU ``rsu``'s track list (its own entries only) to the channel at ``now_s``.

        ``egos``: world (x, y) of every receiver. Returns the frame sent, if any.
        """
        if not 0 <= rsu < len(self.writers):
            raise ValueError(f"rsu_tracks names RSU {rsu}; the replay context has {len(self.writers)}")
        name = f"rsu_{rsu}"
        if not self.channel.due(now_s, name):
            return None  # keeps the writer's message counter where the online RSU had it
        receivers = {k: np.asarray(v, np.float64)[:2] for k, v in egos.items()}
        site = self.context.rsus[rsu].position_m
        result, _ = send_tracks(self.channel, name, self.writers[rsu], tracks, now_s, site[:2], receivers)
        return None if result is None else result.frame

    def receive(self, now_s: float, ego: str, pose: Sequence[float]) -> tuple[list[bytes], Any]:
        """Frames that reached ``ego`` by ``now_s`` and its ObjectTokens (tokens, mask, keys)
        for an ego at ``pose`` = (x [m], y [m], heading [rad]), its own estimate."""
        from coopdrive.v2x.geodesy import Pose
        from coopdrive.v2x.sdsm_received import receive_sdsm
        from coopdrive.v2x.tokens import object_tokens

        deliveries = self.channel.deliver(now_s, ego)
        slowest = min([self.channel_config.default.rate_hz]
                      + [s.link.rate_hz for s in self.channel_config.per_sender])
        keep_s = self.context.tokens.max_age_s + 1.0 / slowest  # older objects are dropped anyway
        box = [(t, m) for t, m in self.inbox.get(ego, []) if t >= now_s - keep_s]
        box += [(d.arrival_s, receive_sdsm(d.frame)) for d in deliveries]
        self.inbox[ego] = box
        epoch = self.writers[0].epoch  # every writer shares the SDSM config's epoch
        x, y, heading = (float(v) for v in pose[:3])
        tokens = object_tokens([m for _, m in box], Pose(x, y, heading), self.origin, now_s,
                               self.context.tokens, epoch)
        return [d.frame for d in deliveries], tokens


def split_by_rsu(tracks: Mapping[str, np.ndarray]) -> dict[int, dict[str, np.ndarray]]:
    """Several RSUs' track lists in one (a log row's rsu_tracks) -> {rsu index: that RSU's
    list}, RSUs ascending."""
    rsu = np.asarray(tracks["rsu"])
    return {int(r): {k: np.asarray(v)[rsu == r] for k, v in tracks.items()} for r in np.unique(rsu)}
