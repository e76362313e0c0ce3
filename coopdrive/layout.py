"""Feature layouts of the agents' observations: the contract between the environment
that fills them, every policy that reads them and the driving logs that store them.

The RSU frame has its origin at the RSU's mast and the world's axes (x east, y north),
so distances and velocities need no rotation and a learned policy sees the same frame
at every site orientation. Rows beyond the mask are zeros.
"""

from __future__ import annotations

import enum


class TrackFeature(enum.IntEnum):
    """Columns of ``rsu_obs["tracks"]`` (N_max, len(TrackFeature)), one row per confirmed track."""

    X = 0  # [m] east of the RSU
    Y = 1  # [m] north of the RSU
    VX = 2  # [m/s] east
    VY = 3  # [m/s] north
    SIN_HEADING = 4  # heading counter-clockwise from east
    COS_HEADING = 5
    LENGTH = 6  # [m]
    WIDTH = 7  # [m]
    IS_VEHICLE = 8  # one-hot class; all zero for animal/unknown
    IS_PEDESTRIAN = 9
    IS_CYCLIST = 10
    POS_SIGMA = 11  # [m] 1-sigma position uncertainty of the track
    SINCE_SENT = 12  # [s] since this track was last put in an SDSM; MAX_AGE_S if never sent
    AGE = 13  # [s] since the track was confirmed (capped)


class EgoFeature(enum.IntEnum):
    """Columns of ``rsu_obs["egos"]`` (E_max, len(EgoFeature)): each ego's latest BSM."""

    X = 0  # [m] east of the RSU
    Y = 1  # [m] north of the RSU
    VX = 2  # [m/s]
    VY = 3  # [m/s]
    SIN_HEADING = 4
    COS_HEADING = 5
    SINCE_BSM = 6  # [s] age of that BSM at the RSU (capped)


MAX_AGE_S = 60.0  # [s] cap on the age features, so the observation space is bounded
RSU_ROUTE_POINTS = 20  # points of each ego's route ahead, ``rsu_obs["routes"]`` (E_max, RSU_ROUTE_POINTS, 2),
# conventions.ROUTE_SPACING_M apart (50 m of route ahead; the ego's own context has ROUTE_AHEAD_POINTS)
