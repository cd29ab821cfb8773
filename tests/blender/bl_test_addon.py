"""The add-on installs and uninstalls cleanly (classes, properties, menu, handlers)."""
import addon_utils
import bpy

import blutil

OPERATORS = ("import_bvh", "library_open", "train", "add_style", "generate", "bake", "batch", "bone_map_fill",
             "apply_to_armature", "export_bvh", "export_fbx")
PANELS = ("VIEW3D_PT_locostyle_library", "VIEW3D_PT_locostyle_train", "VIEW3D_PT_locostyle_train_library",
          "VIEW3D_PT_locostyle_train_style", "VIEW3D_PT_locostyle_generate", "VIEW3D_PT_locostyle_generate_bake",
          "VIEW3D_PT_locostyle_crowd", "VIEW3D_PT_locostyle_armature", "VIEW3D_PT_locostyle_bake")


def _menu_has_entry() -> bool:
    funcs = bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize()
    return any(getattr(f, "__module__", "").startswith("locostyle") for f in funcs)


def _handler_count() -> int:
    return sum(1 for h in bpy.app.handlers.load_post if getattr(h, "__module__", "").startswith("locostyle"))


def _settings_registered() -> bool:
    import sys

    props = sys.modules.get("locostyle.blender.properties")
    return bool(props) and any(cls.is_registered for cls in props.CLASSES)


def _state():
    return {
        "operators": [op for op in OPERATORS if hasattr(bpy.types, "LOCOSTYLE_OT_" + op)],
        "panels": [p for p in PANELS if hasattr(bpy.types, p)],
        "scene_prop": hasattr(bpy.types.Scene, "locostyle"),
        "menu": _menu_has_entry(),
        "handlers": _handler_count(),
        "settings_class": _settings_registered(),
    }


def _assert_on(state):
    assert state["operators"] == list(OPERATORS), state
    assert state["panels"] == list(PANELS), state
    assert state["scene_prop"] and state["menu"] and state["settings_class"], state
    assert state["handlers"] == 1, state


def _assert_off(state):
    assert state == {"operators": [], "panels": [], "scene_prop": False, "menu": False, "handlers": 0,
                     "settings_class": False}, state


def test_enable_disable_enable_leaves_nothing_behind():
    import locostyle

    assert locostyle.bl_info["blender"] >= (3, 4, 0)
    _assert_off(_state())
    addon_utils.enable("locostyle", default_set=True, handle_error=None)
    _assert_on(_state())
    assert bpy.context.scene.locostyle.count == 1
    addon_utils.disable("locostyle", default_set=True, handle_error=None)
    _assert_off(_state())
    addon_utils.enable("locostyle", default_set=True, handle_error=None)
    _assert_on(_state())
    # registering twice through the package entry point does not duplicate anything
    locostyle.register()
    _assert_on(_state())
    locostyle.unregister()
    _assert_off(_state())
    locostyle.register()
    _assert_on(_state())
    # the operator works after the round trip (headless: execute() only)
    assert bpy.ops.locostyle.mix_add() == {'FINISHED'}
    assert len(bpy.context.scene.locostyle.mix) == 1
    locostyle.unregister()


class _Recorder:
    """A stand-in for UILayout that records what a panel draws and checks names."""

    def __init__(self, log):
        self.log = log

    def _sub(self, *args, **kwargs):
        return _Recorder(self.log)

    row = column = box = split = _sub

    def prop(self, data, name, **kwargs):
        assert name in data.bl_rna.properties, f"no property '{name}' on {data}"
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        assert name in data.bl_rna.properties
        self.log.append(("prop_search", name))

    def operator(self, idname, **kwargs):
        category, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, category), name), idname
        op = getattr(bpy.ops, category).__getattr__(name)
        assert op.poll() in (True, False)
        self.log.append(("operator", idname))

        class Props:
            def __setattr__(self, key, value):
                assert key in op.get_rna_type().properties, f"{idname} has no property {key}"
        return Props()

    def template_list(self, list_type, list_id, data, prop, active_data, active_prop, **kwargs):
        assert hasattr(bpy.types, list_type), list_type
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties
        self.log.append(("list", list_type))

    def label(self, **kwargs):
        self.log.append(("label", kwargs.get("text", "")))

    def separator(self, **kwargs):
        pass


def test_panels_draw_real_properties_and_operators():
    """Headless Blender draws no UI: draw each panel into a recording layout so every
    property, operator and list it names is checked against the registered ones."""
    blutil.enable_addon()
    s = bpy.context.scene.locostyle
    for layout_kind in ('LINE', 'CURVE', 'RANDOM'):
        s.layout = layout_kind
        s.job_running = layout_kind == 'CURVE'
        s.library_info = "21 joints, 3 primitives"
        for name in PANELS:
            cls = getattr(bpy.types, name)
            assert cls.bl_category == "LocoStyle" and cls.bl_space_type == 'VIEW_3D'
            log = []

            class Fake:
                layout = _Recorder(log)
            cls.draw(Fake(), bpy.context)
            assert log, name
    import locostyle

    locostyle.unregister()


def test_bone_map_presets_match_their_rigs():
    from locostyle.blender import bone_maps

    rigify = ["root", "DEF-spine", "DEF-spine.001", "DEF-spine.002", "DEF-spine.003", "DEF-spine.004",
              "DEF-spine.005", "DEF-spine.006"] + [f"DEF-{b}.{s}" for s in "LR" for b in
                                                   ("shoulder", "upper_arm", "forearm", "hand", "thigh", "shin",
                                                    "foot", "toe")] + ["ORG-spine", "MCH-foot.L"]
    unreal = ["root", "pelvis", "spine_01", "spine_02", "spine_03", "neck_01", "head"] + [
        f"{b}_{s}" for s in "lr" for b in ("clavicle", "upperarm", "lowerarm", "hand", "thigh", "calf", "foot",
                                            "ball")]
    cmu = ["Hips", "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head"] + [
        f"{s}{b}" for s in ("Left", "Right") for b in ("Shoulder", "Arm", "ForeArm", "Hand", "UpLeg", "Leg",
                                                       "Foot", "ToeBase")]
    for names, preset, checks in (
            (rigify, "RIGIFY", {"Hips": "DEF-spine", "Chest": "DEF-spine.003", "LowerLeg_R": "DEF-shin.R"}),
            (unreal, "GAME_ENGINE", {"Hips": "pelvis", "Toes_L": "ball_l", "Shoulder_R": "clavicle_r"}),
            (cmu, "CMU", {"Chest": "Spine1", "LowerArm_L": "LeftForeArm"}),
            (list(bone_maps.CANONICAL_JOINTS), "LIBRARY", {"Head": "Head"})):
        key, mapping = bone_maps.auto_map(names)
        assert key == preset, (key, preset)
        assert len(mapping) == 21 and len(set(mapping.values())) == 21, mapping
        for joint, bone in checks.items():
            assert mapping[joint] == bone, (joint, mapping[joint], bone)
    # keyword matching fills a rig that follows no preset
    odd = ["pelvis_jnt", "spine_jnt", "chest_jnt", "neck_jnt", "head_jnt"] + [
        f"{side}_{b}" for side in ("left", "right") for b in ("collar", "upperarm", "forearm", "wrist", "thigh",
                                                              "shin", "ankle", "toe")]
    _, mapping = bone_maps.auto_map(odd)
    assert mapping["Hips"] == "pelvis_jnt" and mapping["LowerArm_R"] == "right_forearm"
    assert mapping["Foot_L"] == "left_ankle" and mapping["Shoulder_L"] == "left_collar", mapping
