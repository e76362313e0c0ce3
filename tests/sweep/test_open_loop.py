"""The robustness levels replayed open loop: a tiny checkpoint on a synthetic V2X log."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "data"))
from data_fixtures import V2X_SOURCE, make_log  # noqa: E402

from coopdrive.sensors.config import GnssConfig  # noqa: E402
from coopdrive.sweep.open_loop import open_loop_rows, replay_options  # noqa: E402


@pytest.fixture(scope="module")
def log_and_planner(tmp_path_factory):
    import omniv2x

    root = tmp_path_factory.mktemp("ol")
    make_log(root / "log", V2X_SOURCE, episodes=2)
    model = omniv2x.build_planner("small", d_model=32, n_blocks=1, n_heads=2, backbone_channels=(4,), feature_dim=8)
    model.fit_normalizer(torch.randn(64, 6, 2, generator=torch.Generator().manual_seed(0)))
    omniv2x.save_planner(model, root / "planner")
    return root / "log", root / "planner"


def test_levels_map_to_replay_options():
    g = GnssConfig.paper_level(2)
    assert replay_options("gnss_level", 2) == {"localisation_noise": (g.position_sigma_m, g.heading_sigma_rad)}
    assert replay_options("dropout", 0.3) == {"object_dropout": 0.3}
    assert replay_options("detection_error_m", 0.5) == {"detection_noise_m": 0.5}
    with pytest.raises(ValueError, match="'loss' has no log replay"):
        replay_options("loss", 0.1)


def test_open_loop_rows_score_each_replayable_level_and_are_reused(tmp_path, log_and_planner):
    log, planner = log_and_planner
    axes = {"latency_s": (0.0, 2.0), "loss": (0.5,), "dropout": (1.0,)}
    rows = open_loop_rows(tmp_path, str(log), str(planner), axes, split="all", steps=2)
    assert [(r["axis"], r["value"]) for r in rows] == [("latency_s", 0.0), ("latency_s", 2.0), ("dropout", 1.0)]
    assert all(math.isfinite(r["l2_uniad_avg"]) and r["samples"] > 0 for r in rows)
    # a 2 s latency (older than the token age limit) and a 100 % dropout leave the planner without
    # V2X objects: the same plans, hence the same L2
    assert rows[1]["l2_uniad_avg"] == pytest.approx(rows[2]["l2_uniad_avg"], abs=1e-6)
    cached = tmp_path / "open_loop" / "latency_s-2.json"
    stamp = cached.stat().st_mtime_ns
    again = open_loop_rows(tmp_path, str(log), str(planner), axes, split="all", steps=2)
    same = lambda a, b: json.dumps(a) == json.dumps(b)  # noqa: E731 (PDMS is NaN without a road: NaN != NaN)
    assert same(again, rows) and cached.stat().st_mtime_ns == stamp  # read back, not scored again
    cached.write_text("{not json")  # a damaged entry is scored again
    assert same(open_loop_rows(tmp_path, str(log), str(planner), axes, split="all", steps=2)[1], rows[1])
    assert json.loads(cached.read_text())["value"] == 2.0


def test_the_robustness_command_scores_open_loop_beside_closed_loop(tmp_path, log_and_planner, capsys):
    from coopdrive.cli import main

    log, planner = log_and_planner
    code = main(["sweep", "robustness", "--axes", "latency_s=0:2", "--episodes", "1", "--max-steps", "2",
                 "--no-progress", "--out", str(tmp_path), "--log", str(log), "--checkpoint", str(planner),
                 "--split", "all", "--sample-steps", "2", "--json"])
    assert code == 0
    doc = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [c["value"] for c in doc["cells"]] == [0.0, 2.0] and len(doc["open_loop"]) == 2
    assert "## Open loop" in (tmp_path / "report.md").read_text()
