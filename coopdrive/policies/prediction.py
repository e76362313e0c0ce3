"""The planner's prediction: other road users now and where they will be over its horizon.

:class:`Obstacles` is the contract between whoever predicts and the shared planner
(:mod:`.idm`), which only checks the ego's proposals against these boxes: the baselines
predict at constant velocity (:func:`constant_velocity`, all an ego without intent
knowledge can do), the privileged expert along the users' true routes and walkways
(:meth:`coopdrive.policies.expert.Expert.predict`). Everything is in the ego frame
(x forward, y left), at the planner's check instants (``IdmParams.times``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Obstacles:
    """Other road users in the ego frame now (K rows) and their predicted boxes."""

    position: np.ndarray  # (K, 2) [m] box centres now
    heading: np.ndarray  # (K,) [rad] relative to the ego's heading
    length: np.ndarray  # (K,) [m]
    width: np.ndarray  # (K,) [m]
    future: np.ndarray  # (K, T, 2) [m] predicted centres at IdmParams.times
    future_heading: np.ndarray  # (K, T) [rad] predicted headings
    vulnerable: np.ndarray | None = None  # (K,) bool pedestrians and cyclists (None: by size)

    def __post_init__(self) -> None:
        if self.vulnerable is None:  # no class known: small footprints are people
            object.__setattr__(self, "vulnerable", (np.asarray(self.length) < 2.5) & (np.asarray(self.width) < 1.2))

    def __len__(self) -> int:
        return int(self.position.shape[0])

    @staticmethod
    def empty(steps: int) -> "Obstacles":
        z = np.zeros(0)
        return Obstacles(np.zeros((0, 2)), z, z, z, np.zeros((0, steps, 2)), np.zeros((0, steps)), np.zeros(0, bool))

    def concat(self, other: "Obstacles") -> "Obstacles":
        fields = ("position", "heading", "length", "width", "future", "future_heading", "vulnerable")
        return Obstacles(*(np.concatenate([getattr(self, f), getattr(other, f)]) for f in fields))

    def select(self, keep: np.ndarray) -> "Obstacles":
        return Obstacles(self.position[keep], self.heading[keep], self.length[keep], self.width[keep],
                         self.future[keep], self.future_heading[keep], self.vulnerable[keep])


def constant_velocity(position: np.ndarray, velocity: np.ndarray, heading: np.ndarray, length: np.ndarray,
                      width: np.ndarray, times: np.ndarray, vulnerable: np.ndarray | None = None) -> Obstacles:
    """Obstacles predicted at constant velocity (what an ego without intent knowledge can do)."""
    position = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    velocity = np.asarray(velocity, dtype=np.float64).reshape(-1, 2)
    heading = np.asarray(heading, dtype=np.float64).reshape(-1)
    future = position[:, None] + velocity[:, None] * times[None, :, None]  # (K, T, 2)
    return Obstacles(position, heading, np.asarray(length, float).reshape(-1), np.asarray(width, float).reshape(-1),
                     future, np.repeat(heading[:, None], len(times), axis=1),
                     None if vulnerable is None else np.asarray(vulnerable, dtype=bool).reshape(-1))
