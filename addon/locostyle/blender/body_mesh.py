"""A simple procedural body: one capsule per bone, skinned to its bone (weight 1).

Enough for a render to read as a person; the mesh data is shared by every
character of the same skeleton (vertex groups live on the mesh in Blender 3+).
"""
from __future__ import annotations

import bpy
import numpy as np

# capsule radius per canonical bone, for a skeleton of about 1.7 m
RADII = {
    "Hips": 0.12, "Spine": 0.11, "Chest": 0.13, "Neck": 0.05, "Head": 0.10,
    "Shoulder": 0.05, "UpperArm": 0.045, "LowerArm": 0.038, "Hand": 0.035,
    "UpperLeg": 0.075, "LowerLeg": 0.055, "Foot": 0.045, "Toes": 0.03,
}
SEGMENTS = 10
CAP_RINGS = 3


def bone_radius(name: str, length: float, scale: float) -> float:
    """Radius of a bone's capsule: from the table for canonical names, else 18 % of its length."""
    base = name.split("_")[0]
    if base in RADII:
        return min(RADII[base] * scale, 0.6 * max(length, 1e-6) + 0.02 * scale)
    return 0.18 * length


def capsule(length: float, radius: float) -> tuple[np.ndarray, list[tuple[int, ...]]]:
    """Vertices (bone-local: Y along the bone from 0 to ``length``) and faces of a capsule."""
    profile = []  # (y, ring radius), bottom pole to top pole
    for k in range(CAP_RINGS, 0, -1):
        a = np.pi / 2 * k / CAP_RINGS
        profile.append((-radius * np.sin(a) * 0.6, radius * np.cos(a)))
    profile.append((0.0, radius))
    profile.append((length, radius))
    for k in range(1, CAP_RINGS + 1):
        a = np.pi / 2 * k / CAP_RINGS
        profile.append((length + radius * np.sin(a) * 0.6, radius * np.cos(a)))
    angles = np.linspace(0.0, 2 * np.pi, SEGMENTS, endpoint=False)
    verts = [(0.0, profile[0][0] - 1e-4, 0.0)]
    for y, r in profile[1:-1]:
        verts += [(r * np.cos(t), y, r * np.sin(t)) for t in angles]
    verts.append((0.0, profile[-1][0] + 1e-4, 0.0))
    rings = len(profile) - 2
    faces: list[tuple[int, ...]] = []
    for s in range(SEGMENTS):
        faces.append((0, 1 + (s + 1) % SEGMENTS, 1 + s))
    for ring in range(rings - 1):
        a0, b0 = 1 + ring * SEGMENTS, 1 + (ring + 1) * SEGMENTS
        for s in range(SEGMENTS):
            s1 = (s + 1) % SEGMENTS
            faces.append((a0 + s, a0 + s1, b0 + s1, b0 + s))
    top = len(verts) - 1
    last = 1 + (rings - 1) * SEGMENTS
    for s in range(SEGMENTS):
        faces.append((last + s, last + (s + 1) % SEGMENTS, top))
    return np.array(verts), faces


def build_body_mesh(armature: bpy.types.Object, name: str | None = None) -> bpy.types.Mesh:
    """Capsules for every bone of ``armature`` in its rest pose (armature space), one
    vertex group per bone."""
    bones = list(armature.data.bones)
    heads = np.array([b.head_local for b in bones]) if bones else np.zeros((1, 3))
    size = float(np.linalg.norm(heads.max(axis=0) - heads.min(axis=0))) or 1.0
    scale = size / 1.9
    verts, faces, groups = [], [], []
    for b in bones:
        m = np.array(b.matrix_local)
        v, f = capsule(b.length, bone_radius(b.name, b.length, scale))
        base = sum(len(x) for x in verts)
        verts.append(v @ m[:3, :3].T + m[:3, 3])
        faces += [tuple(i + base for i in face) for face in f]
        groups.append((b.name, base, len(v)))
    mesh = bpy.data.meshes.new(name or f"{armature.data.name}_body")
    mesh.from_pydata(np.concatenate(verts).tolist() if verts else [], [], faces)
    mesh.update()
    for poly in mesh.polygons:
        poly.use_smooth = True
    mesh["locostyle_groups"] = [g[0] for g in groups]
    mesh["locostyle_ranges"] = [x for g in groups for x in g[1:]]
    return mesh


def attach_body(armature: bpy.types.Object, collection=None, mesh: bpy.types.Mesh | None = None) -> bpy.types.Object:
    """A body object skinned to ``armature`` (Armature modifier, one group per bone)."""
    collection = collection or bpy.context.scene.collection
    mesh = mesh or build_body_mesh(armature)
    body = bpy.data.objects.new(f"{armature.name}_body", mesh)
    collection.objects.link(body)
    body.parent = armature
    names = list(mesh.get("locostyle_groups", []))
    ranges = list(mesh.get("locostyle_ranges", []))
    # since Blender 3.0 the group names live in the mesh, like the weights: a body on a
    # mesh another body already skinned has them all (a crowd's bodies share one mesh;
    # naming them again for every body added 21 more names to the shared mesh each time,
    # each checked against all the others: 264 s for 1,000 bodies)
    if [g.name for g in body.vertex_groups] != names:
        for k, bone in enumerate(names):
            group = body.vertex_groups.new(name=bone)
            if len(mesh.vertices) and group.index == k:
                start, count = ranges[2 * k], ranges[2 * k + 1]
                group.add(list(range(start, start + count)), 1.0, 'REPLACE')
    mod = body.modifiers.new("Armature", 'ARMATURE')
    mod.object = armature
    return body
