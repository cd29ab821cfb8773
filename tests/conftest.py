"""Shared pytest fixtures: the package path and the real capture in ../shared/mocap."""
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

# ../shared/mocap beside the project (LOCOSTYLE_MOCAP overrides).
MOCAP_DIR = Path(os.environ.get("LOCOSTYLE_MOCAP", ROOT.parent / "shared" / "mocap" / "bandai-namco-2"))


def mocap_files(pattern: str = "*.bvh") -> list:
    """Real BVH files of ../shared/mocap matching pattern (empty when absent)."""
    return sorted(MOCAP_DIR.glob(pattern)) if MOCAP_DIR.is_dir() else []


@pytest.fixture
def mocap_dir() -> Path:
    """The folder of real capture; skips the test where it is absent."""
    if not MOCAP_DIR.is_dir():
        pytest.skip(f"real capture not found at {MOCAP_DIR} (../shared/mocap is absent)")
    return MOCAP_DIR
