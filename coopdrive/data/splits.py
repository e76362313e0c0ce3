"""Splits by episode, and seeded subsets of episodes for data-efficiency runs.

An episode's split comes from a hash of (split_seed, scenario, episode, seed): every
row of an episode lands in the same split (no leakage between train and val), and the
assignment of an episode never changes when more episodes are collected. A fraction
keeps the episodes that rank first under a second hash, so the subsets are nested: the
1 % episodes are inside the 10 % ones, which are inside 100 %.
"""

from __future__ import annotations

import hashlib
import math
from typing import Sequence

SPLITS = ("train", "val", "test", "all")
DEFAULT_PROPORTIONS = (0.8, 0.1, 0.1)  # train, val, test


def _unit(text: str) -> float:
    """A uniform number in [0, 1) from a string, stable across runs and machines."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "big") / 2.0**64


EpisodeKey = tuple[str, int, int]  # (scenario, episode, seed)


def split_of(key: EpisodeKey, proportions: Sequence[float] = DEFAULT_PROPORTIONS, split_seed: int = 0) -> str:
    """'train', 'val' or 'test' for one episode."""
    scenario, episode, seed = key
    u = _unit(f"split:{split_seed}:{scenario}:{episode}:{seed}")
    train, val, _ = proportions
    return "train" if u < train else "val" if u < train + val else "test"


def check_proportions(proportions: Sequence[float]) -> tuple[float, float, float]:
    p = tuple(float(x) for x in proportions)
    if len(p) != 3 or any(x < 0 for x in p) or not math.isclose(sum(p), 1.0, abs_tol=1e-9):
        raise ValueError(f"splits={tuple(proportions)!r} must be three shares (train, val, test) >= 0 summing to 1")
    return p  # type: ignore[return-value]


def select_episodes(keys: Sequence[EpisodeKey], split: str, fraction: float = 1.0,
                    proportions: Sequence[float] = DEFAULT_PROPORTIONS, split_seed: int = 0) -> list[EpisodeKey]:
    """The episodes of ``split`` ('all' = every one), reduced to a seeded ``fraction``.

    A fraction keeps ``max(1, round(fraction * n))`` episodes (at least one, so 1 % of a
    small log is not empty), in (scenario, episode) order.
    """
    if split not in SPLITS:
        raise ValueError(f"split={split!r} is not one of {', '.join(SPLITS)}")
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction={fraction!r} must be in (0, 1]")
    proportions = check_proportions(proportions)
    chosen = [k for k in keys if split == "all" or split_of(k, proportions, split_seed) == split]
    if fraction < 1.0 and chosen:
        keep = max(1, round(fraction * len(chosen)))
        ranked = sorted(chosen, key=lambda k: _unit(f"fraction:{split_seed}:{k[0]}:{k[1]}:{k[2]}"))
        chosen = ranked[:keep]
    return sorted(chosen, key=lambda k: (k[0], k[1]))
