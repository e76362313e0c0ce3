"""The layering is enforced: import-linter's contracts in pyproject.toml hold for the code,
list the layers in the documented order, and catch an import that runs back up."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

from importlinter.configuration import configure
from importlinter.contracts.forbidden import ForbiddenContract
from importlinter.contracts.layers import LayersContract

configure()  # import-linter's own settings (its timer), as lint-imports sets them

ROOT = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]

# Lowest first, as in pyproject.toml.
LAYERS_LOWEST_FIRST = [
    {"coopdrive.geometry", "coopdrive.config", "coopdrive.cli_args", "coopdrive.layout", "coopdrive.version",
     "coopdrive.conventions", "coopdrive.planner_inputs", "coopdrive.stats"},
    {"coopdrive.sim"},
    {"coopdrive.sensors"},
    {"coopdrive.tracking"},
    {"coopdrive.v2x", "coopdrive.metrics"},
    {"coopdrive.scenario"},
    {"coopdrive.environment"},
    {"coopdrive.policies"},
    {"coopdrive.data"},
    {"coopdrive.cli", "coopdrive.demo", "coopdrive.demo_gif", "coopdrive.eval", "coopdrive.eval_cli",
     "coopdrive.eval_delivery", "coopdrive.eval_open_loop", "coopdrive.expert_world", "coopdrive.recipes",
     "coopdrive.rl", "coopdrive.sweep", "coopdrive.training", "coopdrive.train_cli"},
]


def _contracts(kind: str) -> list[dict]:
    return [c for c in CONFIG["contracts"] if c["type"] == kind]


def _layers_contract() -> LayersContract:
    (raw,) = _contracts("layers")
    options = {k: v for k, v in raw.items() if k not in ("name", "type")}
    return LayersContract(raw["name"], {"root_packages": CONFIG["root_packages"]}, options)


def _forbidden_contract(source: str) -> ForbiddenContract:
    (raw,) = [c for c in _contracts("forbidden") if c["source_modules"] == [source]]
    options = {k: (str(v).lower() if isinstance(v, bool) else v) for k, v in raw.items() if k not in ("name", "type")}
    return ForbiddenContract(raw["name"], {"root_packages": CONFIG["root_packages"]}, options)


@pytest.fixture(scope="module")
def graph() -> grimp.ImportGraph:
    """The import graph of this checkout's code (inside-function imports included)."""
    sys.path.insert(0, str(ROOT))
    try:
        return grimp.build_graph(*CONFIG["root_packages"], cache_dir=None)
    finally:
        sys.path.remove(str(ROOT))


@contextlib.contextmanager
def _extra_import(graph: grimp.ImportGraph, importer: str, imported: str):
    """The graph with one more import, for the duration of the block."""
    graph.add_import(importer=importer, imported=imported, line_number=1, line_contents=f"import {imported}")
    try:
        yield
    finally:
        graph.remove_import(importer=importer, imported=imported)


def test_lint_imports_keeps_every_contract():
    exe = Path(sys.executable).with_name("lint-imports")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([str(exe), "--no-cache"], check=False, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"{len(CONFIG['contracts'])} kept, 0 broken" in done.stdout


def test_the_layers_are_listed_in_the_documented_order():
    (raw,) = _contracts("layers")
    listed = [{m.strip() for m in layer.replace("|", ":").split(":")} for layer in raw["layers"]]
    assert listed[::-1] == LAYERS_LOWEST_FIRST


@pytest.mark.parametrize("importer, imported", [
    ("coopdrive.environment.roadside", "coopdrive.data.emit"),  # the env reaching into the log package
    ("coopdrive.environment.parallel", "coopdrive.policies.team"),  # policies sit above the env
    ("coopdrive.metrics.rewards", "coopdrive.environment.parallel"),  # the env computes its rewards with metrics
    ("coopdrive.v2x.send_path", "coopdrive.metrics.outcome"),  # one layer, independent of each other
    ("coopdrive.sim.world", "coopdrive.tracking"),
    ("coopdrive.geometry", "coopdrive.sim.truth"),
])
def test_an_import_that_runs_back_up_breaks_the_layers(graph, importer, imported):
    contract = _layers_contract()
    assert contract.check(graph, verbose=False).kept
    with _extra_import(graph, importer, imported):
        assert not contract.check(graph, verbose=False).kept


@pytest.mark.parametrize("source, importer, imported", [
    ("omniv2x", "omniv2x.flow", "coopdrive.geometry"),
    ("coopdrive.sim", "coopdrive.sim.lanemap", "coopdrive.sensors.ground"),
    ("coopdrive.data.**", "coopdrive.data.manifest", "coopdrive"),
])
def test_a_forbidden_import_breaks_its_contract(graph, source, importer, imported):
    contract = _forbidden_contract(source)
    assert contract.check(graph, verbose=False).kept
    with _extra_import(graph, importer, imported):
        assert not contract.check(graph, verbose=False).kept
