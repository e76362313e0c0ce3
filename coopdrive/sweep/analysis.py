"""A sweep's figures: per-cell summaries, paired comparisons and the Pareto front.

- :func:`cell_summary` - one cell over the sweep's seeds: the summary of
  :func:`coopdrive.eval.summarize` (rates with Wilson intervals, means with bootstrap
  intervals, the delivered share pooled over episodes), the bytes all its RSUs put on
  the air together, and in multi-ego scenarios the same summary per ego;
- :func:`paired_comparisons` - within each condition (scenario, axis, level), a
  reference RSU policy against every other, and every policy against the silent one;
  along each robustness axis, every level against the first; all on the same seeds: McNemar on collisions and at-fault collisions, paired bootstrap on
  route completion, progress and min TTC;
- :func:`pareto_front` - the cells no other cell beats on both collision rate and bytes.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Sequence

from coopdrive.eval import summarize
from coopdrive.stats import bootstrap_interval, paired_difference, paired_flags
from coopdrive.sweep.cells import SILENT_RSU, Cell
from coopdrive.sweep.store import SweepStore

PAIRED_FLAGS = ("collision", "at_fault")
PAIRED_MEANS = ("route_completion", "progress_m", "min_ttc_s")


def cell_summary(store: SweepStore, cell: Cell, seeds: Sequence[int]) -> dict:
    """The cell's figures over ``seeds`` (those on disk; ``episodes`` says how many)."""
    records = store.episodes(cell, seeds)
    if not records:
        raise ValueError(f"cell {cell.key}: no episodes on disk for seeds {seeds[0]}..{seeds[-1]}; run the sweep first")
    rsus = sorted(records[0]["bytes_per_s"])
    out = {"key": cell.key, "scenario": cell.scenario, "ego": cell.ego, "rsu": cell.rsu, "axis": cell.axis,
           "value": cell.value, "overrides": list(cell.overrides), **summarize(records, rsus)}
    for column, total in (("bytes_per_s", "air_bytes_per_s"), ("json_bytes_per_s", "air_json_bytes_per_s")):
        m, lo, hi = bootstrap_interval([sum(r[column].values()) for r in records])
        out[total] = {"mean": m, "low": lo, "high": hi}
    egos = sorted(records[0]["egos"])
    if len(egos) > 1:
        out["per_ego"] = {e: summarize([r["egos"][e] for r in records if e in r["egos"]], ()) for e in egos}
    return out


def paired_comparisons(store: SweepStore, cells: Sequence[Cell], seeds: Sequence[int], reference: str) -> list[dict]:
    """Seed-by-seed comparisons within each condition: ``reference`` (an RSU policy)
    against each other policy, then every policy against the silent one ("does V2X
    help at all?"); on the budget axis the silent policy (budget-free) joins every
    budget's group. On a robustness axis, also each level against the axis's first
    (least degraded) level, for the same policy ("what does this degradation cost?")."""
    groups: dict[tuple, list[Cell]] = defaultdict(list)
    silent = {c.scenario: c for c in cells if c.rsu == SILENT_RSU and c.axis == "budget"}
    for c in cells:
        if not (c.rsu == SILENT_RSU and c.axis == "budget"):
            groups[(c.scenario, c.ego, c.axis, c.value)].append(c)
    out = []
    for (scenario, ego, axis, value), members in groups.items():
        if axis == "budget" and scenario in silent:
            members = members + [silent[scenario]]
        done: set[frozenset] = set()
        for ref in (reference, SILENT_RSU):
            a_cell = next((c for c in members if c.rsu == ref), None)
            if a_cell is None:
                continue
            a = store.episodes(a_cell, seeds)
            for other in members:
                pair = frozenset((ref, other.rsu))
                if other.rsu == ref or pair in done:
                    continue
                done.add(pair)
                b = store.episodes(other, seeds)
                row = {"scenario": scenario, "ego": ego, "axis": axis, "value": value, "a": ref, "b": other.rsu}
                out.append(_paired_row(row, a, b))
    # robustness: each level of an axis against its first (least degraded) level, same policy
    levels: dict[tuple, list[Cell]] = defaultdict(list)
    for c in cells:
        if c.axis != "budget":
            levels[(c.scenario, c.ego, c.rsu, c.axis)].append(c)
    for (scenario, ego, rsu, axis), members in levels.items():
        first, *rest = sorted(members, key=lambda c: c.value)
        a = store.episodes(first, seeds)
        for other in rest:
            row = {"scenario": scenario, "ego": ego, "axis": axis, "value": other.value,
                   "a": f"{rsu} at {first.value:g}", "b": f"{rsu} at {other.value:g}"}
            out.append(_paired_row(row, a, store.episodes(other, seeds)))
    return out


def _paired_row(row: dict, a: list[dict], b: list[dict]) -> dict:
    """``row`` with the paired statistics of episode records ``a`` against ``b``."""
    for flag in PAIRED_FLAGS:
        row[flag] = paired_flags(a, b, flag)
    for key in PAIRED_MEANS:
        row[key] = paired_difference({r["seed"]: r[key] for r in a}, {r["seed"]: r[key] for r in b})
    return row


def pareto_front(summaries: Sequence[dict]) -> list[str]:
    """Keys of the cells on the front of (collision rate, bytes on the air), both lower
    better: no other cell is at least as good on both and better on one."""
    pts = [(s["key"], s["collision"]["rate"], s["air_bytes_per_s"]["mean"]) for s in summaries]
    front = []
    for key, c, b in pts:
        dominated = any((c2 <= c and b2 <= b) and (c2 < c or b2 < b) for k2, c2, b2 in pts if k2 != key)
        if not dominated:
            front.append(key)
    return front
