"""Crowd scale in Blender (issue 13): N characters on two head-on routes (or, with
``--scale N``, N characters each from a start to a goal empty, the scene of
``bench/crowd.py --scenario scale``), planned together, baked, saved; then the time to open
the .blend in a fresh Blender.

    blender -b --factory-startup --python-use-system-env --python bench/crowd_blender.py -- \\
        --library LIB --count 50 --out /tmp/crowd.blend
    blender -b --factory-startup --python-use-system-env --python bench/crowd_blender.py -- \\
        --library LIB --scale 1000 --out /tmp/crowd1000.blend
The opening is timed here, in a fresh Blender run as a subprocess
(``blender -b --factory-startup OUT --python-expr "import bpy"``)."""
import argparse
import json
import os
import resource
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


def scale_routes(n, seed=0, size=60.0):
    """n (start, goal) empty pairs: bench/crowd.py's scale scene (a grid over `size` metres,
    each goal 9 m away in a random direction), in Blender's axes (core x, z -> X, -Y)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from crowd import scale_pairs
    out = []
    for i, (a, b) in enumerate(scale_pairs(n, seed, size)):
        pair = []
        for tag, p in (("S", a), ("G", b)):
            e = bpy.data.objects.new(f"{tag}{i:04d}", None)
            e.location = (float(p[0]), float(-p[1]), 0.0)
            bpy.context.scene.collection.objects.link(e)
            pair.append(e)
        out.append(pair)
    return out


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", required=True)
    ap.add_argument("--count", type=int, default=50, help="characters per route (two routes)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--no-avoid", action="store_true")
    ap.add_argument("--scale", type=int, default=0,
                    help="N characters to random goals 9 m away (bench/crowd.py's scale scene)")
    ap.add_argument("--no-body", action="store_true")
    args = ap.parse_args(argv)
    import locostyle.blender as lsb
    lsb.register()
    for o in list(bpy.data.objects):
        bpy.data.objects.remove(o, do_unlink=True)
    phases = {}

    def progress(message, fraction):
        phases.setdefault(message.split()[0], time.perf_counter())

    if args.scale:
        routes, count, lanes = scale_routes(args.scale), 1, 1
    else:
        routes = [curve("north", [(0.0, 0.0, 0.0), (0.0, 20.0, 0.0)]),
                  curve("south", [(0.6, 20.0, 0.0), (0.6, 0.0, 0.0)])]
        count, lanes = args.count, 5
    t0 = time.perf_counter()
    rigs = lsb.generate(library=args.library, count=count, routes=routes, lanes=lanes, spacing=1.1,
                        avoid=not args.no_avoid, body=not args.no_body, bake=True,
                        remove_drivers=True, seed=1, progress=progress)
    t1 = time.perf_counter()
    bpy.ops.wm.save_as_mainfile(filepath=args.out)
    t2 = time.perf_counter()
    cmd = [bpy.app.binary_path, "-b", "--factory-startup", args.out, "--python-expr", "import bpy"]
    t3 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True)
    t4 = time.perf_counter()
    marks = sorted((t, name) for name, t in phases.items())
    res = {"characters": len(rigs), "generate_plan_bake_s": t1 - t0, "save_s": t2 - t1,
           "phases_s": {name: round(t - t0, 2) for t, name in marks},
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "open_in_fresh_blender_s": t4 - t3, "frames": [bpy.context.scene.frame_start, bpy.context.scene.frame_end]}
    print("CROWD_BLENDER " + json.dumps(res))


main()
