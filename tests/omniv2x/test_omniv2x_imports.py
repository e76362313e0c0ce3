"""`omniv2x` is torch only: it never imports the simulator."""

import pathlib
import subprocess
import sys

import omniv2x

PACKAGE = pathlib.Path(omniv2x.__file__).parent


def test_importing_omniv2x_does_not_import_coopdrive():
    code = ("import sys, omniv2x; "
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('coopdrive', 'gymnasium', "
            "'highway_env', 'pettingzoo', 'torchrl')); print(bad); sys.exit(1 if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            cwd=PACKAGE.parent, timeout=120)
    assert result.returncode == 0, result.stdout + result.stderr


def test_no_source_file_mentions_the_simulator_package():
    for path in PACKAGE.rglob("*.py"):
        text = path.read_text()
        assert "import coopdrive" not in text and "from coopdrive" not in text, path
