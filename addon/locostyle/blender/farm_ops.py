"""Render-farm operators: plan and submit to Slurm, follow, resubmit, cancel; write the
Flamenco job type and submit through Flamenco's add-on; and the farm's preview encoder
(``locostyle.farm_preview``, run headless by the check step).  The farm logic is the
core's (``locostyle.farm``, ``farm_slurm``); this module only gathers the panel's
settings and reports."""
from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from typing import Sequence

import bpy

from .. import farm

JOB_TYPE_FILE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                             "flamenco", "locostyle.js")


# ---- the preview encoder (Blender's own sequencer) ----------------------------------------

def _strips(editor):
    """The sequencer's strip collection: ``strips`` from Blender 4.4 (``sequences`` went in
    5.0), ``sequences`` before. (An empty ``strips`` is falsy: test for the attribute.)"""
    return editor.strips if hasattr(editor, "strips") else editor.sequences


def frame_name(pattern: str, frame: int) -> str:
    """A frame's file name from a Blender-style pattern: the last run of '#' becomes the
    zero-padded frame number ('frame_####.png', '######.png')."""
    import re

    runs = list(re.finditer(r"#+", pattern))
    if not runs:
        raise ValueError(f"frame name pattern '{pattern}' has no '#' for the frame number")
    m = runs[-1]
    return f"{pattern[:m.start()]}{frame:0{len(m.group())}d}{pattern[m.end():]}"


def encode_preview(frames_dir: str, first: int, last: int, fps: float, out: str,
                   pattern: str = "frame_####.png") -> str:
    """Encode frames FIRST..LAST of ``frames_dir`` (named by ``pattern``) into an H.264
    MP4 with the sequencer (a scene of its own), written to a temp name and renamed into
    ``out``."""
    names = [frame_name(pattern, f) for f in range(first, last + 1)]
    missing = [n for n in names if not os.path.isfile(os.path.join(frames_dir, n))]
    if missing:
        raise FileNotFoundError(f"preview: {len(missing)} frame(s) missing in '{frames_dir}', e.g. {missing[0]}")
    if not bpy.app.build_options.codec_ffmpeg:
        raise RuntimeError("this Blender is built without FFmpeg: no movie preview")
    img = bpy.data.images.load(os.path.join(frames_dir, names[0]))
    width, height = img.size
    bpy.data.images.remove(img)
    scene = bpy.data.scenes.new("LS_preview")
    editor = scene.sequence_editor_create()
    strip = _strips(editor).new_image("frames", os.path.join(frames_dir, names[0]), 1, 1)
    for name in names[1:]:
        strip.elements.append(name)
    scene.frame_start, scene.frame_end = 1, len(names)
    scene.render.resolution_x, scene.render.resolution_y = width + width % 2, height + height % 2
    scene.render.resolution_percentage = 100
    scene.render.fps = max(1, round(fps))
    scene.render.fps_base = scene.render.fps / fps if fps > 0 else 1.0
    settings = scene.render.image_settings
    if hasattr(settings, "media_type"):   # Blender 5: a movie is a media type of its own
        settings.media_type = 'VIDEO'
    settings.file_format = 'FFMPEG'
    scene.render.ffmpeg.format = 'MPEG4'
    scene.render.ffmpeg.codec = 'H264'
    scene.render.ffmpeg.constant_rate_factor = 'MEDIUM'
    scene.render.use_file_extension = False
    out = os.path.abspath(out)
    tmp = os.path.join(os.path.dirname(out), f".{os.path.basename(out)}.{os.getpid()}.mp4")
    scene.render.filepath = tmp
    bpy.ops.render.render(animation=True, scene=scene.name)
    if not os.path.isfile(tmp) or os.path.getsize(tmp) == 0:
        raise RuntimeError(f"preview: Blender wrote no movie at '{tmp}'")
    os.replace(tmp, out)
    return out


class LOCOSTYLE_OT_farm_preview(bpy.types.Operator):
    """Encode a farm's rendered frames into a preview movie (the check step runs it)"""
    bl_idname = "locostyle.farm_preview"
    bl_label = "LocoStyle Farm Preview"
    bl_options = {'INTERNAL'}

    def execute(self, context):
        p = argparse.ArgumentParser(prog="locostyle farm_preview")
        p.add_argument("--frames-dir", required=True)
        p.add_argument("--first", type=int, required=True)
        p.add_argument("--last", type=int, required=True)
        p.add_argument("--fps", type=float, default=30.0)
        p.add_argument("--out", required=True)
        p.add_argument("--pattern", default="frame_####.png", help="frame file names, '#' = digits")
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
        a = p.parse_args(argv)
        try:
            out = encode_preview(a.frames_dir, a.first, a.last, a.fps, a.out, a.pattern)
        except (OSError, RuntimeError, ValueError) as exc:
            print(f"[locostyle] preview error: {exc}", flush=True)
            if bpy.app.background:
                raise SystemExit(1) from None
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        print(f"[locostyle] preview {out}", flush=True)
        return {'FINISHED'}


# ---- the panel's operators --------------------------------------------------------------

def shot_arguments(f) -> list:
    """The ``batch`` arguments of the panel's crowd (characters, styles, seed, steps)."""
    return ["--count", str(f.count), "--style", f.styles or "neutral", "--seed", str(f.seed),
            "--steps", str(f.steps), "--layout", f.layout]


def plan_from_panel(context) -> dict:
    """A farm plan of the panel's shot (written to its farm folder)."""
    f = context.scene.locostyle_farm
    library = bpy.path.abspath(context.scene.locostyle.library_path)
    work = bpy.path.abspath(f.work_dir)
    if not f.work_dir:
        raise farm.FarmError("choose a farm folder (shared by every node of the farm)")
    plan = farm.make_plan(work, library, shot_args=shot_arguments(f),
                          frames=(f.frame_start, f.frame_end), chunk_size=f.chunk_size,
                          engine=f.engine, resolution=(f.resolution_x, f.resolution_y),
                          samples=f.samples, blender=bpy.app.binary_path or "blender",
                          addon_path=farm.default_addon_path() if f.from_folder else None,
                          addon_module=__package__.rsplit(".", 1)[0])
    farm.save_plan(plan)
    return plan


def flamenco_batch_args(scene) -> str:
    """The bake's arguments for the Flamenco job type's ``locostyle_batch_args`` setting."""
    f = scene.locostyle_farm
    library = bpy.path.abspath(scene.locostyle.library_path)
    args = ["--library", library, *shot_arguments(f), "--engine", f.engine, "--resolution",
            str(f.resolution_x), str(f.resolution_y), "--samples", str(f.samples), "--stage"]
    return farm.shell_line(args)


def flamenco_available() -> bool:
    """Whether Flamenco's own add-on is enabled in this Blender."""
    import addon_utils

    return any(addon_utils.check(name)[1] for name in ("flamenco",))


def _summary(st: dict) -> str:
    parts = [st["state"]]
    if st.get("frames"):
        parts.append(f"frames {st['frames']['whole']}/{st['frames']['total']}")
    for stage, s in st["stages"].items():
        parts.append(f"{stage} {s['done']}/{s['total']}")
    return ", ".join(parts)


class LOCOSTYLE_OT_farm_submit(bpy.types.Operator):
    """Plan the crowd shot (bake once, render in chunks) and submit it to the chosen farm"""
    bl_idname = "locostyle.farm_submit"
    bl_label = "Submit to Farm"

    def execute(self, context):
        f = context.scene.locostyle_farm
        if f.frame_end < f.frame_start:
            self.report({'ERROR'}, f"frames: the end {f.frame_end} is before the start {f.frame_start}")
            return {'CANCELLED'}
        if f.backend == 'FLAMENCO':
            return self._flamenco(context)
        from .. import farm_slurm
        try:
            plan = plan_from_panel(context)
            made = farm_slurm.submit(plan, f.partition or None, f.sbatch_options, f.cpus_per_task)
            f.state = _summary(farm_slurm.status(plan))
        except (farm.FarmError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        f.jobs = ", ".join(f"{m['stage']} {m['job_id']}" for m in made)
        self.report({'INFO'}, f"submitted to Slurm: {f.jobs}")
        return {'FINISHED'}

    def _flamenco(self, context):
        f = context.scene.locostyle_farm
        if not flamenco_available():
            self.report({'ERROR'}, "Flamenco's add-on is not enabled: install it from your Flamenco "
                                   "Manager's web page, put the job type (Write Job Type) in the "
                                   "Manager's scripts/ folder, then submit the 'LocoStyle Crowd' job type")
            return {'CANCELLED'}
        scene = context.scene
        try:
            scene.flamenco_job_type = "locostyle"
        except TypeError:
            self.report({'ERROR'}, "the Flamenco Manager does not offer the 'locostyle' job type: write "
                                   "the job type into its scripts/ folder, restart it and refresh "
                                   "the job types in Flamenco's panel")
            return {'CANCELLED'}
        js = scene.flamenco_job_settings
        for key, value in (("locostyle_batch_args", flamenco_batch_args(scene)),
                           ("chunk_size", f.chunk_size), ("frames", f"{f.frame_start}-{f.frame_end}"),
                           ("locostyle_addon", __package__.rsplit(".", 1)[0])):
            if hasattr(js, key):
                setattr(js, key, value)
        return bpy.ops.flamenco.submit_job('INVOKE_DEFAULT')


class LOCOSTYLE_OT_farm_status(bpy.types.Operator):
    """Read the farm's progress (Slurm's job states and the frames on disk) into the panel"""
    bl_idname = "locostyle.farm_status"
    bl_label = "Refresh Farm State"

    def execute(self, context):
        from .. import farm_slurm
        f = context.scene.locostyle_farm
        try:
            f.state = _summary(farm_slurm.status(farm.load_plan(bpy.path.abspath(f.work_dir))))
        except (farm.FarmError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        return {'FINISHED'}


class LOCOSTYLE_OT_farm_resubmit(bpy.types.Operator):
    """Resubmit the chunks that failed or were killed (and the check after them)"""
    bl_idname = "locostyle.farm_resubmit"
    bl_label = "Resubmit Failed"

    def execute(self, context):
        from .. import farm_slurm
        f = context.scene.locostyle_farm
        try:
            plan = farm.load_plan(bpy.path.abspath(f.work_dir))
            made = farm_slurm.resubmit(plan)
            f.state = _summary(farm_slurm.status(plan))
        except (farm.FarmError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, f"resubmitted {len(made)} job(s)" if made else "nothing to resubmit")
        return {'FINISHED'}


class LOCOSTYLE_OT_farm_cancel(bpy.types.Operator):
    """Cancel the farm's jobs (scancel) and remove half-written frames"""
    bl_idname = "locostyle.farm_cancel"
    bl_label = "Cancel Farm Jobs"

    def execute(self, context):
        from .. import farm_slurm
        f = context.scene.locostyle_farm
        try:
            ids = farm_slurm.cancel(farm.load_plan(bpy.path.abspath(f.work_dir)))
        except (farm.FarmError, OSError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        f.state = "cancelled"
        self.report({'INFO'}, f"cancelled {', '.join(ids) or 'nothing'}")
        return {'FINISHED'}


class LOCOSTYLE_OT_farm_write_job_type(bpy.types.Operator):
    """Copy the LocoStyle Flamenco job type (locostyle.js) into a Flamenco Manager's scripts/ folder"""
    bl_idname = "locostyle.farm_write_job_type"
    bl_label = "Write Job Type"

    def execute(self, context):
        f = context.scene.locostyle_farm
        folder = bpy.path.abspath(f.job_type_dir)
        if not folder or not os.path.isdir(folder):
            self.report({'ERROR'}, f"the scripts folder '{folder}' does not exist (it is 'scripts' "
                                   f"beside flamenco-manager)")
            return {'CANCELLED'}
        out = os.path.join(folder, "locostyle.js")
        with tempfile.NamedTemporaryFile("wb", dir=folder, delete=False, suffix=".tmp") as tmp:
            with open(JOB_TYPE_FILE, "rb") as src:
                shutil.copyfileobj(src, tmp)
        os.replace(tmp.name, out)
        self.report({'INFO'}, f"wrote {out}: restart the Manager (or refresh its job types)")
        return {'FINISHED'}


CLASSES: Sequence[type] = (LOCOSTYLE_OT_farm_preview, LOCOSTYLE_OT_farm_submit, LOCOSTYLE_OT_farm_status,
                           LOCOSTYLE_OT_farm_resubmit, LOCOSTYLE_OT_farm_cancel,
                           LOCOSTYLE_OT_farm_write_job_type)
