"""Scene settings of the add-on (``scene.locostyle``): library, training, generation,
crowd, bone map, bake and export.  Trained models are not stored here (they stay in
the library file, outside Blender's undo); objects are referred to by pointers."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

from . import bone_maps

LAYOUT_ITEMS = [
    ('LINE', "Line", "Side by side along X"),
    ('GRID', "Grid", "Rows and columns"),
    ('RANDOM', "Random area", "Random spots in an area"),
    ('CURVE', "Along curve", "Walking along the chosen curve object, each on its own lane"),
]
PRESET_ITEMS = [('AUTO', "Automatic", "Match bone names against every preset")] + [
    (key, label, f"{label} bone names") for key, label in bone_maps.PRESET_LABELS.items()]


def _style_items(self, context):
    settings = context.scene.locostyle if context and context.scene else None
    names = [s.name for s in settings.styles] if settings else []
    items = [(n, n, f"style '{n}'") for n in names] or [("neutral", "neutral", "the neutral style")]
    # Blender keeps a reference to the strings: store them on the function
    _style_items.cache = items
    return items


def _is_armature(self, obj):
    return obj.type == 'ARMATURE'


def _is_curve(self, obj):
    return obj.type == 'CURVE'


def _is_mesh(self, obj):
    return obj.type == 'MESH'


class LOCOSTYLE_PG_style(bpy.types.PropertyGroup):
    """One style of the open library, with its example clips."""
    name: StringProperty(name="Style")
    clips: StringProperty(name="Example clips", description="The clips this style was learnt from")
    n_clips: IntProperty(name="Clips")


class LOCOSTYLE_PG_mix(bpy.types.PropertyGroup):
    """One entry of a crowd's style mix."""
    style: StringProperty(name="Style", default="neutral")
    weight: FloatProperty(name="Weight", default=1.0, min=0.0, soft_max=10.0)


class LOCOSTYLE_PG_bone(bpy.types.PropertyGroup):
    """One row of a bone map: a canonical joint and the user's bone that plays it."""
    joint: StringProperty(name="Joint")
    bone: StringProperty(name="Bone", description="Bone of the target armature")


class LOCOSTYLE_PG_settings(bpy.types.PropertyGroup):
    """Everything the LocoStyle panels edit."""
    # library
    library_path: StringProperty(name="Library", subtype='FILE_PATH', description="The style library file")
    styles: CollectionProperty(type=LOCOSTYLE_PG_style)
    style_index: IntProperty(name="Style", default=0)
    library_info: StringProperty(name="Info")
    # training
    data_dir: StringProperty(name="Neutral data", subtype='DIR_PATH',
                             description="Folder of neutral BVH clips to train the library from")
    action: StringProperty(name="Action", default="walk")
    style_filter: StringProperty(name="Style filter", default="normal",
                                 description="Only clips whose name carries this style are used as neutral data")
    new_style: StringProperty(name="New style", default="proud")
    style_examples: StringProperty(name="Examples", subtype='FILE_PATH',
                                   description="A BVH file or a folder of example clips of the new style")
    quality: EnumProperty(name="Quality", items=[
        ('DEFAULT', "Best", "The paper's network sizes with the schedule that measured best "
                            "(minutes)"),
        ('PAPER', "Paper", "The paper's own schedule (hours; under-trained on small data)"),
        ('FAST', "Fast", "The paper's sizes with a shorter schedule"),
        ('TINY', "Preview", "Tiny networks that train in seconds (rough results)")],
        default='DEFAULT')
    epochs: IntProperty(name="Epochs", default=0, min=0, description="0 = the library's default")
    style_weight: FloatProperty(name="Style weight", default=0.0, min=0.0,
                                description="Weight of the style loss (0 = the library's default)")
    job_running: BoolProperty(name="Running", default=False)
    job_progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype='FACTOR')
    job_message: StringProperty(name="Status")
    # generation
    style: EnumProperty(name="Style", items=_style_items)
    count: IntProperty(name="Characters", default=1, min=1, soft_max=200)
    steps: IntProperty(name="Steps", default=10, min=1, soft_max=100)
    use_duration: BoolProperty(name="By duration", default=False)
    duration: FloatProperty(name="Duration", default=10.0, min=0.5, unit='TIME_ABSOLUTE')
    seed: IntProperty(name="Seed", default=0, min=0)
    layout: EnumProperty(name="Layout", items=LAYOUT_ITEMS, default='LINE')
    spacing: FloatProperty(name="Spacing", default=1.5, min=0.1, unit='LENGTH')
    area: FloatVectorProperty(name="Area", size=2, default=(10.0, 10.0), min=0.1, unit='LENGTH')
    curve: PointerProperty(name="Curve", type=bpy.types.Object, poll=_is_curve)
    lanes: IntProperty(name="Lanes", default=0, min=0, soft_max=20,
                       description="Along a curve: characters side by side (0: automatic)")
    body: BoolProperty(name="Body mesh", default=True)
    bake_after: BoolProperty(name="Bake", default=True, description="Bake to actions after generating")
    remove_drivers: BoolProperty(name="Remove empties", default=False,
                                 description="After baking, delete the empties and constraints")
    # crowd
    mix: CollectionProperty(type=LOCOSTYLE_PG_mix)
    mix_index: IntProperty(default=0)
    variation: FloatProperty(name="Height variation", default=0.05, min=0.0, max=0.5, subtype='FACTOR')
    time_offset: IntProperty(name="Time offset", default=0, min=0, description="Max random start delay (frames)")
    use_routes: BoolProperty(name="Selected curves as routes", default=False,
                             description="Every selected curve is a route: Count characters walk each, "
                                         "on its lanes (crossing streams, head-on corridors)")
    avoid: BoolProperty(name="Avoid each other", default=False,
                        description="Along curves: plan the characters together so that none walks "
                                    "through another (reciprocal avoidance)")
    radius: FloatProperty(name="Personal space", default=0.35, min=0.1, max=2.0, unit='LENGTH',
                          description="Radius each character keeps clear around itself")
    use_speed: BoolProperty(name="Speed range", default=False,
                            description="Draw each character's walking speed from a range")
    speed_min: FloatProperty(name="Min", default=0.9, min=0.1, max=5.0, unit='VELOCITY')
    speed_max: FloatProperty(name="Max", default=1.3, min=0.1, max=5.0, unit='VELOCITY')
    ground: PointerProperty(name="Ground", type=bpy.types.Object, poll=_is_mesh,
                            description="A mesh the characters walk on (along curves), feet on its surface")
    change_style: StringProperty(name="Then style", default="",
                                 description="Along curves: after 'Change after' metres, walk in this style")
    change_after: FloatProperty(name="Change after", default=10.0, min=0.0, unit='LENGTH')
    # apply to own armature
    target: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature)
    preset: EnumProperty(name="Bone map", items=PRESET_ITEMS, default='AUTO')
    bone_map: CollectionProperty(type=LOCOSTYLE_PG_bone)
    bone_map_index: IntProperty(default=0)
    # export
    export_path: StringProperty(name="Export to", subtype='FILE_PATH', default="//locostyle.bvh")


CLASSES = (LOCOSTYLE_PG_style, LOCOSTYLE_PG_mix, LOCOSTYLE_PG_bone, LOCOSTYLE_PG_settings)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.locostyle = PointerProperty(type=LOCOSTYLE_PG_settings)


def unregister() -> None:
    if hasattr(bpy.types.Scene, "locostyle"):
        del bpy.types.Scene.locostyle
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
