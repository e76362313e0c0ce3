"""``coopdrive rl`` end to end on the shipped planner, in a subprocess: a tiny run writes
its planner, policy, metrics and summary; a run killed after a checkpoint resumes the same
run (counters, rows, weights); a folder holding another run's state is refused."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

TINY = ["--set", "env.num_envs=2", "--set", "env.workers=1", "--set", "env.rollout_steps=4",
        "--set", "ppo.minibatch=4", "--set", "ppo.epochs=1", "--set", "ppo.checkpoint_every=1", "--no-progress"]
ROOT = Path(__file__).resolve().parents[2]


def _rl(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "coopdrive.cli", "rl", *args], env=env, capture_output=True,
                          text=True, timeout=600)


def _rows(out: Path) -> list[dict]:
    with open(out / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_a_tiny_rl_run_writes_a_planner_that_rl_moved(tmp_path):
    from safetensors.torch import load_file

    from coopdrive.policies import make_agent
    from coopdrive.policies.omniv2x_ego import SHIPPED_CHECKPOINT

    done = _rl("--steps", "16", "--out", str(tmp_path), *TINY, "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert (summary["command"], summary["iterations"], summary["frames"]) == ("rl", 2, 16)
    rows = _rows(tmp_path)
    assert [int(r["step"]) for r in rows] == [1, 2] and [int(r["frames"]) for r in rows] == [8, 16]
    assert all(torch.isfinite(torch.tensor(float(r["loss_objective"]))) for r in rows)
    assert all(0.10 <= float(r["sigma"]) <= 0.24 for r in rows)  # the learned noise stays in its bounds
    tuned = load_file(tmp_path / "planner" / "model.safetensors")
    shipped = load_file(SHIPPED_CHECKPOINT / "model.safetensors")
    assert tuned.keys() == shipped.keys()
    assert any(not torch.equal(tuned[k], shipped[k]) for k in shipped)  # PPO moved the planner
    policy = load_file(tmp_path / "policy.safetensors")
    assert any(k.startswith("noise_head.") for k in policy) and any(k.startswith("critic.") for k in policy)
    assert json.loads((tmp_path / "rl.json").read_text())["frames"] == 16
    ego = make_agent(summary["ego_preset"], role="ego")  # drives as trained: 4 steps from x_0 ~ N(0, I)
    assert (ego.params.steps, ego.params.noise_scale) == (4, 1.0)
    assert Path(ego.params.checkpoint) == (tmp_path / "planner").resolve()
    assert (tmp_path / "curves.png").stat().st_size > 0
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(tmp_path / "tb"))
    events.Reload()
    assert [e.step for e in events.Scalars("reward")] == [8, 16]  # one point per iteration, at its frames


def test_a_tiny_dsrl_run_leaves_the_planner_and_trains_its_noise(tmp_path):
    from safetensors.torch import load_file

    from coopdrive.policies import make_agent
    from coopdrive.policies.omniv2x_ego import SHIPPED_CHECKPOINT

    done = _rl("--preset", "dsrl", "--steps", "16", "--out", str(tmp_path), *TINY)
    assert done.returncode == 0, done.stderr
    kept = load_file(tmp_path / "planner" / "model.safetensors")
    shipped = load_file(SHIPPED_CHECKPOINT / "model.safetensors")
    assert all(torch.equal(kept[k], shipped[k]) for k in shipped)  # DSRL never touches the planner
    policy = load_file(tmp_path / "policy.safetensors")
    assert any(k.startswith("noise_policy.") and float(v.abs().sum()) > 0 for k, v in policy.items())
    ego = make_agent(str(tmp_path / "ego.toml"), role="ego")  # the preset the run wrote
    assert ego.noise_policy is not None and ego.params.steps == 4


def test_a_tiny_rsu_run_writes_an_rsu_preset_the_gym_runs(tmp_path):
    from coopdrive.environment.parallel import CoopDriveEnv
    from coopdrive.policies import make_agent

    done = _rl("--preset", "ppo-rsu", "--steps", "16", "--out", str(tmp_path), *TINY, "--set", "imitate.episodes=1",
               "--set", "imitate.steps=30", "--json")
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout.strip().splitlines()[-1])
    assert summary["frames"] == 16 and "planner" not in summary
    imitation = summary["imitation"]  # the warm start fitted the scorer to the risk policy's priorities
    assert imitation["frames"] > 10 and imitation["last_mse"] < imitation["first_mse"]
    rows = _rows(tmp_path)
    assert len(rows) == 2 and all(float(r["bytes_per_s"]) >= 0 for r in rows)
    policy = make_agent(summary["rsu_preset"], role="rsu")
    env = CoopDriveEnv("intersection-occluded")
    obs, _ = env.reset(seed=0)
    prio = policy(obs["rsu_0"])
    assert prio.shape == env.action_space("rsu_0").shape and env.action_space("rsu_0").contains(prio)


def test_a_killed_run_resumes_the_same_run(tmp_path):
    from safetensors.torch import load

    args = ["--steps", "40", "--out", str(tmp_path), *TINY]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "coopdrive.cli", "rl", *args], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (tmp_path / "state" / "trainer.pt").is_file() and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    saved = torch.load(tmp_path / "state" / "trainer.pt", weights_only=True)
    k = int(saved["iteration"])
    assert 1 <= k < 5, "killed after the first checkpoint and before the end"
    resumed = _rl(*args)
    assert resumed.returncode == 0, resumed.stderr
    # every seed begun is below 100000 + frames + worlds: the resumed worlds start there
    assert (f"resuming {tmp_path} at iteration {k} ({8 * k} frames); new episodes from seed {100000 + 8 * k + 2}"
            in resumed.stdout)
    rows = _rows(tmp_path)
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4, 5]  # the rows before the checkpoint kept, none twice
    final = torch.load(tmp_path / "state" / "trainer.pt", weights_only=True)
    assert (int(final["iteration"]), int(final["frames"])) == (5, 40)
    before, after = load(saved["weights"]), load(final["weights"])
    assert any(not torch.equal(before[n], after[n]) for n in before)  # it trained on from the checkpoint


def test_a_folder_with_another_runs_state_is_refused(tmp_path):
    first = _rl("--steps", "8", "--out", str(tmp_path), *TINY)
    assert first.returncode == 0, first.stderr
    other = _rl("--steps", "8", "--out", str(tmp_path), *TINY, "--set", "ppo.clip_epsilon=0.3")
    assert other.returncode == 2
    assert "holds a run with other settings" in other.stderr
    assert len(_rows(tmp_path)) == 1  # nothing of the first run was lost


def test_restart_starts_over_in_a_folder_holding_a_run(tmp_path):
    first = _rl("--steps", "16", "--out", str(tmp_path), *TINY)
    assert first.returncode == 0, first.stderr
    again = _rl("--steps", "8", "--out", str(tmp_path), *TINY, "--set", "ppo.clip_epsilon=0.3", "--restart")
    assert again.returncode == 0, again.stderr
    assert "resuming" not in again.stdout
    assert [int(r["step"]) for r in _rows(tmp_path)] == [1]  # the old rows are gone, not appended to
    saved = torch.load(tmp_path / "state" / "trainer.pt", weights_only=True)
    assert int(saved["iteration"]) == 1 and '"clip_epsilon": 0.3' in saved["settings"]


@pytest.mark.parametrize("args, message", [
    (["--preset", "pretrain"], "not an RL preset"),
    (["--set", "ppo.gamma=2"], "gamma=2.0 is not allowed"),
    (["--set", "method=sac"], "method"),
    (["--init", "nowhere"], "--init nowhere: no planner there"),
    (["--preset", "ppo-rsu", "--rsu", "risk"], "--rsu: preset 'ppo-rsu' trains the RSU"),
    (["--preset", "ppo-rsu", "--set", "env.workers=3"], "env.workers=3: the RSU's worlds run"),
])
def test_bad_settings_are_named(tmp_path, capsys, args, message):
    from coopdrive.cli import main

    assert main(["rl", "--steps", "8", "--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "state").exists()
