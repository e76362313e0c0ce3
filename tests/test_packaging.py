"""The wheel carries both import packages, the ASN.1 modules and the presets, and an
installed wheel finds its presets without the source tree."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dist")
    subprocess.run(
        [sys.executable, "-m", "build", "--wheel", "--outdir", str(out), str(ROOT)],
        check=True, capture_output=True, text=True,
    )
    (path,) = out.glob("coopdrive-*.whl")
    return path


def test_wheel_contains_packages_presets_and_asn1(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for preset in sorted((ROOT / "envs").glob("*.toml")) + sorted((ROOT / "agents").glob("*.toml")):
        assert f"coopdrive/presets/{preset.parent.name}/{preset.name}" in names
    assert "omniv2x/__init__.py" in names and "coopdrive/cli.py" in names
    assert any(n.startswith("coopdrive/v2x/asn1/") and n.endswith(".asn") for n in names)
    # the shipped planner travels with the package: the omniv2x ego's default checkpoint
    for name in ("config.json", "model.safetensors"):
        assert f"coopdrive/checkpoints/omniv2x-small/{name}" in names
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "coopdrive = coopdrive.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_installed_wheel_finds_its_own_presets(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--target", str(target), str(wheel)],
        check=True,
    )
    code = (
        "from coopdrive.config import presets_dir, preset_names;"
        "print(presets_dir('envs'));print(','.join(preset_names('envs')))"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, env=env, check=True, capture_output=True, text=True
    ).stdout.splitlines()
    assert out[0] == str(target / "coopdrive" / "presets" / "envs")
    assert out[1].split(",") == sorted(p.stem for p in (ROOT / "envs").glob("*.toml"))
