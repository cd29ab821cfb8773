"""The quality ladder's last rung: positions baked onto armatures in Blender, read back
from a saved .blend (run inside Blender; bench/quality.py --blender drives it).

    blender -b --factory-startup --python-use-system-env --python bench/quality_blender.py -- \
        --library LIB --style STYLE --count 20 --steps 20 --out DIR [--path "x,z x,z ..."]

Generates ``count`` characters with ``locostyle.blender.generate`` (baked, drivers removed),
saves DIR/bake.blend, opens it again, reads the world head of every canonical bone on every
frame and writes each character as a position-channel BVH (DIR/bake_NNN.bvh) for the
evaluator.
"""
import argparse
import sys
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))
sys.path.insert(0, str(ROOT / "bench"))


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    ap = argparse.ArgumentParser()
    ap.add_argument("--library", required=True)
    ap.add_argument("--style", default="neutral")
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--action", default="walk")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    import locostyle.blender as lsb
    from locostyle import skeleton as sk
    from locostyle.blender.armature import to_y_up
    from quality import positions_bvh

    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rigs = lsb.generate(library=a.library, style=a.style, count=a.count, layout="LINE",
                        spacing=2.0, seed=a.seed, steps=a.steps, body=False, bake=True,
                        remove_drivers=True, action=a.action)
    names = [r.name for r in rigs]
    blend = out / "bake.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    scene = bpy.context.scene
    fps = scene.render.fps / scene.render.fps_base
    for k, name in enumerate(names):
        obj = bpy.data.objects[name]
        act = obj.animation_data.action
        f0, f1 = (int(round(v)) for v in act.frame_range)
        frames = []
        for f in range(f0, f1 + 1):
            scene.frame_set(f)
            mw = obj.matrix_world
            frames.append([tuple(mw @ obj.pose.bones[j].head) for j in sk.CANONICAL_JOINTS])
        pos = to_y_up(np.asarray(frames))
        positions_bvh(out / f"bake_{k:03d}.bvh", pos, 1.0 / fps)
    print(f"QUALITY_BLENDER wrote {len(names)} characters to {out}")


main()
