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
from .mathutil import channel_rotations_in_basis, compose_axis_rotations, rotate_vectors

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


def channel_layout(channels: Sequence[Sequence[str]]) -> tuple[dict[str, list], dict[int, dict[int, int]]]:
    """Where each joint's channels sit in a frame row: rotations grouped by their axis
    order ``{axes: [(joint, [columns])...]}``, positions ``{joint: {axis: column}}``."""
    rot: dict[str, list] = {}
    pos: dict[int, dict[int, int]] = {}
    col = 0
    for j, chans in enumerate(channels):
        axes, cols = "", []
        for ch in chans:
            if ch in ROTATION_CHANNELS:
                axes += ROTATION_CHANNELS[ch]
                cols.append(col)
            elif ch in POSITION_CHANNELS:
                pos.setdefault(j, {})[POSITION_CHANNELS[ch]] = col
            col += 1
        if axes:
            rot.setdefault(axes, []).append((j, cols))
    return rot, pos


def basis_rotations(values: np.ndarray, layout: dict[str, list], left: np.ndarray, euler: bool = True,
                    constant_tol: float = 1e-7) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Pose-bone rotations ``L R L^T`` of every joint with rotation channels, computed for
    all joints of one axis order at once: ``{joint: (curves (F, 3|4), varies (3|4,))}``,
    Euler XYZ angles (unwrapped) or sign-continuous quaternions.  A curve that stays
    within ``constant_tol`` of its first value is marked constant."""
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for axes, members in layout.items():
        joints = [j for j, _ in members]
        cols = np.array([c for _, c in members])  # (G, k)
        curves = channel_rotations_in_basis(axes, values, cols, left[joints], euler)
        varies = np.abs(curves - curves[:1]).max(axis=0) > constant_tol if len(curves) else \
            np.zeros(curves.shape[1:], dtype=bool)
        for g, j in enumerate(joints):
            out[j] = (curves[:, g], varies[g])
    return out


def basis_locations(values: np.ndarray, layout: dict[int, dict[int, int]], offsets: np.ndarray,
                    left: np.ndarray, scale: float, tol: float) -> dict[int, np.ndarray]:
    """Pose-bone locations ``L s (t - offset)`` (F, 3) of the joints whose position
    channels move them off their OFFSET by more than ``tol`` (Blender units); channels
    that restate the OFFSET (every non-root joint of many capture files) need no curve."""
    out: dict[int, np.ndarray] = {}
    if not layout or not len(values):
        return out
    joints = list(layout)
    cols = [c for j in joints for c in layout[j].values()]
    base = np.array([offsets[j, axis] for j in joints for axis in layout[j]], dtype=np.float32)
    moved = np.abs(values[:, cols] - base).max(axis=0) * scale > tol  # one test for every channel
    k = 0
    for j in joints:
        pos = layout[j]
        if moved[k:k + len(pos)].any():
            delta = np.zeros((len(values), 3))
            for axis, c in pos.items():
                delta[:, axis] = values[:, c] - offsets[j, axis]
            out[j] = rotate_vectors(delta * scale, left[j][None])
        k += len(pos)
    return out


def import_armature(motion, name: str | None = None, scale: float = 1.0, y_up: bool = True,
                    frame_start: int = 1, collection: bpy.types.Collection | None = None,
                    set_scene: bool = True, rotation_mode: str = 'XYZ', samples: bool = False) -> bpy.types.Object:
    """Build an animated armature from a ``locostyle.bvh.Motion``.

    ``scale`` multiplies file units (0.01 for centimetres to metres); ``y_up`` converts
    the file's Y-up axes to Blender's Z up.  ``rotation_mode`` 'XYZ' keys Euler angles
    (three curves per bone, like Blender's own importer) or 'QUATERNION' (four).
    ``samples`` stores the varying curves as sampled points instead of keyframes (same
    values and evaluation, 4.5 times less memory; see ``keys.KeyWriter``).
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
    euler = rotation_mode != 'QUATERNION'
    values = np.asarray(motion.values)
    loc_tol = 1e-6 * size
    rot_layout, pos_layout = channel_layout(motion.channels)
    rotations = basis_rotations(values, rot_layout, left, euler)
    locations = basis_locations(values, pos_layout, offsets, left, scale, loc_tol)

    writer = keys.KeyWriter(keys.new_action(obj, name), len(values), frame_start, samples=samples)
    prop = ".rotation_euler" if euler else ".rotation_quaternion"
    for j, pb in enumerate(obj.pose.bones):
        pb.rotation_mode = 'XYZ' if euler else 'QUATERNION'
        path = pb.path_from_id()
        if j in locations:
            loc = locations[j]
            for i in range(3):
                writer.write(path + ".location", i, loc[:, i], pb.name, loc_tol)
        if j in rotations:
            angles, varies = rotations[j]
            for i in range(angles.shape[1]):
                writer.write(path + prop, i, angles[:, i], pb.name, varies=bool(varies[i]))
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
