"""PDMS on constructed scenes, the LQR tracker, and a cross-check on a collected log."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coopdrive.geometry import waypoints_to_displacements
from coopdrive.metrics import pdms as P
from coopdrive.metrics.lqr_tracker import interpolate_plan, track
from coopdrive.metrics.pdms_scene import Scene, agent_timeline
from coopdrive.metrics.planning import plan_headings
from coopdrive.metrics.road_area import RoadArea

ROOT = Path(__file__).resolve().parents[2]
ROAD = RoadArea(lanes=(np.array([[-60.0, -2.0], [200.0, -2.0], [200.0, 2.0], [-60.0, 2.0]]),), junction=[False])
ROUTE = np.stack([2.5 * np.arange(40), np.zeros(40)], -1)
EGO = np.array([5.0, 2.0])


def _boxes(rows):
    """future_boxes from (k, id, x, y, heading, speed) tuples of 5 x 2 m vehicles."""
    a = np.array(rows, dtype=float).reshape(-1, 6)
    n = len(a)
    return {"k": a[:, 0].astype(np.int8), "id": a[:, 1].astype(np.int64), "cls": np.zeros(n, np.int8),
            "x": a[:, 2], "y": a[:, 3], "heading": a[:, 4].astype(np.float32),
            "length": np.full(n, 5.0, np.float32), "width": np.full(n, 2.0, np.float32),
            "speed": a[:, 5].astype(np.float32)}


def _scene(speed=10.0, boxes=(), limit=14.0, road=ROAD):
    return Scene(pose=np.zeros(3), speed_mps=speed, ego_size=EGO, route=ROUTE,
                 agents=agent_timeline(_boxes(list(boxes)), np.zeros(3)), road=road, speed_limit_mps=limit)


def _straight(v):
    return np.tile([v * 0.5, 0.0], (6, 1))


def test_tracker_follows_a_straight_constant_speed_plan():
    w = np.cumsum(_straight(8.0), axis=0)[None]
    ref = interpolate_plan(w, plan_headings(w), 0.5)
    tr = track(ref, np.array([8.0]), np.array([5.0]))
    assert ref.shape == (1, 31, 3)
    assert np.abs(tr.x - ref[..., 0]).max() < 1e-6 and np.abs(tr.y).max() < 1e-9
    np.testing.assert_allclose(tr.speed, 8.0, atol=1e-6)


def test_tracker_follows_a_bend_within_a_metre():
    r, v = 40.0, 8.0
    th = v * 0.5 * np.arange(1, 7) / r
    w = np.stack([r * np.sin(th), r * (1 - np.cos(th))], -1)[None]
    ref = interpolate_plan(w, plan_headings(w), 0.5)
    tr = track(ref, np.array([v]), np.array([5.0]))
    err = np.hypot(tr.x - ref[..., 0], tr.y - ref[..., 1])
    assert err.max() < 1.0 and err[0, 1] < 0.1  # the soft lateral gains (q = 1, 10) cut a bend a little


def test_free_straight_plan_scores_all_ones_but_progress():
    out = P.pdms(_straight(10.0)[None], [_scene()])
    for k in ("nc", "dac", "ttc", "c"):
        assert out[k][0] == 1.0, k
    assert out["progress_m"][0] == pytest.approx(30.0, abs=1e-6)
    # the reference accelerates from 10 m/s towards the 14 m/s limit: it goes further than 30 m
    assert 30.0 < out["reference_progress_m"][0] < 14.0 * 3.0
    assert out["ep"][0] == pytest.approx(30.0 / out["reference_progress_m"][0])
    assert out["pdms"][0] == pytest.approx((5 + 5 * out["ep"][0] + 2) / 12)


def test_a_corner_off_the_road_gives_dac_and_pdms_zero():
    plan = np.tile([5.0, 0.25], (6, 1))  # drifts 1.5 m left: the left corners leave the 4 m lane
    out = P.pdms(plan[None], [_scene()])
    assert out["dac"][0] == 0.0 and out["pdms"][0] == 0.0 and out["ep"][0] == 0.0
    assert out["nc"][0] == 1.0


def test_stopped_ego_hit_from_behind_is_not_at_fault():
    # a car from 20 m behind at 10 m/s runs into the standing ego
    rear = [(k, 7, -20.0 + 5.0 * k, 0.0, 0.0, 10.0) for k in range(1, 7)]
    out = P.pdms(np.zeros((1, 6, 2)), [_scene(speed=0.0, boxes=rear)])
    assert out["tracked"].speed.max() <= P.EGO_STOPPED_MPS
    assert out["nc"][0] == 1.0


def test_moving_ego_into_a_stopped_car_is_at_fault():
    ahead = [(k, 7, 18.0, 0.0, 0.0, 0.0) for k in range(1, 7)]
    out = P.pdms(_straight(10.0)[None], [_scene(boxes=ahead)])
    assert out["nc"][0] == 0.0 and out["pdms"][0] == 0.0


def test_ttc_flags_a_braking_approach_that_never_touches():
    # braking at 3 m/s^2 from 10 m/s towards a standing car 24 m ahead: the ego stops
    # short of it (NC 1), but its constant-velocity projection 0.9 s ahead reaches it
    t = 0.5 * np.arange(1, 7)
    plan = waypoints_to_displacements(np.stack([10 * t - 1.5 * t**2, np.zeros(6)], -1))
    standing = [(k, 3, 24.0, 0.0, 0.0, 0.0) for k in range(1, 7)]
    out = P.pdms(plan[None], [_scene(boxes=standing)])
    assert out["nc"][0] == 1.0 and out["ttc"][0] == 0.0
    far = P.pdms(plan[None], [_scene(boxes=[(k, 3, 40.0, 0.0, 0.0, 0.0) for k in range(1, 7)])])
    assert far["ttc"][0] == 1.0
    aside = P.pdms(plan[None], [_scene(boxes=[(k, 3, 24.0, 6.0, 0.0, 0.0) for k in range(1, 7)])])
    assert aside["ttc"][0] == 1.0


def test_jerky_plan_fails_comfort():
    plan = np.array([[5.0, 0.0], [5.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])  # 10 m/s, then stop
    out = P.pdms(plan[None], [_scene()])
    assert out["c"][0] == 0.0
    signals = P.comfort_signals(out["tracked"])
    assert signals["a_lon"].min() < P.COMFORT["a_lon_min"] or np.abs(signals["jerk_lon"]).max() > P.COMFORT["jerk_lon"]


def test_reference_progress_under_5_m_gives_ep_one():
    out = P.pdms(np.zeros((1, 6, 2)), [_scene(speed=0.0, limit=1.0)])  # the reference crawls < 3 m
    assert out["reference_progress_m"][0] < P.EP_MIN_PROGRESS_M
    assert out["ep"][0] == 1.0 and out["progress_m"][0] == pytest.approx(0.0, abs=1e-9)


def test_pdms_is_averaged_per_sample():
    out = P.pdms(np.stack([_straight(10.0), np.tile([5.0, 0.25], (6, 1))]), [_scene(), _scene()])
    s = P.summarise_pdms(out)
    assert s["pdms"] == pytest.approx(out["pdms"].mean())
    assert s["pdms"] != pytest.approx(s["nc"] * s["dac"] * (5 * s["ttc"] + 5 * s["ep"] + 2 * s["c"]) / 12)


def test_bad_plan_shape_is_named():
    with pytest.raises(ValueError, match=r"\(B, 6, 2\)"):
        P.pdms(np.zeros((1, 5, 2)), [_scene()])


# ----------------------------------------------------------------------------- a collected log
@pytest.fixture(scope="module")
def collected(tmp_path_factory):
    out = tmp_path_factory.mktemp("log") / "io"
    subprocess.run([sys.executable, "-m", "coopdrive.cli", "collect", "--scenario", "intersection-occluded", "--ego",
                    "expert", "--rsu", "all", "--episodes", "2", "--out", str(out), "--no-progress"],
                   check=True, cwd=ROOT, capture_output=True)
    return out


def _independent_on_road(area: RoadArea, points: np.ndarray) -> np.ndarray:
    from matplotlib.path import Path as MplPath

    polys = area.lanes + area.paved
    return np.any([MplPath(p).contains_points(points, radius=1e-9) for p in polys], axis=0)


@pytest.mark.slow
def test_expert_future_on_a_collected_log(collected):
    from coopdrive.data import LogDataset
    from coopdrive.eval_open_loop import PLANNERS, Roads, score_rows
    from coopdrive.geometry import box_corners, frame_to_world

    ds = LogDataset(collected, split="all")
    per = score_rows(ds, PLANNERS["expert"], batch_size=64)
    assert len(ds) > 50
    assert np.all(per["l2"]["uniad"] == 0.0) and np.all(per["l2"]["vad"] == 0.0)
    assert not per["collision"]["skip-gt"].any()
    assert np.all(per["nc"] == 1.0)
    roads = Roads(ds)
    for i in range(len(ds)):
        scene = roads.scene(ds.extras(i))
        tr = P.pdms(ds[i]["disp"].numpy()[None].astype(float), [scene])["tracked"]
        corners = box_corners(np.stack([tr.x[0], tr.y[0]], -1), tr.heading[0], np.full(31, 5.0), np.full(31, 2.0))
        world = frame_to_world(corners, scene.pose[:2], float(scene.pose[2])).reshape(-1, 2)
        assert per["dac"][i] == float(_independent_on_road(scene.road, world).all()), i


@pytest.mark.slow
def test_eval_command_on_a_collected_log(collected):
    r = subprocess.run([sys.executable, "-m", "coopdrive.cli", "eval", "--log", str(collected), "--split", "all",
                        "--ego", "constant-velocity,expert", "--json"], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "UniAD" in r.stdout and "VAD" in r.stdout and "PDMS" in r.stdout
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["command"] == "eval" and [row["ego"] for row in out["rows"]] == ["constant-velocity", "expert"]
    expert = out["rows"][1]
    assert expert["l2_uniad"]["3s"]["mean"] == 0.0 and expert["l2_vad"]["avg"] == 0.0
    assert 0.0 < expert["pdms"]["mean"] <= 1.0
    assert out["rows"][0]["l2_uniad"]["3s"]["mean"] > 0.0
