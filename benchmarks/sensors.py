"""Per-step cost of the sensors and the tracker on an intersection of ~20 road users.

Measures, on one constructed scene that moves for N frames: the RSU sensor's ``sense``,
the tracker's ``step`` (also per Kalman backend: the batched default and filterpy's
per-track reference, taking turns on one recorded detection stream), the front camera's
``render`` and a GNSS fix; then, in the same run, highway-env's own ``intersection-v0``
step (15 Hz simulation, 2 Hz policy) as the baseline. Prints the sensing cost of one 0.5 s policy step (RSU scans at its scan rate,
one camera frame per ego) as a fraction of that baseline step.

    python benchmarks/sensors.py            # 300 frames, 100 baseline steps
    python benchmarks/sensors.py --quick    # 60 frames, 20 baseline steps
    python benchmarks/sensors.py --json     # one JSON object on stdout
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from coopdrive.sensors.camera import FrontCamera
from coopdrive.sensors.config import KALMAN_BACKENDS, CameraConfig, GnssConfig, RsuSensorConfig, TrackerConfig
from coopdrive.sensors.gnss import Gnss
from coopdrive.sensors.rsu import RsuSensor
from coopdrive.sim.truth import GroundMap, ObjectClass, Occluder, Snapshot
from coopdrive.tracking import Tracker

POLICY_PERIOD_S = 0.5  # one env step [s]
ROAD_HALF_WIDTH_M = 7.0  # two lanes each way [m]


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def intersection_map() -> tuple[GroundMap, tuple[Occluder, ...]]:
    w = ROAD_HALF_WIDTH_M
    lines, dashed = [], []
    for sign in (-1.0, 1.0):
        for off, is_dashed in ((0.0, False), (3.5, True), (7.0, False)):
            lines += [np.array([[sign * 150.0, off], [sign * (w + 2.0), off]]),
                      np.array([[sign * 150.0, -off], [sign * (w + 2.0), -off]]),
                      np.array([[off, sign * 150.0], [off, sign * (w + 2.0)]]),
                      np.array([[-off, sign * 150.0], [-off, sign * (w + 2.0)]])]
            dashed += [is_dashed] * 4
    crossings = (_rect(-w - 2, -w, -w, w), _rect(w, -w, w + 2, w), _rect(-w, w, w, w + 2), _rect(-w, -w - 2, w, -w))
    ground = GroundMap(road_polygons=(_rect(-150, -w, 150, w), _rect(-w, -150, w, 150)),
                       lane_lines=tuple(lines), lane_line_dashed=tuple(dashed), crosswalks=crossings)
    occluders = tuple(Occluder(_rect(sx * 12, sy * 12, sx * 45, sy * 45)[:: (1 if sx * sy > 0 else -1)], 18.0, "building")
                      for sx in (-1, 1) for sy in (-1, 1))
    return ground, occluders


def traffic(t: float) -> Snapshot:
    """16 vehicles (2 trucks) on the four approaches, 3 pedestrians, 1 cyclist; row 0 = ego."""
    rows = []
    for k in range(16):
        arm, slot = k % 4, k // 4
        heading = arm * np.pi / 2  # east, north, west, south-bound lanes
        dist = (12.0 * slot + 8.0 * t) % 140.0 - 70.0  # along the lane, looping through the junction [m]
        fwd = np.array([np.cos(heading), np.sin(heading)])
        right = np.array([np.sin(heading), -np.cos(heading)])
        pos = fwd * dist + right * 1.75
        truck = k in (5, 10)
        rows.append((pos, heading, ObjectClass.VEHICLE, (12.0, 2.5, 3.5) if truck else (4.6, 1.9, 1.5), 8.0 * fwd))
    for k in range(3):
        pos = np.array([(1.2 * t + 3.0 * k) % 18.0 - 9.0, 9.5])
        rows.append((pos, 0.0, ObjectClass.PEDESTRIAN, (0.6, 0.6, 1.7), np.array([1.2, 0.0])))
    rows.append((np.array([9.0, (4.0 * t) % 80.0 - 40.0]), np.pi / 2, ObjectClass.CYCLIST, (1.8, 0.6, 1.7), np.array([0.0, 4.0])))
    n = len(rows)
    size = np.array([r[3] for r in rows])
    return Snapshot(t, np.arange(n, dtype=np.int64), np.array([r[2] for r in rows], dtype=np.int8),
                    np.array([r[0] for r in rows]), np.array([r[1] for r in rows], dtype=np.float64),
                    np.array([r[4] for r in rows]), size[:, 0], size[:, 1], size[:, 2], (0,))


def _median_ms(fn, args_list) -> float:
    times = []
    for args in args_list:
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def tracker_step_ms(dets, backends: tuple[str, ...], repeats: int = 3) -> dict[str, float]:
    """Median ``Tracker.step`` time [ms] per backend on one recorded stream; the backends
    take turns, a fresh tracker per turn, so that load on the machine hits them alike."""
    times: dict[str, list[float]] = {b: [] for b in backends}
    for _ in range(repeats):
        for backend in backends:
            tracker = Tracker(TrackerConfig(kalman_backend=backend))
            for d in dets:
                t0 = time.perf_counter()
                tracker.step(d)
                times[backend].append(time.perf_counter() - t0)
    return {b: 1e3 * float(np.median(t)) for b, t in times.items()}


def highway_env_step_ms(steps: int) -> float | None:
    """Median step time of highway-env's intersection-v0 at 15/2 Hz, or None if missing."""
    try:
        import gymnasium as gym
        import highway_env  # noqa: F401  (registers the envs)
    except ImportError:
        return None
    env = gym.make("intersection-v0", config={"simulation_frequency": 15, "policy_frequency": 2})
    env.reset(seed=0)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        times.append(time.perf_counter() - t0)
        if terminated or truncated:
            env.reset()
    env.close()
    return 1e3 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames (CI smoke run)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--no-baseline", action="store_true", help="skip the highway-env baseline")
    args = ap.parse_args()
    frames, base_steps = (60, 20) if args.quick else (300, 100)

    ground, occluders = intersection_map()
    rsu_cfg = RsuSensorConfig(position_m=(10.0, 10.0), facing_deg=225.0, fov_deg=150.0)
    sensor, tracker = RsuSensor(rsu_cfg, occluders), Tracker(TrackerConfig())
    camera = FrontCamera(CameraConfig(), ground, occluders)
    rng = np.random.default_rng(0)
    gnss = Gnss(GnssConfig(), rng)
    dt = 1.0 / rsu_cfg.scan_rate_hz
    snaps = [traffic(k * dt) for k in range(frames)]
    dets = [sensor.sense(s, rng) for s in snaps]  # warm-up and inputs for the tracker timing
    result = {
        "road_users": len(snaps[0]),
        "frames": frames,
        "rsu_sense_ms": _median_ms(lambda s: sensor.sense(s, rng), [(s,) for s in snaps]),
        "tracker_step_ms": _median_ms(tracker.step, [(d,) for d in dets]),
        "camera_render_ms": _median_ms(lambda s: camera.render(s, 0), [(s,) for s in snaps]),
        "gnss_fix_ms": _median_ms(lambda s: gnss.measure_snapshot(s, 0, rng), [(s,) for s in snaps]),
        "confirmed_tracks_at_end": len(tracker.track_set()),
    }
    by_backend = tracker_step_ms(dets, KALMAN_BACKENDS)
    result.update({f"tracker_{b}_step_ms": ms for b, ms in by_backend.items()})
    result["tracker_filterpy_over_batched"] = by_backend["filterpy"] / by_backend["batched"]
    scans = rsu_cfg.scan_rate_hz * POLICY_PERIOD_S
    per_step = scans * (result["rsu_sense_ms"] + result["tracker_step_ms"]) + result["camera_render_ms"] + result["gnss_fix_ms"]
    result["sensing_per_policy_step_ms"] = per_step
    base = None if args.no_baseline else highway_env_step_ms(base_steps)
    result["highway_env_intersection_step_ms"] = base
    result["sensing_over_highway_env_step"] = None if base is None else per_step / base
    if args.json:
        print(json.dumps(result))
        return
    for k, v in result.items():
        print(f"{k:36s} {v:.3f}" if isinstance(v, float) else f"{k:36s} {v}")


if __name__ == "__main__":
    main()
