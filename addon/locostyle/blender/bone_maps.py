"""Bone maps: which bone of a user's armature plays each of the 21 canonical joints.

Presets: the library's own names, Mixamo and CMU (from ``locostyle.skeleton``),
Rigify (metarig and generated ``DEF-`` bones), and the game-engine naming that
MakeHuman's "game engine" rig and Unreal use.  Names compare like the core does
(no ``namespace:`` prefix, no case); ``auto_map`` picks the preset that matches
most bones and fills gaps by keywords.
"""
from __future__ import annotations

import re
from typing import Iterable, Mapping

from .. import skeleton as sk

CANONICAL_JOINTS = tuple(sk.CANONICAL_JOINTS)


def _sided(table: Mapping[str, str], left: str, right: str) -> dict[str, str]:
    """Expand ``{'Shoulder': 'clavicle_{s}'}`` into both sides."""
    out = {}
    for part, pattern in table.items():
        out[f"{part}_L"] = pattern.format(s=left)
        out[f"{part}_R"] = pattern.format(s=right)
    return out


RIGIFY = dict({"Hips": "spine", "Spine": "spine.001", "Chest": "spine.003", "Neck": "spine.004",
               "Head": "spine.006"},
              **_sided({"Shoulder": "shoulder.{s}", "UpperArm": "upper_arm.{s}", "LowerArm": "forearm.{s}",
                        "Hand": "hand.{s}", "UpperLeg": "thigh.{s}", "LowerLeg": "shin.{s}",
                        "Foot": "foot.{s}", "Toes": "toe.{s}"}, "L", "R"))
GAME_ENGINE = dict({"Hips": "pelvis", "Spine": "spine_01", "Chest": "spine_03", "Neck": "neck_01",
                    "Head": "head"},
                   **_sided({"Shoulder": "clavicle_{s}", "UpperArm": "upperarm_{s}", "LowerArm": "lowerarm_{s}",
                             "Hand": "hand_{s}", "UpperLeg": "thigh_{s}", "LowerLeg": "calf_{s}",
                             "Foot": "foot_{s}", "Toes": "ball_{s}"}, "l", "r"))

PRESETS: dict[str, dict[str, str]] = {
    "LIBRARY": {name: name for name in CANONICAL_JOINTS},
    "MIXAMO": {k: "mixamorig:" + v for k, v in sk.BUILTIN_MAPS["mixamo"].items()},
    "RIGIFY": RIGIFY,
    "GAME_ENGINE": GAME_ENGINE,
    "CMU": dict(sk.BUILTIN_MAPS["cmu"]),
}
PRESET_LABELS = {
    "LIBRARY": "LocoStyle library", "MIXAMO": "Mixamo", "RIGIFY": "Rigify",
    "GAME_ENGINE": "Game engine (MakeHuman, Unreal)", "CMU": "CMU BVH",
}

# keyword fallback: (canonical part, patterns tried in order on normalised names)
KEYWORDS = {
    "Hips": [r"hips?$", r"pelvis", r"^root$"],
    "Spine": [r"spine_?0?1$", r"spine\.?001", r"spine$", r"abdomen", r"waist"],
    "Chest": [r"chest", r"spine_?0?[23]$", r"spine\.?003", r"upper_?chest", r"thorax"],
    "Neck": [r"neck"],
    "Head": [r"head$", r"head"],
    "Shoulder": [r"shoulder", r"clavicle", r"collar"],
    "UpperArm": [r"upper_?arm", r"^arm", r"arm$", r"bicep"],
    "LowerArm": [r"fore_?arm", r"lower_?arm", r"elbow"],
    "Hand": [r"hand$", r"wrist", r"hand"],
    "UpperLeg": [r"up_?leg", r"upper_?leg", r"thigh"],
    "LowerLeg": [r"lower_?leg", r"shin", r"calf", r"knee", r"^leg", r"leg$"],
    "Foot": [r"foot$", r"ankle", r"foot"],
    "Toes": [r"toe", r"ball"],
}
SIDE_PATTERNS = {
    "L": [r"(^|[._\s-])l($|[._\s-])", r"left", r"_l$", r"\.l$"],
    "R": [r"(^|[._\s-])r($|[._\s-])", r"right", r"_r$", r"\.r$"],
}


def normalize(name: str) -> str:
    """A bone name as compared: no 'namespace:' prefix, no Rigify 'DEF-', lower case."""
    name = sk.normalize_name(name)
    for prefix in ("def-", "org-"):
        if name.startswith(prefix):
            name = name[len(prefix):]
    return name


def resolve(preset: Mapping[str, str], bone_names: Iterable[str]) -> dict[str, str]:
    """The preset's entries that exist in ``bone_names`` (canonical -> actual bone name).
    A Rigify rig resolves to its deform (``DEF-``) bones when they exist."""
    names = list(bone_names)
    lookup: dict[str, str] = {}
    for n in sorted(names, key=lambda b: (not b.upper().startswith("DEF-"), b)):
        lookup.setdefault(normalize(n), n)
    return {joint: lookup[normalize(src)] for joint, src in preset.items() if normalize(src) in lookup}


def _side_of(name: str) -> str | None:
    low = name.lower()
    for side, patterns in SIDE_PATTERNS.items():
        if any(re.search(p, low) for p in patterns):
            return side
    return None


def keyword_match(joint: str, bone_names: Iterable[str], taken: set[str]) -> str | None:
    """A bone for ``joint`` found by keywords and side, or None."""
    part, _, side = joint.partition("_")
    candidates = [b for b in bone_names if b not in taken]
    for pattern in KEYWORDS.get(part, []):
        for b in candidates:
            low = normalize(b)
            stripped = re.sub(r"(left|right)", "", low)
            if re.search(pattern, stripped) and (not side or _side_of(low) == side):
                return b
    return None


def auto_map(bone_names: Iterable[str]) -> tuple[str, dict[str, str]]:
    """(best preset name, map canonical -> bone) for an armature's bone names: the
    preset with most matches, gaps filled by keyword matching."""
    names = list(bone_names)
    best_key, best = "LIBRARY", {}
    for key, preset in PRESETS.items():
        found = resolve(preset, names)
        if len(found) > len(best):
            best_key, best = key, found
    result = dict(best)
    taken = set(result.values())
    for joint in CANONICAL_JOINTS:
        if joint not in result:
            bone = keyword_match(joint, names, taken)
            if bone is not None:
                result[joint] = bone
                taken.add(bone)
    return best_key, {j: result[j] for j in CANONICAL_JOINTS if j in result}


def preset_map(preset: str, bone_names: Iterable[str]) -> dict[str, str]:
    """The named preset resolved against the armature's bones ('AUTO' runs auto_map)."""
    if preset == "AUTO":
        return auto_map(bone_names)[1]
    if preset not in PRESETS:
        raise ValueError(f"unknown bone-map preset '{preset}'; expected one of {['AUTO', *PRESETS]}")
    return resolve(PRESETS[preset], bone_names)
