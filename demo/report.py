#!/usr/bin/env python3
"""The demo's training report: loss curves and a summary of a style library, as a PNG.

    /usr/bin/python3 demo/report.py --library out/demo_library.lsl --logs out/logs \\
        --out out/report.png [--samples samples/bvh]

Panels: the conv autoencoder's loss (from the ``locostyle train`` log), every
primitive's VAE loss (the histories stored in the library), the CVAE loss of every
added style (from the ``locostyle add-style`` logs), and a style check: posture and
speed of walks generated in each style next to the style's example clips.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT / "addon") not in sys.path:
    sys.path.insert(0, str(ROOT / "addon"))

AE_LINE = re.compile(r"autoencoder\s+([\d.]+)%\s+epoch (\d+)/(\d+) loss ([-+\d.eE]+|nan)")
CVAE_LINE = re.compile(r"cvae\s+([\d.]+)%\s+(\S+) epoch (\d+)/(\d+) loss ([-+\d.eE]+|nan)")
STYLE_COLOURS = {"neutral": "#999999", "old": "#d98c33", "proud": "#3373e6", "tired": "#73b359"}


def parse_ae(log: Path):
    """(epochs, losses) of the autoencoder from a train log (progress lines)."""
    pts = {}
    if log.is_file():
        for line in log.read_text(encoding="utf-8", errors="replace").splitlines():
            m = AE_LINE.search(line)
            if m:
                pts[int(m.group(2))] = float(m.group(4))
    ep = sorted(pts)
    return np.array(ep, dtype=float), np.array([pts[e] for e in ep])


def parse_cvae(log: Path):
    """{primitive: (epochs, losses)} of one add-style log."""
    out = {}
    if log.is_file():
        for line in log.read_text(encoding="utf-8", errors="replace").splitlines():
            m = CVAE_LINE.search(line)
            if m:
                out.setdefault(m.group(2), {})[int(m.group(3))] = float(m.group(5))
    return {k: (np.array(sorted(v), dtype=float), np.array([v[e] for e in sorted(v)]))
            for k, v in out.items()}


def walk_stats(positions: np.ndarray, frame_time: float):
    """(speed m/s, trunk lean deg, head drop m) of a walk's steady part."""
    from locostyle import skeleton as sk

    p = np.asarray(positions, dtype=np.float64)
    v = np.linalg.norm(np.diff(p[:, 0, [0, 2]], axis=0), axis=1) / frame_time
    steady = v > 0.8 * np.percentile(v, 95)
    d = p[-1, 0, [0, 2]] - p[0, 0, [0, 2]]
    d /= max(np.linalg.norm(d), 1e-9)
    neck = p[:, sk.JOINT_INDEX["Neck"]] - p[:, sk.HIPS]
    lean = np.degrees(np.arctan2(neck[:, [0, 2]] @ d, neck[:, 1]))[:-1]
    head = (p[:, sk.JOINT_INDEX["Head"], 1] - p[:, sk.JOINT_INDEX["Neck"], 1])[:-1]
    return float(np.median(v[steady])), float(np.median(lean[steady])), float(np.median(head[steady]))


def style_check(lib, samples: Path, n: int = 3):
    """Per style: stats of generated walks and of the style's example clips."""
    from locostyle import dataset, synthesis

    rows = []
    for style in lib.styles:
        gen = [walk_stats(g.positions, g.frame_time) for g in
               (synthesis.generate_motion(lib, style=style, steps=10, seed=s, consistent=True)
                for s in range(n))]
        key = "normal" if style == "neutral" else style
        files = sorted(samples.glob(f"*_{key}_*.bvh")) if samples.is_dir() else []
        ex = [walk_stats(*dataset.load_canonical(f)) for f in files[:6]]
        rows.append((style, np.mean(gen, 0), np.mean(ex, 0) if ex else None))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", required=True, type=Path)
    ap.add_argument("--logs", type=Path, default=ROOT / "out" / "logs")
    ap.add_argument("--samples", type=Path, default=ROOT / "samples" / "bvh")
    ap.add_argument("--out", required=True, type=Path)
    args = ap.parse_args(argv)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from locostyle.library import Library

    lib = Library.load(str(args.library))
    info = lib.info()
    fig = plt.figure(figsize=(15, 9.5), dpi=90)
    gs = fig.add_gridspec(2, 3, hspace=0.35, wspace=0.28)
    fig.suptitle(f"LocoStyle training report: {args.library.name}", fontsize=15)

    # (a) autoencoder
    ax = fig.add_subplot(gs[0, 0])
    ep, loss = parse_ae(args.logs / "train.log")
    if len(ep):
        ax.plot(ep, loss, "k.-", ms=3)
    final = lib.timings.get("autoencoder_final_loss")
    epochs_ae = lib.settings.get("epochs_ae")
    if isinstance(final, (int, float)) and np.isfinite(final) and epochs_ae:
        ax.plot([epochs_ae], [final], "ro", label=f"final {final:.3g}")
        ax.legend()
    ax.set_yscale("log")
    ax.set_title("conv autoencoder (feature space)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("training loss")
    ax.grid(alpha=0.3)

    # (b) VAEs per primitive
    ax = fig.add_subplot(gs[0, 1])
    for name, p in sorted(lib.primitives.items()):
        h = np.asarray(p.history, dtype=float)
        if h.size:
            ax.plot(np.arange(1, h.size + 1), h, label=f"{name.split('_', 1)[1]} ({len(p.durations)})")
    ax.set_yscale("log")
    ax.set_title("neutral VAE per primitive (instances)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss (reconstruction + KL)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    # (c) CVAEs per style
    ax = fig.add_subplot(gs[0, 2])
    styles = [s for s in lib.styles if s != "neutral"]
    labelled = False
    for style in styles:
        stored = lib.style_models[style].history
        if stored:  # per-epoch losses kept in the library (every epoch of every primitive)
            curves = {prim: (np.arange(1, len(h) + 1, dtype=float), np.asarray(h, dtype=float))
                      for prim, h in stored.items()}
        else:       # libraries written before histories were stored: the logged progress lines
            curves = parse_cvae(args.logs / f"add-style-{style}.log")
        shown = 0
        for prim, (e, l) in sorted(curves.items()):
            if prim.endswith(("_leftStance", "_rightStance")) and len(e):
                ax.plot(e, l, ".-", ms=3, color=STYLE_COLOURS.get(style),
                        label=style if shown == 0 else None)
                shown += 1
        labelled = labelled or shown > 0
    ax.set_yscale("log")
    ax.set_title("style CVAEs, steady steps (content + KL + style)")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss")
    if labelled:
        ax.legend()
    else:
        ax.text(0.5, 0.5, "no CVAE progress lines in the add-style logs\n(training too short)",
                ha="center", va="center", transform=ax.transAxes)
    ax.grid(alpha=0.3)

    # (d) style check
    try:
        rows = style_check(lib, args.samples)
    except Exception as exc:  # the report must not fail because sampling did
        rows = []
        print(f"style check skipped: {exc}", file=sys.stderr)
    for col, (idx, label) in enumerate(((0, "walking speed (m/s)"), (1, "trunk lean (deg, + forward)"))):
        ax = fig.add_subplot(gs[1, col])
        x = np.arange(len(rows))
        ax.bar(x - 0.2, [r[1][idx] for r in rows], 0.4, label="generated (as in the demo)",
               color=[STYLE_COLOURS.get(r[0], "#aa66cc") for r in rows])
        ax.bar(x + 0.2, [r[2][idx] if r[2] is not None else 0 for r in rows], 0.4,
               label="examples / training data", color="white", edgecolor="k", hatch="//")
        ax.set_xticks(x, [r[0] for r in rows])
        ax.set_title(f"style check: {label}")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3, axis="y")

    # (e) summary
    ax = fig.add_subplot(gs[1, 2])
    ax.axis("off")
    t = lib.timings
    lines = [f"training files: {info['training_files']}",
             f"conv AE: {lib.convae_config.get('filters')} filters, kernel "
             f"{lib.convae_config.get('kernel')}, window {lib.convae_config.get('window')}",
             f"VAE: hidden {lib.vae_config.get('hidden')}, latent {lib.vae_config.get('latent')}",
             f"epochs: AE {lib.settings.get('epochs_ae')}, VAE {lib.settings.get('epochs_vae')}, "
             f"style {lib.settings.get('epochs_style')}",
             "neutral training: " + ", ".join(f"{k} {v:.0f} s" for k, v in t.items()
                                              if isinstance(v, (int, float)) and k in
                                              ("autoencoder", "vae", "total")),
             "", "styles:"]
    for name, d in info["style_details"].items():
        if name == "neutral":
            continue
        lines.append(f"  {name}: {len(d['examples'])} examples, alpha {d['alpha']:g}, "
                     f"{d['epochs']} epochs, {d['seconds']:.0f} s")
    lines.append("")
    lines.append("mean step durations (s):")
    for prim in ("walk_leftStance", "walk_rightStance"):
        if prim in lib.primitives:
            parts = [f"{s} {lib.duration_model(prim, s).sample(400, np.random.default_rng(0)).mean():.2f}"
                     for s in lib.styles]
            lines.append(f"  {prim.split('_', 1)[1]}: " + ", ".join(parts))
    ax.text(0.0, 1.0, "\n".join(lines), va="top", ha="left", family="monospace", fontsize=9,
            transform=ax.transAxes)

    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(".partial_" + args.out.name)
    fig.savefig(tmp, format="png")
    plt.close(fig)
    os.replace(tmp, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
