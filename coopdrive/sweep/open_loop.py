"""The robustness levels scored open loop: a checkpoint's plans on a log, replayed per level.

The log replay (:class:`coopdrive.data.replay.ReplayOptions`) re-applies four of the
robustness axes to logged episodes: GNSS noise (the ego pose replaced by the truth plus
the level's noise), V2X latency, object dropout and extra detection noise on each sent
track. Message loss is closed loop only: the replay has no loss process. Each level's
result is kept in ``OUT/open_loop/<axis>-<level>.json`` with the log, checkpoint and
split it was scored on; a rerun with the same ones reuses it.
"""

from __future__ import annotations

import json
from pathlib import Path

from coopdrive.data.atomic import atomic_write_text
from coopdrive.sensors.config import GnssConfig
from coopdrive.sweep.cells import AXES

PLANNER = "checkpoint"  # the open-loop planner: the checkpoint with its V2X objects


def replay_options(axis: str, level: float) -> dict:
    """The ``LogDataset`` replay keyword of one robustness level."""
    field = AXES[axis].replay
    if field is None:
        raise ValueError(f"axis {axis!r} has no log replay (closed loop only)")
    if axis == "gnss_level":
        g = GnssConfig.paper_level(int(level))
        return {field: (g.position_sigma_m, g.heading_sigma_rad)}
    return {field: float(level)}


def open_loop_rows(out: Path, log: str, checkpoint: str, axes: dict, *, split: str = "test",
                   fraction: float = 1.0, steps: int = 20, batch_size: int = 32) -> list[dict]:
    """One row per (axis, level) the replay supports: L2, collision and PDMS headline figures."""
    from coopdrive.data import LogDataset
    from coopdrive.eval_open_loop import evaluate_open_loop, headline, open_loop_planner

    planner, options = open_loop_planner(PLANNER, checkpoint, steps)
    folder = Path(out) / "open_loop"
    folder.mkdir(parents=True, exist_ok=True)
    source = {"log": str(log), "checkpoint": str(checkpoint), "split": split, "fraction": fraction, "steps": steps}
    rows = []
    for axis, levels in axes.items():
        if AXES[axis].replay is None:
            continue
        for level in levels:
            path = folder / f"{axis}-{level:g}.json"
            if path.exists():
                try:
                    row = json.loads(path.read_text())
                except json.JSONDecodeError:
                    row = None  # a damaged cache entry is scored again
                if row is not None and row.get("source") == source:
                    rows.append(row)
                    continue
            dataset = LogDataset(log, split=split, fraction=fraction, **options, **replay_options(axis, level))
            if len(dataset) == 0:
                raise ValueError(f"the {split!r} split of {log} has no rows; try --split all")
            result = evaluate_open_loop(dataset, planner, PLANNER, batch_size=batch_size)
            row = {"axis": axis, "value": float(level), "source": source, "samples": len(dataset),
                   **headline(result)}
            atomic_write_text(path, json.dumps(row, default=float))
            rows.append(row)
    return rows
