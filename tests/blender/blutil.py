"""Helpers for tests that run inside headless Blender."""
import os
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parent.parent.parent
MOCAP_DIR = Path(os.environ.get("LOCOSTYLE_MOCAP", ROOT.parent / "shared" / "mocap" / "bandai-namco-2"))


class Skip(Exception):
    """Raised by a test that cannot run here (the message says why)."""


def require_mocap() -> Path:
    """The real capture folder, or Skip where ../shared/mocap is absent."""
    if not MOCAP_DIR.is_dir():
        raise Skip(f"real capture not found at {MOCAP_DIR} (../shared/mocap is absent)")
    return MOCAP_DIR


def reset_scene() -> None:
    """Start every test from an empty factory scene."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
