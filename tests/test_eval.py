"""The closed-loop runner: summaries agree with their records, intervals are right,
runs are reproducible, and the CLI's --json last line parses."""

from __future__ import annotations

import argparse
import json

import imageio.v2 as imageio
import numpy as np
import pytest

from coopdrive import eval_cli
from coopdrive.eval import CONVENTIONS, bootstrap_interval, evaluate, paired_flags, summarize, wilson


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


def test_wilson_known_cases():
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-3)
    lo, hi = wilson(5, 10)
    assert (lo, hi) == (pytest.approx(0.2366, abs=1e-3), pytest.approx(0.7634, abs=1e-3))
    lo, hi = wilson(10, 10)
    assert lo == pytest.approx(0.7225, abs=1e-3) and hi == 1.0
    assert wilson(0, 0) == (0.0, 1.0)


def test_bootstrap_stays_inside_the_range_where_a_t_interval_leaves_it():
    # 19 episodes complete the route and one stops at 20 %: mean 0.96, and a Student-t
    # interval reaches 1.04; the share cannot exceed 1
    completion = [1.0] * 19 + [0.2]
    m, lo, hi = bootstrap_interval(completion)
    assert m == pytest.approx(0.96) and 0.0 <= lo < m < hi <= 1.0
    # TTC: most episodes meet someone at 0 s, two never do (capped at 5 s): t goes below 0
    ttc = [0.0] * 18 + [5.0, 5.0]
    m, lo, hi = bootstrap_interval(ttc)
    assert m == pytest.approx(0.5) and 0.0 <= lo < m < hi <= 5.0


def test_bootstrap_known_cases():
    # {0, 1} data: a resample mean is Binomial(10, 0.5) / 10, whose 2.5 % and 97.5 %
    # quantiles are 0.2 and 0.8
    m, lo, hi = bootstrap_interval([0.0, 1.0] * 5)
    assert (m, lo, hi) == (0.5, pytest.approx(0.2), pytest.approx(0.8))
    # many roughly normal values: close to mean +- 1.96 sd / sqrt(n)
    x = np.random.default_rng(3).normal(10.0, 2.0, 400)
    m, lo, hi = bootstrap_interval(x)
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert (hi - lo) / 2 == pytest.approx(half, rel=0.1) and lo < m < hi
    # degenerate samples: the mean itself, or NaN without data
    assert bootstrap_interval([3.0]) == (3.0, 3.0, 3.0)
    assert bootstrap_interval([0.7, 0.7, 0.7]) == pytest.approx((0.7, 0.7, 0.7), abs=1e-12)
    assert all(np.isnan(v) for v in bootstrap_interval([]))


def test_bootstrap_is_seeded():
    x = np.random.default_rng(0).uniform(0.0, 1.0, 30)
    assert bootstrap_interval(x) == bootstrap_interval(list(x))
    assert bootstrap_interval(x, seed=1) != bootstrap_interval(x, seed=2)


def test_summary_names_its_intervals_and_keeps_them_in_range():
    records = [{"collision": k == 0, "at_fault": False, "off_road": False, "arrived": k > 0,
                "route_completion": 1.0 if k else 0.1, "min_ttc_s": 0.0 if k else 5.0,
                "bytes_per_s": {"rsu_0": 100.0 * k}} for k in range(8)]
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


def _flags(crashed_seeds, n=20):
    return [{"seed": s, "collision": s in crashed_seeds} for s in range(n)]


def test_paired_flags_count_discordant_seeds_and_give_the_exact_mcnemar_p():
    a, b = _flags({0, 1, 2, 3, 4, 5, 6, 9}), _flags({9})  # 7 seeds crash in a only, 1 in both, 0 in b only
    out = paired_flags(a, b)
    assert out == {"flag": "collision", "seeds": 20, "only_a": 7, "only_b": 0, "p_value": 2 / 2 ** 7}
    assert paired_flags(b, a)["only_b"] == 7 and paired_flags(b, a)["p_value"] == out["p_value"]  # symmetric
    even = paired_flags(_flags({0, 1}), _flags({2, 3}))  # 2 against 2: no evidence either way
    assert even["p_value"] == 1.0
    split = paired_flags(_flags({0, 1, 2}), _flags({3}))  # 3 vs 1 of 4: 2 * (1 + 4) / 16
    assert split["p_value"] == 10 / 16


def test_paired_flags_use_only_the_shared_seeds():
    a = _flags({0, 1}, n=4)
    b = [r for r in _flags({1}, n=4) if r["seed"] != 0]  # seed 0 missing from b
    out = paired_flags(a, b)
    assert out["seeds"] == 3 and out["only_a"] == 0 and out["only_b"] == 0 and out["p_value"] == 1.0
