"""Running a sweep's cells on common random numbers, resumably, in worker processes.

Every cell of a scenario runs the same seeds ``seed .. seed + episodes - 1``, so two
cells meet the same traffic, pedestrians and sensor noise episode by episode and their
per-seed differences can be paired (:mod:`coopdrive.stats`). The work is cut into
tasks of at most ``chunk`` episodes of one cell; each finished task is one Parquet part
(:class:`~coopdrive.sweep.store.SweepStore`). A rerun runs only the (cell, seed) pairs
not on disk, so a killed sweep resumes where it stopped, and a larger ``episodes``
extends every cell. An episode's record depends on its cell and seed only, not on which
worker ran it or what ran before it there, so a resumed sweep has the records an
uninterrupted one would have.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass
from typing import Sequence

from coopdrive.sweep.cells import Cell
from coopdrive.sweep.store import SweepStore

CHUNK = 5  # episodes per task: what a kill can lose, and how often the progress bar moves


@dataclass(frozen=True)
class Task:
    cell: Cell
    seeds: tuple[int, ...]
    max_steps: int | None = None


def plan_tasks(store: SweepStore, cells: Sequence[Cell], seeds: Sequence[int], chunk: int = CHUNK,
               max_steps: int | None = None) -> list[Task]:
    """The tasks still to run: each cell's missing seeds, in runs of at most ``chunk``."""
    if chunk < 1:
        raise ValueError(f"chunk={chunk}; expected >= 1")
    tasks = []
    for cell in cells:
        done = store.done_seeds(cell)
        missing = [s for s in seeds if s not in done]
        tasks += [Task(cell, tuple(missing[i:i + chunk]), max_steps) for i in range(0, len(missing), chunk)]
    return tasks


# One (cell key, team) per worker process: consecutive tasks of a cell reuse the env.
_TEAM: tuple[str, object] | None = None


def _init_worker() -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import torch

    torch.set_num_threads(1)  # a planner in each of W processes: one thread each


def run_task(task: Task) -> tuple[Task, list[dict]]:
    """Run one task's episodes (in a worker or the parent): (task, its episode records)."""
    global _TEAM
    from coopdrive.environment.parallel import CoopDriveEnv
    from coopdrive.eval import run_episode
    from coopdrive.policies.team import PolicyTeam

    cell = task.cell
    if _TEAM is None or _TEAM[0] != cell.key:
        env = CoopDriveEnv(cell.scenario, overrides=cell.overrides)
        _TEAM = (cell.key, PolicyTeam(env, cell.ego, cell.rsu, cell.ego_overrides))
    team = _TEAM[1]
    return task, [run_episode(team, s, max_steps=task.max_steps) for s in task.seeds]


def run_cells(store: SweepStore, cells: Sequence[Cell], seeds: Sequence[int], *, workers: int = 1,
              chunk: int = CHUNK, max_steps: int | None = None, progress: bool = True) -> dict:
    """Run what is missing of ``cells`` x ``seeds``; each finished task is written at once.
    Returns counts: episodes run now, episodes found on disk, and the wall time [s]."""
    if workers < 1:
        raise ValueError(f"workers={workers}; expected >= 1")
    from tqdm import tqdm

    tasks = plan_tasks(store, cells, seeds, chunk, max_steps)
    to_run = sum(len(t.seeds) for t in tasks)
    total = len(cells) * len(seeds)
    start = time.perf_counter()
    bar = tqdm(total=total, initial=total - to_run, unit="ep", desc="sweep", disable=not progress, smoothing=0.05)
    try:
        if workers == 1 or len(tasks) <= 1:
            _init_worker()
            results = map(run_task, tasks)
            for task, records in results:
                store.write(task.cell, records)
                bar.update(len(records))
        else:
            import multiprocessing as mp

            # spawn: safe whatever the parent imported (torch); tasks are grouped by cell,
            # and imap hands them out in order, so a worker mostly stays on one cell
            with mp.get_context("spawn").Pool(workers, initializer=_init_worker) as pool:
                for task, records in pool.imap_unordered(run_task, tasks):
                    store.write(task.cell, records)
                    bar.update(len(records))
    finally:
        bar.close()
    return {"episodes_run": to_run, "episodes_on_disk": total - to_run, "wall_s": time.perf_counter() - start}
