"""The Blender layer of LocoStyle (operators, panels, properties); placeholder."""


def register() -> None:
    """Register the add-on's Blender classes."""


def unregister() -> None:
    """Unregister the add-on's Blender classes."""
