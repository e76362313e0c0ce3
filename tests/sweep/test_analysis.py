"""The Pareto front and the figure's merging of points, on constructed cell summaries."""

from __future__ import annotations

from coopdrive.sweep.analysis import pareto_front
from coopdrive.sweep.report import _merged


def _cell(key, collision, bytes_, value=0.0):
    return {"key": key, "collision": {"rate": collision}, "air_bytes_per_s": {"mean": bytes_}, "value": value}


def test_the_front_keeps_exactly_the_undominated_cells():
    cells = [_cell("silent", 0.10, 0.0), _cell("cheap", 0.05, 200.0), _cell("waste", 0.05, 700.0),
             _cell("best", 0.01, 600.0), _cell("worse", 0.08, 300.0), _cell("tie", 0.01, 600.0)]
    # waste is beaten by cheap (same collisions, fewer bytes), worse by cheap on both; best and
    # tie are equal, so neither dominates the other
    assert pareto_front(cells) == ["silent", "cheap", "best", "tie"]


def test_budgets_a_policy_does_not_fill_merge_into_one_point():
    pts = [_cell("a", 0.0, 416.2, 600), _cell("b", 0.0, 205.0, 150), _cell("c", 0.0, 416.6, 1408)]
    merged = _merged(pts)
    assert [x for x, _ in merged] == [205.0, 416.2] and [len(g) for _, g in merged] == [1, 2]


def test_paired_comparisons_take_the_reference_then_the_silent_policy(tmp_path):
    from coopdrive.sweep.analysis import paired_comparisons
    from coopdrive.sweep.cells import budget_cells
    from coopdrive.sweep.store import SweepStore

    cells = budget_cells(["intersection-occluded"], "idm-v2x", ["rsu-none", "rsu-risk", "rsu-aoi"], [150.0])
    store = SweepStore(tmp_path)
    crashed = {"rsu-none": {0, 1, 2}, "rsu-risk": {0}, "rsu-aoi": {0, 3}}  # constructed episodes, seeds 0..4
    for cell in cells:
        store.write(cell, [{"seed": s, "collision": s in crashed[cell.rsu], "at_fault": False,
                            "route_completion": 1.0, "progress_m": 10.0 + s, "min_ttc_s": 5.0,
                            "bytes_per_s": {"rsu_0": 0.0}} for s in range(5)])
    rows = {(r["a"], r["b"]): r for r in paired_comparisons(store, cells, range(5), "rsu-risk")}
    assert set(rows) == {("rsu-risk", "rsu-aoi"), ("rsu-risk", "rsu-none"), ("rsu-none", "rsu-aoi")}
    c = rows[("rsu-risk", "rsu-none")]["collision"]
    assert (c["only_a"], c["only_b"], c["p_value"]) == (0, 2, 0.5)
    c = rows[("rsu-none", "rsu-aoi")]["collision"]
    assert (c["only_a"], c["only_b"]) == (2, 1)
    assert rows[("rsu-risk", "rsu-aoi")]["progress_m"]["mean"] == 0.0
