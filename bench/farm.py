"""Render-farm overhead (issue 14): one crowd shot rendered in chunks as a Slurm job
array on a private one-node cluster (tests/slurm_cluster.py, this machine's cores)
against one Blender rendering the same .blend in one process.

    /usr/bin/python3 bench/farm.py [--characters 100] [--frames 120] [--chunks 4]
        [--engine CYCLES] [--samples 16] [--resolution 480 270] [--rounds 2] [--json OUT]

The crowd is baked once (``farm plan --bake``: not timed, it is the same work for both);
then, ``--rounds`` times back to back (single then farm, the next round farm then
single: the other users' load drifts), the single render (``blender -b shot.blend -t
CORES -a``) and the farm's render array plus its check step (``farm slurm``: 4 tasks of
--cpus-per-task CORES, so one task at a time with the same threads as the single render;
``--cpus-per-task 1`` runs CORES tasks side by side) are timed by the wall clock from
submission to the last frame, and by CPU time (user + system: the single Blender's
rusage, the render tasks' ``times`` at the end of their logs), which the other users'
load disturbs far less.  Overhead = farm / single - 1.  The library is a tiny one trained from the bundled samples (the
render cost does not depend on the library's quality).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))
sys.path.insert(0, str(ROOT / "tests"))

from slurm_cluster import PrivateCluster  # noqa: E402


def sh(argv, env=None, **kw):
    proc = subprocess.run([str(a) for a in argv], capture_output=True, text=True, env=env, **kw)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(map(str, argv))} failed: {(proc.stdout + proc.stderr)[-3000:]}")
    return proc.stdout


def task_cpu(log: Path):
    """CPU seconds (user + system) of a render task's commands: the last line of
    its log, printed by bash's ``times`` (the scripts' EXIT trap); None without it."""
    import re

    lines = [ln for ln in log.read_text(errors="replace").splitlines() if ln.strip()]
    m = re.fullmatch(r"(\d+)m([\d.]+)s (\d+)m([\d.]+)s", lines[-1].strip()) if lines else None
    if not m:
        return None
    a, b, c, d = m.groups()
    return 60 * int(a) + float(b) + 60 * int(c) + float(d)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--characters", type=int, default=100)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--chunks", type=int, default=4)
    ap.add_argument("--engine", default="CYCLES")
    ap.add_argument("--samples", type=int, default=16)
    ap.add_argument("--resolution", type=int, nargs=2, default=(480, 270))
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--cpus-per-task", type=int, default=0, help="0: all cores (one task at a time)")
    ap.add_argument("--poll", type=float, default=3.0, help="seconds between status polls (default 3)")
    ap.add_argument("--keep", default=None, help="work in this folder and keep it")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args()
    cores = os.cpu_count() or 1
    cpt = args.cpus_per_task or cores
    folder = Path(args.keep or tempfile.mkdtemp(prefix="ls_bench_farm_"))
    folder.mkdir(parents=True, exist_ok=True)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    py = sys.executable

    from locostyle import farm, farm_slurm, training

    lib = folder / "tiny.lsl"
    if not lib.is_file():
        st = training.TrainSettings.tiny()
        samples = ROOT / "samples" / "bvh"
        training.train_library(sorted(samples.glob("*_walk_normal_*.bvh"))[:8], lib, settings=st)
        for style in ("old", "proud", "tired"):
            training.add_style(lib, style, sorted(samples.glob(f"*_walk_{style}_*.bvh")), settings=st)
    work = folder / "shot"
    if not (work / "shot.blend").is_file():
        t0 = time.perf_counter()
        sh([py, "-m", "locostyle", "farm", "plan", work, "--library", lib, "--count", args.characters,
            "--style", "old:1,proud:1,tired:1,neutral:1", "--steps", 14, "--seed", 1,
            "--frames", f"1-{args.frames}", "--chunks", args.chunks, "--engine", args.engine,
            "--samples", args.samples, "--resolution", *args.resolution, "--bake"], env=env)
        print(f"baked {args.characters} characters in {time.perf_counter() - t0:.1f} s", flush=True)
    plan = farm.load_plan(str(work))
    summary = farm.read_summary(plan)
    assert summary["frame_end"] >= args.frames, f"the walks are too short: {summary}"

    single_times, single_cpus, farm_times, task_rows = [], [], [], []
    with PrivateCluster(folder / "cluster") as cluster:
        env["SLURM_CONF"] = str(cluster.conf)
        os.environ["SLURM_CONF"] = str(cluster.conf)
        ref = folder / "single"

        def run_single(r):
            shutil.rmtree(ref, ignore_errors=True)
            load = os.getloadavg()[0]
            ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t0 = time.perf_counter()
            sh([plan["blender"], "-b", "--factory-startup", plan["shot"]["blend"], "-o", ref / "frame_####",
                "-F", "PNG", "-x", "1", "-t", cores, "-s", 1, "-e", args.frames, "-a"], timeout=7200)
            single = time.perf_counter() - t0
            ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
            single_times.append(single)
            single_cpus.append(cpu)
            print(f"round {r + 1}: single process {single:.1f} s, CPU {cpu:.1f} s "
                  f"(load before {load:.2f})", flush=True)

        def run_farm(r):
            # the render array + the check, from the submission to the last frame / the check's end
            shutil.rmtree(plan["shot"]["output_dir"], ignore_errors=True)
            for name in ("check.json", "preview.mp4", "slurm.json"):
                if (work / name).exists():
                    (work / name).unlink()
            load = os.getloadavg()[0]
            t0, t0_wall = time.perf_counter(), time.time()
            made = farm_slurm.submit(plan, cpus_per_task=cpt)
            render_id = next(m["job_id"] for m in made if m["stage"] == "render")
            while True:
                # slow polling: one status() costs about 50 ms of CPU (scontrol), which a
                # 0.2 s poll took from the renders (measured: about +10 % wall on 2 cores)
                time.sleep(args.poll)
                st = farm_slurm.status(plan)
                if not any(t["active"] for s in st["stages"].values() for t in s["tasks"]):
                    break
            total = time.perf_counter() - t0
            # the last frame's write time: exact, whatever the polling interval
            render_done = max(os.path.getmtime(farm.frame_path(plan, f)) for f in farm.all_frames(plan)) - t0_wall
            assert st["state"] == "done", st
            tasks = farm_slurm.job_tasks(render_id)
            farm_cpu = 0.0
            for k in sorted(tasks):
                info = sh(["scontrol", "show", "job", "-o", tasks[k]["job"]], env=env)
                fields = dict(t.split("=", 1) for t in info.split() if "=" in t)
                cpu = task_cpu(work / "logs" / f"render_{render_id}_{k}.log")
                farm_cpu += cpu or 0.0
                task_rows.append({"round": r + 1, "task": k, "run": fields.get("RunTime"), "cpu_s": cpu})
            farm_times.append({"render": render_done, "with_check": total, "cpu": farm_cpu})
            print(f"round {r + 1}: farm {render_done:.1f} s to the last frame, {total:.1f} s with the "
                  f"check and preview, CPU {farm_cpu:.1f} s (load before {load:.2f})", flush=True)

        for r in range(args.rounds):
            # alternate which goes first: the other users' load drifts within a round
            for step in ((run_single, run_farm) if r % 2 == 0 else (run_farm, run_single)):
                step(r)
            print(f"round {r + 1}: overhead wall {100 * (farm_times[-1]['render'] / single_times[-1] - 1):+.1f} %, "
                  f"CPU {100 * (farm_times[-1]['cpu'] / single_cpus[-1] - 1):+.1f} %", flush=True)
            # the farm's frames are the single render's frames
            from PIL import Image
            import numpy as np
            for f in (1, args.frames // 2, args.frames):
                a = np.asarray(Image.open(farm.frame_path(plan, f)))
                b = np.asarray(Image.open(ref / f"frame_{f:04d}.png"))
                assert np.array_equal(a, b), f"frame {f} differs between the farm and the single render"
    best_single = min(single_times)
    best_farm = min(t["render"] for t in farm_times)
    res = {"characters": summary["characters"], "frames": args.frames, "chunks": args.chunks,
           "engine": args.engine, "samples": args.samples, "resolution": list(args.resolution),
           "cores": cores, "cpus_per_task": cpt, "single_s": single_times, "single_cpu_s": single_cpus,
           "farm": farm_times,
           "tasks": task_rows, "overhead_best": best_farm / best_single - 1,
           "overhead_mean": (sum(t["render"] for t in farm_times) / len(farm_times))
           / (sum(single_times) / len(single_times)) - 1,
           "overhead_cpu_mean": sum(t["cpu"] for t in farm_times) / sum(single_cpus) - 1,
           "per_frame_s": best_single / args.frames, "date": time.strftime("%Y-%m-%d")}
    print(json.dumps(res, indent=1))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=1))
    if not args.keep:
        shutil.rmtree(folder, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
