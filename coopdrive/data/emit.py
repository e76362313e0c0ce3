"""The ``rsu_tracks`` column of a log row: every RSU's track list at its last send time.

Each RSU's part is the V2X send path's track list
(:func:`coopdrive.v2x.send_path.track_list`), stored as it was sent; :func:`merge_tracks`
joins the parts into the column's struct of arrays (see :mod:`coopdrive.data.schema`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from coopdrive.data import schema as S
from coopdrive.data.rows import concat_struct


def merge_tracks(parts: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Several RSUs' track lists as one rsu_tracks value."""
    return concat_struct(parts, S.TRACK_FIELDS)
