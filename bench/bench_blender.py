"""Blender-side benchmarks (run inside headless Blender):

    PYTHONPATH=addon blender -b --factory-startup --python-use-system-env \\
        --python bench/bench_blender.py -- [--import-frames 20000] [--count 100] [--frames 300] \\
        [--library LIB] [--skip-stock] [--skip-import] [--skip-crowd] [--json OUT]

1. BVH import of a 20,000-frame file: LocoStyle's importer (C reader + foreach_set
   keys) against Blender's stock importer (``io_anim_bvh``), whose file-mode bug
   (``open(path, 'rU')``, rejected by Python 3.11) is patched here, in the benchmark
   only.  Goal: ours >= 20x faster.
2. A crowd of 100 characters x 300 frames generated (the library's sampler), rigged
   and baked with our bake.  Goal: <= 60 s.

The long BVH is assembled in a temporary folder from ../shared/mocap walks (or the
bundled samples) and deleted afterwards; nothing is written to the repository.
"""
from __future__ import annotations

import argparse
import builtins
import glob
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))
MOCAP = Path(os.environ.get("LOCOSTYLE_MOCAP", ROOT.parent / "shared" / "mocap" / "bandai-namco-2"))


def log(msg: str) -> None:
    print(f"[bench] {msg}", flush=True)


def empty_scene() -> None:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import locostyle

    locostyle.register()


def long_bvh(path: Path, n_frames: int) -> str:
    """Concatenate clips of one skeleton into one BVH of ``n_frames`` frames."""
    from locostyle import bvh

    files = sorted(MOCAP.glob("dataset-2_walk_*.bvh")) if MOCAP.is_dir() else []
    source = "../shared/mocap walks"
    if not files:
        files, source = sorted((ROOT / "samples" / "bvh").glob("*.bvh")), "bundled samples"
    first = bvh.read(files[0])
    chunks, total = [], 0
    for f in files * 100:
        m = bvh.read(f)
        if m.joint_names != first.joint_names:
            continue
        chunks.append(np.array(m.values))
        total += m.n_frames
        if total >= n_frames:
            break
    values = np.concatenate(chunks)[:n_frames]
    motion = bvh.Motion.from_arrays(first.joint_names, first.parents, first.offsets, first.channels,
                                    first.frame_time, values, first.end_site_parents, first.end_site_offsets)
    bvh.write(path, motion)
    return source


def bench_ours(path: str, repeats: int = 3) -> dict:
    times = []
    for _ in range(repeats):
        empty_scene()
        t0 = time.perf_counter()
        assert bpy.ops.locostyle.import_bvh(filepath=path, units='CM') == {'FINISHED'}
        times.append(time.perf_counter() - t0)
    obj = bpy.context.view_layer.objects.active
    keys = sum(len(fc.keyframe_points) for fc in obj.animation_data.action.fcurves)
    from locostyle import bvh

    t0 = time.perf_counter()
    bvh.read(path)
    read_s = time.perf_counter() - t0
    return {"seconds": min(times), "all_seconds": times, "keys": keys, "read_seconds": read_s}


def bench_stock(path: str) -> dict:
    empty_scene()
    import addon_utils

    addon_utils.enable("io_anim_bvh", default_set=False)
    from io_anim_bvh import import_bvh as stock

    real_open = builtins.open

    def open_without_u(file, mode="r", *args, **kwargs):  # the benchmark-only patch
        return real_open(file, mode.replace("U", ""), *args, **kwargs)

    stock.open = open_without_u
    try:
        t0 = time.perf_counter()
        result = bpy.ops.import_anim.bvh(filepath=path, global_scale=0.01, use_fps_scale=False,
                                         update_scene_fps=True, update_scene_duration=True)
        seconds = time.perf_counter() - t0
    finally:
        del stock.open
    obj = bpy.context.view_layer.objects.active
    keys = sum(len(fc.keyframe_points) for fc in obj.animation_data.action.fcurves) if obj and obj.animation_data else 0
    return {"seconds": seconds, "result": sorted(result), "keys": keys}


def crowd_library(folder: Path, given: str | None) -> tuple[str, str]:
    if given:
        return given, "given"
    from locostyle import training

    samples = ROOT / "samples" / "bvh"
    lib = folder / "bench.lsl"
    # the paper's network sizes (so sampling costs what it will cost), very few epochs
    settings = training.TrainSettings.fast(epochs_ae=2, epochs_vae=2, epochs_style=2)
    t0 = time.perf_counter()
    training.train_library(sorted(samples.glob("*_walk_normal_*.bvh")), lib, settings=settings)
    training.add_style(lib, "proud", sorted(samples.glob("*_walk_proud_*.bvh")), settings=settings)
    log(f"trained a paper-size library (2 epochs) from the samples in {time.perf_counter() - t0:.1f} s")
    return str(lib), "paper sizes, 2 epochs, bundled samples"


def bench_crowd(library: str, count: int, frames: int) -> dict:
    empty_scene()
    import locostyle.blender as lsb
    from locostyle.blender import crowd as crowd_mod

    t0 = time.perf_counter()
    lib = crowd_mod.load_library(library)  # cached by path: generate() below reuses it
    load_s = time.perf_counter() - t0
    frame_time = lib.frame_time
    marks = {}

    def progress(stage, fraction):
        if stage.startswith("generating") and "first" not in marks:
            marks["first"] = time.perf_counter()
        if stage == "baking" and "bake" not in marks:
            marks["bake"] = time.perf_counter()

    t0 = time.perf_counter()
    rigs = lsb.generate(library=library, style={"neutral": 1.0, "proud": 1.0}, count=count, layout="GRID",
                        seed=1, duration=(frames - 1) * frame_time, spacing=1.2, body=True, bake=True,
                        remove_drivers=True, progress=progress)
    total = time.perf_counter() - t0
    scene = bpy.context.scene
    n_frames = scene.frame_end - scene.frame_start + 1
    bake_s = total - (marks.get("bake", t0 + total) - t0)
    return {"seconds": total, "library_load_seconds": load_s, "characters": len(rigs), "frames": n_frames,
            "bake_seconds": bake_s,
            "generate_and_rig_seconds": total - bake_s,
            "baked": sum(1 for r in rigs if r.animation_data and r.animation_data.action)}


def main() -> None:
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser()
    p.add_argument("--import-frames", type=int, default=20000)
    p.add_argument("--count", type=int, default=100)
    p.add_argument("--frames", type=int, default=300)
    p.add_argument("--library", default=None)
    p.add_argument("--skip-stock", action="store_true")
    p.add_argument("--skip-import", action="store_true")
    p.add_argument("--skip-crowd", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="locostyle_bench_"))
    results = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "blender": bpy.app.version_string}
    try:
        if not args.skip_import:
            path = tmp / "long.bvh"
            source = long_bvh(path, args.import_frames)
            size = path.stat().st_size / 1e6
            log(f"{args.import_frames}-frame BVH from {source}: {size:.1f} MB")
            ours = bench_ours(str(path))
            log(f"ours:  {ours['seconds']:.3f} s ({ours['keys']} keys; C read {ours['read_seconds']:.3f} s)")
            results["import"] = {"frames": args.import_frames, "mb": size, "source": source, "ours": ours}
            if not args.skip_stock:
                stock = bench_stock(str(path))
                log(f"stock: {stock['seconds']:.3f} s ({stock['keys']} keys)")
                results["import"]["stock"] = stock
                results["import"]["speedup"] = stock["seconds"] / ours["seconds"]
                log(f"speed-up {results['import']['speedup']:.1f}x (goal >= 20x)")
        if not args.skip_crowd:
            library, kind = crowd_library(tmp, args.library)
            crowd = bench_crowd(library, args.count, args.frames)
            crowd["library"] = kind
            log(f"crowd: {crowd['characters']} characters x {crowd['frames']} frames in {crowd['seconds']:.1f} s "
                f"(generate+rig {crowd['generate_and_rig_seconds']:.1f} s, bake {crowd['bake_seconds']:.1f} s; "
                f"goal <= 60 s; library loaded beforehand in {crowd['library_load_seconds']:.1f} s)")
            results["crowd"] = crowd
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=2))
    print(json.dumps(results, indent=2))


main()
