"""The "Render farm" panel of the LocoStyle sidebar tab and its settings
(``scene.locostyle_farm``): a crowd shot planned once, baked once, rendered in chunks on
Slurm or Flamenco.  Operators: ``farm_ops``."""
from __future__ import annotations

import bpy
from bpy.props import EnumProperty, IntProperty, PointerProperty, StringProperty, BoolProperty

from . import farm_ops


class LOCOSTYLE_PG_farm(bpy.types.PropertyGroup):
    """The render farm settings of a scene."""
    backend: EnumProperty(
        name="Farm", description="The render farm manager the shot is submitted to",
        items=[('SLURM', "Slurm", "A Slurm cluster: sbatch job arrays from this machine (sbatch on PATH)"),
               ('FLAMENCO', "Flamenco", "A Flamenco Manager, through Flamenco's own add-on and the "
                                        "LocoStyle job type")])
    work_dir: StringProperty(
        name="Farm folder", subtype='DIR_PATH',
        description="Folder for the plan, the baked .blend, the frames and the logs; every node "
                    "must see it at the same path (a shared file system)")
    styles: StringProperty(
        name="Styles", default="neutral",
        description="The crowd's style or weighted mix, e.g. 'proud:2,elderly:1' (styles of the library)")
    count: IntProperty(name="Characters", default=20, min=1, soft_max=1000,
                       description="Number of characters in the crowd (characters)")
    seed: IntProperty(name="Seed", default=0, min=0,
                      description="Random seed of the crowd: the same seed bakes the same crowd (integer)")
    steps: IntProperty(name="Steps", default=10, min=1, soft_max=100,
                       description="Steps each character walks, standing to standing (steps)")
    layout: EnumProperty(name="Layout", description="How the characters are placed",
                         items=[('GRID', "Grid", "On a square grid"), ('LINE', "Line", "Side by side"),
                                ('RANDOM', "Random", "At random in an area")])
    frame_start: IntProperty(name="Start", default=1, min=0,
                             description="First frame to render (frame number)")
    frame_end: IntProperty(name="End", default=120, min=0,
                           description="Last frame to render, inclusive (frame number)")
    chunk_size: IntProperty(name="Chunk size", default=30, min=1, soft_max=500,
                            description="Frames rendered by one farm task (frames); every task loads "
                                        "the .blend once, so small chunks add start-up time")
    engine: EnumProperty(name="Engine", description="Render engine of the farm's frames",
                         items=[('CYCLES', "Cycles", "Path tracing (CPU)"),
                                ('EEVEE', "EEVEE", "Real-time engine (needs a GPU or EGL)"),
                                ('WORKBENCH', "Workbench", "Solid shading, fastest")])
    resolution_x: IntProperty(name="Width", default=1280, min=4, description="Frame width (pixels)")
    resolution_y: IntProperty(name="Height", default=720, min=4, description="Frame height (pixels)")
    samples: IntProperty(name="Samples", default=64, min=1,
                         description="Cycles samples per pixel (samples)")
    from_folder: BoolProperty(
        name="Add-on from this folder", default=False,
        description="Workers import LocoStyle from this add-on's folder (PYTHONPATH) instead of "
                    "their own installed add-on; only when that folder is shared with the nodes")
    partition: StringProperty(name="Partition", default="",
                              description="Slurm partition to submit to (empty: the cluster's default)")
    sbatch_options: StringProperty(
        name="sbatch options", default="",
        description="More sbatch options for every job, in shell syntax, e.g. '--time=2:00:00 --mem=8G' "
                    "(time in hours:minutes:seconds, memory in megabytes or with a G suffix)")
    cpus_per_task: IntProperty(name="Cores per task", default=1, min=1, soft_max=128,
                               description="CPU cores each render task asks Slurm for; Blender renders "
                                           "with as many threads (cores)")
    job_type_dir: StringProperty(
        name="Manager scripts", subtype='DIR_PATH',
        description="The Flamenco Manager's scripts/ folder (beside flamenco-manager) that "
                    "Write Job Type copies locostyle.js into")
    state: StringProperty(name="State", default="",
                          description="The farm's last known state: jobs done per stage and frames "
                                      "rendered (frames)")
    jobs: StringProperty(name="Jobs", default="", description="The Slurm job ids of the last submission")

    @property
    def flamenco_batch_args(self) -> str:
        """The bake's batch arguments as one shell line: the Flamenco job type's
        ``locostyle_batch_args`` setting evaluates this at submission."""
        return farm_ops.flamenco_batch_args(self.id_data)


class VIEW3D_PT_locostyle_farm(bpy.types.Panel):
    """Render farm: submit a crowd shot to Slurm or Flamenco and follow it."""
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "LocoStyle"
    bl_label = "Render farm"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        f = context.scene.locostyle_farm
        col = self.layout.column()
        col.prop(f, "backend", expand=True)
        col.prop(f, "styles")
        row = col.row(align=True)
        row.prop(f, "count")
        row.prop(f, "seed")
        col.prop(f, "steps")
        col.prop(f, "layout")
        row = col.row(align=True)
        row.prop(f, "frame_start")
        row.prop(f, "frame_end")
        col.prop(f, "chunk_size")
        col.prop(f, "engine")
        row = col.row(align=True)
        row.prop(f, "resolution_x")
        row.prop(f, "resolution_y")
        if f.engine == 'CYCLES':
            col.prop(f, "samples")
        if f.backend == 'SLURM':
            col.prop(f, "work_dir")
            col.prop(f, "partition")
            col.prop(f, "sbatch_options")
            col.prop(f, "cpus_per_task")
            col.prop(f, "from_folder")
            col.operator("locostyle.farm_submit", icon='EXPORT')
            row = col.row(align=True)
            row.operator("locostyle.farm_status", icon='FILE_REFRESH', text="Refresh")
            row.operator("locostyle.farm_resubmit", icon='RECOVER_LAST', text="Resubmit")
            row.operator("locostyle.farm_cancel", icon='CANCEL', text="Cancel")
            if f.state:
                box = col.box()
                for part in f.state.split(", "):
                    box.label(text=part)
        else:
            col.prop(f, "job_type_dir")
            col.operator("locostyle.farm_write_job_type", icon='FILE_SCRIPT')
            if farm_ops.flamenco_available():
                col.operator("locostyle.farm_submit", icon='EXPORT', text="Submit through Flamenco")
            else:
                box = col.box()
                box.label(text="Flamenco's add-on is not enabled:", icon='INFO')
                box.label(text="install it from the Manager's web page")
                box.label(text="to submit from here")


CLASSES = (LOCOSTYLE_PG_farm, *farm_ops.CLASSES, VIEW3D_PT_locostyle_farm)


def register() -> list:
    """Register the farm's settings, operators and panel; returns the classes registered."""
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.locostyle_farm = PointerProperty(type=LOCOSTYLE_PG_farm, name="LocoStyle render farm",
                                                     description="Render farm settings of LocoStyle")
    return list(CLASSES)


def unregister() -> None:
    """Remove what ``register`` added."""
    if hasattr(bpy.types.Scene, "locostyle_farm"):
        del bpy.types.Scene.locostyle_farm
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
