"""Armatures from a skeleton: rest heads, bone tails, bone roll, and the space conversions.

Everything here works on plain arrays; the only Blender calls create the armature
datablock (one short edit-mode session) and read rest matrices back.

Conventions: the core works in metres with Y up; Blender in Z up.  ``Y_UP_TO_Z_UP``
maps (x, y, z) to (x, -z, y), the same axes as Blender's own BVH importer
(forward -Z, up Y), so a character walking along +Z in the core walks along -Y.
"""
from __future__ import annotations

from typing import Sequence

import bpy
import numpy as np

Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def to_z_up(points: np.ndarray) -> np.ndarray:
    """(..., 3) Y-up points or vectors to Blender's Z-up axes (float64)."""
    points = np.asarray(points, dtype=np.float64)
    return points @ Y_UP_TO_Z_UP.T


def to_y_up(points: np.ndarray) -> np.ndarray:
    """(..., 3) Blender Z-up points or vectors back to the core's Y-up axes (float64)."""
    points = np.asarray(points, dtype=np.float64)
    return points @ Y_UP_TO_Z_UP


def children_of(parents: Sequence[int]) -> list[list[int]]:
    """Children indices of every joint."""
    kids: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    return kids


def rest_heads(parents: Sequence[int], offsets: np.ndarray) -> np.ndarray:
    """World rest positions of the joints: offsets accumulated down the hierarchy
    (parents must come before their children, as in a BVH file)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    heads = np.zeros_like(offsets)
    for j, p in enumerate(parents):
        heads[j] = offsets[j] + (heads[p] if p >= 0 else 0.0)
    return heads


def skeleton_size(heads: np.ndarray) -> float:
    """A length scale of the skeleton: the diagonal of its rest bounding box."""
    heads = np.asarray(heads, dtype=np.float64).reshape(-1, 3)
    return float(np.linalg.norm(heads.max(axis=0) - heads.min(axis=0))) or 1.0


def main_children(parents: Sequence[int], heads: np.ndarray) -> list[int]:
    """For each joint the child its bone points at (-1 for a leaf).

    One child: that child.  Several: the one that best continues the parent bone's
    direction (Chest -> Neck rather than a shoulder); for a root, the child with the
    largest subtree (Hips -> Spine rather than a leg).  Children sitting on the
    joint itself are ignored.
    """
    heads = np.asarray(heads, dtype=np.float64)
    kids = children_of(parents)
    size = skeleton_size(heads)
    subtree = [1] * len(parents)
    for j in range(len(parents) - 1, -1, -1):
        if parents[j] >= 0:
            subtree[parents[j]] += subtree[j]
    result = []
    for j, p in enumerate(parents):
        cands = [c for c in kids[j] if np.linalg.norm(heads[c] - heads[j]) > 1e-4 * size]
        if not cands:
            result.append(-1)
        elif len(cands) == 1:
            result.append(cands[0])
        else:
            along = heads[j] - heads[p] if p >= 0 else np.zeros(3)
            if np.linalg.norm(along) > 1e-4 * size:
                along = along / np.linalg.norm(along)
                score = [float(np.dot(along, (heads[c] - heads[j]) / np.linalg.norm(heads[c] - heads[j])))
                         for c in cands]
            else:
                score = [float(subtree[c]) for c in cands]
            result.append(cands[int(np.argmax(score))])
    return result


def bone_tails(parents: Sequence[int], heads: np.ndarray, end_sites: dict[int, np.ndarray] | None = None,
               main: Sequence[int] | None = None) -> np.ndarray:
    """Tail of every bone: at its main child, else at its End Site, else continuing the
    parent bone (half its length, at least 4 % of the skeleton size)."""
    heads = np.asarray(heads, dtype=np.float64)
    size = skeleton_size(heads)
    main = main_children(parents, heads) if main is None else main
    tails = np.zeros_like(heads)
    min_len = 0.04 * size
    for j, p in enumerate(parents):
        if main[j] >= 0:
            tails[j] = heads[main[j]]
            continue
        if end_sites and j in end_sites and np.linalg.norm(end_sites[j] - heads[j]) > 0.01 * size:
            tails[j] = end_sites[j]
            continue
        direction = heads[j] - heads[p] if p >= 0 else np.array([0.0, 0.0, 1.0])
        length = np.linalg.norm(direction)
        if length < 1e-9:
            direction, length = np.array([0.0, 0.0, 1.0]), 0.0
        tails[j] = heads[j] + direction / max(length, 1e-12) * max(0.5 * length, min_len)
    return tails


def default_roll_refs(heads: np.ndarray, tails: np.ndarray) -> np.ndarray:
    """Directions for each bone's local Z axis: mostly vertical bones point Z forward
    (-Y, where a character built by LocoStyle faces), the others point Z up."""
    axis = tails - heads
    axis = axis / np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    refs = np.tile([0.0, 0.0, 1.0], (len(heads), 1))
    refs[np.abs(axis[:, 2]) > 0.7] = [0.0, -1.0, 0.0]
    return refs


def create_armature(name: str, joint_names: Sequence[str], parents: Sequence[int], heads: np.ndarray,
                    tails: np.ndarray, roll_refs: np.ndarray | None = None,
                    collection: bpy.types.Collection | None = None) -> bpy.types.Object:
    """Create an armature object with one bone per joint (heads and tails in the
    armature's space, Blender axes).  Bones are not connected, so every joint may
    carry its own translation.  ``roll_refs`` gives, per bone, the direction its
    local Z axis should face (projected onto the plane normal to the bone)."""
    heads = np.asarray(heads, dtype=np.float64)
    tails = np.asarray(tails, dtype=np.float64)
    refs = default_roll_refs(heads, tails) if roll_refs is None else np.asarray(roll_refs, dtype=np.float64)
    data = bpy.data.armatures.new(name)
    data.display_type = 'STICK'
    obj = bpy.data.objects.new(name, data)
    (collection or bpy.context.scene.collection).objects.link(obj)
    with edit_mode(obj):
        bones = []
        for j, joint in enumerate(joint_names):
            eb = data.edit_bones.new(joint)
            eb.head = heads[j]
            eb.tail = tails[j]
            eb.use_connect = False
            eb.align_roll(refs[j])
            bones.append(eb)
        for j, p in enumerate(parents):
            if p >= 0:
                bones[j].parent = bones[p]
    for pb in obj.pose.bones:
        pb.rotation_mode = 'QUATERNION'
    return obj


class edit_mode:
    """Context manager: make ``obj`` active and enter edit mode, leave it afterwards."""

    def __init__(self, obj: bpy.types.Object):
        self.obj = obj
        self.previous = None

    def __enter__(self):
        view_layer = bpy.context.view_layer
        if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
            bpy.ops.object.mode_set(mode='OBJECT')
        self.previous = view_layer.objects.active
        view_layer.objects.active = self.obj
        bpy.ops.object.mode_set(mode='EDIT')
        return self.obj

    def __exit__(self, *exc):
        bpy.ops.object.mode_set(mode='OBJECT')
        if self.previous is not None and self.previous.name in bpy.context.view_layer.objects:
            bpy.context.view_layer.objects.active = self.previous
        return False


def rest_matrices(obj: bpy.types.Object) -> np.ndarray:
    """(B, 4, 4) armature-space rest matrices (``bone.matrix_local``), in pose-bone order."""
    bones = obj.data.bones
    flat = np.empty(len(bones) * 16, dtype=np.float32)
    bones.foreach_get("matrix_local", flat)
    # foreach_get returns each matrix column-major
    return flat.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)


def pose_matrices(obj: bpy.types.Object) -> np.ndarray:
    """(B, 4, 4) evaluated armature-space pose matrices (``pose_bone.matrix``)."""
    bones = obj.pose.bones
    flat = np.empty(len(bones) * 16, dtype=np.float32)
    bones.foreach_get("matrix", flat)
    return flat.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)


def bone_parent_indices(obj: bpy.types.Object) -> np.ndarray:
    """Parent index of each pose bone (-1 for roots), in pose-bone order."""
    index = {b.name: i for i, b in enumerate(obj.data.bones)}
    return np.array([index[b.parent.name] if b.parent else -1 for b in obj.data.bones], dtype=np.int64)
