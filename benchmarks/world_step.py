"""How fast is a policy step of the world, with all its sensing, against highway-env?

Measured in one run, on one core, the same episodes for both:

- ours: one 0.5 s step of ``intersection-occluded`` (5 frames at 10 Hz) with every
  RSU's lidar detector scanning at its rate (10 Hz: 5 scans a step) into its Kalman
  tracker, each ego's front camera rendering one frame and its GNSS fix; the scripted
  ego's planning is timed apart;
- highway-env: its own ``intersection-v0`` with the same traffic (10 vehicles at reset,
  a new one with probability 0.6 per step), simulated at 10 Hz with a 2 Hz policy, the
  ego idling (``IDLE``), observation and reward included (they are part of its step).
  Its idling ego soon crashes, which ends an episode before traffic builds up; the
  headline ratio therefore steps it on to the same 20 s as ours, and the ratio against
  episodes cut at its termination is printed too.

The three are run interleaved, episode by episode, so that load on a shared machine
hits them alike. Resets are timed apart. Prints steps per second for both and their ratio (ours /
highway-env, > 1 = faster); ``--json`` ends with one JSON object.

    python benchmarks/world_step.py            # 20 episodes x 40 steps each
    python benchmarks/world_step.py --quick    # under a minute
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the notes measured highway-env

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from coopdrive.scenario import load_scenario  # noqa: E402
from coopdrive.sensors.camera import FrontCamera  # noqa: E402
from coopdrive.sensors.gnss import Gnss  # noqa: E402
from coopdrive.sensors.ground import GroundTexture  # noqa: E402
from coopdrive.sensors.rsu import RsuSensor  # noqa: E402
from coopdrive.sim.autopilot import RouteFollower  # noqa: E402
from coopdrive.sim.world import World  # noqa: E402
from coopdrive.tracking import Tracker  # noqa: E402


class Timer:
    """Accumulated seconds and counts of one side of the comparison."""

    def __init__(self):
        self.step_s = self.reset_s = self.world_s = self.rsu_s = self.plan_s = 0.0
        self.steps = self.episodes = 0
        self.users: list[int] = []

    def summary(self) -> dict:
        n = max(self.steps, 1)
        out = {"steps": self.steps, "steps_per_s": self.steps / self.step_s, "ms_per_step": 1000 * self.step_s / n,
               "reset_ms": 1000 * self.reset_s / max(self.episodes, 1), "mean_road_users": float(np.mean(self.users))}
        if self.world_s:
            out.update(world_ms_per_step=1000 * self.world_s / n, rsu_ms_per_step=1000 * self.rsu_s / n,
                       camera_gnss_ms_per_step=1000 * (self.step_s - self.world_s - self.rsu_s) / n,
                       plan_ms_per_step=1000 * self.plan_s / n)
        return out


# highway-env's intersection-v0 traffic, speed limit and episode length, applied to our scenario so
# both sides simulate the same traffic (our presets may run lighter or longer).
SAME_TRAFFIC = ("traffic.initial_vehicles=10", "traffic.spawn_probability=0.6", "world.duration_s=20",
                "world.speed_limit_mps=10")


class Ours:
    """Our scenario with all its sensing, one episode at a time, with highway-env's traffic."""

    def __init__(self, scenario: str):
        self.cfg = cfg = load_scenario(scenario, SAME_TRAFFIC)
        self.world = World(cfg)
        self.texture = GroundTexture(self.world.ground_map, cfg.camera.ground_resolution_m)  # once per scenario
        self.trackers = [Tracker(cfg.tracker) for _ in cfg.rsus]
        self.driver = RouteFollower()
        self.timer = Timer()

    def episode(self, seed: int, steps: int, progress) -> None:
        cfg, world, tm = self.cfg, self.world, self.timer
        t0 = time.perf_counter()
        snap = world.reset(seed=seed)
        rng = np.random.default_rng(10_000 + seed)
        gnss = [Gnss(cfg.gnss, rng) for _ in cfg.egos]
        for trk in self.trackers:
            trk.reset()
        # sensors take the episode's occluders (parked vehicles may be jittered per seed)
        sensors = [RsuSensor(r, world.occluders) for r in cfg.rsus]
        cameras = [FrontCamera(cfg.camera, self.texture, world.occluders) for _ in cfg.egos]
        tm.reset_s += time.perf_counter() - t0
        tm.episodes += 1
        for _ in range(steps):
            t0 = time.perf_counter()
            plans = [self.driver.plan(world, i, snap) for i in range(len(world.egos))]
            t1 = time.perf_counter()
            frames = []
            snap = world.step(plans, on_frame=frames.append)
            tw = time.perf_counter()
            for sensor, trk in zip(sensors, self.trackers):
                every = max(1, int(round(10.0 / sensor.config.scan_rate_hz)))
                for k, frame in enumerate(frames):
                    if k % every == every - 1:
                        trk.step(sensor.sense(frame, rng))
                trk.track_set()
            tr = time.perf_counter()
            for i, cam in enumerate(cameras):
                cam.render(snap, snap.ego_rows[i])
                gnss[i].measure_snapshot(snap, snap.ego_rows[i], rng)
            t2 = time.perf_counter()
            tm.plan_s += t1 - t0
            tm.step_s += t2 - t1
            tm.world_s += tw - t1
            tm.rsu_s += tr - tw
            tm.steps += 1
            tm.users.append(len(snap))
            progress.update(1)
            if world.done:
                break


class HighwayEnv:
    """highway-env's intersection-v0; ``full_length`` keeps stepping after the ego's crash
    or arrival (until the 20 s limit), so that its traffic builds up as ours does."""

    def __init__(self, full_length: bool):
        import gymnasium as gym
        import highway_env  # noqa: F401 - registers the envs

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env = gym.make("intersection-v0", config={
                "simulation_frequency": 10, "policy_frequency": 2, "duration": 20,
                "initial_vehicle_count": 10, "spawn_probability": 0.6,
            })
        self.base = self.env.unwrapped  # past a termination gymnasium's checkers refuse to step the wrapper
        self.full_length = full_length
        self.timer = Timer()

    def episode(self, seed: int, steps: int, progress) -> None:
        tm = self.timer
        t0 = time.perf_counter()
        self.env.reset(seed=seed)
        tm.reset_s += time.perf_counter() - t0
        tm.episodes += 1
        for _ in range(steps):
            t0 = time.perf_counter()
            _, _, terminated, truncated, _ = self.base.step(1)
            tm.step_s += time.perf_counter() - t0
            tm.steps += 1
            tm.users.append(len(self.base.road.vehicles))
            progress.update(1)
            if truncated or (terminated and not self.full_length):
                break


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--quick", action="store_true", help="4 episodes x 20 steps each (under a minute)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per side (default 20, quick 4)")
    parser.add_argument("--steps", type=int, default=None, help="most steps per episode (default 40, quick 20)")
    parser.add_argument("--scenario", default="intersection-occluded", help="our scenario preset")
    parser.add_argument("--json", action="store_true", help="end with one JSON object")
    args = parser.parse_args(argv)
    episodes = args.episodes or (4 if args.quick else 20)
    steps = args.steps or (20 if args.quick else 40)
    sides = [Ours(args.scenario), HighwayEnv(full_length=True), HighwayEnv(full_length=False)]
    with tqdm(total=3 * episodes * steps, desc="world_step", unit="step", file=sys.stderr) as bar:
        for seed in range(episodes):  # interleaved, so a busy machine slows all three alike
            for side in sides:
                side.episode(seed, steps, bar)
    ours, theirs, short = (side.timer.summary() for side in sides)
    ratio = ours["steps_per_s"] / theirs["steps_per_s"]
    ratio_short = ours["steps_per_s"] / short["steps_per_s"]
    print(f"ours ({args.scenario}, world + RSU lidar/tracker at 10 Hz + camera + GNSS): "
          f"{ours['steps_per_s']:.1f} steps/s ({ours['ms_per_step']:.2f} ms/step, "
          f"{ours['mean_road_users']:.1f} road users; scripted planning {ours['plan_ms_per_step']:.2f} ms/step; "
          f"reset {ours['reset_ms']:.1f} ms)")
    print(f"  of which world {ours['world_ms_per_step']:.2f} ms (5 frames, a snapshot each), RSU detector + tracker "
          f"{ours['rsu_ms_per_step']:.2f} ms, camera + GNSS {ours['camera_gnss_ms_per_step']:.2f} ms")
    print(f"highway-env intersection-v0 (10 Hz sim, 2 Hz policy), full 20 s episodes: {theirs['steps_per_s']:.1f} steps/s "
          f"({theirs['ms_per_step']:.2f} ms/step, {theirs['mean_road_users']:.1f} vehicles; reset {theirs['reset_ms']:.1f} ms)")
    print(f"highway-env, episodes cut at its ego's crash or arrival: {short['steps_per_s']:.1f} steps/s "
          f"({short['ms_per_step']:.2f} ms/step, {short['mean_road_users']:.1f} vehicles, {short['steps']} steps)")
    print(f"ratio ours / highway-env: {ratio:.2f}x on equal episodes ({'faster' if ratio > 1 else 'slower'}); "
          f"{ratio_short:.2f}x against its cut episodes")
    if args.json:
        print(json.dumps({"scenario": args.scenario, "episodes": episodes, "steps_per_episode": steps,
                          "ours": ours, "highway_env": theirs, "highway_env_cut_at_termination": short,
                          "ratio": ratio, "ratio_vs_cut_episodes": ratio_short}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
