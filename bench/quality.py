#!/usr/bin/env python3
"""The motion-quality ladder and acceptance run, judged by the independent evaluator.

Real held-out capture is pushed through more and more of the generative pipeline, and every
rung is written as a BVH file and measured with ``../shared/eval/evaluate.py`` (its own BVH
reader and FK, contacts by height and speed, a style classifier and a Fréchet distance
fitted on real capture only). Then generated sets (20 walks x 20 steps by default) of the
neutral library and of each style added from ONE example file are measured the same way,
on the files the user gets (exported BVH).

Rungs (real held-out ``normal`` walks unless said otherwise):

R0 real positions | R1 -> 66 features -> positions | R2 ConvAE on real-time windows
(overlap-add) | R3a steps resampled to the window length and back, stitched (no network) |
R3b R3a + ConvAE on each resampled step | R3c R3b + neutral VAE posterior mean |
R4 samples, prior z ~ N(0, I), no clean-up | R4p samples with the library's default z,
no clean-up | R5 R4p + stitching + foot clean-up (positions, before export) |
R6 R5 exported as BVH (rotations fitted; what `sample` writes).

Pre-export rungs are written as BVH files with position channels on every joint (so
bone-length changes stay visible to the evaluator); R6 is the real export.

Usage::

    /usr/bin/python3 bench/quality.py --library LIB [--ladder] [--neutral] [--styles]
        [--train OUT.lib [--preset default|fast|paper]] [--walks 20] [--steps 20]
        [--json OUT.json] [--work DIR]

``--train`` trains the neutral walk library on the shared ``normal`` walk files minus the
held-out ones (every 8th file of the sorted list: 10 of 76), timed. ``--styles`` adds the
six styles from ``dataset-2_walk_{style}_001.bvh`` (one file each; ``--example-id ID`` takes
another file of each style) to a copy of the
library, timed, and measures each. Needs ../shared/mocap and ../shared/eval.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import bvh, dataset, export, features, synthesis, training, windows  # noqa: E402
from locostyle import skeleton as sk  # noqa: E402
from locostyle.library import Library  # noqa: E402
from locostyle.stitching import stitch  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from acceptance import progress_printer  # noqa: E402  (progress lines of a training)

SHARED = ROOT.parent / "shared"
MOCAP = SHARED / "mocap" / "bandai-namco-2"
EVALUATOR = SHARED / "eval" / "evaluate.py"
PY = "/usr/bin/python3"
#: the held-out files are straight walks and turns: the ladder compares them with the same
LADDER_CONTENT = "walk,walk-turn-left,walk-turn-right"
#: the action judged (--action): "walk" or "run"; real files of that content are the reference
ACTION = "walk"
STYLES = ("active", "elderly", "exhausted", "feminine", "masculine", "youthful")


# ---------------------------------------------------------------------------------------
# data split and files


def split(mocap: Path = MOCAP, action: str = "walk"):
    """(train, held_out) normal files of the action: every 8th of the sorted list held out."""
    files = sorted(dataset.find_files([mocap], action=action, style="normal"))
    held = files[3::8]
    return [f for f in files if f not in held], held


def positions_bvh(path, positions: np.ndarray, frame_time: float) -> None:
    """Write (F, 21, 3) metre positions as a BVH whose joints carry position channels only
    (each joint's translation from its parent, cm): FK gives the positions back exactly,
    bone-length changes included."""
    pos = np.asarray(positions, dtype=np.float64) * 100.0
    par = sk.CANONICAL_PARENTS
    local = pos.copy()
    local[:, 1:] = pos[:, 1:] - pos[:, par[1:]]
    ch = [("Xposition", "Yposition", "Zposition")] * sk.N_JOINTS
    m = bvh.Motion.from_arrays(list(sk.CANONICAL_JOINTS), par, local[0].astype(np.float32), ch,
                               float(frame_time), local.reshape(len(pos), -1).astype(np.float32))
    bvh.write(path, m)


def write_set(folder: Path, clips, kind: str = "positions", skeleton=None) -> Path:
    """Write [(positions, frame_time)] into a fresh folder as BVH ('positions' or 'export')."""
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    for i, (p, ft) in enumerate(clips):
        f = folder / f"gen_{i:03d}.bvh"
        if kind == "export":
            export.write_bvh(f, p, skeleton, ft)
        else:
            positions_bvh(f, p, ft)
    return folder


def evaluate(folder: Path, style: str = "normal", examples=(), content: str = None) -> dict:
    """Run the independent evaluator on a folder; the figures we report."""
    content = content or ACTION
    out = folder.with_suffix(".eval.json")
    cmd = [PY, str(EVALUATOR), "--generated", str(folder), "--target-style", style,
           "--content", content, "--json", str(out)]
    if examples:
        cmd += ["--examples", *map(str, examples)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"evaluator failed on {folder}: {r.stderr[-2000:]}")
    j = json.loads(out.read_text())
    g, real = j["physical"]["generated"], j["physical"]["real_target"]
    res = {"jerk": g["jerk_m_s3"], "contact": g["contact_frac"], "skate": g["skate_speed_cm_s"],
           "bone_cv": g["bone_cv_max_pct"], "fd": j["frechet"]["to_target"],
           "fd_neutral": j["frechet"]["to_neutral"],
           "fd_real_neutral_to_target": j["frechet"].get("real_neutral_to_target"),
           "target_frac": j["style"]["target_frac"], "diversity": j["diversity"]["ratio"],
           "real_jerk": real["jerk_m_s3"], "real_contact": real["contact_frac"],
           "real_skate": real["skate_speed_cm_s"], "n_windows": j.get("n_windows"),
           "predicted": j["style"].get("predicted")}
    if "novelty" in j:
        res["novelty"] = j["novelty"]["ratio"]
    return res


# ---------------------------------------------------------------------------------------
# ladder rungs on real held-out files


def _overlap_add(wins: np.ndarray, n_frames: int, starts) -> np.ndarray:
    T = wins.shape[1]
    w = np.hanning(T + 2)[1:-1][:, None]
    out = np.zeros((n_frames, wins.shape[2]))
    acc = np.zeros((n_frames, 1))
    for s, x in zip(starts, wins):
        e = min(s + T, n_frames)
        out[s:e] += w[:e - s] * x[:e - s]
        acc[s:e] += w[:e - s]
    return (out / np.maximum(acc, 1e-9)).astype(np.float32)


def steps_of(m, lib: Library):
    """Primitive instances of a loaded motion: (name, (window, 66) clip, n_frames)."""
    training.segment_motion(m, ACTION)
    out = []
    for p in m.primitives:
        s, e = int(p.start), int(p.end)
        if s < 0 or e >= m.features.shape[0] or e <= s:
            continue
        out.append((p.name, windows.resample_clip(m.features[s:e + 1], lib.convae_config["window"],
                                                  m.frame_time), e - s + 1))
    return out


def rebuild(steps, frame_time: float) -> np.ndarray:
    """Stitch resampled step clips back at their own lengths into positions."""
    back = []
    for name, clip, n in steps:
        dur = (n - 1) * frame_time
        back.append(windows.resample_clip(clip, n, dur / (clip.shape[0] - 1)))
    feats, _ = stitch(back, blend=0)
    return features.features_to_positions(feats, frame_time)


def ladder(lib: Library, held, work: Path) -> dict:
    """Real held-out files through each stage of the pipeline, each rung evaluated."""
    conv = lib.convae()
    win, hop = lib.convae_config["window"], lib.settings.get("hop", 30)
    motions = [training.load_motion(f, lib.frame_time) for f in held]
    ft = lib.frame_time
    rungs = {}
    rungs["R0 real"] = [(m.positions, ft) for m in motions]
    rungs["R1 features round trip"] = [(features.features_to_positions(m.features, ft), ft)
                                       for m in motions]
    r2 = []
    for m in motions:
        f0 = lib.normalise(m.features)
        n = f0.shape[0]
        # windows every hop frames plus one ending on the last frame (full coverage)
        starts = sorted(set(list(range(0, max(n - win, 0) + 1, hop)) + [max(n - win, 0)]))
        w = np.stack([f0[s:s + win] for s in starts]) if n >= win else \
            windows.make_windows(f0, win, hop, pad=True)
        rec = lib.denormalise(np.asarray(conv.reconstruct(np.ascontiguousarray(w))))
        f = _overlap_add(rec, max(n, win), starts)[:n]
        r2.append((features.features_to_positions(f, ft), ft))
    rungs["R2 ConvAE on real-time windows"] = r2
    r3a, r3b, r3c = [], [], []
    for m in motions:
        st = steps_of(m, lib)
        if not st:
            continue
        r3a.append((rebuild(st, ft), ft))
        clips = np.stack([c for _, c, _ in st])
        rec = lib.denormalise(np.asarray(conv.reconstruct(lib.normalise(clips))))
        r3b.append((rebuild([(n, c, k) for (n, _, k), c in zip(st, rec)], ft), ft))
        post = []
        for (name, c, k) in st:
            if name not in lib.primitives:
                post.append((name, c, k))
                continue
            vae = lib.vae(name)
            y = np.asarray(conv.encode(lib.normalise(c[None]))).reshape(1, -1)
            x = np.asarray(vae.reconstruct(y)).reshape(1, win // 2, -1)
            d = lib.denormalise(np.asarray(conv.decode(np.ascontiguousarray(x))))[0]
            post.append((name, d, k))
        r3c.append((rebuild(post, ft), ft))
    rungs["R3a steps resampled and back, no network"] = r3a
    rungs["R3b R3a + ConvAE on each resampled step"] = r3b
    rungs["R3c R3b + VAE posterior mean"] = r3c
    res = {}
    for name, clips in rungs.items():
        folder = work / ("ladder_" + name.split()[0])
        res[name] = evaluate(write_set(folder, clips),
                             content=LADDER_CONTENT if ACTION == "walk" else ACTION)
        print(f"  {name:45s} {fmt(res[name])}", flush=True)
    return res


def generated(lib: Library, style: str, walks: int, steps: int, seed0: int = 1000, **kw):
    return [synthesis.generate_motion(lib, style=style, steps=steps, seed=seed0 + k, action=ACTION,
                                      **kw)
            for k in range(walks)]


def blender_rung(lib: Library, style: str, walks: int, steps: int, folder: Path) -> Path:
    """R7: the add-on's baked armatures, read back from a saved .blend (bench/quality_blender.py)."""
    if folder.exists():
        shutil.rmtree(folder)
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    cmd = [shutil.which("blender") or "blender", "-b", "--factory-startup", "--python-exit-code",
           "1", "--python-use-system-env", "--python", str(ROOT / "bench" / "quality_blender.py"),
           "--", "--library", str(lib.path), "--style", style, "--count", str(walks),
           "--steps", str(steps), "--out", str(folder), "--action", ACTION]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0 or "QUALITY_BLENDER" not in r.stdout:
        raise RuntimeError(f"Blender rung failed: {(r.stdout + r.stderr)[-3000:]}")
    return folder


def generated_rungs(lib: Library, work: Path, walks: int, steps: int, style: str = "neutral",
                    target: str = "normal", examples=(), blender: bool = False) -> dict:
    res = {}
    sets = {}
    if style == "neutral":
        sets["R4 prior z, no clean-up"] = ("positions", generated(
            lib, style, walks, steps, clean=False, z="prior"))
        sets["R4p default z, no clean-up"] = ("positions", generated(
            lib, style, walks, steps, clean=False))
    t0 = time.perf_counter()
    final = generated(lib, style, walks, steps)
    res["sampling_seconds"] = time.perf_counter() - t0
    res["mean_step_s"] = float(np.mean([np.mean(g.durations) for g in final]))
    sets["R5 default, stitched + foot clean-up"] = ("positions", final)
    sets["R6 exported BVH"] = ("export", final)
    for name, (kind, gens) in sets.items():
        folder = work / f"{style}_{name.split()[0]}"
        clips = [(g.positions, g.frame_time) for g in gens]
        ex = examples if name.startswith("R6") else ()
        res[name] = evaluate(write_set(folder, clips, kind, lib.skeleton), target, ex)
        print(f"  {style:9s} {name:40s} {fmt(res[name])}", flush=True)
    if blender and shutil.which("blender"):
        name = "R7 Blender bake, read back from .blend"
        folder = blender_rung(lib, style, walks, steps, work / f"{style}_R7")
        res[name] = evaluate(folder, target, examples)
        print(f"  {style:9s} {name:40s} {fmt(res[name])}", flush=True)
    return res


#: the ground path of the path rung: 14 m with a gentle S-bend (metres, x z)
PATH = np.array([(0.0, 0.0), (0.0, 4.0), (1.0, 7.5), (0.0, 11.0), (0.0, 14.0)])


def path_rung(lib: Library, work: Path, walks: int, style: str, target: str, examples=()) -> dict:
    """Walks along PATH (``generate_motion(path=...)``), exported as BVH."""
    gens = [synthesis.generate_motion(lib, style=style, seed=2000 + k, path=PATH, action=ACTION)
            for k in range(walks)]
    folder = work / f"{style}_path"
    r = evaluate(write_set(folder, [(g.positions, g.frame_time) for g in gens], "export",
                           lib.skeleton), target, examples)
    r["path_error_m"] = float(np.mean([g.path_error for g in gens]))
    print(f"  {style:9s} {'R6 along a path':40s} {fmt(r)} path error {r['path_error_m']:.2f} m",
          flush=True)
    return r


def fmt(r: dict) -> str:
    s = (f"jerk {r['jerk']:7.0f} contact {r['contact']:.2f} skate {r['skate']:5.1f} "
         f"boneCV {r['bone_cv']:5.1f} FD {r['fd']:7.1f} (neutral {r['fd_neutral']:6.1f}) "
         f"target {r['target_frac']:.2f} div {r['diversity']:.2f}")
    if "novelty" in r:
        s += f" novelty {r['novelty']:.2f}"
    return s


def _row(name, r):
    return (f"| {name} | {r['jerk']:.0f} | {r['contact']:.2f} | {r['skate']:.1f} | "
            f"{r['bone_cv']:.1f} | {r['fd']:.1f} | {r['target_frac']:.2f} | {r['diversity']:.2f} |")


def _check(ok: bool) -> str:
    return "yes" if ok else "**no**"


def markdown(res: dict) -> str:
    """The ladder and the acceptance tables of a quality.json, as Markdown."""
    out = []
    head = ("| rung | jerk m/s³ | planted | skate cm/s | bone CV % | FD to target | classified "
            "as target | diversity |\n|---|---|---|---|---|---|---|---|")
    if "ladder" in res:
        out += ["Ladder: real held-out normal walks (straight and turning) through each stage, "
                "judged against real normal walks and turns:", "", head]
        out += [_row(k, v) for k, v in res["ladder"].items()]
        out.append("")
    if "neutral" in res:
        out += ["Neutral library, 20 walks x 20 steps, judged against real normal walking:", "",
                head]
        out += [_row(k, v) for k, v in res["neutral"].items() if isinstance(v, dict)]
        n = res["neutral"].get("R6 exported BVH")
        if n:
            out += ["", "| neutral criterion | target | measured | met |", "|---|---|---|---|",
                    f"| FD to real normal walking | <= 50 | {n['fd']:.1f} | {_check(n['fd'] <= 50)} |",
                    f"| classified normal | >= 95 % | {100 * n['target_frac']:.0f} % | {_check(n['target_frac'] >= 0.95)} |",
                    f"| jerk | <= 1.5 x {n['real_jerk']:.0f} | {n['jerk']:.0f} | {_check(n['jerk'] <= 1.5 * n['real_jerk'])} |",
                    f"| planted share | >= 0.85 x {n['real_contact']:.2f} | {n['contact']:.2f} | {_check(n['contact'] >= 0.85 * n['real_contact'])} |",
                    f"| skate while planted | <= 1.3 x {n['real_skate']:.1f} | {n['skate']:.1f} | {_check(n['skate'] <= 1.3 * n['real_skate'])} |",
                    f"| diversity ratio | 0.7-1.3 | {n['diversity']:.2f} | {_check(0.7 <= n['diversity'] <= 1.3)} |"]
            p = res["neutral"].get("R6 path")
            if p:
                out.append(f"| along a 14 m S-bend path | same | FD {p['fd']:.1f}, jerk {p['jerk']:.0f}, "
                           f"planted {p['contact']:.2f}, skate {p['skate']:.1f}, path error "
                           f"{p['path_error_m']:.2f} m | |")
        out.append("")
    if res.get("styles"):
        out += ["Styles, each from ONE example file, 20 walks x 20 steps, exported BVH, judged "
                "against all real walks of the style (the copy check against the example):", "",
                "| style | classified | FD target / neutral / real N-T | jerk (real) | planted (real) "
                "| skate (real) | novelty | diversity | step s (example) | train s | criteria met |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
        for st, r in res["styles"].items():
            e = r["R6 exported BVH"]
            nt = e["fd_real_neutral_to_target"]
            crit = [e["target_frac"] >= 0.8, e["fd"] < e["fd_neutral"], e["fd"] <= 0.5 * nt,
                    e["jerk"] <= 1.5 * e["real_jerk"], e["contact"] >= 0.85 * e["real_contact"],
                    e["skate"] <= 1.3 * e["real_skate"], 0.6 <= e.get("novelty", 0) <= 1.6,
                    0.6 <= e["diversity"] <= 1.4,
                    abs(r["mean_step_s"] / r["example_step_s"] - 1) <= 0.1]
            names = ["classified", "FD<neutral", "FD<=0.5NT", "jerk", "planted", "skate",
                     "novelty", "diversity", "timing"]
            miss = [nm for nm, ok in zip(names, crit) if not ok]
            out.append(f"| {st} | {100 * e['target_frac']:.0f} % | {e['fd']:.0f} / {e['fd_neutral']:.0f} / {nt:.0f} "
                       f"| {e['jerk']:.0f} ({e['real_jerk']:.0f}) | {e['contact']:.2f} ({e['real_contact']:.2f}) "
                       f"| {e['skate']:.1f} ({e['real_skate']:.1f}) | {e.get('novelty', float('nan')):.2f} "
                       f"| {e['diversity']:.2f} | {r['mean_step_s']:.3f} ({r['example_step_s']:.3f}) "
                       f"| {r['style_seconds']:.0f} | {sum(crit)}/9" + (f" (not: {', '.join(miss)})" if miss else "") + " |")
        out += ["", "Baked in Blender and read back from the saved .blend (R7), and along the path:", "",
                "| style | R7 FD / jerk / planted / skate | path FD / jerk / planted / skate / error |",
                "|---|---|---|"]
        for st, r in [("neutral", res.get("neutral", {}))] + list(res["styles"].items()):
            b = r.get("R7 Blender bake, read back from .blend")
            p = r.get("R6 path")
            if b or p:
                bs = f"{b['fd']:.0f} / {b['jerk']:.0f} / {b['contact']:.2f} / {b['skate']:.1f}" if b else "-"
                ps = (f"{p['fd']:.0f} / {p['jerk']:.0f} / {p['contact']:.2f} / {p['skate']:.1f} / "
                      f"{p['path_error_m']:.2f} m") if p else "-"
                out.append(f"| {st} | {bs} | {ps} |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", help="the neutral library to judge (or to write with --train)")
    ap.add_argument("--train", action="store_true", help="train --library first (held-out split)")
    ap.add_argument("--preset", default="default", choices=["default", "fast", "paper", "small"])
    ap.add_argument("--settings", default="{}", help="JSON overrides of TrainSettings")
    ap.add_argument("--ladder", action="store_true")
    ap.add_argument("--neutral", action="store_true")
    ap.add_argument("--styles", nargs="*", default=None, help="styles to add and judge (all six if none named)")
    ap.add_argument("--example-id", default="001",
                    help="which file of each style is its one example: dataset-2_ACTION_STYLE_ID.bvh "
                         "(default 001; the others check that nothing is tuned to those)")
    ap.add_argument("--blender", action="store_true", help="also the Blender bake rung (R7)")
    ap.add_argument("--path", action="store_true", help="also walks along a path (R6 path)")
    ap.add_argument("--walks", type=int, default=20)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--work", default="/tmp/locostyle-quality")
    ap.add_argument("--json", default=None)
    ap.add_argument("--action", default="walk", choices=["walk", "run"])
    ap.add_argument("--report", help="print the Markdown tables of an earlier --json and stop")
    args = ap.parse_args(argv)
    if args.report:
        print(markdown(json.loads(Path(args.report).read_text())))
        return 0
    if not EVALUATOR.exists() or not MOCAP.is_dir():
        print(f"needs {EVALUATOR} and {MOCAP}; nothing to do")
        return 1
    global ACTION
    ACTION = args.action
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    res = {"date": time.strftime("%Y-%m-%d %H:%M"), "load": os.getloadavg(), "args": vars(args)}
    train_files, held = split(action=ACTION)
    res["held_out"] = [Path(f).name for f in held]
    lib_path = Path(args.library)
    if args.train:
        make = {"default": training.TrainSettings, "fast": training.TrainSettings.fast,
                "paper": training.TrainSettings.paper, "small": training.TrainSettings.small}
        st = make[args.preset](**json.loads(args.settings))
        t0 = time.perf_counter()
        lib = training.train_library(train_files, lib_path, action=ACTION, settings=st,
                                     progress=progress_printer())
        res["library_seconds"] = time.perf_counter() - t0
        res["library_timings"] = {k: v for k, v in lib.timings.items() if isinstance(v, (int, float))}
        print(f"library trained in {res['library_seconds']:.0f} s: {res['library_timings']}")
    lib = Library.load(lib_path)
    if args.ladder:
        print("ladder (real held-out normal walks)")
        res["ladder"] = ladder(lib, held, work)
    if args.neutral:
        res["neutral"] = generated_rungs(lib, work, args.walks, args.steps, blender=args.blender)
        if args.path:
            res["neutral"]["R6 path"] = path_rung(lib, work, args.walks, "neutral", "normal")
        t0 = time.perf_counter()
        synthesis.generate_motion(lib, steps=1000, seed=7, action=ACTION)
        res["steps_1000_seconds"] = time.perf_counter() - t0
        print(f"  1,000 steps in {res['steps_1000_seconds']:.2f} s")
    if args.styles is not None:
        styles = args.styles or list(STYLES)
        styled = work / "styled.lib"
        shutil.copyfile(lib_path, styled)
        res["styles"] = {}
        for style in styles:
            ex = MOCAP / f"dataset-2_{ACTION}_{style}_{args.example_id}.bvh"
            if not ex.is_file():
                raise SystemExit(f"no example {ex} (--example-id {args.example_id})")
            t0 = time.perf_counter()
            slib = training.add_style(styled, style, [ex], action=ACTION)
            secs = time.perf_counter() - t0
            r = generated_rungs(slib, work, args.walks, args.steps, style=style, target=style,
                                examples=[ex], blender=args.blender)
            if args.path:
                r["R6 path"] = path_rung(slib, work, args.walks, style, style, [ex])
            r["style_seconds"] = secs
            m = training.load_motion(ex, slib.frame_time)
            training.segment_motion(m, ACTION)
            r["example_step_s"] = float(np.mean([(p.end - p.start) * m.frame_time
                                                 for p in m.primitives]))
            print(f"  {style}: trained in {secs:.0f} s; mean step {r['mean_step_s']:.3f} s "
                  f"(example {r['example_step_s']:.3f} s)", flush=True)
            res["styles"][style] = r
    out = Path(args.json) if args.json else work / "quality.json"
    out.write_text(json.dumps(res, indent=2, default=float))
    print(f"results: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
