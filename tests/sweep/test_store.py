"""Sweep records on disk: Parquet round trips, resume planning, duplicates, damage."""

from __future__ import annotations

import math

import pytest

from coopdrive.environment.parallel import CoopDriveEnv
from coopdrive.eval import run_episode
from coopdrive.policies.team import PolicyTeam
from coopdrive.sweep.cells import budget_cells
from coopdrive.sweep.runner import plan_tasks
from coopdrive.sweep.store import StoreError, SweepStore


@pytest.fixture(scope="module")
def cell_and_records():
    (cell,) = budget_cells(["multi-cav-intersection"], "idm-v2x", ["rsu-risk"], [300.0])
    team = PolicyTeam(CoopDriveEnv(cell.scenario, overrides=cell.overrides), cell.ego, cell.rsu)
    return cell, [run_episode(team, s, max_steps=3) for s in (4, 5, 6)]


def _same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b and type(a) is type(b)


def test_records_round_trip_through_parquet(tmp_path, cell_and_records):
    cell, records = cell_and_records
    store = SweepStore(tmp_path)
    store.write(cell, records[:2])
    store.write(cell, records[2:])
    back = store.episodes(cell)
    assert len(back) == 3 and all(_same(a, b) for a, b in zip(records, back))
    assert set(back[0]["egos"]) == {"ego_0", "ego_1", "ego_2"}
    assert set(back[0]["bytes_per_s"]) == {"rsu_0", "rsu_1"}
    assert [r["seed"] for r in store.episodes(cell, seeds=[6, 4])] == [4, 6]


def test_resume_plans_only_missing_seeds_in_chunks(tmp_path, cell_and_records):
    cell, records = cell_and_records
    store = SweepStore(tmp_path)
    store.write(cell, [records[1]])  # seed 5 done
    tasks = plan_tasks(store, [cell], range(4, 12), chunk=3)
    assert [t.seeds for t in tasks] == [(4, 6, 7), (8, 9, 10), (11,)]
    with pytest.raises(ValueError, match="chunk=0"):
        plan_tasks(store, [cell], range(3), chunk=0)


def test_a_seed_in_two_parts_counts_once(tmp_path, cell_and_records):
    cell, records = cell_and_records
    store = SweepStore(tmp_path)
    store.write(cell, records[:2])
    store.write(cell, records[1:])  # seed 5 again (two sweeps into one folder)
    assert [r["seed"] for r in store.episodes(cell)] == [4, 5, 6]


def test_a_damaged_part_is_named_and_nothing_else_is_touched(tmp_path, cell_and_records):
    cell, records = cell_and_records
    store = SweepStore(tmp_path)
    good = store.write(cell, records[:1])
    bad = store.cell_dir(cell) / "part-000009-000009.parquet"
    bad.write_bytes(b"PAR1 not really")
    with pytest.raises(StoreError, match="part-000009-000009.parquet: not a readable Parquet"):
        store.episodes(cell)
    assert good.exists() and bad.exists()
    with pytest.raises(ValueError, match="no records"):
        store.write(cell, [])
