"""Run every tests/blender/bl_test_*.py file inside a real headless Blender.

Each Blender test function becomes one pytest item, so the summary counts them.
"""
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BLENDER = os.environ.get("BLENDER", shutil.which("blender") or "blender")


def _collect():
    items = []
    for path in sorted((HERE / "blender").glob("bl_test_*.py")):
        for name in re.findall(r"^def (test_\w+)\(", path.read_text(), flags=re.M):
            items.append(pytest.param(path, name, id=f"{path.stem}::{name}"))
    return items


@pytest.mark.parametrize("path,name", _collect())
def test_in_blender(path, name):
    if not shutil.which(BLENDER):
        pytest.skip("blender is not installed")
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    proc = subprocess.run(
        [BLENDER, "-b", "--factory-startup", "--python-exit-code", "1", "--python-use-system-env",
         "--python", str(HERE / "blender" / "runner.py"), "--", str(path), name],
        capture_output=True, text=True, env=env, timeout=900)
    out = proc.stdout + proc.stderr
    skip = re.search(rf"BLTEST SKIP {name}: (.*)", out)
    if skip:
        pytest.skip(skip.group(1))
    assert proc.returncode == 0 and f"BLTEST PASS {name}" in out, out[-6000:]
