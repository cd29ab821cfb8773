"""The 3D View sidebar tab "LocoStyle".

Library; Train (shared quality and epochs) with the sub-panels Train Library and Add
Style; Generate (what Generate uses) with the sub-panels Crowd (the style mix and the
crowd-only options, used when its header box is ticked) and Bake (bake, key reduction,
helpers); Own Armature; Bake and Export.  Property-split layouts keep labels short at the
default sidebar width; the tooltips (property descriptions) say the rest.  Other panels
of the tab (e.g. a render farm panel) derive from ``LocoStylePanel``.
"""
from __future__ import annotations

import re

import bpy

from . import jobs

CATEGORY = "LocoStyle"


class LOCOSTYLE_UL_styles(bpy.types.UIList):
    """The library's styles: the whole name and the number of example clips; the
    active row is the style Generate uses."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.label(text=item.name, icon='ARMATURE_DATA')
        sub = row.row()
        sub.alignment = 'RIGHT'
        sub.label(text="data" if item.name == "neutral" and not item.n_clips else f"{item.n_clips} clip"
                  + ("" if item.n_clips == 1 else "s"))


class LOCOSTYLE_UL_mix(bpy.types.UIList):
    """A crowd's style mix: a style of the library and its weight."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index=0):
        row = layout.row(align=True)
        row.prop_search(item, "style", context.scene.locostyle, "styles", text="", icon='ARMATURE_DATA')
        sub = row.row(align=True)
        sub.scale_x = 0.6
        sub.prop(item, "weight", text="")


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


class LocoStylePanel:
    """Base of every panel of the tab (same space, region and category)."""
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = CATEGORY


_Panel = LocoStylePanel   # the name older code uses


def wrap_text(text: str, width: int = 26) -> list[str]:
    """``text`` broken into lines of at most ``width`` characters, at spaces or after
    '_', '-', '/' and '.' (file names have no spaces); never mid-word unless a word is
    longer than a line."""
    tokens = re.findall(r"[^ _\-/.]+[ _\-/.]*|[ _\-/.]+", text)
    lines, line = [], ""
    for token in tokens:
        if len(line) + len(token.rstrip()) > width and line:
            lines.append(line.rstrip())
            line = ""
        while len(token) > width:
            lines.append(token[:width])
            token = token[width:]
        line += token
    if line.strip() or not lines:
        lines.append(line.rstrip())
    return lines


def _wrapped(layout, text: str, width: int = 26, icon: str = 'NONE') -> None:
    """Labels for ``text`` broken into lines that fit the default sidebar width."""
    for i, line in enumerate(wrap_text(text, width)):
        layout.label(text=line, icon=icon if i == 0 else 'BLANK1' if icon != 'NONE' else 'NONE')


def _split(layout):
    col = layout.column()
    col.use_property_split = True
    col.use_property_decorate = False
    return col


class VIEW3D_PT_locostyle_library(LocoStylePanel, bpy.types.Panel):
    bl_label = "Library"

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        col.prop(s, "library_path", text="")
        row = col.row(align=True)
        row.operator("locostyle.library_open", icon='FILEBROWSER', text="Open")
        row.operator("locostyle.library_new", icon='FILE_NEW', text="New")
        if s.library_loading:
            col.prop(s, "library_progress", text="Opening", slider=True)
            _wrapped(col, s.library_message, icon='TIME')
            return
        if s.library_message.startswith("cannot"):
            _wrapped(col, s.library_message, icon='ERROR')
        col.template_list("LOCOSTYLE_UL_styles", "", s, "styles", s, "style_index", rows=4)
        if 0 <= s.style_index < len(s.styles):
            item = s.styles[s.style_index]
            box = col.box()
            box.label(text=f"Generate uses: {item.name}", icon='CHECKMARK')
            for clip in (item.clips.split(", ") if item.clips else []):
                _wrapped(box, clip, icon='FILE_MOVIE')
            if not item.clips:
                box.label(text="learnt from the neutral data" if item.name == "neutral" else "no example clips")
        if s.library_info:
            box = col.box()
            parts = s.library_info.split(", ")
            for k in range(0, len(parts), 2):
                box.label(text=", ".join(parts[k:k + 2]))


class VIEW3D_PT_locostyle_train(LocoStylePanel, bpy.types.Panel):
    bl_label = "Train"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        layout = self.layout
        col = _split(layout)
        col.prop(s, "quality")
        row = col.row(heading="Epochs")
        row.prop(s, "use_epochs", text="")
        sub = row.row()
        if s.use_epochs:
            sub.prop(s, "epochs", text="")
        else:
            sub.label(text="library default")
        if s.job_running or jobs.active("train"):
            col = layout.column()
            col.prop(s, "job_progress", text="Training", slider=True)
            for line in (s.job_message or "working...").split(" | "):
                _wrapped(col, line)
            col.label(text="Esc cancels", icon='CANCEL')
        elif s.job_message:
            _wrapped(layout.column(), s.job_message, icon='INFO')


class VIEW3D_PT_locostyle_train_library(LocoStylePanel, bpy.types.Panel):
    bl_label = "Train Library"
    bl_parent_id = "VIEW3D_PT_locostyle_train"

    def draw(self, context):
        s = context.scene.locostyle
        col = _split(self.layout)
        col.prop(s, "data_dir", text="Data")
        col.prop(s, "action")
        col.prop(s, "style_filter", text="Neutral")
        self.layout.operator("locostyle.train", icon='PLAY')


class VIEW3D_PT_locostyle_train_style(LocoStylePanel, bpy.types.Panel):
    bl_label = "Add Style"
    bl_parent_id = "VIEW3D_PT_locostyle_train"

    def draw(self, context):
        s = context.scene.locostyle
        col = _split(self.layout)
        col.prop(s, "new_style")
        col.prop(s, "style_examples")
        row = col.row(heading="Weight")
        row.prop(s, "use_style_weight", text="")
        sub = row.row()
        if s.use_style_weight:
            sub.prop(s, "style_weight", text="")
        else:
            sub.label(text="library default")
        self.layout.operator("locostyle.add_style", icon='ADD')


class VIEW3D_PT_locostyle_generate(LocoStylePanel, bpy.types.Panel):
    bl_label = "Generate"

    def draw(self, context):
        s = context.scene.locostyle
        layout = self.layout
        col = _split(layout)
        sub = col.column()
        sub.enabled = not s.use_crowd
        sub.prop(s, "style")
        col.prop(s, "count")
        col.prop(s, "use_duration", text="By Duration")
        col.prop(s, "duration" if s.use_duration else "steps")
        col.prop(s, "seed")
        col.prop(s, "layout")
        if s.layout == 'CURVE':
            col.prop(s, "curve")
            col.prop(s, "lanes")
        if s.layout == 'RANDOM':
            col.prop(s, "area")
        col.prop(s, "spacing")
        col.prop(s, "body")
        row = layout.row(align=True)
        row.scale_y = 1.3
        row.operator("locostyle.generate", text="Generate Crowd" if s.use_crowd else "Generate",
                     icon='COMMUNITY' if s.use_crowd else 'OUTLINER_OB_ARMATURE')
        from . import crowd

        shown = crowd.helpers_visible(context.view_layer)
        layout.operator("locostyle.helpers_toggle", text="Hide Helpers" if shown else "Show Helpers",
                        icon='HIDE_OFF' if shown else 'HIDE_ON')


class VIEW3D_PT_locostyle_crowd(LocoStylePanel, bpy.types.Panel):
    bl_label = "Crowd"
    bl_parent_id = "VIEW3D_PT_locostyle_generate"
    bl_options = {'DEFAULT_CLOSED'}

    def draw_header(self, context):
        self.layout.prop(context.scene.locostyle, "use_crowd", text="")

    def draw(self, context):
        s = context.scene.locostyle
        layout = self.layout
        layout.active = s.use_crowd
        row = layout.row()
        row.template_list("LOCOSTYLE_UL_mix", "", s, "mix", s, "mix_index", rows=3)
        side = row.column(align=True)
        side.operator("locostyle.mix_add", icon='ADD', text="")
        side.operator("locostyle.mix_remove", icon='REMOVE', text="")
        col = _split(layout)
        col.prop(s, "height_variation")
        col.prop(s, "time_offset_s")
        col.separator()
        col.label(text="Along curves:")
        col.row(heading="Curves").prop(s, "use_routes", text="As Routes")
        col.row(heading="Others").prop(s, "avoid", text="Avoid")
        if s.avoid:
            col.prop(s, "radius", text="Space")
        col.row(heading="Speed").prop(s, "use_speed", text="Range")
        sub = col.column(align=True)
        sub.enabled = s.use_speed
        sub.prop(s, "speed_min", text="Min")
        sub.prop(s, "speed_max", text="Max")
        col.prop(s, "ground")
        col.prop_search(s, "change_style", s, "styles", text="Then Style")
        sub = col.column()
        sub.enabled = bool(s.change_style)
        sub.prop(s, "change_after", text="After")


class VIEW3D_PT_locostyle_generate_bake(LocoStylePanel, bpy.types.Panel):
    bl_label = "Bake"
    bl_parent_id = "VIEW3D_PT_locostyle_generate"
    bl_options = {'DEFAULT_CLOSED'}

    def draw_header(self, context):
        self.layout.prop(context.scene.locostyle, "bake_after", text="")

    def draw(self, context):
        s = context.scene.locostyle
        col = _split(self.layout)
        col.row(heading="Keys").prop(s, "use_key_reduction", text="Reduce")
        row = col.row()
        row.enabled = s.use_key_reduction
        row.prop(s, "key_tolerance_mm", text="Tolerance")
        row.label(text="mm")
        col.row(heading="Helpers").prop(s, "remove_drivers", text="Delete")


class VIEW3D_PT_locostyle_armature(LocoStylePanel, bpy.types.Panel):
    bl_label = "Own Armature"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        layout = self.layout
        col = _split(layout)
        col.prop(s, "target")
        col.prop(s, "preset")
        layout.operator("locostyle.bone_map_fill", text="Match Bones", icon='BONE_DATA')
        layout.template_list("LOCOSTYLE_UL_bone_map", "", s, "bone_map", s, "bone_map_index", rows=5)
        layout.operator("locostyle.apply_to_armature", icon='ARMATURE_DATA')


class VIEW3D_PT_locostyle_bake(LocoStylePanel, bpy.types.Panel):
    bl_label = "Bake and Export"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        s = context.scene.locostyle
        col = self.layout.column()
        op = col.operator("locostyle.bake", text="Bake Selected", icon='REC')
        op.remove_drivers = s.remove_drivers
        op.key_tolerance = s.key_tolerance_m()
        col.label(text="with Generate > Bake settings", icon='INFO')
        row = col.row(align=True)
        row.operator("locostyle.export_bvh", text="BVH", icon='EXPORT')
        row.operator("locostyle.export_fbx", text="FBX", icon='EXPORT')


CLASSES = (
    LOCOSTYLE_UL_styles, LOCOSTYLE_UL_mix, LOCOSTYLE_UL_bone_map,
    VIEW3D_PT_locostyle_library, VIEW3D_PT_locostyle_train, VIEW3D_PT_locostyle_train_library,
    VIEW3D_PT_locostyle_train_style, VIEW3D_PT_locostyle_generate, VIEW3D_PT_locostyle_crowd,
    VIEW3D_PT_locostyle_generate_bake, VIEW3D_PT_locostyle_armature, VIEW3D_PT_locostyle_bake,
)
