"""Imitation targets and future boxes, finalised once an episode is complete.

The imitation target of a row is the expert's *realised* future (like a human log):
the ego's true poses at the next 6 policy steps, as step-wise displacements in the ego
frame of the row's true pose (x forward, y left). The open-loop metrics also need the
ground-truth boxes of every other road user at those same times. Both need steps after
the row, so the env runner emits per-step rows with a ``truth`` entry (the world's
:class:`~coopdrive.sim.truth.Snapshot` at that step, or a dict with the same arrays)
and :func:`finalise_targets` fills the target columns at the episode's end.

DAgger logs are the exception: their egos are the planner being trained, and each row
carries ``label_disp``, the privileged expert's plan at that state, which becomes its
target (valid at every step); their manifest's request says ``labels = "expert-plan"``.
"""

from __future__ import annotations

from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from coopdrive.data import schema as S
from coopdrive.data.rows import RowError, empty_struct

TRUTH_KEY = "truth"  # the per-step ground truth in an emitted row, dropped when finalised
LABEL_KEY = "label_disp"  # DAgger: the expert's plan at the row's state, which becomes its target
TRUTH_FIELDS = ("ids", "classes", "position", "heading", "length", "width", "speed")


def _truth_arrays(truth: Any, where: str) -> dict[str, np.ndarray]:
    """A Snapshot (attributes) or a mapping -> the arrays future boxes are made of."""
    get = truth.get if isinstance(truth, Mapping) else lambda k: getattr(truth, k, None)
    out = {k: get(k) for k in TRUTH_FIELDS}
    missing = [k for k, v in out.items() if v is None]
    if missing:
        raise RowError(f"{where}: truth lacks {missing}; give a Snapshot or a dict with {list(TRUTH_FIELDS)}")
    out = {k: np.asarray(v) for k, v in out.items()}
    n = out["ids"].shape[0]
    if out["position"].shape != (n, 2) or any(out[k].shape != (n,) for k in TRUTH_FIELDS if k != "position"):
        shapes = {k: v.shape for k, v in out.items()}
        raise RowError(f"{where}: truth arrays must be (N,) and position (N, 2); got {shapes}")
    return out


def future_boxes(truths: Sequence[Any | None], ego_id: int, where: str = "row") -> dict[str, np.ndarray]:
    """Struct-of-arrays boxes of every road user except ``ego_id`` at plan steps k=1..6.

    ``truths[k-1]`` is the truth at plan step k, or None past the episode's end.
    """
    parts = []
    for k, truth in enumerate(truths, start=1):
        if truth is None:
            continue
        t = _truth_arrays(truth, where)
        keep = t["ids"] != ego_id  # the ego's own box is the plan's, not an obstacle
        m = int(keep.sum())
        parts.append({
            "k": np.full(m, k, np.int8), "id": t["ids"][keep].astype(np.int64),
            "cls": t["classes"][keep].astype(np.int8), "x": t["position"][keep, 0].astype(np.float64),
            "y": t["position"][keep, 1].astype(np.float64), "heading": t["heading"][keep].astype(np.float32),
            "length": t["length"][keep].astype(np.float32), "width": t["width"][keep].astype(np.float32),
            "speed": t["speed"][keep].astype(np.float32),
        })
    if not parts:
        return empty_struct(S.BOX_FIELDS)
    return {name: np.concatenate([p[name] for p in parts]) for name, _ in S.BOX_FIELDS}


def displacement_targets(poses: np.ndarray, index: int, available: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step-wise displacements (H, 2) [m] and validity (H,) of the future after ``index``.

    ``poses`` (S, 3) true poses [x, y, heading] of one ego at consecutive policy steps;
    ``available`` (S,) whether each step exists. Displacements are in the ego frame of
    ``poses[index]``; invalid steps (past the end) are 0.
    """
    x0, y0, h0 = poses[index]
    c, s = np.cos(h0), np.sin(h0)
    disp = np.zeros((S.PLAN_STEPS, 2), dtype=np.float64)
    valid = np.zeros(S.PLAN_STEPS, dtype=bool)
    prev = np.zeros(2)
    for k in range(1, S.PLAN_STEPS + 1):
        j = index + k
        if j >= len(poses) or not available[j]:
            break  # a gap ends the future: later steps are not the same continuous drive
        dx, dy = poses[j, 0] - x0, poses[j, 1] - y0
        w = np.array([c * dx + s * dy, -s * dx + c * dy])  # world -> ego frame
        disp[k - 1] = w - prev
        valid[k - 1] = True
        prev = w
    return disp.astype(np.float32), valid


def finalise_targets(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Emitted rows of one episode -> finalised rows (same order), targets filled.

    Each emitted row carries ``truth`` (the world at that step); it is dropped. For each
    agent the rows are matched by ``step``; the target of step s uses the true poses at
    steps s+1..s+6 and is marked invalid from the first missing step on.
    """
    rows = list(rows)
    by_agent: dict[str, dict[int, int]] = {}
    for i, row in enumerate(rows):
        if TRUTH_KEY not in row:
            raise RowError(f"row {i} (step={row.get('step')!r}, agent={row.get('agent')!r}): "
                           f"missing '{TRUTH_KEY}' (the world's Snapshot at that step)")
        steps = by_agent.setdefault(str(row["agent"]), {})
        step = int(row["step"])
        if step in steps:
            raise RowError(f"agent {row['agent']!r} has two rows for step {step}")
        steps[step] = i
    out: list[dict[str, Any] | None] = [None] * len(rows)
    for agent, steps in by_agent.items():
        first, last = min(steps), max(steps)
        span = last - first + 1
        poses = np.zeros((span, 3))
        available = np.zeros(span, dtype=bool)
        for step, i in steps.items():
            poses[step - first] = np.asarray(rows[i]["pose_true"], dtype=np.float64)
            available[step - first] = True
        for step, i in steps.items():
            row = rows[i]
            disp, valid = displacement_targets(poses, step - first, available)
            truths = [rows[steps[step + k]][TRUTH_KEY] if valid[k - 1] else None
                      for k in range(1, S.PLAN_STEPS + 1)]
            where = f"row (step={step}, agent={agent!r})"
            final = {key: value for key, value in row.items() if key not in (TRUTH_KEY, LABEL_KEY)}
            final["future_boxes"] = future_boxes(truths, int(row["ego_id"]), where)
            if LABEL_KEY in row:  # a DAgger row: the expert's plan at this state is the target
                disp, valid = np.asarray(row[LABEL_KEY], dtype=np.float32), np.ones(S.PLAN_STEPS, dtype=bool)
            final["target_disp"] = disp
            final["target_valid"] = valid
            out[i] = final
    return out  # type: ignore[return-value]
