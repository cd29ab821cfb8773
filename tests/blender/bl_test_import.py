"""BVH import: armature bone heads must follow our FK (locostyle.bvh positions) on
every frame within 1e-4 of the skeleton's size; empties; folders; scene timing."""
import numpy as np
import bpy

import blutil
from locostyle import bvh
from locostyle.blender import armature as arm, compat


def _size(positions):
    """Skeleton size: the largest rest-frame extent of the joints (roots that sit far
    from the body, like joint_Root at the ground origin, excluded)."""
    body = positions[0][1:] if len(positions[0]) > 2 else positions[0]
    return float(np.linalg.norm(body.max(axis=0) - body.min(axis=0)))


def _check_heads(obj, motion, scale):
    fk = arm.to_z_up(motion.positions()) * scale
    size = _size(fk)
    scene = bpy.context.scene
    worst = 0.0
    for f in range(motion.n_frames):
        scene.frame_set(scene.frame_start + f)
        heads = blutil.bone_heads_world(obj, motion.joint_names)
        worst = max(worst, float(np.abs(heads - fk[f]).max()))
    assert worst <= 1e-4 * size, f"bone heads off our FK by {worst} (size {size})"
    return worst, size


def test_written_bvh_with_odd_channel_orders():
    blutil.enable_addon()
    motion = blutil.test_skeleton_motion(48)
    path = blutil.temp_dir() / "odd.bvh"
    bvh.write(path, motion)
    back = bvh.read(path)
    assert bpy.ops.locostyle.import_bvh(filepath=str(path), units='CM') == {'FINISHED'}
    obj = bpy.data.objects["odd"]
    assert obj.type == 'ARMATURE' and len(obj.data.bones) == 7
    scene = bpy.context.scene
    assert scene.render.fps == 24 and scene.frame_start == 1 and scene.frame_end == 48
    # rest pose: heads at the accumulated OFFSETs (cm -> m, Y up -> Z up)
    rest = arm.to_z_up(arm.rest_heads(list(back.parents), back.offsets)) * 0.01
    heads = np.array([b.head_local for b in obj.data.bones])
    assert np.abs(heads - rest).max() < 1e-6
    # bone roll: vertical bones face Z forward (-Y), horizontal ones Z up
    spine = obj.data.bones["spine"].matrix_local
    assert abs(spine.col[1].z) > 0.9 and spine.col[2].y < -0.9
    arm_l = obj.data.bones["arm_l"].matrix_local
    assert abs(arm_l.col[1].z) < 0.7 and arm_l.col[2].z > 0.5
    # one key per frame on animated channels
    action = obj.animation_data.action
    fc = compat.find_fcurve(action, 'pose.bones["spine"].rotation_euler', 1)
    assert len(fc.keyframe_points) == 48
    _check_heads(obj, back, 0.01)


def test_quaternion_keys_and_sampled_keys_match_fk():
    """The other two key layouts give the same pose: quaternion curves, and Euler curves
    stored as sampled points (one value per frame, no keyframes)."""
    blutil.enable_addon()
    motion = blutil.test_skeleton_motion(40, seed=3)
    path = blutil.temp_dir() / "layouts.bvh"
    bvh.write(path, motion)
    back = bvh.read(path)
    assert bpy.ops.locostyle.import_bvh(filepath=str(path), units='CM', rotation_mode='QUATERNION') == {'FINISHED'}
    obj = bpy.data.objects["layouts"]
    fc = compat.find_fcurve(obj.animation_data.action, 'pose.bones["spine"].rotation_quaternion', 0)
    assert fc is not None and len(fc.keyframe_points) == 40
    _check_heads(obj, back, 0.01)
    bpy.data.objects.remove(obj)
    assert bpy.ops.locostyle.import_bvh(filepath=str(path), units='CM', key_layout='SAMPLES') == {'FINISHED'}
    obj = bpy.data.objects["layouts"]
    fc = compat.find_fcurve(obj.animation_data.action, 'pose.bones["spine"].rotation_euler', 1)
    assert len(fc.keyframe_points) == 0 and len(fc.sampled_points) == 40
    assert fc.sampled_points[0].co[0] == 1.0 and fc.sampled_points[39].co[0] == 40.0
    # between two frames a sampled curve interpolates linearly, like linear keys
    a, b = fc.evaluate(7.0), fc.evaluate(8.0)
    assert abs(fc.evaluate(7.5) - 0.5 * (a + b)) < 1e-6
    _check_heads(obj, back, 0.01)


def test_real_capture_matches_fk():
    folder = blutil.require_mocap()
    path = sorted(folder.glob("dataset-2_walk_normal_*.bvh"))[0]
    blutil.enable_addon()
    motion = bvh.read(path)
    assert bpy.ops.locostyle.import_bvh(filepath=str(path), units='AUTO') == {'FINISHED'}
    obj = bpy.context.view_layer.objects.active
    assert obj.type == 'ARMATURE' and len(obj.pose.bones) == motion.n_joints
    assert bpy.context.scene.frame_end == motion.n_frames and bpy.context.scene.render.fps == 30
    worst, size = _check_heads(obj, motion, 0.01)
    assert 1.0 < size < 3.0  # metres: centimetres were converted


def test_empties_and_whole_folder():
    blutil.enable_addon()
    folder = blutil.temp_dir()
    motions = [blutil.test_skeleton_motion(30, seed=1), blutil.test_skeleton_motion(50, seed=2)]
    for k, m in enumerate(motions):
        bvh.write(folder / f"clip{k}.bvh", m)
    assert bpy.ops.locostyle.import_bvh(filepath=str(folder / "clip0.bvh"), directory=str(folder) + "/",
                                        whole_folder=True, import_as='EMPTIES', units='M') == {'FINISHED'}
    scene = bpy.context.scene
    assert scene.frame_end == 50
    for k, m in enumerate(motions):
        fk = arm.to_z_up(bvh.read(folder / f"clip{k}.bvh").positions())
        for frame in (1, 17, m.n_frames):
            scene.frame_set(frame)
            got = np.array([tuple(bpy.data.objects[f"clip{k}_{n}"].matrix_world.translation)
                            for n in m.joint_names])
            assert np.abs(got - fk[frame - 1]).max() < 1e-4
    # a malformed file is reported, not half imported
    bad = folder / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 1 Xposition\n}\nMOTION\nFrames: 2\n"
                   "Frame Time: 0.1\n1\n")
    before = len(bpy.data.objects)
    try:
        result = bpy.ops.locostyle.import_bvh(filepath=str(bad))
    except RuntimeError as exc:  # headless: operator errors surface as RuntimeError
        assert "bad.bvh" in str(exc)
        result = {'CANCELLED'}
    assert result == {'CANCELLED'} and len(bpy.data.objects) == before


def test_default_keys_are_editable_linear_keyframes():
    """The default layout writes real keyframes (no sampled points): every key LINEAR,
    frames 1..n, handles on the key itself; a key can be moved and the curve follows."""
    blutil.enable_addon()
    motion = blutil.test_skeleton_motion(30, seed=5)
    path = blutil.temp_dir() / "editable.bvh"
    bvh.write(path, motion)
    assert bpy.ops.locostyle.import_bvh(filepath=str(path), units='CM') == {'FINISHED'}
    action = bpy.data.objects["editable"].animation_data.action
    varying = [fc for fc in compat.fcurves(action) if len(fc.keyframe_points) > 1]
    assert varying and all(len(fc.sampled_points) == 0 for fc in compat.fcurves(action))
    for fc in varying:
        points = fc.keyframe_points
        n = len(points)
        assert n == 30
        co, left, right = (np.empty(2 * n, dtype=np.float32) for _ in range(3))
        points.foreach_get("co", co)
        points.foreach_get("handle_left", left)
        points.foreach_get("handle_right", right)
        ipo = np.empty(n, dtype=np.int32)
        points.foreach_get("interpolation", ipo)
        assert np.array_equal(co[0::2], np.arange(1, 31, dtype=np.float32))
        assert np.array_equal(left, co) and np.array_equal(right, co)
        assert {points[i].interpolation for i in (0, n // 2, n - 1)} == {'LINEAR'}
        assert len(set(ipo.tolist())) == 1
        # linear between frames
        a, b = fc.evaluate(10.0), fc.evaluate(11.0)
        assert abs(fc.evaluate(10.25) - (0.75 * a + 0.25 * b)) < 1e-5
    fc = varying[0]
    key = fc.keyframe_points[9]  # frame 10
    before = key.co.y
    key.co.y += 0.5
    fc.update()
    assert abs(key.co.y - before - 0.5) < 1e-6
    assert abs(fc.evaluate(10.0) - key.co.y) < 1e-6
    assert abs(fc.evaluate(11.0) - fc.keyframe_points[10].co.y) < 1e-6
