"""Crowd scale in Blender (issue 13): N characters on two head-on routes, planned together,
baked, saved; then the time to open the .blend in a fresh Blender.

    blender -b --factory-startup --python-use-system-env --python bench/crowd_blender.py -- \\
        --library LIB --count 50 --out /tmp/crowd.blend
(then: ``blender -b /tmp/crowd.blend --python-expr "import bpy"`` is timed by bench/crowd.py's
caller, or run with --open to time it here in a subprocess)."""
import argparse
import json
import subprocess
import sys
import time

import bpy


def curve(name, pts):
    data = bpy.data.curves.new(name, 'CURVE')
    data.dimensions = '3D'
    sp = data.splines.new('POLY')
    sp.points.add(len(pts) - 1)
    for p, co in zip(sp.points, pts):
        p.co = (*co, 1.0)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", required=True)
    ap.add_argument("--count", type=int, default=50, help="characters per route (two routes)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--no-avoid", action="store_true")
    args = ap.parse_args(argv)
    import locostyle.blender as lsb
    lsb.register()
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o, do_unlink=True)
    a = curve("north", [(0.0, 0.0, 0.0), (0.0, 20.0, 0.0)])
    b = curve("south", [(0.6, 20.0, 0.0), (0.6, 0.0, 0.0)])
    t0 = time.perf_counter()
    rigs = lsb.generate(library=args.library, count=args.count, routes=[a, b], lanes=5, spacing=1.1,
                        avoid=not args.no_avoid, body=True, bake=True, remove_drivers=True, seed=1)
    t1 = time.perf_counter()
    bpy.ops.wm.save_as_mainfile(filepath=args.out)
    t2 = time.perf_counter()
    cmd = [bpy.app.binary_path, "-b", "--factory-startup", args.out, "--python-expr", "import bpy"]
    t3 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True)
    t4 = time.perf_counter()
    res = {"characters": len(rigs), "generate_plan_bake_s": t1 - t0, "save_s": t2 - t1,
           "open_in_fresh_blender_s": t4 - t3, "frames": [bpy.context.scene.frame_start, bpy.context.scene.frame_end]}
    print("CROWD_BLENDER " + json.dumps(res))


main()
