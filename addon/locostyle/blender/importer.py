"""BVH import backed by the C reader (``locostyle.bvh``): armatures, empties, folders.

The BVH is read and validated by the core; this module only converts the result to
Blender: rest pose (bone heads at the accumulated OFFSETs, tails at the main child or
End Site, a roll chosen from the bone direction), Y up to Z up, optional unit scale,
and one linear key per frame written with ``foreach_set``.

For a joint ``j`` with local rotation ``R`` (its rotation channels in file order) and
local translation ``t`` (its position channels, which replace the OFFSET, else the
OFFSET), the pose bone's basis is ``Rb^T C R C^T Rb`` (rotation) and
``Rb^T C s (t - offset)`` (location), where ``Rb`` is the bone's rest orientation,
``C`` the axis change and ``s`` the unit scale: the BVH rest pose has identity joint
rotations, so the basis depends on local quantities only.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import bpy
import numpy as np

from . import armature as arm
from . import keys
from .mathutil import compose_axis_rotations, quaternions_to_euler_xyz

ROTATION_CHANNELS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
POSITION_CHANNELS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


def read_motion(path: str):
    """Read a BVH with the core reader (raises locostyle.BVHError with file and line)."""
    from .. import bvh

    return bvh.read(str(path))


def local_transforms(motion) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per frame and joint: local rotations as quaternions (F, J, 4) (the joint's
    rotation channels composed in file order), local translations (F, J, 3) in file
    units, and a (J,) mask of the joints with position channels."""
    values = np.asarray(motion.values)
    n_frames = values.shape[0]
    n_joints = len(motion.joint_names)
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    rot = np.zeros((n_frames, n_joints, 4))
    rot[..., 0] = 1.0
    trans = np.broadcast_to(offsets, (n_frames, n_joints, 3)).copy()
    has_pos = np.zeros(n_joints, dtype=bool)
    col = 0
    for j, chans in enumerate(motion.channels):
        axes, cols = "", []
        for name in chans:
            if name in ROTATION_CHANNELS:
                axes += ROTATION_CHANNELS[name]
                cols.append(col)
            elif name in POSITION_CHANNELS:
                trans[:, j, POSITION_CHANNELS[name]] = values[:, col]
                has_pos[j] = True
            col += 1
        if axes:
            rot[:, j] = compose_axis_rotations(axes, values[:, cols])
    return rot, trans, has_pos


def end_site_positions(motion, heads: np.ndarray) -> dict[int, np.ndarray]:
    """Rest position of the first End Site of each joint that has one (file axes)."""
    sites: dict[int, np.ndarray] = {}
    for p, off in zip(np.asarray(motion.end_site_parents), np.asarray(motion.end_site_offsets, dtype=np.float64)):
        sites.setdefault(int(p), heads[int(p)] + off)
    return sites


def set_scene_timing(scene: bpy.types.Scene, frame_time: float, n_frames: int, frame_start: int = 1,
                     extend: bool = False) -> None:
    """Scene frame rate from the BVH frame time and the frame range of the clip."""
    if frame_time > 0:
        rate = 1.0 / frame_time
        fps = max(1, int(round(rate)))
        scene.render.fps = fps
        base = fps / rate
        scene.render.fps_base = 1.0 if abs(base - 1.0) < 1e-3 else base
    end = frame_start + max(n_frames, 1) - 1
    if extend:
        scene.frame_start = min(scene.frame_start, frame_start)
        scene.frame_end = max(scene.frame_end, end)
    else:
        scene.frame_start = frame_start
        scene.frame_end = end


def import_armature(motion, name: str | None = None, scale: float = 1.0, y_up: bool = True,
                    frame_start: int = 1, collection: bpy.types.Collection | None = None,
                    set_scene: bool = True, rotation_mode: str = 'XYZ') -> bpy.types.Object:
    """Build an animated armature from a ``locostyle.bvh.Motion``.

    ``scale`` multiplies file units (0.01 for centimetres to metres); ``y_up`` converts
    the file's Y-up axes to Blender's Z up.  ``rotation_mode`` 'XYZ' keys Euler angles
    (three curves per bone, like Blender's own importer) or 'QUATERNION' (four).
    Returns the armature object.
    """
    name = name or Path(getattr(motion, "path", "") or "bvh").stem or "bvh"
    conv = arm.Y_UP_TO_Z_UP if y_up else np.eye(3)
    parents = [int(p) for p in np.asarray(motion.parents)]
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    heads_file = arm.rest_heads(parents, offsets)
    heads = heads_file @ conv.T * scale
    sites = {j: p @ conv.T * scale for j, p in end_site_positions(motion, heads_file).items()}
    tails = arm.bone_tails(parents, heads, sites)
    obj = arm.create_armature(name, motion.joint_names, parents, heads, tails, collection=collection)

    rb = arm.rest_matrices(obj)[:, :3, :3]
    rb = rb / np.linalg.norm(rb[:, :, :1], axis=1, keepdims=True)
    # basis rotation  L R L^T with L = Rb^T C: as quaternions qL qR qL*, which keeps w
    # and rotates the vector part by L; basis location  L s (t - offset)
    left = np.swapaxes(rb, 1, 2) @ conv  # (J,3,3)
    size = arm.skeleton_size(heads)
    action = keys.new_action(obj, name)
    euler = rotation_mode != 'QUATERNION'
    values = np.asarray(motion.values)
    loc_tol = 1e-6 * size
    col = 0
    for j, (pb, chans) in enumerate(zip(obj.pose.bones, motion.channels)):
        pb.rotation_mode = 'XYZ' if euler else 'QUATERNION'
        path = pb.path_from_id()
        axes, rot_cols, pos = "", [], {}
        for ch in chans:
            if ch in ROTATION_CHANNELS:
                axes += ROTATION_CHANNELS[ch]
                rot_cols.append(col)
            elif ch in POSITION_CHANNELS:
                pos[POSITION_CHANNELS[ch]] = col
            col += 1
        if pos:
            # position channels replace the OFFSET; skip the math when they restate it
            delta = np.zeros((len(values), 3))
            for axis, c in pos.items():
                delta[:, axis] = values[:, c] - offsets[j, axis]
            if float(np.abs(delta).max()) * scale > loc_tol:
                loc = (delta * scale) @ left[j].T
                keys.write_curves(action, [(path + ".location", i, pb.name, loc[:, i]) for i in range(3)],
                                  frame_start, loc_tol)
        if axes:
            q = compose_axis_rotations(axes, values[:, rot_cols])
            q[:, 1:] = q[:, 1:] @ left[j].T
            if euler:
                angles = quaternions_to_euler_xyz(q)
                prop = ".rotation_euler"
            else:
                angles = keys.continuous_quaternions(q)
                prop = ".rotation_quaternion"
            # near-constant curves (within 1e-7 rad) get a single key
            keys.write_curves(action, [(path + prop, i, pb.name, angles[:, i]) for i in range(angles.shape[1])],
                              frame_start, 1e-7)
    obj["locostyle_source"] = str(getattr(motion, "path", "") or "")
    obj["locostyle_scale"] = float(scale)
    if set_scene:
        set_scene_timing(bpy.context.scene, float(motion.frame_time), int(motion.n_frames), frame_start)
    return obj


def import_empties(motion, name: str | None = None, scale: float = 1.0, y_up: bool = True,
                   frame_start: int = 1, collection: bpy.types.Collection | None = None,
                   set_scene: bool = True, end_sites: bool = False) -> bpy.types.Object:
    """One empty per joint animated with its world position (our FK); the empties are
    children of a root empty named after the clip, which is returned."""
    name = name or Path(getattr(motion, "path", "") or "bvh").stem or "bvh"
    positions = np.asarray(motion.positions(end_sites=end_sites), dtype=np.float64) * scale
    conv = arm.Y_UP_TO_Z_UP if y_up else np.eye(3)
    positions = positions @ conv.T
    labels = list(motion.joint_names) + [f"{motion.joint_names[int(p)]}_end"
                                         for p in np.asarray(motion.end_site_parents)][: positions.shape[1] - len(motion.joint_names)]
    root = create_joint_empties(name, labels, positions, frame_start, collection)
    if set_scene:
        set_scene_timing(bpy.context.scene, float(motion.frame_time), int(motion.n_frames), frame_start)
    return root


def create_joint_empties(name: str, labels: Sequence[str], positions: np.ndarray, frame_start: int = 1,
                         collection: bpy.types.Collection | None = None, size: float = 0.03,
                         parent: bpy.types.Object | None = None) -> bpy.types.Object:
    """A root empty ``name`` (or the given ``parent``) with one child empty per label
    animated along ``positions`` (F, N, 3), Blender axes, in the root's space."""
    collection = collection or bpy.context.scene.collection
    root = parent
    if root is None:
        root = bpy.data.objects.new(name, None)
        root.empty_display_type = 'ARROWS'
        root.empty_display_size = 0.2
        collection.objects.link(root)
    create_empties(name, labels, positions, root, frame_start, collection, size)
    return root


def create_empties(prefix: str, labels: Sequence[str], positions: np.ndarray, parent: bpy.types.Object,
                   frame_start: int = 1, collection: bpy.types.Collection | None = None,
                   size: float = 0.03) -> list[bpy.types.Object]:
    """Child empties ``{prefix}_{label}`` of ``parent`` animated along ``positions``
    (F, N, 3) in the parent's space; returns them in label order."""
    collection = collection or bpy.context.scene.collection
    out = []
    for k, label in enumerate(labels):
        empty = bpy.data.objects.new(f"{prefix}_{label}", None)
        empty.empty_display_type = 'SPHERE'
        empty.empty_display_size = size
        collection.objects.link(empty)
        empty.parent = parent
        action = keys.new_action(empty, empty.name)
        keys.write_curves(action, [("location", i, "Location", positions[:, k, i]) for i in range(3)], frame_start)
        out.append(empty)
    return out


def bvh_files(folder: str) -> list[str]:
    """The .bvh files directly inside ``folder``, sorted by name."""
    return sorted(str(p) for p in Path(folder).iterdir() if p.suffix.lower() == ".bvh" and p.is_file())


def import_file(path: str, as_empties: bool = False, **kwargs) -> bpy.types.Object:
    """Read ``path`` with the core and build an armature (or joint empties)."""
    motion = read_motion(path)
    builder = import_empties if as_empties else import_armature
    return builder(motion, name=Path(path).stem, **kwargs)


def import_folder(folder: str, as_empties: bool = False, spacing: float = 0.0, **kwargs) -> list[bpy.types.Object]:
    """Import every .bvh of ``folder`` into a new collection named after it; the scene
    range covers the longest clip.  ``spacing`` (Blender units) spreads them along X."""
    files = bvh_files(folder)
    coll = bpy.data.collections.new(os.path.basename(os.path.normpath(folder)) or "bvh")
    bpy.context.scene.collection.children.link(coll)
    objects = []
    longest, frame_time = 0, None
    for k, path in enumerate(files):
        motion = read_motion(path)
        builder = import_empties if as_empties else import_armature
        obj = builder(motion, name=Path(path).stem, collection=coll, set_scene=False, **kwargs)
        obj.location.x += k * spacing
        objects.append(obj)
        longest = max(longest, int(motion.n_frames))
        frame_time = frame_time or float(motion.frame_time)
    if objects:
        set_scene_timing(bpy.context.scene, frame_time, longest, kwargs.get("frame_start", 1))
    return objects
