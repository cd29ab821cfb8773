"""Generated positions -> a BVH motion with rotations (fitted in C, ``locostyle.pose``).

The written skeleton is the library's canonical one: the 21 canonical joints with the
library's T-pose offsets (its own bone lengths), root ``Hips`` with six channels
(``Xposition Yposition Zposition Zrotation Xrotation Yrotation``), every other joint three
rotation channels (ZXY), end sites on Head, Hands and Toes. The root OFFSET is zero, so
readers that add the root's position channels to its offset and readers that replace
it agree. Units: centimetres by default (like most BVH files and ../shared/mocap).

``fit_report`` measures how far the exported motion's FK joint positions are from the
generated ones (bone lengths of the generated motion differ from the skeleton's, and
joints with several children can only match their primary child exactly).
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from . import pose
from . import skeleton as sk

ROOT_CHANNELS = ("Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation")
JOINT_CHANNELS = ("Zrotation", "Xrotation", "Yrotation")
UNIT_SCALE = {"m": 1.0, "cm": 100.0, "mm": 1000.0}
END_SITES = {"Head": (0.0, 0.12, 0.0), "Hand_L": (0.08, 0.0, 0.0), "Hand_R": (-0.08, 0.0, 0.0),
             "Toes_L": (0.0, 0.0, 0.05), "Toes_R": (0.0, 0.0, 0.05)}


def _skeleton_arrays(skeleton):
    names = list(skeleton.joint_names)
    parents = np.asarray(skeleton.parents, dtype=np.int32)
    offsets = np.asarray(skeleton.offsets, dtype=np.float32).copy()
    if names != list(sk.CANONICAL_JOINTS):
        raise ValueError("export: the skeleton must be the 21 canonical joints in canonical order")
    offsets[0] = 0.0
    return names, parents, offsets


def fit_values(positions: np.ndarray, skeleton) -> np.ndarray:
    """Channel values (F, 3 + 63) in metres/degrees fitted to positions (F, 21, 3)."""
    _, parents, offsets = _skeleton_arrays(skeleton)
    return pose.fit_rotations(positions, offsets, parents, order="ZXY")


def rigid_positions(positions: np.ndarray, skeleton) -> np.ndarray:
    """The positions (F, 21, 3) an exported BVH will hold: rotations fitted to the given
    positions on the skeleton's fixed bone lengths, then forward kinematics. Synthesis
    runs its foot clean-up on these, so the export no longer moves the cleaned feet."""
    _, parents, offsets = _skeleton_arrays(skeleton)
    vals = pose.fit_rotations(positions, offsets, parents, order="ZXY")
    return pose.fk(vals, offsets, parents, order="ZXY")


def positions_to_motion(positions: np.ndarray, skeleton, frame_time: float, units: str = "cm"):
    """A ``bvh.Motion`` whose FK follows positions (F, 21, 3) (metres, Y up)."""
    from . import bvh
    if units not in UNIT_SCALE:
        raise ValueError(f"units must be one of {sorted(UNIT_SCALE)}, got {units!r}")
    if not frame_time > 0:
        raise ValueError(f"frame_time must be positive, got {frame_time}")
    names, parents, offsets = _skeleton_arrays(skeleton)
    scale = UNIT_SCALE[units]
    vals = pose.fit_rotations(positions, offsets, parents, order="ZXY")
    vals[:, :3] *= scale
    channels = [ROOT_CHANNELS] + [JOINT_CHANNELS] * (len(names) - 1)
    es_par = np.array([names.index(n) for n in END_SITES], dtype=np.int32)
    es_off = np.array(list(END_SITES.values()), dtype=np.float32) * scale
    return bvh.Motion.from_arrays(names, parents, (offsets * scale).astype(np.float32), channels,
                                  float(frame_time), vals.astype(np.float32),
                                  end_site_parents=es_par, end_site_offsets=es_off)


def fit_report(positions: np.ndarray, skeleton, values: Optional[np.ndarray] = None) -> dict:
    """Distances (m) between the generated positions and the FK of the fitted rotations:
    mean and max over all joints and frames, and the per-joint means."""
    _, parents, offsets = _skeleton_arrays(skeleton)
    vals = fit_values(positions, skeleton) if values is None else values
    fkpos = pose.fk(vals, offsets, parents, order="ZXY")
    d = np.linalg.norm(fkpos - np.asarray(positions, dtype=np.float32), axis=-1)
    return {"mean_m": float(d.mean()), "max_m": float(d.max()),
            "per_joint_mean_m": {n: float(v) for n, v in zip(sk.CANONICAL_JOINTS, d.mean(axis=0))}}


def write_bvh(path, positions: np.ndarray, skeleton, frame_time: float, units: str = "cm") -> dict:
    """Fit and write one BVH file; returns fit_report of the written motion."""
    from . import bvh
    motion = positions_to_motion(positions, skeleton, frame_time, units)
    bvh.write(path, motion)
    return fit_report(positions, skeleton)
