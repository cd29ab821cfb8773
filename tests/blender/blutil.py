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


# ---- helpers for the add-on tests (engineer H5) ----

def enable_addon():
    """Register the add-on (the package entry point) for one test."""
    import locostyle

    locostyle.register()


def temp_dir() -> Path:
    """A fresh temporary folder for files a test writes."""
    import atexit
    import shutil
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="locostyle_bltest_"))
    atexit.register(shutil.rmtree, folder, True)
    return folder


def bone_heads_world(obj, names=None):
    """(N, 3) world positions of pose-bone heads at the current frame."""
    import numpy as np

    bones = obj.pose.bones if names is None else [obj.pose.bones[n] for n in names]
    mw = obj.matrix_world
    return np.array([tuple(mw @ b.head) for b in bones])


def test_skeleton_motion(n_frames: int = 40, seed: int = 0):
    """A small locostyle.bvh.Motion with odd channel orders (positions on a non-root
    joint, two-channel and rotation-only joints, End Sites) and smooth random angles."""
    import numpy as np

    from locostyle import bvh

    names = ["root", "spine", "head", "arm_l", "hand_l", "leg_r", "foot_r"]
    parents = [-1, 0, 1, 1, 3, 0, 5]
    offsets = [[0, 90, 0], [0, 12, 1], [0, 30, 0], [15, 25, 0], [25, 0, 0], [-9, -5, 0], [0, -45, 2]]
    channels = [("Zposition", "Xposition", "Yposition", "Yrotation", "Xrotation", "Zrotation"),
                ("Xrotation", "Zrotation", "Yrotation"),
                ("Yrotation", "Xrotation"),
                ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"),
                ("Zrotation", "Xrotation", "Yrotation"),
                ("Xrotation", "Yrotation", "Zrotation"),
                ("Yrotation", "Zrotation", "Xrotation")]
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, n_frames)[:, None]
    cols = []
    for j, chans in enumerate(channels):
        for c in chans:
            if c.endswith("position"):
                axis = "XYZ".index(c[0])
                base = offsets[j][axis]
                amp = 40.0 if j == 0 else 2.0
                cols.append(base + amp * np.sin(t * rng.uniform(0.5, 2) + rng.uniform(0, 6)))
            else:
                cols.append(rng.uniform(20, 80) * np.sin(t * rng.uniform(0.5, 3) + rng.uniform(0, 6)))
    values = np.concatenate(cols, axis=1).astype(np.float32)
    return bvh.Motion.from_arrays(names, parents, offsets, channels, 1.0 / 24.0, values,
                                  end_site_parents=[2, 4, 6], end_site_offsets=[[0, 10, 0], [8, 0, 0], [0, 0, 12]])


SAMPLES = ROOT / "samples" / "bvh"


def train_tiny_library(folder: Path | None = None) -> Path:
    """Train a tiny library (seconds) from the bundled samples, with style 'proud'."""
    from locostyle import training

    folder = folder or temp_dir()
    neutral = sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[:8]
    path = folder / "tiny.lsl"
    settings = training.TrainSettings.tiny()
    training.train_library(neutral, path, action="walk", style_filter="normal", settings=settings)
    training.add_style(path, "proud", sorted(SAMPLES.glob("*_walk_proud_*.bvh")), settings=settings)
    return path


def sample_positions(index: int = 0):
    """(positions (F, 21, 3) metres Y up, frame_time) of a bundled sample walk (our FK)."""
    from locostyle import dataset

    path = sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[index]
    return dataset.load_canonical(path, units="cm")


def expected_world(character, positions):
    """World positions (F, 21, 3) the character's joints should have: the motion moved
    to start over the origin facing forward, then placed by the character's root."""
    import numpy as np

    from locostyle.blender import armature as arm, crowd

    local = arm.to_z_up(crowd.face_forward(positions))
    mw = np.array(bpy.data.objects[character.root].matrix_world)
    return local @ mw[:3, :3].T + mw[:3, 3]


def joint_errors(obj, expected, frame_start: int, names):
    """(F, J) distances between the armature's bone heads and ``expected`` per frame."""
    import numpy as np

    scene = bpy.context.scene
    out = []
    for f in range(len(expected)):
        scene.frame_set(frame_start + f)
        out.append(np.linalg.norm(bone_heads_world(obj, names) - expected[f], axis=1))
    return np.array(out)
