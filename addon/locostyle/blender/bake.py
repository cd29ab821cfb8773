"""Our own bake: step the frames once for all armatures, read the evaluated pose with
``foreach_get``, convert to each bone's basis and write actions with ``foreach_set``.

``bpy.ops.nla.bake`` grows about quadratically with the clip length; this is linear
and bakes a whole crowd in one pass over the frames.
"""
from __future__ import annotations

from typing import Callable, Sequence

import bpy
import numpy as np

from . import armature as arm
from . import compat, keys
from .mathutil import invert_rigid, matrices_to_quaternions


def sample_pose_matrices(objects: Sequence[bpy.types.Object], frame_start: int, frame_end: int,
                         progress: Callable[[float], None] | None = None) -> list[np.ndarray]:
    """Evaluated armature-space pose matrices per object: (F, B, 4, 4) each."""
    scene = bpy.context.scene
    frames = range(frame_start, frame_end + 1)
    buffers = [np.empty((len(frames), len(o.pose.bones) * 16), dtype=np.float32) for o in objects]
    current = scene.frame_current
    for k, frame in enumerate(frames):
        scene.frame_set(frame)
        for obj, buf in zip(objects, buffers):
            obj.pose.bones.foreach_get("matrix", buf[k])
        if progress is not None and k % 25 == 0:
            progress(k / max(len(frames), 1))
    scene.frame_set(current)
    return [b.reshape(len(frames), -1, 4, 4).transpose(0, 1, 3, 2).astype(np.float64) for b in buffers]


def pose_to_basis(obj: bpy.types.Object, pose: np.ndarray) -> np.ndarray:
    """(F, B, 4, 4) armature-space pose matrices to each bone's local basis
    (``matrix_basis``) for an armature whose bones inherit rotation and scale."""
    rest = arm.rest_matrices(obj)
    parents = arm.bone_parent_indices(obj)
    rest_inv = invert_rigid(rest)
    basis = np.empty_like(pose)
    for j, p in enumerate(parents):
        if p < 0:
            basis[:, j] = rest_inv[j] @ pose[:, j]
        else:
            basis[:, j] = (rest_inv[j] @ rest[p]) @ invert_rigid(pose[:, p]) @ pose[:, j]
    return basis


def write_basis_action(obj: bpy.types.Object, basis: np.ndarray, frame_start: int, name: str | None = None,
                       location_tol: float | None = None, key_tolerance: float = 0.0) -> bpy.types.Action:
    """An action keying location and quaternion rotation of every bone from ``basis``.

    ``key_tolerance`` 0: a linear key on every frame (a channel that does not move gets
    one).  Greater than 0 (metres): key reduction (``reduce_keys``): only the Bezier
    keys needed to keep every bone head and tail within that distance of the per-frame
    bake at every frame, as Blender plays the curves."""
    size = arm.skeleton_size(arm.rest_matrices(obj)[:, :3, 3])
    location_tol = 1e-6 * size if location_tol is None else location_tol
    quats = keys.continuous_quaternions(matrices_to_quaternions(basis[:, :, :3, :3]))
    loc = basis[:, :, :3, 3]
    action = compat.new_action(name or f"{obj.name}_baked", obj)
    for pb in obj.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    if key_tolerance > 0:
        reduce_keys(obj, action, loc, quats, frame_start, key_tolerance)
        return action
    for j, pb in enumerate(obj.pose.bones):
        path = pb.path_from_id()
        for i in range(3):
            keys.write_curve(action, path + ".location", i, loc[:, j, i], frame_start, pb.name, location_tol)
        for i in range(4):
            keys.write_curve(action, path + ".rotation_quaternion", i, quats[:, j, i], frame_start, pb.name, 1e-7)
    return action


def bone_rig(obj: bpy.types.Object):
    """The armature's rest pose for the core's forward kinematics (``keyreduce.BoneRig``)."""
    from .. import keyreduce

    lengths = np.array([b.length for b in obj.data.bones], dtype=np.float64)
    return keyreduce.BoneRig(rest=arm.rest_matrices(obj), parents=[int(p) for p in arm.bone_parent_indices(obj)],
                             lengths=lengths)


def reduce_keys(obj: bpy.types.Object, action: bpy.types.Action, loc: np.ndarray, quats: np.ndarray,
                frame_start: int, tolerance: float = 0.001, max_rounds: int = 20) -> dict:
    """Write the bone channels ``loc`` (F, B, 3) and ``quats`` (F, B, 4) to ``action``
    with key reduction: the core (``locostyle.keyreduce``) picks the keys, then the
    curves Blender made are evaluated at every frame (``FCurve.evaluate``), run through
    forward kinematics against the per-frame channels, and keys are added where a head
    or tail strays more than ``tolerance`` metres (in the world: the object's scale is
    taken into account), until none does.  Returns the figures (also stored on the
    action as ``locostyle_keys``, ``locostyle_keys_per_frame``, ``locostyle_max_error_mm``)."""
    from .. import keyreduce

    n_frames, n_bones = loc.shape[:2]
    channels = np.concatenate([loc, quats], axis=2).reshape(n_frames, 7 * n_bones).astype(np.float64)
    # the key values are stored as float32: reduce what Blender will hold
    channels = channels.astype(np.float32).astype(np.float64)
    rig = bone_rig(obj)
    scale = float(np.linalg.norm(np.array(obj.matrix_world)[:3, :3], axis=0).max())
    tol = tolerance / max(scale, 1e-9)
    influence = keyreduce.bone_influence(rig.parents)
    tolerances = keyreduce.channel_tolerances(rig, tol)
    points = lambda c: keyreduce.bone_points(rig, c)  # noqa: E731
    # a margin for float32 keys and Blender's own Bezier solver
    model = keyreduce.reduce_pose(channels, points, influence, tolerances, 0.95 * tol)
    slopes = np.stack([keyreduce.slopes_of(channels[:, c]) for c in range(channels.shape[1])], axis=1)
    paths = []
    for pb in obj.pose.bones:
        path = pb.path_from_id()
        paths += [(path + ".location", i, pb.name) for i in range(3)]
        paths += [(path + ".rotation_quaternion", i, pb.name) for i in range(4)]
    kept = model.kept
    frames = np.arange(n_frames)
    reference = points(channels)
    curves = [None] * len(paths)
    dirty = range(len(paths))
    for last in [False] * max_rounds + [True]:
        for c in dirty:
            path, index, group = paths[c]
            k = kept[c]
            curves[c] = keys.write_bezier_curve(action, path, index, frame_start + k, channels[k, c], slopes[k, c], group)
        played = keys.evaluate_curves(curves, frame_start + frames)
        if last:
            break
        new, added = keyreduce.refine(channels, kept, played, reference, points, influence, tolerances, 0.95 * tol)
        if not added:
            break
        dirty = [c for c in range(len(paths)) if len(new[c]) != len(kept[c])]
        kept = new
    error = float(keyreduce.point_errors(reference, points(played)).max(initial=0.0)) * scale
    figures = {"keys": int(sum(len(k) for k in kept)), "keys_per_frame": int(model.keys_per_frame),
               "max_error_mm": 1000.0 * error}
    action["locostyle_keys"] = figures["keys"]
    action["locostyle_keys_per_frame"] = figures["keys_per_frame"]
    action["locostyle_max_error_mm"] = figures["max_error_mm"]
    return figures


def bake_armatures(objects: Sequence[bpy.types.Object], frame_start: int | None = None,
                   frame_end: int | None = None, remove_constraints: bool = False,
                   progress: Callable[[float], None] | None = None,
                   key_tolerance: float = 0.0) -> list[bpy.types.Action]:
    """Bake the evaluated pose (constraints included) of every armature to a new
    action assigned to it (``key_tolerance`` > 0: reduced keys, see ``write_basis_action``).  With ``remove_constraints`` the LocoStyle constraints
    ("LS ..." names) are deleted afterwards, so the action alone gives the motion."""
    scene = bpy.context.scene
    frame_start = scene.frame_start if frame_start is None else frame_start
    frame_end = scene.frame_end if frame_end is None else frame_end
    # existing actions would be evaluated underneath the constraints: clear the basis
    for obj in objects:
        compat.assign_action(obj, None)
        for pb in obj.pose.bones:
            pb.location = (0.0, 0.0, 0.0)
            pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
            pb.scale = (1.0, 1.0, 1.0)
    poses = sample_pose_matrices(objects, frame_start, frame_end, progress)
    actions = []
    for obj, pose in zip(objects, poses):
        action = write_basis_action(obj, pose_to_basis(obj, pose), frame_start, key_tolerance=key_tolerance)
        compat.assign_action(obj, action)
        if remove_constraints:
            for pb in obj.pose.bones:
                for con in [c for c in pb.constraints if c.name.startswith("LS ")]:
                    pb.constraints.remove(con)
        else:
            # keep the rig live but let the baked action show: mute the drivers
            for pb in obj.pose.bones:
                for con in pb.constraints:
                    if con.name.startswith("LS "):
                        con.mute = True
        actions.append(action)
    return actions


# ---------------------------------------------------------------- solved bake (no frame stepping)

def empties_positions(root: bpy.types.Object, labels: Sequence[str]) -> tuple[np.ndarray, int]:
    """(F, N, 3) positions keyed on the joint empties ``{root}_{label}`` (the root's
    space, Blender axes) read straight from their F-Curves, and the first frame."""
    by_label = {}
    for child in root.children:
        if child.get("locostyle_target") == root.name:
            by_label[child.name[len(root.name) + 1:]] = child
    columns, start = [], None
    for label in labels:
        empty = by_label[label]
        action = compat.action_of(empty)
        axes = []
        for i in range(3):
            fc = compat.find_fcurve(action, "location", i)
            co = np.empty(len(fc.keyframe_points) * 2, dtype=np.float32)
            fc.keyframe_points.foreach_get("co", co)
            co = co.reshape(-1, 2)
            start = int(round(co[0, 0])) if start is None else start
            axes.append(co[:, 1])
        columns.append(np.stack(axes, axis=1))
    n = max(len(c) for c in columns)
    columns = [c if len(c) == n else np.concatenate([c, np.repeat(c[-1:], n - len(c), axis=0)]) for c in columns]
    return np.stack(columns, axis=1), start


def solved_basis(obj: bpy.types.Object, positions_y_up: np.ndarray, offsets: np.ndarray,
                 parents: Sequence[int]) -> np.ndarray:
    """Bone bases (F, B, 4, 4) that put every joint exactly on ``positions_y_up``
    (F, 21, 3, the armature's space in core axes), with rotations fitted in C
    (``locostyle.pose.fit_rotations``) for an armature whose rest pose is the skeleton
    ``offsets`` (a T-pose, identity joint rotations)."""
    from .. import pose
    from .mathutil import compose_axis_rotations, quat_multiply, quaternions_to_matrices

    pos = np.asarray(positions_y_up, dtype=np.float64)
    n_frames, n_joints = pos.shape[:2]
    values = pose.fit_rotations(pos.astype(np.float32), np.asarray(offsets, dtype=np.float32), parents,
                                order="ZXY")
    angles = values[:, 3:].reshape(n_frames, n_joints, 3).astype(np.float64)
    local = np.stack([compose_axis_rotations("ZXY", angles[:, j]) for j in range(n_joints)], axis=1)
    world = np.empty_like(local)
    trans = np.empty((n_frames, n_joints, 3))
    rest = arm.rest_heads(list(parents), np.asarray(offsets, dtype=np.float64))
    # the armature's rest heads (its floor may sit lower than the offsets say)
    heads_rest = arm.to_y_up(arm.rest_matrices(obj)[:, :3, 3])
    for j, p in enumerate(parents):
        if p < 0:
            world[:, j] = local[:, j]
            trans[:, j] = pos[:, j] - heads_rest[j]
            continue
        world[:, j] = quat_multiply(world[:, p], local[:, j])
        # local translation that reaches the sample: R_parent^T (p_j - p_parent)
        delta = pos[:, j] - pos[:, p]
        rp = quaternions_to_matrices(world[:, p])
        trans[:, j] = np.einsum("fba,fb->fa", rp, delta) - (rest[j] - rest[p])
    rb = arm.rest_matrices(obj)[:, :3, :3]
    rb = rb / np.linalg.norm(rb[:, :, :1], axis=1, keepdims=True)
    left = np.swapaxes(rb, 1, 2) @ arm.Y_UP_TO_Z_UP  # L = Rb^T C
    basis_q = np.empty_like(local)
    basis_q[..., 0] = local[..., 0]
    basis_q[..., 1:] = np.einsum("jab,fjb->fja", left, local[..., 1:])
    out = np.zeros((n_frames, n_joints, 4, 4))
    out[..., :3, :3] = quaternions_to_matrices(basis_q)
    out[..., :3, 3] = np.einsum("jab,fjb->fja", left, trans)
    out[..., 3, 3] = 1.0
    return out


def bake_solved(obj: bpy.types.Object, root: bpy.types.Object, joint_names: Sequence[str],
                offsets: np.ndarray, parents: Sequence[int], remove_constraints: bool = False,
                positions: np.ndarray | None = None, frame_start: int = 1,
                key_tolerance: float = 0.0) -> bpy.types.Action:
    """Bake one LocoStyle character without stepping frames: read its joint empties'
    keys (or take ``positions`` (F, J, 3), Blender axes, the root's space, from
    ``frame_start``), fit rotations in C, add the translations that make every joint
    exact, and write the action.  The armature must be in the skeleton's T-pose rest."""
    if positions is None:
        positions, start = empties_positions(root, joint_names)
    else:
        positions, start = np.asarray(positions, dtype=np.float64), frame_start
    # empties live in the root's space; the armature is parented to the root at identity
    local = np.linalg.inv(np.array(obj.matrix_parent_inverse) @ np.array(obj.matrix_basis))
    positions = positions @ local[:3, :3].T + local[:3, 3]
    basis = solved_basis(obj, arm.to_y_up(positions), offsets, parents)
    action = write_basis_action(obj, basis, start, key_tolerance=key_tolerance)
    compat.assign_action(obj, action)
    for pb in obj.pose.bones:
        for con in [c for c in pb.constraints if c.name.startswith("LS ")]:
            if remove_constraints:
                pb.constraints.remove(con)
            else:
                con.mute = True
    return action
