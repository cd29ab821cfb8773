#!/usr/bin/env python3
"""Lean library files against the full-precision one: sizes, load times, evaluator figures.

    /usr/bin/python3 bench/lean.py --library FULL.lib [--variants fp32,fp16,bf16]
        [--walks 20] [--steps 20] [--work DIR] [--json OUT.json] [--blender]

Writes each variant with ``Library.save(weights=...)`` (library format 3: styles as their
composed sampling decoders) from FULL (any readable format), then for FULL and every
variant: the bytes per part (``Library.sizes``), the load time in a fresh process (median
of 5; with ``--blender`` also inside headless Blender), and for neutral and every style
``walks`` exported walks of ``steps`` steps (the same seeds for every variant) judged by
../shared/eval/evaluate.py (bench/quality.py's ``evaluate``: FD, planted share, skate,
classification, ...). The figures of a variant are compared with FULL's.
"""
from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))
sys.path.insert(0, str(ROOT / "bench"))

from locostyle.library import Library  # noqa: E402
import quality  # noqa: E402

#: the figures compared (evaluate's keys) and whether they are the relative-5 % kind
KEYS = ("fd", "contact", "skate", "target_frac", "jerk", "diversity")

LOAD_SNIPPET = ("import sys, time; sys.path.insert(0, {addon!r}); "
                "from locostyle.library import Library; t0 = time.perf_counter(); "
                "Library.load({path!r}); print('LOAD', time.perf_counter() - t0)")
#: in Blender: the add-on's own loader (what its Library panel and generate() call)
BLENDER_SNIPPET = ("import sys, time; sys.path.insert(0, {addon!r}); "
                   "from locostyle.blender import crowd; t0 = time.perf_counter(); "
                   "crowd.load_library({path!r}); print('LOAD', time.perf_counter() - t0)")


def load_seconds(path: Path, repeats: int = 5, blender: bool = False) -> float:
    """Median seconds of ``Library.load`` in a fresh process (python3, or headless Blender)."""
    code = (BLENDER_SNIPPET if blender else LOAD_SNIPPET).format(addon=str(ROOT / "addon"), path=str(path))
    times = []
    for _ in range(repeats):
        if blender:
            cmd = [shutil.which("blender") or "blender", "-b", "--factory-startup",
                   "--python-use-system-env", "--python-expr", code]
        else:
            cmd = ["/usr/bin/python3", "-c", code]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
        times.append(float(next(line for line in out.splitlines() if line.startswith("LOAD")).split()[1]))
    return float(np.median(times))


def judge(lib: Library, work: Path, walks: int, steps: int) -> dict:
    """Evaluator figures of neutral and every style (exported BVH, seeds 1000...)."""
    res = {}
    for style in lib.styles:
        target = "normal" if style == "neutral" else style
        examples = [] if style == "neutral" else [quality.MOCAP / f"dataset-2_walk_{style}_001.bvh"]
        t0 = time.perf_counter()
        gens = quality.generated(lib, style, walks, steps)
        secs = time.perf_counter() - t0
        folder = quality.write_set(work / style, [(g.positions, g.frame_time) for g in gens],
                                   "export", lib.skeleton)
        r = quality.evaluate(folder, target, [e for e in examples if e.exists()])
        r["sampling_seconds"] = secs
        res[style] = r
        print(f"  {style:9s} {quality.fmt(r)}", flush=True)
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--library", required=True)
    ap.add_argument("--variants", default="fp32,fp16,bf16")
    ap.add_argument("--walks", type=int, default=20)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--work", default="/tmp/locostyle-lean")
    ap.add_argument("--json")
    ap.add_argument("--blender", action="store_true", help="also time loading in headless Blender")
    ap.add_argument("--load-only", action="store_true", help="sizes and load times, no evaluation")
    ap.add_argument("--repeats", type=int, default=5, help="fresh processes per load time (median)")
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    full = Library.load(args.library)
    paths = {"full": Path(args.library)}
    for w in args.variants.split(","):
        p = work / f"lean_{w}.lib"
        t0 = time.perf_counter()
        full.save(p, weights=w)
        full = Library.load(args.library)   # save() changes the in-memory weights setting
        print(f"wrote {p} in {time.perf_counter() - t0:.1f} s", flush=True)
        paths[w] = p
    out = {"library": args.library, "walks": args.walks, "steps": args.steps, "variants": {}}
    for name, p in paths.items():
        lib = Library.load(p)
        v = {"path": str(p), "version": lib.version, "weights": lib.weights, "sizes": lib.sizes(),
             "load_cli_s": load_seconds(p, args.repeats)}
        if args.blender and shutil.which("blender"):
            v["load_blender_s"] = load_seconds(p, repeats=args.repeats, blender=True)
        print(f"{name}: {v['sizes']['file'] / 1e6:.1f} MB, load {v['load_cli_s']:.3f} s"
              + (f", in Blender {v['load_blender_s']:.3f} s" if "load_blender_s" in v else ""), flush=True)
        out["variants"][name] = v
        if not args.load_only:
            v["figures"] = judge(lib, work / name, args.walks, args.steps)
    if args.load_only:
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
        return 0
    ref = out["variants"]["full"]["figures"]
    print("\nrelative difference to the full library (max over neutral and styles):")
    for name, v in out["variants"].items():
        if name == "full":
            continue
        diffs = {k: max(abs(v["figures"][s][k] - ref[s][k]) / max(abs(ref[s][k]), 1e-9) for s in ref)
                 for k in KEYS}
        v["max_relative_difference"] = diffs
        print(f"  {name}: " + ", ".join(f"{k} {100 * d:.2f} %" for k, d in diffs.items()))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
