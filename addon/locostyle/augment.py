"""Variations of neutral motion that widen the autoencoder's feature space towards styles.

The autoencoder is trained on the neutral database only, yet it must also encode and
decode the style examples and whatever the style models produce. Trained on neutral
walks alone it reconstructs elderly and active steps 5-10x worse than neutral ones
(docs/quality.md). ``augment_clips`` makes plausible variations of neutral clips in the
66-number frame space (``locostyle.features``), each clip with its own random draw:

- **tempo**: a clip's root velocities scaled by r (0.75..1.35; slow or brisk walking);
- **amplitude**: every joint's motion about its mean over the clip scaled by s
  (0.7..1.4), the local velocities with it (small, lazy or big, energetic movement);
- **lean**: the upper body (spine, chest, neck, head, shoulders and arms) rotated about
  the sideways axis through the hips by up to +-14 degrees (stooped or upright);
- **crouch**: the hips and everything above lowered by up to 6 cm, the knees bending
  forward to keep the feet where they were (approximately: the knee moves forward by the
  lost height) (bent-kneed or stiff walking);
- **mirror**: left and right swapped (half of the clips).

Only the autoencoder sees these; the VAEs and the motion graph learn from real clips.
"""
from __future__ import annotations

import numpy as np

from . import skeleton as sk

_UPPER = [sk.JOINT_INDEX[n] for n in ("Spine", "Chest", "Neck", "Head", "Shoulder_L", "UpperArm_L",
                                       "LowerArm_L", "Hand_L", "Shoulder_R", "UpperArm_R",
                                       "LowerArm_R", "Hand_R")]
_ABOVE_KNEES = [sk.HIPS, sk.UPPER_LEG_L, sk.UPPER_LEG_R] + _UPPER
_KNEES = [sk.JOINT_INDEX["LowerLeg_L"], sk.JOINT_INDEX["LowerLeg_R"]]

#: ranges of the random draws (see the module doc)
TEMPO = (0.75, 1.35)
AMPLITUDE = (0.7, 1.4)
LEAN_DEG = 14.0
CROUCH_M = 0.06


def augment_clips(clips: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Augmented copies (n, T, 66) of un-normalised feature clips (n, T, 66)."""
    from .training import mirror_features
    x = np.array(clips, dtype=np.float64, copy=True)
    n = x.shape[0]
    pos = x[..., :63].reshape(n, x.shape[1], 21, 3)
    # amplitude about each clip's mean pose
    s = rng.uniform(*AMPLITUDE, size=n)[:, None, None, None]
    mean = pos.mean(axis=1, keepdims=True)
    pos[:] = mean + s * (pos - mean)
    # lean of the upper body about the sideways (x) axis through the hips
    a = np.radians(rng.uniform(-LEAN_DEG, LEAN_DEG, size=n))[:, None, None]
    hips = pos[:, :, :1, :]
    rel = pos[:, :, _UPPER, :] - hips
    c, si = np.cos(a), np.sin(a)
    y, z = rel[..., 1], rel[..., 2]
    rel_y = c * y - si * z
    rel_z = si * y + c * z
    pos[:, :, _UPPER, 1] = hips[..., 1] + rel_y
    pos[:, :, _UPPER, 2] = hips[..., 2] + rel_z
    # crouch: lower the body above the knees, push the knees forward by the lost height
    d = rng.uniform(0.0, CROUCH_M, size=n)[:, None, None]
    pos[:, :, _ABOVE_KNEES, 1] -= d
    pos[:, :, _KNEES, 1] -= 0.5 * d
    pos[:, :, _KNEES, 2] += d
    x[..., :63] = pos.reshape(n, x.shape[1], 63)
    # tempo of the root (and the amplitude's effect on nothing else: root velocities
    # are world motion)
    r = rng.uniform(*TEMPO, size=n)[:, None, None]
    x[..., 63:66] *= r
    out = x.astype(np.float32)
    flip = rng.random(n) < 0.5
    if flip.any():
        out[flip] = mirror_features(out[flip])
    return out


__all__ = ["augment_clips"]
