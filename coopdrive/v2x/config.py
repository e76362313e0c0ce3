"""Settings of the V2X stack: the channel between senders and receivers, the SDSM an
RSU writes, and the object tokens a receiver builds.

All are frozen dataclasses with plain TOML-readable fields, filled by
:func:`coopdrive.config.from_dict`; each validates itself in ``__post_init__`` with a
message that prints the bad value.

A *link* is one sender's broadcast channel (an RSU's SDSMs, an ego's BSMs): it has a
message rate and a byte budget (a token bucket) shared by everything that sender
transmits, and per receiver a latency, a range and a loss process (each receiver draws
its own latency and loss, as radios do). The IEEE 1609.2 security envelope and the
lower layers (WSMP, LLC, MAC, PHY) are not counted in any byte figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from datetime import datetime
from typing import Literal

from coopdrive.config import check

LossModel = Literal["none", "independent", "gilbert_elliott"]
ContentLevel = Literal["minimal", "vehicle", "full"]
EquipmentType = Literal["unknown", "rsu", "obu", "vru"]
SelfEcho = Literal["drop", "keep"]


def _prob(x: float) -> bool:
    return 0.0 <= x <= 1.0


@dataclass(frozen=True)
class GilbertElliottConfig:
    """Two-state Markov (Gilbert-Elliott) burst loss, stepped once per message and receiver.

    The stationary probability of the bad state is
    ``p_good_to_bad / (p_good_to_bad + p_bad_to_good)``; the mean loss rate is
    ``pi_bad * loss_bad + (1 - pi_bad) * loss_good``; the mean bad-burst length is
    ``1 / p_bad_to_good`` messages.
    """

    p_good_to_bad: float = 0.05  # [1] per message, probability good -> bad
    p_bad_to_good: float = 0.3  # [1] per message, probability bad -> good
    loss_good: float = 0.0  # [1] loss probability in the good state
    loss_bad: float = 0.8  # [1] loss probability in the bad state

    def __post_init__(self) -> None:
        for name in ("p_good_to_bad", "p_bad_to_good", "loss_good", "loss_bad"):
            check(_prob(getattr(self, name)), name, getattr(self, name), "0 <= p <= 1")
        check(
            self.p_good_to_bad + self.p_bad_to_good > 0,
            "p_good_to_bad + p_bad_to_good",
            self.p_good_to_bad + self.p_bad_to_good,
            "> 0 (otherwise the chain never leaves its start state)",
        )

    @property
    def mean_loss(self) -> float:
        """[1] stationary loss rate."""
        pi_bad = self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)
        return pi_bad * self.loss_bad + (1.0 - pi_bad) * self.loss_good


@dataclass(frozen=True)
class LinkConfig:
    """One sender's broadcast link."""

    rate_hz: float = 2.0  # [Hz] message rate: at most one message per 1/rate_hz s
    budget_bytes_per_s: float = 1408.0  # [B/s] token-bucket fill rate (the paper's 1408 B/s); inf = unlimited
    burst_bytes: int = 1408  # [B] token-bucket capacity; the bucket starts full
    latency_s: float = 0.02  # [s] fixed part of the delivery latency
    jitter_s: float = 0.01  # [s] random part: uniform in [0, jitter_s], drawn per receiver
    range_m: float = 300.0  # [m] receivers farther than this from the sender get nothing; inf = no limit
    loss: LossModel = "independent"  # which loss process applies
    loss_prob: float = 0.0  # [1] per message and receiver, for loss = "independent"
    gilbert_elliott: GilbertElliottConfig = field(default_factory=GilbertElliottConfig)  # for "gilbert_elliott"

    def __post_init__(self) -> None:
        check(
            0 < self.rate_hz <= 100 and math.isfinite(self.rate_hz),
            "rate_hz", self.rate_hz, "0 < rate_hz <= 100",
        )
        check(self.budget_bytes_per_s > 0, "budget_bytes_per_s", self.budget_bytes_per_s, "> 0 (inf allowed)")
        check(self.burst_bytes > 0, "burst_bytes", self.burst_bytes, "> 0")
        check(
            0 <= self.latency_s <= 10 and math.isfinite(self.latency_s),
            "latency_s", self.latency_s, "0 <= latency_s <= 10",
        )
        check(
            0 <= self.jitter_s <= 10 and math.isfinite(self.jitter_s),
            "jitter_s", self.jitter_s, "0 <= jitter_s <= 10",
        )
        check(self.range_m > 0, "range_m", self.range_m, "> 0 (inf allowed)")
        check(_prob(self.loss_prob), "loss_prob", self.loss_prob, "0 <= loss_prob <= 1")

    @property
    def mean_loss(self) -> float:
        """[1] the configured long-run loss rate of the selected model."""
        if self.loss == "none":
            return 0.0
        if self.loss == "independent":
            return self.loss_prob
        return self.gilbert_elliott.mean_loss


@dataclass(frozen=True)
class SenderLinkConfig:
    """A link setting for one named sender (e.g. ``rsu_1``), replacing the default."""

    sender: str  # agent name of the sender, e.g. "rsu_0" or "ego_1"
    link: LinkConfig = field(default_factory=LinkConfig)  # its link; unset keys take LinkConfig's defaults

    def __post_init__(self) -> None:
        check(bool(self.sender.strip()), "sender", self.sender, "a non-empty agent name")


@dataclass(frozen=True)
class ChannelConfig:
    """The radio channel: a default link for every sender, with per-sender replacements."""

    default: LinkConfig = field(default_factory=LinkConfig)  # link of every sender not listed below
    per_sender: tuple[SenderLinkConfig, ...] = ()  # replacements, at most one per sender

    def __post_init__(self) -> None:
        names = [s.sender for s in self.per_sender]
        dup = sorted({n for n in names if names.count(n) > 1})
        check(not dup, "per_sender", dup, "each sender listed at most once")

    def link_for(self, sender: str) -> LinkConfig:
        """The link configuration that applies to ``sender``."""
        for item in self.per_sender:
            if item.sender == sender:
                return item.link
        return self.default


@dataclass(frozen=True)
class SdsmConfig:
    """What an RSU writes into its Sensor Data Sharing Messages.

    Content levels (bytes per object in UPER, see ``coopdrive sdsm size``):

    - ``minimal``: the mandatory members only (east/north offset, speed, heading, their
      confidences): 16 B per object;
    - ``vehicle``: + offsetZ and the size of the object (detVeh size/height/confidence
      for vehicles, detVRU basicType for pedestrians and cyclists, detObst size for
      animals and unknown objects): about 24 B per vehicle;
    - ``full``: + speedZ, accel4way with its confidences, vehicle attitude, class and
      classification confidence: about 39 B per vehicle.

    The message rate is the link's (``LinkConfig.rate_hz``), so the channel alone
    decides when a message may go out.
    """

    content: ContentLevel = "vehicle"  # which optional members each object carries
    max_objects: int = 16  # [1] most objects in one message (J3224 allows 1..256)
    equipment_type: EquipmentType = "rsu"  # the sender's J3224 equipmentType
    epoch_utc: str = "2024-06-01T12:00:00"  # ISO 8601 UTC wall-clock time of simulation time 0
    ref_pos_sigma_m: float = 0.05  # [m] 1-sigma horizontal accuracy of the sender's surveyed refPos
    ref_elevation_sigma_m: float = 0.1  # [m] 1-sigma accuracy of refPos elevation

    def __post_init__(self) -> None:
        check(1 <= self.max_objects <= 256, "max_objects", self.max_objects, "1..256")
        try:
            datetime.fromisoformat(self.epoch_utc)
        except ValueError:
            check(False, "epoch_utc", self.epoch_utc, "an ISO 8601 date-time, e.g. 2024-06-01T12:00:00")
        check(
            0 <= self.ref_pos_sigma_m < math.inf, "ref_pos_sigma_m", self.ref_pos_sigma_m, ">= 0, finite"
        )
        check(
            0 <= self.ref_elevation_sigma_m < math.inf,
            "ref_elevation_sigma_m", self.ref_elevation_sigma_m, ">= 0, finite",
        )


@dataclass(frozen=True)
class TokenConfig:
    """How a receiver turns decoded SDSM objects into the planner's 13-dim tokens."""

    max_tokens: int = 16  # [1] token budget M; beyond it the farthest objects are dropped
    extrapolate: bool = True  # move each object by its velocity over the message age
    max_age_s: float = 1.5  # [s] objects older than this (reception time - measurement time) are dropped
    max_range_m: float = 200.0  # [m] objects farther than this from the receiver are dropped
    # The RSU tracks the ego too and sends it back. "drop": the on-board unit recognises its
    # own echo (a received object inside its own box grown by self_echo_margin_m, at its own
    # GNSS pose), as a real OBU matching objects against its own pose does; "keep" leaves
    # it in (the ego could then read its own speed from it: for studying that leak).
    self_echo: SelfEcho = "drop"
    self_echo_margin_m: float = 1.0  # [m] added to each side of the ego's box for that test

    def __post_init__(self) -> None:
        check(1 <= self.max_tokens <= 256, "max_tokens", self.max_tokens, "1..256")
        check(self.self_echo in ("drop", "keep"), "self_echo", self.self_echo, "'drop' or 'keep'")
        check(self.self_echo_margin_m >= 0, "self_echo_margin_m", self.self_echo_margin_m, ">= 0")
        check(0 < self.max_age_s <= 60, "max_age_s", self.max_age_s, "0 < max_age_s <= 60")
        check(self.max_range_m > 0, "max_range_m", self.max_range_m, "> 0 (inf allowed)")
