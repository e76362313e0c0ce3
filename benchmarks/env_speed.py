"""How fast is the cooperative env against highway-env, the engine it runs on?

Measured in one run, on one core unless said otherwise, the sides interleaved episode
by episode so that load on a shared machine hits them alike:

- baseline: highway-env's own ``intersection-v0`` at 10 Hz simulation / 2 Hz policy with
  its traffic (10 vehicles at reset, a new one with probability 0.6 per step, 20 s), the
  ego idling (``IDLE``), observation and reward included; its idling ego soon crashes,
  so it is stepped on past termination to the same 20 s as ours;
- ``world``: our :class:`~coopdrive.sim.world.World` alone (5 frames of 0.1 s per step:
  traffic, pedestrians and cyclists, the ego following its plan, collisions);
- ``no_v2x``: our PettingZoo env with no RSU: world, the ego's camera and GNSS,
  observations, rewards and infos;
- ``full``: our PettingZoo env as RL runs it: the above plus the RSU's lidar detector
  and Kalman tracker at 10 Hz, the SDSM it writes under the byte budget, the ego's BSM,
  the channel, and the ego decoding the SDSM into V2X tokens.

Our sides run ``intersection-occluded`` with highway-env's traffic settings. The ego
follows the scripted route follower and the RSU sends every track (``rsu-all``); their
planning is timed apart, as highway-env's idling ego costs nothing. Printed: policy
steps/s of each side and its ratio to the baseline (``ratio_world``, ``ratio_no_v2x``,
``ratio_full``, > 1 = faster), the full env's cost per step by part, the scaling with
10, 20 and 40 road users, and the vector env's aggregate steps/s with N = 1, 8
and 32 worlds in one process and with 2 worker processes. Resets are timed apart.

    python benchmarks/env_speed.py            # 20 episodes of 20 s (40 steps) per side
    python benchmarks/env_speed.py --quick    # 3 episodes per side: under a minute
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from collections import defaultdict

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core per process, as highway-env runs

import numpy as np  # noqa: E402
from tqdm import tqdm  # noqa: E402

# highway-env's intersection-v0 traffic, speed limit and episode length, applied to our
# scenario so that both sides simulate the same traffic (our presets run lighter or longer)
SAME_TRAFFIC = ("traffic.initial_vehicles=10", "traffic.spawn_probability=0.6", "world.duration_s=20",
                "world.speed_limit_mps=10")
SCENARIO = "intersection-occluded"
SCALING_ROAD_USERS = (10, 20, 40)  # road users in the scaling table
VECTOR_SIZES = (1, 8, 32)  # worlds per vector env
PARTS = ("world", "rsu_sensing", "v2x", "ego_sensing", "outputs")  # the full env's step, by part


class Clock:
    """Seconds, steps and road-user counts of one side; ``parts`` by name."""

    def __init__(self):
        self.clear()

    def clear(self) -> None:
        self.step_s = self.reset_s = 0.0
        self.steps = self.episodes = 0
        self.users: list[int] = []
        self.parts: dict[str, float] = defaultdict(float)
        self.stack: list[list] = []  # see timed()

    def summary(self) -> dict:
        n = max(self.steps, 1)
        out = {"steps": self.steps, "steps_per_s": self.steps / max(self.step_s, 1e-12),
               "ms_per_step": 1000 * self.step_s / n, "reset_ms": 1000 * self.reset_s / max(self.episodes, 1),
               "mean_road_users": float(np.mean(self.users)) if self.users else 0.0}
        if self.parts:
            out["ms_per_step_by_part"] = {k: 1000 * self.parts[k] / n for k in PARTS}
        return out


def timed(clock: Clock, part: str, fn):
    """``fn`` wrapped to add its wall time to ``clock.parts[part]``, exclusively: while a
    wrapped call runs inside another, the outer part's clock stands still."""
    def wrapper(*args, **kwargs):
        stack = clock.stack  # [part, time it last resumed] of the wrapped calls running now
        now = time.perf_counter()
        if stack:
            clock.parts[stack[-1][0]] += now - stack[-1][1]
        stack.append([part, now])
        try:
            return fn(*args, **kwargs)
        finally:
            now = time.perf_counter()
            done, resumed = stack.pop()
            clock.parts[done] += now - resumed
            if stack:
                stack[-1][1] = now
    return wrapper


class HighwayEnv:
    """highway-env's ``intersection-v0``, stepped to its 20 s limit past the ego's crash."""

    def __init__(self, vehicles: int = 10):
        import gymnasium as gym
        import highway_env  # noqa: F401 - registers the envs

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            self.env = gym.make("intersection-v0", config={
                "simulation_frequency": 10, "policy_frequency": 2, "duration": 20,
                "initial_vehicle_count": vehicles, "spawn_probability": 0.6,
            })
        self.base = self.env.unwrapped  # past a termination gymnasium's checkers refuse to step the wrapper
        self.clock = Clock()

    def episode(self, seed: int, steps: int, bar) -> None:
        c = self.clock
        t0 = time.perf_counter()
        self.env.reset(seed=seed)
        c.reset_s += time.perf_counter() - t0
        c.episodes += 1
        for _ in range(steps):
            t0 = time.perf_counter()
            _, _, _, truncated, _ = self.base.step(1)
            c.step_s += time.perf_counter() - t0
            c.steps += 1
            c.users.append(len(self.base.road.vehicles))
            bar.update(1)
            if truncated:
                break


class World:
    """Our world alone; the ego's route-follower plan is computed outside the clock."""

    def __init__(self, overrides: tuple[str, ...] = SAME_TRAFFIC):
        from coopdrive.scenario import load_scenario
        from coopdrive.sim.autopilot import RouteFollower
        from coopdrive.sim.world import World as SimWorld

        self.world = SimWorld(load_scenario(SCENARIO, overrides))
        self.driver = RouteFollower()
        self.clock = Clock()

    def episode(self, seed: int, steps: int, bar) -> None:
        c, world = self.clock, self.world
        t0 = time.perf_counter()
        snap = world.reset(seed=seed)
        c.reset_s += time.perf_counter() - t0
        c.episodes += 1
        for _ in range(steps):
            plans = [self.driver.plan(world, i, snap) for i in range(len(world.egos))]
            t0 = time.perf_counter()
            snap = world.step(plans)
            c.step_s += time.perf_counter() - t0
            c.steps += 1
            c.users.append(len(snap))
            bar.update(1)
            if world.done:
                break


class Env:
    """Our PettingZoo env, with (``v2x``) or without its RSU; the agents' policies run
    outside the clock. With ``by_part`` the full env's step is split into PARTS by
    wrapping its stages (the wrappers cost well under 1 % of a step)."""

    def __init__(self, v2x: bool, overrides: tuple[str, ...] = SAME_TRAFFIC, by_part: bool = False):
        import coopdrive
        from coopdrive.policies import make_agent
        from coopdrive.sim.autopilot import RouteFollower

        self.env = coopdrive.parallel_env(SCENARIO, overrides=overrides + (() if v2x else ("rsus=[]",)))
        self.driver = RouteFollower()
        self.rsu_policy = make_agent("rsu-all", role="rsu")
        self.clock = Clock()
        if by_part:
            self._split_into_parts()

    def _split_into_parts(self) -> None:
        env, c = self.env, self.clock
        for rs in env.roadside.values():
            rs.scan = timed(c, "rsu_sensing", rs.scan)  # detector + tracker, called from the world's frames
            rs.confirmed = timed(c, "rsu_sensing", rs.confirmed)  # the track set, built on its first read
        env._transmit = timed(c, "v2x", env._transmit)
        env._receive = timed(c, "v2x", env._receive)
        env._sense_egos = timed(c, "ego_sensing", env._sense_egos)
        env.world.step = timed(c, "world", env.world.step)

    def actions(self, obs: dict) -> dict:
        env = self.env
        out = {}
        for i, name in enumerate(env.ego_names):
            if name in env.agents:
                out[name] = self.driver.plan(env.world, i, env.snapshot).astype(np.float32)
        for name in env.rsu_names:
            if name in env.agents:
                out[name] = self.rsu_policy(obs[name])
        return out

    def episode(self, seed: int, steps: int, bar) -> None:
        c, env = self.clock, self.env
        parts = dict(c.parts)
        t0 = time.perf_counter()
        obs, _ = env.reset(seed=seed)
        c.reset_s += time.perf_counter() - t0
        c.parts = defaultdict(float, parts)  # the reset's own scan and sensing are not a step's
        c.episodes += 1
        for _ in range(steps):
            actions = self.actions(obs)
            t0 = time.perf_counter()
            obs, _, _, _, _ = env.step(actions)
            c.step_s += time.perf_counter() - t0
            c.steps += 1
            c.users.append(len(env.snapshot))
            bar.update(1)
            if not env.agents:
                break

    def summary(self) -> dict:
        c = self.clock
        if c.parts:  # what the wrapped stages did not take: observations, rewards, infos, glue
            parts = dict(c.parts)
            c.parts["outputs"] = c.step_s - sum(parts[k] for k in PARTS if k != "outputs")
            out = c.summary()
            c.parts = defaultdict(float, parts)
            return out
        return c.summary()


def scaled_traffic(road_users: int) -> tuple[str, ...]:
    """Overrides that hold our scenario near ``road_users``: half vehicles (the ego one of
    them), half pedestrians, each capped there and refilled as fast as they leave."""
    half = road_users // 2
    return ("world.duration_s=20", "world.speed_limit_mps=10", f"traffic.initial_vehicles={half}",
            f"traffic.max_vehicles={half}", "traffic.spawn_probability=1.0", f"vrus.initial_pedestrians={half - 1}",
            "vrus.initial_cyclists=0", f"vrus.max_vrus={half - 1}", "vrus.pedestrian_rate_hz=2.0")


def straight_plans(num_envs: int) -> np.ndarray:
    """(N, 6, 2) plans of 4 m per 0.5 s straight ahead: an RL policy's cheap stand-in."""
    return np.tile(np.array([[4.0, 0.0]] * 6, dtype=np.float32), (num_envs, 1, 1))


def vector_throughput(num_envs: int, workers: int, steps: int, seed: int) -> dict:
    """Aggregate policy steps/s of ``coopdrive.vector_env`` with ``num_envs`` worlds (auto-
    reset included: an RL collector's view), resets timed apart."""
    import coopdrive

    venv = coopdrive.vector_env(SCENARIO, num_envs=num_envs, workers=workers, rsu="rsu-all",
                                overrides=SAME_TRAFFIC)
    try:
        t0 = time.perf_counter()
        venv.reset(seed=seed)
        reset_s = time.perf_counter() - t0
        actions = straight_plans(num_envs)
        venv.step(actions)  # warm-up: lazy imports and first-use caches in every process
        t0 = time.perf_counter()
        for _ in range(steps):
            venv.step(actions)
        step_s = time.perf_counter() - t0
    finally:
        venv.close()
    return {"num_envs": num_envs, "workers": workers, "steps": steps, "env_steps": num_envs * steps,
            "steps_per_s": num_envs * steps / step_s, "reset_s": reset_s}


WARM_UP_SEED, WARM_UP_STEPS = 10_000, 3  # an untimed episode first: lazy imports, the ASN.1 compile


def run_interleaved(sides: dict, episodes: int, steps: int, desc: str) -> dict:
    """Episode ``seed`` of every side, then seed + 1, ...: load hits all sides alike.
    Each side first runs a short untimed episode, so one-time costs (imports, the ASN.1
    modules' compile on the first message, caches) stay out of the per-step figures."""
    with tqdm(total=len(sides) * (episodes * steps + WARM_UP_STEPS), desc=desc, unit="step", file=sys.stderr) as bar:
        for side in sides.values():
            side.episode(WARM_UP_SEED, WARM_UP_STEPS, bar)
            side.clock.clear()
        for seed in range(episodes):
            for side in sides.values():
                side.episode(seed, steps, bar)
    return {name: (side.summary() if hasattr(side, "summary") else side.clock.summary())
            for name, side in sides.items()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    parser.add_argument("--quick", action="store_true", help="3 episodes per side, shorter tables (under a minute)")
    parser.add_argument("--episodes", type=int, default=None, help="episodes per side (default 20, quick 3)")
    parser.add_argument("--steps", type=int, default=None, help="most steps per episode (default 40: the whole 20 s)")
    parser.add_argument("--no-scaling", action="store_true", help="skip the 10/20/40 road-user table")
    parser.add_argument("--no-vector", action="store_true", help="skip the vector env")
    parser.add_argument("--json", action="store_true", help="end with one JSON object")
    args = parser.parse_args(argv)
    # whole 20 s episodes in both modes: traffic builds up over an episode, and highway-env's
    # step grows with it faster than ours, so half episodes would measure another ratio
    episodes = args.episodes or (3 if args.quick else 20)
    steps = args.steps or 40

    sides = {"highway_env": HighwayEnv(), "world": World(), "no_v2x": Env(v2x=False),
             "full": Env(v2x=True, by_part=True)}
    result = run_interleaved(sides, episodes, steps, "env_speed")
    base = result["highway_env"]["steps_per_s"]
    ratios = {f"ratio_{k}": result[k]["steps_per_s"] / base for k in ("world", "no_v2x", "full")}
    labels = {"highway_env": "highway-env intersection-v0 (baseline)", "world": "our world alone",
              "no_v2x": "our env without V2X", "full": "our full env"}
    print(f"{episodes} episodes x {steps} steps per side, {SCENARIO} with highway-env's traffic; one core")
    for k, label in labels.items():
        r = result[k]
        ratio = "" if k == "highway_env" else f"  {r['steps_per_s'] / base:.2f}x"
        print(f"  {label:<40} {r['steps_per_s']:7.1f} steps/s {r['ms_per_step']:7.2f} ms/step "
              f"{r['mean_road_users']:5.1f} road users{ratio}")
    parts = result["full"]["ms_per_step_by_part"]
    print("  full env by part (ms/step): " + ", ".join(f"{k} {v:.2f}" for k, v in parts.items()))

    scaling = []
    if not args.no_scaling:
        n_ep, n_steps = (1, 40) if args.quick else (4, 40)
        # highway-env gets initial_vehicle_count = the same number; its entry lanes hold
        # fewer, so its mean vehicle count is printed beside ours
        for users in SCALING_ROAD_USERS:
            pair = {"highway_env": HighwayEnv(users), "full": Env(v2x=True, overrides=scaled_traffic(users))}
            r = run_interleaved(pair, n_ep, n_steps, f"{users} road users")
            row = {"road_users": users, "highway_env": r["highway_env"], "full": r["full"],
                   "ratio_full": r["full"]["steps_per_s"] / r["highway_env"]["steps_per_s"]}
            scaling.append(row)
            print(f"  {users:3d} road users: full env {r['full']['ms_per_step']:.2f} ms/step "
                  f"({r['full']['mean_road_users']:.1f} on average); highway-env with {users} vehicles at reset "
                  f"{r['highway_env']['ms_per_step']:.2f} ms/step ({r['highway_env']['mean_road_users']:.1f} "
                  f"on average): {row['ratio_full']:.2f}x")

    vector = []
    if not args.no_vector:
        v_steps = 5 if args.quick else 20
        configs = [(n, 1) for n in VECTOR_SIZES] + [(max(VECTOR_SIZES), 2)]
        for num_envs, workers in tqdm(configs, desc="vector env", file=sys.stderr):
            row = vector_throughput(num_envs, workers, v_steps, seed=0)
            row["ratio"] = row["steps_per_s"] / base
            vector.append(row)
            print(f"  vector env, {num_envs:2d} worlds, {workers} process{'es' if workers > 1 else ''}: "
                  f"{row['steps_per_s']:7.1f} env steps/s, {row['ratio']:.2f}x one highway-env core")

    print(f"ratio_full {ratios['ratio_full']:.2f}x, ratio_no_v2x {ratios['ratio_no_v2x']:.2f}x, "
          f"ratio_world {ratios['ratio_world']:.2f}x (ours / highway-env, > 1 = faster)")
    if args.json:
        print(json.dumps({"scenario": SCENARIO, "episodes": episodes, "steps_per_episode": steps, **ratios,
                          "sides": result, "scaling": scaling, "vector": vector}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
