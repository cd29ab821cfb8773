"""Poses from joint positions: rotation fitting, forward kinematics and leg IK (C core).

The model generates world positions of the 21 canonical joints. To write BVH (or drive
any rotation-based rig) the rotations are fitted in C (``ls_pose.h``):

* every bone points at its primary child with the skeleton's own bone lengths;
* the twist about the bone comes from neighbouring joints: the hips from the
  hip/spine triangle (spine up, hips across), the spine from hips + shoulders across,
  the chest and neck from the shoulders, the clavicles from the chest's up vector, and
  arms, legs and feet from the plane of their upper/lower segments (the bend normal),
  falling back smoothly to the parent's twist when the limb is straight.

The canonical rest pose (``rest_offsets``) is a T-pose facing +Z with Y up: spine and
neck straight up, arms along +-X (left = +X), legs straight down, feet forward; the
hip and chest "triangles" keep the geometry measured in the data.

``fit_rotations`` returns BVH channel values (root position, then three Euler angles
in degrees per joint, default order ZXY: Zrotation Xrotation Yrotation); ``fk`` is the
inverse. ``leg_ik`` pins a foot with analytic two-bone IK on positions.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from . import _native
from . import skeleton as sk

J = sk.JOINT_INDEX
TWIST_PARENT, TWIST_VECTOR, TWIST_BEND = 0, 1, 2
DEFAULT_ORDER = "ZXY"

LEGS = {
    "L": (J["UpperLeg_L"], J["LowerLeg_L"], J["Foot_L"], J["Toes_L"]),
    "R": (J["UpperLeg_R"], J["LowerLeg_R"], J["Foot_R"], J["Toes_R"]),
}


def canonical_rules():
    """(rules int32 (21, 6): primary, kind, a, b, c, d; hints float32 (21, 3)) for the
    canonical skeleton (see the module doc)."""
    rules = np.full((sk.N_JOINTS, 6), -1, dtype=np.int32)
    rules[:, 1] = TWIST_PARENT
    hints = np.zeros((sk.N_JOINTS, 3), dtype=np.float32)

    def vec(j, primary, a, b, c=-1, d=-1):
        rules[J[j]] = (J[primary], TWIST_VECTOR, J[a], J[b], J[c] if c != -1 else -1,
                       J[d] if d != -1 else -1)

    def bend(j, primary, a, b, c, hint):
        rules[J[j]] = (J[primary], TWIST_BEND, J[a], J[b], J[c], -1)
        hints[J[j]] = hint

    vec("Hips", "Spine", "UpperLeg_R", "UpperLeg_L")
    vec("Spine", "Chest", "UpperLeg_R", "UpperLeg_L", "Shoulder_R", "Shoulder_L")
    vec("Chest", "Neck", "Shoulder_R", "Shoulder_L")
    vec("Neck", "Head", "Shoulder_R", "Shoulder_L")
    for side, sign in (("L", 1.0), ("R", -1.0)):
        vec(f"Shoulder_{side}", f"UpperArm_{side}", "Chest", "Neck")
        arm = (f"UpperArm_{side}", f"LowerArm_{side}", f"Hand_{side}")
        bend(f"UpperArm_{side}", f"LowerArm_{side}", *arm, (0.0, -sign, 0.0))
        bend(f"LowerArm_{side}", f"Hand_{side}", *arm, (0.0, -sign, 0.0))
        leg = (f"UpperLeg_{side}", f"LowerLeg_{side}", f"Foot_{side}")
        bend(f"UpperLeg_{side}", f"LowerLeg_{side}", *leg, (1.0, 0.0, 0.0))
        bend(f"LowerLeg_{side}", f"Foot_{side}", *leg, (1.0, 0.0, 0.0))
        bend(f"Foot_{side}", f"Toes_{side}", f"LowerLeg_{side}", f"Foot_{side}",
             f"Toes_{side}", (-1.0, 0.0, 0.0))
    return rules, hints


def _frames(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Orthonormal frames (..., 3, 3) with columns u, v orthogonalised, u x v."""
    e1 = u / np.maximum(np.linalg.norm(u, axis=-1, keepdims=True), 1e-12)
    v = v - (v * e1).sum(-1, keepdims=True) * e1
    e2 = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)
    return np.stack([e1, e2, np.cross(e1, e2)], axis=-1)


def rest_offsets(positions: np.ndarray) -> np.ndarray:
    """Canonical T-pose offsets (21, 3) in metres from example positions (F, 21, 3):
    median bone lengths; the hips' and chest's children keep their median placement
    in the hip and chest frames."""
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 3 or pos.shape[1:] != (sk.N_JOINTS, 3) or len(pos) < 1:
        raise ValueError(f"positions must have shape (frames, 21, 3), got {pos.shape}")
    lengths = np.median(sk.bone_lengths(pos), axis=0)  # (20,) child 1..20
    L = {sk.CANONICAL_JOINTS[i + 1]: float(lengths[i]) for i in range(20)}
    off = np.zeros((sk.N_JOINTS, 3))
    rest_frame = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]).T  # up, left
    for centre, primary, a, b, children in (
            ("Hips", "Spine", "UpperLeg_R", "UpperLeg_L", ("Spine", "UpperLeg_L", "UpperLeg_R")),
            ("Chest", "Neck", "Shoulder_R", "Shoulder_L", ("Neck", "Shoulder_L", "Shoulder_R"))):
        c = J[centre]
        fr = _frames(pos[:, J[primary]] - pos[:, c], pos[:, J[b]] - pos[:, J[a]])
        for ch in children:
            local = np.einsum("fji,fj->fi", fr, pos[:, J[ch]] - pos[:, c])
            off[J[ch]] = rest_frame @ np.median(local, axis=0)
    # symmetrise the left/right pairs (mirror in x)
    for l_name, r_name in (("UpperLeg_L", "UpperLeg_R"), ("Shoulder_L", "Shoulder_R")):
        lo, ro = off[J[l_name]], off[J[r_name]]
        m = 0.5 * (lo + ro * np.array([-1.0, 1.0, 1.0]))
        off[J[l_name]] = m
        off[J[r_name]] = m * np.array([-1.0, 1.0, 1.0])
    off[J["Chest"]] = (0.0, L["Chest"], 0.0)
    off[J["Head"]] = (0.0, L["Head"], 0.0)
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name in ("UpperArm", "LowerArm", "Hand"):
            off[J[f"{name}_{side}"]] = (sign * L[f"{name}_{side}"], 0.0, 0.0)
        for name in ("LowerLeg", "Foot"):
            off[J[f"{name}_{side}"]] = (0.0, -L[f"{name}_{side}"], 0.0)
        toe_dir = np.array([0.0, -0.3, 1.0]) / np.linalg.norm([0.0, -0.3, 1.0])
        off[J[f"Toes_{side}"]] = toe_dir * L[f"Toes_{side}"]
    return off.astype(np.float32)


def _check_skeleton(parents, offsets):
    par = np.ascontiguousarray(parents, dtype=np.int32)
    off = np.ascontiguousarray(offsets, dtype=np.float32)
    if par.ndim != 1 or off.shape != (len(par), 3):
        raise ValueError(f"offsets must have shape ({len(par)}, 3) to match parents, got {off.shape}")
    return par, off


def fit_rotations(positions: np.ndarray, offsets: np.ndarray,
                  parents: Sequence[int] = sk.CANONICAL_PARENTS, order: str = DEFAULT_ORDER,
                  rules=None) -> np.ndarray:
    """BVH channel values (F, 3 + 3*J) fitted to world positions (F, J, 3): root position,
    then Euler angles in degrees (order e.g. "ZXY") per joint, continuous over frames."""
    par, off = _check_skeleton(parents, offsets)
    pos = np.ascontiguousarray(positions, dtype=np.float32)
    if pos.ndim != 3 or pos.shape[1:] != (len(par), 3):
        raise ValueError(f"positions must have shape (frames, {len(par)}, 3), got {pos.shape}")
    if rules is None:
        if len(par) != sk.N_JOINTS:
            raise ValueError("the default fitting rules are for the 21 canonical joints; pass rules")
        rules = canonical_rules()
    r_int = np.ascontiguousarray(rules[0], dtype=np.int32)
    r_hint = np.ascontiguousarray(rules[1], dtype=np.float32)
    out = np.empty((pos.shape[0], 3 + 3 * len(par)), dtype=np.float32)
    _native.pose_fit(par, off, r_int, r_hint, pos, pos.shape[0], order, out)
    return out


def fk(values: np.ndarray, offsets: np.ndarray, parents: Sequence[int] = sk.CANONICAL_PARENTS,
       order: str = DEFAULT_ORDER) -> np.ndarray:
    """World positions (F, J, 3) of channel values (F, 3 + 3*J) (root position + Euler degrees)."""
    par, off = _check_skeleton(parents, offsets)
    val = np.ascontiguousarray(values, dtype=np.float32)
    if val.ndim != 2 or val.shape[1] != 3 + 3 * len(par):
        raise ValueError(f"values must have shape (frames, {3 + 3 * len(par)}), got {val.shape}")
    out = np.empty((val.shape[0], len(par), 3), dtype=np.float32)
    _native.pose_fk(par, off, val, val.shape[0], order, out)
    return out


def leg_ik(positions: np.ndarray, side: str, targets: np.ndarray,
           weights: Optional[np.ndarray] = None, upper_len: float = 0.0,
           lower_len: float = 0.0) -> np.ndarray:
    """Pin one canonical leg ('L' or 'R'): the ankle goes to w*target + (1-w)*ankle, the
    knee keeps both bone lengths (<= 0: the frame's own) bending toward the current knee,
    the toe follows rigidly. Returns new positions (F, 21, 3); the input is not changed."""
    if side not in LEGS:
        raise ValueError(f"side must be 'L' or 'R', got {side!r}")
    pos = np.array(positions, dtype=np.float32, order="C", copy=True)
    if pos.ndim != 3 or pos.shape[1:] != (sk.N_JOINTS, 3):
        raise ValueError(f"positions must have shape (frames, 21, 3), got {pos.shape}")
    tg = np.ascontiguousarray(targets, dtype=np.float32)
    if tg.shape != (pos.shape[0], 3):
        raise ValueError(f"targets must have shape ({pos.shape[0]}, 3), got {tg.shape}")
    w = None
    if weights is not None:
        w = np.ascontiguousarray(weights, dtype=np.float32)
        if w.shape != (pos.shape[0],):
            raise ValueError(f"weights must have shape ({pos.shape[0]},), got {w.shape}")
    _native.pose_leg_ik(pos, pos.shape[0], sk.N_JOINTS, LEGS[side], tg, w,
                        float(upper_len), float(lower_len))
    return pos
