"""The privileged expert's closed-loop figures without the sensors: ~15x faster.

The expert reads only the ground truth (the world and its snapshot), never a camera,
a GNSS fix or an SDSM, so its episodes do not depend on anything the environment adds
to the world: stepping the bare :class:`~coopdrive.sim.world.World` with the same seed
gives the same episode as ``coopdrive eval --ego expert`` (the same world seed, the same
plans, the same collision, at-fault, arrival and route-completion outcomes, judged by
the same :mod:`coopdrive.metrics.outcome`: tested in tests/test_expert_world.py). Skipping the RSU lidar, tracker, cameras and codec makes a
200-episode run per scenario take minutes instead of a quarter of an hour, and
:func:`evaluate_expert_world` spreads episodes over worker processes as well.

What it cannot give: bytes on the air, TTC, comfort and the hidden-object share (they
need the environment); use ``coopdrive eval`` for those.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from coopdrive.conventions import PLAN_STEPS, STEP_DT_S
from coopdrive.environment.seeds import world_seed
from coopdrive.eval import CONVENTIONS, RATES, summarize
from coopdrive.metrics.outcome import EgoOutcome, ego_done, judge_crash
from coopdrive.policies.expert import Expert
from coopdrive.scenario import load_scenario
from coopdrive.sim.world import World

MEANS = ("route_completion", "progress_m", "time_s")  # the means the bare world gives


def run_expert_episode(world: World, expert: Expert, seed: int, max_steps: int | None = None) -> dict:
    """One episode of every ego driven by ``expert`` on the bare world; its record.

    Mirrors the environment: an ego leaves when it crashes, goes off the road or
    arrives, and then brakes to a stop (a zero plan); the episode ends when every ego
    has left or the time is up; at-fault is judged on the snapshot of the crash step.
    """
    snap = world.reset(world_seed(seed))
    n = len(world.egos)
    outcomes = [EgoOutcome(st.progress_m, st.route_length_m) for st in (world.ego_status(i) for i in range(n))]
    live = [True] * n
    steps = 0
    while any(live) and not world.done and (max_steps is None or steps < max_steps):
        plans = [expert.plan_world(world, i, snap) if live[i] else np.zeros((PLAN_STEPS, 2)) for i in range(n)]
        snap = world.step(plans)
        steps += 1
        for i in np.flatnonzero(live):
            st = world.ego_status(i)
            _, blamed = judge_crash(snap, snap.ego_rows[i], st, outcomes[i].flags["collision"])
            outcomes[i].update(st.crashed, blamed, st.off_road, st.arrived, st.progress_m)
            live[i] = not ego_done(st)
    per_ego = [o.record() for o in outcomes]
    rec = {"seed": int(seed), "steps": steps, "time_s": steps * STEP_DT_S}
    for key in RATES:
        rec[key] = any(e[key] for e in per_ego)
    for key in ("route_completion", "progress_m"):
        rec[key] = float(np.mean([e[key] for e in per_ego]))
    return rec


_WORKER: tuple[World, Expert] | None = None


def _init_worker(scenario: str, overrides: tuple[str, ...]) -> None:
    global _WORKER
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    _WORKER = (World(load_scenario(scenario, overrides=overrides)), Expert())


def _episode(job: tuple[int, int | None]) -> dict:
    world, expert = _WORKER
    return run_expert_episode(world, expert, *job)


def evaluate_expert_world(scenario: str, episodes: int, seed: int = 0, *, overrides: Sequence[str] = (),
                          workers: int = 1, progress: bool = True, max_steps: int | None = None) -> dict:
    """The expert over seeds ``seed .. seed + episodes - 1``: the summary dict of
    :func:`coopdrive.eval.evaluate` for the fields the bare world gives (rates with
    Wilson intervals; route completion, progress and time with t intervals), plus the
    records. ``workers`` > 1 runs episodes in that many processes (same records)."""
    if episodes < 1:
        raise ValueError(f"episodes={episodes}; expected >= 1")
    if workers < 1:
        raise ValueError(f"workers={workers}; expected >= 1")
    seeds = [seed + k for k in range(episodes)]
    jobs = [(s, max_steps) for s in seeds]
    overrides = tuple(overrides)
    from tqdm import tqdm

    bar = dict(desc=f"{scenario} expert (world only)", unit="ep", leave=False, disable=not progress,
               total=episodes)
    if workers == 1:
        _init_worker(scenario, overrides)
        records = [_episode(j) for j in tqdm(jobs, **bar)]
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers, initializer=_init_worker, initargs=(scenario, overrides)) as pool:
            records = list(tqdm(pool.imap(_episode, jobs), **bar))
    return {"scenario": scenario, "ego": "expert", "rsu": "(world only)",
            "seeds": {"first": seed, "count": episodes, "list": seeds}, "overrides": list(overrides),
            "conventions": CONVENTIONS, **summarize(records, (), means=MEANS), "records": records}
