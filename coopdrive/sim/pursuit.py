"""The ego's plan follower: pure pursuit for steering, PI control for speed.

(Not to be confused with :mod:`coopdrive.tracking`, the RSU's Kalman multi-object tracker.)

A plan is the planner's output: 6 step-wise displacements (6, 2) [m] in the ego frame
at the moment the plan is made (x forward, y left), one per 0.5 s, so the waypoints
are their cumulative sums at t = 0.5, 1.0, ..., 3.0 s. :meth:`PlanFollower.set_plan`
fixes them in the world frame; :meth:`PlanFollower.control` then gives a steering
angle and an acceleration at every 10 Hz frame until the next plan.

The vehicle is highway-env's plain ``Vehicle``: a kinematic bicycle referenced at the
box centre with both axles half a wheelbase away, slip angle
``beta = atan(tan(delta) / 2)`` and yaw rate ``v sin(beta) / (L / 2)``. Pure pursuit
for a centre-referenced bicycle: the arc from the centre, tangent to the velocity
(heading + beta), through the look-ahead point at distance ``Ld`` and angle ``alpha``
from the heading has curvature ``2 sin(alpha - beta) / Ld``, and the bicycle drives
curvature ``2 sin(beta) / L``; the fixed point of those two gives beta, hence delta.
Speed follows the plan's time stamps: the reference speed of the current plan
segment, corrected by the along-track position error, through a PI loop.
"""

from __future__ import annotations

from bisect import bisect_right

import numpy as np

from coopdrive.conventions import FRAME_DT_S, PLAN_DT_S, PLAN_STEPS
from coopdrive.sim.config import ControllerConfig
from coopdrive.geometry import (displacements_to_waypoints, frame_to_world, polyline_arclength, project_on_polyline,
                                wrap_angle)

INTEGRAL_LIMIT_MPS = 3.0  # [m/s] anti-windup bound of the speed integral
PURSUIT_ITERATIONS = 4  # fixed-point iterations for the slip angle
END_HOLD_M = 1.5  # [m] closer than this to the plan's end the steering angle is held


def interp_scalar(x: float, xp: list[float], fp: list[float]) -> float:
    """``float(np.interp(x, xp, fp))`` of one number, bit for bit, on Python lists (``xp``
    non-decreasing): numpy's own search and formula without its per-call cost (the
    follower interpolates six times a frame)."""
    if x < xp[0]:
        return float(fp[0])
    j = bisect_right(xp, x) - 1  # np.interp's search: the last xp[j] <= x
    if j >= len(xp) - 1:
        return float(fp[-1])
    if xp[j] == x:
        return float(fp[j])
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    out = slope * (x - xp[j]) + fp[j]
    if out != out:  # NaN: numpy retries from the segment's other end
        out = slope * (x - xp[j + 1]) + fp[j + 1]
        if out != out and fp[j] == fp[j + 1]:
            out = fp[j]
    return float(out)


def _clip(x: float, lo: float, hi: float) -> float:
    """``float(np.clip(x, lo, hi))`` of one number (x not NaN), without numpy's call overhead."""
    return float(min(max(x, lo), hi))


class PlanFollower:
    """Follows the latest plan of one ego vehicle."""

    def __init__(self, config: ControllerConfig, wheelbase_m: float):
        self.config = config
        self.wheelbase_m = float(wheelbase_m)
        self.max_steering = np.deg2rad(config.max_steering_deg)
        self.reset()

    def reset(self) -> None:
        self.path: np.ndarray | None = None  # (7, 2) [m] world: plan origin + 6 waypoints
        self.path_s: np.ndarray | None = None  # (7,) [m] arc length at each point
        self.path_t = np.arange(PLAN_STEPS + 1) * PLAN_DT_S  # (7,) [s] time of each point
        self.seg_mid_t = self.path_t[:-1] + PLAN_DT_S / 2  # (6,) [s] segment midpoints
        self.seg_v = np.zeros(PLAN_STEPS)  # (6,) [m/s]
        self._t, self._mid_t = self.path_t.tolist(), self.seg_mid_t.tolist()  # as lists, for interp_scalar
        self._s = self._x = self._y = self._v = None
        self.plan_time_s = 0.0
        self.integral = 0.0
        self.beta = 0.0

    def set_plan(self, disp: np.ndarray, pose_xy: np.ndarray, heading: float, time_s: float) -> None:
        """Adopt a plan: ``disp`` (6, 2) step-wise displacements [m] in the ego frame of
        the pose (``pose_xy`` [m], ``heading`` [rad]) at ``time_s`` [s]."""
        disp = np.asarray(disp, dtype=np.float64)
        if disp.shape != (PLAN_STEPS, 2) or not np.isfinite(disp).all():
            raise ValueError(f"a plan must be a finite ({PLAN_STEPS}, 2) array of displacements, got {disp.shape}")
        local = np.vstack([[0.0, 0.0], displacements_to_waypoints(disp)])  # (7, 2) ego frame
        self.path = frame_to_world(local, np.asarray(pose_xy, dtype=np.float64), float(heading))
        self.path_s = polyline_arclength(self.path)
        self.seg_v = np.diff(self.path_s) / PLAN_DT_S  # (6,) [m/s] speed of each segment
        self._s, self._x, self._y = self.path_s.tolist(), self.path[:, 0].tolist(), self.path[:, 1].tolist()
        self._v = self.seg_v.tolist()
        self.plan_time_s = float(time_s)

    def control(self, pose_xy: np.ndarray, heading: float, speed: float, time_s: float) -> tuple[float, float]:
        """(steering [rad], positive = left; acceleration [m/s^2]) for the next frame."""
        c = self.config
        if self.path is None:  # no plan yet: brake to a stop, wheels straight
            return 0.0, self._brake(speed)
        tau = time_s - self.plan_time_s
        total = float(self.path_s[-1])
        s_cur = float(project_on_polyline(np.asarray(pose_xy, dtype=np.float64), self.path, self.path_s)[0])
        # where the plan is now, and its speed over the coming frame (the segment speed,
        # interpolated between segment midpoints so that speed changes are gradual)
        s_ref = interp_scalar(tau, self._t, self._s)
        if tau < self.path_t[-1]:
            v_now = interp_scalar(tau + FRAME_DT_S / 2, self._mid_t, self._v)
            v_ref = interp_scalar(tau + FRAME_DT_S, self._mid_t, self._v)
            a_ff = (interp_scalar(tau + 1.5 * FRAME_DT_S, self._mid_t, self._v) - v_now) / FRAME_DT_S
        else:
            v_ref = a_ff = 0.0
        if total - s_cur < 0.05 or (v_ref < c.stop_speed_mps and s_ref - s_cur < 0.3):
            self.integral = 0.0
            return self._steer(pose_xy, heading, speed, s_cur), self._brake(speed)
        v_cmd = max(v_ref + c.kp_position_s * (s_ref - s_cur), 0.0)
        err = v_cmd - speed
        # scalar clips as min/max: the same values as np.clip, without its per-call cost
        self.integral = _clip(self.integral + err * FRAME_DT_S, -INTEGRAL_LIMIT_MPS, INTEGRAL_LIMIT_MPS)
        accel = a_ff + c.kp_speed * err + c.ki_speed * self.integral
        accel = _clip(accel, -c.max_decel, c.max_accel)
        accel = max(accel, -speed / FRAME_DT_S)  # never reverse
        return self._steer(pose_xy, heading, speed, s_cur), accel

    # ------------------------------------------------------------------ parts
    def _brake(self, speed: float) -> float:
        return float(max(-self.config.max_decel, -max(speed, 0.0) / FRAME_DT_S))

    def _point_at(self, s: float) -> np.ndarray:
        return np.array([interp_scalar(s, self._s, self._x), interp_scalar(s, self._s, self._y)])

    def _steer(self, pose_xy: np.ndarray, heading: float, speed: float, s_cur: float) -> float:
        c = self.config
        ld = c.lookahead_min_m + c.lookahead_gain_s * max(speed, 0.0)
        if self.path_s[-1] < 0.1:  # a standing plan: keep the wheels straight
            self.beta = 0.0
            return 0.0
        # near the end of the plan the look-ahead shrinks onto the last waypoint (a
        # straight continuation would cut the plan's final curve); closer than
        # END_HOLD_M the wheels keep their angle
        total = float(self.path_s[-1])
        target = self._point_at(min(s_cur + ld, total))
        d = target - np.asarray(pose_xy, dtype=np.float64)
        dist = float(np.hypot(*d))
        if dist < END_HOLD_M:
            return float(np.arctan(2.0 * np.tan(self.beta)))
        alpha = float(wrap_angle(np.arctan2(d[1], d[0]) - heading))
        beta = self.beta
        for _ in range(PURSUIT_ITERATIONS):
            sin_b = _clip(self.wheelbase_m / dist * np.sin(alpha - beta), -0.95, 0.95)
            beta = 0.5 * beta + 0.5 * float(np.arcsin(sin_b))
        delta = _clip(np.arctan(2.0 * np.tan(beta)), -self.max_steering, self.max_steering)
        self.beta = float(np.arctan(0.5 * np.tan(delta)))
        return delta
