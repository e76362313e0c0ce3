"""``coopdrive collect`` and ``coopdrive logs``: exit codes, one-line errors, --json last lines,
and the episode-source registry the CLI resolves through."""

from __future__ import annotations

import argparse
import json

import pytest

from coopdrive.data import sources
from coopdrive.data.cli import add_commands
from coopdrive.data.shards import shard_path
from coopdrive.data.sources import ResolvedSource, SourceNotFound, episode_seed, get_source, register_source
from coopdrive.data.synthetic import SyntheticSource
from data_fixtures import run_cli


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="coopdrive")
    add_commands(parser.add_subparsers(dest="command"))
    return parser




@pytest.fixture
def registered():
    source = SyntheticSource(steps=8, egos=1)

    @register_source("test-synthetic")
    def factory(scenario, ego, rsu):
        if scenario != "synthetic-town":
            return None
        config = {"scenario": scenario, "ego": ego, "rsu": rsu, **source.config()}
        return ResolvedSource(source, config, "tests.synthetic", source.replay_context().to_dict())

    yield factory
    sources.unregister_source("test-synthetic")


def test_collect_then_info(tmp_path, capsys, registered):
    out = tmp_path / "log"
    argv = ["collect", "--scenario", "synthetic-town", "--rsu", "nearest-k", "--episodes", "3",
            "--workers", "1", "--out", str(out), "--seed", "7", "--no-progress", "--json"]
    code, stdout, _ = run_cli(argv, capsys)
    assert code == 0
    result = json.loads(stdout.strip().splitlines()[-1])
    assert result["episodes_run"] == 3 and result["rows_written"] == 24 and result["samples_per_s"] > 0
    code, stdout, _ = run_cli(argv, capsys)
    assert code == 0 and json.loads(stdout.strip().splitlines()[-1])["episodes_skipped"] == 3

    code, stdout, _ = run_cli(["logs", "info", str(out), "--json"], capsys)
    assert code == 0
    info = json.loads(stdout.strip().splitlines()[-1])
    assert info["totals"]["episodes"] == 3 and info["rows"] == [{"scenario": "synthetic-town", "shards": 1, "episodes": 3, "rows": 24,
                                                                   "bytes": info["rows"][0]["bytes"]}]
    assert info["request"]["rsu"] == "rsu-nearest-k"  # the short name is recorded by its one name
    assert info["request"]["base_seed"] == 7
    assert info["source"] == "tests.synthetic" and info["bytes_per_sample"] > 0
    assert info["sample_row"]["columns"]["camera"] == "73728 bytes"
    assert "per scenario" in stdout and "sample row" in stdout
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["shards"][0]["seeds"][0] == episode_seed(7, 0)


def test_unregistered_combination_is_a_one_line_error(tmp_path, capsys):
    code, _, err = run_cli(["collect", "--scenario", "intersection", "--episodes", "2", "--out",
                         str(tmp_path / "x")], capsys)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1
    assert lines[0].startswith("error: --scenario: no episode source is registered for scenario='intersection', "
                               "ego='expert', rsu='rsu-none'")
    assert not (tmp_path / "x").exists()


def test_resume_mismatch_is_a_one_line_error(tmp_path, capsys, registered):
    out = tmp_path / "log"
    base = ["collect", "--scenario", "synthetic-town", "--episodes", "1", "--out", str(out), "--no-progress"]
    assert run_cli(base, capsys)[0] == 0
    code, _, err = run_cli(base[:-1] + ["--seed", "3", "--no-progress"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--overwrite" in err
    assert run_cli(base + ["--seed", "3", "--overwrite"], capsys)[0] == 0


def test_bad_arguments_exit_2(capsys):
    for argv in (["collect", "--scenario", "s", "--episodes", "0", "--out", "o"],
                 ["collect", "--scenario", "s", "--episodes", "1", "--out", "o", "--resume", "--overwrite"]):
        with pytest.raises(SystemExit) as e:
            _parser().parse_args(argv)
        assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        _parser().parse_args(["logs"])
    assert e.value.code == 2


def test_help_texts(capsys):
    for argv in (["collect", "--help"], ["logs", "info", "--help"], ["logs", "verify", "--help"]):
        with pytest.raises(SystemExit):
            _parser().parse_args(argv)
        assert "--json" in capsys.readouterr().out


def test_registry_order_and_errors():
    @register_source("test-first")
    def first(scenario, ego, rsu):
        return ResolvedSource(SyntheticSource(), {"who": "first"}) if scenario == "a" else None

    try:
        assert get_source("a", "expert", "none").config == {"who": "first"}
        with pytest.raises(SourceNotFound, match="scenario='b'.*test-first"):
            get_source("b", "expert", "none")
        with pytest.raises(ValueError, match="already registered"):
            register_source("test-first")(first)
    finally:
        sources.unregister_source("test-first")


def test_episode_seeds_are_stable_and_distinct():
    assert episode_seed(0, 0) == episode_seed(0, 0)
    seeds = {episode_seed(s, e) for s in range(3) for e in range(100)}
    assert len(seeds) == 300 and all(0 <= s < 2**63 for s in seeds)


def test_dataset_flags_build_a_dataset(v2x_log):
    from coopdrive.data.cli import add_dataset_arguments, dataset_kwargs
    from coopdrive.data.dataset import LogDataset

    parser = argparse.ArgumentParser()
    add_dataset_arguments(parser)
    args = parser.parse_args(["--fraction", "0.5", "--budget", "700", "--localisation-noise", "0.5", "0.05",
                              "--skip-corrupt"])
    kwargs = dataset_kwargs(args)
    assert kwargs["localisation_noise"] == (0.5, 0.05) and kwargs["budget_bytes_per_s"] == 700.0
    ds = LogDataset(v2x_log, split="all", **kwargs)
    assert ds.describe()["replay"] and len(ds.episodes) == 6


def test_collect_verify_recollects_a_flipped_shard(tmp_path, capsys, registered):
    out = tmp_path / "log"
    argv = ["collect", "--scenario", "synthetic-town", "--episodes", "2", "--out", str(out), "--no-progress"]
    assert run_cli(argv, capsys)[0] == 0
    shard = shard_path(out, json.loads((out / "manifest.json").read_text())["shards"][0]["file"])
    good = shard.read_bytes()
    flipped = bytearray(good)
    flipped[len(flipped) // 2] ^= 0xFF  # same size: only the sha256 tells
    shard.write_bytes(bytes(flipped))
    code, stdout, _ = run_cli(argv, capsys)
    assert code == 0 and "collected again" not in stdout and shard.read_bytes() != good  # size check alone passes
    code, stdout, _ = run_cli([*argv, "--verify", "--json"], capsys)
    result = json.loads(stdout.strip().splitlines()[-1])
    assert code == 0 and f"collected again: {shard.name} (" in stdout
    assert result["episodes_run"] == 2 and [r["file"] for r in result["shards_redone"]] == [shard.name]
    assert shard.read_bytes() == good  # the same seeds give the same shard, byte for byte
