"""From BVH files to canonical positions: the 21 canonical joints in metres, Y up.

``load_canonical(path_or_motion)`` reads a BVH file (``locostyle.bvh``), maps its
skeleton onto the canonical joints (``locostyle.skeleton``) and converts file units to
metres. Units: ``units="auto"`` (default) decides from the rest-pose leg length
(hip to ankle, about 0.8-0.9 m for an adult): the first of metres, centimetres,
millimetres, CMU units (the CMU ASF/BVH length unit, 0.0254 / 0.45 m: cgspeed's CMU
BVH files have legs of about 15 units) and inches that puts the leg between 0.4 and
1.3 m; if none does, below 3 units is metres, below 300 centimetres, else millimetres.
Any scale can be given explicitly: ``units="inch"`` or ``units=0.0254`` (metres per
file unit).
"""
from __future__ import annotations

import os
from typing import Iterable, List, Tuple, Union

import numpy as np

from . import skeleton as sk

UNIT_SCALES = {"m": 1.0, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "in": 0.0254,
               "cmu": 0.0254 / 0.45}
AUTO_UNITS = ("m", "cm", "mm", "cmu", "inch")
LEG_RANGE = (0.4, 1.3)   # plausible hip-to-ankle length in metres


def detect_scale(motion, indices: np.ndarray | None = None) -> float:
    """Metres per file unit guessed from the rest-pose leg length (see the module doc)."""
    if indices is None:
        indices = sk.map_motion(motion)
    rest = sk.rest_positions(motion.parents, motion.offsets)[indices]
    leg = 0.5 * (np.linalg.norm(rest[sk.UPPER_LEG_L] - rest[sk.FOOT_L]) +
                 np.linalg.norm(rest[sk.UPPER_LEG_R] - rest[sk.FOOT_R]))
    if leg <= 0 or not np.isfinite(leg):
        # No usable rest pose: fall back on the hips' height range in the motion.
        leg = float(np.ptp(motion.positions()[:, indices[sk.HIPS], 1])) or 1.0
    for unit in AUTO_UNITS:
        if LEG_RANGE[0] <= leg * UNIT_SCALES[unit] <= LEG_RANGE[1]:
            return UNIT_SCALES[unit]
    if leg < 3.0:
        return 1.0
    if leg < 300.0:
        return 0.01
    return 0.001


def resolve_scale(motion, units: Union[str, float], indices: np.ndarray | None = None) -> float:
    """Metres per file unit for a units option ('auto', 'm', 'cm', 'mm', 'inch' or a number)."""
    if isinstance(units, (int, float)) and not isinstance(units, bool):
        if not units > 0:
            raise ValueError(f"units scale must be positive, got {units}")
        return float(units)
    if units == "auto":
        return detect_scale(motion, indices)
    if units in UNIT_SCALES:
        return UNIT_SCALES[units]
    raise ValueError(f"unknown units '{units}': expected 'auto', one of {sorted(UNIT_SCALES)} "
                     "or metres per file unit as a number")


def read_motion(path_or_motion):
    """A bvh.Motion from a path (read with locostyle.bvh) or the motion itself."""
    if isinstance(path_or_motion, (str, os.PathLike)):
        from . import bvh
        return bvh.read(os.fspath(path_or_motion))
    return path_or_motion


def load_canonical(path_or_motion, mapping: sk.MappingSpec = None,
                   units: Union[str, float] = "auto") -> Tuple[np.ndarray, float]:
    """(positions float32 (F, 21, 3) in metres with Y up, frame_time in seconds)."""
    motion = read_motion(path_or_motion)
    idx = sk.map_motion(motion, mapping)
    scale = resolve_scale(motion, units, idx)
    pos = np.asarray(motion.positions(), dtype=np.float32)[:, idx, :] * np.float32(scale)
    return np.ascontiguousarray(pos, dtype=np.float32), float(motion.frame_time)


def parse_name(path: Union[str, os.PathLike]) -> dict:
    """Content, style and id of a ../shared/mocap file name
    ('dataset-2_{content}_{style}_{id}.bvh'); empty strings where it does not match."""
    stem = os.path.splitext(os.path.basename(os.fspath(path)))[0]
    parts = stem.split("_")
    if len(parts) >= 4 and parts[0].startswith("dataset"):
        return {"content": parts[1], "style": parts[2], "id": parts[3]}
    return {"content": "", "style": "", "id": ""}


def action_of(path: Union[str, os.PathLike]) -> str:
    """'walk' or 'run' for a mocap file name (turn files are walks), '' otherwise."""
    content = parse_name(path)["content"]
    if content.startswith("walk"):
        return "walk"
    if content.startswith("run"):
        return "run"
    return ""


def find_files(paths: Iterable[Union[str, os.PathLike]], action: str | None = None,
               style: str | None = None, include_turns: bool = True) -> List[str]:
    """BVH files from files and folders, optionally filtered by action and style
    (by the mocap naming 'dataset-2_{content}_{style}_{id}.bvh')."""
    out = []
    for p in paths:
        p = os.fspath(p)
        if os.path.isdir(p):
            out.extend(os.path.join(p, n) for n in sorted(os.listdir(p))
                       if n.lower().endswith(".bvh"))
        else:
            out.append(p)
    res = []
    for f in out:
        info = parse_name(f)
        if action and action_of(f) != action:
            continue
        if not include_turns and "turn" in info["content"]:
            continue
        if style and info["style"] != style:
            continue
        res.append(f)
    return res
