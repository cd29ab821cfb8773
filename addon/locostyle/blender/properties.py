"""Scene settings of the add-on (``scene.locostyle``): library, training, generation,
crowd, bake, bone map and export.  Trained models are not stored here (they stay in
the library file, outside Blender's undo); objects are referred to by pointers.

Every property says what it does and its unit in its description (the tooltip); the
panels keep their labels short.  A few properties are views of another one (``style``
is the active row of the style list, ``height_variation`` and ``time_offset_s`` show
``variation`` and ``time_offset`` in % and seconds, ``use_epochs`` and
``use_style_weight`` say whether the library's default is overridden), so each
setting has one value."""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, FloatVectorProperty,
                       IntProperty, PointerProperty, StringProperty)

from . import bone_maps

LAYOUT_ITEMS = [
    ('LINE', "Line", "Side by side along X, Spacing metres apart, all walking the same way"),
    ('GRID', "Grid", "Rows and columns Spacing metres apart, centred on the origin"),
    ('RANDOM', "Random area", "Random spots in an Area (width x depth, metres), at least Spacing apart where "
                              "there is room, random headings"),
    ('CURVE', "Along curve", "Walking along the chosen curve object, each on its own lane (Spacing metres "
                             "apart); the curve's length decides how long they walk"),
]
PRESET_ITEMS = [('AUTO', "Automatic", "Match the bone names against every preset and keep the best")] + [
    (key, label, f"Bone names of {label} rigs") for key, label in bone_maps.PRESET_LABELS.items()]
QUALITY_ITEMS = [
    ('DEFAULT', "Best", "The paper's network sizes with the schedule that measured best (minutes for a "
                        "library, seconds for a style)"),
    ('PAPER', "Paper", "The paper's own schedule (hours; under-trained on small data)"),
    ('FAST', "Fast", "The paper's network sizes with a shorter schedule (rougher)"),
    ('TINY', "Preview", "Tiny networks that train in seconds (rough results, for trying things out)"),
]
ACTION_ITEMS = [
    ('walk', "Walk", "Walking clips (file names with '_walk_')"),
    ('run', "Run", "Running clips (file names with '_run_')"),
]


def _style_items(self, context):
    """The open library's styles, numbered by their row in the style list."""
    names = [s.name for s in self.styles] if self is not None else []
    items = [(n, n, f"Style '{n}' of the open library", i) for i, n in enumerate(names)]
    items = items or [("neutral", "neutral", "The neutral style (no library open yet)", 0)]
    # Blender keeps a reference to the strings: store them on the function
    _style_items.cache = items
    return items


def _get_style(self) -> int:
    return self.style_index if 0 <= self.style_index < len(self.styles) else 0


def _set_style(self, value: int) -> None:
    self.style_index = value


def _library_path_changed(self, context) -> None:
    """Typing or pasting a path (Enter) opens the library (in a worker with a window)."""
    from . import library_load

    library_load.start(self, self.library_path)


def _get_variation_percent(self) -> float:
    return 100.0 * self.variation


def _set_variation_percent(self, value: float) -> None:
    self.variation = value / 100.0


def _fps(self) -> float:
    render = getattr(self.id_data, "render", None)
    return render.fps / render.fps_base if render is not None else 24.0


def _get_offset_s(self) -> float:
    return self.time_offset / _fps(self)


def _set_offset_s(self, value: float) -> None:
    self.time_offset = max(0, int(round(value * _fps(self))))


def _get_use_epochs(self) -> bool:
    return self.epochs > 0


def _set_use_epochs(self, value: bool) -> None:
    if not value:
        self.epochs = 0
    elif self.epochs == 0:
        self.epochs = 100


def _get_use_style_weight(self) -> bool:
    return self.style_weight > 0


def _set_use_style_weight(self, value: bool) -> None:
    if not value:
        self.style_weight = 0.0
    elif self.style_weight == 0:
        self.style_weight = 1.0


def _is_armature(self, obj):
    return obj.type == 'ARMATURE'


def _is_curve(self, obj):
    return obj.type == 'CURVE'


def _is_mesh(self, obj):
    return obj.type == 'MESH'


class LOCOSTYLE_PG_style(bpy.types.PropertyGroup):
    """One style of the open library, with its example clips."""
    name: StringProperty(name="Style", description="Name of the style in the library")
    clips: StringProperty(name="Example clips",
                          description="The example clips this style was learnt from (file names)")
    n_clips: IntProperty(name="Clips", description="How many example clips the style was learnt from")


class LOCOSTYLE_PG_mix(bpy.types.PropertyGroup):
    """One entry of a crowd's style mix."""
    style: StringProperty(name="Style", default="neutral",
                          description="A style of the open library (pick it from the library's styles)")
    weight: FloatProperty(name="Weight", default=1.0, min=0.0, soft_max=10.0,
                          description="This style's share of the crowd, relative to the other rows "
                                      "(2 and 1: two thirds and one third of the characters)")


class LOCOSTYLE_PG_bone(bpy.types.PropertyGroup):
    """One row of a bone map: a canonical joint and the user's bone that plays it."""
    joint: StringProperty(name="Joint", description="A joint of LocoStyle's skeleton (21 canonical joints)")
    bone: StringProperty(name="Bone", description="The bone of your armature that plays this joint "
                                                  "(empty: the joint is not driven)")


class LOCOSTYLE_PG_settings(bpy.types.PropertyGroup):
    """Everything the LocoStyle panels edit."""
    # library
    library_path: StringProperty(
        name="Library", subtype='FILE_PATH', update=_library_path_changed,
        description="The style library file (.lsl). Type or paste a path and press Enter to open it; "
                    "it opens in the background")
    styles: CollectionProperty(type=LOCOSTYLE_PG_style, name="Styles",
                               description="The styles of the open library")
    style_index: IntProperty(name="Active style", default=0, min=0,
                             description="The active row of the style list: the style Generate uses")
    library_info: StringProperty(name="Info", description="Summary of the open library (skeleton, "
                                                          "actions, primitives, clips)")
    library_loading: BoolProperty(name="Opening", default=False,
                                  description="True while a library file is being opened")
    library_progress: FloatProperty(name="Opening", default=0.0, min=0.0, max=1.0, subtype='FACTOR',
                                    description="How far the library file has been read (estimated "
                                                "from its size)")
    library_message: StringProperty(name="Library status", description="What opening the library is "
                                                                       "doing, or why it failed")
    # training (shared by Train Library and Add Style)
    quality: EnumProperty(name="Quality", items=QUALITY_ITEMS, default='DEFAULT',
                          description="Network sizes and training schedule")
    epochs: IntProperty(name="Epochs", default=0, min=0, soft_max=1000,
                        description="Training passes over the data for every network (0: the quality's "
                                    "default)")
    use_epochs: BoolProperty(name="Custom epochs", get=_get_use_epochs, set=_set_use_epochs,
                             description="Set the number of epochs yourself (off: the library default "
                                         "of the chosen quality)")
    data_dir: StringProperty(name="Neutral data", subtype='DIR_PATH',
                             description="Folder of neutral BVH clips to train the library from")
    action: EnumProperty(name="Action", items=ACTION_ITEMS, default='walk',
                         description="The motion the library learns and Generate makes: walking or running")
    style_filter: StringProperty(name="Neutral name", default="normal",
                                 description="Only clips whose file name carries this style word are used as "
                                             "neutral data (empty: every clip)")
    new_style: StringProperty(name="Name", default="proud", description="Name of the new style")
    style_examples: StringProperty(name="Examples", subtype='FILE_PATH',
                                   description="A BVH file or a folder of example clips of the new style "
                                               "(one clip is enough)")
    style_weight: FloatProperty(name="Style weight", default=0.0, min=0.0, soft_max=10.0,
                                description="Weight of the style loss against the reconstruction "
                                            "(0: the library's default)")
    use_style_weight: BoolProperty(name="Custom style weight", get=_get_use_style_weight,
                                   set=_set_use_style_weight,
                                   description="Set the style weight yourself (off: the library default)")
    job_running: BoolProperty(name="Running", default=False, description="True while training runs")
    job_progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype='FACTOR',
                                description="How far the running training is")
    job_message: StringProperty(name="Status", description="What the training is doing, or how it ended")
    # generation
    style: EnumProperty(name="Style", items=_style_items, get=_get_style, set=_set_style,
                        description="The style Generate uses: the active row of the library's style list")
    count: IntProperty(name="Characters", default=1, min=1, soft_max=200,
                       description="How many characters Generate makes")
    steps: IntProperty(name="Steps", default=10, min=1, soft_max=100,
                       description="Walk length in steps (one step = one foot put down, about half a "
                                   "second); walks start and end standing, so the count is the nearest "
                                   "the motion allows (10 steps: about 5-6 s)")
    use_duration: BoolProperty(name="By duration", default=False,
                               description="Give the walk length as a duration in seconds instead of steps")
    duration: FloatProperty(name="Duration", default=10.0, min=0.5, unit='TIME_ABSOLUTE',
                            description="Walk length in seconds (the walk is cut to it)")
    seed: IntProperty(name="Seed", default=0, min=0,
                      description="Random seed: the same seed gives the same walks; change it for others")
    layout: EnumProperty(name="Layout", items=LAYOUT_ITEMS, default='LINE',
                         description="Where the characters are placed")
    spacing: FloatProperty(name="Spacing", default=1.5, min=0.1, unit='LENGTH',
                           description="Distance between neighbouring characters or lanes (metres)")
    area: FloatVectorProperty(name="Area", size=2, default=(10.0, 10.0), min=0.1, unit='LENGTH',
                              description="Width and depth of the random area (metres), centred on the origin")
    curve: PointerProperty(name="Curve", type=bpy.types.Object, poll=_is_curve,
                           description="The curve the characters walk along (empty: the active curve)")
    lanes: IntProperty(name="Lanes", default=0, min=0, soft_max=20,
                       description="Along a curve: characters side by side (0: automatic)")
    body: BoolProperty(name="Body mesh", default=True,
                       description="Give each character a simple capsule body skinned to its bones")
    # crowd (used when Crowd is on)
    use_crowd: BoolProperty(name="Crowd", default=False,
                            description="Generate a crowd: the style mix and the crowd options below instead "
                                        "of the single active style")
    mix: CollectionProperty(type=LOCOSTYLE_PG_mix, name="Style mix",
                            description="The crowd's styles with their weights")
    mix_index: IntProperty(default=0, name="Active mix row", description="The selected row of the style mix")
    variation: FloatProperty(name="Height variation", default=0.05, min=0.0, max=0.5, subtype='FACTOR',
                             description="Characters' heights vary by up to this fraction either way "
                                         "(0.05: +-5 %)")
    height_variation: FloatProperty(name="Height", subtype='PERCENTAGE', min=0.0, max=50.0, precision=0,
                                    get=_get_variation_percent, set=_set_variation_percent,
                                    description="Characters' heights vary by up to this many per cent either "
                                                "way (5 %: a 1.75 m walker is 1.66-1.84 m)")
    time_offset: IntProperty(name="Time offset", default=0, min=0,
                             description="Each character starts up to this many frames late (random)")
    time_offset_s: FloatProperty(name="Start delay", unit='TIME_ABSOLUTE', min=0.0, soft_max=10.0,
                                 get=_get_offset_s, set=_set_offset_s,
                                 description="Each character starts up to this many seconds late (random; "
                                             "kept in whole frames)")
    use_routes: BoolProperty(name="Selected routes", default=False,
                             description="Every selected curve is a route, and every selected empty "
                                         "with a goal empty parented to it (start -> goal): "
                                         "Characters walk each one, on its lanes (crossing streams, "
                                         "head-on corridors)")
    avoid: BoolProperty(name="Avoid each other", default=False,
                        description="Along curves: plan the characters together so that none walks "
                                    "through another (reciprocal avoidance)")
    radius: FloatProperty(name="Personal space", default=0.35, min=0.1, max=2.0, unit='LENGTH',
                          description="Radius each character keeps clear around itself (metres)")
    use_speed: BoolProperty(name="Speed range", default=False,
                            description="Draw each character's walking speed from a range (m/s)")
    speed_min: FloatProperty(name="Min", default=0.9, min=0.1, max=5.0, unit='VELOCITY',
                             description="Slowest walking speed of the range (m/s)")
    speed_max: FloatProperty(name="Max", default=1.3, min=0.1, max=5.0, unit='VELOCITY',
                             description="Fastest walking speed of the range (m/s)")
    ground: PointerProperty(name="Ground", type=bpy.types.Object, poll=_is_mesh,
                            description="A mesh the characters walk on (along curves), feet on its surface")
    change_style: StringProperty(name="Then style", default="",
                                 description="Along curves: after 'Change after' metres, walk in this style "
                                             "(empty: no change)")
    change_after: FloatProperty(name="Change after", default=10.0, min=0.0, unit='LENGTH',
                                description="Metres walked before the style changes")
    # bake
    bake_after: BoolProperty(name="Bake", default=True,
                             description="Bake the motion into an action on each armature after generating")
    use_key_reduction: BoolProperty(name="Reduce keys", default=True,
                                    description="Keep only the Bezier keys needed to stay within Tolerance "
                                                "of the per-frame bake (editable curves); off: a key on "
                                                "every frame")
    key_tolerance: FloatProperty(name="Tolerance", default=0.001, min=1e-5, soft_max=0.01, unit='LENGTH',
                                 precision=4, description="Key reduction: how far any joint may stray from "
                                                          "the per-frame bake, at any frame (metres; 1 mm)")
    key_tolerance_mm: FloatProperty(name="Tolerance (mm)", min=0.01, soft_max=10.0, precision=2,
                                    get=lambda self: 1000.0 * self.key_tolerance,
                                    set=lambda self, v: setattr(self, "key_tolerance", v / 1000.0),
                                    description="Key reduction: how far any joint may stray from the "
                                                "per-frame bake, at any frame (millimetres)")
    remove_drivers: BoolProperty(name="Remove helpers", default=False,
                                 description="After baking, delete the joint empties, pole targets and "
                                             "constraints: the action alone plays the motion")
    # apply to own armature
    target: PointerProperty(name="Armature", type=bpy.types.Object, poll=_is_armature,
                            description="Your armature to drive with LocoStyle motion")
    preset: EnumProperty(name="Bone map", items=PRESET_ITEMS, default='AUTO',
                         description="Naming scheme of your armature's bones")
    bone_map: CollectionProperty(type=LOCOSTYLE_PG_bone, name="Bone map",
                                 description="Which of your bones plays each canonical joint")
    bone_map_index: IntProperty(default=0, name="Active bone row", description="The selected row of the bone map")
    # export
    export_path: StringProperty(name="Export to", subtype='FILE_PATH', default="//locostyle.bvh",
                                description="Where Export BVH writes (// is the .blend's folder)")

    def key_tolerance_m(self) -> float:
        """The bake's key tolerance in metres (0: a key on every frame)."""
        return self.key_tolerance if self.use_key_reduction else 0.0


CLASSES = (LOCOSTYLE_PG_style, LOCOSTYLE_PG_mix, LOCOSTYLE_PG_bone, LOCOSTYLE_PG_settings)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Scene.locostyle = PointerProperty(type=LOCOSTYLE_PG_settings, name="LocoStyle",
                                                description="LocoStyle's settings for this scene")


def unregister() -> None:
    if hasattr(bpy.types.Scene, "locostyle"):
        del bpy.types.Scene.locostyle
    for cls in reversed(CLASSES):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
