#!/usr/bin/env python3
"""The motion pipeline's acceptance run on real data (issue 4).

1. Train a neutral walk library on the ``normal`` walk files of ../shared/mocap
   (straight walks and turns), timed (goal: <= 15 minutes).
2. Add each of the six other styles from ONE example file (``dataset-2_walk_{style}_001``),
   each timed (goal: <= 60 s per style).
3. Sample 20 walks of 20 steps per style (and neutral); measure foot sliding and bone-length
   consistency against real capture, diversity of samples against real diversity, and per
   style the Gram distance of its samples to the style example compared with that of the
   neutral samples (it must be clearly smaller); also against all other real files of the
   style (held out from training).
4. Time 1,000 steps of synthesis (goal: <= 5 s) and the BVH export of them.

Usage::

    /usr/bin/python3 bench/acceptance.py [--mocap DIR] [--work DIR] [--json OUT]
        [--epochs-ae N] [--epochs N] [--style-epochs N] [--walks 20] [--steps 20]
        [--reuse-library]

Results print as a table and go to ``--json`` (default ``WORK/acceptance.json``).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import dataset, evaluate, export, synthesis, training  # noqa: E402
from locostyle.library import Library  # noqa: E402

STYLES = ("active", "elderly", "exhausted", "feminine", "masculine", "youthful")


def progress_printer():
    last = [0.0]

    def cb(stage, fraction, message):
        now = time.perf_counter()
        if now - last[0] > 15 or "done" in message:
            last[0] = now
            print("   ", message, flush=True)
        return False
    return cb


def sample_set(lib, style, walks, steps, seed0=1000):
    out, stats = [], []
    for k in range(walks):
        g = synthesis.generate_motion(lib, style=style, steps=steps, seed=seed0 + k)
        out.append((g.positions, g.frame_time))
        stats.append((g.sliding_before, g.sliding_after))
    return out, np.array(stats)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default=str(ROOT.parent / "shared" / "mocap" / "bandai-namco-2"))
    ap.add_argument("--work", default="/tmp/locostyle-acceptance")
    ap.add_argument("--json", default=None)
    ap.add_argument("--epochs-ae", type=int, default=60)
    ap.add_argument("--epochs", type=int, default=150)
    ap.add_argument("--style-epochs", type=int, default=20)
    ap.add_argument("--alpha", type=float, default=None)
    ap.add_argument("--prior-samples", type=int, default=16)
    ap.add_argument("--walks", type=int, default=20)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reuse-library", action="store_true",
                    help="skip training when WORK/neutral.lib exists")
    args = ap.parse_args(argv)
    mocap = Path(args.mocap)
    if not mocap.is_dir():
        print(f"real capture not found at {mocap}; nothing to do")
        return 1
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    res = {"settings": vars(args), "machine_load": os.getloadavg()}

    neutral_lib = work / "neutral.lib"
    files = dataset.find_files([mocap], action="walk", style="normal")
    print(f"1. neutral walk library from {len(files)} normal walk files")
    st = training.TrainSettings.fast(epochs_ae=args.epochs_ae, epochs_vae=args.epochs,
                                     epochs_style=args.style_epochs, threads=args.threads,
                                     prior_samples=args.prior_samples,
                                     **({"alpha": args.alpha} if args.alpha is not None else {}))
    if not (args.reuse_library and neutral_lib.exists()):
        t0 = time.perf_counter()
        lib = training.train_library(files, neutral_lib, settings=st, progress=progress_printer())
        res["library_seconds"] = time.perf_counter() - t0
        res["library_stages"] = {k: v for k, v in lib.timings.items() if isinstance(v, (int, float))}
        print(f"   library: {res['library_seconds']:.1f} s")
    lib = Library.load(neutral_lib)
    res["primitives"] = {k: v["instances"] for k, v in lib.info()["primitives"].items()}
    res["graph"] = lib.graph("walk").to_dict()

    styled = work / "styled.lib"
    lib.save(styled)
    res["style_seconds"] = {}
    examples = {}
    for style in STYLES:
        ex = mocap / f"dataset-2_walk_{style}_001.bvh"
        examples[style] = ex
        t0 = time.perf_counter()
        lib = training.add_style(styled, style, [ex], settings=st, progress=None)
        res["style_seconds"][style] = time.perf_counter() - t0
        print(f"2. style {style} from {ex.name}: {res['style_seconds'][style]:.1f} s "
              f"(targets {lib.style_models[style].target_source})", flush=True)
    lib = Library.load(styled)

    print(f"3. {args.walks} walks x {args.steps} steps per style")
    real_straight = [dataset.load_canonical(f) for f in dataset.find_files([mocap], action="walk",
                                                                          style="normal",
                                                                          include_turns=False)]
    samples = {}
    slide = {}
    t0 = time.perf_counter()
    for style in ("neutral",) + STYLES:
        samples[style], slide[style] = sample_set(lib, style, args.walks, args.steps)
    res["sampling_seconds"] = time.perf_counter() - t0

    real_stats = evaluate.motion_stats(real_straight)
    neutral_stats = evaluate.motion_stats(samples["neutral"])
    res["real_normal_walks"] = real_stats
    res["neutral_samples"] = neutral_stats
    res["sliding_raw_vs_cleaned_cm_s"] = {s: [float(100 * np.nanmean(v[:, 0])),
                                              float(100 * np.nanmean(v[:, 1]))]
                                          for s, v in slide.items()}
    fits = [export.fit_report(p, lib.skeleton)["mean_m"] for p, _ in samples["neutral"][:5]]
    res["export_fit_error_mean_cm"] = float(100 * np.mean(fits))

    gram = {}
    for style in STYLES:
        ex = [dataset.load_canonical(examples[style])]
        held = [dataset.load_canonical(f) for f in dataset.find_files([mocap], action="walk",
                                                                     style=style, include_turns=False)
                if Path(f).name != examples[style].name]
        g_ex = evaluate.gram_features(ex, lib)
        g_held = evaluate.gram_features(held, lib)
        g_sty = evaluate.gram_features(samples[style], lib)
        g_neu = evaluate.gram_features(samples["neutral"], lib)
        sst = evaluate.motion_stats(samples[style])
        gram[style] = {
            "style_vs_example": evaluate.gram_distance(g_sty, g_ex),
            "neutral_vs_example": evaluate.gram_distance(g_neu, g_ex),
            "style_vs_heldout": evaluate.gram_distance(g_sty, g_held),
            "neutral_vs_heldout": evaluate.gram_distance(g_neu, g_held),
            "foot_sliding_cm_s": sst["foot_sliding_cm_s"],
            "bone_length_std_cm": sst["bone_length_std_cm"],
            "diversity_cm": sst["diversity_cm"],
            "heldout_files": len(held)}
    res["styles"] = gram

    print("4. 1,000 steps of synthesis")
    t0 = time.perf_counter()
    g = synthesis.generate_motion(lib, steps=1000, seed=7)
    res["steps_1000_seconds"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    export.positions_to_motion(g.positions, lib.skeleton, g.frame_time)
    res["export_1000_steps_seconds"] = time.perf_counter() - t0
    res["steps_1000_frames"] = g.n_frames
    res["machine_load_end"] = os.getloadavg()

    print()
    print(f"library {res.get('library_seconds', float('nan')):.0f} s; styles "
          + ", ".join(f"{k} {v:.0f} s" for k, v in res["style_seconds"].items()))
    print(f"1000 steps: {res['steps_1000_seconds']:.2f} s ({g.n_frames} frames), export "
          f"{res['export_1000_steps_seconds']:.2f} s")
    print(f"{'':22s}{'sliding cm/s':>14s}{'bone std cm':>13s}{'diversity cm':>14s}")
    for name, s in (("real normal walks", real_stats), ("neutral samples", neutral_stats)):
        print(f"{name:22s}{s['foot_sliding_cm_s']:14.2f}{s['bone_length_std_cm']:13.2f}"
              f"{s['diversity_cm']:14.2f}")
    print(f"{'style':12s}{'G(sty,ex)':>11s}{'G(neu,ex)':>11s}{'G(sty,held)':>13s}"
          f"{'G(neu,held)':>13s}{'sliding':>9s}{'div':>7s}")
    for style, v in gram.items():
        print(f"{style:12s}{v['style_vs_example']:11.3f}{v['neutral_vs_example']:11.3f}"
              f"{v['style_vs_heldout']:13.3f}{v['neutral_vs_heldout']:13.3f}"
              f"{v['foot_sliding_cm_s']:9.2f}{v['diversity_cm']:7.2f}")
    out = Path(args.json) if args.json else work / "acceptance.json"
    out.write_text(json.dumps(res, indent=2, default=float))
    print(f"results: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
