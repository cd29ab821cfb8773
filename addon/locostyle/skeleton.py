"""The canonical 21-joint skeleton and the mapping of other skeletons onto it.

Every motion enters LocoStyle as positions of the 21 canonical joints
(``CANONICAL_JOINTS``, in this exact order, parents in ``CANONICAL_PARENTS``).
A source skeleton is mapped by joint names:

- built-in maps: ``"mocap"`` (the skeleton of ../shared/mocap, which has an extra
  ``joint_Root`` at the ground that is skipped), ``"cmu"`` (the usual CMU BVH
  naming: Hips, LowerBack, Spine, Spine1, Neck, Neck1, Head, LeftShoulder,
  LeftArm, ... LeftUpLeg, LeftLeg, LeftFoot, LeftToeBase) and ``"mixamo"``
  (``mixamorig:Hips``, Spine, Spine1, Spine2, ...); names compare without case
  and without a ``namespace:`` prefix;
- a user map: a dict or a JSON file ``{"Hips": "pelvis", "Spine": "spine_01", ...}``
  (canonical name -> source joint name; every canonical joint must be given).

``map_motion(motion)`` picks the built-in map automatically: among those that map all
21 joints, the one whose joints best follow the canonical hierarchy (fewest source
bones between each joint and its canonical parent; Mixamo names also satisfy the CMU
map, but there the shoulders hang from Spine2, not Spine1). A skeleton that no map covers raises ``ValueError`` naming
the missing canonical joints.
"""
from __future__ import annotations

import hashlib
import json
import os
from typing import Mapping, Sequence, Union

import numpy as np

CANONICAL_JOINTS = (
    "Hips", "Spine", "Chest", "Neck", "Head",
    "Shoulder_L", "UpperArm_L", "LowerArm_L", "Hand_L",
    "Shoulder_R", "UpperArm_R", "LowerArm_R", "Hand_R",
    "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
    "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R",
)
CANONICAL_PARENTS = np.array(
    [-1, 0, 1, 2, 3,
     2, 5, 6, 7,
     2, 9, 10, 11,
     0, 13, 14, 15,
     0, 17, 18, 19], dtype=np.int32)
N_JOINTS = len(CANONICAL_JOINTS)
JOINT_INDEX = {name: i for i, name in enumerate(CANONICAL_JOINTS)}

# Indices used by the feature and contact code.
HIPS = 0
UPPER_LEG_L, UPPER_LEG_R = JOINT_INDEX["UpperLeg_L"], JOINT_INDEX["UpperLeg_R"]
UPPER_ARM_L, UPPER_ARM_R = JOINT_INDEX["UpperArm_L"], JOINT_INDEX["UpperArm_R"]
SHOULDER_L, SHOULDER_R = JOINT_INDEX["Shoulder_L"], JOINT_INDEX["Shoulder_R"]
FOOT_L, TOES_L = JOINT_INDEX["Foot_L"], JOINT_INDEX["Toes_L"]
FOOT_R, TOES_R = JOINT_INDEX["Foot_R"], JOINT_INDEX["Toes_R"]


def _limb_map(shoulder, upper_arm, lower_arm, hand, upper_leg, lower_leg, foot, toes) -> dict:
    """Both sides of a naming scheme that uses 'Left'/'Right' prefixes."""
    out = {}
    for side, word in (("L", "Left"), ("R", "Right")):
        out[f"Shoulder_{side}"] = word + shoulder
        out[f"UpperArm_{side}"] = word + upper_arm
        out[f"LowerArm_{side}"] = word + lower_arm
        out[f"Hand_{side}"] = word + hand
        out[f"UpperLeg_{side}"] = word + upper_leg
        out[f"LowerLeg_{side}"] = word + lower_leg
        out[f"Foot_{side}"] = word + foot
        out[f"Toes_{side}"] = word + toes
    return out


BUILTIN_MAPS: dict = {
    # ../shared/mocap (Bandai-Namco): the canonical names themselves (joint_Root is skipped).
    "mocap": {name: name for name in CANONICAL_JOINTS},
    # CMU BVH conversions: Hips-LowerBack-Spine-Spine1-(Neck-Neck1-Head | shoulders).
    "cmu": dict({"Hips": "Hips", "Spine": "Spine", "Chest": "Spine1", "Neck": "Neck",
                 "Head": "Head"},
                **_limb_map("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot",
                            "ToeBase")),
    # Mixamo: mixamorig:Hips-Spine-Spine1-Spine2-(Neck-Head | shoulders).
    "mixamo": dict({"Hips": "Hips", "Spine": "Spine1", "Chest": "Spine2", "Neck": "Neck",
                    "Head": "Head"},
                   **_limb_map("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg", "Foot",
                               "ToeBase")),
}
AUTO_ORDER = ("mocap", "cmu", "mixamo")

MappingSpec = Union[None, str, os.PathLike, Mapping[str, str]]


def normalize_name(name: str) -> str:
    """Joint name for comparison: without a 'namespace:' prefix, lower case."""
    return name.rsplit(":", 1)[-1].strip().lower()


def load_map_file(path: Union[str, os.PathLike]) -> dict:
    """Read a user JSON map {canonical name: source joint name}."""
    with open(path, "r", encoding="utf-8") as fh:
        try:
            data = json.load(fh)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not a valid JSON joint map ({exc})") from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                             for k, v in data.items()):
        raise ValueError(f"{path}: a joint map must be a JSON object "
                         "{\"canonical joint\": \"source joint name\", ...}")
    unknown = sorted(set(data) - set(CANONICAL_JOINTS))
    if unknown:
        raise ValueError(f"{path}: unknown canonical joints {unknown}; expected names from "
                         f"{list(CANONICAL_JOINTS)}")
    return data


def _resolve(joint_names: Sequence[str], table: Mapping[str, str]):
    """Indices of the canonical joints in joint_names (-1 where missing)."""
    lookup = {}
    for i, name in enumerate(joint_names):
        lookup.setdefault(normalize_name(name), i)
    out = []
    for canon in CANONICAL_JOINTS:
        src = table.get(canon)
        out.append(lookup.get(normalize_name(src), -1) if src is not None else -1)
    return np.array(out, dtype=np.int64)


def _missing(indices: np.ndarray) -> list:
    return [CANONICAL_JOINTS[i] for i in np.flatnonzero(indices < 0)]


def hierarchy_cost(parents: Sequence[int], indices: np.ndarray) -> int:
    """How well a mapping follows the canonical hierarchy: the number of source bones
    between each mapped joint and its mapped canonical parent, summed (a joint that is
    not a descendant of its canonical parent's joint costs 1000)."""
    parents = list(parents)
    cost = 0
    for c in range(1, N_JOINTS):
        j, target, hops = int(indices[c]), int(indices[CANONICAL_PARENTS[c]]), 0
        while j >= 0 and j != target and hops <= len(parents):
            j = parents[j]
            hops += 1
        cost += hops if j == target else 1000
    return cost


def map_joint_names(joint_names: Sequence[str], mapping: MappingSpec = None,
                    parents: Sequence[int] | None = None) -> np.ndarray:
    """21 indices into joint_names, in canonical order.

    mapping: None (automatic: among the built-in maps that cover every joint, the one
    that best follows the canonical hierarchy when parents are given, else the first),
    a built-in map name ("mocap", "cmu", "mixamo"), a path to a JSON map file,
    or a dict {canonical: source name}. Raises ValueError listing the missing
    canonical joints when the skeleton cannot be mapped."""
    names = list(joint_names)
    if mapping is None:
        best, complete = None, []
        for key in AUTO_ORDER:
            idx = _resolve(names, BUILTIN_MAPS[key])
            if (idx >= 0).all():
                if parents is None:
                    return idx
                complete.append((hierarchy_cost(parents, idx), len(complete), idx))
            if best is None or (idx >= 0).sum() > (best[1] >= 0).sum():
                best = (key, idx)
        if complete:
            return min(complete, key=lambda t: (t[0], t[1]))[2]
        raise ValueError(
            "cannot map this skeleton onto the 21 canonical joints: missing "
            f"{_missing(best[1])} (closest built-in map: '{best[0]}'; built-in maps: "
            f"{list(AUTO_ORDER)}; give a JSON map {{canonical: source name}} for others). "
            f"Source joints: {names}")
    if isinstance(mapping, Mapping):
        table, label = dict(mapping), "the given joint map"
    elif isinstance(mapping, str) and mapping in BUILTIN_MAPS:
        table, label = BUILTIN_MAPS[mapping], f"built-in map '{mapping}'"
    elif isinstance(mapping, (str, os.PathLike)):
        if not os.path.exists(mapping):
            raise ValueError(f"joint map '{mapping}' is neither a built-in map "
                             f"{list(BUILTIN_MAPS)} nor an existing JSON file")
        table, label = load_map_file(mapping), f"joint map {mapping}"
    else:
        raise ValueError(f"mapping must be None, a built-in map name, a JSON path or a dict, "
                         f"not {type(mapping).__name__}")
    idx = _resolve(names, table)
    if (idx < 0).any():
        missing = _missing(idx)
        detail = ", ".join(f"{c} (expected '{table[c]}')" if c in table else f"{c} (not in map)"
                           for c in missing)
        raise ValueError(f"cannot map this skeleton with {label}: missing canonical joints "
                         f"{missing}: {detail}. Source joints: {names}")
    return idx


def map_motion(motion, mapping: MappingSpec = None) -> np.ndarray:
    """21 indices into motion.joint_names, in canonical order (see map_joint_names)."""
    return map_joint_names(motion.joint_names, mapping, motion.parents)


def rest_positions(parents: Sequence[int], offsets: np.ndarray) -> np.ndarray:
    """Rest-pose joint positions (no rotations): each joint's offset summed along its chain."""
    parents = np.asarray(parents)
    offsets = np.asarray(offsets, dtype=np.float64)
    pos = np.zeros_like(offsets)
    for j in range(len(parents)):
        p = parents[j]
        pos[j] = offsets[j] + (pos[p] if p >= 0 else 0.0)
    return pos


def bone_lengths(positions: np.ndarray) -> np.ndarray:
    """Lengths of the 20 canonical bones (child index 1..20) from (..., 21, 3) positions."""
    positions = np.asarray(positions)
    child = np.arange(1, N_JOINTS)
    return np.linalg.norm(positions[..., child, :] - positions[..., CANONICAL_PARENTS[child], :],
                          axis=-1)


def skeleton_fingerprint(joint_names: Sequence[str], lengths_m: Sequence[float],
                         decimals: int = 3) -> str:
    """Stable hex hash (sha256, 16 chars) of the joint names and the bone lengths
    rounded to `decimals` (metres), for model files to recognise their skeleton."""
    rounded = [round(float(x), decimals) + 0.0 for x in lengths_m]
    text = json.dumps({"joints": list(joint_names),
                       "bones": [f"{x:.{decimals}f}" for x in rounded]}, sort_keys=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def motion_fingerprint(motion, mapping: MappingSpec = None, scale: float = 0.01) -> str:
    """Fingerprint of a BVH motion's skeleton as mapped onto the canonical joints: the
    source names in canonical order plus the 20 rest-pose bone lengths (file units x scale,
    metres; the mocap is centimetres, hence 0.01)."""
    idx = map_motion(motion, mapping)
    rest = rest_positions(motion.parents, motion.offsets)[idx] * scale
    return skeleton_fingerprint([motion.joint_names[i] for i in idx], bone_lengths(rest))
