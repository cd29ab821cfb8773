"""Segmentation and feature check over every walk and run file of ../shared/mocap.

    PYTHONPATH=addon /usr/bin/python3 bench/segmentation_report.py [--mocap DIR]
        [--no-turns] [--write]

For every walk (dataset-2_walk_*, with the walk-turn-* files unless --no-turns) and run
(dataset-2_run_*) file: foot contacts, primitives, and the features -> positions round
trip. Prints, per primitive, the instance count and durations; per content, how many files
start / end standing, alternate their feet and segment cleanly (begin ... end, one
sequence, alternating feet); every file with a problem and why; the round-trip drift
(end-point and max error over whole files, cm). --write puts the tables into
bench/RESULTS.md (subsection "Segmentation and features" of section pipeline).
"""
from __future__ import annotations

import argparse
import collections
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "addon"))

from locostyle import dataset, features as fe, segmentation as sg, windows  # noqa: E402

DEFAULT_MOCAP = ROOT.parent / "shared" / "mocap" / "bandai-namco-2"
BEGIN = "### Segmentation and features"
MARK_OPEN, MARK_CLOSE = "<!-- section: pipeline -->", "<!-- /section: pipeline -->"
SUB_END = "<!-- /subsection: segmentation -->"


def mid_walk_reason(a: sg.Analysis, speed0: float, speed1: float) -> list:
    """Why a file that alternates its feet is still not 'clean'."""
    out = []
    if not a.primitives or "_begin" not in a.primitives[0].name:
        moving = "a foot in the air" if not a.contacts[0].all() else "both feet down"
        out.append(f"starts mid-walk with {moving} (hips {speed0:.2f} m/s)")
    if not a.primitives or "_end" not in a.primitives[-1].name:
        moving = "a foot in the air" if not a.contacts[-1].all() else "both feet down"
        out.append(f"ends mid-walk with {moving} (hips {speed1:.2f} m/s)")
    return out


def run(mocap: Path, turns: bool):
    files = sorted(mocap.glob("dataset-2_walk_*.bvh")) + sorted(mocap.glob("dataset-2_run_*.bvh"))
    if turns:
        files += sorted(mocap.glob("dataset-2_walk-turn-*.bvh"))
    durations = collections.defaultdict(list)
    style_steps = collections.defaultdict(list)
    duty = collections.defaultdict(list)
    per_content = collections.defaultdict(collections.Counter)
    problems, reasons = [], collections.Counter()
    transitions = collections.Counter()
    drift_end, drift_max, frames = [], [], 0
    speeds0, speeds1 = [], []
    resample_err = {"linear": [], "path": []}
    turn_err = {"linear": [], "path": []}
    t0 = time.time()
    for path in files:
        info = dataset.parse_name(path)
        action = dataset.action_of(path)
        pos, ft = dataset.load_canonical(path)
        frames += len(pos)
        a = sg.analyse(pos, ft, action)
        content = info["content"]
        cnt = per_content[content]
        cnt["files"] += 1
        cnt["starts standing"] += a.starts_standing
        cnt["ends standing"] += a.ends_standing
        cnt["alternating"] += a.alternating
        cnt["one sequence"] += len(sg.sequences(a.primitives)) == 1
        cnt["clean"] += a.clean
        cnt["primitives"] += len(a.primitives)
        cs = a.contacts
        duty[(action, info["style"])].append(
            (cs.mean(), cs.all(axis=1).mean(), (~cs.any(axis=1)).mean()))
        for q in a.primitives:
            durations[q.name].append(q.duration)
            if "_begin" not in q.name and "_end" not in q.name:
                style_steps[(action, info["style"])].append(q.duration)
        for t in sg.transitions(a.primitives):
            transitions[t] += 1
        speed = sg._hip_speed(pos, ft)
        speeds0.append(speed[0])
        speeds1.append(speed[-1])
        # resampling error: each instance resampled to 60 frames and integrated with
        # frame_time = duration / 59 versus the original root displacement and turn
        feat_full = fe.positions_to_features(pos, ft)
        for q in a.primitives:
            clip = feat_full[q.start:q.end + 1]
            x_o = fe.features_to_positions(clip, ft)[-1, 0]
            for key, res in (("linear", windows.resample(clip, 60)),
                             ("path", windows.resample_clip(clip, 60, ft))):
                x_r = fe.features_to_positions(res, windows.clip_frame_time(q.duration, 60))[-1, 0]
                resample_err[key].append(np.hypot(x_o[0] - x_r[0], x_o[2] - x_r[2]) * 100)
                turn_err[key].append(abs(np.degrees((clip[:-1, 65].sum() * ft) -
                                                    res[:-1, 65].sum() * q.duration / 59)))
        if not a.clean:
            why = list(a.problems) + mid_walk_reason(a, speed[0], speed[-1])
            for w in why:
                reasons[w.split(" (")[0].split(" at ")[0].split(" lasts")[0]] += 1
            if a.problems:
                problems.append((path.name, why))
        # features -> positions over the whole file
        feat = fe.positions_to_features(pos, ft)
        root, heading = fe.root_trajectory(pos, ft)
        back = fe.features_to_positions(feat, ft, root[0], heading[0])
        ref = pos.copy()
        ref[:, :, 1] -= fe.estimate_floor(pos)
        err = np.linalg.norm(back - ref, axis=2)
        drift_end.append(err[-1].max() * 100)
        drift_max.append(err.max() * 100)
    elapsed = time.time() - t0
    return dict(files=files, durations=durations, style_steps=style_steps, duty=duty,
                per_content=per_content, problems=problems, reasons=reasons,
                transitions=transitions, drift_end=np.array(drift_end),
                drift_max=np.array(drift_max), frames=frames, elapsed=elapsed,
                speeds0=np.array(speeds0), speeds1=np.array(speeds1),
                resample_err={k: np.array(v) for k, v in resample_err.items()},
                turn_err={k: np.array(v) for k, v in turn_err.items()})


def tables(r) -> str:
    lines = [BEGIN, "",
             f"`bench/segmentation_report.py` over {len(r['files'])} files of ../shared/mocap "
             f"({r['frames']:,} frames; walk, walk-turn-left/right and run; all seven styles), "
             f"{r['elapsed']:.0f} s on the shared 2-core machine (loaded by other work). "
             "Contacts: ankle or toe within 4 cm of its rest level and slower than 0.50 m/s "
             "(leaves contact above 7 cm or 0.60 m/s). A step runs from one foot's touchdown "
             "to the other's and is named after the stance foot (the foot that touched down).",
             "", "| primitive | instances | mean s | std s | min s | max s |",
             "|---|---:|---:|---:|---:|---:|"]
    order = sg.primitive_names("walk") + sg.primitive_names("run")
    for name in order:
        d = np.array(r["durations"].get(name, []))
        if d.size:
            lines.append(f"| {name} | {d.size} | {d.mean():.3f} | {d.std():.3f} | "
                         f"{d.min():.3f} | {d.max():.3f} |")
        else:
            lines.append(f"| {name} | 0 | | | | |")
    lines += ["", "| content | files | starts standing | ends standing | feet alternate | "
              "one sequence | clean (begin..end) | primitives |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for content in sorted(r["per_content"]):
        c = r["per_content"][content]
        lines.append(f"| {content} | {c['files']} | {c['starts standing']} | "
                     f"{c['ends standing']} | {c['alternating']} | {c['one sequence']} | "
                     f"{c['clean']} | {c['primitives']} |")
    s0, s1 = r["speeds0"], r["speeds1"]
    lines += ["", "Why files are not clean (a file can have several reasons):", ""]
    for why, n in r["reasons"].most_common():
        lines.append(f"- {why}: {n} files")
    lines += ["", "Investigation: the capture itself is cut mid-walk. The hips' ground speed on "
              f"the first frame is {np.median(s0):.2f} m/s in the median ({(s0 < 0.3).sum()} of "
              f"{s0.size} files below 0.3 m/s, {(s0 < 0.5).sum()} below 0.5 m/s), on the last "
              f"frame {np.median(s1):.2f} m/s ({(s1 < 0.3).sum()} below 0.3 m/s, "
              f"{(s1 < 0.5).sum()} below 0.5 m/s), and most files have a foot in the air on "
              "their first and last frames (see above); the few slow starts seen by eye are "
              "slow elderly walkers or files cut just after the first lift-off (hips "
              "accelerating with one foot already in the air). Only files that stand for 0.2 s at "
              "the start (both feet planted, hips slower than 0.3 m/s) give a begin primitive, "
              "and only files whose hips come to rest after the last touchdown give an end "
              "primitive; the partial steps before the first and after the last touchdown are "
              "dropped. So begin/end primitives are nearly absent from this data set: a "
              "synthesis that must start and stop standing has to fall back on steady steps "
              "(or on other capture) for them."]
    if r["problems"]:
        lines += ["", "Files with a segmentation problem:", ""]
        for name, why in r["problems"]:
            lines.append(f"- `{name}`: {'; '.join(why)}")
    else:
        lines += ["", "No file has a segmentation problem (every file alternates its feet, "
                  "no step is shorter than 0.12 s or longer than 1.5 s)."]
    lines += ["", "Tuning, on all files: (1) `dataset-2_walk-turn-right_masculine_006.bvh` had a "
              "repeated right touchdown (frames 30 and 72): a pivot turn where the left toe "
              "slid 5 cm above its rest level at up to 0.64 m/s while the heel swung round; "
              "with an exit speed of 0.70 m/s the toe never left contact and the left step was "
              "lost; any exit speed up to 0.60 m/s splits it into its two steps. (2) With "
              "0.35/0.55 m/s (enter/exit) walks showed 0.8% of frames with no foot planted "
              "(impossible in a walk) and only 5.6% double support: touchdowns were seen a "
              "frame late. 0.50/0.60 m/s gives 0.2% and 8.2% with no new problem, runs keep "
              "0.0% double support, and planted-foot sliding grows only from 4.7 to 5.0 cm/s "
              "(walk). 0.60/0.70 brings the pivot failure back."]
    lines += ["", "Mean steady-step duration per style (s): how timing depends on style.", "",
              "| style | walk | run |", "|---|---:|---:|"]
    styles = sorted({s for _, s in r["style_steps"]})
    for s in styles:
        w = r["style_steps"].get(("walk", s), [])
        u = r["style_steps"].get(("run", s), [])
        lines.append(f"| {s} | {np.mean(w):.3f} ({len(w)}) | {np.mean(u):.3f} ({len(u)}) |"
                     if w and u else f"| {s} | {np.mean(w) if w else 0:.3f} | "
                     f"{np.mean(u) if u else 0:.3f} |")
    lines += ["", "Contacts per style (fraction of frames): each foot planted (duty factor, mean "
              "of both feet), both feet planted (double support), no foot planted (flight). "
              "In every style walks keep double support and (almost) no flight, runs the "
              "reverse; elderly runs are jogs with short flights.", "",
              "| style | walk planted | walk double | walk flight | run planted | run double | "
              "run flight |", "|---|---:|---:|---:|---:|---:|---:|"]
    for s in styles:
        row = [s]
        for act in ("walk", "run"):
            v = np.array(r["duty"].get((act, s), [(0, 0, 0)])).mean(axis=0)
            row += [f"{v[0]:.2f}", f"{v[1]:.2f}", f"{v[2]:.2f}"]
        lines.append("| " + " | ".join(row) + " |")
    de, dm = r["drift_end"], r["drift_max"]
    re, te = r["resample_err"], r["turn_err"]
    lines += ["", "Features -> positions round trip over whole files (world positions rebuilt "
              "by integrating the root velocities from the first frame's ground position and "
              f"heading): end-point error max {de.max():.2e} cm (mean {de.mean():.2e}), "
              f"max error over all frames {dm.max():.2e} cm. The velocities are forward "
              "differences (in the local frame at the midpoint heading) and the integration "
              "(double precision in C) uses the same scheme, so only float32 rounding "
              "remains.",
              "", "Resampling every instance to 60 frames (played back with frame_time = "
              "duration / 59) and integrating its velocities, root end-point error versus "
              "the original frames: interpolating the velocity channels linearly "
              f"(`windows.resample`) gives mean {re['linear'].mean():.2f} cm, 95th percentile "
              f"{np.percentile(re['linear'], 95):.2f} cm, max {re['linear'].max():.2f} cm "
              f"(turning: mean {te['linear'].mean():.2f} deg, max {te['linear'].max():.2f} deg); "
              "interpolating the integrated path and differentiating again "
              "(`windows.resample_clip`, what `segmentation.extract_instances` uses) gives "
              f"max {re['path'].max():.1e} cm and {te['path'].max():.1e} deg.",
              "", "Transitions seen (for the motion graph): " +
              ", ".join(f"{a.split('_')[1]} -> {b.split('_')[1]} ({a.split('_')[0]}) x{n}"
                        for (a, b), n in sorted(r["transitions"].items())), "", SUB_END]
    return "\n".join(lines)


def write_results(text: str, path: Path) -> None:
    doc = path.read_text()
    if MARK_OPEN not in doc or MARK_CLOSE not in doc:
        raise SystemExit(f"{path}: section markers for 'pipeline' not found")
    head, rest = doc.split(MARK_OPEN, 1)
    body, tail = rest.split(MARK_CLOSE, 1)
    if BEGIN in body:
        pre, post = body.split(BEGIN, 1)
        post = post.split(SUB_END, 1)[1] if SUB_END in post else ""
        body = pre + text + post
    else:
        body = "\n" + text + "\n" + body.lstrip("\n")
    path.write_text(head + MARK_OPEN + body + MARK_CLOSE + tail)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--mocap", type=Path, default=DEFAULT_MOCAP)
    ap.add_argument("--no-turns", action="store_true", help="skip the walk-turn files")
    ap.add_argument("--write", action="store_true", help="update bench/RESULTS.md")
    args = ap.parse_args(argv)
    if not args.mocap.is_dir():
        print(f"real capture not found at {args.mocap}", file=sys.stderr)
        return 2
    r = run(args.mocap, not args.no_turns)
    text = tables(r)
    print(text)
    if args.write:
        write_results(text, ROOT / "bench" / "RESULTS.md")
        print(f"\nwritten to {os.path.relpath(ROOT / 'bench' / 'RESULTS.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
