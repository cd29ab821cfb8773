"""``python3 -m locostyle farm ...``: plan a shot and style trainings, run them on Slurm,
follow, resubmit, cancel; and the worker-side steps the farm's jobs run.

  farm plan WORK --library LIB [--count N --style S --seed S --steps N ...] [--frames A-B]
            [--chunks N | --chunk-size N] [--engine E] [--resolution W H] [--samples N]
            [--train NAME=FILE[,FILE...]]... [--bake]
  farm slurm WORK [--partition P] [--sbatch-options "..."] [--cpus-per-task N] [--dry-run]
  farm status WORK [--json] [--wait] [--timeout S]
  farm resubmit WORK | farm cancel WORK
  worker side: farm task WORK train I | farm merge WORK | farm verify WORK [--chunk I]
               | farm check WORK | farm render WORK --chunk I
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import List, Optional

from . import farm
from .cli import _positive_int as _pos_int


def _frames(text: str):
    try:
        return farm.parse_frames(text)
    except farm.FarmError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    """The ``farm`` command's parser (sub-commands plan, slurm, status, resubmit, cancel
    and the worker-side task, merge, verify, check, render)."""
    p = argparse.ArgumentParser(prog="python3 -m locostyle farm",
                                description="Crowd shots and style training on a render farm "
                                            "(Slurm here; Flamenco through its job type).")
    sub = p.add_subparsers(dest="farm_command", metavar="FARM_COMMAND")
    sub.required = True

    pl = sub.add_parser("plan", help="plan a shot (bake once, render in chunks) and/or style trainings",
                        description="Write WORK/plan.json: the crowd's batch arguments, the frame "
                                    "chunks of the render tasks and one training task per style.")
    pl.add_argument("work", metavar="WORK", help="farm folder to create (shared by every node)")
    pl.add_argument("--library", required=True, metavar="LIB", help="style library file")
    g = pl.add_argument_group("the crowd (a shot is planned when --count is given)")
    g.add_argument("--count", type=_pos_int, help="characters in the crowd")
    g.add_argument("--style", default="neutral", help="a style or a mix 'proud:2,elderly:1'")
    g.add_argument("--seed", type=int, default=0, help="random seed of the crowd (default 0)")
    g.add_argument("--steps", type=_pos_int, default=10, help="steps per walk (default 10)")
    g.add_argument("--layout", default="GRID", choices=["LINE", "GRID", "RANDOM", "CURVE"])
    g.add_argument("--scene-file", metavar="FILE.blend", help="start from this .blend (ground, curves)")
    g.add_argument("--batch-arg", action="append", default=[], metavar="ARG",
                   help="one more 'batch' argument, repeatable (e.g. --batch-arg=--avoid)")
    g.add_argument("--frames", type=_frames, help="A-B: the frames to render (default: the baked "
                                                  "scene's range; needs --bake)")
    c = g.add_mutually_exclusive_group()
    c.add_argument("--chunks", type=_pos_int, help="render tasks (default 4)")
    c.add_argument("--chunk-size", type=_pos_int, help="frames per render task")
    g.add_argument("--engine", default="WORKBENCH", choices=["WORKBENCH", "EEVEE", "CYCLES"])
    g.add_argument("--resolution", type=_pos_int, nargs=2, default=(640, 360), metavar=("W", "H"),
                   help="pixels (default 640 360)")
    g.add_argument("--samples", type=_pos_int, default=16, help="Cycles samples per pixel (default 16)")
    g.add_argument("--threads", type=int, default=0,
                   help="render threads per task when run outside Slurm (0: all cores)")
    g.add_argument("--no-preview", action="store_true", help="no preview movie in the check step")
    g.add_argument("--bake", action="store_true", help="bake the crowd here now (the farm then only renders)")
    t = pl.add_argument_group("style training (one farm task per style, then one merge)")
    t.add_argument("--train", action="append", default=[], metavar="NAME=FILE[,FILE]",
                   help="a style to add to the library from example BVH files (repeatable)")
    t.add_argument("--train-epochs", type=_pos_int, help="CVAE epochs (default: the library's)")
    w = pl.add_argument_group("the workers")
    w.add_argument("--blender", default="blender", help="Blender on the workers (default blender)")
    w.add_argument("--addon-path", default=None, metavar="DIR",
                   help="the folder holding the locostyle package on the workers (default: this "
                        "one); '' when the add-on is installed in the workers' Blender")
    w.add_argument("--addon-module", default="locostyle",
                   help="the add-on's module name when installed (default locostyle)")
    w.add_argument("--python", default=None, help="Python on the workers (default: this one)")

    for name, helptext in (("slurm", "write the sbatch scripts and submit the plan's stages"),
                           ("resubmit", "resubmit the failed chunks and styles (and what depends on them)")):
        s = sub.add_parser(name, help=helptext, description=helptext)
        s.add_argument("work", metavar="WORK")
        s.add_argument("--partition", default=None, help="Slurm partition (default: the cluster's)")
        s.add_argument("--sbatch-options", default=None, metavar='"OPTS"',
                       help='more sbatch options for every job, e.g. "--time=2:00:00 --mem=8G"')
        s.add_argument("--cpus-per-task", type=_pos_int, default=None,
                       help="CPU cores per render task; Blender renders with as many threads (default 1)")
        if name == "slurm":
            s.add_argument("--dry-run", action="store_true", help="write the scripts, submit nothing")

    st = sub.add_parser("status", help="progress of the plan's jobs (scontrol) and of its files")
    st.add_argument("work", metavar="WORK")
    st.add_argument("--json", action="store_true", help="print JSON")
    st.add_argument("--wait", action="store_true", help="wait until nothing is queued or running")
    st.add_argument("--timeout", type=float, default=3600.0, help="seconds to --wait at most (default 3600)")
    ca = sub.add_parser("cancel", help="scancel the plan's jobs and remove half-written outputs")
    ca.add_argument("work", metavar="WORK")

    tk = sub.add_parser("task", help="(worker) run one training task")
    tk.add_argument("work", metavar="WORK")
    tk.add_argument("kind", choices=["train"])
    tk.add_argument("index", type=int)
    mg = sub.add_parser("merge", help="(worker) merge every trained style into the library, atomically")
    mg.add_argument("work", metavar="WORK")
    vf = sub.add_parser("verify", help="(worker) check the frames of one chunk or of the shot")
    vf.add_argument("work", metavar="WORK")
    vf.add_argument("--chunk", type=int, default=None)
    ck = sub.add_parser("check", help="(worker) the check step: every frame whole, then the preview")
    ck.add_argument("work", metavar="WORK")
    ck.add_argument("--no-preview", action="store_true")
    rn = sub.add_parser("render", help="render one chunk on this machine (what a render task runs)")
    rn.add_argument("work", metavar="WORK")
    rn.add_argument("--chunk", type=int, required=True)
    return p


def cmd_plan(args) -> int:
    if args.count is None and not args.train:
        raise farm.FarmError("nothing to plan: give --count N for a shot and/or --train NAME=FILES")
    if not os.path.isfile(args.library):
        raise farm.FarmError(f"style library '{args.library}' does not exist")
    shot_args = None
    if args.count is not None:
        shot_args = ["--count", str(args.count), "--style", args.style, "--seed", str(args.seed),
                     "--steps", str(args.steps), "--layout", args.layout]
        if args.scene_file:
            if not os.path.isfile(args.scene_file):
                raise farm.FarmError(f"--scene-file '{args.scene_file}' does not exist")
            shot_args += ["--scene-file", os.path.abspath(args.scene_file)]
        shot_args += args.batch_arg
        if args.frames is None and not args.bake:
            raise farm.FarmError("give --frames A-B (the frames to render), or --bake to bake here "
                                 "now and render the baked scene's frame range")
    if args.bake and args.train:
        raise farm.FarmError("--bake with --train: the crowd needs the merged styles; leave out --bake "
                             "and the farm bakes after the merge")
    addon = farm.default_addon_path() if args.addon_path is None else (args.addon_path or None)
    train = [farm.parse_train(t) for t in args.train]
    plan = farm.make_plan(args.work, args.library, shot_args=shot_args, frames=args.frames,
                          chunks=args.chunks, chunk_size=args.chunk_size, engine=args.engine,
                          resolution=tuple(args.resolution), samples=args.samples, train=train,
                          train_epochs=args.train_epochs, blender=args.blender, addon_path=addon,
                          addon_module=args.addon_module, python=args.python, threads=args.threads,
                          preview=not args.no_preview)
    os.makedirs(plan["work_dir"], exist_ok=True)
    if args.bake:
        summary = farm.bake_here(plan, os.path.join(plan["work_dir"], "logs", "bake_here.log"))
        print(f"baked {summary['characters']} characters into {summary['blend']}, frames "
              f"{summary['frame_start']}-{summary['frame_end']}")
        if args.frames:
            a, b = args.frames
            if a < summary["frame_start"] or b > summary["frame_end"]:
                print(f"note: --frames {a}-{b} reaches outside the scene's "
                      f"{summary['frame_start']}-{summary['frame_end']}")
    path = farm.save_plan(plan)
    print(f"wrote {path}")
    if plan["shot"]:
        print(f"  shot: frames {plan['shot']['frames'][0]}-{plan['shot']['frames'][1]} in "
              f"{len(plan['shot']['chunks'])} render tasks "
              + ", ".join(f"{a}-{b}" for a, b in plan["shot"]["chunks"]))
    if plan["training"]:
        print("  training: " + ", ".join(t["name"] for t in plan["training"]["tasks"])
              + f" into {plan['library']}")
    return 0


def _print_status(st: dict) -> None:
    print(f"state: {st['state']}")
    if st.get("frames"):
        print(f"frames: {st['frames']['whole']}/{st['frames']['total']} whole")
    for stage, s in st["stages"].items():
        parts = []
        for t in s["tasks"]:
            mark = "done" if t["done"] else t["state"].lower() + (f" ({t['reason']})" if t["reason"] not in ("", "None") else "")
            parts.append(f"{t['index']}: {mark}" if s["total"] > 1 else mark)
        print(f"  {stage:7s} {s['done']}/{s['total']}  " + "; ".join(parts))


def cmd_farm(args) -> int:
    from . import farm_frames, farm_slurm, farm_train

    c = args.farm_command
    if c == "plan":
        return cmd_plan(args)
    plan = farm.load_plan(args.work)
    if c == "slurm":
        if args.dry_run:
            for stage, path in farm_slurm.write_scripts(plan, args.cpus_per_task or 1).items():
                print(f"{stage}: {path}")
            return 0
        made = farm_slurm.submit(plan, args.partition, args.sbatch_options or "", args.cpus_per_task or 1)
        for m in made:
            print(f"submitted {m['stage']}: job {m['job_id']}"
                  + (f", tasks {','.join(map(str, m['indices']))}" if m["stage"] in ("train", "render") else ""))
        if not made:
            print("nothing to submit: every stage is done")
        return 0
    if c == "resubmit":
        made = farm_slurm.resubmit(plan, args.partition, args.sbatch_options, args.cpus_per_task)
        for m in made:
            print(f"resubmitted {m['stage']}: job {m['job_id']}, tasks {','.join(map(str, m['indices']))}")
        if not made:
            print("nothing to resubmit: every stage is done")
        return 0
    if c == "status":
        st = farm_slurm.wait(plan, args.timeout) if args.wait else farm_slurm.status(plan)
        if args.json:
            print(json.dumps(st, indent=1))
        else:
            _print_status(st)
        return 0 if st["state"] in ("done", "running") or not args.wait else 1
    if c == "cancel":
        ids = farm_slurm.cancel(plan)
        print(f"cancelled job(s) {', '.join(ids)}" if ids else "no job of this plan is known to Slurm")
        return 0
    if c == "task":
        out = farm_train.train_task(plan, args.index)
        print(f"trained style {plan['training']['tasks'][args.index]['name']} -> {out}")
        return 0
    if c == "merge":
        lib = farm_train.merge(plan)
        print(f"merged into {plan['library']}: styles {', '.join(lib.styles)}")
        return 0
    if c == "verify":
        frames = None if args.chunk is None else farm_frames.chunk_frames_of(plan, args.chunk)
        rep = farm_frames.verify(plan, frames)
        for f, why in sorted(rep["problems"].items()):
            print(f"frame {f}: {why} ({farm.frame_path(plan, f)})", file=sys.stderr)
        print(f"{len(rep['ok'])}/{rep['frames']} frames whole")
        return 0 if not rep["problems"] else 1
    if c == "check":
        rep = farm_frames.check(plan, preview=not args.no_preview,
                                log=os.path.join(plan["work_dir"], "logs", "preview.log"))
        print(f"{rep['whole']}/{rep['frames']} frames whole; preview {rep['preview'] or 'not written'}"
              + (f" ({rep['preview_error']})" if rep.get("preview_error") else ""))
        for f, why in rep["problems"].items():
            print(f"frame {f}: {why}", file=sys.stderr)
        return 0 if rep["complete"] else 1
    if c == "render":
        code = farm.run(farm.render_command(plan, args.chunk), plan)
        return code
    raise farm.FarmError(f"unknown farm command '{c}'")


def main(argv: Optional[List[str]] = None) -> int:
    """Run ``farm ...`` alone (tests); the package CLI calls ``cmd_farm``."""
    args = build_parser().parse_args(argv)
    return cmd_farm(args)
