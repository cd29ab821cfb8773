"""The Blender layer of LocoStyle: import, characters, crowds, bake, export, panels.

It only calls the Python core (``locostyle.bvh``, ``library``, ``training``,
``synthesis``, ``export``); nothing of the method is re-implemented here.

Scripting API::

    import locostyle.blender as lsb
    rigs = lsb.generate(library="styles.lsl", style="proud", count=20, layout="GRID",
                        seed=1, steps=12)          # -> list of armature objects

Batch: ``blender -b --python-expr "import bpy; bpy.ops.locostyle.batch()" -- ...``
(see ``batch.py``).  Version differences between Blender 3.4 and 5.x live in ``compat.py``.
"""
from __future__ import annotations

from typing import Sequence

import bpy
from bpy.app.handlers import persistent

__all__ = ["register", "unregister", "generate", "import_bvh"]

_registered: list = []


def _menu_import(self, context):
    from .operators import menu_import

    menu_import(self, context)


@persistent
def _on_load_post(_dummy) -> None:
    """After a .blend is opened, refresh the style list from its library file."""
    from . import library_load

    for scene in bpy.data.scenes:
        settings = getattr(scene, "locostyle", None)
        if settings is not None and settings.library_path:
            library_load.start(settings, settings.library_path)


def register() -> None:
    """Register the add-on's classes, scene properties, import menu entry and handler."""
    from . import batch, operators, panels, properties

    if _registered:
        return
    properties.register()
    for cls in (*operators.CLASSES, *batch.CLASSES, *panels.CLASSES):
        bpy.utils.register_class(cls)
        _registered.append(cls)
    from . import panel_farm  # the render farm (issue 14): its own settings, operators, panel

    panel_farm.register()
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)
    bpy.app.handlers.load_post.append(_on_load_post)


def unregister() -> None:
    """Remove everything ``register()`` added; cancel running jobs; forget libraries."""
    from . import crowd, jobs, library_load, properties

    library_load.cancel()
    jobs.cancel_all()
    crowd.forget_libraries()
    if _on_load_post in bpy.app.handlers.load_post:
        bpy.app.handlers.load_post.remove(_on_load_post)
    try:
        bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
    except ValueError:
        pass
    from . import panel_farm

    panel_farm.unregister()
    for cls in reversed(_registered):
        if getattr(cls, "is_registered", False):
            bpy.utils.unregister_class(cls)
    _registered.clear()
    properties.unregister()


def import_bvh(path: str, as_empties: bool = False, scale: float = 0.01, **kwargs) -> bpy.types.Object:
    """Import a BVH file with the C reader: an animated armature (or joint empties)."""
    from . import importer

    return importer.import_file(path, as_empties=as_empties, scale=scale, **kwargs)


def _route_name(route) -> str:
    """A route as ``CrowdSettings.routes`` holds it: a curve's name, or "START>...>GOAL"."""
    if isinstance(route, bpy.types.Object):
        return route.name
    if isinstance(route, (list, tuple)):
        if len(route) < 2:
            raise ValueError(f"a route of objects needs a start and a goal, got {route!r}")
        return ">".join(o.name if isinstance(o, bpy.types.Object) else str(o) for o in route)
    return str(route)


def generate(library=None, style: str | Sequence = "neutral", count: int = 1, layout: str = "LINE",
             seed: int = 0, steps: int = 10, spacing: float = 1.5, duration: float = 0.0,
             curve: bpy.types.Object | str | None = None, area: tuple[float, float] = (10.0, 10.0),
             time_offset: int = 0, variation: float = 0.0, lanes: int = 0, body: bool = True, bake: bool = True,
             remove_drivers: bool = False, key_tolerance: float = 0.0, action: str = "walk", frame_start: int = 1, name: str = "LS",
             collection: bpy.types.Collection | None = None, motion_source=None, skeleton=None,
             progress=None, avoid: bool = False, radius: float = 0.35,
             speed: tuple[float, float] | None = None,
             ground: bpy.types.Object | str | None = None,
             routes: Sequence | None = None,
             style_changes: Sequence = ()) -> list[bpy.types.Object]:
    """Generate ``count`` characters and return their armature objects.

    library: a path to a library file or a loaded ``locostyle.library.Library``.
    style: a style name, or a mix ``[(style, weight), ...]`` / ``{style: weight}``.
    layout: 'LINE', 'GRID', 'RANDOM' (in ``area``) or 'CURVE': the characters walk along
    ``curve`` (a curve object or its name), each on its own copy of the path shifted
    sideways (``lanes`` side by side, 0 = automatic, ``spacing`` apart; more rows follow
    ``spacing`` behind); the path's length decides how long they walk.
    steps: walk steps per character (or ``duration`` in seconds when > 0).
    bake: bake to actions with LocoStyle's fast bake; ``remove_drivers`` then deletes
    the joint empties and constraints; ``key_tolerance`` (metres, e.g. 0.001) > 0 bakes
    reduced Bezier keys that keep every joint within it of the per-frame bake (0: a key
    on every frame).
    avoid: along a curve, plan the characters together so that none walks through another
    (reciprocal avoidance, ``locostyle.agents``), ``radius`` metres of personal space each;
    speed: (min, max) walking speeds in m/s, one drawn per character (within its style's
    range: ``locostyle.synthesis.speed_range``); ground: a mesh object (or its name) the
    characters walk on, their planted feet on its surface (along a curve); routes: curve
    objects (or names), or sequences of objects (start and goal empties, with any waypoints
    between: ``(start, goal)``; or their names joined by '>', "Start>Goal"): ``count``
    characters walk each one, on its lanes, all of them
    planned together with ``avoid`` (crossing streams, head-on corridors); style_changes:
    ``[(metres, style), ...]``: along a curve every character changes to that style once it
    has walked so far (for example neutral, then tired after 20 m), blended over a step.
    motion_source/skeleton: instead of a library, a callable ``(style, seed, steps) ->
    (positions (F, 21, 3) metres Y up, frame_time)`` and the skeleton it uses; one that
    also takes ``path=`` ((N, 2) ground points x, z in the core's axes) walks along the
    curve, others are only placed along it, facing along its tangent.
    """
    from . import crowd

    if motion_source is None:
        if library is None:
            raise ValueError("generate() needs library=... (a library file or Library) or a motion_source")
        lib = crowd.load_library(library) if isinstance(library, (str, bytes)) or hasattr(library, "__fspath__") \
            else library
        if isinstance(style, str):
            lib.check_style(style)
        ground_obj = bpy.data.objects.get(ground) if isinstance(ground, str) else ground
        if isinstance(ground, str) and ground_obj is None:
            raise ValueError(f"ground: no object named {ground!r}")
        motion_source = crowd.library_source(
            lib, action, ground=crowd.ground_function(ground_obj) if ground_obj is not None else None)
        skeleton = skeleton or lib.skeleton
    elif skeleton is None:
        from types import SimpleNamespace

        from .. import skeleton as sk

        skeleton = SimpleNamespace(joint_names=list(sk.CANONICAL_JOINTS), parents=sk.CANONICAL_PARENTS)
    if isinstance(style, str):
        styles = [(style, 1.0)]
    elif isinstance(style, dict):
        styles = list(style.items())
    else:
        styles = [(s, 1.0) if isinstance(s, str) else (s[0], float(s[1])) for s in style]
    curve_name = curve.name if isinstance(curve, bpy.types.Object) else curve
    settings = crowd.CrowdSettings(styles=styles, count=count, steps=steps, duration=duration, seed=seed,
                                   layout=layout, spacing=spacing, area=tuple(area), curve=curve_name,
                                   frame_start=frame_start, time_offset=time_offset, variation=variation, lanes=lanes,
                                   body=body, bake=bake, remove_drivers=remove_drivers,
                                   key_tolerance=key_tolerance, name=name,
                                   avoid=avoid, radius=radius,
                                   speed=tuple(speed) if speed is not None else None,
                                   routes=[_route_name(r) for r in (routes or [])],
                                   style_changes=[(float(m), str(st)) for m, st in style_changes])
    characters = crowd.build_crowd(skeleton, motion_source, settings, collection, progress)
    return [bpy.data.objects[c.armature] for c in characters]
