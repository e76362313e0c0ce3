"""The seed layout of an episode: which generator each part of ``reset(seed)`` draws from.

One episode seed fixes the whole episode. numpy's SeedSequence spawns an independent
stream per part, so adding draws to one part never shifts another's. Every runner that
must reproduce the environment's episodes (the env itself, the expert on the bare world,
the policy team) takes its streams from here.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class EpisodeSeeds(NamedTuple):
    """The environment's streams of one episode seed, in spawn order."""

    world: np.random.SeedSequence  # the World's traffic, pedestrians and occluders
    sense: np.random.SeedSequence  # the RSU sensors' detection noise, misses and false alarms
    radio: np.random.SeedSequence  # the channel's latency jitter and losses
    gnss: np.random.SeedSequence  # the egos' GNSS noise
    camera: np.random.SeedSequence  # the egos' cameras

    def world_int(self) -> int:
        """The integer seed the World is reset with (it seeds highway-env's generator)."""
        return int(self.world.generate_state(1)[0])


def episode_seeds(seed: int | None) -> EpisodeSeeds:
    """The environment's streams of ``reset(seed)`` (None: fresh OS entropy)."""
    return EpisodeSeeds(*np.random.SeedSequence(seed).spawn(len(EpisodeSeeds._fields)))


def world_seed(seed: int | None) -> int:
    """The integer seed the environment's ``reset(seed)`` gives its World."""
    return episode_seeds(seed).world_int()


def policy_streams(seed: int | None, n: int) -> list[np.random.SeedSequence]:
    """``n`` streams for the policies of an episode (in agent order), apart from the env's
    (None: fresh OS entropy, as ``reset(None)`` gives the env)."""
    return (np.random.SeedSequence() if seed is None else np.random.SeedSequence([seed, 1])).spawn(n)


def learner_stream(seed: int | None) -> np.random.SeedSequence:
    """The stream of the learner's own policy in an episode of the single-ego view (the
    policy a vector env plans the learners with), apart from the env's and the team's
    (None: fresh OS entropy)."""
    return np.random.SeedSequence() if seed is None else np.random.SeedSequence([seed, 2])
