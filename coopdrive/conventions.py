"""The project's fixed conventions: the clock, the plan, the route ahead, MAP lanes, the
geo origin, and the two driving thresholds that the traffic and the planners share.

One home for each: every module that needs one of these imports it from here, so a
change is one edit and two meanings never share one name. A bottom-layer module: it
imports nothing. ``omniv2x`` keeps its own copies (it never imports ``coopdrive``);
``tests/test_conventions.py`` checks that they agree.

Frames are :mod:`coopdrive.geometry`'s (world: x east, y north, heading counter-clockwise
from east; ego: x forward, y left); highway-env's y-down frame is
:mod:`coopdrive.sim.frames`'s alone.
"""

from __future__ import annotations

# --------------------------------------------------------------------------- the clock
FRAME_DT_S = 0.1  # [s] one simulation frame (10 Hz)
FRAMES_PER_STEP = 5  # [1] frames per policy step (2 Hz policy)
STEP_DT_S = FRAME_DT_S * FRAMES_PER_STEP  # [s] one policy step: 0.5 s

# --------------------------------------------------------------------------- the plan
# An ego's action and the planner's target: PLAN_STEPS step-wise displacements [m] in the
# ego frame, PLAN_DT_S apart (3 s). The waypoint spacing equals the policy step by design,
# but it is the plan's own convention (a log's target_disp, the planner's horizon).
PLAN_STEPS = 6  # [1] waypoints per plan
PLAN_DT_S = 0.5  # [s] between waypoints

# --------------------------------------------------------------------------- the route ahead
ROUTE_SPACING_M = 2.5  # [m] between consecutive route points, wherever a route is sampled
ROUTE_AHEAD_POINTS = 40  # [1] points of the ego's route ahead (100 m): its context, the expert, a log row

# --------------------------------------------------------------------------- MAP lanes
MAP_LANES = 32  # [1] lane slots of the ``map`` observation and of a log row (Nl)
MAP_POINTS = 20  # [1] points per lane polyline (Np)

# --------------------------------------------------------------------------- the geo origin
# A scenario's world origin on the ellipsoid (SDSM refPos, MAP refPoint): Mcity, Ann Arbor,
# unless the scenario sets its own.
DEFAULT_GEO_ORIGIN_DEG = (42.30059, -83.69826)  # (lat, lon) [deg]
DEFAULT_GEO_ORIGIN_ALT_M = 250.0  # [m] ellipsoidal height

# --------------------------------------------------------------------------- driving rules
# Shared by the background traffic (sim) and the scripted planners (policies), so that an
# ego driven by the planner and a car driven by the rules treat a stop line and a slow
# leader alike.
STANDING_MPS = 3.0  # [m/s] a vehicle slower than this may stand still the next moment: it counts as
# standing (in the way; a leader that may stop where it is). The rules run every 0.5 s, in which a
# 3 m/s vehicle can stop. Not NAVSIM's "stopped" ego of the at-fault rule (metrics, 0.05 m/s).
STOP_JAM_M = 1.0  # [m] IDM jam distance in front of a stop line: how far before it a braking vehicle's
# front bumper comes to rest
