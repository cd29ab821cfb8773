"""blender/compat.py on the Blender it runs in: actions written through it animate the
object (classic actions up to 4.3, slots and channelbags from 4.4), engine and ID-type
names are this version's, bad input is refused with a clear message."""
import bpy
import numpy as np

from locostyle.blender import compat


def _version():
    return tuple(bpy.app.version[:2])


def test_actions_written_through_compat_animate_the_object():
    obj = bpy.data.objects.new("probe", None)
    bpy.context.scene.collection.objects.link(obj)
    action = compat.new_action("probe_action", obj)
    compat.assign_action(obj, action)
    for i, values in enumerate(([0.0, 2.0], [1.0, 1.0], [-3.0, 5.0])):
        fc = compat.new_fcurve(action, "location", i, group="Object Transforms")
        fc.keyframe_points.add(2)
        fc.keyframe_points.foreach_set("co", np.array([1.0, values[0], 11.0, values[1]], dtype=np.float32))
        fc.update()
    assert [fc.array_index for fc in compat.fcurves(action)] == [0, 1, 2]
    assert compat.find_fcurve(action, "location", 2).keyframe_points[1].co[1] == 5.0
    assert compat.find_fcurve(action, "location", 3) is None
    assert compat.find_fcurve(action, "rotation_euler", 0) is None
    assert {fc.group.name for fc in compat.iter_fcurves(action)} == {"Object Transforms"}
    assert compat.action_of(obj) == action
    # the object plays it: halfway between the keys
    bpy.context.scene.frame_set(6)
    assert np.allclose(tuple(obj.location), (1.0, 1.0, 1.0), atol=1e-5), tuple(obj.location)
    if _version() >= (4, 4):
        assert compat.LAYERED_ACTIONS and obj.animation_data.action_slot is not None
        assert obj.animation_data.action_slot.target_id_type == 'OBJECT'
    else:
        assert not compat.LAYERED_ACTIONS and action.id_root == 'OBJECT'
    # cleared: the object no longer moves with the action
    compat.assign_action(obj, None)
    assert compat.action_of(obj) is None
    assert compat.fcurves(None) == [] and list(compat.iter_fcurves(None)) == []


def test_an_action_made_before_it_has_an_owner_plays_on_the_object():
    """The bake writes an action first and assigns it afterwards."""
    obj = bpy.data.objects.new("later", None)
    bpy.context.scene.collection.objects.link(obj)
    action = compat.new_action("later_action", obj)
    fc = compat.new_fcurve(action, "location", 2)
    fc.keyframe_points.add(1)
    fc.keyframe_points[0].co = (1.0, 4.0)
    compat.assign_action(obj, action)
    bpy.context.scene.frame_set(3)
    assert abs(obj.location.z - 4.0) < 1e-6


def test_engine_names_are_this_versions():
    version = _version()
    eevee = "BLENDER_EEVEE_NEXT" if (4, 2) <= version < (5, 0) else "BLENDER_EEVEE"
    assert compat.render_engine_id("EEVEE") == eevee
    assert compat.render_engine_id("workbench") == "BLENDER_WORKBENCH"
    assert compat.render_engine_id("CYCLES") == "CYCLES"
    before = bpy.context.scene.render.engine
    compat.render_engine_id("EEVEE")
    assert bpy.context.scene.render.engine == before  # asking does not change the scene
    try:
        compat.render_engine_id("POVRAY")
    except ValueError as exc:
        assert "unknown render engine 'POVRAY'" in str(exc) and "EEVEE" in str(exc)
    else:
        raise AssertionError("an unknown engine was accepted")


def test_id_types_and_module_name():
    assert compat.id_type(bpy.data.objects.new("o", None)) == 'OBJECT'
    assert compat.id_type(bpy.data.materials.new("m")) == 'MATERIAL'
    assert compat.id_type(bpy.data.meshes.new("me")) == 'MESH'
    assert compat.id_type(bpy.context.scene) == 'SCENE'
    assert compat.addon_module() == "locostyle"  # run from the checkout (PYTHONPATH=addon)
