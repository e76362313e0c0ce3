"""``coopdrive train``: recipes, the smoke run in a subprocess, resume, DAgger labels."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.recipes import load_recipe, recipe_names

# A tiny recipe: 2 short ego-only episodes, a few training steps.
TINY = """
summary = "smoke test"
role = "train"
init = "optional"

[planner]
preset = "small"
v2x = false

[[data]]
scenario = "intersection-ego"
rsu = "none"
episodes = 2
seed = 7

[optim]
steps = 6
batch_size = 8
warmup_steps = 2
log_every = 2
val_every = 3
checkpoint_every = 3
"""


def train_cli(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "coopdrive.cli", "train", *argv], capture_output=True, text=True)


def test_shipped_recipes_load_and_say_what_they_train():
    assert set(recipe_names()) >= {"pretrain", "finetune", "scratch"}
    pre, fine, scratch = (load_recipe(n) for n in ("pretrain", "finetune", "scratch"))
    assert pre.init == "none" and not pre.planner.v2x and all(d.rsu == "none" for d in pre.data)
    assert fine.init == "required" and fine.planner.v2x and fine.data == scratch.data
    assert scratch.init == "none"


def test_a_recipe_override_and_a_bad_key_are_checked():
    assert load_recipe("finetune", ["optim.steps=10", "data.0.episodes=3"]).optim.steps == 10
    with pytest.raises(ConfigError, match="stepz"):
        load_recipe("finetune", ["optim.stepz=10"])
    with pytest.raises(ConfigError, match="not a training recipe"):
        load_recipe("expert")


def test_finetune_without_init_is_one_error_line():
    done = train_cli("--recipe", "finetune", "--out", "/nonexistent/run", "--logs", "/nonexistent/logs",
                     "--steps", "1")
    assert done.returncode == 2
    assert done.stderr.strip().splitlines() == [
        "error: this recipe fine-tunes a checkpoint: give --init RUN (e.g. --init runs/pretrain)"]


def test_smoke_run_collects_trains_resumes_and_fine_tunes(tmp_path: Path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY)
    run, logs = tmp_path / "run", tmp_path / "logs"
    done = train_cli("--recipe", str(recipe), "--out", str(run), "--logs", str(logs), "--no-progress", "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["command"] == "train" and summary["train"]["steps"] == 6
    assert summary["train"]["samples"] > 0
    assert (logs / "intersection-ego__expert__rsu-none__seed7" / "manifest.json").is_file()

    import omniv2x

    model = omniv2x.load_planner(run / "planner")
    assert model.num_parameters() > 0
    csv_steps = [int(line.split(",")[0]) for line in (run / "metrics.csv").read_text().splitlines()[1:]]
    assert csv_steps == sorted(set(csv_steps)) and csv_steps[-1] == 6

    # the same command again: the log is complete and the run is done, nothing is redone
    again = train_cli("--recipe", str(recipe), "--out", str(run), "--logs", str(logs), "--no-progress", "--json")
    assert again.returncode == 0, again.stderr
    assert "collected" not in again.stderr
    reloaded = omniv2x.load_planner(run / "planner")
    for (name, a), (_, b) in zip(model.state_dict().items(), reloaded.state_dict().items()):
        assert np.array_equal(a.numpy(), b.numpy()), name

    # a fine-tune from that run names what it initialised fresh (here: nothing, same modules)
    fine = train_cli("--recipe", str(recipe), "--init", str(run), "--out", str(tmp_path / "fine"), "--logs",
                     str(logs), "--steps", "2", "--no-progress")
    assert fine.returncode == 0, fine.stderr
    assert f"initialised from {run / 'planner'}" in fine.stdout


@pytest.mark.slow
def test_a_dagger_round_labels_the_planners_rollouts_with_the_experts_plan(tmp_path: Path):
    recipe = tmp_path / "tiny.toml"
    recipe.write_text(TINY + '\n[dagger]\nscenario = "intersection-ego"\nrsu = "none"\nepisodes = 1\nseed = 2\n'
                      'steps = 2\neval_episodes = 1\n')
    run = tmp_path / "run"
    done = train_cli("--recipe", str(recipe), "--out", str(run), "--logs", str(tmp_path / "logs"),
                     "--dagger-rounds", "1", "--no-progress", "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert [r["round"] for r in summary["rows"]] == [0, 1] and all(r["episodes"] == 1 for r in summary["rows"])
    manifest = json.loads((run / "dagger" / "round-1" / "manifest.json").read_text())
    assert manifest["request"]["labels"] == "expert-plan" and manifest["request"]["dagger_round"] == 1
    assert manifest["request"]["ego"] == "omniv2x"
    assert (run / "dagger.json").is_file() and (run / "planner" / "config.json").is_file()
