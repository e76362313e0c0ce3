"""Helpers for an env runner that emits rows: the RSU's track list as the ``rsu_tracks``
column, from the tracker's :class:`~coopdrive.tracking.TrackSet`.

A row's ``rsu_tracks`` is a struct of arrays over every RSU's confirmed tracks at its
last send time (see :mod:`coopdrive.data.schema`); build one part per RSU with
:func:`tracks_column` and join them with :func:`merge_tracks`.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from coopdrive.data import schema as S
from coopdrive.data.rows import concat_struct, empty_struct, numpy_dtype

CONFIRMED = 1  # coopdrive.tracking.TrackStatus.CONFIRMED


def tracks_column(tracks: Any, rsu: int, send_time_s: float, priority: Sequence[float] | None = None,
                  z: Sequence[float] | float = 0.0) -> dict[str, np.ndarray]:
    """One RSU's confirmed tracks (a TrackSet, or anything with its arrays) as rsu_tracks rows.

    ``priority``: the RSU policy's action per track (same order), NaN when absent;
    ``z``: track heights above the ground plane [m] (the tracker is planar).
    """
    n = len(tracks.ids)
    keep = np.ones(n, bool) if getattr(tracks, "status", None) is None else np.asarray(tracks.status) == CONFIRMED
    m = int(keep.sum())
    if m == 0:
        return empty_struct(S.TRACK_FIELDS)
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
    return {name: np.asarray(values[name])[keep].astype(numpy_dtype(t)) for name, t in S.TRACK_FIELDS}


def merge_tracks(parts: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Several RSUs' rsu_tracks parts as one column value."""
    return concat_struct(parts, S.TRACK_FIELDS)
