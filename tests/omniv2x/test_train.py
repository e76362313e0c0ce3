"""omniv2x.train: the loop learns, its schedule and EMA are the documented ones, and a
killed run resumes bit for bit from its atomically written state."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

import omniv2x
from omniv2x.train import (EMA, STATE_OLD, STATE_TMP, TrainConfig, TrainingError, lr_at, recover_state,
                           stack_samples, train, write_state)
from omniv2x_fixtures import make_batch, tiny_config

REPO = Path(__file__).resolve().parents[2]


def tiny_data(rows: int = 40, seed: int = 1) -> dict:
    """Feature-camera rows (no backbone pass: fast) with V2X tokens."""
    return make_batch(tiny_config(), B=rows, seed=seed, camera="features", n_objects=4)


def fitted_model(data: dict, seed: int = 0, **overrides) -> omniv2x.PlannerBase:
    torch.manual_seed(seed)  # the planner's own initialisation draws from the global generator
    model = omniv2x.build_planner(tiny_config(**overrides))
    model.fit_normalizer(data["disp"])
    return model


def quick_cfg(**overrides) -> TrainConfig:
    base = {"steps": 12, "batch_size": 16, "lr": 3e-3, "warmup_steps": 3, "log_every": 1, "val_every": 3,
            "checkpoint_every": 4, "device": "cpu"}
    return TrainConfig(**(base | overrides))


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def weights(folder: Path, name: str) -> dict[str, torch.Tensor]:
    return load_file(str(folder / name))


def assert_same_weights(a: dict, b: dict) -> None:
    assert sorted(a) == sorted(b)
    differing = [k for k in a if not torch.equal(a[k], b[k])]
    assert not differing, differing[:5]


def validation_of(data: dict):
    batch = {k: v[:8] for k, v in data.items()}

    def validate(model):
        return {"loss": float(model.loss(batch, generator=torch.Generator().manual_seed(0))["loss"])}
    return validate


# --- the loop learns -------------------------------------------------------------------


def test_loss_goes_down_on_a_tiny_fixed_dataset(tmp_path):
    g = torch.Generator().manual_seed(3)
    n = 64
    nav = torch.randint(0, 3, (n,), generator=g)
    turn = (nav.float() - 1.0)[:, None]  # -1 left, 0 straight, 1 right
    disp = torch.stack([torch.full((n, 6), 4.0), 0.8 * turn.expand(n, 6)], dim=-1)
    data = {"nav": nav, "disp": disp + 0.02 * torch.randn(n, 6, 2, generator=g)}
    model = fitted_model(data)
    result = train(model, data, quick_cfg(steps=60, lr=5e-3, warmup_steps=5, log_every=10, checkpoint_every=60),
                   tmp_path, progress=False)
    losses = [float(r["loss"]) for r in read_csv(result.metrics_csv)]
    assert len(losses) == 6
    assert losses[-1] < 0.5 * losses[0], losses
    assert result.steps == 60 and result.metrics["loss"] == pytest.approx(losses[-1])


# --- schedule, EMA ---------------------------------------------------------------------


def test_lr_schedule_warms_up_linearly_then_follows_the_cosine():
    cfg = TrainConfig(steps=110, lr=1e-3, warmup_steps=10, min_lr_ratio=0.1)
    assert lr_at(0, cfg) == pytest.approx(1e-4)
    assert lr_at(4, cfg) == pytest.approx(5e-4)
    assert lr_at(9, cfg) == pytest.approx(1e-3)
    assert lr_at(10, cfg) == pytest.approx(1e-3)  # the cosine's start
    assert lr_at(60, cfg) == pytest.approx(1e-4 + 0.9e-3 * 0.5)  # half way: cos = 0
    assert lr_at(85, cfg) == pytest.approx(1e-4 + 0.9e-3 * 0.5 * (1 + math.cos(math.pi * 0.75)))
    assert lr_at(110, cfg) == pytest.approx(1e-4)


def test_the_optimiser_steps_with_the_scheduled_lr(tmp_path):
    data = tiny_data()
    cfg = quick_cfg(steps=8, warmup_steps=4, checkpoint_every=8)
    rows = read_csv(train(fitted_model(data), data, cfg, tmp_path, progress=False).metrics_csv)
    assert [int(r["step"]) for r in rows] == list(range(1, 9))
    for r in rows:  # the row of step s reports the lr its optimiser step used, step s - 1 (0-based)
        assert float(r["lr"]) == pytest.approx(lr_at(int(r["step"]) - 1, cfg))


def test_ema_equals_its_analytic_value_after_k_updates():
    live = torch.nn.Linear(1, 1, bias=False)
    live.register_buffer("stat", torch.zeros(1))
    with torch.no_grad():
        live.weight.fill_(0.0)
    ema = EMA(live, decay=0.5)
    with torch.no_grad():
        live.weight.fill_(1.0)  # a step to 1 that then stays: ema_k = 1 - prod(d_0 .. d_{k-1})
        live.stat.fill_(7.0)
    keep = 1.0
    for k in range(12):
        ema.update(live)
        keep *= min(0.5, (1 + k) / (10 + k))
    assert ema.model.weight.item() == pytest.approx(1.0 - keep, rel=1e-6)
    assert keep == pytest.approx(0.1 * 2 / 11 * 3 / 12 * 4 / 13 * 5 / 14 * 6 / 15 * 7 / 16 * 8 / 17 * 0.5 ** 4)
    assert ema.model.stat.item() == 7.0  # buffers are copied, not averaged
    assert live.weight.item() == 1.0 and not ema.model.weight.requires_grad


# --- input checks ----------------------------------------------------------------------


def test_an_unfitted_normaliser_is_refused(tmp_path):
    data = tiny_data()
    model = omniv2x.build_planner(tiny_config())
    assert not model.normalizer_fitted
    with pytest.raises(ValueError, match=r"fit the target normaliser on the training split first "
                                         r"\(model.fit_normalizer\(disp\)\)"):
        train(model, data, quick_cfg(), tmp_path, progress=False)
    model.fit_normalizer(data["disp"])
    assert model.normalizer_fitted


@pytest.mark.parametrize("overrides, match", [
    ({"steps": 0}, r"steps=0, expected an int >= 1"),
    ({"batch_size": 2.0}, r"batch_size=2.0, expected an int >= 1"),
    ({"ema_decay": 1.0}, r"ema_decay=1.0, expected a number in \[0, 1\)"),
    ({"min_lr_ratio": 1.5}, r"min_lr_ratio=1.5"),
    ({"grad_clip": 0.0}, r"grad_clip=0.0"),
    ({"device": "gpu"}, r"device='gpu'"),
])
def test_bad_train_configs_name_the_field(overrides, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig(**({"steps": 10} | overrides))


def test_too_few_rows_for_one_batch_is_refused(tmp_path):
    data = tiny_data(rows=8)
    with pytest.raises(ValueError, match=r"8 rows cannot fill one batch of batch_size=16"):
        train(fitted_model(data), data, quick_cfg(), tmp_path, progress=False)


def test_stack_samples_stacks_items_and_names_a_mismatch():
    items = [{"nav": torch.tensor(i), "disp": torch.full((6, 2), float(i))} for i in range(3)]
    stacked = stack_samples(items)
    assert stacked["nav"].tolist() == [0, 1, 2] and stacked["disp"].shape == (3, 6, 2)
    assert stacked["disp"][2, 5, 1].item() == 2.0
    with pytest.raises(ValueError, match=r"item 1 has keys \['nav'\].*missing \['disp'\]"):
        stack_samples([items[0], {"nav": torch.tensor(1)}])
    with pytest.raises(ValueError, match=r"item 1 key 'disp' is \(5, 2\)"):
        stack_samples([items[0], {"nav": torch.tensor(1), "disp": torch.zeros(5, 2)}])


def test_a_non_finite_loss_stops_naming_the_step_and_keeps_the_last_checkpoint(tmp_path):
    data = tiny_data()
    model = fitted_model(data)
    real_loss, calls = model.loss, []

    def loss(batch, generator=None):
        calls.append(1)
        out = real_loss(batch, generator=generator)
        if len(calls) == 6:
            out["loss"] = out["loss"] * float("nan")
        return out

    model.loss = loss
    with pytest.raises(TrainingError, match=r"step 6: non-finite loss"):
        train(model, data, quick_cfg(), tmp_path, progress=False)
    trainer = torch.load(tmp_path / "state" / "trainer.pt", weights_only=True)
    assert trainer["step"] == 4  # the checkpoint before the bad step, intact
    assert omniv2x.load_planner(tmp_path / "planner").normalizer_fitted


# --- resume ----------------------------------------------------------------------------


def test_stopping_and_resuming_gives_the_weights_of_one_uninterrupted_run(tmp_path):
    data = tiny_data()
    cfg = quick_cfg(steps=10, checkpoint_every=10)  # 40 rows, batches of 16: the epochs wrap and drop their tails
    whole = train(fitted_model(data, dropout=0.1), data, cfg, tmp_path / "whole", progress=False)
    first = train(fitted_model(data, dropout=0.1), data, cfg, tmp_path / "split", progress=False, until=5)
    assert first.steps == 5
    # a fresh planner of another initialisation: the state's weights replace it
    second = train(fitted_model(data, seed=9, dropout=0.1), data, cfg, tmp_path / "split", progress=False)
    assert second.resumed_from == 5 and second.steps == 10
    for name in ("model.safetensors", "ema.safetensors"):
        assert_same_weights(weights(whole.state, name), weights(second.state, name))
    assert_same_weights(weights(whole.planner, "model.safetensors"),
                        weights(second.planner, "model.safetensors"))
    trained = weights(whole.state, "model.safetensors")
    initial = fitted_model(data, dropout=0.1).state_dict()
    assert any(not torch.equal(trained[k], initial[k]) for k in trained)  # it did train

def test_a_crash_after_a_checkpoint_resumes_without_duplicated_csv_rows(tmp_path):
    data = tiny_data()
    cfg = quick_cfg()
    validate = validation_of(data)
    whole = train(fitted_model(data), data, cfg, tmp_path / "whole", validate=validate, progress=False)
    calls = []

    def crashing(model):  # validation runs at steps 3, 6, ..; the 2nd call dies after checkpoint 4
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return validate(model)

    with pytest.raises(KeyboardInterrupt):
        train(fitted_model(data), data, cfg, tmp_path / "split", validate=crashing, progress=False)
    assert [int(r["step"]) for r in read_csv(tmp_path / "split" / "metrics.csv")] == [1, 2, 3, 4, 5]
    resumed = train(fitted_model(data), data, cfg, tmp_path / "split", validate=validate, progress=False)
    assert resumed.resumed_from == 4
    rows, ref = read_csv(resumed.metrics_csv), read_csv(whole.metrics_csv)
    assert [int(r["step"]) for r in rows] == list(range(1, 13))
    columns = ("step", "loss", "flow", "lr", "grad_norm", "val_loss")
    for got, want in zip(rows, ref, strict=True):
        assert {k: got[k] for k in columns} == {k: want[k] for k in columns}
    assert_same_weights(weights(whole.state, "ema.safetensors"), weights(resumed.state, "ema.safetensors"))


def test_a_state_of_another_config_or_data_is_refused_naming_the_difference(tmp_path):
    data = tiny_data()
    train(fitted_model(data), data, quick_cfg(), tmp_path, progress=False, until=2)
    with pytest.raises(TrainingError, match=r"train_config.lr: state 0.003, now 0.001"):
        train(fitted_model(data), data, quick_cfg(lr=1e-3), tmp_path, progress=False)
    fewer = {k: v[:32] for k, v in data.items()}
    with pytest.raises(TrainingError, match=r"data.rows: state 40, now 32"):
        train(fitted_model(fewer), fewer, quick_cfg(), tmp_path, progress=False)
    # cadence may change on resume; resume=False starts over
    assert train(fitted_model(data), data, quick_cfg(log_every=2), tmp_path, progress=False).resumed_from == 2
    assert train(fitted_model(data), data, quick_cfg(), tmp_path, progress=False, resume=False).resumed_from == 0


def test_the_state_swap_recovers_from_a_kill_between_its_renames(tmp_path):
    write_state(tmp_path, {"a.bin": b"first"})
    write_state(tmp_path, {"a.bin": b"second"})
    assert (tmp_path / "state" / "a.bin").read_bytes() == b"second"
    assert not (tmp_path / STATE_OLD).exists() and not (tmp_path / STATE_TMP).exists()
    os.replace(tmp_path / "state", tmp_path / STATE_OLD)  # killed after the first rename
    (tmp_path / STATE_TMP).mkdir()  # ... with a half-written successor
    (tmp_path / STATE_TMP / "a.bin").write_bytes(b"thi")
    assert recover_state(tmp_path) == tmp_path / "state"
    assert (tmp_path / "state" / "a.bin").read_bytes() == b"second"
    assert not (tmp_path / STATE_OLD).exists() and not (tmp_path / STATE_TMP).exists()


def test_train_json_and_the_output_folder(tmp_path):
    import json

    data = tiny_data()
    result = train(fitted_model(data), data, quick_cfg(steps=4), tmp_path, progress=False)
    summary = json.loads(result.train_json.read_text())
    assert summary["data"]["rows"] == 40 and summary["device"] == "cpu" and summary["finished"]
    assert summary["data"]["keys"]["camera_features"][0] == "float32"
    assert summary["config"]["steps"] == 4 and summary["metrics"]["loss"] == result.metrics["loss"]
    planner = omniv2x.load_planner(result.planner)
    assert_same_weights(planner.state_dict(), result.ema_model.state_dict())


KILLED_CHILD = """
import os, signal, sys
import torch
sys.path.insert(0, {tests!r})
torch.set_num_threads(1)
from test_train import fitted_model, quick_cfg, tiny_data, validation_of
import omniv2x
data = tiny_data()
validate, calls = validation_of(data), []
def killing(model):  # validation runs at steps 3, 6, ..: the 2nd call is after checkpoint 4
    calls.append(1)
    if len(calls) == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return validate(model)
omniv2x.train(fitted_model(data), data, quick_cfg(), {out!r}, validate=killing, progress=False)
"""


@pytest.mark.slow
def test_a_sigkilled_run_resumes_bit_exactly(tmp_path):
    data = tiny_data()
    validate = validation_of(data)
    whole = train(fitted_model(data), data, quick_cfg(), tmp_path / "whole", validate=validate, progress=False)
    script = KILLED_CHILD.format(tests=str(Path(__file__).parent), out=str(tmp_path / "killed"))
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(script)], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == -9, done.stderr[-2000:]
    assert torch.load(tmp_path / "killed" / "state" / "trainer.pt", weights_only=True)["step"] == 4
    resumed = train(fitted_model(data), data, quick_cfg(), tmp_path / "killed", validate=validate, progress=False)
    assert resumed.resumed_from == 4
    for name in ("model.safetensors", "ema.safetensors"):
        assert_same_weights(weights(whole.state, name), weights(resumed.state, name))
    assert [int(r["step"]) for r in read_csv(resumed.metrics_csv)] == list(range(1, 13))


@pytest.mark.slow
def test_the_training_benchmark_quick_json_report():
    import json

    done = subprocess.run([sys.executable, str(REPO / "benchmarks" / "train.py"), "--quick", "--json", "--threads", "1"],
                          capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["command"] == "benchmarks/train.py" and report["preset"] == "small"
    assert [r["mode"] for r in report["rows"]] == ["cached camera_features", "camera through the backbone"]
    assert report["cached_over_backbone"] == pytest.approx(
        report["rows"][0]["samples_per_s"] / report["rows"][1]["samples_per_s"])
    # the cached features are the backbone's own output: both sides train the same planner
    assert report["rows"][0]["final_loss"] == pytest.approx(report["rows"][1]["final_loss"], rel=1e-4)
