"""Batch crowds for technical animators and render farms.

    blender -b --python-exit-code 1 --python-expr "import bpy; bpy.ops.locostyle.batch()" -- \\
        --library LIB --style S --count 50 --out crowd.blend \\
        [--render DIR --engine WORKBENCH|EEVEE|CYCLES --frames A-B]

The operator ``locostyle.batch`` is the entry point: it does not depend on the module
name the add-on was installed under (``locostyle`` as a legacy add-on or from a
checkout, ``bl_ext.<repository>.locostyle`` as an extension).  The add-on must be
enabled: in the Preferences, or for this run with ``--addons MODULE``.  From a checkout
(``PYTHONPATH=addon blender -b --python-use-system-env ...``) the module call
``from locostyle.blender import batch; batch.main()`` works too.  Prints one progress
line per stage; a render farm splits the work with ``--frames``.  Errors end Blender
with status 1 (bad arguments: 2).
"""
from __future__ import annotations

import argparse
import math
import os
import shlex
import sys
import time
from typing import Sequence

import bpy
import numpy as np

from . import compat


def log(message: str) -> None:
    print(f"[locostyle] {message}", flush=True)


def parse_styles(text: str) -> list[tuple[str, float]]:
    """'proud' or a mix 'proud:2,elderly:1' -> [(style, weight), ...]."""
    out = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        name, _, weight = part.partition(":")
        out.append((name.strip(), float(weight) if weight else 1.0))
    if not out:
        raise argparse.ArgumentTypeError(f"no style in '{text}'")
    return out


def parse_frames(text: str) -> tuple[int, int]:
    """'A-B' (inclusive) or a single frame 'A'."""
    a, _, b = text.partition("-")
    try:
        start, end = int(a), int(b or a)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--frames expects A-B, got '{text}'") from None
    if end < start:
        raise argparse.ArgumentTypeError(f"--frames: end {end} before start {start}")
    return start, end


def parse_speed(text: str) -> tuple[float, float]:
    """'MIN-MAX' walking speeds in m/s (or one speed 'V')."""
    a, _, b = text.partition("-")
    try:
        lo, hi = float(a), float(b or a)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speed expects MIN-MAX in m/s, got '{text}'") from None
    if not (0 < lo <= hi):
        raise argparse.ArgumentTypeError(f"--speed: expected 0 < MIN <= MAX m/s, got '{text}'")
    return lo, hi


def parse_goals(text: str) -> list[str]:
    """'START>GOAL,START>GOAL,...': routes from a start object to a goal object (empties,
    with waypoints between if wanted: 'A>Gate>B')."""
    routes = [r.strip() for r in text.split(",") if r.strip()]
    bad = [r for r in routes if ">" not in r or not all(n.strip() for n in r.split(">"))]
    if not routes or bad:
        raise argparse.ArgumentTypeError(
            f"--goals expects START>GOAL pairs of object names joined by commas, got '{text}'")
    return routes


def parse_style_change(text: str) -> tuple[float, str]:
    """'METRES:STYLE': from that far along its walk a character changes style."""
    m, _, style = text.partition(":")
    try:
        metres = float(m)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--style-change expects METRES:STYLE, got '{text}'") from None
    if not style or metres < 0:
        raise argparse.ArgumentTypeError(f"--style-change expects METRES:STYLE with METRES >= 0, got '{text}'")
    return metres, style


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="locostyle batch", description="Build (and render) a LocoStyle crowd")
    p.add_argument("--library", required=True, help="style library file")
    p.add_argument("--style", type=parse_styles, default=[("neutral", 1.0)],
                   help="a style or a weighted mix 'proud:2,elderly:1'")
    p.add_argument("--count", type=int, default=10)
    p.add_argument("--out", required=True, help=".blend file to write")
    p.add_argument("--layout", default="GRID", choices=["LINE", "GRID", "RANDOM", "CURVE"])
    p.add_argument("--curve", default=None, help="curve object for --layout CURVE (in --scene-file): "
                   "the characters walk along it")
    p.add_argument("--lanes", type=int, default=0, help="--layout CURVE: characters side by side (0: automatic)")
    p.add_argument("--scene-file", default=None, help="start from this .blend instead of an empty scene")
    p.add_argument("--spacing", type=float, default=1.5)
    p.add_argument("--area", type=float, nargs=2, default=(10.0, 10.0))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--duration", type=float, default=0.0, help="seconds (overrides --steps)")
    p.add_argument("--time-offset", type=int, default=0)
    p.add_argument("--variation", type=float, default=0.05)
    p.add_argument("--action", default="walk")
    p.add_argument("--no-body", action="store_true")
    p.add_argument("--keep-rig", action="store_true", help="keep the empties and constraints after baking")
    p.add_argument("--render", default=None, metavar="DIR", help="render frames into DIR")
    p.add_argument("--engine", default="WORKBENCH", choices=["WORKBENCH", "CYCLES", "EEVEE"])
    p.add_argument("--frames", type=parse_frames, default=None, help="A-B: the frames to render")
    p.add_argument("--samples", type=int, default=16, help="Cycles samples")
    p.add_argument("--resolution", type=int, nargs=2, default=(640, 360))
    p.add_argument("--routes", default=None, metavar="CURVE,START>GOAL",
                   help="routes in --scene-file: curve objects, or objects (empties) joined by '>' "
                        "from start to goal; --count characters walk each, on --lanes")
    p.add_argument("--goals", type=parse_goals, default=[], metavar="START>GOAL,...",
                   help="routes from a start object to a goal object in --scene-file (empties; "
                        "'A>Gate>B' with waypoints); added to --routes")
    p.add_argument("--avoid", action="store_true",
                   help="plan the characters together so that none walks through another")
    p.add_argument("--radius", type=float, default=0.35, help="personal space with --avoid (m)")
    p.add_argument("--speed", type=parse_speed, default=None, metavar="MIN-MAX",
                   help="walking speeds (m/s), one drawn per character")
    p.add_argument("--ground", default=None, metavar="OBJECT",
                   help="a mesh (in --scene-file) the characters walk on, feet on its surface")
    p.add_argument("--style-change", type=parse_style_change, action="append", default=[],
                   metavar="METRES:STYLE", help="from this far along, walk in STYLE (repeatable)")
    p.add_argument("--report", action="store_true",
                   help="write a crowd report beside the .blend (OUT.report.json and .png): the "
                        "closest two characters over time, route errors, foot figures")
    p.add_argument("--stage", action="store_true",
                   help="set up the ground, sun, camera and --engine/--resolution/--samples as "
                        "--render does, without rendering (a render farm renders the .blend later)")
    p.add_argument("--summary", default=None, metavar="FILE.json",
                   help="write what was built (characters, frame range, fps, engine, resolution) "
                        "as JSON, after the .blend is saved")
    return p


def script_args(argv: Sequence[str] | None = None) -> list[str]:
    argv = list(sys.argv if argv is None else argv)
    return argv[argv.index("--") + 1:] if "--" in argv else []


def ensure_registered() -> None:
    """Register the add-on when it is not enabled (running from a checkout)."""
    if not hasattr(bpy.types.Scene, "locostyle"):
        from .. import register  # the package, whatever name it was installed under

        register()


def clear_scene() -> None:
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)


def stage_for_render(rigs, engine: str, resolution, samples: int) -> None:
    """Ground, sun and a camera that sees the whole crowd."""
    from mathutils import Vector

    scene = bpy.context.scene
    points = [r.parent.matrix_world.translation if r.parent else r.matrix_world.translation for r in rigs]
    lo = Vector((min(p.x for p in points), min(p.y for p in points), 0.0))
    hi = Vector((max(p.x for p in points), max(p.y for p in points), 0.0))
    centre = (lo + hi) / 2 + Vector((0.0, 0.0, 0.9))
    extent = max((hi - lo).length, 3.0)
    if "LS_ground" not in bpy.data.objects:
        mesh = bpy.data.meshes.new("LS_ground")
        s = extent * 2 + 10
        mesh.from_pydata([(-s, -s, 0), (s, -s, 0), (s, s, 0), (-s, s, 0)], [], [(0, 1, 2, 3)])
        ground = bpy.data.objects.new("LS_ground", mesh)
        ground.location = (centre.x, centre.y, 0.0)
        scene.collection.objects.link(ground)
    sun = bpy.data.objects.new("LS_sun", bpy.data.lights.new("LS_sun", 'SUN'))
    sun.rotation_euler = (math.radians(50), 0.0, math.radians(30))
    scene.collection.objects.link(sun)
    cam = bpy.data.objects.new("LS_camera", bpy.data.cameras.new("LS_camera"))
    scene.collection.objects.link(cam)
    cam.location = centre + Vector((0.0, -1.3 * extent - 4.0, 0.6 * extent + 2.0))
    cam.rotation_euler = (centre - cam.location).to_track_quat('-Z', 'Y').to_euler()
    scene.camera = cam
    scene.render.engine = compat.render_engine_id(engine, scene)
    log(f"render engine {scene.render.engine}, {resolution[0]} x {resolution[1]}")
    scene.render.resolution_x, scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    if engine == "CYCLES":
        scene.cycles.samples = samples
        scene.cycles.use_denoising = False  # Debian's Blender has no OpenImageDenoise
        scene.cycles.device = 'CPU'


def render_frames(directory: str, start: int, end: int) -> list[str]:
    scene = bpy.context.scene
    os.makedirs(directory, exist_ok=True)
    written = []
    for k, frame in enumerate(range(start, end + 1)):
        scene.frame_set(frame)
        path = os.path.join(os.path.abspath(directory), f"frame_{frame:04d}.png")
        scene.render.filepath = path
        t0 = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        written.append(path)
        log(f"rendered frame {frame} ({k + 1}/{end - start + 1}) in {time.perf_counter() - t0:.1f} s -> {path}")
    return written


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point (arguments after ``--``); exits non-zero on errors so
    ``--python-exit-code`` reports them."""
    args = build_parser().parse_args(script_args(argv))
    t0 = time.perf_counter()
    ensure_registered()
    from .. import blender as lsb

    if args.scene_file:
        bpy.ops.wm.open_mainfile(filepath=args.scene_file)
        ensure_registered()
    else:
        clear_scene()
    library = os.path.abspath(args.library)
    log(f"library {library}, styles {args.style}, {args.count} characters, layout {args.layout}")
    last = [-1.0]

    def progress(stage: str, fraction: float) -> None:
        if fraction - last[0] >= 0.1 or fraction >= 1.0 or stage.startswith("baked"):
            last[0] = fraction
            log(f"{stage} ({fraction * 100:.0f}%)")

    try:
        rigs = _generate(lsb, library, args, progress)
    except (OSError, ValueError) as exc:  # BVHError and ModelError are ValueErrors
        log(f"error: {exc}")
        raise SystemExit(1) from None
    return _finish(rigs, library, args, t0)


def _generate(lsb, library, args, progress):
    return lsb.generate(library=library, style=args.style, count=args.count, layout=args.layout, seed=args.seed,
                        steps=args.steps, duration=args.duration, spacing=args.spacing, area=tuple(args.area),
                        curve=args.curve, lanes=args.lanes, time_offset=args.time_offset, variation=args.variation,
                        body=not args.no_body, bake=True, remove_drivers=not args.keep_rig,
                        action=args.action, progress=progress, avoid=args.avoid, radius=args.radius,
                        speed=args.speed, ground=args.ground, style_changes=args.style_change,
                        routes=_routes(args))


def _routes(args) -> list[str] | None:
    """--routes and --goals together (None: neither given)."""
    routes = [r for r in args.routes.split(",") if r] if args.routes else []
    routes += args.goals
    return routes or None


def _finish(rigs, library, args, t0) -> int:
    scene = bpy.context.scene
    scene.locostyle.library_path = library
    log(f"{len(rigs)} characters, frames {scene.frame_start}-{scene.frame_end}, "
        f"{time.perf_counter() - t0:.1f} s")
    if args.render or args.stage:
        stage_for_render(rigs, args.engine, args.resolution, args.samples)
    out = os.path.abspath(args.out)
    os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=out)
    log(f"saved {out}")
    if args.summary:
        write_summary(args.summary, out, rigs, args)
    if args.report:
        rep = write_crowd_report(rigs, os.path.splitext(out)[0] + ".report")
        log(f"crowd report: closest two characters {rep['closest_m']:.2f} m, route error max "
            f"{rep['route_max_m']:.2f} m -> {os.path.splitext(out)[0]}.report.json/.png")
    if args.render:
        start, end = args.frames or (scene.frame_start, scene.frame_end)
        render_frames(args.render, start, end)
    log(f"done in {time.perf_counter() - t0:.1f} s")
    return 0


def write_summary(path: str, blend: str, rigs, args) -> None:
    """What the batch built, as JSON (atomic: temp file + rename): the .blend, the number
    of characters, the scene's frame range and fps, and the render settings."""
    import json

    scene = bpy.context.scene
    data = {"blend": blend, "characters": len(rigs), "frame_start": int(scene.frame_start),
            "frame_end": int(scene.frame_end), "fps": scene.render.fps / scene.render.fps_base,
            "engine": scene.render.engine, "staged": bool(args.render or args.stage),
            "resolution": [int(scene.render.resolution_x), int(scene.render.resolution_y)],
            "seed": args.seed}
    path = os.path.abspath(path)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(data, fh, indent=1)
    os.replace(tmp, path)
    log(f"summary {path}")


def baked_positions(rig) -> tuple[np.ndarray, float, float]:
    """(world joint positions (F, 21, 3) in the core's axes, metres Y up, frame time,
    start time) of a baked character, read back from its armature frame by frame."""
    from .. import skeleton as sk
    from . import armature as arm

    scene = bpy.context.scene
    first, last = (int(v) for v in rig.animation_data.action.frame_range)
    names = list(sk.CANONICAL_JOINTS)
    out = np.empty((last - first + 1, len(names), 3))
    for f in range(first, last + 1):
        scene.frame_set(f)
        mw = rig.matrix_world
        for j, n in enumerate(names):
            out[f - first, j] = tuple(mw @ rig.pose.bones[n].head)
    fps = scene.render.fps / scene.render.fps_base
    return arm.to_y_up(out), 1.0 / fps, (first - scene.frame_start) / fps


def write_crowd_report(rigs, stem: str) -> dict:
    """The crowd report (``locostyle.agents.crowd_report``) of baked characters, measured
    on what the .blend holds, against each character's route (kept on its root object;
    without one, the line from its first to its last position)."""
    from .. import agents as ag

    motions = [baked_positions(r) for r in rigs]
    agents = []
    for r, m in zip(rigs, motions):
        holder = r.parent if r.parent is not None and "locostyle_route" in r.parent else r
        if "locostyle_route" in holder:
            route = np.asarray(holder["locostyle_route"], dtype=np.float64).reshape(-1, 2)
        else:
            route = np.stack([m[0][0, 0, [0, 2]], m[0][-1, 0, [0, 2]] + 1e-3])
        agents.append(ag.Agent(route=route))
    return ag.crowd_report(agents, motions, stem + ".json", stem + ".png")


class LOCOSTYLE_OT_batch(bpy.types.Operator):
    """Build (and render) a crowd from batch arguments (the render-farm entry point)"""
    bl_idname = "locostyle.batch"
    bl_label = "LocoStyle Batch"
    bl_options = {'INTERNAL'}

    args: bpy.props.StringProperty(
        name="Arguments", default="",
        description="The batch arguments in shell syntax; empty: those after '--' on Blender's command line")

    def execute(self, context):
        argv = ["blender", "--", *shlex.split(self.args)] if self.args else None
        try:
            main(argv)
        except SystemExit as exc:
            if bpy.app.background:
                raise  # the farm sees the status: Blender exits with it
            self.report({'ERROR'}, f"LocoStyle batch stopped (status {exc.code}); see the console")
            return {'CANCELLED'}
        return {'FINISHED'}


CLASSES = (LOCOSTYLE_OT_batch,)
