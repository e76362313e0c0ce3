"""The open-loop runner on a tiny synthetic log (no road layout: PDMS is unavailable
there, L2 and collision are not), and the bad-input errors of ``coopdrive eval --log``."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent / "data"))
from data_fixtures import EGO_ONLY_SOURCE, make_log  # noqa: E402

from coopdrive.data import LogDataset  # noqa: E402
from coopdrive.eval_open_loop import PLANNERS, evaluate_open_loop, format_table, score_rows  # noqa: E402


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    out = tmp_path_factory.mktemp("syn") / "log"
    make_log(out, EGO_ONLY_SOURCE, episodes=3)
    return out


def test_log_planner_scores_zero_and_cv_does_not(log):
    ds = LogDataset(log, split="all")
    expert = evaluate_open_loop(ds, PLANNERS["expert"], "expert", batch_size=4)
    cv = evaluate_open_loop(ds, PLANNERS["constant-velocity"], "constant-velocity", batch_size=4)
    assert expert["samples"] == len(ds) > 0
    assert expert["l2_uniad"]["3s"]["mean"] == 0.0 and expert["l2_vad"]["avg"] == 0.0
    assert cv["l2_uniad"]["3s"]["mean"] > cv["l2_uniad"]["1s"]["mean"] > 0.0  # the synthetic users turn
    assert np.isnan(expert["pdms"]["mean"]) and "syn" in expert["pdms_unavailable"]
    table = format_table([cv, expert], "header")
    assert "UniAD" in table and "VAD" in table and "PDMS unavailable" in table


def test_planner_interface_and_seeds(log):
    ds = LogDataset(log, split="all")
    calls = []

    def noisy(batch, extras, generator):
        calls.append(len(extras))
        assert set(batch) >= {"camera", "nav", "disp"} and "speed_mps" in extras[0]
        return batch["disp"] + 0.1 * torch.randn(batch["disp"].shape, generator=generator)

    row = evaluate_open_loop(ds, noisy, "noisy", batch_size=3, seeds=(0, 1, 2))
    assert sum(calls) == 3 * len(ds) and max(calls) == 3
    spread = row["over_seeds"]["l2_uniad_3s"]
    assert spread["mean"] > 0 and spread["std"] > 0
    again = score_rows(ds, noisy, batch_size=3, seed=1)
    assert np.array_equal(again["l2"]["uniad"], score_rows(ds, noisy, batch_size=3, seed=1)["l2"]["uniad"])


def test_a_wrong_plan_shape_is_named(log):
    ds = LogDataset(log, split="all")
    with pytest.raises(ValueError, match=r"expected \(\d+, 6, 2\)"):
        score_rows(ds, lambda b, e, g: torch.zeros(len(e), 5, 2))


@pytest.mark.parametrize("argv, flag", [
    (["--ego", "bogus"], "--ego"),
    (["--ego", "idm-v2x"], "--ego"),
    (["--ego", "checkpoint"], "--checkpoint"),
])
def test_bad_open_loop_flags(log, argv, flag, capsys):
    from coopdrive.cli import main

    try:
        code = main(["eval", "--log", str(log), "--split", "all", *argv])
    except SystemExit as e:  # a value the flag's type rejects stops argparse
        code = e.code
    assert code == 2
    assert f"error: {flag}:" in capsys.readouterr().err


def test_a_checkpoint_scores_with_and_without_its_v2x_objects(tmp_path, capsys):
    # a V2X log and a tiny planner with odometry: both rows run through the CLI, with the
    # planner's own inputs (its ego status; the V2X objects only in the first row)
    import json

    import omniv2x
    from data_fixtures import V2X_SOURCE

    from coopdrive.cli import main

    log_dir = tmp_path / "v2x"
    make_log(log_dir, V2X_SOURCE, episodes=2)
    model = omniv2x.build_planner("small", d_model=32, n_blocks=1, n_heads=2, backbone_channels=(4,),
                                  feature_dim=8, ego_status=True)
    model.fit_normalizer(torch.randn(64, 6, 2, generator=torch.Generator().manual_seed(0)))
    omniv2x.save_planner(model, tmp_path / "planner")
    code = main(["eval", "--log", str(log_dir), "--split", "all", "--ego", "checkpoint,checkpoint-no-v2x",
                 "--checkpoint", str(tmp_path / "planner"), "--json"])
    assert code == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["rows"]
    assert [r["dataset"]["v2x"] for r in rows] == [True, False]
    assert all(np.isfinite(r["l2_uniad"]["avg"]) for r in rows)


def test_a_log_from_an_older_version_keeps_its_road():
    # logs collected before the batched tracker record tracker.kalman_backend = "numpy",
    # which today's config refuses; the PDMS scene reads only the road sections
    import dataclasses
    from types import SimpleNamespace

    from coopdrive.config import ConfigError, from_dict, jsonable
    from coopdrive.eval_open_loop import Roads
    from coopdrive.scenario import ScenarioConfig, load_scenario

    resolved = jsonable(dataclasses.asdict(load_scenario("intersection-occluded")))
    resolved["tracker"]["kalman_backend"] = "numpy"
    with pytest.raises(ConfigError, match="kalman_backend='numpy'"):
        from_dict(ScenarioConfig, resolved)
    manifest = SimpleNamespace(configs={"intersection-occluded": {"scenario": resolved}})
    roads = Roads(SimpleNamespace(roots=["old-log"], manifests=[manifest]))
    cfg, layout = roads._layout("old-log", "intersection-occluded")
    assert cfg.world == load_scenario("intersection-occluded").world and len(cfg.occluders) == 1
    assert not roads.missing
