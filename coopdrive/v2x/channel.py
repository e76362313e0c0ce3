"""The radio channel between V2X senders and receivers, in simulation time.

A :class:`Link` is one sender's broadcast: it has a message rate, a byte budget (a
token bucket of ``budget_bytes_per_s`` filling up to ``burst_bytes``; it starts full)
and, per receiver, a range check, a latency (fixed + uniform jitter) and a loss process
(none, independent, or Gilbert-Elliott bursts), all from :class:`~coopdrive.v2x.config.LinkConfig`.

Use, once per step or sub-step (the env calls it at its 0.5 s policy steps):

    channel = Channel(config, rng)                       # rng: numpy Generator from reset(seed)
    if channel.due(now_s, "rsu_0"):
        packer = writer.packer(now_s, objects_by_priority)    # coopdrive.v2x.writer.SdsmWriter
        result = channel.send(now_s, "rsu_0", packer, rsu_xy, {"ego_0": ego_xy})
    for d in channel.deliver(now_s, "ego_0"):            # Delivery(frame, sender, sent_s, arrival_s)
        msg = decode_sdsm(d.frame)

``send`` asks the packer for the best frame within the bytes the bucket holds now (the
packer decides what fits by exact UPER sizes), charges the bucket the frame's real
size, and schedules one copy per receiver in range unless that copy is lost. A frame
arrives at ``sent + latency``; ``deliver(now_s, r)`` returns every copy for ``r`` that
has arrived by ``now_s``, oldest first, and counts its bytes as received.

Determinism: every send draws exactly three uniforms per listed receiver (sorted by
name), whatever the loss model and range outcome, so the same seed and calls give the
same deliveries bit for bit. Bytes are those of the J2735 MessageFrame; the IEEE 1609.2
security envelope and the lower layers are not counted.
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import asdict, dataclass, field
from typing import Literal, Mapping, NamedTuple, Protocol, Sequence

import numpy as np

from coopdrive.v2x.config import ChannelConfig, LinkConfig
from coopdrive.v2x.errors import V2XValueError
from coopdrive.v2x.writer import Packed

_EPS_S = 1e-9  # [s] tolerance on time comparisons (rate slots, arrivals)


class Packer(Protocol):
    """Builds the best frame within a byte budget (see :class:`~coopdrive.v2x.writer.SdsmPacker`);
    ``len`` is the number of items (objects) offered."""

    def pack(self, max_bytes: float) -> Packed | None: ...

    def __len__(self) -> int: ...


class FixedFrame:
    """A frame that goes whole or not at all (a BSM, a MAP)."""

    def __init__(self, frame: bytes) -> None:
        self.frame = bytes(frame)

    def pack(self, max_bytes: float) -> Packed | None:
        return Packed(self.frame, (0,)) if len(self.frame) <= max_bytes else None

    def __len__(self) -> int:
        return 1


class Delivery(NamedTuple):
    """One received copy of a frame."""

    frame: bytes  # the UPER MessageFrame
    sender: str  # the link it came over
    sent_s: float  # [s] simulation time it was sent
    arrival_s: float  # [s] simulation time it arrived


SendStatus = Literal["sent", "rate_limited", "over_budget", "empty"]


@dataclass(frozen=True)
class SendResult:
    """What :meth:`Channel.send` did."""

    status: SendStatus  # sent; rate_limited (before the next slot); over_budget (nothing fits); empty
    frame: bytes | None = None  # the frame sent, if any
    items: tuple[int, ...] = ()  # indices of the offered items the frame carries
    scheduled: tuple[str, ...] = ()  # receivers whose copy is on its way
    lost: tuple[str, ...] = ()  # receivers in range whose copy was lost
    out_of_range: tuple[str, ...] = ()  # receivers beyond the link's range


@dataclass
class ReceiverStats:
    """Counters of one receiver on one link."""

    messages_received: int = 0  # copies returned by deliver()
    bytes_received: int = 0  # [B] their frame bytes
    messages_lost: int = 0  # copies lost (receiver in range)
    messages_out_of_range: int = 0  # copies not sent because the receiver was beyond range
    latency_sum_s: float = 0.0  # [s] sum of latencies of received copies


@dataclass
class LinkStats:
    """Counters of one link (a sender's broadcast)."""

    messages_sent: int = 0  # frames put on the air
    bytes_sent: int = 0  # [B] their frame bytes (once per broadcast)
    refused_rate: int = 0  # send() calls before the next slot of the message rate
    refused_budget: int = 0  # send() calls where nothing fitted the bucket
    refused_empty: int = 0  # send() calls with nothing to send
    items_offered: int = 0  # objects offered to the packer with sent frames and refusals
    items_sent: int = 0  # objects carried by sent frames
    receivers: dict[str, ReceiverStats] = field(default_factory=dict)

    def as_dict(self) -> dict:
        return asdict(self)


class TokenBucket:
    """Bytes a link may send: fills at ``rate`` B/s up to ``burst`` B; starts full."""

    def __init__(self, rate_bytes_per_s: float, burst_bytes: int) -> None:
        self.rate = float(rate_bytes_per_s)
        self.burst = float(burst_bytes)
        self.tokens = float(burst_bytes)
        self.time_s: float | None = None

    def level(self, now_s: float) -> float:
        """[B] tokens at ``now_s`` (time never runs backwards here)."""
        if self.time_s is not None and now_s > self.time_s:
            if math.isinf(self.rate):
                self.tokens = self.burst
            else:
                self.tokens = min(self.burst, self.tokens + self.rate * (now_s - self.time_s))
        if self.time_s is None or now_s > self.time_s:
            self.time_s = now_s
        return self.tokens

    def available(self, now_s: float) -> int:
        """[B] whole bytes that may be sent at ``now_s``."""
        return int(math.floor(self.level(now_s) + 1e-9))

    def take(self, n_bytes: int, now_s: float) -> None:
        level = self.level(now_s)
        if n_bytes > level + 1e-9:
            raise V2XValueError(f"token bucket: {n_bytes} B requested, {level:.3f} B available", "burst_bytes")
        self.tokens = level - n_bytes


class _GilbertElliott:
    """Per-receiver state of a Gilbert-Elliott chain (True = bad)."""

    def __init__(self) -> None:
        self.bad: dict[str, bool] = {}

    def step(self, receiver: str, u_state: float, cfg) -> bool:
        if receiver not in self.bad:
            pi_bad = cfg.p_good_to_bad / (cfg.p_good_to_bad + cfg.p_bad_to_good)
            self.bad[receiver] = u_state < pi_bad  # first message: stationary distribution
        elif self.bad[receiver]:
            self.bad[receiver] = not (u_state < cfg.p_bad_to_good)
        else:
            self.bad[receiver] = u_state < cfg.p_good_to_bad
        return self.bad[receiver]


class Link:
    """One sender's broadcast link: rate slots, token bucket, losses, counters."""

    def __init__(self, sender: str, config: LinkConfig) -> None:
        self.sender = sender
        self.config = config
        self.bucket = TokenBucket(config.budget_bytes_per_s, config.burst_bytes)
        self.last_sent_s: float | None = None
        self.stats = LinkStats()
        self._ge = _GilbertElliott()

    def due(self, now_s: float) -> bool:
        """Whether a message may go out at ``now_s`` under the link's message rate."""
        if self.last_sent_s is None:
            return True
        return now_s - self.last_sent_s >= 1.0 / self.config.rate_hz - _EPS_S

    def receiver_stats(self, receiver: str) -> ReceiverStats:
        return self.stats.receivers.setdefault(receiver, ReceiverStats())

    def is_lost(self, receiver: str, u_state: float, u_loss: float) -> bool:
        cfg = self.config
        if cfg.loss == "none":
            return False
        if cfg.loss == "independent":
            return u_loss < cfg.loss_prob
        ge = cfg.gilbert_elliott
        bad = self._ge.step(receiver, u_state, ge)
        return u_loss < (ge.loss_bad if bad else ge.loss_good)


class Channel:
    """All links of a scene; one instance per episode (build it in ``reset``)."""

    def __init__(self, config: ChannelConfig, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.config = config
        self.rng = rng
        self.links: dict[str, Link] = {}
        self._inbox: dict[str, list] = {}
        self._seq = itertools.count()
        self._now_s = -math.inf

    def link(self, sender: str) -> Link:
        """The link of ``sender`` (created on first use with its configuration)."""
        if sender not in self.links:
            self.links[sender] = Link(sender, self.config.link_for(sender))
        return self.links[sender]

    def due(self, now_s: float, sender: str) -> bool:
        """Whether ``sender`` may send at ``now_s`` (its message rate)."""
        return self.link(sender).due(now_s)

    def available_bytes(self, now_s: float, sender: str) -> int:
        """[B] the largest frame ``sender`` could send at ``now_s``."""
        self._advance(now_s)
        return self.link(sender).bucket.available(now_s)

    def send(self, now_s: float, sender: str, packer: Packer, sender_xy: Sequence[float],
             receivers: Mapping[str, Sequence[float]]) -> SendResult:
        """Send the best frame ``packer`` makes within the budget to ``receivers``.

        ``sender_xy`` and the receivers' positions are world coordinates [m] at
        ``now_s`` (2 or 3 values; the sender itself is skipped if listed).
        """
        self._advance(now_s)
        link = self.link(sender)
        stats = link.stats
        names = sorted(r for r in receivers if r != sender)
        draws = self.rng.random((len(names), 3))  # drawn on every call: stable streams
        offered = len(packer)
        if not link.due(now_s):
            stats.refused_rate += 1
            return SendResult("rate_limited")
        if offered == 0:
            stats.refused_empty += 1
            return SendResult("empty")
        stats.items_offered += offered
        packed = packer.pack(link.bucket.available(now_s))
        if packed is None:
            stats.refused_budget += 1
            return SendResult("over_budget")
        frame = packed.frame
        link.bucket.take(len(frame), now_s)
        link.last_sent_s = now_s
        stats.messages_sent += 1
        stats.bytes_sent += len(frame)
        stats.items_sent += len(packed.items)
        cfg = link.config
        origin = np.asarray(sender_xy, dtype=np.float64)
        scheduled, lost, far = [], [], []
        for name, row in zip(names, draws.tolist()):
            u_state, u_loss, u_jitter = row
            rstats = link.receiver_stats(name)
            where = np.asarray(receivers[name], dtype=np.float64)
            n = min(len(where), len(origin))
            if float(np.linalg.norm(where[:n] - origin[:n])) > cfg.range_m:
                rstats.messages_out_of_range += 1
                far.append(name)
                continue
            if link.is_lost(name, u_state, u_loss):
                rstats.messages_lost += 1
                lost.append(name)
                continue
            arrival = now_s + cfg.latency_s + cfg.jitter_s * u_jitter
            heapq.heappush(self._inbox.setdefault(name, []),
                           (arrival, next(self._seq), Delivery(frame, sender, now_s, arrival)))
            scheduled.append(name)
        return SendResult("sent", frame, packed.items, tuple(scheduled), tuple(lost), tuple(far))

    def deliver(self, now_s: float, receiver: str) -> list[Delivery]:
        """Every copy for ``receiver`` that has arrived by ``now_s``, oldest first."""
        self._advance(now_s)
        inbox = self._inbox.get(receiver, [])
        out: list[Delivery] = []
        while inbox and inbox[0][0] <= now_s + _EPS_S:
            d = heapq.heappop(inbox)[2]
            rstats = self.link(d.sender).receiver_stats(receiver)
            rstats.messages_received += 1
            rstats.bytes_received += len(d.frame)
            rstats.latency_sum_s += d.arrival_s - d.sent_s
            out.append(d)
        return out

    def in_flight(self, receiver: str) -> int:
        """Copies on their way to ``receiver``."""
        return len(self._inbox.get(receiver, []))

    def bytes_sent(self, sender: str) -> int:
        """[B] total frame bytes ``sender`` has put on the air."""
        return self.link(sender).stats.bytes_sent

    def bytes_received(self, receiver: str) -> int:
        """[B] total frame bytes ``receiver`` has received, over all links."""
        return sum(l.stats.receivers[receiver].bytes_received
                   for l in self.links.values() if receiver in l.stats.receivers)

    def stats(self) -> dict[str, dict]:
        """Counters of every link, as plain dicts (for infos and logs)."""
        return {name: link.stats.as_dict() for name, link in sorted(self.links.items())}

    def _advance(self, now_s: float) -> None:
        if not math.isfinite(now_s):
            raise V2XValueError(f"now_s={now_s!r} is not a finite time", "now_s")
        if now_s < self._now_s - _EPS_S:
            raise V2XValueError(f"now_s={now_s} is before the channel's last time {self._now_s}", "now_s")
        self._now_s = max(self._now_s, now_s)
