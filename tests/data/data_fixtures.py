"""Helpers of the log-layer tests: the synthetic sources and a one-call log maker.

The synthetic source (coopdrive.data.synthetic) is tiny, seeded and deterministic:
10 policy steps per episode, one RSU with the real SDSM path, so 4 rows per ego and
episode have a complete 3 s future.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from coopdrive.data.cli import add_commands
from coopdrive.data.collect import collect
from coopdrive.data.sources import plan_specs
from coopdrive.data.synthetic import SyntheticSource

torch.set_num_threads(1)  # the machine's cores are shared; keep the suite light

V2X_SOURCE = SyntheticSource(steps=10, egos=2, with_map=True)
EGO_ONLY_SOURCE = SyntheticSource(steps=10, egos=1, v2x=False)


def make_log(out: Path, source: SyntheticSource, episodes: int, scenario: str = "syn", base_seed: int = 0,
             shard_episodes: int = 2, workers: int = 1, verify: bool = False):
    specs = plan_specs(scenario, source.config(), episodes, base_seed)
    replay = {scenario: source.replay_context().to_dict()} if source.v2x else None
    return collect(out, source, specs, workers, shard_episodes=shard_episodes, replay=replay, progress=False,
                   verify=verify)



def run_cli(argv, capsys) -> tuple[int, str, str]:
    """``coopdrive <argv>`` for the log commands, in process: (exit code, stdout, stderr)."""
    parser = argparse.ArgumentParser(prog="coopdrive")
    add_commands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    code = args.func(args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err
