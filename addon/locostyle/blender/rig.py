"""Characters driven by joint positions: empties per joint, constraints, pole targets.

A character is a root empty (its placement in the scene) holding
- one empty per canonical joint, animated with the joint's world position,
- four pole empties (knees and elbows),
- an armature whose bones follow the empties through constraints:
  Hips COPY_LOCATION; DAMPED_TRACK (bone axis to the child joint) plus LOCKED_TRACK
  (twist, towards a reference joint) for hips, spine, chest, neck, shoulders and feet;
  two-bone IK chains with pole targets for legs and arms.  Leaves (head, hands, toes)
  keep their parent's orientation since no joint lies beyond them.

The same constraint set drives a user's own armature through a bone map
(``drive_armature``).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import bpy
import numpy as np

from . import armature as arm
from .importer import create_empties
from ..skeleton import CANONICAL_JOINTS  # the canonical 21 joints, in library order

# bone -> (joint its axis tracks, joint that fixes its twist)
TRACKED = {
    "Hips": ("Spine", "UpperLeg_L"),
    "Spine": ("Chest", "Shoulder_L"),
    "Chest": ("Neck", "Shoulder_L"),
    "Neck": ("Head", "Shoulder_L"),
    "Shoulder_L": ("UpperArm_L", "Neck"),
    "Shoulder_R": ("UpperArm_R", "Neck"),
    "Foot_L": ("Toes_L", "LowerLeg_L"),
    "Foot_R": ("Toes_R", "LowerLeg_R"),
}
# limb -> (upper bone, lower bone, end joint, bend side: +1 front (knees), -1 back (elbows))
LIMBS = {
    "Leg_L": ("UpperLeg_L", "LowerLeg_L", "Foot_L", 1.0),
    "Leg_R": ("UpperLeg_R", "LowerLeg_R", "Foot_R", 1.0),
    "Arm_L": ("UpperArm_L", "LowerArm_L", "Hand_L", -1.0),
    "Arm_R": ("UpperArm_R", "LowerArm_R", "Hand_R", -1.0),
}
POLE_ANGLES = (0.0, np.pi / 2, -np.pi / 2, np.pi)
TWIST_AXES = ('TRACK_X', 'TRACK_Z', 'TRACK_NEGATIVE_X', 'TRACK_NEGATIVE_Z')


@dataclass
class Character:
    """Names of the objects that make one character (names survive undo; objects don't)."""
    root: str
    armature: str
    targets: list[str]
    body: str | None = None

    def objects(self) -> dict[str, bpy.types.Object]:
        found = {"root": bpy.data.objects.get(self.root), "armature": bpy.data.objects.get(self.armature)}
        if self.body:
            found["body"] = bpy.data.objects.get(self.body)
        return found


def _index(names: Sequence[str]) -> dict[str, int]:
    return {n: i for i, n in enumerate(names)}


def forward_directions(positions: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """(F, 3) horizontal facing direction per frame (Blender axes): perpendicular to
    the hips' across-vector and the vertical."""
    ix = _index(names)
    across = positions[:, ix["UpperLeg_L"]] - positions[:, ix["UpperLeg_R"]]
    fwd = np.cross(np.array([0.0, 0.0, 1.0]), across)
    fwd[:, 2] = 0.0
    norm = np.linalg.norm(fwd, axis=1, keepdims=True)
    return np.where(norm > 1e-9, fwd / np.maximum(norm, 1e-12), np.array([0.0, -1.0, 0.0]))


def pole_positions(positions: np.ndarray, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Per limb, (F, 3) pole target positions: in the plane of the chain, on the side
    the middle joint bends to; a nearly straight limb falls back smoothly on the
    body's facing direction (front for knees, back for elbows)."""
    ix = _index(names)
    fwd = forward_directions(positions, names)
    poles = {}
    for limb, (upper, lower, end, side) in LIMBS.items():
        a, b, c = positions[:, ix[upper]], positions[:, ix[lower]], positions[:, ix[end]]
        axis = c - a
        axis_len = np.linalg.norm(axis, axis=1, keepdims=True)
        axis = axis / np.maximum(axis_len, 1e-12)
        length = float(np.median(np.linalg.norm(b - a, axis=1) + np.linalg.norm(c - b, axis=1)))
        bend = b - (a + c) * 0.5
        bend -= np.sum(bend * axis, axis=1, keepdims=True) * axis
        hint = side * fwd - np.sum(side * fwd * axis, axis=1, keepdims=True) * axis
        direction = bend + 0.002 * length * hint
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
        poles[limb] = b + direction * 0.5 * length
    return poles


def canonical_rest(skeleton) -> tuple[np.ndarray, list[int]]:
    """Rest joint positions (Blender axes, metres, lowest joint on the floor) and
    parents of a library skeleton (its offsets are a T-pose, see ``locostyle.pose``)."""
    parents = [int(p) for p in np.asarray(skeleton.parents)]
    heads = arm.rest_heads(parents, np.asarray(skeleton.offsets, dtype=np.float64))
    heads[:, 1] -= heads[:, 1].min()
    return arm.to_z_up(heads), parents


def canonical_roll_refs(heads: np.ndarray, tails: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Z-axis directions for the canonical bones: towards the twist reference joint for
    tracked bones, towards the bending side for limb bones, defaults elsewhere."""
    ix = _index(names)
    refs = arm.default_roll_refs(heads, tails)
    for bone, (_, ref) in TRACKED.items():
        if bone in ix and ref in ix:
            refs[ix[bone]] = heads[ix[ref]] - heads[ix[bone]]
    if all(n in ix for limb in LIMBS.values() for n in limb[:3]) and "UpperLeg_L" in ix:
        # limb bones face the bend (pole) side, so their X axis is the chain's normal
        poles = pole_positions(heads[None], names)
        for limb, (upper, lower, end, side) in LIMBS.items():
            refs[ix[upper]] = poles[limb][0] - heads[ix[upper]]
            refs[ix[lower]] = poles[limb][0] - heads[ix[lower]]
    return refs


def rest_from_positions(positions: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Rest heads (Blender axes) from one sampled frame (J, 3): the hips moved over
    the origin and the body turned to face -Y.  Using a frame of the motion itself
    keeps every branch (shoulders on the chest, legs on the hips) exactly where the
    motion has it, which a generic T-pose would not."""
    ix = _index(names)
    pose = np.asarray(positions, dtype=np.float64).copy()
    pose[:, :2] -= pose[ix["Hips"], :2]
    fwd = forward_directions(pose[None], names)[0]
    angle = np.arctan2(fwd[0], -fwd[1])  # rotate fwd onto -Y
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return pose @ rot.T


def build_skeleton_armature(name: str, skeleton, collection=None, heads: np.ndarray | None = None) -> bpy.types.Object:
    """An armature of the library's canonical skeleton (Blender axes); rest heads from
    ``heads`` when given (see ``rest_from_positions``), else a T-pose."""
    tpose = heads is None
    if tpose:
        heads, parents = canonical_rest(skeleton)
    else:
        heads, parents = np.asarray(heads, dtype=np.float64), [int(p) for p in np.asarray(skeleton.parents)]
    names = list(skeleton.joint_names)
    tails = arm.bone_tails(parents, heads)
    refs = canonical_roll_refs(heads, tails, names)
    obj = arm.create_armature(name, names, parents, heads, tails, refs, collection)
    if tpose:
        # the solved bake (bake.bake_solved) needs the skeleton this rest pose came from
        obj.data["locostyle_offsets"] = np.asarray(skeleton.offsets, dtype=np.float64).ravel().tolist()
        obj.data["locostyle_parents"] = [int(p) for p in parents]
    return obj


def _constraint(pb, kind, target, name, **settings):
    con = pb.constraints.new(kind)
    con.name = name
    con.target = target
    for key, value in settings.items():
        setattr(con, key, value)
    return con


def _best_twist_axis(obj: bpy.types.Object, bone: str, direction: np.ndarray) -> str:
    """The bone's local axis (±X or ±Z) closest to ``direction`` at rest."""
    m = np.array(obj.data.bones[bone].matrix_local)[:3, :3]
    axes = [m[:, 0], m[:, 2], -m[:, 0], -m[:, 2]]
    return TWIST_AXES[int(np.argmax([float(np.dot(a, direction)) for a in axes]))]


def add_constraints(obj: bpy.types.Object, bone_map: Mapping[str, str], empties: Mapping[str, bpy.types.Object],
                    poles: Mapping[str, bpy.types.Object], rest_heads: Mapping[str, np.ndarray] | None = None,
                    limb_mode: str | Mapping[str, str] = 'IK', exact_heads: bool = False) -> None:
    """Constrain the armature's mapped bones (canonical joint -> bone name) to follow
    the joint empties.

    limb_mode 'IK': two-bone IK chains with pole targets for legs and arms (bone
    lengths kept, exact for rigid motion); 'TRACK': each limb bone DAMPED_TRACKs its
    child joint and LOCKED_TRACKs the pole (the bend plane); or a dict limb -> mode.  ``exact_heads`` adds a
    COPY_LOCATION to its own joint on every bone, so every joint lands on its empty
    even when the sampled bone lengths vary from frame to frame.  ``rest_heads``
    (canonical joint -> armature-space rest head) picks each twist constraint's axis
    on armatures whose rolls we did not choose."""
    pbones = obj.pose.bones
    if "Hips" in bone_map:
        _constraint(pbones[bone_map["Hips"]], 'COPY_LOCATION', empties["Hips"], "LS location")
    if exact_heads:
        for joint, bone in bone_map.items():
            if joint != "Hips" and joint in empties:
                _constraint(pbones[bone], 'COPY_LOCATION', empties[joint], "LS location")
    modes = {limb: (limb_mode.get(limb, 'IK') if isinstance(limb_mode, Mapping) else limb_mode) for limb in LIMBS}
    tracked = dict(TRACKED)
    for limb, (upper, lower, end, _) in LIMBS.items():
        if modes[limb] == 'TRACK':
            tracked[upper] = (lower, limb)
            tracked[lower] = (end, limb)
    targets = dict(empties)
    targets.update(poles)
    for bone, (child, ref) in tracked.items():
        if bone not in bone_map or child not in empties:
            continue
        pb = pbones[bone_map[bone]]
        _constraint(pb, 'DAMPED_TRACK', empties[child], "LS track", track_axis='TRACK_Y')
        if ref in targets:
            axis = 'TRACK_Z'
            if rest_heads is not None and ref in rest_heads and bone in rest_heads:
                axis = _best_twist_axis(obj, bone_map[bone], rest_heads[ref] - rest_heads[bone])
            _constraint(pb, 'LOCKED_TRACK', targets[ref], "LS twist", lock_axis='LOCK_Y', track_axis=axis)
    for limb, (upper, lower, end, _) in LIMBS.items():
        if modes[limb] != 'IK' or lower not in bone_map or end not in empties or limb not in poles:
            continue
        chain = chain_length(obj, bone_map[lower], bone_map.get(upper))
        _constraint(pbones[bone_map[lower]], 'IK', empties[end], "LS IK", pole_target=poles[limb],
                    chain_count=chain, use_tail=True, use_stretch=False)


def is_rigid(positions: np.ndarray, parents: Sequence[int], tol: float = 1e-3) -> bool:
    """True when every bone keeps its length within ``tol`` (metres) over the clip."""
    parents = np.asarray(parents)
    kids = np.flatnonzero(parents >= 0)
    lengths = np.linalg.norm(positions[:, kids] - positions[:, parents[kids]], axis=2)
    return bool((lengths.max(axis=0) - lengths.min(axis=0)).max() <= tol)


def chain_length(obj: bpy.types.Object, lower: str, upper: str | None) -> int:
    """Bones from ``lower`` up to and including ``upper`` (2 for a plain two-bone limb)."""
    bone, count = obj.data.bones[lower], 1
    while upper and bone.parent is not None and bone.name != upper:
        bone, count = bone.parent, count + 1
    return count if upper and bone.name == upper else 2


def _limb_errors(obj, limbs, frames) -> np.ndarray:
    """Distance of each limb's middle joint from its empty, summed over ``frames``."""
    scene = bpy.context.scene
    total = np.zeros(len(limbs))
    for frame in frames:
        if scene.frame_current != frame:
            scene.frame_set(frame)
        else:
            bpy.context.view_layer.update()
        for i, (_, bone, empty) in enumerate(limbs):
            head = obj.matrix_world @ obj.pose.bones[bone].head
            total[i] += (head - empty.matrix_world.translation).length
    return total


def choose_pole_angles(obj: bpy.types.Object, bone_map: Mapping[str, str], empties: Mapping[str, bpy.types.Object],
                       frames: Sequence[int] | None = None, refine: bool = False) -> None:
    """Pick, per IK chain, the pole angle that puts the middle joint (knee, elbow)
    closest to its empty on ``frames`` (default: the current one).  It depends on the
    bones' rolls: 0, ±90° or 180° for rigs built here; with ``refine`` (armatures we
    did not build) a coarse 15° scan is refined by bisection to a fraction of a degree."""
    limbs = [(limb, bone_map[lower], empties[lower]) for limb, (upper, lower, end, _) in LIMBS.items()
             if lower in bone_map and lower in empties and "LS IK" in obj.pose.bones[bone_map[lower]].constraints]
    if not limbs:
        return
    frames = [bpy.context.scene.frame_current] if frames is None else list(frames)

    def set_angles(angles):
        for (limb, bone, _), angle in zip(limbs, angles):
            obj.pose.bones[bone].constraints["LS IK"].pole_angle = float(angle)

    candidates = np.radians(np.arange(-180.0, 180.0, 15.0)) if refine else np.array(POLE_ANGLES)
    errors = []
    for angle in candidates:
        set_angles([angle] * len(limbs))
        errors.append(_limb_errors(obj, limbs, frames))
    best = candidates[np.argmin(np.array(errors), axis=0)]
    if refine:
        step = np.radians(7.5)
        best_err = np.min(np.array(errors), axis=0)
        for _ in range(7):
            for sign in (-1.0, 1.0):
                trial = best + sign * step
                set_angles(trial)
                err = _limb_errors(obj, limbs, frames)
                better = err < best_err
                best = np.where(better, trial, best)
                best_err = np.where(better, err, best_err)
            step *= 0.5
    set_angles(best)


def bent_frames(positions: np.ndarray, names: Sequence[str], count: int = 3) -> np.ndarray:
    """Indices of the frames where the limbs are most bent (pole angles are best
    judged there: a straight limb does not show its bend plane)."""
    ix = _index(names)
    bend = np.zeros(len(positions))
    for upper, lower, end, _ in LIMBS.values():
        a, b, c = positions[:, ix[upper]], positions[:, ix[lower]], positions[:, ix[end]]
        axis = (c - a) / np.maximum(np.linalg.norm(c - a, axis=1, keepdims=True), 1e-12)
        off = (b - a) - np.sum((b - a) * axis, axis=1, keepdims=True) * axis
        bend += np.minimum(np.linalg.norm(off, axis=1), 0.1)
    return np.sort(np.argsort(-bend)[:count])


def create_character(name: str, skeleton, positions_y_up: np.ndarray, frame_start: int = 1,
                     location=(0.0, 0.0, 0.0), heading: float = 0.0, collection=None,
                     body: bool = True, template: bpy.types.Object | None = None,
                     body_template: bpy.types.Mesh | None = None, tune_poles: bool = True,
                     limb_mode: str = 'AUTO', finish: bool = True, drivers: bool = True) -> Character:
    """One position-driven character from sampled positions (F, J, 3) in metres, Y up.

    limb_mode: 'IK' (two-bone IK chains with poles, bone lengths kept), 'TRACK'
    (every joint exactly on its sample: COPY_LOCATION + DAMPED/LOCKED_TRACK on every
    bone) or 'AUTO': IK when the sampled bone lengths are constant (within 1 mm),
    TRACK otherwise (generated motion lets bone lengths breathe by a few mm).
    ``template`` (an armature of the same skeleton, e.g. its T-pose) and
    ``body_template`` (its body mesh) are shared as data when given (crowds; always
    TRACK then).  With ``finish=False`` the constraints and body are left to
    ``finish_character`` so a crowd needs a single scene update for all its rigs.
    ``drivers=False`` makes no empties and no constraints (for a crowd that is baked
    straight from its positions and would delete them anyway)."""
    collection = collection or bpy.context.scene.collection
    names = list(skeleton.joint_names)
    positions = arm.to_z_up(positions_y_up)
    root = bpy.data.objects.new(name, None)
    root.empty_display_type = 'PLAIN_AXES'
    root.empty_display_size = 0.3
    collection.objects.link(root)
    root.location = location
    root.rotation_euler = (0.0, 0.0, heading)
    root["locostyle_root"] = 1  # marks a character root (IDProperties store True as 1)

    if template is not None:
        obj = bpy.data.objects.new(f"{name}_rig", template.data)
        collection.objects.link(obj)
        if limb_mode == 'AUTO':  # a shared rest pose cannot match every motion's lengths
            limb_mode = 'TRACK'
    else:
        obj = build_skeleton_armature(f"{name}_rig", skeleton, collection,
                                      heads=rest_from_positions(positions[0], names))
    obj.parent = root
    obj["locostyle_character"] = root.name

    created = []
    if drivers:
        poles = pole_positions(positions, names)
        labels = names + list(poles)
        all_points = np.concatenate([positions, np.stack([poles[k] for k in poles], axis=1)], axis=1)
        created = create_empties(root.name, labels, all_points, root, frame_start, collection)
        for e in created:
            e["locostyle_target"] = root.name
    if limb_mode == 'AUTO':
        limb_mode = 'IK' if is_rigid(positions, [int(p) for p in np.asarray(skeleton.parents)]) else 'TRACK'
    obj["locostyle_limb_mode"] = limb_mode
    root["locostyle_frames"] = int(len(positions))
    character = Character(root.name, obj.name, [e.name for e in created], None)
    if finish:
        if obj.pose is None:
            bpy.context.view_layer.update()
        finish_character(character, names, frame_start, body, body_template, tune_poles, collection)
    return character


def finish_character(character: Character, names: Sequence[str], frame_start: int = 1, body: bool = True,
                     body_template: bpy.types.Mesh | None = None, tune_poles: bool = True,
                     collection=None) -> Character:
    """Constraints (and pole angles for IK limbs) and the body of a created character."""
    obj = bpy.data.objects[character.armature]
    root = bpy.data.objects[character.root]
    labels = list(names) + list(LIMBS)
    empties = {label: bpy.data.objects[f"{root.name}_{label}"] for label in labels
               if f"{root.name}_{label}" in bpy.data.objects}
    for pb in obj.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    bone_map = {n: n for n in names}
    limb_mode = obj.get("locostyle_limb_mode", 'IK')
    if empties:
        add_constraints(obj, bone_map, empties, {k: empties[k] for k in LIMBS if k in empties}, limb_mode=limb_mode,
                        exact_heads=limb_mode == 'TRACK')
    if empties and tune_poles and limb_mode == 'IK':
        bpy.context.scene.frame_set(frame_start)
        choose_pole_angles(obj, bone_map, empties)
    if body:
        from .body_mesh import attach_body

        character.body = attach_body(obj, collection, mesh=body_template).name
    return character


def remove_drivers(character: Character) -> None:
    """Delete the character's joint and pole empties and its LS constraints (after a bake)."""
    remove_drivers_of([character])


def remove_drivers_of(characters: Sequence[Character]) -> None:
    """``remove_drivers`` for many characters with one batch removal of the empties
    and their actions (removing objects one by one is quadratic in the scene size)."""
    doomed = []
    for character in characters:
        obj = bpy.data.objects.get(character.armature)
        if obj is not None:
            for pb in obj.pose.bones:
                for con in [c for c in pb.constraints if c.name.startswith("LS ")]:
                    pb.constraints.remove(con)
        for name in character.targets:
            empty = bpy.data.objects.get(name)
            if empty is not None:
                doomed.append(empty)
                action = empty.animation_data.action if empty.animation_data else None
                if action is not None and action.users == 1:
                    doomed.append(action)
        character.targets = []
    if doomed:
        bpy.data.batch_remove(doomed)


def drive_armature(target: bpy.types.Object, bone_map: Mapping[str, str], positions_y_up: np.ndarray,
                   joint_names: Sequence[str], frame_start: int = 1, fit_scale: bool = True,
                   collection=None) -> Character:
    """Drive a user's armature with canonical positions (F, 21, 3, metres, Y up)
    through the same constraints, via ``bone_map`` (canonical joint -> bone name).

    With ``fit_scale`` the motion is scaled to the armature's leg length so the feet
    reach the floor.  The empties live under a root empty parented to the armature's
    parent space; returns the Character (armature = the user's object)."""
    collection = collection or bpy.context.scene.collection
    names = list(joint_names)
    positions = arm.to_z_up(positions_y_up)
    rest = {j: np.array(target.data.bones[b].head_local) for j, b in bone_map.items() if b in target.data.bones}
    if fit_scale and all(k in rest for k in ("UpperLeg_L", "LowerLeg_L", "Foot_L")):
        ix = _index(names)
        theirs = np.linalg.norm(rest["LowerLeg_L"] - rest["UpperLeg_L"]) + np.linalg.norm(rest["Foot_L"] - rest["LowerLeg_L"])
        first = positions[0]
        ours = (np.linalg.norm(first[ix["LowerLeg_L"]] - first[ix["UpperLeg_L"]])
                + np.linalg.norm(first[ix["Foot_L"]] - first[ix["LowerLeg_L"]]))
        if ours > 1e-9:
            positions = positions * (theirs / ours)
    root = bpy.data.objects.new(f"{target.name}_LS_targets", None)
    collection.objects.link(root)
    root.matrix_world = target.matrix_world.copy()
    poles = pole_positions(positions, names)
    labels = names + list(poles)
    all_points = np.concatenate([positions, np.stack([poles[k] for k in poles], axis=1)], axis=1)
    empties = dict(zip(labels, create_empties(root.name, labels, all_points, root, frame_start, collection)))
    mapped = {j: b for j, b in bone_map.items() if b in target.pose.bones}
    for pb in target.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    modes = {}
    if all(n in rest for n in names):
        # rest-pose pole positions pick the twist axes; a limb that is straight in the
        # rest pose cannot show the IK solver its bend: aim its bones instead
        rest_arr = np.array([rest[n] for n in names])
        for limb, pole in pole_positions(rest_arr[None], names).items():
            rest[limb] = pole[0]
        for limb, (upper, lower, end, _) in LIMBS.items():
            u, l, e = rest[upper], rest[lower], rest[end]
            cos = np.dot(l - u, e - l) / max(np.linalg.norm(l - u) * np.linalg.norm(e - l), 1e-12)
            modes[limb] = 'TRACK' if cos > np.cos(np.radians(3.0)) else 'IK'
    add_constraints(target, mapped, empties, {k: empties[k] for k in poles}, rest_heads=rest,
                    limb_mode=modes or 'IK')
    target["locostyle_limb_mode"] = ",".join(f"{k}:{v}" for k, v in modes.items())
    frames = [frame_start + int(f) for f in bent_frames(positions, names)]
    choose_pole_angles(target, mapped, empties, frames, refine=True)
    bpy.context.scene.frame_set(frame_start)
    return Character(root.name, target.name, [e.name for e in empties.values()], None)


def joint_world_positions(obj: bpy.types.Object, bone_names: Sequence[str]) -> np.ndarray:
    """(N, 3) world positions of the given pose bones' heads (current evaluation)."""
    mw = np.array(obj.matrix_world)
    mats = arm.pose_matrices(obj)
    index = {b.name: i for i, b in enumerate(obj.pose.bones)}
    heads = np.array([mats[index[b], :3, 3] for b in bone_names])
    return heads @ mw[:3, :3].T + mw[:3, 3]
