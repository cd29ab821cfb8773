"""The add-on installs and uninstalls cleanly (classes, properties, menu, handlers)."""
import addon_utils
import bpy

import blutil

OPERATORS = ("import_bvh", "library_open", "train", "add_style", "generate", "bake", "bone_map_fill",
             "apply_to_armature", "export_bvh", "export_fbx")
PANELS = ("VIEW3D_PT_locostyle_library", "VIEW3D_PT_locostyle_train", "VIEW3D_PT_locostyle_generate",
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


def test_manifest_describes_an_extension():
    import tomllib

    manifest = blutil.ROOT / "addon" / "locostyle" / "blender_manifest.toml"
    data = tomllib.loads(manifest.read_text())
    for key in ("schema_version", "id", "version", "name", "maintainer", "type", "blender_version_min",
                "license", "platforms"):
        assert key in data, key
    assert data["id"] == "locostyle" and data["type"] == "add-on"
    import locostyle

    assert data["version"] == ".".join(str(v) for v in locostyle.bl_info["version"])
    assert tuple(int(x) for x in data["blender_version_min"].split(".")) >= (4, 2, 0)
