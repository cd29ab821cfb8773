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
from . import keys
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
                       location_tol: float | None = None) -> bpy.types.Action:
    """An action keying location and quaternion rotation of every bone from ``basis``."""
    size = arm.skeleton_size(arm.rest_matrices(obj)[:, :3, 3])
    location_tol = 1e-6 * size if location_tol is None else location_tol
    quats = keys.continuous_quaternions(matrices_to_quaternions(basis[:, :, :3, :3]))
    loc = basis[:, :, :3, 3]
    action = bpy.data.actions.new(name or f"{obj.name}_baked")
    action.id_root = 'OBJECT'
    for j, pb in enumerate(obj.pose.bones):
        pb.rotation_mode = 'QUATERNION'
        path = pb.path_from_id()
        for i in range(3):
            keys.write_curve(action, path + ".location", i, loc[:, j, i], frame_start, pb.name, location_tol)
        for i in range(4):
            keys.write_curve(action, path + ".rotation_quaternion", i, quats[:, j, i], frame_start, pb.name, 1e-7)
    return action


def bake_armatures(objects: Sequence[bpy.types.Object], frame_start: int | None = None,
                   frame_end: int | None = None, remove_constraints: bool = False,
                   progress: Callable[[float], None] | None = None) -> list[bpy.types.Action]:
    """Bake the evaluated pose (constraints included) of every armature to a new
    action assigned to it.  With ``remove_constraints`` the LocoStyle constraints
    ("LS ..." names) are deleted afterwards, so the action alone gives the motion."""
    scene = bpy.context.scene
    frame_start = scene.frame_start if frame_start is None else frame_start
    frame_end = scene.frame_end if frame_end is None else frame_end
    # existing actions would be evaluated underneath the constraints: clear the basis
    for obj in objects:
        if obj.animation_data is not None:
            obj.animation_data.action = None
        for pb in obj.pose.bones:
            pb.location = (0.0, 0.0, 0.0)
            pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
            pb.scale = (1.0, 1.0, 1.0)
    poses = sample_pose_matrices(objects, frame_start, frame_end, progress)
    actions = []
    for obj, pose in zip(objects, poses):
        action = write_basis_action(obj, pose_to_basis(obj, pose), frame_start)
        if obj.animation_data is None:
            obj.animation_data_create()
        obj.animation_data.action = action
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
