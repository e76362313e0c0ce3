"""The closed-loop runner: summaries agree with their records, intervals are right,
runs are reproducible, and the CLI's --json last line parses."""

from __future__ import annotations

import argparse
import json

import imageio.v2 as imageio
import numpy as np
import pytest

from coopdrive import eval_cli
from coopdrive.eval import CONVENTIONS, evaluate, summarize


@pytest.fixture(scope="module")
def two_episodes():
    return evaluate("intersection-occluded", "idm-camera", "all", episodes=2, seed=5, max_steps=6, progress=False)


def test_summary_is_consistent_with_the_episode_records(two_episodes):
    s = two_episodes
    recs = s["records"]
    assert [r["seed"] for r in recs] == [5, 6] == s["seeds"]["list"]
    assert s["episodes"] == 2
    for key in ("collision", "at_fault", "off_road", "arrived"):
        assert s[key]["count"] == sum(r[key] for r in recs)
        assert s[key]["low"] <= s[key]["rate"] <= s[key]["high"]
    for key in ("route_completion", "progress_m", "jerk", "min_ttc_s"):
        assert s[key]["mean"] == pytest.approx(np.mean([r[key] for r in recs]))
    for r in recs:
        assert 0.0 <= r["route_completion"] <= 1.0
        assert r["time_s"] == pytest.approx(0.5 * r["steps"])
        assert r["bytes_per_s"]["rsu_0"] > 0  # 'all' sends
    assert s["bytes_per_s"]["rsu_0"]["mean"] == pytest.approx(np.mean([r["bytes_per_s"]["rsu_0"] for r in recs]))
    assert "interval" in s["conventions"] and "route_completion" in s["conventions"]


def test_same_seed_same_records(two_episodes):
    again = evaluate("intersection-occluded", "idm-camera", "all", episodes=1, seed=5, max_steps=6, progress=False)
    assert again["records"][0] == two_episodes["records"][0]


def test_summary_names_its_intervals_and_keeps_them_in_range():
    records = [{"collision": k == 0, "at_fault": False, "off_road": False, "arrived": k > 0,
                "route_completion": 1.0 if k else 0.1, "min_ttc_s": 0.0 if k else 5.0,
                "bytes_per_s": {"rsu_0": 100.0 * k}, "json_bytes_per_s": {"rsu_0": 2000.0 * k}} for k in range(8)]
    s = summarize(records, ["rsu_0"], means=("route_completion", "min_ttc_s"))
    assert s["interval"] == {"confidence": 0.95, "rates": "wilson", "means": "bootstrap-percentile",
                             "resamples": 2000, "seed": 0}
    assert 0.0 <= s["route_completion"]["low"] <= s["route_completion"]["high"] <= 1.0
    assert s["min_ttc_s"]["low"] >= 0.0
    assert s["collision"]["count"] == 1 and s["arrived"]["count"] == 7
    assert "bootstrap" in CONVENTIONS["interval"] and "Wilson" in CONVENTIONS["interval"]


def _cli(argv):
    parser = argparse.ArgumentParser(prog="coopdrive")
    eval_cli.add_commands(parser.add_subparsers())
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_json_last_line_parses_and_gif_is_written(tmp_path, capsys):
    gif = tmp_path / "ep.gif"
    code = _cli(["eval", "--scenario", "midblock-crossing", "--ego", "constant-velocity,idm-v2x", "--rsu", "none",
                 "--episodes", "1", "--max-steps", "3", "--seed", "2", "--no-progress", "--render", str(gif), "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    assert code == 0
    doc = json.loads(out[-1])
    assert doc["command"] == "eval"
    assert [(r["ego"], r["rsu"]) for r in doc["rows"]] == [("constant-velocity", "rsu-none"), ("idm-v2x", "rsu-none")]
    assert all(r["interval"]["means"] == "bootstrap-percentile" for r in doc["rows"])
    assert any(line.startswith("constant-velocity") for line in out)  # the table
    assert any("percentile bootstrap" in line for line in out[:3])  # named in the table's header
    frames = imageio.mimread(gif)
    assert len(frames) == 4  # reset + 3 steps
    assert frames[0].shape[0] > frames[0].shape[1]  # top-down view with the camera strip below


def test_cli_help_names_the_intervals_and_a_bad_preset_names_its_flag(capsys):
    with pytest.raises(SystemExit) as e:
        _cli(["eval", "--help"])
    assert e.value.code == 0
    assert "--render" in (help_text := capsys.readouterr().out) and "bootstrap" in help_text
    with pytest.raises(SystemExit) as e:
        _cli(["eval", "--ego", "no-such-ego", "--episodes", "1", "--no-progress"])
    assert e.value.code == 2
    assert "--ego: no agent named 'no-such-ego'" in capsys.readouterr().err


def test_the_delivery_probe_is_passive_and_sizes_every_sdsm_in_json():
    # the same seed driven by hand, without the probe: the same drive, and the JSON bytes
    # the record reports are the JER sizes of the frames the RSU put on the air
    from coopdrive.environment.parallel import CoopDriveEnv
    from coopdrive.eval import run_episode
    from coopdrive.policies.team import PolicyTeam
    from coopdrive.v2x import codec

    team = PolicyTeam(CoopDriveEnv("intersection-occluded"), "idm-v2x", "rsu-all")
    rec = run_episode(team, 11, max_steps=8)
    obs, infos = team.reset(11)
    start, jer, received = infos["ego_0"]["progress_m"], 0, 0
    for _ in range(8):
        obs, _, _, _, infos = team.env.step(team.actions(obs))
        frame = team.env.roadside["rsu_0"].last_frame
        if frame is not None:
            jer += codec.json_bytes(*codec.decode(frame))
        received += infos["ego_0"]["bytes_received"]
    ego = rec["egos"]["ego_0"]
    assert ego["progress_m"] == infos["ego_0"]["progress_m"] - start  # the same drive, to the bit
    assert ego["received_bytes_per_s"] == received / (8 * 0.5) and received > 0
    assert rec["json_bytes_per_s"]["rsu_0"] == pytest.approx(jer / (8 * 0.5), rel=1e-12) and jer > 0
    assert jer > 10 * rec["bytes_per_s"]["rsu_0"] * 8 * 0.5  # JER spells member names: > 10x UPER
