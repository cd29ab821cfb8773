"""Crowds: layouts (line, grid, random area, along a curve), style mixes, time offsets,
and the whole generate -> rig -> bake pass.

Motions come from the core (``locostyle.synthesis.generate_motion`` on a
``locostyle.library.Library``); any other source of canonical positions can be
passed as ``motion_source`` (used by the tests and benchmarks before a library exists).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import bpy
import numpy as np

from . import armature as arm
from . import bake as bake_mod
from . import rig

LAYOUTS = ("LINE", "GRID", "RANDOM", "CURVE")

# (style, seed, steps[, path=...]) -> (positions (F, 21, 3) metres Y up, frame_time); a source
# that takes ``path`` ((N, 2) ground points x, z in metres, core axes) walks along it
MotionSource = Callable[..., tuple[np.ndarray, float]]

_LIBRARIES: dict[tuple[str, float], object] = {}


def load_library(path: str):
    """A ``locostyle.library.Library`` loaded once per file version (kept outside
    Blender's undo, looked up again by path)."""
    from .. import library

    path = os.path.abspath(bpy.path.abspath(str(path)))
    key = (path, os.path.getmtime(path))
    if key not in _LIBRARIES:
        for old in [k for k in _LIBRARIES if k[0] == path]:
            del _LIBRARIES[old]
        _LIBRARIES[key] = library.Library.load(path)
    return _LIBRARIES[key]


def remember_library(path: str, lib) -> None:
    """Put a library read elsewhere (the worker of ``library_load``) into the cache."""
    path = os.path.abspath(bpy.path.abspath(str(path)))
    for old in [k for k in _LIBRARIES if k[0] == path]:
        del _LIBRARIES[old]
    _LIBRARIES[(path, os.path.getmtime(path))] = lib


def forget_libraries() -> None:
    """Drop the cached libraries (on unregister)."""
    _LIBRARIES.clear()


def library_source(lib, action: str = "walk", ground=None) -> MotionSource:
    """Motions sampled from a trained library by the core's synthesis; with ``path`` the
    synthesis walks along it (the number of steps then follows from its length); with
    ``speed`` (m/s) at that pace, coming to rest standing at the path's end; with
    ``ground`` (a core ``f(x, z) -> y``) on that terrain."""
    from .. import synthesis

    def source(style: str, seed: int, steps: int, path: np.ndarray | None = None,
               speed: float | None = None, style_changes=()):
        motion = synthesis.generate_motion(lib, style=style, steps=steps, seed=seed, action=action,
                                           path=path, speed=speed, ground=ground,
                                           style_changes=style_changes,
                                           arrive="walk" if path is None else "stand")
        return np.asarray(motion.positions, dtype=np.float32), float(motion.frame_time)

    source.library = lib
    source.action = action
    source.ground = ground
    return source


def ground_function(obj: bpy.types.Object, top: float = 1000.0):
    """The terrain of a mesh object as a core ground function ``f(x, z) -> y`` (core axes,
    metres): rays cast straight down onto the evaluated mesh; where a ray misses, the
    height of the nearest hit so far (0 before any)."""
    import mathutils

    if obj is None or obj.type != 'MESH':
        raise ValueError(f"ground must be a mesh object, got {getattr(obj, 'type', obj)!r}")
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = obj.evaluated_get(depsgraph)
    inv = evaluated.matrix_world.inverted()
    down_world = mathutils.Vector((0.0, 0.0, -1.0))
    down = (inv.to_3x3() @ down_world).normalized()
    mat = evaluated.matrix_world

    def ground(x, z):
        x = np.asarray(x, dtype=np.float64)
        z = np.asarray(z, dtype=np.float64)
        pts = arm.to_z_up(np.stack([x.ravel(), np.zeros(x.size), z.ravel()], axis=1))
        out = np.empty(x.size)
        last = 0.0
        for k, (bx, by, _) in enumerate(pts):
            origin = inv @ mathutils.Vector((bx, by, top))
            hit, loc, _, _ = evaluated.ray_cast(origin, down)
            if hit:
                last = float((mat @ loc).z)
            out[k] = last
        return out.reshape(x.shape)

    return ground


def takes_path(source: MotionSource) -> bool:
    """Whether a motion source accepts ``path=`` (and so can walk along a curve)."""
    import inspect

    try:
        params = inspect.signature(source).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == "path" or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


# ---------------------------------------------------------------- layouts

def layout_line(count: int, spacing: float) -> list[tuple[tuple[float, float, float], float]]:
    """Side by side along X, centred, all facing -Y."""
    return [(((i - (count - 1) / 2) * spacing, 0.0, 0.0), 0.0) for i in range(count)]


def layout_grid(count: int, spacing: float) -> list[tuple[tuple[float, float, float], float]]:
    """Rows of ceil(sqrt(count)) characters, centred on the origin."""
    cols = max(1, math.ceil(math.sqrt(count)))
    rows = math.ceil(count / cols)
    out = []
    for i in range(count):
        r, c = divmod(i, cols)
        out.append((((c - (cols - 1) / 2) * spacing, (r - (rows - 1) / 2) * spacing, 0.0), 0.0))
    return out


def layout_random(count: int, spacing: float, area: tuple[float, float], seed: int
                  ) -> list[tuple[tuple[float, float, float], float]]:
    """Random spots in an area (width, depth) centred on the origin, at least
    ``spacing`` apart when room allows, random headings."""
    rng = np.random.default_rng(seed)
    points: list[np.ndarray] = []
    for _ in range(count):
        best = None
        for _attempt in range(30):
            p = (rng.random(2) - 0.5) * np.asarray(area, dtype=np.float64)
            d = min((np.linalg.norm(p - q) for q in points), default=np.inf)
            if best is None or d > best[0]:
                best = (d, p)
            if d >= spacing:
                break
        points.append(best[1])
    headings = rng.uniform(-math.pi, math.pi, count)
    return [((float(p[0]), float(p[1]), 0.0), float(h)) for p, h in zip(points, headings)]


def curve_points(curve: bpy.types.Object) -> np.ndarray:
    """(N, 3) world points along an evaluated curve object."""
    depsgraph = bpy.context.evaluated_depsgraph_get()
    evaluated = curve.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float64)
        mesh.vertices.foreach_get("co", co)
        co = co.reshape(-1, 3)
        # order the vertices along the edges (a curve's mesh is a chain)
        if len(mesh.edges):
            order = _chain_order(len(mesh.vertices), [tuple(e.vertices) for e in mesh.edges])
            co = co[order]
    finally:
        evaluated.to_mesh_clear()
    mw = np.array(curve.matrix_world)
    return co @ mw[:3, :3].T + mw[:3, 3]


def _chain_order(n: int, edges: Sequence[tuple[int, int]]) -> list[int]:
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for a, b in edges:
        neighbours[a].append(b)
        neighbours[b].append(a)
    start = next((i for i in range(n) if len(neighbours[i]) == 1), 0)
    order, seen = [start], {start}
    while True:
        nxt = [k for k in neighbours[order[-1]] if k not in seen]
        if not nxt:
            break
        order.append(nxt[0])
        seen.add(nxt[0])
    return order


def layout_curve(count: int, spacing: float, curve: bpy.types.Object
                 ) -> list[tuple[tuple[float, float, float], float]]:
    """Characters along a curve, ``spacing`` apart (squeezed to fit its length),
    each facing along the curve's tangent."""
    pts = curve_points(curve)
    if len(pts) < 2:
        raise ValueError(f"curve '{curve.name}' has fewer than two points")
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(arc[-1])
    step = spacing if count < 2 or spacing * (count - 1) <= total else total / (count - 1)
    out = []
    for i in range(count):
        s = min(i * step, total)
        k = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1))
        t = (s - arc[k]) / max(seg[k], 1e-12)
        p = pts[k] + (pts[k + 1] - pts[k]) * t
        tangent = pts[k + 1] - pts[k]
        heading = math.atan2(tangent[0], -tangent[1])  # rotate -Y (our forward) onto the tangent
        out.append(((float(p[0]), float(p[1]), float(p[2])), heading))
    return out


def ground_polyline(points_z_up: np.ndarray) -> np.ndarray:
    """Blender points (N, 3), Z up, metres -> the core's ground polyline (N, 2) of (x, z),
    Y up (the inverse of ``armature.Y_UP_TO_Z_UP``: core x = x, core z = -y), with
    repeated points dropped."""
    core = arm.to_y_up(np.asarray(points_z_up, dtype=np.float64).reshape(-1, 3))[:, [0, 2]]
    if len(core) < 2:
        return core
    keep = np.concatenate([[True], np.linalg.norm(np.diff(core, axis=0), axis=1) > 1e-6])
    return core[keep]


def cut_polyline(points: np.ndarray, s0: float, s1: float) -> np.ndarray:
    """The part of a polyline (N, 2) between arc lengths ``s0`` and ``s1``."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s0, s1 = max(0.0, s0), min(float(arc[-1]), s1)

    def at(s):
        k = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(seg) - 1))
        return points[k] + (points[k + 1] - points[k]) * ((s - arc[k]) / max(seg[k], 1e-12))

    inner = points[(arc > s0 + 1e-9) & (arc < s1 - 1e-9)]
    return np.vstack([at(s0), inner, at(s1)])


def offset_polyline(points: np.ndarray, offset: float) -> np.ndarray:
    """A copy of a ground polyline (N, 2) shifted sideways by ``offset`` metres (positive:
    to the left of the direction of travel, Y up): every vertex moves along
    the bisector of its two segments' normals, by the mitre length that keeps both
    segments ``offset`` away (capped at twice the offset at sharp corners); the loops that
    makes inside bends tighter than the offset are cut out (``synthesis.remove_small_loops``)."""
    d = np.diff(points, axis=0)
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    # (dx, dz) turned a quarter about +Y: walking along +z, +x is on the left
    normals = np.stack([d[:, 1], -d[:, 0]], axis=1)
    vertex = np.vstack([normals[:1], normals[:-1] + normals[1:], normals[-1:]])
    vertex /= np.maximum(np.linalg.norm(vertex, axis=1, keepdims=True), 1e-12)
    seg_n = np.vstack([normals[:1], normals])  # a normal of a segment meeting the vertex
    cos_half = np.clip(np.sum(vertex * seg_n, axis=1), 0.5, 1.0)
    lane = points + vertex * (offset / cos_half)[:, None]
    # inside a bend tighter than the offset the lane loops back on itself: cut that out
    from .. import synthesis
    return synthesis.remove_small_loops(lane, 8.0 * abs(offset)) if offset else lane


def curve_paths(count: int, spacing: float, curve: bpy.types.Object, lanes: int = 0
                ) -> tuple[list[np.ndarray], float]:
    """Per character a ground path (core axes (x, z), metres) along ``curve``: the
    crowd walks in ``lanes`` side by side (0: everyone side by side up to five,
    otherwise about the square root of the count), ``spacing`` apart across, and in
    rows ``spacing`` apart along the curve (squeezed to leave each row at least a
    metre of path; the first row ends at the curve's end).  Returns the paths and the
    curve's height at its start (Blender Z)."""
    return lane_paths(count, spacing, curve_points(curve), lanes, f"curve '{curve.name}'")


def route_points(route: str) -> np.ndarray:
    """(N, 3) world points of a route given by name: a curve object, or objects (empties,
    say) joined by '>' from start to goal ("Start>Gate>Goal"), their world locations."""
    names = [n.strip() for n in route.split(">")] if ">" in route else [route]
    objs = [bpy.data.objects.get(n) for n in names]
    missing = [n for n, o in zip(names, objs) if o is None]
    if missing:
        raise ValueError(f"route {route!r}: no object named {', '.join(map(repr, missing))}")
    if len(objs) == 1:
        if objs[0].type != 'CURVE':
            raise ValueError(f"route {route!r} is not a curve object (or 'START>GOAL' objects)")
        return curve_points(objs[0])
    bpy.context.view_layer.update()     # world matrices of objects just placed by a script
    return np.array([tuple(o.matrix_world.translation) for o in objs], dtype=np.float64)


def lane_paths(count: int, spacing: float, pts: np.ndarray, lanes: int = 0, what: str = "route"
               ) -> tuple[list[np.ndarray], float]:
    """``curve_paths`` for a route given as world points (N, 3)."""
    ground = ground_polyline(pts)
    if len(ground) < 2:
        raise ValueError(f"{what} has fewer than two distinct points")
    length = float(np.sum(np.linalg.norm(np.diff(ground, axis=0), axis=1)))
    if lanes <= 0:
        lanes = count if count <= 5 else math.ceil(math.sqrt(count))
    lanes = max(1, min(lanes, count))
    rows = math.ceil(count / lanes)
    along = spacing
    if rows > 1 and length - (rows - 1) * along < 1.0:
        along = max(0.0, (length - 1.0) / (rows - 1))
    paths = []
    for i in range(count):
        row, lane = divmod(i, lanes)
        in_row = min(lanes, count - row * lanes)  # a short last row stays centred
        part = cut_polyline(ground, (rows - 1 - row) * along, length - row * along)
        paths.append(offset_polyline(part, (lane - (in_row - 1) / 2) * spacing))
    return paths, float(pts[0][2])


def layout(kind: str, count: int, spacing: float = 1.5, seed: int = 0, area: tuple[float, float] = (10.0, 10.0),
           curve: bpy.types.Object | None = None) -> list[tuple[tuple[float, float, float], float]]:
    """Placements (location, heading about Z) for ``count`` characters."""
    kind = kind.upper()
    if kind == "LINE":
        return layout_line(count, spacing)
    if kind == "GRID":
        return layout_grid(count, spacing)
    if kind == "RANDOM":
        return layout_random(count, spacing, area, seed)
    if kind == "CURVE":
        if curve is None or curve.type != 'CURVE':
            raise ValueError("layout 'CURVE' needs a curve object (select one or pass curve=...)")
        return layout_curve(count, spacing, curve)
    raise ValueError(f"unknown layout '{kind}'; expected one of {LAYOUTS}")


# ---------------------------------------------------------------- motions

def face_forward(positions: np.ndarray) -> np.ndarray:
    """Move a motion (F, 21, 3, Y up) so it starts with the hips over the origin,
    facing +Z (the placement then decides where it goes)."""
    from .. import skeleton as sk

    pos = np.asarray(positions, dtype=np.float64).copy()
    first = pos[0]
    across = (first[sk.UPPER_LEG_L] - first[sk.UPPER_LEG_R]) + (first[sk.UPPER_ARM_L] - first[sk.UPPER_ARM_R])
    heading = math.atan2(-across[2], across[0])
    c, s = math.cos(-heading), math.sin(-heading)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    pos[..., 0] -= first[sk.HIPS, 0]
    pos[..., 2] -= first[sk.HIPS, 2]
    return (pos @ rot.T).astype(np.float32)


def pick_styles(styles: Sequence[tuple[str, float]], count: int, seed: int) -> list[str]:
    """One style per character drawn from a weighted mix (deterministic per seed);
    with proportional counts so small crowds still follow the weights."""
    names = [s for s, w in styles if w > 0]
    weights = np.array([w for _, w in styles if w > 0], dtype=np.float64)
    if not names:
        raise ValueError("the style mix is empty (give at least one style with a positive weight)")
    weights /= weights.sum()
    counts = np.floor(weights * count).astype(int)
    rest = count - counts.sum()
    order = np.argsort(-(weights * count - counts))
    counts[order[:rest]] += 1
    picked = [n for n, c in zip(names, counts) for _ in range(c)]
    np.random.default_rng(seed).shuffle(picked)
    return picked


@dataclass
class CrowdSettings:
    """What a crowd is made of (the scripting API and the panels fill this)."""
    styles: list[tuple[str, float]] = field(default_factory=lambda: [("neutral", 1.0)])
    count: int = 1
    steps: int = 10
    duration: float = 0.0            # seconds; 0 = use steps
    seed: int = 0
    layout: str = "LINE"
    spacing: float = 1.5
    area: tuple[float, float] = (10.0, 10.0)
    curve: str | None = None         # curve object name
    lanes: int = 0                   # along a curve: characters side by side (0 = automatic)
    frame_start: int = 1
    time_offset: int = 0             # max random start delay in frames
    variation: float = 0.0           # +- relative height variation
    body: bool = True
    bake: bool = True
    remove_drivers: bool = False
    key_tolerance: float = 0.0       # bake: 0 = a key per frame, else reduced keys within this (m)
    name: str = "LS"
    avoid: bool = False              # along a curve: plan the characters together (ORCA)
    radius: float = 0.35             # ... each one's personal space (m)
    speed: tuple[float, float] | None = None   # walking speeds drawn from (min, max) m/s
    routes: list[str] = field(default_factory=list)   # curve names or "START>GOAL" object names:
    #                                                   `count` characters on each
    style_changes: list[tuple[float, str]] = field(default_factory=list)  # (metres, style) marks


def build_crowd(skeleton, source: MotionSource, settings: CrowdSettings, collection=None,
                progress: Callable[[str, float], None] | None = None) -> list[rig.Character]:
    """Generate, place, rig and (optionally) bake ``settings.count`` characters.

    Returns the characters (object names); the scene's frame range and rate cover
    the crowd."""
    scene = bpy.context.scene
    if collection is None:
        collection = bpy.data.collections.new(settings.name)
        scene.collection.children.link(collection)
    curve = bpy.data.objects.get(settings.curve) if settings.curve else None
    # along a curve, a source that can follow a path walks each character along its lane
    paths = None
    path_groups: list[int] = []
    count = settings.count
    if settings.routes:
        # several routes: `count` characters walk each (on its lanes), all planned together
        if not takes_path(source):
            raise ValueError("routes need a motion source that can follow a path (a library)")
        paths, ground_z = [], None
        for r_index, route in enumerate(settings.routes):
            part, z = lane_paths(settings.count, settings.spacing, route_points(route),
                                 settings.lanes, f"route {route!r}")
            path_groups += [r_index] * len(part)   # one route's lanes share its goals
            paths += part
            ground_z = z if ground_z is None else ground_z
        count = len(paths)
        places = [((0.0, 0.0, ground_z), 0.0)] * count
    elif settings.layout.upper() == "CURVE" and takes_path(source):
        if curve is None or curve.type != 'CURVE':
            raise ValueError("layout 'CURVE' needs a curve object (select one or pass curve=...)")
        paths, ground_z = curve_paths(settings.count, settings.spacing, curve, settings.lanes)
        path_groups = [0] * len(paths)
        places = [((0.0, 0.0, ground_z), 0.0)] * settings.count
    else:
        places = layout(settings.layout, settings.count, settings.spacing, settings.seed, settings.area, curve)
    styles = pick_styles(settings.styles, count, settings.seed)
    speeds = [None] * count
    if settings.speed is not None:
        lo, hi = (float(v) for v in settings.speed)
        if not (0 < lo <= hi):
            raise ValueError(f"speed range must be 0 < min <= max m/s, got {settings.speed!r}")
        speeds = list(np.random.default_rng(settings.seed + 104729).uniform(lo, hi, count))
    planned = None
    if paths is not None and settings.avoid:
        planned, paths = plan_along_paths(source, paths, styles, speeds, settings, path_groups)
    rng = np.random.default_rng(settings.seed + 7919)
    steps = settings.steps
    characters, frame_time, last = [], None, settings.frame_start
    template = body_mesh = None
    # baked and drivers removed anyway: skip the empties and constraints, bake from positions
    direct = settings.bake and settings.remove_drivers
    direct_positions: dict[str, tuple[np.ndarray, int]] = {}
    for i, ((loc, heading), style) in enumerate(zip(places, styles)):
        if progress:
            progress(f"generating {i + 1}/{count}", i / max(count, 1))
        if settings.duration > 0:  # about two steps per second, trimmed below
            steps = max(1, math.ceil(settings.duration / 0.5) + 1)
        start = settings.frame_start + (int(rng.integers(0, settings.time_offset + 1)) if settings.time_offset else 0)
        scale = 1.0 + float(rng.uniform(-settings.variation, settings.variation)) if settings.variation > 0 else 1.0
        if planned is not None or getattr(source, "ground", None) is not None:
            scale = 1.0   # planned tracks and terrain heights are in metres: no size variation
        if paths is not None:
            # the character's root sits on its path's start; it walks a path shrunk by
            # its own size variation about that point, which its scale maps back
            origin = paths[i][0]
            if planned is not None:   # planned together: the walk along its planned track
                positions, ft = planned[i]
            elif speeds[i] is not None or settings.style_changes:
                positions, ft = source(style, settings.seed + i, steps,
                                       path=origin + (paths[i] - origin) / scale, speed=speeds[i],
                                       style_changes=list(settings.style_changes))
            else:
                positions, ft = source(style, settings.seed + i, steps, path=origin + (paths[i] - origin) / scale)
            positions = np.array(positions, dtype=np.float32)
            positions[..., 0] -= origin[0]
            positions[..., 2] -= origin[1]
            x, y, _ = arm.to_z_up(np.array([origin[0], 0.0, origin[1]]))
            # on a terrain the heights are the terrain's own (absolute)
            loc = (float(x), float(y), 0.0 if getattr(source, "ground", None) is not None else loc[2])
        else:
            positions, ft = source(style, settings.seed + i, steps)
        frame_time = frame_time or ft
        if settings.duration > 0 and paths is None:  # along a path, the path decides the length
            positions = positions[: max(2, int(round(settings.duration / ft)) + 1)]
        if paths is None:
            positions = face_forward(positions)
        if template is None:
            # one armature datablock (the skeleton's T-pose) and one body mesh for the crowd
            if not hasattr(skeleton, "offsets"):
                from types import SimpleNamespace

                from .. import pose

                skeleton = SimpleNamespace(joint_names=list(skeleton.joint_names), parents=skeleton.parents,
                                           offsets=pose.rest_offsets(positions))
            template = rig.build_skeleton_armature(f"{settings.name}_skeleton", skeleton, collection)
            if settings.body:
                from .body_mesh import build_body_mesh

                body_mesh = build_body_mesh(template, f"{settings.name}_body")
        character = rig.create_character(f"{settings.name}_{i + 1:03d}_{style}", skeleton, positions,
                                         frame_start=start, location=loc, heading=heading,
                                         collection=collection, body=settings.body, template=template,
                                         body_template=body_mesh, finish=False, drivers=not direct)
        if direct:
            direct_positions[character.armature] = (arm.to_z_up(positions), start)
        root = bpy.data.objects[character.root]
        root["locostyle_style"] = style
        if paths is not None:   # the route it walks (core axes, metres), for reports
            root["locostyle_route"] = [float(v) for v in np.asarray(paths[i]).ravel()]
        if settings.variation > 0:
            root.scale = (scale,) * 3
        characters.append(character)
        last = max(last, start + len(positions) - 1)
    if characters:
        bpy.context.view_layer.update()  # builds the new objects' poses, once for the crowd
        names = list(skeleton.joint_names)
        for k, character in enumerate(characters):
            rig.finish_character(character, names, settings.frame_start, settings.body, body_mesh,
                                 collection=collection)
            if progress and k % 10 == 0:
                progress("rigging", k / len(characters))
    if template is not None:
        bpy.data.objects.remove(template, do_unlink=True)  # its data lives on in the characters
    if frame_time:
        from .importer import set_scene_timing

        set_scene_timing(scene, frame_time, last - settings.frame_start + 1, settings.frame_start)
    if settings.bake and characters:
        bake_characters(characters, settings.frame_start, last, settings.remove_drivers, progress,
                        direct_positions, key_tolerance=settings.key_tolerance)
    tidy_up(characters, collection)
    return characters


# ---------------------------------------------------------------- a tidy scene

HELPERS_SUFFIX = "_helpers"


def helpers_collection(collection: bpy.types.Collection, create: bool = True) -> bpy.types.Collection | None:
    """The child collection of a crowd's collection that holds its helpers (root,
    joint and pole empties)."""
    for child in collection.children:
        if child.get("locostyle_helpers"):
            return child
    if not create:
        return None
    helpers = bpy.data.collections.new(collection.name + HELPERS_SUFFIX)
    helpers["locostyle_helpers"] = 1
    collection.children.link(helpers)
    return helpers


def _layer_collections(layer_collection, found=None) -> list:
    found = [] if found is None else found
    found.append(layer_collection)
    for child in layer_collection.children:
        _layer_collections(child, found)
    return found


def all_helper_collections() -> list[bpy.types.Collection]:
    """Every LocoStyle helpers collection of the file."""
    return [c for c in bpy.data.collections if c.get("locostyle_helpers")]


def set_helpers_visible(visible: bool, view_layer=None) -> int:
    """Show or hide (in the viewport, and so in the Dope Sheet and Graph Editor) and make
    (un)selectable every helpers collection; returns how many there are."""
    view_layer = view_layer or bpy.context.view_layer
    helpers = all_helper_collections()
    names = {c.name for c in helpers}
    for lc in _layer_collections(view_layer.layer_collection):
        if lc.collection.name in names:
            lc.hide_viewport = not visible
    for c in helpers:
        c.hide_select = not visible
    return len(helpers)


def helpers_visible(view_layer=None) -> bool:
    """Whether any helpers collection is shown in the view layer."""
    view_layer = view_layer or bpy.context.view_layer
    names = {c.name for c in all_helper_collections()}
    return any(not lc.hide_viewport for lc in _layer_collections(view_layer.layer_collection)
               if lc.collection.name in names)


def tidy_up(characters: Sequence[rig.Character], collection: bpy.types.Collection) -> None:
    """After generating: the helpers (root, joint and pole empties) move to the crowd's
    hidden, unselectable helpers collection, so the viewport shows no empties and no
    relationship lines and the Dope Sheet lists no helper; the new armatures are the
    selection and the first is active (the Graph Editor shows its channels)."""
    if not characters:
        return
    helpers = helpers_collection(collection)
    for character in characters:
        for name in [character.root, *character.targets]:
            obj = bpy.data.objects.get(name)
            if obj is None:
                continue
            if helpers not in list(obj.users_collection):
                helpers.objects.link(obj)
            for other in list(obj.users_collection):
                if other != helpers:
                    other.objects.unlink(obj)
    view_layer = bpy.context.view_layer
    for lc in _layer_collections(view_layer.layer_collection):
        if lc.collection == helpers:
            lc.hide_viewport = True
    helpers.hide_select = True
    select_only([bpy.data.objects[c.armature] for c in characters], view_layer)


def select_only(objects: Sequence[bpy.types.Object], view_layer=None) -> None:
    """Make ``objects`` the selection of the view layer, the first one active."""
    view_layer = view_layer or bpy.context.view_layer
    for obj in view_layer.objects:
        # None: an object deleted a moment ago (helpers removed after a bake; Blender 4.x
        # lists it until the view layer is rebuilt)
        if obj is not None and obj.select_get(view_layer=view_layer):
            obj.select_set(False, view_layer=view_layer)
    for obj in objects:
        if obj.name in view_layer.objects:
            obj.select_set(True, view_layer=view_layer)
    if objects and objects[0].name in view_layer.objects:
        view_layer.objects.active = objects[0]


def plan_along_paths(source: MotionSource, paths, styles, speeds, settings: CrowdSettings,
                     groups: Sequence[int] = ()):
    """Every character's walk along its lane, planned together so that none walks through
    another (``locostyle.agents``: ORCA in C, then each walk synthesised along its planned
    track and retimed to it); characters of one group (``groups[i]``: the lanes of one
    route) trade lanes where that keeps them out of each other's way (``Agent.group``).
    Needs a library source. Returns ([(positions, frame_time)], the lane each walked)."""
    from .. import agents as ag

    lib = getattr(source, "library", None)
    if lib is None:
        raise ValueError("avoidance needs a library (motion_source cannot be planned)")
    groups = list(groups) if len(groups) == len(paths) else [None] * len(paths)
    crowd = [ag.Agent(route=np.asarray(p, dtype=np.float64), style=st, speed=sp,
                      radius=float(settings.radius), style_changes=list(settings.style_changes),
                      group=g)
             for p, st, sp, g in zip(paths, styles, speeds, groups)]
    plans, motions = ag.walk_crowd(lib, crowd, seed=settings.seed, action=source.action,
                                   ground=source.ground)
    return ([(np.asarray(g.positions, dtype=np.float32), float(g.frame_time)) for g in motions],
            [p.route if p.route is not None else a.route for a, p in zip(crowd, plans)])


def bake_characters(characters: Sequence[rig.Character], frame_start: int, frame_end: int,
                    remove_drivers: bool = False, progress: Callable[[str, float], None] | None = None,
                    positions: dict | None = None, key_tolerance: float = 0.0) -> list:
    """Bake characters: those on a shared T-pose skeleton (crowds) from their empties'
    keys with rotations fitted in C (no frame stepping), the others by stepping the
    frames once for all of them; optionally delete their empties afterwards.
    ``key_tolerance`` > 0 (metres): reduced Bezier keys within it (``bake.reduce_keys``)."""
    objects = [bpy.data.objects[c.armature] for c in characters]
    t0 = time.perf_counter()
    solved = [o for o in objects if "locostyle_offsets" in o.data]
    stepped = [o for o in objects if "locostyle_offsets" not in o.data]
    actions = []
    for k, (c, obj) in enumerate(zip(characters, objects)):
        if obj in solved:
            data = obj.data
            offsets = np.asarray(data["locostyle_offsets"], dtype=np.float64).reshape(-1, 3)
            names = [b.name for b in data.bones]
            given, start = (positions or {}).get(obj.name, (None, frame_start))
            actions.append(bake_mod.bake_solved(obj, bpy.data.objects[c.root], names, offsets,
                                                list(data["locostyle_parents"]), remove_drivers,
                                                positions=given, frame_start=start,
                                                key_tolerance=key_tolerance))
            if progress and k % 10 == 0:
                progress("baking", k / len(objects))
    if stepped:
        actions += bake_mod.bake_armatures(stepped, frame_start, frame_end, remove_constraints=remove_drivers,
                                           progress=(lambda f: progress("baking", f)) if progress else None,
                                           key_tolerance=key_tolerance)
    if remove_drivers:
        rig.remove_drivers_of(characters)
    if progress:
        progress(f"baked {len(objects)} characters in {time.perf_counter() - t0:.1f} s", 1.0)
    return actions
