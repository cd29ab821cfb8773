"""LocoStyle: stylistic locomotion from a neutral motion database and a few style examples.

This folder is both an importable Python package (``PYTHONPATH=addon python3 -c
'import locostyle'``) and the Blender add-on.  The core modules never import
``bpy``; the Blender layer lives in ``locostyle.blender`` and is only imported
by ``register()`` or by scripts running inside Blender.
"""

bl_info = {
    "name": "LocoStyle",
    "author": "LocoStyle developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "View3D > Sidebar > LocoStyle; File > Import > LocoStyle BVH",
    "description": "Learn stylistic walks and runs from examples and generate crowds",
    "category": "Animation",
}

__version__ = "0.1.0"

from ._native import BVHError, Cancelled, ModelError  # noqa: E402

__all__ = ["BVHError", "ModelError", "Cancelled", "register", "unregister"]


def register() -> None:
    """Blender entry point: register the add-on's classes, properties and menus."""
    from . import blender

    blender.register()


def unregister() -> None:
    """Blender entry point: remove everything register() added."""
    from . import blender

    blender.unregister()
