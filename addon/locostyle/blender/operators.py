"""Operators: import, library, training jobs, generation, crowds, bone maps, bake, export.

Every operator has a complete ``execute()`` (headless Blender never calls
``invoke()``); training adds a worker thread and a modal timer when a UI exists.
"""

import os
from pathlib import Path
from types import SimpleNamespace

import bpy
import numpy as np
from bpy.props import BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty, StringProperty
from bpy_extras.io_utils import ExportHelper, ImportHelper

from . import bake as bake_mod
from . import bone_maps, crowd, importer, jobs, rig
from . import armature as arm


def _settings(context):
    return context.scene.locostyle


def _library_or_report(op, context):
    path = _settings(context).library_path
    if not path:
        op.report({'ERROR'}, "No library: open or train one in the LocoStyle > Library panel")
        return None
    try:
        return crowd.load_library(path)
    except (OSError, ValueError) as exc:
        op.report({'ERROR'}, f"Cannot open library {path}: {exc}")
        return None


def refresh_styles(settings, lib) -> None:
    """Copy the library's styles and summary into the panel's list."""
    info = lib.info()
    details = info.get("style_details", {})
    active = settings.styles[settings.style_index].name if 0 <= settings.style_index < len(settings.styles) else None
    settings.styles.clear()
    for name in lib.styles:
        item = settings.styles.add()
        item.name = name
        examples = [os.path.basename(str(e)) for e in details.get(name, {}).get("examples", [])]
        item.clips = ", ".join(examples)
        item.n_clips = len(examples)
    names = list(lib.styles)
    settings.style_index = names.index(active) if active in names else 0
    prims = info.get("primitives", {})
    settings.library_info = (f"{len(info.get('joints', []))} joints, actions {', '.join(info.get('actions', []))}, "
                             f"{len(prims)} primitives, {sum(p.get('instances', 0) for p in prims.values())} clips, "
                             f"{info.get('training_files', 0)} training files")


# ---------------------------------------------------------------- import

UNIT_ITEMS = [('AUTO', "Automatic", "Centimetres to metres when the skeleton is taller than 3 file units"),
              ('CM', "Centimetres", "File units are centimetres: scale by 0.01"),
              ('M', "Metres", "Keep the file units")]


def unit_scale(motion, units: str) -> float:
    """Blender units per file unit for the import option."""
    if units == 'CM':
        return 0.01
    if units == 'M':
        return 1.0
    heads = arm.rest_heads([int(p) for p in motion.parents], np.asarray(motion.offsets))
    first = np.asarray(motion.positions()[0]) if motion.n_frames else heads
    height = max(float(np.ptp(first[:, 1])), float(np.ptp(heads[:, 1])))
    return 0.01 if height > 3.0 else 1.0


class LOCOSTYLE_OT_import_bvh(bpy.types.Operator, ImportHelper):
    """Import BVH motion capture with LocoStyle's C reader (fast, strict)"""
    bl_idname = "locostyle.import_bvh"
    bl_label = "Import LocoStyle BVH"
    bl_options = {'REGISTER', 'UNDO', 'PRESET'}

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={'HIDDEN'}, description="File name filter of the browser")
    files: CollectionProperty(type=bpy.types.OperatorFileListElement, options={'HIDDEN', 'SKIP_SAVE'},
                              name="Files", description="The BVH files chosen in the file browser")
    directory: StringProperty(subtype='DIR_PATH', options={'HIDDEN', 'SKIP_SAVE'}, name="Folder",
                              description="Folder of the chosen files")
    import_as: EnumProperty(name="Import as", items=[('ARMATURE', "Armature", "An animated armature"),
                                                     ('EMPTIES', "Empties", "One empty per joint (positions)")],
                            default='ARMATURE', description="What the motion is put on")
    units: EnumProperty(name="Units", items=UNIT_ITEMS, default='AUTO',
                        description="The file's length unit (Blender works in metres)")
    y_up: BoolProperty(name="Y up to Z up", default=True,
                       description="Turn the file's Y-up axes into Blender's Z up")
    rotation_mode: EnumProperty(name="Rotation", items=[('XYZ', "Euler XYZ", "Three curves per bone"),
                                                        ('QUATERNION', "Quaternion", "Four curves per bone")],
                                default='XYZ', description="How bone rotations are keyed")
    # (not named "keys": that would hide bpy_struct.keys() on the operator)
    key_layout: EnumProperty(name="Keys",
                             items=[('KEYFRAMES', "Keyframes", "One linear keyframe per frame (editable)"),
                                    ('SAMPLES', "Samples", "Sampled points: the same values, 4.5 times less "
                                     "memory, faster; Graph Editor > Key > Un-Bake makes keyframes")],
                             default='KEYFRAMES', description="How the animation is stored")
    whole_folder: BoolProperty(name="Whole folder", default=False, description="Import every .bvh of the folder")
    spacing: FloatProperty(name="Spacing", default=0.0, min=0.0, unit='LENGTH',
                           description="Spread folder imports along X, this far apart (metres)")
    frame_start: IntProperty(name="Start frame", default=1, description="Frame of the file's first frame")

    def _paths(self) -> list[str]:
        if self.whole_folder:
            folder = self.directory or os.path.dirname(self.filepath)
            return importer.bvh_files(folder)
        names = [f.name for f in self.files if f.name]
        if names and self.directory:
            return [os.path.join(self.directory, n) for n in names]
        return [self.filepath]

    def execute(self, context):
        paths = self._paths()
        if not paths or not all(os.path.isfile(p) for p in paths):
            self.report({'ERROR'}, f"No BVH file to import at {self.filepath or self.directory}")
            return {'CANCELLED'}
        from .. import BVHError

        coll = None
        if len(paths) > 1:
            coll = bpy.data.collections.new(os.path.basename(os.path.dirname(paths[0])) or "BVH")
            context.scene.collection.children.link(coll)
        imported, longest, frame_time = [], 0, None
        for k, path in enumerate(paths):
            try:
                motion = importer.read_motion(path)
            except BVHError as exc:
                self.report({'ERROR'}, str(exc))
                return {'CANCELLED'}
            options = dict(name=Path(path).stem, scale=unit_scale(motion, self.units), y_up=self.y_up,
                           frame_start=self.frame_start, collection=coll, set_scene=False)
            if self.import_as == 'EMPTIES':
                obj = importer.import_empties(motion, **options)
            else:
                obj = importer.import_armature(motion, rotation_mode=self.rotation_mode,
                                               samples=self.key_layout == 'SAMPLES', **options)
            obj.location.x += k * self.spacing
            imported.append(obj)
            longest, frame_time = max(longest, motion.n_frames), frame_time or motion.frame_time
        importer.set_scene_timing(context.scene, frame_time, longest, self.frame_start)
        for obj in context.view_layer.objects:
            obj.select_set(False)
        for obj in imported:
            obj.select_set(True)
        context.view_layer.objects.active = imported[-1]
        self.report({'INFO'}, f"Imported {len(imported)} BVH file(s)")
        return {'FINISHED'}


def menu_import(self, context):
    self.layout.operator(LOCOSTYLE_OT_import_bvh.bl_idname, text="LocoStyle BVH (.bvh)")


# ---------------------------------------------------------------- library

class LOCOSTYLE_OT_library_open(bpy.types.Operator, ImportHelper):
    """Open a LocoStyle style library (.lsl): it is read in the background and its styles fill the list"""
    bl_idname = "locostyle.library_open"
    bl_label = "Open Library"
    filename_ext = ".lsl"
    filter_glob: StringProperty(default="*", options={'HIDDEN'}, description="File name filter of the browser")

    def execute(self, context):
        from . import library_load

        settings = _settings(context)
        if not os.path.isfile(bpy.path.abspath(self.filepath)):
            self.report({'ERROR'}, f"No library file at {self.filepath}")
            return {'CANCELLED'}
        if settings.library_path == self.filepath:
            state = library_load.start(settings, self.filepath)
        else:
            settings.library_path = self.filepath   # its update callback opens it
            state = 'RUNNING' if settings.library_loading else ('FINISHED' if len(settings.styles) else 'FAILED')
        if state == 'FAILED':
            self.report({'ERROR'}, settings.library_message)
            return {'CANCELLED'}
        self.report({'INFO'}, settings.library_message or f"Opening {self.filepath}")
        return {'FINISHED'}


class LOCOSTYLE_OT_library_new(bpy.types.Operator, ExportHelper):
    """Choose where a new library will be written (then press Train)"""
    bl_idname = "locostyle.library_new"
    bl_label = "New Library"
    filename_ext = ".lsl"

    def execute(self, context):
        s = _settings(context)
        s.library_path = self.filepath
        s.styles.clear()
        s.library_info = "new library: train it from neutral data (Train)"
        return {'FINISHED'}


# ---------------------------------------------------------------- training

def _train_settings(settings):
    from .. import training

    ts = {'DEFAULT': training.TrainSettings, 'PAPER': training.TrainSettings.paper,
          'FAST': training.TrainSettings.fast,
          'TINY': training.TrainSettings.tiny}[settings.quality]()
    if settings.epochs > 0:
        ts.epochs_ae = ts.epochs_vae = settings.epochs
        ts.epochs_style = settings.epochs
    if settings.style_weight > 0:
        ts.alpha = settings.style_weight
    ts.threads = 1
    return ts


def _example_files(path: str) -> list[str]:
    path = bpy.path.abspath(path)
    return importer.bvh_files(path) if os.path.isdir(path) else [path]


def _status(context, text) -> None:
    """Show ``text`` in the status bar (None restores it), where a window shows one."""
    workspace = getattr(context, "workspace", None)
    if workspace is not None and getattr(context, "window", None) is not None:
        workspace.status_text_set(text)


class _JobOperator:
    """Shared machinery: run ``work(progress)`` synchronously (headless) or in a worker
    thread polled by a modal timer (UI), Esc cancels."""
    job_kind = "job"
    _timer = None
    _job = None

    def make_work(self, context):
        raise NotImplementedError

    def finish(self, context, result):
        raise NotImplementedError

    def execute(self, context):
        if jobs.active(self.job_kind):
            self.report({'WARNING'}, "A LocoStyle job is already running (Esc cancels it)")
            return {'CANCELLED'}
        try:
            work = self.make_work(context)
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        settings = _settings(context)
        job = jobs.Job(self.job_kind, work)
        # no window in the context (headless, or a script run from a handler): a modal
        # handler cannot be added (Blender 3.4 crashes trying), so do the work inline
        if bpy.app.background or context.window is None:
            job.run_sync()
            return self._complete(context, job)
        self._job = job
        jobs.register_job(job)
        settings.job_running, settings.job_progress, settings.job_message = True, 0.0, "starting"
        job.start()
        self._timer = context.window_manager.event_timer_add(0.25, window=context.window)
        context.window_manager.modal_handler_add(self)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        job, settings = self._job, _settings(context)
        if event.type == 'ESC' and event.value == 'PRESS':
            job.cancel()
            settings.job_message = "cancelling..."
            return {'RUNNING_MODAL'}
        if event.type == 'TIMER':
            stage, fraction, message = job.snapshot()
            settings.job_progress = fraction
            if not job.cancelled:
                # the core's message starts with the stage; "stage x% detail | total y% ... ETA"
                settings.job_message = " ".join((message or stage).split())
                _status(context, f"LocoStyle {job.name}: {100 * fraction:.0f}%  "
                                 f"{settings.job_message.split(' | ')[0]}  (Esc cancels)")
            for area in context.screen.areas if context.screen else []:
                if area.type == 'VIEW_3D':
                    area.tag_redraw()
            if job.done:
                context.window_manager.event_timer_remove(self._timer)
                settings.job_running = False
                return self._complete(context, job)
        return {'PASS_THROUGH'}

    def cancel(self, context):
        """Blender drops the modal handler (a file is opened, the window closes): stop the job."""
        if self._job is not None:
            self._job.cancel()
        if self._timer is not None:
            context.window_manager.event_timer_remove(self._timer)
            self._timer = None
        _status(context, None)

    def _complete(self, context, job):
        from .. import Cancelled

        settings = _settings(context)
        settings.job_running = False
        _status(context, None)
        if isinstance(job.error, Cancelled) or (job.error is None and job.cancelled and job.result is None):
            settings.job_message = "cancelled (the library on disk is unchanged)"
            self.report({'WARNING'}, settings.job_message)
            return {'CANCELLED'}
        if job.error is not None:
            settings.job_message = job.error_text
            self.report({'ERROR'}, job.error_text)
            return {'CANCELLED'}
        settings.job_progress = 1.0
        self.finish(context, job.result)
        return {'FINISHED'}


class LOCOSTYLE_OT_train(_JobOperator, bpy.types.Operator):
    """Train a library from the neutral data folder (in the background; Esc cancels)"""
    bl_idname = "locostyle.train"
    bl_label = "Train Library"
    job_kind = "train"

    def make_work(self, context):
        from .. import training

        s = _settings(context)
        folder = bpy.path.abspath(s.data_dir)
        out = bpy.path.abspath(s.library_path)
        if not folder or not os.path.isdir(folder):
            raise ValueError(f"Neutral data folder not found: '{s.data_dir}'")
        if not s.library_path:
            raise ValueError("Choose where to write the library (New library)")
        files, action, style_filter = importer.bvh_files(folder), s.action, s.style_filter or None
        ts = _train_settings(s)
        return lambda progress: training.train_library(files, out, action=action, style_filter=style_filter,
                                                       settings=ts, progress=progress)

    def finish(self, context, lib):
        s = _settings(context)
        s.job_message = "library trained"
        refresh_styles(s, crowd.load_library(s.library_path))
        self.report({'INFO'}, f"Trained library {s.library_path}")


class LOCOSTYLE_OT_add_style(_JobOperator, bpy.types.Operator):
    """Learn a new style from example clips (in the background; Esc cancels)"""
    bl_idname = "locostyle.add_style"
    bl_label = "Add Style"
    job_kind = "train"

    def make_work(self, context):
        from .. import training

        s = _settings(context)
        path = bpy.path.abspath(s.library_path)
        if not os.path.isfile(path):
            raise ValueError("Open or train a library first")
        examples = _example_files(s.style_examples)
        if not examples or not all(os.path.isfile(e) for e in examples):
            raise ValueError(f"No example BVH at '{s.style_examples}'")
        name = s.new_style.strip()
        if not name:
            raise ValueError("Give the new style a name")
        alpha = s.style_weight if s.style_weight > 0 else None
        epochs = s.epochs if s.epochs > 0 else None
        ts = _train_settings(s)
        return lambda progress: training.add_style(path, name, examples, alpha=alpha, epochs=epochs,
                                                   settings=ts, progress=progress)

    def finish(self, context, lib):
        s = _settings(context)
        s.job_message = f"style '{s.new_style}' added"
        refresh_styles(s, crowd.load_library(s.library_path))


# ---------------------------------------------------------------- generation

def _layout_curve(s) -> str | None:
    """The curve for the CURVE layout: the panel's choice, else the active curve object."""
    if s.curve is not None:
        return s.curve.name
    active = bpy.context.active_object
    return active.name if active is not None and active.type == 'CURVE' else None


def _routes(s) -> list[str]:
    """The selected routes, when the panel asks for them: every selected curve, and every
    selected empty with an empty parented to it (start -> goal; a goal's own child empty
    is a further waypoint: Start>Gate>Goal)."""
    if not getattr(s, "use_routes", False):
        return []
    selected = [o for o in bpy.context.view_layer.objects if o.select_get()]
    routes = [o.name for o in selected if o.type == 'CURVE']
    for o in selected:
        if o.type != 'EMPTY' or (o.parent is not None and o.parent.type == 'EMPTY'):
            continue
        chain, node = [o], o
        while True:
            kids = sorted((c for c in node.children if c.type == 'EMPTY'), key=lambda c: c.name)
            if not kids:
                break
            node = kids[0]
            chain.append(node)
        if len(chain) > 1:
            routes.append(">".join(c.name for c in chain))
    return sorted(routes)


def crowd_settings_from(s, styles, count, crowd_options: bool = False) -> crowd.CrowdSettings:
    """CrowdSettings from the panel's properties (with `crowd_options`, the Crowd panel's
    routes, avoidance, speed range and style change too)."""
    extra = {}
    if not crowd_options:   # height variation and start delays are crowd options
        extra = dict(variation=0.0, time_offset=0)
    if crowd_options:
        if s.use_speed and s.speed_min > s.speed_max:
            raise ValueError(f"speed range: min {s.speed_min:.2f} is above max {s.speed_max:.2f} m/s")
        routes = _routes(s)
        if s.use_routes and not routes:
            raise ValueError("'Selected routes' is on but no curve, and no empty with a goal "
                             "empty parented to it, is selected")
        extra = dict(avoid=s.avoid, radius=s.radius, routes=routes, variation=s.variation,
                     time_offset=s.time_offset,
                     speed=(s.speed_min, s.speed_max) if s.use_speed else None,
                     style_changes=[(s.change_after, s.change_style)] if s.change_style else [])
    return crowd.CrowdSettings(
        styles=styles, count=count, steps=s.steps, duration=s.duration if s.use_duration else 0.0,
        seed=s.seed, layout=s.layout, spacing=s.spacing, area=tuple(s.area),
        curve=_layout_curve(s), lanes=s.lanes, body=s.body, bake=s.bake_after,
        remove_drivers=s.remove_drivers, key_tolerance=s.key_tolerance_m(),
        frame_start=bpy.context.scene.frame_start, **extra)


class LOCOSTYLE_OT_generate(bpy.types.Operator):
    """Generate characters walking in the chosen style"""
    bl_idname = "locostyle.generate"
    bl_label = "Generate"
    bl_options = {'REGISTER', 'UNDO'}

    crowd_mix: BoolProperty(name="Crowd", default=False, options={'SKIP_SAVE'},
                            description="Generate a crowd (the Crowd options and style mix) even when the "
                                        "panel's Crowd is off")

    def execute(self, context):
        s = _settings(context)
        lib = _library_or_report(self, context)
        if lib is None:
            return {'CANCELLED'}
        use_crowd = self.crowd_mix or s.use_crowd
        if use_crowd and len(s.mix):
            styles = [(m.style, m.weight) for m in s.mix]
        else:
            styles = [(s.style, 1.0)]
        try:
            for name, _ in styles:
                lib.check_style(name)
            settings = crowd_settings_from(s, styles, s.count, crowd_options=use_crowd)
            if use_crowd and settings.style_changes:
                lib.check_style(settings.style_changes[0][1])
            ground = crowd.ground_function(s.ground) if (use_crowd and s.ground) else None
            chars = crowd.build_crowd(lib.skeleton,
                                      crowd.library_source(lib, s.action or "walk", ground=ground),
                                      settings)
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, f"Generated {len(chars)} character(s): selected; helpers hidden "
                              f"(Show Helpers shows them)")
        return {'FINISHED'}


class LOCOSTYLE_OT_mix_add(bpy.types.Operator):
    """Add a row to the crowd mix (the active style of the library list, weight 1)"""
    bl_idname = "locostyle.mix_add"
    bl_label = "Add to Mix"

    def execute(self, context):
        s = _settings(context)
        item = s.mix.add()
        item.style = s.style or "neutral"
        s.mix_index = len(s.mix) - 1
        return {'FINISHED'}


class LOCOSTYLE_OT_mix_remove(bpy.types.Operator):
    """Remove the selected row from the crowd mix"""
    bl_idname = "locostyle.mix_remove"
    bl_label = "Remove from Mix"

    def execute(self, context):
        s = _settings(context)
        if 0 <= s.mix_index < len(s.mix):
            s.mix.remove(s.mix_index)
            s.mix_index = max(0, s.mix_index - 1)
        return {'FINISHED'}


# ---------------------------------------------------------------- characters: find, bake

def characters_in(objects) -> list[rig.Character]:
    """Characters (generated by LocoStyle) among ``objects``: roots, rigs or bodies."""
    roots = []
    for obj in objects:
        root = obj
        while root is not None and "locostyle_root" not in root:
            root = root.parent
        if root is not None and root not in roots:
            roots.append(root)
    out = []
    for root in roots:
        rigs = [c for c in root.children if c.type == 'ARMATURE']
        targets = [c.name for c in root.children if c.get("locostyle_target") == root.name]
        if rigs:
            out.append(rig.Character(root.name, rigs[0].name, targets))
    return out


class LOCOSTYLE_OT_bake(bpy.types.Operator):
    """Bake the selected LocoStyle characters (all when none is selected) to actions, with the Bake settings of the Generate panel"""
    bl_idname = "locostyle.bake"
    bl_label = "Bake Characters"
    bl_options = {'REGISTER', 'UNDO'}

    remove_drivers: BoolProperty(name="Remove helpers", default=False,
                                 description="After baking, delete the joint empties, pole targets and "
                                             "constraints: the action alone plays the motion")
    key_tolerance: FloatProperty(name="Key tolerance", default=0.0, min=0.0, unit='LENGTH', precision=4,
                                 description="Key reduction: how far any joint may stray from the per-frame "
                                             "bake (metres; 0: a key on every frame)")

    def execute(self, context):
        chars = characters_in(context.selected_objects) or characters_in(context.scene.objects)
        extra = [o for o in context.selected_objects if o.type == 'ARMATURE' and
                 any(c.name.startswith("LS ") for pb in o.pose.bones for c in pb.constraints)
                 and o.name not in {c.armature for c in chars}]
        if not chars and not extra:
            self.report({'ERROR'}, "No LocoStyle character to bake")
            return {'CANCELLED'}
        scene = context.scene
        crowd.bake_characters(chars, scene.frame_start, scene.frame_end, self.remove_drivers,
                              key_tolerance=self.key_tolerance)
        if extra:
            bake_mod.bake_armatures(extra, scene.frame_start, scene.frame_end, self.remove_drivers,
                                    key_tolerance=self.key_tolerance)
        baked = [bpy.data.objects[c.armature] for c in chars] + extra
        crowd.select_only(baked, context.view_layer)
        self.report({'INFO'}, f"Baked {len(chars) + len(extra)} armature(s)")
        return {'FINISHED'}


# ---------------------------------------------------------------- bone maps / own armature

class LOCOSTYLE_OT_bone_map_fill(bpy.types.Operator):
    """Fill the bone map of the target armature from the chosen preset (or by name)"""
    bl_idname = "locostyle.bone_map_fill"
    bl_label = "Match Bones"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        s = _settings(context)
        if s.target is None:
            self.report({'ERROR'}, "Pick the armature to drive")
            return {'CANCELLED'}
        mapping = bone_maps.preset_map(s.preset, [b.name for b in s.target.data.bones])
        s.bone_map.clear()
        for joint in bone_maps.CANONICAL_JOINTS:
            row = s.bone_map.add()
            row.joint = joint
            row.bone = mapping.get(joint, "")
        self.report({'INFO'}, f"Matched {len(mapping)} of {len(bone_maps.CANONICAL_JOINTS)} joints")
        return {'FINISHED'}


def apply_to_armature(target, bone_map: dict, positions, joint_names, frame_start: int = 1,
                      bake: bool = True, remove_drivers: bool = True, key_tolerance: float = 0.0) -> rig.Character:
    """Drive ``target`` with canonical positions through the bone map, then bake."""
    character = rig.drive_armature(target, bone_map, positions, joint_names, frame_start)
    if bake:
        scene = bpy.context.scene
        end = frame_start + len(positions) - 1
        scene.frame_end = max(scene.frame_end, end)
        bake_mod.bake_armatures([target], frame_start, end, remove_constraints=remove_drivers,
                                key_tolerance=key_tolerance)
        if remove_drivers:
            rig.remove_drivers(character)
            root = bpy.data.objects.get(character.root)
            if root is not None:
                bpy.data.objects.remove(root, do_unlink=True)
    tidy_own_armature(character, target)
    return character


def tidy_own_armature(character: rig.Character, target) -> None:
    """The helpers left by driving ``target`` (its root, joint and pole empties) move to
    the hidden, unselectable helpers collection of the armature's own collection, as
    Generate's do (*Show Helpers* shows them); ``target`` is the selection and active."""
    left = [n for n in [character.root, *character.targets] if n in bpy.data.objects]
    if left:
        home = target.users_collection[0] if target.users_collection else bpy.context.scene.collection
        crowd.tidy_up([character], home)
    else:
        crowd.select_only([target], bpy.context.view_layer)


class LOCOSTYLE_OT_apply_to_armature(bpy.types.Operator):
    """Generate a motion in the chosen style and put it on your own armature"""
    bl_idname = "locostyle.apply_to_armature"
    bl_label = "Apply to Armature"
    bl_options = {'REGISTER', 'UNDO'}

    def execute(self, context):
        s = _settings(context)
        if s.target is None:
            self.report({'ERROR'}, "Pick the armature to drive")
            return {'CANCELLED'}
        if not len(s.bone_map):
            bpy.ops.locostyle.bone_map_fill()
        mapping = {row.joint: row.bone for row in s.bone_map if row.bone}
        lib = _library_or_report(self, context)
        if lib is None:
            return {'CANCELLED'}
        try:
            positions, frame_time = crowd.library_source(lib, s.action or "walk")(s.style, s.seed, s.steps)
        except ValueError as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        importer.set_scene_timing(context.scene, frame_time, len(positions), context.scene.frame_start)
        apply_to_armature(s.target, mapping, crowd.face_forward(positions), lib.skeleton.joint_names,
                          context.scene.frame_start, bake=True, remove_drivers=s.remove_drivers,
                          key_tolerance=s.key_tolerance_m())
        self.report({'INFO'}, f"Applied '{s.style}' to {s.target.name}")
        return {'FINISHED'}


# ---------------------------------------------------------------- export

def character_positions(obj, frame_start: int, frame_end: int, bone_map: dict | None = None) -> np.ndarray:
    """(F, 21, 3) canonical joint positions in metres, Y up, in the character's own space
    (the armature's parent), sampled from the evaluated armature."""
    names = list(bone_maps.CANONICAL_JOINTS)
    bone_map = bone_map or {n: n for n in names}
    index = {b.name: i for i, b in enumerate(obj.pose.bones)}
    missing = [n for n in names if bone_map.get(n) not in index]
    if missing:
        raise ValueError(f"armature '{obj.name}' has no bones for joints {missing}")
    pose = bake_mod.sample_pose_matrices([obj], frame_start, frame_end)[0]
    heads = pose[:, [index[bone_map[n]] for n in names]][:, :, :3, 3]
    local = np.array(obj.matrix_parent_inverse) @ np.array(obj.matrix_basis)
    heads = heads @ local[:3, :3].T + local[:3, 3]
    return arm.to_y_up(heads).astype(np.float32)


def export_bvh(obj, path: str, frame_start: int, frame_end: int, skeleton=None, frame_time: float | None = None,
               bone_map: dict | None = None) -> str:
    """Write the character's motion as BVH through the core (rotations fitted in C)."""
    from .. import bvh, export

    positions = character_positions(obj, frame_start, frame_end, bone_map)
    if skeleton is None:
        from .. import pose, skeleton as sk

        skeleton = SimpleNamespace(joint_names=list(sk.CANONICAL_JOINTS), parents=np.asarray(sk.CANONICAL_PARENTS),
                                   offsets=pose.rest_offsets(positions).astype(np.float32))
    scene = bpy.context.scene
    frame_time = frame_time or scene.render.fps_base / scene.render.fps
    motion = export.positions_to_motion(positions, skeleton, frame_time)
    bvh.write(path, motion)
    return path


class LOCOSTYLE_OT_export_bvh(bpy.types.Operator, ExportHelper):
    """Export the active character's motion as BVH (rotations fitted by LocoStyle)"""
    bl_idname = "locostyle.export_bvh"
    bl_label = "Export BVH"
    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={'HIDDEN'}, description="File name filter of the browser")

    def execute(self, context):
        obj = context.active_object
        chars = characters_in([obj]) if obj else []
        rig_obj = bpy.data.objects[chars[0].armature] if chars else obj
        if rig_obj is None or rig_obj.type != 'ARMATURE':
            self.report({'ERROR'}, "Select a LocoStyle character (or an armature with canonical bone names)")
            return {'CANCELLED'}
        s = _settings(context)
        skeleton = None
        if s.library_path and os.path.isfile(bpy.path.abspath(s.library_path)):
            skeleton = crowd.load_library(s.library_path).skeleton
        try:
            export_bvh(rig_obj, self.filepath, context.scene.frame_start, context.scene.frame_end, skeleton)
        except (ValueError, ImportError) as exc:
            self.report({'ERROR'}, str(exc))
            return {'CANCELLED'}
        self.report({'INFO'}, f"Wrote {self.filepath}")
        return {'FINISHED'}


class LOCOSTYLE_OT_export_fbx(bpy.types.Operator, ExportHelper):
    """Export the selected characters (armatures and bodies, baked animation) as FBX"""
    bl_idname = "locostyle.export_fbx"
    bl_label = "Export FBX"
    filename_ext = ".fbx"
    filter_glob: StringProperty(default="*.fbx", options={'HIDDEN'}, description="File name filter of the browser")

    def execute(self, context):
        chars = characters_in(context.selected_objects)
        for c in chars:
            for name in (c.armature, f"{c.armature}_body"):
                if name in bpy.data.objects:
                    bpy.data.objects[name].select_set(True)
        try:
            return bpy.ops.export_scene.fbx(filepath=self.filepath, use_selection=True,
                                            object_types={'ARMATURE', 'MESH', 'EMPTY'}, add_leaf_bones=False,
                                            bake_anim=True, bake_anim_use_nla_strips=False,
                                            bake_anim_use_all_actions=False)
        except (AttributeError, RuntimeError) as exc:
            self.report({'ERROR'}, f"Blender's FBX exporter failed or is not enabled (io_scene_fbx): {exc}")
            return {'CANCELLED'}


class LOCOSTYLE_OT_helpers_toggle(bpy.types.Operator):
    """Show or hide the characters' helpers (root, joint and pole empties) in the viewport, Dope Sheet and Graph Editor"""
    bl_idname = "locostyle.helpers_toggle"
    bl_label = "Show/Hide Helpers"
    bl_options = {'REGISTER', 'UNDO'}

    show: EnumProperty(name="Show", items=[('TOGGLE', "Toggle", "Show them when hidden, hide them when shown"),
                                           ('SHOW', "Show", "Show and make them selectable"),
                                           ('HIDE', "Hide", "Hide and make them unselectable")],
                       default='TOGGLE', description="What to do with the helpers")

    def execute(self, context):
        visible = {'SHOW': True, 'HIDE': False}.get(self.show, not crowd.helpers_visible(context.view_layer))
        n = crowd.set_helpers_visible(visible, context.view_layer)
        if not n:
            self.report({'WARNING'}, "No LocoStyle helpers in this file")
            return {'CANCELLED'}
        self.report({'INFO'}, f"Helpers {'shown' if visible else 'hidden'}")
        return {'FINISHED'}


CLASSES = (
    LOCOSTYLE_OT_import_bvh, LOCOSTYLE_OT_library_open, LOCOSTYLE_OT_library_new, LOCOSTYLE_OT_train,
    LOCOSTYLE_OT_add_style, LOCOSTYLE_OT_generate, LOCOSTYLE_OT_mix_add, LOCOSTYLE_OT_mix_remove,
    LOCOSTYLE_OT_bake, LOCOSTYLE_OT_bone_map_fill, LOCOSTYLE_OT_apply_to_armature,
    LOCOSTYLE_OT_export_bvh, LOCOSTYLE_OT_export_fbx, LOCOSTYLE_OT_helpers_toggle,
)
