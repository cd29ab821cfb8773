"""Opening a library without freezing Blender.

``start(settings, path)`` (the Library field's update callback and *Open* call it)
reads the file in a worker thread (``jobs.Job``; the C reader releases the GIL) while
a ``bpy.app.timers`` callback, on the main thread, shows the progress in the Library
panel (estimated from the file's size and the reading speed measured so far) and
redraws the sidebar ten times a second; when the file is read it fills the style
list.  Headless Blender fires no timers: there the file is read inline.  A newer
``start`` supersedes a running one (its result is dropped).
"""
from __future__ import annotations

import os
import time

import bpy

from . import jobs

POLL_S = 0.1
_BYTES_PER_S = 80e6        # first guess of the reading speed (70 MB in 0.9 s on the CI machine)
_state: dict = {"job": None, "scene": None, "path": None, "t0": 0.0, "size": 0}


def _abspath(path: str) -> str:
    return os.path.abspath(bpy.path.abspath(str(path))) if path else ""


def _redraw_sidebars() -> None:
    """Redraw the 3D Views' sidebars only (redrawing the whole area would render the
    viewport too: with a software renderer on a busy machine that alone takes seconds)."""
    wm = bpy.context.window_manager
    for window in wm.windows if wm else []:
        for area in window.screen.areas:
            if area.type == 'VIEW_3D':
                for region in area.regions:
                    if region.type == 'UI':
                        region.tag_redraw()


def _apply(settings, path: str, lib) -> None:
    from . import crowd, operators

    crowd.remember_library(path, lib)
    operators.refresh_styles(settings, lib)
    settings.library_message = f"opened {os.path.basename(path)}: {len(lib.styles)} styles"


def _fail(settings, path: str, exc: BaseException) -> None:
    settings.styles.clear()
    settings.library_info = ""
    settings.library_message = f"cannot open {os.path.basename(path)}: {exc}"


def busy() -> bool:
    """Whether a library is being read right now."""
    job = _state["job"]
    return job is not None and not job.done


def start(settings, path: str) -> str:
    """Open the library at ``path`` into ``settings`` (scene.locostyle): in a worker
    thread with a window, inline headless.  Returns 'RUNNING', 'FINISHED', 'MISSING'
    (no file there yet: a new library to train) or 'FAILED'."""
    from .. import library

    full = _abspath(path)
    if not full or not os.path.isfile(full):
        settings.library_loading = False
        settings.styles.clear()
        settings.library_info = ""
        settings.library_message = "no library file there yet: train one to create it" if full else ""
        return 'MISSING'
    scene = settings.id_data
    if bpy.app.background or not bpy.context.window_manager or not bpy.context.window_manager.windows:
        settings.library_loading = False
        try:
            from . import crowd

            _apply(settings, full, crowd.load_library(full))
        except (OSError, ValueError) as exc:
            _fail(settings, full, exc)
            return 'FAILED'
        return 'FINISHED'
    if _state["job"] is not None:
        _state["job"].cancel()   # its result will be dropped
    job = jobs.Job("load", lambda progress: library.Library.load(full))
    _state.update(job=job, scene=scene.name, path=full, t0=time.perf_counter(), size=os.path.getsize(full))
    settings.library_loading, settings.library_progress = True, 0.0
    settings.library_message = f"opening {os.path.basename(full)} ({_state['size'] / 1e6:.0f} MB)..."
    job.start()
    if not bpy.app.timers.is_registered(_poll):
        bpy.app.timers.register(_poll, first_interval=POLL_S)
    return 'RUNNING'


def _poll():
    """Timer: progress while the worker reads, the style list when it is done."""
    global _BYTES_PER_S
    job = _state["job"]
    scene = bpy.data.scenes.get(_state["scene"] or "")
    settings = getattr(scene, "locostyle", None)
    if job is None or settings is None:
        _state["job"] = None
        return None
    elapsed = time.perf_counter() - _state["t0"]
    if not job.done:
        expected = max(_state["size"] / _BYTES_PER_S, 0.1)
        settings.library_progress = min(0.95, elapsed / expected)
        settings.library_message = (f"opening {os.path.basename(_state['path'])} ({_state['size'] / 1e6:.0f} MB): "
                                    f"{elapsed:.1f} s of about {expected:.0f} s")
        _redraw_sidebars()
        return POLL_S
    _state["job"] = None
    settings.library_loading = False
    settings.library_progress = 1.0
    if job.error is not None:
        _fail(settings, _state["path"], job.error)
    elif _abspath(settings.library_path) == _state["path"]:
        if elapsed > 0.5 and _state["size"] > 20e6:
            _BYTES_PER_S = _state["size"] / elapsed
        _apply(settings, _state["path"], job.result)
    _redraw_sidebars()
    return None


def cancel() -> None:
    """Forget a running load (on unregister)."""
    if _state["job"] is not None:
        _state["job"].cancel()
    _state["job"] = None
    if bpy.app.timers.is_registered(_poll):
        bpy.app.timers.unregister(_poll)
