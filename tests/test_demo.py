"""`coopdrive demo`: the GIF's episode chooser, its frame composer, and an end-to-end run."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from coopdrive.demo import GIF_SIDES, ROWS
from coopdrive.demo_gif import (
    LEGEND,
    PanelState,
    choose_episode,
    compose_frame,
    side_by_side,
)


def _record(seed: int, collision: bool = False, ttc: float = 2.0, completion: float = 1.0, time_s: float = 20.0):
    return {"seed": seed, "collision": collision, "min_ttc_s": ttc, "route_completion": completion, "time_s": time_s}


def test_chooser_prefers_a_collision_only_without_v2x_over_a_larger_ttc_gain():
    left = [_record(0, ttc=0.5), _record(1, collision=True, ttc=0.0), _record(2, collision=True, ttc=0.0)]
    right = [_record(0, ttc=4.5), _record(1, ttc=1.0), _record(2, ttc=2.0)]
    seed, reason, differs = choose_episode(left, right)
    # seeds 1 and 2 collide only without V2X; seed 2 has the larger TTC gain; seed 0's 4 s gain loses
    assert (seed, differs) == (2, True)
    assert "collides" in reason and reason.startswith("seed 2")


def test_chooser_then_takes_the_largest_ttc_gain_then_the_largest_completion_gain():
    left = [_record(0, ttc=1.0), _record(1, ttc=0.5), _record(2, ttc=1.0, completion=0.4)]
    right = [_record(0, ttc=1.5), _record(1, ttc=2.5), _record(2, ttc=1.0, completion=0.9)]
    assert choose_episode(left, right)[0] == 1  # TTC gain 2.0 s beats 0.5 s and a completion gain
    seed, reason, _ = choose_episode(left[2:], right[2:])
    assert seed == 2 and "0.90" in reason and "0.40" in reason


def test_chooser_names_a_seed_where_v2x_is_not_ahead():
    left = [_record(0), _record(1)]
    right = [_record(0), _record(1, collision=True, ttc=0.0)]  # only the V2X side crashes
    seed, reason, differs = choose_episode(left, right)
    assert (seed, differs) == (1, True)
    assert "does not come out ahead" in reason and "collision" in reason


def test_chooser_says_when_no_episode_differs_and_draws_the_first_seed():
    left = [_record(5), _record(3)]
    seed, reason, differs = choose_episode(left, [dict(r) for r in left])
    assert (seed, differs) == (3, False)
    assert reason.startswith("no episode differs")


def test_chooser_rejects_runs_without_a_common_seed():
    with pytest.raises(ValueError, match="share no seed"):
        choose_episode([_record(0)], [_record(1)])


def _panel(value: int, time_s: float, outcome: str | None = None) -> PanelState:
    return PanelState(np.full((40, 40, 3), value, np.uint8), time_s, 100, 90, outcome)


def test_frame_has_both_panels_titles_and_the_legend():
    frame = compose_frame(_panel(10, 3.0), _panel(200, 3.5, "COLLISION"), ("no V2X", "V2X"), "seed 0")
    h, w, c = frame.shape
    assert (w, c) == (2 * 40 + 6, 3)
    rows = np.flatnonzero((frame[:, :40] == 10).all(axis=(1, 2)))  # the left panel's rows
    assert len(rows) == 40
    top = rows[0]
    assert (frame[top:top + 40, :40] == 10).all()
    right = frame[top:top + 40, 46:]
    assert (right == 200).mean() > 0.5  # the right panel, partly under its outcome banner
    assert (right == np.array([200, 30, 30])).all(axis=-1).any()  # the COLLISION banner is drawn
    below = frame[top + 40:]
    for _, kind, colour in LEGEND:
        if kind == "box":  # every legend swatch is drawn, in the renderer's colour
            assert (below == np.array(colour)).all(axis=-1).any(), colour
    assert h > top + 40 + 16 * (len(LEGEND) // 3)


def test_side_by_side_holds_the_shorter_episode_on_its_last_frame():
    left = [_panel(10, 0.0), _panel(20, 0.5, "ARRIVED")]
    right = [_panel(100, t) for t in (0.0, 0.5, 1.0, 1.5)]
    frames = side_by_side(left, right, ("a", "b"))
    assert len(frames) == 4
    assert np.array_equal(frames[1][:, :40], frames[3][:, :40])  # left held
    assert not np.array_equal(frames[1][:, 46:], frames[3][:, 46:])  # right goes on (its clock)


def test_demo_rows_compare_v2x_with_the_references():
    assert [(r.rsu, r.ego) for r in ROWS][3:] == [("rsu-none", "expert"), ("rsu-none", "idm-camera")]
    assert [ROWS[i].rsu for i in GIF_SIDES] == ["rsu-none", "rsu-risk"]
    assert ROWS[GIF_SIDES[0]].ego == ROWS[GIF_SIDES[1]].ego  # one ego, with and without V2X


def test_demo_writes_table_plot_gif_and_json(tmp_path):
    out = tmp_path / "demo"
    proc = subprocess.run(
        [sys.executable, "-m", "coopdrive.cli", "demo", "--episodes", "1", "--out", str(out),
         "--set", "world.duration_s=3", "--json"],
        capture_output=True, text=True, check=True, timeout=600,
    )
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["command"] == "demo"
    labels = [row["label"] for row in report["rows"]]
    assert labels == ["OmniV2X, no V2X", "OmniV2X, V2X: risk, 1408 B/s", "OmniV2X, V2X: all, 1408 B/s",
                      "expert (privileged)", "camera only"]
    assert [f"row {k}/5: {label} " in proc.stderr for k, label in enumerate(labels, 1)] == [True] * 5
    assert report["rows"][0]["bytes_per_s"]["rsu_0"]["mean"] == 0  # "no V2X" sends nothing
    assert report["rows"][1]["bytes_per_s"]["rsu_0"]["mean"] > 0
    assert report["gif_seed"] == 0 and report["gif_sides"] == labels[:2]
    assert report["gif_matches_table"] is True  # the re-simulated episodes are the table's
    assert report["gif_reason"] in proc.stdout
    saved = json.loads((out / "demo.json").read_text())
    assert [len(r["records"]) for r in saved["rows"]] == [1] * 5 and saved["gif_reason"] == report["gif_reason"]
    for name in ("demo.png", "demo.gif", "demo.json"):
        assert (out / name).stat().st_size > 1000
    assert "expert (privileged)" in proc.stdout
