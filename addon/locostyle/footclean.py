"""Foot clean-up of generated motion: detect contacts, pin planted feet with leg IK.

For each foot, contacts come from ``locostyle.contacts.detect_contacts`` (the same
detector as for real capture). During a planted interval the ankle is held at one
ground position (x, z: the interval's weighted mean, heavier in the middle, where the
foot is flattest; its height stays as generated), ramping in and out over ``ramp``
frames around the interval so the foot does not pop; the knee is re-solved with
analytic two-bone IK keeping the skeleton's bone lengths (``locostyle.pose.leg_ik``)
and the toe follows the ankle rigidly. ``clean_feet`` returns the new positions and the
foot sliding (m/s while planted) before and after.
"""
from __future__ import annotations

from typing import Optional, Tuple

import numpy as np

from . import contacts as ct
from . import pose
from . import skeleton as sk

DEFAULT_RAMP = 4


def pin_targets(positions: np.ndarray, planted: np.ndarray, ankle: int, ramp: int = DEFAULT_RAMP
                ) -> Tuple[np.ndarray, np.ndarray]:
    """Ankle targets (F, 3) and blend weights (F,) that hold the ankle still during each
    planted interval of one foot."""
    F = positions.shape[0]
    targets = positions[:, ankle].astype(np.float64).copy()
    weights = np.zeros(F)
    for start, end in ct.contact_intervals(planted):
        seg = positions[start:end, ankle].astype(np.float64)
        n = end - start
        w = np.sin(np.pi * (np.arange(n) + 0.5) / n) + 1e-3
        anchor = (seg[:, [0, 2]] * w[:, None]).sum(0) / w.sum()
        lo, hi = max(0, start - ramp), min(F, end + ramp)
        for f in range(lo, hi):
            if start <= f < end:
                wf = 1.0
            elif f < start:
                wf = 1.0 - (start - f) / (ramp + 1.0)
            else:
                wf = 1.0 - (f - end + 1) / (ramp + 1.0)
            if wf > weights[f]:
                weights[f] = wf
                targets[f, 0], targets[f, 2] = anchor
                targets[f, 1] = positions[f, ankle, 1]
    return targets.astype(np.float32), weights.astype(np.float32)


def clean_feet(positions: np.ndarray, frame_time: float, bone_lengths: Optional[np.ndarray] = None,
               ramp: int = DEFAULT_RAMP) -> Tuple[np.ndarray, dict]:
    """Pin planted feet. bone_lengths: the skeleton's 20 bone lengths (child 1..20; None:
    each frame's own). Returns (positions, {"sliding_before", "sliding_after"} in m/s,
    "planted_fraction")."""
    pos = np.ascontiguousarray(positions, dtype=np.float32)
    planted = ct.detect_contacts(pos, frame_time)
    before = ct.foot_sliding(pos, frame_time, planted)
    out = pos.copy()
    for side, col in (("L", ct.LEFT), ("R", ct.RIGHT)):
        hip, knee, ankle, toe = pose.LEGS[side]
        targets, weights = pin_targets(out, planted[:, col], ankle, ramp)
        up = float(bone_lengths[knee - 1]) if bone_lengths is not None else 0.0
        low = float(bone_lengths[ankle - 1]) if bone_lengths is not None else 0.0
        out = pose.leg_ik(out, side, targets, weights, up, low)
    after = ct.foot_sliding(out, frame_time, planted)
    return out, {"sliding_before": before, "sliding_after": after,
                 "planted_fraction": float(planted.mean()) if planted.size else 0.0}


__all__ = ["clean_feet", "pin_targets", "sk"]
