"""Every difference between the Blender versions LocoStyle supports, in one place.

Supported: Blender 3.4 to 5.x (tested on 3.4, 4.3 and 5.2).  The rest of the add-on
calls these helpers and never looks at ``bpy.app.version`` itself.

- **Actions.**  Up to 4.3 an action owns its F-Curves (``Action.fcurves``,
  ``Action.groups``, ``Action.id_root``).  4.4 introduced layered ("slotted") actions:
  the curves live in a *channelbag* of a keyframe strip of a layer, one per *slot*, and
  the ID using the action names the slot it reads (``AnimData.action_slot``).  4.4 and
  4.5 keep the old attributes as a proxy for the first slot; 5.0 removed them.  Where
  slots exist LocoStyle always uses them: one layer, one keyframe strip, one slot per
  action (named after the ID it animates), one group per bone.
- **Render engines.**  EEVEE is ``BLENDER_EEVEE`` in 3.x and again from 5.0, and
  ``BLENDER_EEVEE_NEXT`` in 4.2 to 4.5.
- **Module name.**  Installed as a legacy add-on (or run from a checkout) the package is
  ``locostyle``; installed as a 4.2+ extension it is ``bl_ext.<repository>.locostyle``.
  The code only uses relative imports; ``addon_module()`` gives the name when it is needed.
- **Sidebar tabs.**  From 4.2 the region's ``active_panel_category`` selects a tab
  (``set_sidebar_tab``); in 3.x only the mouse does (Ctrl+wheel over the sidebar).
"""
from __future__ import annotations

from typing import Iterator

import bpy

# Layered actions (slots, layers, strips, channelbags) as released in Blender 4.4.  (Some
# 4.3 builds carry an experimental draft with another API, and still Action.fcurves:
# they take the classic path.)
LAYERED_ACTIONS = ("slots" in bpy.types.Action.bl_rna.properties
                   and hasattr(bpy.types, "ActionKeyframeStrip")
                   and "channelbag" in bpy.types.ActionKeyframeStrip.bl_rna.functions)

_ENGINES = {"WORKBENCH": ("BLENDER_WORKBENCH",), "CYCLES": ("CYCLES",),
            # the first name this Blender knows wins
            "EEVEE": ("BLENDER_EEVEE_NEXT", "BLENDER_EEVEE")}


def addon_module() -> str:
    """The add-on's top-level module name: ``locostyle`` (legacy add-on, checkout) or
    ``bl_ext.<repository>.locostyle`` (extension)."""
    return __name__.rsplit(".", 2)[0]


# ---------------------------------------------------------------- render engines

def render_engine_id(engine: str, scene: bpy.types.Scene | None = None) -> str:
    """Blender's identifier for 'WORKBENCH', 'EEVEE' or 'CYCLES' in this version (the
    first of its names the scene's render settings accept).

    Raises ValueError naming the engine when this Blender has none of its names."""
    key = engine.upper()
    if key not in _ENGINES:
        raise ValueError(f"unknown render engine '{engine}' (expected one of {', '.join(_ENGINES)})")
    render = (scene or bpy.context.scene).render
    previous = render.engine
    try:
        for name in _ENGINES[key]:
            try:
                render.engine = name
            except TypeError:  # not an engine of this Blender
                continue
            return render.engine
    finally:
        render.engine = previous
    raise ValueError(f"this Blender ({bpy.app.version_string}) has no {key} render engine "
                     f"(looked for {', '.join(_ENGINES[key])})")


# ---------------------------------------------------------------- actions

def id_type(owner: bpy.types.ID) -> str:
    """The ID type of ``owner`` as Blender's enums name it ('OBJECT', 'MATERIAL'...):
    ``ID.id_type`` where it exists, else its RNA type (the direct subclass of ID)."""
    kind = getattr(owner, "id_type", None)
    if kind:
        return kind
    rna = owner.bl_rna
    while rna.base is not None and rna.base.identifier != "ID":
        rna = rna.base
    return rna.identifier.upper()


def new_action(name: str, owner: bpy.types.ID) -> bpy.types.Action:
    """A fresh, empty action meant for ``owner`` (not assigned to it: see
    ``assign_action``).  With layered actions it has one slot for ``owner`` and the
    layer, strip and channelbag that hold the slot's curves."""
    action = bpy.data.actions.new(name)
    if LAYERED_ACTIONS:
        slot = action.slots.new(id_type=id_type(owner), name=owner.name)
        layer = action.layers.new("Layer")
        strip = layer.strips.new(type='KEYFRAME')
        strip.channelbags.new(slot)
    else:
        action.id_root = id_type(owner)
    return action


def assign_action(owner: bpy.types.ID, action: bpy.types.Action | None) -> None:
    """Make ``owner`` play ``action`` (None clears it), creating its animation data;
    with layered actions the action's slot for ``owner``'s type is selected."""
    if owner.animation_data is None:
        if action is None:
            return
        owner.animation_data_create()
    owner.animation_data.action = action
    if action is not None and LAYERED_ACTIONS:
        slot = _slot_for(action, id_type(owner))
        if slot is not None and owner.animation_data.action_slot != slot:
            owner.animation_data.action_slot = slot


def _slot_for(action: bpy.types.Action, kind: str | None = None):
    """The action's first slot usable by an ID of type ``kind`` (any slot when None)."""
    for slot in action.slots:
        if kind is None or slot.target_id_type in (kind, 'UNSPECIFIED'):
            return slot
    return None


def _channelbag(action: bpy.types.Action, create: bool = False):
    """The channelbag of the action's first slot in its first keyframe strip (layered
    actions), created with its slot, layer and strip when ``create``; None if absent."""
    slot = _slot_for(action)
    if slot is None:
        if not create:
            return None
        slot = action.slots.new(id_type='OBJECT', name=action.name)
    if not len(action.layers):
        if not create:
            return None
        action.layers.new("Layer")
    layer = action.layers[0]
    if not len(layer.strips):
        if not create:
            return None
        layer.strips.new(type='KEYFRAME')
    return layer.strips[0].channelbag(slot, ensure=create)


def fcurves(action: bpy.types.Action | None) -> list:
    """The F-Curves of ``action`` (of its first slot with layered actions), in order."""
    if action is None:
        return []
    if not LAYERED_ACTIONS:
        return list(action.fcurves)
    bag = _channelbag(action)
    return list(bag.fcurves) if bag is not None else []


def iter_fcurves(action: bpy.types.Action | None) -> Iterator[bpy.types.FCurve]:
    """Iterate over the F-Curves of ``action`` without building a list."""
    if action is None:
        return iter(())
    if not LAYERED_ACTIONS:
        return iter(action.fcurves)
    bag = _channelbag(action)
    return iter(bag.fcurves) if bag is not None else iter(())


def find_fcurve(action: bpy.types.Action, data_path: str, index: int = 0) -> bpy.types.FCurve | None:
    """The action's F-Curve for ``data_path[index]``, or None."""
    if not LAYERED_ACTIONS:
        return action.fcurves.find(data_path, index=index)
    bag = _channelbag(action)
    return bag.fcurves.find(data_path, index=index) if bag is not None else None


def new_fcurve(action: bpy.types.Action, data_path: str, index: int = 0, group: str = "") -> bpy.types.FCurve:
    """A new F-Curve for ``data_path[index]`` in ``action``, in the channel group
    ``group`` (created when missing; none when empty)."""
    if not LAYERED_ACTIONS:
        return action.fcurves.new(data_path, index=index, action_group=group)
    bag = _channelbag(action, create=True)
    fcurve = bag.fcurves.new(data_path, index=index)
    if group:
        grp = bag.groups.get(group)
        if grp is None:
            grp = bag.groups.new(group)
        fcurve.group = grp
    return fcurve


def action_of(owner: bpy.types.ID) -> bpy.types.Action | None:
    """The action ``owner`` plays, or None."""
    data = owner.animation_data
    return data.action if data is not None else None


# ---------------------------------------------------------------- user interface

def set_sidebar_tab(region: bpy.types.Region, category: str) -> bool:
    """Show the sidebar tab ``category`` in ``region`` where Blender lets a script do
    so (4.2+: ``Region.active_panel_category``); False where only the mouse can."""
    if not hasattr(region, "active_panel_category"):
        return False
    try:
        region.active_panel_category = category
    except (AttributeError, TypeError):  # read-only in this version
        return False
    return True
