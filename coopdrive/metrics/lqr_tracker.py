"""The PDMS simulation: a plan tracked by nuPlan's LQR tracker on a kinematic bicycle.

NAVSIM (v1.1) does not score a plan's waypoints as given: it interpolates them to
0.1 s and drives them with nuPlan's ``LQRTracker`` and ``KinematicBicycleModel``. This
module is that pair, vectorised over a batch of plans of one horizon:

- at each 0.1 s step the remaining reference (from the current step to the plan's end)
  is fit with velocity and curvature profiles by regularised least squares (jerk
  penalty 1e-4, curvature-rate penalty 1e-2);
- longitudinal LQR (q = 10, r = 1) towards the fitted velocity 10 steps ahead, lateral
  LQR (q = [1, 10, 0] on lateral error, heading error, steering angle; r = 1 on the
  steering rate) over the 10-step lookahead of the fitted curvature;
- below 0.2 m/s (reference and ego) a P-controller (gain 0.5) brakes to the reference;
- the bicycle lags the commands (first order, 0.2 s on acceleration, 0.05 s on
  steering), clips steering to pi/3 and integrates with forward Euler at 0.1 s.

The bicycle's reference point is the box centre (the ego frame's origin); its wheelbase
is ``WHEELBASE_SHARE`` of the ego's length (3 m for a 5 m car, nuPlan's is 3.09 m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coopdrive.geometry import wrap_angle

TRACKER_DT_S = 0.1  # [s] simulation step
LON_Q, LON_R = 10.0, 1.0  # longitudinal LQR weights (velocity error, acceleration)
LAT_Q = np.array([1.0, 10.0, 0.0])  # lateral LQR state weights: lateral error, heading error, steering angle
LAT_R = 1.0  # lateral LQR input weight (steering rate)
LOOKAHEAD_STEPS = 10  # [1] tracking horizon
JERK_PENALTY = 1e-4  # velocity-profile fit: penalty on acceleration differences
CURVATURE_RATE_PENALTY = 1e-2  # curvature-profile fit: penalty on curvature rate
INITIAL_CURVATURE_PENALTY = 1e-10  # nuPlan's (tiny) penalty on the initial curvature
STOP_GAIN = 0.5  # [1/s] stopping P-controller gain
STOP_SPEED_MPS = 0.2  # [m/s] below this (reference and ego) the stopping controller takes over
MAX_STEER_RAD = np.pi / 3  # [rad]
ACCEL_LAG_S = 0.2  # [s] first-order lag of the acceleration
STEER_LAG_S = 0.05  # [s] first-order lag of the steering angle
WHEELBASE_SHARE = 0.6  # [1] wheelbase / box length


@dataclass(frozen=True)
class Tracked:
    """Simulated states, (B, T + 1) each, at 0.1 s from the start (index 0 = start)."""

    x: np.ndarray  # [m]
    y: np.ndarray  # [m]
    heading: np.ndarray  # [rad]
    speed: np.ndarray  # [m/s] signed, along the heading
    accel: np.ndarray  # [m/s^2] longitudinal, after the lag
    steer: np.ndarray  # [rad] steering angle
    yaw_rate: np.ndarray  # [rad/s]


def interpolate_plan(waypoints: np.ndarray, headings: np.ndarray, plan_dt_s: float,
                     dt_s: float = TRACKER_DT_S) -> np.ndarray:
    """(B, T+1, 3) poses [x, y, heading] every ``dt_s`` from the origin pose (0, 0, 0)
    to the last waypoint: linear in position and in (unwrapped) heading between the
    origin and the (B, K, 2) ``waypoints`` with their (B, K) ``headings``."""
    w = np.asarray(waypoints, dtype=np.float64)
    b, k = w.shape[:2]
    knots_t = plan_dt_s * np.arange(k + 1)
    xy = np.concatenate([np.zeros((b, 1, 2)), w], axis=1)
    h = np.unwrap(np.concatenate([np.zeros((b, 1)), np.asarray(headings, np.float64)], axis=1), axis=1)
    steps = int(round(knots_t[-1] / dt_s))
    t = dt_s * np.arange(steps + 1)
    out = np.empty((b, steps + 1, 3))
    for i in range(b):
        out[i, :, 0] = np.interp(t, knots_t, xy[i, :, 0])
        out[i, :, 1] = np.interp(t, knots_t, xy[i, :, 1])
        out[i, :, 2] = np.interp(t, knots_t, h[i])
    return out


def _cumulative_design(weights: np.ndarray, dt: float) -> np.ndarray:
    """(B, n, n) rows j: [w_j dt, w_j dt^2 (x j ones), 0...]: the displacement at step j
    of a profile p_j = p_0 + dt * sum_{m<j} dp_m, scaled by w_j."""
    b, n = weights.shape
    lower = np.tril(np.ones((n, n - 1)), k=-1)  # row j has ones in columns 0..j-1
    a = np.empty((b, n, n))
    a[:, :, 0] = weights * dt
    a[:, :, 1:] = weights[:, :, None] * dt * dt * lower[None]
    return a


def fit_profiles(poses: np.ndarray, dt: float = TRACKER_DT_S) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (B, n) [m/s] and curvature (B, n) [1/m] profiles fit to (B, n+1, 3) poses
    by nuPlan's regularised least squares (one entry per displacement)."""
    d = np.diff(poses[..., :2], axis=1)  # (B, n, 2)
    dh = wrap_angle(np.diff(poses[..., 2], axis=1))  # (B, n)
    b, n = dh.shape
    if n == 1:  # one displacement: its own speed and curvature
        v = np.hypot(d[..., 0], d[..., 1]) / dt
        return v, np.where(v > 1e-6, dh / np.maximum(v * dt, 1e-9), 0.0)
    c, s = np.cos(poses[:, :-1, 2]), np.sin(poses[:, :-1, 2])
    # displacement_j = dt * v_j * (cos h_j, sin h_j), v_j = v_0 + dt * sum_{m<j} a_m
    ax, ay = _cumulative_design(c, dt), _cumulative_design(s, dt)
    a = np.concatenate([ax, ay], axis=1)  # (B, 2n, n)
    y = np.concatenate([d[..., 0], d[..., 1]], axis=1)  # (B, 2n)
    diff = np.zeros((n - 2, n))  # jerk: differences of consecutive accelerations (columns 1..n-1)
    if n > 2:
        idx = np.arange(n - 2)
        diff[idx, idx + 1], diff[idx, idx + 2] = -1.0, 1.0
    reg = JERK_PENALTY * diff.T @ diff
    sol = np.linalg.solve(np.einsum("bki,bkj->bij", a, a) + reg[None] + 1e-12 * np.eye(n)[None],
                          np.einsum("bki,bk->bi", a, y)[..., None])[..., 0]
    v = sol[:, :1] + dt * np.concatenate([np.zeros((b, 1)), np.cumsum(sol[:, 1:], axis=1)], axis=1)  # (B, n)
    # heading change_j = dt * v_j * kappa_j, kappa_j = kappa_0 + dt * sum_{m<j} kappa_dot_m
    ak = _cumulative_design(v, dt)
    reg_k = CURVATURE_RATE_PENALTY * np.eye(n)
    reg_k[0, 0] = INITIAL_CURVATURE_PENALTY
    sol_k = np.linalg.solve(np.einsum("bki,bkj->bij", ak, ak) + reg_k[None], np.einsum("bki,bk->bi", ak, dh)[..., None])[..., 0]
    kappa = sol_k[:, :1] + dt * np.concatenate([np.zeros((b, 1)), np.cumsum(sol_k[:, 1:], axis=1)], axis=1)
    return v, kappa


def _lateral_command(state: np.ndarray, speeds: np.ndarray, kappa: np.ndarray, wheelbase: np.ndarray,
                     dt: float) -> np.ndarray:
    """(B,) steering rate [rad/s] of the one-step lateral LQR over the lookahead:
    ``state`` (B, 3) = lateral error, heading error, steering angle; ``speeds`` and
    ``kappa`` (B, H) along the lookahead."""
    b, horizon = speeds.shape
    a_tot = np.broadcast_to(np.eye(3), (b, 3, 3)).copy()
    b_tot = np.zeros((b, 3))
    g_tot = np.zeros((b, 3))
    for i in range(horizon):
        a = np.broadcast_to(np.eye(3), (b, 3, 3)).copy()
        a[:, 0, 1] = speeds[:, i] * dt
        a[:, 1, 2] = speeds[:, i] * dt / wheelbase
        g = np.zeros((b, 3))
        g[:, 1] = -speeds[:, i] * kappa[:, i] * dt
        if i == 0:  # the steering-rate input acts on the first step; later steps hold the angle
            a_tot, b_tot, g_tot = a, np.stack([np.zeros(b), np.zeros(b), np.full(b, dt)], -1), g
        else:
            a_tot = a @ a_tot
            b_tot = np.einsum("bij,bj->bi", a, b_tot)
            g_tot = np.einsum("bij,bj->bi", a, g_tot) + g
    err = np.einsum("bij,bj->bi", a_tot, state) + g_tot
    err[:, 1] = wrap_angle(err[:, 1])
    qb = LAT_Q[None] * b_tot
    return -(qb * err).sum(-1) / ((qb * b_tot).sum(-1) + LAT_R)


def track(reference: np.ndarray, speed0: np.ndarray, length: np.ndarray, start: np.ndarray | None = None,
          dt: float = TRACKER_DT_S) -> Tracked:
    """Drive (B, T+1, 3) reference poses (index i at time i * dt) for T steps from the
    ``start`` pose (B, 3) (default: the reference's first pose) at ``speed0`` (B,) [m/s],
    steering 0, acceleration 0; ``length`` (B,) [m] sets each bicycle's wheelbase."""
    ref = np.asarray(reference, dtype=np.float64)
    b, n1 = ref.shape[:2]
    steps = n1 - 1
    wheelbase = WHEELBASE_SHARE * np.broadcast_to(np.asarray(length, np.float64), (b,))
    first = ref[:, 0] if start is None else np.broadcast_to(np.asarray(start, np.float64), (b, 3))
    x, y, h = first[:, 0].copy(), first[:, 1].copy(), first[:, 2].copy()
    v = np.broadcast_to(np.asarray(speed0, np.float64), (b,)).copy()
    acc, steer = np.zeros(b), np.zeros(b)
    out = {k: np.zeros((b, n1)) for k in ("x", "y", "heading", "speed", "accel", "steer", "yaw_rate")}

    def record(i: int) -> None:
        for k, val in (("x", x), ("y", y), ("heading", h), ("speed", v), ("accel", acc), ("steer", steer)):
            out[k][:, i] = val
        out["yaw_rate"][:, i] = v * np.tan(steer) / wheelbase

    record(0)
    for i in range(steps):
        vel, kappa = fit_profiles(ref[:, i:], dt)  # (B, steps - i)
        j = min(LOOKAHEAD_STEPS, vel.shape[1] - 1)
        v_ref = vel[:, j]
        pad = max(0, LOOKAHEAD_STEPS - kappa.shape[1])
        kappa_h = np.concatenate([kappa, np.repeat(kappa[:, -1:], pad, axis=1)], axis=1)[:, :LOOKAHEAD_STEPS]
        stop = (v_ref <= STOP_SPEED_MPS) & (v <= STOP_SPEED_MPS)
        bl = LOOKAHEAD_STEPS * dt  # the longitudinal input acts over the whole lookahead
        acc_lqr = -bl * LON_Q * (v - v_ref) / (bl * LON_Q * bl + LON_R)
        speeds_h = v[:, None] + acc_lqr[:, None] * dt * np.arange(LOOKAHEAD_STEPS)[None]
        hr = ref[:, i, 2]
        dx, dy = x - ref[:, i, 0], y - ref[:, i, 1]
        lat_state = np.stack([-dx * np.sin(hr) + dy * np.cos(hr), wrap_angle(h - hr), steer], -1)
        rate_lqr = _lateral_command(lat_state, speeds_h, kappa_h, wheelbase, dt)
        acc_cmd = np.where(stop, -STOP_GAIN * (v - v_ref), acc_lqr)
        rate_cmd = np.where(stop, 0.0, rate_lqr)
        # the bicycle: first-order lags on the commands, then forward Euler
        acc_new = acc + dt / (dt + ACCEL_LAG_S) * (acc_cmd - acc)
        steer_ideal = steer + dt * rate_cmd
        steer_new = steer + dt / (dt + STEER_LAG_S) * (steer_ideal - steer)
        x = x + v * np.cos(h) * dt
        y = y + v * np.sin(h) * dt
        h = h + v * np.tan(steer) / wheelbase * dt
        v = v + acc_new * dt
        acc = acc_new
        steer = np.clip(steer_new, -MAX_STEER_RAD, MAX_STEER_RAD)
        record(i + 1)
    return Tracked(**out)
