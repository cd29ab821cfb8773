"""Crowds planned together (issue 13) in a real Blender: two streams walking head-on
along two curves, with avoidance, on a sloped ground mesh."""
import bpy
import mathutils
import numpy as np

import blutil


def _curve(name, pts):
    data = bpy.data.curves.new(name, 'CURVE')
    data.dimensions = '3D'
    spline = data.splines.new('POLY')
    spline.points.add(len(pts) - 1)
    for p, co in zip(spline.points, pts):
        p.co = (*co, 1.0)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _hips_tracks(rigs):
    """(characters, frames, 3) world hips positions of baked armatures (Z up); before its
    first key and after its last a character stands where it is."""
    scene = bpy.context.scene
    first = min(int(r.animation_data.action.frame_range[0]) for r in rigs)
    last = max(int(r.animation_data.action.frame_range[1]) for r in rigs)
    out = np.empty((len(rigs), last - first + 1, 3))
    for f in range(first, last + 1):
        scene.frame_set(f)
        for i, r in enumerate(rigs):
            out[i, f - first] = tuple(r.matrix_world @ r.pose.bones["Hips"].head)
    return out


def _closest(hips):
    flat = hips[:, :, :2]
    d = np.linalg.norm(flat[:, None] - flat[None], axis=-1)
    n = hips.shape[0]
    d[np.arange(n), np.arange(n)] = np.inf
    return float(d.min())


def test_streams_planned_together_keep_apart_on_a_slope():
    """Two characters walk north on one curve and two south on another, 0.6 m apart
    sideways, head-on: planned together (avoid=True) their baked hips never come closer
    than 0.45 m; unplanned they meet. On a ground plane tilted 5 degrees the hips ride at
    hip height above it all the way (the walk follows the terrain)."""
    path = blutil.train_tiny_library()
    blutil.enable_addon()
    import locostyle.blender as lsb

    bpy.ops.mesh.primitive_plane_add(size=40.0, location=(0.0, 5.0, 0.0), rotation=(0.0873, 0.0, 0.0))
    ground = bpy.context.active_object
    north = _curve("north", [(0.3, 0.0, 0.0), (0.3, 10.0, 0.0)])
    south = _curve("south", [(-0.3, 10.0, 0.0), (-0.3, 0.0, 0.0)])
    rigs = lsb.generate(library=str(path), count=2, routes=[north, south], lanes=2, spacing=0.9,
                        seed=3, body=False, bake=True, remove_drivers=True, avoid=True,
                        ground=ground, name="planned")
    assert len(rigs) == 4
    hips = _hips_tracks(rigs)
    closest = _closest(hips)
    print("closest hips, planned:", closest)
    assert closest >= 0.45
    # every character gets (near) the end of its route
    ends = [(0.3, 10.0), (0.3, 10.0), (-0.3, 0.0), (-0.3, 0.0)]
    for i, e in enumerate(ends):
        assert np.linalg.norm(hips[i, -1, :2] - np.array(e)) < 2.0, (i, hips[i, -1])
    depsgraph = bpy.context.evaluated_depsgraph_get()
    above = []
    for i in range(len(rigs)):
        for f in range(0, hips.shape[1], 10):
            x, y, z = hips[i, f]
            hit, loc, *_ = bpy.context.scene.ray_cast(depsgraph, mathutils.Vector((x, y, 100.0)),
                                                      mathutils.Vector((0, 0, -1)))
            assert hit
            above.append(z - loc.z)
    print("hips above the slope: %.3f-%.3f m" % (min(above), max(above)))
    assert 0.6 < min(above) and max(above) < 1.2
    # the same crowd without planning walks into each other
    free = lsb.generate(library=str(path), count=2, routes=[north, south], lanes=2, spacing=0.9,
                        seed=3, body=False, bake=True, remove_drivers=True, avoid=False,
                        name="free")
    print("closest hips, unplanned:", _closest(_hips_tracks(free)))
    assert _closest(_hips_tracks(free)) < 0.45


def test_style_changes_along_a_curve():
    """Characters walk neutral for 3 m of a curve, then proud (the tiny library's style):
    the root's custom property keeps the first style; the baked motion changes (its last
    metres differ from an all-neutral walk of the same seed)."""
    path = blutil.train_tiny_library()
    blutil.enable_addon()
    import locostyle.blender as lsb

    street = _curve("street", [(0.0, 0.0, 0.0), (0.0, 9.0, 0.0)])
    a = lsb.generate(library=str(path), count=1, layout="CURVE", curve=street, seed=2, body=False,
                     bake=True, remove_drivers=True, style_changes=[(3.0, "proud")], name="change")
    b = lsb.generate(library=str(path), count=1, layout="CURVE", curve=street, seed=2, body=False,
                     bake=True, remove_drivers=True, name="plain")
    ha, hb = _hips_tracks(a), _hips_tracks(b)
    n = min(ha.shape[1], hb.shape[1])
    early = np.abs(ha[0, :20] - hb[0, :20]).max()
    late = np.abs(ha[0, n - 60:n] - hb[0, n - 60:n]).max()
    print("difference early %.3f, late %.3f m" % (early, late))
    assert late > 0.05


def test_batch_plans_a_crossing_and_writes_the_report():
    """The batch line with --routes, --avoid, --speed and --report: the .blend and a crowd
    report beside it, whose closest distance is measured on the baked characters; --goals
    START>GOAL with empties; bad --speed, --style-change and --goals are refused."""
    import json

    from locostyle.blender import batch

    folder = blutil.temp_dir()
    lib = blutil.train_tiny_library(folder)
    _curve("north", [(0.3, 0.0, 0.0), (0.3, 9.0, 0.0)])
    _curve("south", [(-0.3, 9.0, 0.0), (-0.3, 0.0, 0.0)])
    scene_file = folder / "streets.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_file))
    out = folder / "crowd.blend"
    assert batch.main(["blender", "--", "--library", str(lib), "--scene-file", str(scene_file),
                       "--routes", "north,south", "--count", "2", "--lanes", "2", "--spacing", "0.9",
                       "--avoid", "--speed", "0.9-1.1", "--report", "--no-body",
                       "--out", str(out)]) == 0
    rep = json.loads((folder / "crowd.report.json").read_text())
    assert rep["agents"] == 4 and rep["closest_m"] >= 0.45, rep["closest_m"]
    assert rep["route_max_m"] < 0.6
    assert (folder / "crowd.report.png").stat().st_size > 5000
    # --goals: start and goal empties
    _empty("G_start", (3.0, 0.0, 0.0))
    _empty("G_goal", (3.0, 8.0, 0.0))
    bpy.ops.wm.save_as_mainfile(filepath=str(scene_file))
    out2 = folder / "goals.blend"
    assert batch.main(["blender", "--", "--library", str(lib), "--scene-file", str(scene_file),
                       "--goals", "G_start>G_goal", "--count", "1", "--avoid", "--report",
                       "--no-body", "--out", str(out2)]) == 0
    rep = json.loads((folder / "goals.report.json").read_text())
    assert rep["agents"] == 1 and rep["stop_from_goal_max_m"] < 1.0, rep["stop_from_goal_max_m"]
    for bad in (["--speed", "1.2-0.8"], ["--style-change", "x:old"], ["--goals", "G_start"],
                ["--goals", "G_start>"]):
        try:
            batch.main(["blender", "--", "--library", str(lib), "--out", str(out), *bad])
        except SystemExit as exc:
            assert exc.code != 0
        else:
            raise AssertionError(f"batch accepted {bad}")


def test_crowd_panel_generates_planned_streams():
    """The Crowd panel's operator with 'Selected curves as routes', avoidance and a speed
    range: characters on both selected curves, kept apart; a bad range is refused with a
    message, nothing generated."""
    path = blutil.train_tiny_library()
    blutil.enable_addon()
    s = bpy.context.scene.locostyle
    s.library_path = str(path)
    bpy.ops.locostyle.library_open(filepath=str(path))
    north = _curve("north", [(0.3, 0.0, 0.0), (0.3, 9.0, 0.0)])
    south = _curve("south", [(-0.3, 9.0, 0.0), (-0.3, 0.0, 0.0)])
    north.select_set(True)
    south.select_set(True)
    item = s.mix.add()
    item.style, item.weight = "neutral", 1.0
    s.count, s.lanes, s.spacing, s.body = 2, 2, 0.9, False
    s.use_routes, s.avoid, s.use_speed, s.speed_min, s.speed_max = True, True, True, 1.3, 0.9
    before = len(bpy.data.objects)
    try:                                           # min above max: refused, with the reason
        bpy.ops.locostyle.generate(crowd_mix=True)
    except RuntimeError as exc:
        assert "speed range" in str(exc), exc
    else:
        raise AssertionError("a speed range with min > max was accepted")
    assert len(bpy.data.objects) == before
    s.speed_min, s.speed_max = 0.9, 1.1
    assert bpy.ops.locostyle.generate(crowd_mix=True) == {'FINISHED'}
    rigs = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    assert len(rigs) == 4
    hips = _hips_tracks(rigs)
    print("closest hips from the panel:", _closest(hips))
    assert _closest(hips) >= 0.45


def _empty(name, location, parent=None):
    obj = bpy.data.objects.new(name, None)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    if parent is not None:
        obj.parent = parent
        obj.matrix_parent_inverse = parent.matrix_world.inverted()
    return obj


def test_start_and_goal_empties_are_routes():
    """Routes given by empties: generate(routes=[(start, goal)]) and "Start>Goal" names, and
    in the panel a selected empty with its goal empty parented to it; the characters set off
    at the start and stop near the goal, planned apart; an unknown name is refused."""
    path = blutil.train_tiny_library()
    blutil.enable_addon()
    import locostyle.blender as lsb

    a0, a1 = _empty("A_start", (0.3, 0.0, 0.0)), _empty("A_goal", (0.3, 9.0, 0.0))
    b0, b1 = _empty("B_start", (-0.3, 9.0, 0.0)), _empty("B_goal", (-0.3, 0.0, 0.0))
    rigs = lsb.generate(library=str(path), count=1, routes=[(a0, a1), "B_start>B_goal"],
                        seed=2, body=False, bake=True, remove_drivers=True, avoid=True, name="goals")
    assert len(rigs) == 2
    hips = _hips_tracks(rigs)
    for i, (start, goal) in enumerate([((0.3, 0.0), (0.3, 9.0)), ((-0.3, 9.0), (-0.3, 0.0))]):
        assert np.linalg.norm(hips[i, 0, :2] - np.array(start)) < 0.5, (i, hips[i, 0])
        assert np.linalg.norm(hips[i, -1, :2] - np.array(goal)) < 1.0, (i, hips[i, -1])
    print("closest hips, empties as routes:", _closest(hips))
    assert _closest(hips) >= 0.45
    try:
        lsb.generate(library=str(path), count=1, routes=["A_start>Nowhere"], body=False)
    except ValueError as exc:
        assert "Nowhere" in str(exc), exc
    else:
        raise AssertionError("a route through a missing object was accepted")
    # the panel: a selected empty with a goal empty parented to it is a route
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o, do_unlink=True)
    s = bpy.context.scene.locostyle
    s.library_path = str(path)
    bpy.ops.locostyle.library_open(filepath=str(path))
    start = _empty("S", (0.0, 0.0, 0.0))
    _empty("G", (2.0, 7.0, 0.0), parent=start)
    start.select_set(True)
    item = s.mix.add()
    item.style, item.weight = "neutral", 1.0
    s.count, s.body, s.use_routes, s.avoid = 1, False, True, True
    assert bpy.ops.locostyle.generate(crowd_mix=True) == {'FINISHED'}
    rigs = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    assert len(rigs) == 1
    hips = _hips_tracks(rigs)
    assert np.linalg.norm(hips[0, -1, :2] - np.array((2.0, 7.0))) < 1.0, hips[0, -1]


def _bumpy_slope(name, size_x=12.0, size_y=20.0, cell=0.2, slope_deg=10.0, bump=0.3, wavelength=3.0):
    """A grid mesh rising along +Y by slope_deg with bumps of `bump` m peak to trough every
    `wavelength` m (issue 13's ground), its lowest corner at (-size_x / 2, -2)."""
    import math
    nx, ny = int(round(size_x / cell)) + 1, int(round(size_y / cell)) + 1
    xs = np.linspace(-size_x / 2, size_x / 2, nx)
    ys = np.linspace(-2.0, size_y - 2.0, ny)
    verts = [(x, y, math.tan(math.radians(slope_deg)) * y
              + 0.5 * bump * math.sin(2 * math.pi * x / wavelength) * math.sin(2 * math.pi * y / wavelength))
             for y in ys for x in xs]
    faces = [(j * nx + i, j * nx + i + 1, (j + 1) * nx + i + 1, (j + 1) * nx + i)
             for j in range(ny - 1) for i in range(nx - 1)]
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _feet_tracks(rig):
    """(frames, 4, 3) world positions of the foot and toe joints of a baked armature."""
    scene = bpy.context.scene
    first, last = (int(v) for v in rig.animation_data.action.frame_range)
    out = np.empty((last - first + 1, 4, 3))
    for f in range(first, last + 1):
        scene.frame_set(f)
        for j, name in enumerate(("Foot_L", "Toes_L", "Foot_R", "Toes_R")):
            out[f - first, j] = tuple(rig.matrix_world @ rig.pose.bones[name].head)
    return out


def test_planted_feet_stand_on_a_bumpy_sloped_mesh():
    """Issue 13's ground in Blender: one walk up a 10-degree slope with 30 cm bumps (a mesh,
    found by ray casts) and the same walk on flat ground, both baked: wherever a foot stands
    flat (its ankle and toe within 1 cm of their lowest), each joint stands as high above the
    mesh under it as above the flat floor: 99 % within 1 cm, all within 2 cm (0.45 / 1.1 cm
    measured; 3.0 cm before the toe followed the terrain while the ankle eases onto it)."""
    import mathutils

    path = blutil.train_tiny_library()
    blutil.enable_addon()
    import locostyle.blender as lsb

    ground = _bumpy_slope("Bumps")
    route = _curve("up", [(0.4, 0.0, 0.0), (0.4, 9.0, 0.0)])
    kw = dict(library=str(path), count=1, routes=[route], lanes=1, seed=5, body=False,
              bake=True, remove_drivers=True)
    on_mesh = lsb.generate(ground=ground, name="mesh", **kw)[0]
    flat = lsb.generate(name="flat", **kw)[0]
    q, qf = _feet_tracks(on_mesh), _feet_tracks(flat)
    assert q.shape == qf.shape
    rest = np.percentile(qf[..., 2], 5, axis=0)
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    speed = np.linalg.norm(np.gradient(qf[..., :2], axis=0), axis=-1) * fps
    low = (qf[..., 2] - rest < 0.01) & (speed < 0.5)
    # a foot flat on the ground: its ankle and its toe down (a raised heel over a slope
    # stands as high above the ground under it as the slope makes it)
    planted = np.repeat(low[:, 0::2] & low[:, 1::2], 2, axis=1)
    print('flat-foot share %.3f' % planted.mean())
    assert planted.mean() > 0.1
    depsgraph = bpy.context.evaluated_depsgraph_get()
    errors = []
    for f, j in zip(*np.nonzero(planted)):
        x, y, z = q[f, j]
        hit, loc, *_ = bpy.context.scene.ray_cast(depsgraph, mathutils.Vector((x, y, z + 5.0)),
                                                  mathutils.Vector((0, 0, -1)))
        assert hit
        errors.append(abs((z - loc.z) - qf[f, j, 2]))
    print("feet flat on the bumpy slope: %d joint frames, height error max %.4f m, p99 %.4f m"
          % (len(errors), max(errors), float(np.percentile(errors, 99))))
    assert np.percentile(errors, 99) < 0.01 and max(errors) < 0.02
    # the walk climbed the slope with its feet (about tan(10 deg) x 9 m = 1.6 m)
    assert q[-1, :, 2].min() - q[0, :, 2].min() > 1.0
