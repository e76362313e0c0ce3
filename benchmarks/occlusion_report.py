"""Does every scenario preset run, and how much does the RSU see that the ego cannot?

For each preset: seeded episodes with the scripted ego (sim/autopilot.py: route
following with IDM and the world's traffic rules as hints), every RSU's lidar detector
at its scan rate into its Kalman tracker, and every ego's front camera. Per policy step
and active ego (not crashed, not arrived) it counts the road users within 40 m of the
ego and among them those

- hidden: not visible in the ego's camera image (fewer than ``min_visible_pixels``);
- occluded: inside the camera's field of view yet hidden (blocked by a building, a
  parked or moving truck, another road user);
- hidden but tracked: hidden, and a confirmed track of some RSU is following it now.

The report gives their shares of all (ego, step, road user within 40 m) samples, the
share of ego-steps with at least one hidden-but-tracked road user, the episodes that
raised an exception (must be 0), and the egos' crash and arrival rates.

    python benchmarks/occlusion_report.py           # 100 episodes per preset
    python benchmarks/occlusion_report.py --quick   # 3 short episodes per preset
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import traceback

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

from coopdrive.geometry import wrap_angle  # noqa: E402
from coopdrive.scenario import load_scenario, scenario_names  # noqa: E402
from coopdrive.sensors.camera import FrontCamera  # noqa: E402
from coopdrive.sensors.ground import GroundTexture  # noqa: E402
from coopdrive.sensors.rsu import RsuSensor  # noqa: E402
from coopdrive.sim.autopilot import RouteFollower  # noqa: E402
from coopdrive.conventions import FRAMES_PER_STEP, FRAME_DT_S  # noqa: E402
from coopdrive.sim.world import World  # noqa: E402
from coopdrive.tracking import Tracker  # noqa: E402

NEAR_M = 40.0  # [m] road users this close to an ego are counted


def _episode(world: World, cfg, texture, seed: int, max_steps: int | None, counts: dict) -> None:
    snap = world.reset(seed=seed)
    rng = np.random.default_rng(1_000_003 + seed)  # sensor noise, apart from the world's streams
    cameras = [FrontCamera(cfg.camera, texture, world.occluders) for _ in cfg.egos]
    sensors = [RsuSensor(r, world.occluders) for r in cfg.rsus]
    trackers = [Tracker(cfg.tracker) for _ in cfg.rsus]
    every = [max(1, int(round(1.0 / (r.scan_rate_hz * FRAME_DT_S)))) for r in cfg.rsus]
    driver = RouteFollower()
    half_fov = np.deg2rad(cfg.camera.fov_deg) / 2
    done = [False] * len(cfg.egos)
    steps = 0
    while not world.done and not all(done) and (max_steps is None or steps < max_steps):
        frames = []
        snap = world.step([driver.plan(world, i, snap) for i in range(len(cfg.egos))], on_frame=frames.append)
        steps += 1
        for f, frame in enumerate(frames):  # 10 Hz frames; each RSU scans every k-th one
            number = (steps - 1) * FRAMES_PER_STEP + f + 1
            for sensor, trk, k in zip(sensors, trackers, every):
                if number % k == 0:
                    trk.step(sensor.sense(frame, rng))
        tracked_ids = set()
        for trk in trackers:
            tracked_ids.update(int(t) for t in trk.track_set().truth_id if t >= 0)
        tracked = np.isin(snap.ids, list(tracked_ids))
        for i, cam in enumerate(cameras):
            status = world.ego_status(i)
            if done[i] or status.crashed or status.arrived:
                if not done[i]:
                    counts["crashed"] += status.crashed
                    counts["arrived"] += status.arrived and not status.crashed
                done[i] = True
                continue
            row = snap.ego_rows[i]
            visible = cam.render(snap, row).visible
            offset = snap.position - snap.position[row]
            near = np.hypot(offset[:, 0], offset[:, 1]) < NEAR_M
            near[row] = False
            origin, heading = cam.camera_pose(snap, row)
            rel = snap.position - origin
            in_fov = np.abs(wrap_angle(np.arctan2(rel[:, 1], rel[:, 0]) - heading)) <= half_fov
            hidden = near & ~visible
            counts["samples"] += int(near.sum())
            counts["hidden"] += int(hidden.sum())
            counts["occluded"] += int((hidden & in_fov).sum())
            counts["in_fov"] += int((near & in_fov).sum())
            counts["hidden_tracked"] += int((hidden & tracked).sum())
            counts["occluded_tracked"] += int((hidden & in_fov & tracked).sum())
            counts["ego_steps"] += 1
            counts["ego_steps_with_hidden_tracked"] += bool((hidden & tracked).any())
    for i in range(len(cfg.egos)):
        if not done[i]:
            status = world.ego_status(i)
            counts["crashed"] += status.crashed
            counts["arrived"] += status.arrived and not status.crashed
    counts["steps"] += steps
    counts["egos"] += len(cfg.egos)


def report(name: str, episodes: int, max_steps: int | None, bar) -> dict:
    cfg = load_scenario(name)
    world = World(cfg)
    texture = GroundTexture(world.ground_map, cfg.camera.ground_resolution_m)
    keys = ("samples", "hidden", "occluded", "in_fov", "hidden_tracked", "occluded_tracked", "ego_steps",
            "ego_steps_with_hidden_tracked", "steps", "egos", "crashed", "arrived")
    counts = dict.fromkeys(keys, 0)
    errors = []
    for seed in range(episodes):
        try:
            _episode(world, cfg, texture, seed, max_steps, counts)
        except Exception:  # noqa: BLE001 - the report counts every failure and shows the first
            errors.append((seed, traceback.format_exc()))
        bar.update(1)

    def share(a: str, b: str) -> float:
        return counts[a] / counts[b] if counts[b] else 0.0

    return {
        "scenario": name, "episodes": episodes, "exceptions": len(errors),
        "first_exception": errors[0][1] if errors else "", "steps": counts["steps"],
        "rsus": len(cfg.rsus), "samples_within_40m": counts["samples"],
        "hidden_share": share("hidden", "samples"), "occluded_share": share("occluded", "samples"),
        "occluded_share_of_in_view": share("occluded", "in_fov"),
        "hidden_tracked_share": share("hidden_tracked", "samples"),
        "occluded_tracked_share": share("occluded_tracked", "samples"),
        "ego_steps_with_hidden_tracked": share("ego_steps_with_hidden_tracked", "ego_steps"),
        "ego_crash_rate": share("crashed", "egos"), "ego_arrival_rate": share("arrived", "egos"),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--quick", action="store_true", help="3 episodes of at most 12 steps per preset")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per preset (default 100, quick 3)")
    parser.add_argument("--scenarios", nargs="*", default=None, help="presets to run (default: all)")
    parser.add_argument("--json", action="store_true", help="end with one JSON object")
    args = parser.parse_args(argv)
    names = args.scenarios or scenario_names()
    episodes = args.episodes or (3 if args.quick else 100)
    max_steps = 12 if args.quick else None
    rows = []
    with tqdm(total=episodes * len(names), desc="occlusion_report", unit="episode", file=sys.stderr) as bar:
        for name in names:
            rows.append(report(name, episodes, max_steps, bar))
    print(f"{'scenario':24s} {'eps':>4s} {'exc':>4s} {'steps':>6s} {'hidden':>7s} {'occl.':>7s} "
          f"{'hid+RSU':>8s} {'occ+RSU':>8s} {'steps w/':>9s} {'crash':>6s} {'arrive':>7s}")
    for r in rows:
        print(f"{r['scenario']:24s} {r['episodes']:4d} {r['exceptions']:4d} {r['steps']:6d} "
              f"{r['hidden_share']:7.1%} {r['occluded_share']:7.1%} {r['hidden_tracked_share']:8.1%} "
              f"{r['occluded_tracked_share']:8.1%} {r['ego_steps_with_hidden_tracked']:9.1%} "
              f"{r['ego_crash_rate']:6.1%} {r['ego_arrival_rate']:7.1%}")
    print("shares of (ego, step, road user within 40 m) samples: hidden = not visible in the ego's camera; "
          "occl. = in its field of view but hidden; +RSU = and tracked by an RSU now; "
          "steps w/ = ego-steps with at least one hidden road user an RSU tracks")
    failed = [r for r in rows if r["exceptions"]]
    for r in failed:
        print(f"\n{r['scenario']}: {r['exceptions']} episodes raised; the first:\n{r['first_exception']}", file=sys.stderr)
    if args.json:
        print(json.dumps({"episodes_per_scenario": episodes, "near_m": NEAR_M, "scenarios": rows}))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
