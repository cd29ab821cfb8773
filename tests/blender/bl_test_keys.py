"""Editable bakes: key reduction keeps few Bezier keys and every bone head within 1 mm
of the per-frame bake at every frame (measured on Blender's evaluated pose)."""
import time

import bpy
import numpy as np

import blutil
from locostyle.blender import compat

FRAMES = 300


def _source(index: int = 3):
    positions, frame_time = blutil.sample_positions(index)   # sample 4 has 300 frames
    positions = positions[:FRAMES]
    assert len(positions) == FRAMES

    def source(style, seed, steps):
        return positions, frame_time
    return source


def _keys(obj) -> int:
    return sum(len(fc.keyframe_points) for fc in compat.fcurves(obj.animation_data.action))


def _heads(obj) -> np.ndarray:
    mw = np.array(obj.matrix_world)
    heads = np.array([tuple(pb.head) for pb in obj.pose.bones])
    return heads @ mw[:3, :3].T + mw[:3, 3]


def _bake(source, tolerance, name, variation=0.0):
    import locostyle.blender as lsb

    t0 = time.perf_counter()
    rig = lsb.generate(motion_source=source, count=1, bake=True, key_tolerance=tolerance, name=name,
                       body=False, variation=variation, seed=3)[0]
    return rig, time.perf_counter() - t0


def _compare(per_frame, reduced):
    scene = bpy.context.scene
    worst = 0.0
    for frame in range(scene.frame_start, scene.frame_start + FRAMES):
        scene.frame_set(frame)
        worst = max(worst, float(np.linalg.norm(_heads(reduced) - _heads(per_frame), axis=1).max()))
    return worst


def test_reduced_bake_of_a_300_frame_walk_keeps_a_quarter_of_the_keys_within_1mm():
    blutil.enable_addon()
    source = _source()
    per_frame, t_full = _bake(source, 0.0, "Full")
    reduced, t_reduced = _bake(source, 0.001, "Reduced")
    full_keys, reduced_keys = _keys(per_frame), _keys(reduced)
    worst = _compare(per_frame, reduced)
    action = reduced.animation_data.action
    print(f"KEYREDUCE keys {reduced_keys} of {full_keys} ({100 * reduced_keys / full_keys:.1f} %), "
          f"max head distance {1000 * worst:.3f} mm (the bake's own check "
          f"{action['locostyle_max_error_mm']:.3f} mm), bake {t_full:.2f} s per frame, {t_reduced:.2f} s reduced")
    assert worst <= 0.001, f"reduced bake strays {1000 * worst:.3f} mm from the per-frame bake"
    assert reduced_keys <= 0.25 * full_keys, (reduced_keys, full_keys)
    assert action["locostyle_keys"] == reduced_keys
    # editable keys: Bezier with aligned handles, and the rig plays its own action
    kp = compat.fcurves(action)[0].keyframe_points
    assert {k.interpolation for k in kp} == {'BEZIER'} and {k.handle_right_type for k in kp} == {'ALIGNED'}
    assert compat.action_of(reduced) is action
    # an edit makes Blender recompute the handles: aligned ones stay where they are
    fc = max(compat.fcurves(action), key=lambda c: len(c.keyframe_points))
    before = [fc.evaluate(f) for f in range(1, FRAMES + 1)]
    fc.update()
    assert np.abs(np.array([fc.evaluate(f) for f in range(1, FRAMES + 1)]) - before).max() < 1e-6


def test_reduction_holds_on_a_scaled_character():
    """Height variation scales the character's root: the 1 mm holds in the world."""
    blutil.enable_addon()
    source = _source(5)
    per_frame, _ = _bake(source, 0.0, "Full", variation=0.3)
    reduced, _ = _bake(source, 0.001, "Reduced", variation=0.3)
    scale = reduced.matrix_world.to_scale()
    assert abs(scale[0] - per_frame.matrix_world.to_scale()[0]) < 1e-9 and abs(scale[0] - 1.0) > 0.01
    assert _compare(per_frame, reduced) <= 0.001
