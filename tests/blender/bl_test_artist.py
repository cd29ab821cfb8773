"""The add-on as an artist meets it: every tooltip written, the Library field loads what
is typed, the style list is the style Generate uses, crowd options stay in Crowd, and
after Generate the new armatures are the selection with their helpers hidden."""
import bpy
import numpy as np

import blutil
from locostyle.blender import crowd

# properties Blender itself adds to every struct (its own descriptions)
_BLENDER_OWN = {"rna_type"}


def _classes():
    from locostyle.blender import batch, operators, panels, properties

    return properties.CLASSES, operators.CLASSES + batch.CLASSES, panels.CLASSES


def _dynamic_enum_items(cls, name, instance):
    """Items of a dynamic EnumProperty (a function of the instance and context)."""
    deferred = cls.__annotations__[name]
    items = getattr(deferred, "keywords", {}).get("items")
    return items(instance, bpy.context) if callable(items) else []


def _problems_of(rna, where, dynamic=None):
    problems = []
    for prop in rna.properties:
        if prop.identifier in _BLENDER_OWN:
            continue
        if not prop.description.strip():
            problems.append(f"{where}.{prop.identifier}: no description")
        if prop.type == 'ENUM':
            items = list(prop.enum_items) or (dynamic(prop.identifier) if dynamic else [])
            for item in items:
                ident, desc = (item.identifier, item.description) if hasattr(item, "identifier") else (item[0], item[2])
                if not str(desc).strip():
                    problems.append(f"{where}.{prop.identifier}['{ident}']: no description")
    return problems


def test_every_property_operator_and_enum_item_has_a_description():
    blutil.enable_addon()
    groups, ops, _ = _classes()
    problems, counted = [], {"properties": 0, "operators": 0, "enum_items": 0}
    settings = bpy.context.scene.locostyle
    instances = {"LOCOSTYLE_PG_settings": settings}
    for cls in groups:
        rna = cls.bl_rna
        inst = instances.get(cls.__name__)
        problems += _problems_of(rna, cls.__name__,
                                 (lambda n, c=cls, i=inst: _dynamic_enum_items(c, n, i)) if inst else None)
        counted["properties"] += len(rna.properties) - 1
        counted["enum_items"] += sum(len(p.enum_items) for p in rna.properties if p.type == 'ENUM')
    # the dynamic style enum: with a style list filled in
    for name in ("neutral", "proud"):
        settings.styles.add().name = name
    items = _dynamic_enum_items(type(settings), "style", settings)
    assert [i[0] for i in items] == ["neutral", "proud"] and all(i[2] for i in items)
    counted["enum_items"] += len(items)
    for cls in ops:
        category, name = cls.bl_idname.split(".")
        rna = getattr(getattr(bpy.ops, category), name).get_rna_type()
        if not rna.description.strip():
            problems.append(f"{cls.bl_idname}: no operator description")
        problems += _problems_of(rna, cls.bl_idname)
        counted["operators"] += 1
        counted["properties"] += len(rna.properties) - 1
        counted["enum_items"] += sum(len(p.enum_items) for p in rna.properties if p.type == 'ENUM')
    # the scene's pointer itself
    if not bpy.types.Scene.bl_rna.properties["locostyle"].description:
        problems.append("Scene.locostyle: no description")
    print(f"ARTIST descriptions checked: {counted}")
    assert counted["operators"] >= 14 and counted["properties"] > 90 and counted["enum_items"] > 20, counted
    assert not problems, "\n".join(problems)


def test_units_and_library_defaults_are_views_of_one_value():
    blutil.enable_addon()
    s = bpy.context.scene.locostyle
    bpy.context.scene.render.fps = 30
    s.height_variation = 8.0
    assert abs(s.variation - 0.08) < 1e-6
    s.time_offset_s = 0.5
    assert s.time_offset == 15 and abs(s.time_offset_s - 0.5) < 1e-6
    assert type(s).bl_rna.properties["time_offset_s"].unit == 'TIME_ABSOLUTE'
    assert not s.use_epochs and not s.use_style_weight
    s.use_epochs = True
    assert s.epochs > 0
    s.use_epochs = False
    assert s.epochs == 0


def _library():
    path = blutil.train_tiny_library()
    return path


def test_library_field_loads_and_the_list_is_the_generate_style():
    blutil.enable_addon()
    path = _library()
    s = bpy.context.scene.locostyle
    s.library_path = str(path)      # what pressing Enter in the field does (headless: inline)
    assert [st.name for st in s.styles] == ["neutral", "proud"] and "joints" in s.library_info
    assert s.styles["proud"].n_clips == 2
    s.style_index = 1
    assert s.style == "proud"
    s.style = "neutral"             # the bound enum moves the list
    assert s.style_index == 0
    s.style_index = 1
    s.count, s.steps, s.body = 1, 4, False
    assert bpy.ops.locostyle.generate() == {'FINISHED'}
    roots = [o for o in bpy.data.objects if o.get("locostyle_root")]
    assert [r["locostyle_style"] for r in roots] == ["proud"]
    # a missing file clears the list and says so
    s.library_path = str(path) + ".missing"
    assert len(s.styles) == 0 and "no library" in s.library_message


def test_crowd_options_only_change_a_crowd():
    blutil.enable_addon()
    path = _library()
    s = bpy.context.scene.locostyle
    s.library_path = str(path)
    s.count, s.steps, s.body, s.bake_after = 3, 4, False, False
    s.variation, s.time_offset = 0.2, 10
    assert bpy.ops.locostyle.generate() == {'FINISHED'}
    roots = [o for o in bpy.data.objects if o.get("locostyle_root")]
    assert all(abs(r.scale[0] - 1.0) < 1e-9 for r in roots), "height variation changed a plain Generate"
    s.use_crowd = True
    row = s.mix.add()
    row.style, row.weight = "proud", 1.0
    assert bpy.ops.locostyle.generate() == {'FINISHED'}
    new = [o for o in bpy.data.objects if o.get("locostyle_root") and o not in roots]
    assert len(new) == 3 and any(abs(r.scale[0] - 1.0) > 1e-3 for r in new)
    assert {r["locostyle_style"] for r in new} == {"proud"}


def _walk_source():
    positions, frame_time = blutil.sample_positions(0)
    return lambda style, seed, steps: (positions[:60], frame_time)


def test_after_generate_the_new_armatures_are_selected_and_helpers_hidden():
    blutil.enable_addon()
    import locostyle.blender as lsb

    cube = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))
    bpy.context.scene.collection.objects.link(cube)
    cube.select_set(True)
    bpy.context.view_layer.objects.active = cube
    for bake in (False, True):
        rigs = lsb.generate(motion_source=_walk_source(), count=3, bake=bake, body=True, name=f"Bake{bake}")
        view_layer = bpy.context.view_layer
        assert sorted(o.name for o in bpy.context.selected_objects) == sorted(r.name for r in rigs)
        assert view_layer.objects.active == rigs[0]
        helpers = [o for o in bpy.data.objects if (o.get("locostyle_root") or o.get("locostyle_target"))
                   and o.name.startswith(f"Bake{bake}")]
        assert len(helpers) == 3 * (1 + 21 + 4)
        coll = crowd.helpers_collection(rigs[0].users_collection[0], create=False)
        assert coll is not None and all(list(h.users_collection) == [coll] for h in helpers)
        assert not any(h.visible_get() for h in helpers) and not any(h.select_get() for h in helpers)
        assert coll.hide_select
        # the rigs and bodies stay visible and play (the hidden empties still drive them)
        assert all(r.visible_get() for r in rigs)
        assert all(o.visible_get() for o in bpy.data.objects if o.name.startswith(f"Bake{bake}") and
                   o.type == 'MESH')
        scene = bpy.context.scene
        scene.frame_set(1)
        start = np.array(rigs[0].matrix_world @ rigs[0].pose.bones["Foot_L"].head)
        scene.frame_set(59)
        end = np.array(rigs[0].matrix_world @ rigs[0].pose.bones["Foot_L"].head)
        assert np.linalg.norm(end - start) > 0.02, (start, end)
        if not bake:   # driven live by the hidden empties
            empty = bpy.data.objects[f"{rigs[0].parent.name}_Foot_L"]
            assert np.linalg.norm(np.array(empty.matrix_world.translation) - end) < 1e-3
        if bake:
            assert rigs[0].animation_data.action is not None
    # one click shows them (and makes them selectable), another hides them
    assert bpy.ops.locostyle.helpers_toggle() == {'FINISHED'}
    assert crowd.helpers_visible() and all(h.visible_get() for h in helpers)
    assert bpy.ops.locostyle.helpers_toggle() == {'FINISHED'}
    assert not crowd.helpers_visible() and not any(h.visible_get() for h in helpers)


def _own_armature(name: str, collection) -> bpy.types.Object:
    """An artist's armature with the canonical bone names in a T-pose (the sample walk's
    bone lengths), in ``collection``."""
    from locostyle import pose
    from locostyle import skeleton as sk
    from locostyle.blender import armature as arm

    positions, _ = blutil.sample_positions(0)
    names, parents = list(sk.CANONICAL_JOINTS), list(sk.CANONICAL_PARENTS)
    heads = arm.to_z_up(arm.rest_heads(parents, pose.rest_offsets(positions)))
    heads[:, 2] -= heads[:, 2].min()
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    collection.objects.link(obj)
    kids = arm.children_of(parents)
    with arm.edit_mode(obj):
        bones = {}
        for j, joint in enumerate(names):
            eb = data.edit_bones.new(joint)
            eb.head = heads[j]
            child = kids[j][0] if kids[j] else None
            eb.tail = heads[child] if child is not None else heads[j] + (heads[j] - heads[parents[j]]) * 0.5
            bones[joint] = eb
        for j, joint in enumerate(names):
            if parents[j] >= 0:
                bones[joint].parent = bones[names[parents[j]]]
    return obj


def test_own_armature_helpers_are_hidden_and_the_armature_is_the_selection():
    """Apply to Armature keeping its helpers (Remove helpers off, the default): the IK
    target, pole and root empties go to the hidden, unselectable helpers collection of
    the armature's collection, as Generate's do; the armature is the selection."""
    blutil.enable_addon()
    path = _library()
    s = bpy.context.scene.locostyle
    s.library_path = str(path)
    cube = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))
    bpy.context.scene.collection.objects.link(cube)
    cube.select_set(True)
    bpy.context.view_layer.objects.active = cube
    home = bpy.data.collections.new("Characters")
    bpy.context.scene.collection.children.link(home)
    target = _own_armature("Hero", home)
    s.target, s.steps, s.remove_drivers = target, 4, False
    assert bpy.ops.locostyle.apply_to_armature() == {'FINISHED'}
    view_layer = bpy.context.view_layer
    assert [o.name for o in bpy.context.selected_objects] == ["Hero"] and view_layer.objects.active == target
    root = bpy.data.objects["Hero_LS_targets"]
    helpers = [root, *root.children]
    assert len(helpers) == 1 + 21 + 4, [h.name for h in helpers]
    coll = crowd.helpers_collection(home, create=False)
    assert coll is not None and coll.hide_select and coll in crowd.all_helper_collections()
    assert all(list(h.users_collection) == [coll] for h in helpers)
    # hidden in the viewport: the Dope Sheet and Graph Editor (which skip hidden objects
    # unless "Show Hidden" is on) list none of them; no relationship lines are drawn
    assert not any(h.visible_get() for h in helpers) and not any(h.select_get() for h in helpers)
    assert target.visible_get() and target.animation_data.action is not None
    # the constraints still point at the (hidden) empties
    assert any(c.name.startswith("LS ") for pb in target.pose.bones for c in pb.constraints)
    assert bpy.ops.locostyle.helpers_toggle() == {'FINISHED'}
    assert all(h.visible_get() for h in helpers) and not coll.hide_select
    assert bpy.ops.locostyle.helpers_toggle() == {'FINISHED'}
    assert not any(h.visible_get() for h in helpers)
    # with Remove helpers nothing is left to hide: no empty helpers collection appears
    other = _own_armature("Sidekick", home)
    s.target, s.remove_drivers = other, True
    assert bpy.ops.locostyle.apply_to_armature() == {'FINISHED'}
    assert [o.name for o in bpy.context.selected_objects] == ["Sidekick"]
    assert "Sidekick_LS_targets" not in bpy.data.objects
    assert len(crowd.all_helper_collections()) == 1


def test_key_reduction_from_the_panel_settings():
    blutil.enable_addon()
    path = _library()
    s = bpy.context.scene.locostyle
    s.library_path = str(path)
    s.count, s.steps, s.body = 1, 6, False
    assert s.use_key_reduction and abs(s.key_tolerance - 0.001) < 1e-9 and s.bake_after
    assert bpy.ops.locostyle.generate() == {'FINISHED'}
    rig = bpy.context.active_object
    action = rig.animation_data.action
    assert action["locostyle_max_error_mm"] <= 1.0
    assert action["locostyle_keys"] < 0.4 * action["locostyle_keys_per_frame"], dict(action)
