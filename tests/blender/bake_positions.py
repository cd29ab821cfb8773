"""Bake LocoStyle characters every way the add-on bakes, and write every joint's world
position on every frame to a .npz file.  tests/test_blender_versions.py runs this in
each Blender version and compares the files (the same motion within 1 mm).

    PYTHONPATH=addon blender -b --factory-startup --python-exit-code 1 --python-use-system-env \\
        --python tests/blender/bake_positions.py -- --library LIB --out OUT.npz

Cases (each an array (frames, joints, 3), metres, Blender's world axes):
- ``crowd_N``: three characters of a library style through ``locostyle.blender.generate``
  (constraint rig, then the solved bake: rotations fitted in C, no frame stepping);
- ``direct``: one character baked straight from its positions (``remove_drivers``);
- ``stepped``: a character rigged on a sample walk's positions and baked by the panel's
  Bake operator, which steps the frames and reads Blender's constraint solution (IK limbs);
- ``own_armature``: a Mixamo-named armature driven through its bone map and baked.
"""
import argparse
import os
import sys

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(HERE)), "addon"))
sys.path.insert(0, HERE)


def world_heads(obj, bones, frames) -> np.ndarray:
    """(F, B, 3) world positions of the named pose bones' heads on ``frames``."""
    scene = bpy.context.scene
    mw_rows = []
    for frame in frames:
        scene.frame_set(frame)
        mw = obj.matrix_world
        mw_rows.append([tuple(mw @ obj.pose.bones[b].head) for b in bones])
    return np.asarray(mw_rows, dtype=np.float64)


def action_frames(obj) -> range:
    first, last = (int(round(v)) for v in obj.animation_data.action.frame_range)
    return range(first, last + 1)


def main() -> None:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", required=True)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    import blutil
    from bl_test_characters import NAMES, _mixamo_armature, _skeleton
    import locostyle
    import locostyle.blender as lsb
    from locostyle.blender import bone_maps, crowd, operators, rig

    blutil.reset_scene()
    locostyle.register()
    result = {}
    rigs = lsb.generate(library=args.library, style="proud", count=3, layout="LINE", seed=5, steps=6,
                        spacing=2.0, body=False)
    for k, obj in enumerate(rigs):
        result[f"crowd_{k}"] = world_heads(obj, NAMES, action_frames(obj))
    direct = lsb.generate(library=args.library, style="neutral", count=1, seed=11, steps=5, remove_drivers=True,
                          name="direct", body=False)[0]
    result["direct"] = world_heads(direct, NAMES, action_frames(direct))

    positions, _ = blutil.sample_positions(0)
    positions = positions[:90]
    character = rig.create_character("walker", _skeleton(), crowd.face_forward(positions),
                                     location=(2.0, -1.0, 0.0), heading=0.7, body=False)
    obj = bpy.data.objects[character.armature]
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, len(positions)
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    assert bpy.ops.locostyle.bake(remove_drivers=True) == {'FINISHED'}
    result["stepped"] = world_heads(obj, NAMES, range(1, len(positions) + 1))

    positions, _ = blutil.sample_positions(2)
    positions = positions[:60]
    target = _mixamo_armature(positions)
    _, mapping = bone_maps.auto_map([b.name for b in target.data.bones])
    operators.apply_to_armature(target, mapping, crowd.face_forward(positions), NAMES, frame_start=1, bake=True,
                                remove_drivers=True)
    result["own_armature"] = world_heads(target, [mapping[n] for n in NAMES], range(1, len(positions) + 1))

    np.savez(args.out, blender=np.array(bpy.app.version_string), **result)
    print(f"BAKE_POSITIONS wrote {len(result)} cases to {args.out} ({bpy.app.version_string})")


main()
