#!/usr/bin/env python3
"""Prepare real motion capture for LocoStyle: canonical joint names, centimetres, and
file names that say the content and the style.

LocoStyle's loader recognises the 21 canonical joint names (and the CMU and Mixamo
namings) and guesses units from the leg length; its tools filter files by names of the
form ``{prefix}_{content}_{style}_{id}.bvh`` (as in the Bandai-Namco data). Other
collections need their joints renamed, their units fixed or their files renamed; this
script does all three and writes new BVH files (the originals are not touched)::

    /usr/bin/python3 samples/prepare_capture.py --source cmu --style normal \\
        --out data/cmu-walks ~/cmu-bvh/16/16_15.bvh ~/cmu-bvh/16/16_16.bvh
    /usr/bin/python3 samples/prepare_capture.py --source 100style \\
        --out data/100style ~/100STYLE/Neutral/Neutral_FW.bvh ~/100STYLE/Old/Old_FW.bvh

Sources:
- ``cmu``: the BVH conversion of the CMU Graphics Lab Motion Capture Database
  (Hips, LowerBack, Spine, Spine1, Neck, Neck1, Head, LeftShoulder, LeftArm, ...,
  LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase); lengths in the ASF unit of 0.45 inch.
  The style comes from ``--style`` (default normal).
- ``100style``: the 100STYLE dataset (Mason et al. 2022; Hips, Chest..Chest4, Neck,
  Head, LeftCollar, LeftShoulder, LeftElbow, LeftWrist, LeftHip, LeftKnee, LeftAnkle,
  LeftToe and the right side). Style and content come from the file name
  ``{Style}_{Code}.bvh`` (``Neutral`` becomes ``normal``; ``FW`` forward walking ->
  ``walk``, ``FR`` -> ``run``, others keep their code).
- ``canonical``: files already on the canonical names; only units and names are fixed.

Joints are renamed by ``--map`` when given (a JSON file ``{"Hips": "pelvis", ...}``,
canonical name -> source name, as ``locostyle.skeleton`` reads it).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT / "addon") not in sys.path:
    sys.path.insert(0, str(ROOT / "addon"))

# canonical name -> source joint name
MAPS = {
    "cmu": {"Hips": "Hips", "Spine": "Spine", "Chest": "Spine1", "Neck": "Neck", "Head": "Head",
            **{f"{c}_{s[0]}": f"{s}{n}" for s in ("Left", "Right") for c, n in
               (("Shoulder", "Shoulder"), ("UpperArm", "Arm"), ("LowerArm", "ForeArm"),
                ("Hand", "Hand"), ("UpperLeg", "UpLeg"), ("LowerLeg", "Leg"),
                ("Foot", "Foot"), ("Toes", "ToeBase"))}},
    "100style": {"Hips": "Hips", "Spine": "Chest", "Chest": "Chest4", "Neck": "Neck",
                 "Head": "Head",
                 **{f"{c}_{s[0]}": f"{s}{n}" for s in ("Left", "Right") for c, n in
                    (("Shoulder", "Collar"), ("UpperArm", "Shoulder"), ("LowerArm", "Elbow"),
                     ("Hand", "Wrist"), ("UpperLeg", "Hip"), ("LowerLeg", "Knee"),
                     ("Foot", "Ankle"), ("Toes", "Toe"))}},
    "canonical": {},
}
# metres per file unit where the source fixes it (None: decide from the leg length)
UNITS = {"cmu": 0.0254 / 0.45, "100style": None, "canonical": None}
CONTENT_100STYLE = {"FW": "walk", "FR": "run", "BW": "walkback", "BR": "runback",
                    "SW": "walkside", "SR": "runside", "ID": "idle"}


def leg_length(motion) -> float:
    """Rest-pose hip-to-ankle length in file units (mean of both sides)."""
    from locostyle import skeleton as sk

    idx = sk.map_motion(motion)
    rest = sk.rest_positions(motion.parents, motion.offsets)[idx]
    return 0.5 * float(np.linalg.norm(rest[sk.UPPER_LEG_L] - rest[sk.FOOT_L]) +
                       np.linalg.norm(rest[sk.UPPER_LEG_R] - rest[sk.FOOT_R]))


def convert(path: Path, source: str, mapping: dict, style: str | None, content: str | None,
            out_dir: Path, index: int) -> Path:
    """Write one converted file; returns its path."""
    from locostyle import bvh

    m = bvh.read(str(path))
    rename = {src: canon for canon, src in mapping.items()}
    names = [rename.get(n, n) for n in m.joint_names]
    renamed = bvh.Motion.from_arrays(names, m.parents, m.offsets, m.channels, m.frame_time,
                                     m.values, m.end_site_parents, m.end_site_offsets)
    per_unit = UNITS[source]
    if per_unit is None:
        leg = leg_length(renamed)
        per_unit = 1.0 if leg < 3.0 else (0.01 if leg < 300.0 else 0.001)
    scale = np.float32(per_unit * 100.0)            # file units -> centimetres
    values = np.array(renamed.values, dtype=np.float32, copy=True)
    col = 0
    for chans in renamed.channels:
        for c in chans:
            if c.lower().endswith("position"):
                values[:, col] *= scale
            col += 1
    out = bvh.Motion.from_arrays(names, renamed.parents, np.asarray(renamed.offsets) * scale,
                                 renamed.channels, renamed.frame_time, values,
                                 renamed.end_site_parents,
                                 np.asarray(renamed.end_site_offsets) * scale)
    stem = path.stem
    if source == "100style":
        m_ = re.match(r"(.+?)_([A-Z]+\d*)$", stem)
        file_style = m_.group(1) if m_ else stem
        code = m_.group(2) if m_ else "clip"
        style = style or ("normal" if file_style.lower() == "neutral" else file_style.lower())
        content = content or CONTENT_100STYLE.get(code, code.lower())
    style = re.sub(r"[^a-z0-9]+", "", (style or "normal").lower()) or "normal"
    content = re.sub(r"[^a-z0-9-]+", "", (content or "walk").lower()) or "walk"
    target = out_dir / f"dataset-{source}_{content}_{style}_{index:03d}.bvh"
    bvh.write(str(target), out, precision=4)
    return target


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+", type=Path, help="BVH files to convert")
    ap.add_argument("--source", choices=sorted(MAPS), required=True)
    ap.add_argument("--out", type=Path, required=True, help="output folder")
    ap.add_argument("--style", help="style of every file (default: from the name, or normal)")
    ap.add_argument("--content", help="content of every file (default: from the name, or walk)")
    ap.add_argument("--map", type=Path, help="JSON joint map {canonical: source name}")
    args = ap.parse_args(argv)
    mapping = dict(MAPS[args.source])
    if args.map:
        mapping = json.loads(args.map.read_text(encoding="utf-8"))
    args.out.mkdir(parents=True, exist_ok=True)
    start = len(list(args.out.glob("dataset-*.bvh")))
    for k, f in enumerate(args.files):
        target = convert(f, args.source, mapping, args.style, args.content, args.out, start + k + 1)
        print(f"{f} -> {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
