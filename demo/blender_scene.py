"""The demo's Blender part: a stylised crowd walking along a path, saved and rendered.

Run by demo/main.py inside a headless Blender::

    blender -b --factory-startup --python-use-system-env --python-exit-code 1 \\
        --python demo/blender_scene.py -- --library out/demo_library.lsl --out out

What it does, with the core (``locostyle.synthesis``) and the add-on's Blender layer
(``locostyle.blender.rig`` / ``crowd``):

1. every character gets its own lane of a gently curving path (styles assigned lane by
   lane, rows 1.6 m apart) and the crowd is planned and walked together
   (``agents.walk_crowd``: reciprocal avoidance, each walk along its planned track at its
   style's own speed, so a fast row does not walk through a slow one); with
   ``--no-avoid`` each walks its lane alone
   (``synthesis.generate_motion(..., path=lane, consistent=True)``: root velocities made
   consistent with each step's stride and duration, which keeps the styles' speeds);
2. a position-driven character per walk (armature + capsule body), baked to keyframes
   in one pass, then the driving empties removed, so each armature holds a plain action;
3. a ground, the path drawn as a curve, a camera and Workbench settings;
4. ``out/demo.blend`` and ``out/preview.png`` (and ``out/preview.mp4`` when this
   Blender build has FFmpeg), each written under a temporary name and renamed at the end,
   so an interrupted run never leaves a half-written file;
5. the crowd report ``out/crowd_report.json`` / ``.png``, measured on the baked armatures
   (``batch.write_crowd_report``: the closest two characters over time, each one's route
   error and stop, the foot figures).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import bpy
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT / "addon") not in sys.path:
    sys.path.insert(0, str(ROOT / "addon"))

STYLE_COLOURS = {
    "neutral": (0.80, 0.80, 0.80),
    "old": (0.85, 0.55, 0.20),
    "proud": (0.20, 0.45, 0.90),
    "tired": (0.45, 0.70, 0.35),
}
EXTRA_COLOURS = [(0.80, 0.30, 0.55), (0.55, 0.35, 0.80), (0.30, 0.75, 0.75)]


def log(msg: str) -> None:
    print(f"[blender] {msg}", flush=True)


def parse_args(argv):
    ap = argparse.ArgumentParser(prog="demo/blender_scene.py")
    ap.add_argument("--library", required=True)
    ap.add_argument("--out", required=True, help="output folder")
    ap.add_argument("--styles", default="old,proud,tired")
    ap.add_argument("--count", type=int, default=12)
    ap.add_argument("--length", type=float, default=14.0, help="path length in metres")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--candidates", type=int, default=120)
    ap.add_argument("--raw-velocities", action="store_true",
                    help="keep the sampled root velocities (default: make them consistent with "
                         "stride and cadence, synthesis.generate_motion(consistent=True))")
    ap.add_argument("--no-avoid", action="store_true",
                    help="walk every lane alone (not planned together: characters may overlap)")
    ap.add_argument("--resolution", default="1280x720")
    ap.add_argument("--video", action="store_true", help="also render a short video (FFmpeg)")
    ap.add_argument("--video-resolution", default="480x270")
    ap.add_argument("--video-seconds", type=float, default=6.0)
    return ap.parse_args(argv)


def centre_path(length: float, n: int = 80) -> np.ndarray:
    """The crowd's path: ground points (x, z) in metres (Y-up core space), a gentle S (1 m
    wide for 14 m and longer; narrower for shorter paths, so that the lanes 1.3-1.4 m to
    either side never turn tighter than they are far from it and loop)."""
    z = np.linspace(0.0, length, n)
    ramp = np.clip(z / 3.0, 0.0, 1.0)
    x = min(1.0, length / 14.0) * np.sin(2 * np.pi * z / length) * ramp * ramp * (3 - 2 * ramp)
    return np.stack([x, z], 1)


def offset_path(path: np.ndarray, lateral: float, back: float, end_back: float = 0.0) -> np.ndarray:
    """The path moved sideways (normal offset), started `back` metres earlier and ended
    `end_back` metres earlier."""
    d = np.gradient(path, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    normal = np.stack([d[:, 1], -d[:, 0]], 1)
    lane = path + lateral * normal
    if back > 0:
        lane = np.concatenate([lane[:1] - d[:1] * back, lane], 0)
    if end_back > 0:
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(lane, axis=0), axis=1))])
        end = s[-1] - end_back
        keep = s < end
        last = np.array([np.interp(end, s, lane[:, 0]), np.interp(end, s, lane[:, 1])])
        lane = np.concatenate([lane[keep], last[None]], 0)
    return lane


def clear_scene() -> None:
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for coll in list(bpy.data.collections):
        bpy.data.collections.remove(coll)


def add_ground(size: float, centre) -> None:
    mesh = bpy.data.meshes.new("Ground")
    h = size / 2
    mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    ground = bpy.data.objects.new("Ground", mesh)
    ground.location = (centre[0], centre[1], 0.0)
    ground.color = (0.55, 0.55, 0.52, 1.0)
    bpy.context.scene.collection.objects.link(ground)


def add_path_curve(path_yup: np.ndarray) -> None:
    """The path as a thin flat ribbon on the ground (Z up: x, -z)."""
    curve = bpy.data.curves.new("CrowdPath", 'CURVE')
    curve.dimensions = '3D'
    spline = curve.splines.new('POLY')
    spline.points.add(len(path_yup) - 1)
    for p, (x, z) in zip(spline.points, path_yup):
        p.co = (float(x), float(-z), 0.005, 1.0)
    curve.bevel_depth = 0.02
    obj = bpy.data.objects.new("CrowdPath", curve)
    obj.color = (0.95, 0.85, 0.2, 1.0)
    bpy.context.scene.collection.objects.link(obj)


def add_camera(target, distance: float) -> bpy.types.Object:
    from mathutils import Vector

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.lens = 35
    cam_data.clip_end = 500.0
    cam = bpy.data.objects.new("Camera", cam_data)
    bpy.context.scene.collection.objects.link(cam)
    # beside the path (which runs along -Y in Blender), a little ahead, at eye level x 2
    tgt = Vector((float(target[0]), float(target[1]), 0.9))
    cam.location = Vector((float(target[0]), float(target[1]), 0.0)) + \
        Vector((distance, -0.3 * distance, 0.3 * distance))
    cam.rotation_euler = (tgt - cam.location).to_track_quat('-Z', 'Y').to_euler()
    bpy.context.scene.camera = cam
    return cam


def setup_render(scene, resolution: str) -> None:
    w, h = (int(v) for v in resolution.lower().split("x"))
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.render.resolution_percentage = 100
    shading = scene.display.shading
    shading.light = 'STUDIO'
    shading.color_type = 'OBJECT'
    shading.show_shadows = True
    shading.show_cavity = True
    scene.display.shadow_shift = 0.1
    scene.render.film_transparent = False
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = (0.62, 0.70, 0.80)
    scene.render.image_settings.file_format = 'PNG'
    scene.render.image_settings.color_mode = 'RGB'


def style_colour(style: str, order: list) -> tuple:
    if style in STYLE_COLOURS:
        return STYLE_COLOURS[style]
    return EXTRA_COLOURS[order.index(style) % len(EXTRA_COLOURS)]


def build(args) -> dict:
    from locostyle import agents, synthesis
    from locostyle.library import Library
    from locostyle.blender import crowd, rig
    from locostyle.blender.importer import set_scene_timing

    t0 = time.perf_counter()
    lib = Library.load(args.library)
    styles = [s.strip() for s in args.styles.split(",") if s.strip()]
    missing = [s for s in styles if s not in lib.styles]
    if missing:
        raise SystemExit(f"styles {missing} are not in {args.library} (it has {lib.styles})")
    log(f"library {os.path.basename(args.library)}: styles {lib.styles}")
    scene = bpy.context.scene
    clear_scene()
    coll = bpy.data.collections.new("Crowd")
    scene.collection.children.link(coll)

    path = centre_path(args.length)
    lanes = len(styles)
    rows = int(math.ceil(args.count / lanes))
    routes, lane_styles = [], []
    for i in range(args.count):
        lane, row = i % lanes, i // lanes
        lateral = (lane - (lanes - 1) / 2) * 1.3 + 0.25 * ((row % 2) - 0.5)
        # rows keep their formation: each starts and ends 1.6 m behind the one ahead
        routes.append(offset_path(path, lateral, back=1.6 * row, end_back=1.6 * row))
        lane_styles.append(styles[lane])
    walks = []
    t = time.perf_counter()
    if args.no_avoid:
        for i, (route, style) in enumerate(zip(routes, lane_styles)):
            walks.append(synthesis.generate_motion(lib, style=style, seed=args.seed * 1000 + i,
                                                   path=route, candidates=args.candidates,
                                                   consistent=not args.raw_velocities))
    else:
        crowd_agents = [agents.Agent(route=route, style=style, group=i % lanes)
                        for i, (route, style) in enumerate(zip(routes, lane_styles))]
        stats = {}
        _, walks = agents.walk_crowd(lib, crowd_agents, seed=args.seed, stats=stats)
        log(f"planned and walked {len(walks)} characters together in {time.perf_counter() - t:.1f} s "
            f"({stats['replans']} re-plans)")
    characters, lengths, meta = [], [], []
    for i, (g, route, style) in enumerate(zip(walks, routes, lane_styles)):
        name = f"LS_{i + 1:02d}_{style}"
        character = rig.create_character(name, lib.skeleton, g.positions, frame_start=1,
                                         collection=coll, body=True)
        root = bpy.data.objects[character.root]
        armature = bpy.data.objects[character.armature]
        root["locostyle_style"] = style
        armature["locostyle_style"] = style
        # the route it walks (core axes, metres), for the crowd report
        armature["locostyle_route"] = [float(v) for v in np.asarray(route, dtype=np.float64).ravel()]
        colour = style_colour(style, styles)
        if character.body:
            bpy.data.objects[character.body].color = (*colour, 1.0)
        armature.color = (*colour, 1.0)
        characters.append(character)
        lengths.append(g.n_frames)
        err = g.path_error if g.path_error is not None else float("nan")
        meta.append((name, style, g.n_frames, err))
        log(f"character {i + 1:2d}/{args.count} {style:8s} {g.n_frames} frames "
            f"({g.n_frames * g.frame_time:.1f} s, path error {err:.2f} m)")
    last = max(lengths)
    set_scene_timing(scene, lib.frame_time, last, 1)
    log(f"baking {len(characters)} characters over {last} frames ...")
    t = time.perf_counter()
    crowd.bake_characters(characters, 1, last, remove_drivers=True)
    log(f"baked in {time.perf_counter() - t:.1f} s")

    add_ground(400.0, (float(path[:, 0].mean()), float(-path[:, 1].mean())))
    add_path_curve(path)
    return {"path": path, "frames": last, "meta": meta, "seconds": time.perf_counter() - t0,
            "frame_time": lib.frame_time, "rows": rows}


def crowd_centre(frame: int) -> np.ndarray:
    """Mean hips position (Z up) of the baked crowd at a frame."""
    scene = bpy.context.scene
    scene.frame_set(frame)
    pts = []
    for obj in bpy.data.objects:
        if obj.type == 'ARMATURE' and "locostyle_style" in obj:
            pb = obj.pose.bones.get("Hips") or obj.pose.bones[0]
            pts.append(np.array(obj.matrix_world @ pb.head))
    return np.mean(pts, axis=0) if pts else np.zeros(3)


def save_blend(final: Path) -> None:
    tmp = final.with_name(".partial_" + final.name)
    bpy.context.preferences.filepaths.save_version = 0
    bpy.ops.wm.save_as_mainfile(filepath=str(tmp), copy=True, compress=True)
    os.replace(tmp, final)


def render_still(scene, final: Path, frame: int) -> None:
    tmp = final.with_name(".partial_" + final.name)
    scene.frame_set(frame)
    scene.render.filepath = str(tmp)
    scene.render.use_file_extension = False
    bpy.ops.render.render(write_still=True)
    os.replace(tmp, final)


def follow_crowd(scene, frames: tuple, every: int = 15) -> None:
    """Key the camera so it travels beside the crowd (for the video; saved scene unchanged)."""
    from mathutils import Vector

    cam = scene.camera
    offset = cam.location - Vector(tuple(crowd_centre(frames[0])[:2]) + (0.0,))
    for f in list(range(frames[0], frames[1] + 1, every)) + [frames[1]]:
        c = crowd_centre(f)
        cam.location = Vector((float(c[0]), float(c[1]), 0.0)) + offset
        cam.rotation_euler = (Vector((float(c[0]), float(c[1]), 0.9)) - cam.location
                              ).to_track_quat('-Z', 'Y').to_euler()
        cam.keyframe_insert("location", frame=f)
        cam.keyframe_insert("rotation_euler", frame=f)


def render_video(scene, final: Path, resolution: str, frames: tuple) -> bool:
    if not getattr(bpy.app.build_options, "codec_ffmpeg", False):
        log("this Blender build has no FFmpeg: no video")
        return False
    tmp = final.with_name(".partial_" + final.name)
    shading = scene.display.shading
    keep = (scene.render.resolution_x, scene.render.resolution_y, scene.frame_start,
            scene.frame_end, scene.frame_step, scene.render.fps, scene.render.fps_base,
            shading.show_shadows, shading.show_cavity)
    w, h = (int(v) for v in resolution.lower().split("x"))
    scene.render.resolution_x, scene.render.resolution_y = w, h
    scene.frame_start, scene.frame_end = frames
    # software GL is slow here: every other frame at half the rate, no shadows or cavity
    scene.frame_step = 2
    scene.render.fps, scene.render.fps_base = max(1, int(round(scene.render.fps / 2))), 1.0
    shading.show_shadows = shading.show_cavity = False
    scene.render.image_settings.file_format = 'FFMPEG'
    scene.render.ffmpeg.format = 'MPEG4'
    scene.render.ffmpeg.codec = 'H264'
    scene.render.ffmpeg.constant_rate_factor = 'MEDIUM'
    scene.render.filepath = str(tmp)
    scene.render.use_file_extension = False
    follow_crowd(scene, frames)
    log(f"rendering video frames {frames[0]}-{frames[1]} at {resolution} ...")
    t = time.perf_counter()
    bpy.ops.render.render(animation=True)
    (scene.render.resolution_x, scene.render.resolution_y, scene.frame_start, scene.frame_end,
     scene.frame_step, scene.render.fps, scene.render.fps_base, shading.show_shadows,
     shading.show_cavity) = keep
    scene.render.image_settings.file_format = 'PNG'
    if not tmp.exists() or tmp.stat().st_size == 0:
        log("video render produced no file")
        return False
    os.replace(tmp, final)
    log(f"video in {time.perf_counter() - t:.1f} s")
    return True


def write_report(stem: Path) -> None:
    """The crowd report of the baked armatures (``batch.write_crowd_report``), its PNG
    written under a temporary name and renamed (the JSON is written that way already)."""
    from locostyle.blender import batch

    rigs = [o for o in bpy.data.objects if o.type == 'ARMATURE' and "locostyle_style" in o]
    tmp = stem.with_name(".partial_" + stem.name)
    rep = batch.write_crowd_report(rigs, str(tmp))
    os.replace(f"{tmp}.json", f"{stem}.json")
    if os.path.exists(f"{tmp}.png"):
        os.replace(f"{tmp}.png", f"{stem}.png")
    log(f"crowd report {stem}.json/.png: closest two characters {rep['closest_m']:.2f} m, "
        f"{rep['frames_closer_than_0.45_m']} frames closer than 0.45 m, route error max "
        f"{rep['route_max_m']:.2f} m")


def main(argv) -> None:
    args = parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    scene = bpy.context.scene
    info = build(args)
    setup_render(scene, args.resolution)
    # the camera frames the crowd a few seconds in, when the styles have spread out
    preview_frame = min(info["frames"], max(1, int(round(6.0 / info["frame_time"]))))
    centre = crowd_centre(preview_frame)
    add_camera(centre, 10.0)
    scene.frame_set(1)
    save_blend(out / "demo.blend")
    log(f"saved {out / 'demo.blend'}")
    render_still(scene, out / "preview.png", preview_frame)
    log(f"rendered {out / 'preview.png'} (frame {preview_frame})")
    write_report(out / "crowd_report")
    if args.video:
        end = min(info["frames"], 1 + int(round(args.video_seconds / info["frame_time"])))
        start = max(1, preview_frame - (end - 1) // 2)
        end = min(info["frames"], start + end - 1)
        render_video(scene, out / "preview.mp4", args.video_resolution, (start, end))
    log(f"done in {info['seconds']:.1f} s of generation and baking")


if __name__ == "__main__":
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else [])
