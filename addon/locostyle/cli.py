"""The command line: ``python3 -m locostyle <command> ...`` (PYTHONPATH=addon or installed).

Commands (other tools rely on these names):

  train      --data DIR_OR_FILES... [--action walk] [--style-filter normal]
             [--epochs-ae N] [--epochs N] --out LIB
  add-style  LIB --name NAME --examples FILE.bvh [FILE.bvh ...] [--alpha A] [--epochs N]
  sample     LIB --style NAME --steps N --count K --seed S --out DIR
             [--path "x,z x,z ..."] [--positions]
  info       LIB
  segment    FILE.bvh
  evaluate   DIR --reference FILES... [--library LIB] [--json]
  farm       plan|slurm|status|resubmit|cancel ... (render farms; see farm --help)

Exit codes: 0 success, 1 an error (the message names the file or value), 2 bad
arguments (argparse), 130 cancelled with Ctrl-C (a library being written is left as
it was).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import List, Optional

EXIT_ERROR = 1
EXIT_CANCELLED = 130


class CLIError(Exception):
    """A user-facing error: printed without a traceback, exit code 1."""


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {v}")
    return v


def _nonneg_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got '{text}'") from None
    if not v >= 0:
        raise argparse.ArgumentTypeError(f"expected a number >= 0, got {v}")
    return v


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got '{text}'") from None


class _ProgressPrinter:
    """Prints training progress to stderr (one line per stage step, at most ~2 per second)."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.last = 0.0
        self.tty = sys.stderr.isatty()

    def __call__(self, stage: str, fraction: float, message: str) -> bool:
        if self.quiet:
            return False
        now = time.perf_counter()
        final = "done" in message
        if final or now - self.last >= 0.5:
            self.last = now
            end = "\n" if (final or not self.tty) else "\r"
            sys.stderr.write(message.ljust(100)[:160] + end)
            sys.stderr.flush()
        return False


EVALUATE_FIGURES = """\
figures (the definitions of ../shared/eval/metrics.py, re-implemented in locostyle):
  Each file is read with locostyle's BVH reader, mapped onto the 21 canonical joints,
  converted to centimetres, Y up, and resampled to 30 fps. The foot joints Foot_L, Toes_L,
  Foot_R and Toes_R are tested each on its own: a joint is in contact when it is less than
  3 cm above its own floor (the 2nd percentile of its height over the clip) and its
  horizontal speed (central difference) is below 50 cm/s.
  contact share       fraction of foot-joint frames in contact (real walks ~0.5, runs ~0.25)
  skate speed         mean horizontal speed of the joints in contact, cm/s (walks ~9, runs ~15)
  contacts >10 cm/s   fraction of contact frames sliding faster than 10 cm/s (walks ~0.3)
  slowest-foot speed  mean over frames of the slowest foot joint's speed, cm/s; no contact
                      test, so it also catches a foot sliding faster than 50 cm/s (walks ~5)
  bone length CV      per bone, std / mean of its length over frames, %; the max over the
                      20 bones per file, averaged over files (~0 for a rotation-only BVH)
  jerk                mean joint jerk magnitude (third difference x 30^3), m/s^3, over all
                      joints and frames (real walks ~130; depends on style and speed)
  diversity           mean pairwise RMS distance of instances of the same primitive, cm
  Gram distance       relative Frobenius distance of the mean Gram matrices, generated from
                      reference (the library's conv features with --library, else frames)
  A set pools the contact figures over all its contact frames and the slowest-foot speed
  and jerk over all its frames (as ../shared/eval does).
"""

PHYSICAL_ROWS = (("contact_frac", "contact share", "{:12.3f}"),
                 ("skate_speed_cm_s", "skate speed (cm/s)", "{:12.2f}"),
                 ("skate_frac", "contacts >10 cm/s", "{:12.3f}"),
                 ("anchor_speed_cm_s", "slowest-foot speed (cm/s)", "{:12.2f}"),
                 ("bone_cv_max_pct", "bone length CV max (%)", "{:12.4f}"),
                 ("jerk_m_s3", "jerk (m/s^3)", "{:12.1f}"))


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python3 -m locostyle",
        description="LocoStyle: learn stylistic locomotion from BVH files (Du et al. 2019 CVAE) "
                    "and generate new walks as BVH.")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    t = sub.add_parser("train", help="train a neutral style library from BVH files",
                       description="Train a neutral style library: conv autoencoder, one VAE per "
                                   "motion primitive, durations and the motion graph.")
    t.add_argument("--data", nargs="+", required=True, metavar="DIR_OR_FILE",
                   help="BVH files and/or folders of BVH files")
    t.add_argument("--action", default="walk", choices=["walk", "run"],
                   help="which action to learn (default walk)")
    t.add_argument("--style-filter", default="normal", metavar="STYLE",
                   help="keep only files of this style (mocap naming dataset-2_{content}_{style}_"
                        "{id}.bvh; default normal; '' keeps all)")
    t.add_argument("--epochs-ae", type=_positive_int, metavar="N",
                   help="autoencoder epochs (default: from the preset)")
    t.add_argument("--epochs", type=_positive_int, metavar="N",
                   help="VAE epochs per primitive (default: from the preset)")
    t.add_argument("--preset", choices=["default", "paper", "fast", "small", "tiny"],
                   default="default",
                   help="sizes and schedule: default (the paper's network sizes with the "
                        "schedule that measured best, minutes), paper (Du et al. 2019's own "
                        "schedule: hours, under-trained on small data), fast (a shorter "
                        "schedule), small (smaller networks, a minute or two; the demo), "
                        "tiny (seconds; for tests)")
    t.add_argument("--threads", type=_positive_int, default=1, help="BLAS threads (default 1)")
    t.add_argument("--precision", choices=["auto", "fp32", "bf16"], default="auto",
                   help="VAE products: auto (bf16 where the CPU has AVX512-BF16 and 1 thread), "
                        "fp32 or bf16 (default auto)")
    t.add_argument("--seed", type=_int, default=0, help="random seed (default 0)")
    t.add_argument("--weights", choices=["fp16", "bf16", "fp32"], default="fp16",
                   help="how the file stores the weights (float32 in memory either way; "
                        "default fp16: half the size, the same motion within noise)")
    t.add_argument("--out", required=True, metavar="LIB", help="library file to write")
    t.add_argument("--quiet", action="store_true", help="no progress output")

    a = sub.add_parser("add-style", help="add a style to a library from example BVH files",
                       description="Learn a style from one or a few example files: one CVAE per "
                                   "primitive; the rest of the library is not retrained.")
    a.add_argument("library", metavar="LIB")
    a.add_argument("--name", required=True, help="style name")
    a.add_argument("--examples", nargs="+", required=True, metavar="FILE.bvh",
                   help="example BVH file(s) of the style")
    a.add_argument("--alpha", type=_nonneg_float, help="style loss weight (default: the library's)")
    a.add_argument("--epochs", type=_positive_int, help="CVAE epochs (default: the library's)")
    a.add_argument("--threads", type=_positive_int, default=None, help="BLAS threads")
    a.add_argument("--precision", choices=["auto", "fp32", "bf16"], default=None,
                   help="CVAE products (default: the library's setting)")
    a.add_argument("--quiet", action="store_true", help="no progress output")

    s = sub.add_parser("sample", help="generate walks as BVH files",
                       description="Generate K motions of a style: a walk through the motion "
                                   "graph from standing to standing (N steps or along a path). "
                                   "Each BVH file written is read back and measured as "
                                   "../shared/eval defines it (see 'evaluate --help'): contact = "
                                   "share of foot-joint frames in contact, skate = mean speed of "
                                   "the joints in contact (cm/s), jerk = mean joint jerk (m/s^3); "
                                   "then the BVH fit error (the file's joints against the "
                                   "generated ones).")
    s.add_argument("library", metavar="LIB")
    s.add_argument("--style", default="neutral", help="style name (default neutral)")
    s.add_argument("--steps", type=_positive_int, default=10,
                   help="primitives per walk, standing to standing (default 10; ignored with --path)")
    s.add_argument("--count", type=_positive_int, default=1, help="number of motions (default 1)")
    s.add_argument("--seed", type=_int, default=0, help="random seed (default 0)")
    s.add_argument("--out", required=True, metavar="DIR", help="output folder")
    s.add_argument("--path", metavar='"x,z x,z ..."',
                   help="follow this ground path (metres, at least two points)")
    s.add_argument("--path-mode", choices=["steer", "select"], default=None,
                   help="how a walk follows --path: steer (default) samples typical steps and "
                        "bends the walk's heading onto the path; select keeps, per step, the "
                        "one of --candidates samples that lands nearest the path")
    s.add_argument("--candidates", type=_positive_int, default=None,
                   help="samples drawn per step with --path-mode select (default 300; "
                        "giving it selects that mode)")
    s.add_argument("--positions", action="store_true",
                   help="also write an .npz of world joint positions per motion")
    s.add_argument("--action", default=None, help="action (default: the library's first)")
    s.add_argument("--units", choices=["cm", "m", "mm"], default="cm", help="BVH units (default cm)")
    s.add_argument("--no-clean", action="store_true", help="skip the foot clean-up")
    s.add_argument("--arrive", choices=["walk", "stand"], default="walk",
                   help="how each walk ends: walk (default) ends on its last touchdown at "
                        "walking speed; stand slows the last 0.4 s down to rest on it, both "
                        "feet planted")

    i = sub.add_parser("info", help="describe a library",
                       description="Describe a style library: styles, networks, primitives, "
                                   "and the bytes each part takes in the file.")
    i.add_argument("library", metavar="LIB")
    i.add_argument("--json", action="store_true", help="print JSON")

    k = sub.add_parser("pack", help="rewrite a library in the current (lean) format",
                       description="Rewrite a library (any version this LocoStyle reads) in the "
                                   "current format: each style keeps only its sampling decoder "
                                   "(composed with the conv decoder), weights stored as --weights. "
                                   "The input is not changed.")
    k.add_argument("library", metavar="LIB")
    k.add_argument("--out", required=True, metavar="LIB", help="library file to write")
    k.add_argument("--weights", choices=["fp16", "bf16", "fp32"], default="fp16",
                   help="how the file stores the weights (default fp16)")

    g = sub.add_parser("segment", help="print the motion primitives found in a BVH file",
                       description="Segment a BVH file into motion primitives and print them.")
    g.add_argument("file", metavar="FILE.bvh")
    g.add_argument("--action", default=None, choices=["walk", "run"],
                   help="action (default: from the file name, else walk)")
    g.add_argument("--json", action="store_true", help="print JSON")

    e = sub.add_parser("evaluate", help="measure generated motion against reference motion",
                       description="Physical figures of the BVH files in DIR and of the "
                                   "reference files, with the\ndefinitions of the independent "
                                   "evaluator (../shared/eval/metrics.py), then the\nprimitive "
                                   "diversity and the Gram style distance. A table, or JSON "
                                   "with --json.",
                       epilog=EVALUATE_FIGURES, formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("dir", metavar="DIR", help="folder (or file) of generated BVH")
    e.add_argument("--reference", nargs="+", required=True, metavar="FILE",
                   help="reference BVH files or folders")
    e.add_argument("--library", metavar="LIB", help="measure the Gram distance in this "
                                                    "library's feature space")
    e.add_argument("--action", default="walk", choices=["walk", "run"],
                   help="action used to segment primitives for the diversity (default walk)")
    e.add_argument("--json", action="store_true", help="print JSON")

    f = sub.add_parser("farm", add_help=False, help="crowd shots and style training on a render farm "
                                                    "(plan, slurm, status, resubmit, cancel; farm --help)")
    f.add_argument("farm_args", nargs=argparse.REMAINDER)
    return p


# ---------------------------------------------------------------------------------------


def cmd_train(args) -> int:
    from . import training
    preset = {"default": training.TrainSettings, "paper": training.TrainSettings.paper,
              "fast": training.TrainSettings.fast, "small": training.TrainSettings.small,
              "tiny": training.TrainSettings.tiny}[args.preset]
    st = preset()
    changes = {"threads": args.threads, "seed": args.seed, "precision": args.precision,
               "weights": args.weights}
    if args.epochs_ae:
        changes["epochs_ae"] = args.epochs_ae
    if args.epochs:
        changes["epochs_vae"] = args.epochs
    from dataclasses import replace
    st = replace(st, **changes)
    out_dir = os.path.dirname(os.path.abspath(args.out))
    if not os.path.isdir(out_dir):
        raise CLIError(f"output folder '{out_dir}' does not exist")
    t0 = time.perf_counter()
    lib = training.train_library(args.data, args.out, action=args.action,
                                 style_filter=args.style_filter or None, settings=st,
                                 progress=_ProgressPrinter(args.quiet))
    info = lib.info()
    print(f"wrote {args.out}: {len(lib.training_files)} files, primitives "
          + ", ".join(f"{k.split('_', 1)[1]} ({v['instances']})" for k, v in info["primitives"].items())
          + f"; {time.perf_counter() - t0:.1f} s")
    print("stage timings: " + ", ".join(f"{k} {v:.1f} s" for k, v in lib.timings.items()
                                         if isinstance(v, (int, float)) and "loss" not in k)
          + f"; final autoencoder loss {lib.timings.get('autoencoder_final_loss', float('nan')):.4g}")
    return 0


def cmd_add_style(args) -> int:
    from dataclasses import replace

    from . import training
    from .library import Library
    lib = Library.load(args.library)
    st = training.TrainSettings.from_dict(lib.settings)
    if args.threads:
        st = replace(st, threads=args.threads)
    if args.precision:
        st = replace(st, precision=args.precision)
    t0 = time.perf_counter()
    lib = training.add_style(args.library, args.name, args.examples, alpha=args.alpha,
                             epochs=args.epochs, settings=st, progress=_ProgressPrinter(args.quiet))
    s = lib.style_models[args.name]
    print(f"added style '{args.name}' to {args.library} in {time.perf_counter() - t0:.1f} s "
          f"(alpha {s.alpha:g}, {s.epochs} epochs); targets: "
          + ", ".join(f"{k.split('_', 1)[1]}: {v}" for k, v in sorted(s.target_source.items())))
    print(f"styles: {', '.join(lib.styles)}")
    return 0


def cmd_sample(args) -> int:
    import numpy as np

    from . import bvh, evaluate, export, synthesis
    from .library import Library
    lib = Library.load(args.library)
    lib.check_style(args.style)
    action = args.action or lib.actions[0]
    path = synthesis.parse_path(args.path) if args.path else None
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    for k in range(args.count):
        g = synthesis.generate_motion(lib, style=args.style, steps=args.steps, seed=args.seed + k,
                                      path=path, action=action, candidates=args.candidates,
                                      path_mode=args.path_mode, clean=not args.no_clean,
                                      arrive=args.arrive)
        stem = os.path.join(args.out, f"{args.style}_{k:03d}")
        motion = export.positions_to_motion(g.positions, lib.skeleton, g.frame_time, args.units)
        bvh.write(stem + ".bvh", motion)
        rep = export.fit_report(g.positions, lib.skeleton)
        if args.positions:
            np.savez(stem + ".npz", positions=g.positions, frame_time=np.float32(g.frame_time),
                     joint_names=np.array(lib.skeleton.joint_names),
                     primitives=np.array([p[0] for p in g.primitives]),
                     primitive_frames=np.array([[p[1], p[2]] for p in g.primitives], dtype=np.int32))
        fig = evaluate.measure_bvh(stem + ".bvh")   # the file as written, read back
        extra = f", path error {g.path_error:.3f} m" if g.path_error is not None else ""
        print(f"{stem}.bvh: {g.n_frames} frames ({g.n_frames * g.frame_time:.1f} s), "
              f"{len(g.primitives)} steps; contact {fig['contact_frac']:.2f}, skate "
              f"{fig['skate_speed_cm_s']:.1f} cm/s, jerk {fig['jerk_m_s3']:.0f} m/s^3; BVH fit "
              f"error mean {100 * rep['mean_m']:.2f} cm max {100 * rep['max_m']:.2f} cm{extra}")
    print(f"wrote {args.count} motion(s) to {args.out} in {time.perf_counter() - t0:.1f} s")
    return 0


def _mb(n: Optional[int]) -> str:
    return "-" if n is None else f"{n / 1e6:.1f} MB"


def cmd_pack(args) -> int:
    from .library import Library
    t0 = time.perf_counter()
    lib = Library.load(args.library)
    before, version = os.path.getsize(args.library), lib.version
    lib.save(args.out, weights=args.weights)
    sizes = Library.load(args.out).sizes()
    styles = "".join(f", {k} {_mb(v)}" for k, v in sizes["styles"].items())
    print(f"packed {args.library} ({_mb(before)}, library format {version}) -> {args.out}: "
          f"{_mb(sizes['file'])} (neutral {_mb(sizes['neutral']['total'])}{styles}), "
          f"weights {args.weights}, {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_info(args) -> int:
    from .library import Library
    t0 = time.perf_counter()
    lib = Library.load(args.library)
    load_s = time.perf_counter() - t0
    info = lib.info()
    info["load_seconds"] = round(load_s, 4)
    if args.json:
        print(json.dumps(info, indent=2, default=str))
        return 0
    print(f"library {args.library}")
    print(f"  styles:  {', '.join(info['styles'])}")
    print(f"  actions: {', '.join(info['actions'])}")
    c, v = info["convae"], info["vae"]
    print(f"  conv autoencoder: {c['channels']} channels, {c['filters']} filters, kernel "
          f"{c['kernel']}, window {c['window']}")
    print(f"  VAE: {v['input_dim']} -> {v['hidden']} -> {v['latent']}")
    print(f"  trained on {info['training_files']} files, frame time {info['frame_time']:.4f} s, "
          f"file {os.path.getsize(args.library) / 1e6:.1f} MB (library format {info['version']}, "
          f"weights {info['weights']}), loaded in {load_s:.2f} s")
    sz = info["sizes"]
    if sz:
        n = sz["neutral"]
        print(f"  sizes: neutral {_mb(n['total'])} (autoencoder {_mb(n['autoencoder'])}, VAEs "
              f"{_mb(n['vae'])}, training clips {_mb(n['clips'])}, other {_mb(n['other'])})"
              + "".join(f"; {k} {_mb(v)}" for k, v in sz["styles"].items()))
        print("  stored as: " + ", ".join(f"{k} {_mb(v)}" for k, v in sorted(sz["dtypes"].items())))
    stages = {k: v for k, v in info["timings"].items() if isinstance(v, (int, float))}
    if stages:
        print("  training stages: " + ", ".join(f"{k} {v:.1f}" + ("" if k.endswith("loss") else " s")
                                              for k, v in stages.items()))
    print("  primitives:")
    for name, p in info["primitives"].items():
        print(f"    {name:28s} {p['instances']:5d} instances, duration {p['duration_mean_s']:.2f} s "
              f"({p['duration_min_s']:.2f}-{p['duration_max_s']:.2f})")
    for a, g in info["graphs"].items():
        print(f"  motion graph {a}: {len(g['nodes'])} nodes, {len(g['edges'])} edges, begin "
              f"{list(g['begin'])}, end {list(g['end'])}")
    for name, s in info["style_details"].items():
        if name == "neutral":
            continue
        print(f"  style {name}: examples {', '.join(s['examples'])}; alpha {s['alpha']:g}, "
              f"{s['epochs']} epochs, {s['seconds']:.1f} s")
    return 0


def cmd_segment(args) -> int:
    from . import dataset, segmentation
    if not os.path.isfile(args.file):
        raise CLIError(f"'{args.file}' does not exist or is not a file")
    action = args.action or dataset.action_of(args.file) or "walk"
    pos, ft = dataset.load_canonical(args.file)
    a = segmentation.analyse(pos, ft, action)
    if args.json:
        print(json.dumps({"file": args.file, "action": action, "frames": int(pos.shape[0]),
                          "frame_time": ft,
                          "primitives": [{"name": q.name, "start": int(q.start), "end": int(q.end),
                                          "duration": float(q.duration)} for q in a.primitives],
                          "clean": bool(a.clean), "problems": [str(x) for x in a.problems]},
                         indent=2))
        return 0
    print(f"{args.file}: {pos.shape[0]} frames at {1.0 / ft:.1f} fps, action {action}")
    for q in a.primitives:
        print(f"  {q.name:28s} frames {q.start:5d}-{q.end:5d}  {q.duration:.2f} s")
    if a.clean:
        verdict = "clean (starts and ends standing, feet alternate)"
    else:
        why = [str(x) for x in a.problems]
        if not a.starts_standing:
            why.append("does not start standing")
        if not a.ends_standing:
            why.append("does not end standing")
        verdict = "not clean: " + ("; ".join(why) if why else "no begin/end primitive")
    print(f"  {len(a.primitives)} primitives; {verdict}")
    return 0


def cmd_evaluate(args) -> int:
    from . import evaluate
    from .library import Library
    if not os.path.exists(args.dir):
        raise CLIError(f"'{args.dir}' does not exist")
    gen = evaluate.load_clips([args.dir])
    if not gen:
        raise CLIError(f"no BVH files in '{args.dir}'")
    ref = evaluate.load_clips(args.reference)
    if not ref:
        raise CLIError(f"no reference BVH files in {args.reference}")
    lib = Library.load(args.library) if args.library else None
    res = evaluate.evaluate(gen, ref, library=lib, action=args.action)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    g, r = res["generated"], res["reference"]
    print(f"{'':28s}{'generated':>12s}{'reference':>12s}")
    print(f"{'motions':28s}{g['motions']:12d}{r['motions']:12d}")
    print(f"{'seconds':28s}{g['seconds']:12.1f}{r['seconds']:12.1f}")
    for key, label, fmt in PHYSICAL_ROWS:
        print(f"{label:28s}" + fmt.format(g[key]) + fmt.format(r[key]))
    print(f"{'diversity (cm)':28s}{g['diversity_cm']:12.2f}{r['diversity_cm']:12.2f}")
    print(f"Gram style distance (generated vs reference, {res['gram_space']} space): "
          f"{res['gram_distance']:.3f}")
    if g["contact_frac"] < 0.5 * r["contact_frac"]:
        print("note: few contacts in the generated motion (feet sliding faster than 50 cm/s no "
              "longer count): read the slowest-foot speed")
    print("figures as ../shared/eval defines them (30 fps, contacts per foot joint; see --help)")
    return 0


def cmd_farm(args) -> int:
    from . import farm_cli
    return farm_cli.cmd_farm(farm_cli.build_parser().parse_args(args.farm_args))


COMMANDS = {"farm": cmd_farm, "train": cmd_train, "add-style": cmd_add_style, "sample": cmd_sample,
            "info": cmd_info, "pack": cmd_pack, "segment": cmd_segment, "evaluate": cmd_evaluate}


def main(argv: Optional[List[str]] = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["farm"]:   # its own parser: options such as --help belong to it
        args = argparse.Namespace(command="farm", farm_args=argv[1:])
    else:
        args = parser.parse_args(argv)
    from ._native import BVHError, Cancelled, ModelError
    try:
        return COMMANDS[args.command](args)
    except (Cancelled, KeyboardInterrupt):
        target = getattr(args, "out", None) if args.command == "train" else getattr(args, "library", None)
        note = f"; '{target}' was left as it was" if target and args.command in ("train", "add-style") else ""
        sys.stderr.write(f"\nlocostyle {args.command}: cancelled{note}\n")
        return EXIT_CANCELLED
    except (CLIError, ModelError, BVHError, ValueError, OSError) as exc:
        kind = {ModelError: "library error", BVHError: "BVH error"}.get(type(exc), "error")
        msg = str(exc)
        if isinstance(exc, OSError) and exc.filename and str(exc.filename) not in msg:
            msg = f"{exc.filename}: {msg}"
        sys.stderr.write(f"locostyle {args.command}: {kind}: {msg}\n")
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
