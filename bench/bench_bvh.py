"""Benchmark the BVH reader, writer and forward kinematics on the real capture.

    PYTHONPATH=addon /usr/bin/python3 bench/bench_bvh.py [--repeat 2] [--mocap DIR]

Parse speed: every .bvh of ../shared/mocap/bandai-namco-2 (778 files) read with
locostyle.bvh.read, one thread, files already in the page cache (one warm-up
pass), best of --repeat passes; MB/s counts file bytes. FK throughput: positions()
of every file, reported as frames x joints per second. Write speed: bvh.write of
every file to a temporary folder (precision 6).
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import bvh  # noqa: E402

DEFAULT_MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-2"


CPU = {}  # name -> best process CPU seconds (the machine is shared: wall time includes waiting)


def best_of(repeat: int, fn, name: str = ""):
    """Run fn() `repeat` times; return (best wall seconds, its result) and record the
    best CPU seconds (time.process_time: this one thread's work) under name."""
    best, best_cpu, result = float("inf"), float("inf"), None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        result = fn()
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        best, best_cpu = min(best, dt), min(best_cpu, dc)
    CPU[name] = best_cpu
    return best, result


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mocap", type=Path, default=Path(os.environ.get("LOCOSTYLE_MOCAP",
                                                                      DEFAULT_MOCAP)))
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    files = sorted(args.mocap.glob("*.bvh"))
    if not files:
        print(f"no .bvh files in {args.mocap}", file=sys.stderr)
        return 1
    nbytes = sum(f.stat().st_size for f in files)
    for f in files:  # warm the page cache
        f.read_bytes()

    def parse_all():
        return [bvh.read(f) for f in files]

    t_parse, motions = best_of(args.repeat, parse_all, "parse")
    frames = sum(m.n_frames for m in motions)
    joint_frames = sum(m.n_frames * m.n_joints for m in motions)

    def fk_all():
        for m in motions:
            m.positions()

    t_fk, _ = best_of(args.repeat, fk_all, "fk")

    def fk_end_sites():
        for m in motions:
            m.positions(end_sites=True)

    t_fk_e, _ = best_of(args.repeat, fk_end_sites, "fk_e")

    with tempfile.TemporaryDirectory() as tmp:
        out = [Path(tmp) / f.name for f in files]

        def write_all():
            for m, o in zip(motions, out):
                bvh.write(o, m, precision=6)

        t_write, _ = best_of(args.repeat, write_all, "write")
        written = sum(o.stat().st_size for o in out)

    points_e = sum(m.n_frames * (m.n_joints + m.n_end_sites) for m in motions)
    print(f"machine: {platform.platform()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}")
    print(f"files: {len(files)}, {nbytes / 1e6:.1f} MB, {frames} frames, "
          f"{motions[0].n_joints} joints x {motions[0].n_channels} channels")
    try:
        print(f"load average: {os.getloadavg()[0]:.1f} (1 min)")
    except OSError:
        pass
    c = CPU
    print(f"parse (bvh.read, 1 thread, best of {args.repeat}): wall {t_parse:.3f} s = "
          f"{nbytes / 1e6 / t_parse:.0f} MB/s, {frames / t_parse:,.0f} frames/s | "
          f"cpu {c['parse']:.3f} s = {nbytes / 1e6 / c['parse']:.0f} MB/s, "
          f"{frames / c['parse']:,.0f} frames/s")
    print(f"FK positions(): wall {t_fk:.3f} s = {joint_frames / t_fk / 1e6:.1f} M joint-frames/s "
          f"| cpu {c['fk']:.3f} s = {joint_frames / c['fk'] / 1e6:.1f} M joint-frames/s "
          f"({frames / c['fk']:,.0f} frames/s)")
    print(f"FK positions(end_sites=True): wall {t_fk_e:.3f} s = "
          f"{points_e / t_fk_e / 1e6:.1f} M point-frames/s | cpu {c['fk_e']:.3f} s = "
          f"{points_e / c['fk_e'] / 1e6:.1f} M point-frames/s")
    print(f"write (bvh.write, precision 6, atomic with fsync): wall {t_write:.3f} s = "
          f"{written / 1e6 / t_write:.0f} MB/s, {frames / t_write:,.0f} frames/s | "
          f"cpu {c['write']:.3f} s = {written / 1e6 / c['write']:.0f} MB/s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
