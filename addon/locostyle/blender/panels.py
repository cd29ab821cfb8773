"""The 3D View sidebar tab "LocoStyle": Library, Train, Generate, Crowd, Own armature,
Bake and export."""
from __future__ import annotations

import bpy

from . import jobs


class LOCOSTYLE_UL_styles(bpy.types.UIList):
    """The library's styles with their example clips."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.label(text=item.name, icon='ARMATURE_DATA')
        row.label(text=item.clips or ("neutral data" if item.name == "neutral" else "-"))


class LOCOSTYLE_UL_mix(bpy.types.UIList):
    """A crowd's style mix: style and weight."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop(item, "style", text="", emboss=False)
        row.prop(item, "weight", text="")


class LOCOSTYLE_UL_bone_map(bpy.types.UIList):
    """Canonical joint -> bone of the target armature (editable)."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.label(text=item.joint)
        target = context.scene.locostyle.target
        if target is not None and target.type == 'ARMATURE':
            row.prop_search(item, "bone", target.data, "bones", text="")
        else:
            row.prop(item, "bone", text="")


class _Panel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "LocoStyle"


class VIEW3D_PT_locostyle_library(_Panel, bpy.types.Panel):
    bl_label = "Library"

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        col.prop(s, "library_path", text="")
        row = col.row(align=True)
        row.operator("locostyle.library_open", icon='FILEBROWSER', text="Open")
        row.operator("locostyle.library_new", icon='FILE_NEW', text="New")
        col.template_list("LOCOSTYLE_UL_styles", "", s, "styles", s, "style_index", rows=3)
        if s.library_info:
            box = col.box()
            for line in s.library_info.split(", "):
                box.label(text=line)


class VIEW3D_PT_locostyle_train(_Panel, bpy.types.Panel):
    bl_label = "Train"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        col.prop(s, "data_dir")
        col.prop(s, "action")
        col.prop(s, "style_filter")
        col.prop(s, "quality")
        col.prop(s, "epochs")
        col.prop(s, "style_weight")
        col.operator("locostyle.train", icon='PLAY')
        col.separator()
        col.prop(s, "new_style")
        col.prop(s, "style_examples")
        col.operator("locostyle.add_style", icon='ADD')
        if s.job_running or jobs.active("train"):
            col.separator()
            col.prop(s, "job_progress", text="Training", slider=True)
            for line in (s.job_message or "working...").split(" | "):
                col.label(text=line)
            col.label(text="Esc cancels", icon='CANCEL')
        elif s.job_message:
            col.label(text=s.job_message)


class VIEW3D_PT_locostyle_generate(_Panel, bpy.types.Panel):
    bl_label = "Generate"

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        col.prop(s, "style")
        col.prop(s, "count")
        row = col.row(align=True)
        row.prop(s, "use_duration", text="", icon='TIME')
        if s.use_duration:
            row.prop(s, "duration")
        else:
            row.prop(s, "steps")
        col.prop(s, "seed")
        col.prop(s, "layout")
        if s.layout == 'CURVE':
            col.prop(s, "curve")
            col.prop(s, "lanes")
        if s.layout == 'RANDOM':
            col.prop(s, "area")
        col.prop(s, "spacing")
        row = col.row(align=True)
        row.prop(s, "body")
        row.prop(s, "bake_after")
        col.operator("locostyle.generate", icon='OUTLINER_OB_ARMATURE')


class VIEW3D_PT_locostyle_crowd(_Panel, bpy.types.Panel):
    bl_label = "Crowd"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        row = col.row()
        row.template_list("LOCOSTYLE_UL_mix", "", s, "mix", s, "mix_index", rows=3)
        side = row.column(align=True)
        side.operator("locostyle.mix_add", icon='ADD', text="")
        side.operator("locostyle.mix_remove", icon='REMOVE', text="")
        col.prop(s, "variation")
        col.prop(s, "time_offset")
        box = col.box()
        box.prop(s, "use_routes")
        box.prop(s, "avoid")
        if s.avoid:
            box.prop(s, "radius")
        row = box.row(align=True)
        row.prop(s, "use_speed", text="", icon='SORTTIME')
        sub = row.row(align=True)
        sub.enabled = s.use_speed
        sub.prop(s, "speed_min")
        sub.prop(s, "speed_max")
        box.prop(s, "ground")
        row = box.row(align=True)
        row.prop(s, "change_style")
        row.prop(s, "change_after", text="after")
        op = col.operator("locostyle.generate", text="Generate Crowd", icon='COMMUNITY')
        op.crowd_mix = True


class VIEW3D_PT_locostyle_armature(_Panel, bpy.types.Panel):
    bl_label = "Own Armature"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        col.prop(s, "target")
        row = col.row(align=True)
        row.prop(s, "preset", text="")
        row.operator("locostyle.bone_map_fill", text="Match", icon='BONE_DATA')
        col.template_list("LOCOSTYLE_UL_bone_map", "", s, "bone_map", s, "bone_map_index", rows=5)
        col.operator("locostyle.apply_to_armature", icon='ARMATURE_DATA')


class VIEW3D_PT_locostyle_bake(_Panel, bpy.types.Panel):
    bl_label = "Bake and Export"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        col.prop(s, "remove_drivers")
        op = col.operator("locostyle.bake", icon='REC')
        op.remove_drivers = s.remove_drivers
        row = col.row(align=True)
        row.operator("locostyle.export_bvh", text="BVH", icon='EXPORT')
        row.operator("locostyle.export_fbx", text="FBX", icon='EXPORT')


CLASSES = (
    LOCOSTYLE_UL_styles, LOCOSTYLE_UL_mix, LOCOSTYLE_UL_bone_map,
    VIEW3D_PT_locostyle_library, VIEW3D_PT_locostyle_train, VIEW3D_PT_locostyle_generate,
    VIEW3D_PT_locostyle_crowd, VIEW3D_PT_locostyle_armature, VIEW3D_PT_locostyle_bake,
)
