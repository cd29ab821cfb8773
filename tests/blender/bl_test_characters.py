"""Characters from positions: rig, bake (0.5 cm), a trained tiny library, crowds along
a curve, a Mixamo-named armature, BVH export read back."""
import math

import bpy
import numpy as np

import blutil
from locostyle import bvh, skeleton as sk
from locostyle.blender import armature as arm, bone_maps, compat, crowd, operators, rig

NAMES = list(sk.CANONICAL_JOINTS)


def _skeleton():
    from types import SimpleNamespace

    return SimpleNamespace(joint_names=NAMES, parents=sk.CANONICAL_PARENTS)


def test_rig_and_bake_follow_capture_positions():
    """Rigid positions (our FK of a sample BVH): IK limbs, bake, drivers removed."""
    positions, frame_time = blutil.sample_positions(0)
    positions = positions[:120]
    blutil.enable_addon()
    character = rig.create_character("walker", _skeleton(), crowd.face_forward(positions),
                                     location=(2.0, -1.0, 0.0), heading=0.7)
    obj = bpy.data.objects[character.armature]
    assert obj["locostyle_limb_mode"] == "IK"
    kinds = {c.type for pb in obj.pose.bones for c in pb.constraints}
    assert {'COPY_LOCATION', 'DAMPED_TRACK', 'LOCKED_TRACK', 'IK'} <= kinds
    iks = [pb.name for pb in obj.pose.bones if "LS IK" in pb.constraints]
    assert sorted(iks) == ["LowerArm_L", "LowerArm_R", "LowerLeg_L", "LowerLeg_R"]
    assert all(obj.pose.bones[b].constraints["LS IK"].pole_target is not None for b in iks)
    assert bpy.data.objects[character.body].modifiers["Armature"].object == obj
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, len(positions)
    obj.select_set(True)
    assert bpy.ops.locostyle.bake(remove_drivers=True) == {'FINISHED'}  # the panel's Bake
    assert not any(c.name.startswith("LS ") for pb in obj.pose.bones for c in pb.constraints)
    assert not [o for o in bpy.data.objects if o.get("locostyle_target")]
    action = obj.animation_data.action
    assert action is not None and len({fc.data_path for fc in compat.fcurves(action)}) == 2 * len(NAMES)
    err = blutil.joint_errors(obj, blutil.expected_world(character, positions), 1, NAMES)
    assert err.max() < 0.005, f"baked joints off by {err.max():.4f} m (per joint {err.max(axis=0)})"


def test_tiny_library_three_characters_baked():
    """Train a tiny library inside the test, generate three characters through the
    scripting API, bake, and compare every joint with the sampled positions."""
    from locostyle import synthesis
    from locostyle.library import Library

    path = blutil.train_tiny_library()
    blutil.enable_addon()
    import locostyle.blender as lsb

    rigs = lsb.generate(library=str(path), style="proud", count=3, layout="LINE", seed=5, steps=6, spacing=2.0)
    assert len(rigs) == 3 and all(r.type == 'ARMATURE' for r in rigs)
    lib = Library.load(path)
    scene = bpy.context.scene
    for i, obj in enumerate(rigs):
        root = obj.parent
        assert root["locostyle_style"] == "proud"
        assert abs(root.location.x - (i - 1) * 2.0) < 1e-6
        action = obj.animation_data.action
        assert action is not None
        rot = compat.find_fcurve(action, 'pose.bones["LowerLeg_L"].rotation_quaternion', 0)
        sampled = synthesis.generate_motion(lib, style="proud", steps=6, seed=5 + i).positions
        assert len(rot.keyframe_points) in (1, len(sampled))
        character = rig.Character(root.name, obj.name, [])
        err = blutil.joint_errors(obj, blutil.expected_world(character, sampled), scene.frame_start, NAMES)
        assert err.max() < 0.005, f"character {i}: joints off by {err.max():.4f} m"
        # the bake plays without the rig: constraints are muted
        assert all(c.mute for pb in obj.pose.bones for c in pb.constraints if c.name.startswith("LS "))
    # baked straight from the positions (no empties, no constraints): the same accuracy
    direct = lsb.generate(library=str(path), style="neutral", count=1, seed=11, steps=5, remove_drivers=True,
                          name="direct")[0]
    assert not [o for o in direct.parent.children if o.get("locostyle_target")]
    assert not any(c for pb in direct.pose.bones for c in pb.constraints)
    sampled = synthesis.generate_motion(lib, style="neutral", steps=5, seed=11).positions
    start = int(direct.animation_data.action.frame_range[0])
    err = blutil.joint_errors(direct, blutil.expected_world(rig.Character(direct.parent.name, direct.name, []),
                                                            sampled), start, NAMES)
    assert err.max() < 0.005, f"direct bake: joints off by {err.max():.4f} m"
    # the three characters do not walk identically
    a = np.array(compat.fcurves(rigs[0].animation_data.action)[5].keyframe_points[10].co)
    b = np.array(compat.fcurves(rigs[1].animation_data.action)[5].keyframe_points[10].co)
    assert not np.allclose(a, b)


def test_crowd_along_curve_with_style_mix():
    positions, frame_time = blutil.sample_positions(1)
    blutil.enable_addon()
    curve_data = bpy.data.curves.new("path", 'CURVE')
    curve_data.dimensions = '3D'
    spline = curve_data.splines.new('POLY')
    spline.points.add(2)
    for p, co in zip(spline.points, [(0, 0, 0), (6, 0, 0), (6, 6, 0)]):
        p.co = (*co, 1.0)
    curve = bpy.data.objects.new("path", curve_data)
    bpy.context.scene.collection.objects.link(curve)
    calls = []

    def source(style, seed, steps):
        calls.append((style, seed))
        return positions[:60], frame_time

    import locostyle.blender as lsb

    rigs = lsb.generate(style={"neutral": 1.0, "proud": 3.0}, count=4, layout="CURVE", curve=curve, spacing=2.5,
                        seed=2, time_offset=5, variation=0.1, body=False, bake=True, motion_source=source)
    assert len(rigs) == 4
    assert sorted(s for s, _ in calls) == ["neutral", "proud", "proud", "proud"]
    assert [seed for _, seed in calls] == [2, 3, 4, 5]
    roots = [r.parent for r in rigs]
    expected = [(0, 0), (2.5, 0), (5, 0), (6, 1.5)]
    headings = [math.pi / 2, math.pi / 2, math.pi / 2, math.pi]  # along +X, then along +Y
    for root, (x, y), h in zip(roots, expected, headings):
        assert abs(root.location.x - x) < 1e-4 and abs(root.location.y - y) < 1e-4, tuple(root.location)
        assert abs(math.remainder(root.rotation_euler.z - h, 2 * math.pi)) < 1e-4
        assert 0.9 <= root.scale.x <= 1.1
    # the first character walks forward along the curve (+X)
    scene = bpy.context.scene
    obj = rigs[0]
    start = [b for b in obj.animation_data.action.frame_range]
    scene.frame_set(int(start[0]))
    x0 = (obj.matrix_world @ obj.pose.bones["Hips"].head).x
    scene.frame_set(int(start[1]))
    x1 = (obj.matrix_world @ obj.pose.bones["Hips"].head).x
    assert x1 - x0 > 0.3


def _lane(points, offset):
    """A Blender-space polyline (N, 3) shifted sideways on the ground by ``offset``
    (positive to the left of travel), the mitre way, computed independently of crowd.py."""
    p = np.asarray(points, dtype=np.float64)[:, :2]
    d = np.diff(p, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    left = np.stack([-d[:, 1], d[:, 0]], axis=1)
    out = [p[0] + offset * left[0]]
    for k in range(1, len(p) - 1):
        n = left[k - 1] + left[k]
        n /= np.linalg.norm(n)
        out.append(p[k] + n * offset / float(np.dot(n, left[k])))
    out.append(p[-1] + offset * left[-1])
    return np.array(out)


def _distance_to_polyline(q, poly):
    """Distances of points q (K, 2) to a polyline (N, 2)."""
    a, b = poly[:-1][None], poly[1:][None]
    ab = b - a
    t = np.clip(np.sum((q[:, None] - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
    return np.linalg.norm(q[:, None] - (a + t[..., None] * ab), axis=-1).min(axis=1)


def test_crowd_walks_along_curve_with_library():
    """A tiny library's characters walk along a curve built here, each on its own lane
    (a sideways copy of the path): every baked hips position stays within 0.75 m of its
    lane and the walk ends within 2 m of the end of the 11 m lane (the tiny library's walks
    barely turn, so the curve bends gently; it runs diagonally, so a wrong axis or sign
    in the Z-up -> Y-up conversion would put the walkers metres away)."""
    path = blutil.train_tiny_library()
    blutil.enable_addon()
    pts = [(1.0, 2.0, 0.0), (5.0, 5.0, 0.0), (9.0, 7.5, 0.0)]
    curve_data = bpy.data.curves.new("walkway", 'CURVE')
    curve_data.dimensions = '3D'
    spline = curve_data.splines.new('POLY')
    spline.points.add(len(pts) - 1)
    for p, co in zip(spline.points, pts):
        p.co = (*co, 1.0)
    curve = bpy.data.objects.new("walkway", curve_data)
    bpy.context.scene.collection.objects.link(curve)
    import locostyle.blender as lsb

    spacing = 1.2
    rigs = lsb.generate(library=str(path), style={"neutral": 1.0, "proud": 1.0}, count=3, layout="CURVE",
                        curve=curve, spacing=spacing, seed=4, variation=0.1, body=False, bake=True,
                        remove_drivers=True)
    assert len(rigs) == 3
    scene = bpy.context.scene
    report = []
    for k, obj in enumerate(rigs):
        lane = _lane(pts, (k - 1) * spacing)
        others = [_lane(pts, (j - 1) * spacing) for j in range(3) if j != k]
        first, last = (int(f) for f in obj.animation_data.action.frame_range)
        track = []
        for f in range(first, last + 1, 3):
            scene.frame_set(f)
            track.append(tuple(obj.matrix_world @ obj.pose.bones["Hips"].head)[:2])
        scene.frame_set(last)
        end = np.array(tuple(obj.matrix_world @ obj.pose.bones["Hips"].head)[:2])
        track = np.array(track + [tuple(end)])
        d = _distance_to_polyline(track, lane)
        end_gap = float(np.linalg.norm(end - lane[-1]))
        report.append((round(float(d.max()), 3), round(end_gap, 3)))
        assert np.linalg.norm(track[0] - lane[0]) < 0.05, report  # starts on its lane's start
        assert d.max() < 0.75, report
        # the core picks the number of steps from typical strides: the tiny library's
        # walks stop about 1.5 m short of an 11 m path
        assert end_gap < 2.0, report
        # on its own lane, not a neighbour's
        assert all(d.mean() < _distance_to_polyline(track, o).mean() for o in others), report
        assert len(track) * 3 > 200  # about 11 m of walking, not a few steps
    print("lane distances (max, end):", report)


def _mixamo_armature(positions):
    """A Mixamo-named armature in a T-pose with the motion's bone lengths, an extra
    unmapped spine bone, and Blender's default rolls."""
    mapping = bone_maps.PRESETS["MIXAMO"]
    from locostyle import pose

    offsets = pose.rest_offsets(positions)
    heads = arm.to_z_up(arm.rest_heads(list(sk.CANONICAL_PARENTS), offsets))
    heads[:, 2] -= heads[:, 2].min()
    heads[:, :2] += (5.0, 1.0)
    data = bpy.data.armatures.new("mixamo")
    obj = bpy.data.objects.new("mixamo", data)
    bpy.context.scene.collection.objects.link(obj)
    kids = arm.children_of(list(sk.CANONICAL_PARENTS))
    with arm.edit_mode(obj):
        bones = {}
        for j, joint in enumerate(NAMES):
            eb = data.edit_bones.new(mapping[joint])
            eb.head = heads[j]
            child = {0: 1, 2: 3}.get(j, kids[j][0] if kids[j] else None)
            eb.tail = heads[child] if child is not None else heads[j] + (heads[j] - heads[sk.CANONICAL_PARENTS[j]]) * 0.5
            bones[joint] = eb
        extra = data.edit_bones.new("mixamorig:Spine")
        extra.head = bones["Hips"].tail = (heads[0] + heads[1]) / 2
        extra.tail = heads[1]
        extra.parent = bones["Hips"]
        for j, joint in enumerate(NAMES):
            p = sk.CANONICAL_PARENTS[j]
            if p >= 0:
                bones[joint].parent = extra if joint == "Spine" else bones[NAMES[p]]
    return obj


def test_mixamo_named_armature_is_driven_and_baked():
    positions, frame_time = blutil.sample_positions(2)
    positions = positions[:90]
    blutil.enable_addon()
    target = _mixamo_armature(positions)
    key, mapping = bone_maps.auto_map([b.name for b in target.data.bones])
    assert key == "MIXAMO" and len(mapping) == 21 and mapping["Chest"] == "mixamorig:Spine2"
    # the panel's operator fills the editable map the same way
    settings = bpy.context.scene.locostyle
    settings.target = target
    assert bpy.ops.locostyle.bone_map_fill() == {'FINISHED'}
    table = {row.joint: row.bone for row in settings.bone_map}
    assert table == mapping
    table["Head"] = "mixamorig:Head"  # an edit in the panel
    local = crowd.face_forward(positions)
    operators.apply_to_armature(target, table, local, NAMES, frame_start=1, bake=True, remove_drivers=True)
    assert target.animation_data.action is not None
    assert not any(c.name.startswith("LS ") for pb in target.pose.bones for c in pb.constraints)
    expected = arm.to_z_up(local) + np.array(target.matrix_world.translation)
    err = blutil.joint_errors(target, expected, 1, [mapping[n] for n in NAMES])
    per_joint = dict(zip(NAMES, err.max(axis=0).round(4)))
    assert err[:, NAMES.index("Hips")].max() < 1e-3, per_joint
    for joint in ("Foot_L", "Foot_R", "Hand_L", "Hand_R", "Head"):
        assert err[:, NAMES.index(joint)].max() < 0.02, per_joint
    assert err.mean() < 0.01, per_joint


def test_export_bvh_reads_back():
    positions, frame_time = blutil.sample_positions(3)
    positions = positions[:80]
    blutil.enable_addon()
    character = rig.create_character("exp", _skeleton(), crowd.face_forward(positions), body=False)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, len(positions)
    scene.render.fps = 30
    crowd.bake_characters([character], 1, len(positions), remove_drivers=True)
    obj = bpy.data.objects[character.armature]
    bpy.context.view_layer.objects.active = obj
    # the panel's Bake finds characters from any of their objects (here: the body)
    assert [c.armature for c in operators.characters_in([bpy.data.objects[character.body]])] == [obj.name] \
        if character.body else True
    assert [c.armature for c in operators.characters_in([obj])] == [obj.name]
    path = blutil.temp_dir() / "out.bvh"
    assert bpy.ops.locostyle.export_bvh(filepath=str(path)) == {'FINISHED'}
    back = bvh.read(path)
    assert back.joint_names[:21] == NAMES or [n for n in back.joint_names] == NAMES
    assert back.n_frames == len(positions) and abs(back.frame_time - 1 / 30) < 1e-6
    got = back.positions()[:, [back.joint_names.index(n) for n in NAMES]] * 0.01
    want = crowd.face_forward(positions)
    err = np.linalg.norm(got - want, axis=2)
    assert err.mean() < 0.01 and err.max() < 0.05, (err.mean(), err.max())
    # FBX through Blender's exporter: armature with its baked animation
    obj.select_set(True)
    fbx = path.with_suffix(".fbx")
    assert bpy.ops.locostyle.export_fbx(filepath=str(fbx)) == {'FINISHED'}
    assert fbx.is_file() and fbx.stat().st_size > 10000
    assert b"AnimationCurve" in fbx.read_bytes()


def test_crowd_bodies_share_one_mesh_with_one_group_per_bone():
    """A crowd's bodies are linked duplicates of one mesh; since Blender 3.0 the vertex
    group names live in that mesh, so it holds one group per bone (every body naming its
    groups again grew it by 21 names a body: quadratic, 264 s for 1,000 bodies, and a
    slow .blend), and every body still deforms with its own armature."""
    path = blutil.train_tiny_library()
    blutil.enable_addon()
    import locostyle.blender as lsb

    rigs = lsb.generate(library=str(path), count=12, layout="GRID", seed=2, steps=4, spacing=1.5,
                        body=True, bake=True, remove_drivers=True, name="shared")
    bodies = [c for r in rigs for c in r.children if c.type == 'MESH']
    assert len(bodies) == 12
    mesh = bodies[0].data
    assert all(b.data == mesh for b in bodies)                 # linked duplicates
    bones = [b.name for b in rigs[0].data.bones]
    assert [g.name for g in bodies[5].vertex_groups] == bones  # one group per bone, in order
    weighted = sum(1 for v in mesh.vertices if len(v.groups) == 1)
    assert weighted == len(mesh.vertices)                      # each vertex on its one bone
    scene = bpy.context.scene
    scene.frame_set(scene.frame_start + 10)
    dg = bpy.context.evaluated_depsgraph_get()
    for body, arm_obj in ((bodies[0], rigs[0]), (bodies[11], rigs[11])):
        ev = body.evaluated_get(dg).to_mesh()
        hips = arm_obj.matrix_world @ arm_obj.pose.bones["Hips"].head
        centre = body.matrix_world @ (sum((v.co for v in ev.vertices), ev.vertices[0].co * 0) / len(ev.vertices))
        assert (centre - hips).length < 1.0, (centre, hips)   # the body moves with its rig
        body.evaluated_get(dg).to_mesh_clear()
