"""Drive the panel's "Train" and "Add style" in a real Blender UI (not headless).

Run by tests/test_ui_blender.py under a virtual X server::

    PYTHONPATH=addon xvfb-run -a -s "-screen 0 1024x640x24" blender --factory-startup \
        --enable-event-simulate --python-use-system-env --python tests/blender_ui/ui_jobs.py -- OUT.json [SHOT_DIR]

Everything happens in ``bpy.app.timers`` callbacks of the live session (they fire only
when Blender has a window): open the LocoStyle sidebar tab, press Train / Add style
through ``bpy.ops.locostyle.*('INVOKE_DEFAULT')`` with the sidebar as context, count the
main thread's timer ticks while the worker trains (Blender stays responsive), record
what the Train panel draws, inject a real Esc with ``Window.event_simulate`` and check
the job stops, the library file is untouched and no temporary file remains; then train
and add a style to completion and load the library through the core.

Facts go to OUT.json; the pytest side asserts on them.  Exit status: 0 when every
phase ran, 1 on an error (the JSON says which), 2 when the watchdog fired.
"""
import faulthandler
import hashlib
import json
import os
import shutil
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parent.parent.parent
SAMPLES = ROOT / "samples" / "bvh"
ARGS = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
OUT = Path(ARGS[0]) if ARGS else Path(tempfile.gettempdir()) / "locostyle_ui.json"
SHOTS = Path(ARGS[1]) if len(ARGS) > 1 else None
TICK = 0.01           # the driver's timer interval (s): its ticks measure the main thread
WATCHDOG = 150.0      # s: give up and exit 2
LONG_EPOCHS = 3000    # a job that would run for many seconds (cancelled long before)

RESULT = {"ok": False, "error": "", "phases": {}, "blender": bpy.app.version_string,
          "background": bpy.app.background}
TICKS = []            # perf_counter() of every driver tick
DRAWS = []            # (time, job_running, job_progress, job_message) per Train panel draw
T0 = time.perf_counter()


def _log(message: str) -> None:
    """One line on stderr (the test shows the tail of the output on a failure)."""
    sys.stderr.write(f"UITEST {time.perf_counter() - T0:7.2f} {message}\n")
    sys.stderr.flush()


def _finish(status: int) -> None:
    RESULT["runtime_s"] = round(time.perf_counter() - T0, 3)
    OUT.write_text(json.dumps(RESULT, indent=1))
    sys.stdout.flush()
    if RESULT.get("work"):
        shutil.rmtree(RESULT["work"], ignore_errors=True)
    shutil.rmtree(bpy.app.tempdir, ignore_errors=True)  # Blender's session folder (os._exit skips it)
    os._exit(status)  # no quit.blend, no preferences written; the status reaches the caller


def _spy_train_panel() -> None:
    """Record every draw of the Train panel (what it shows) and have it open by default.

    The panel is registered as it is except for DEFAULT_CLOSED (a click on its header in
    the real UI); its draw() is the add-on's own, wrapped to note the values it draws."""
    from locostyle.blender import panels

    cls = panels.VIEW3D_PT_locostyle_train
    cls.bl_options = set()
    original = cls.draw

    def draw(self, context):
        s = context.scene.locostyle
        DRAWS.append((time.perf_counter(), bool(s.job_running), float(s.job_progress), s.job_message))
        return original(self, context)

    cls.draw = draw


def _view3d():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == 'VIEW_3D')
    region = next(r for r in area.regions if r.type == 'UI')
    return window, area, region


def _press(operator: str) -> set:
    """Press a button of the sidebar: the operator invoked as from the UI.

    A timer's context already has the window (all the operator needs).  No context
    override here: Blender 3.4 crashes when ``bpy.ops`` runs under ``temp_override``
    while any other Python thread runs (it reads the override without the GIL)."""
    assert bpy.context.window is not None
    return getattr(bpy.ops.locostyle, operator)('INVOKE_DEFAULT')


def _shot(name: str) -> None:
    """A screenshot of the window into SHOT_DIR (debugging aid; no context override)."""
    if SHOTS is not None:
        bpy.ops.screen.screenshot(filepath=str(SHOTS / f"{name}.png"))


def _digest(path: Path):
    return hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None


def _wait(cond, timeout: float, what: str):
    """Generator: yield (one driver tick) until cond() holds."""
    deadline = time.perf_counter() + timeout
    while not cond():
        if time.perf_counter() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        yield


def _sleep(seconds: float):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        yield


def _main_thread_stats(t_start: float, t_end: float) -> dict:
    ticks = [t for t in TICKS if t_start <= t <= t_end]
    gaps = [b - a for a, b in zip(ticks, ticks[1:])]
    return {"ticks": len(ticks), "seconds": round(t_end - t_start, 3),
            "ticks_per_s": round(len(ticks) / max(t_end - t_start, 1e-9), 1),
            "max_gap_s": round(max(gaps), 3) if gaps else None}


def _draws(t_start: float, t_end: float) -> dict:
    seen = [d for d in DRAWS if t_start <= d[0] <= t_end]
    running = [d for d in seen if d[1]]
    return {"draws": len(seen), "running_draws": len(running),
            "progress_drawn": [round(d[2], 4) for d in running][-50:],
            "max_progress_drawn": max((d[2] for d in running), default=0.0),
            "messages_drawn": list(dict.fromkeys(d[3] for d in running))[-3:]}


def _job_threads() -> list:
    return [t.name for t in threading.enumerate() if t.name.startswith("locostyle-")]


def _listing(folder: Path) -> list:
    return sorted(p.name for p in folder.iterdir())


def _run_job(operator: str, settings, cancel_after: float | None, lib: Path, ready):
    """Press ``operator``; optionally press Esc ``cancel_after`` seconds after ``ready()``
    first holds; wait for the job to end.  Returns the facts of the run."""
    from locostyle.blender import jobs

    window, _, _ = _view3d()
    before = _digest(lib)
    _log(f"press {operator}, cancel after {cancel_after}")
    t_start = time.perf_counter()
    returned = _press(operator)
    facts = {"returned": sorted(returned), "library_before": before is not None}
    yield from _wait(lambda: jobs.active("train") is not None or not settings.job_running, 5.0, "the job to start")
    facts["ran_in_thread"] = _job_threads()
    if cancel_after is not None:
        yield from _wait(ready, 30.0, "progress from the job")
        facts["ready_after_s"] = round(time.perf_counter() - t_start, 3)
        facts["second_press"] = sorted(_press(operator))  # refused while one runs
        yield from _sleep(cancel_after)
        _shot(f"{operator}_running")
        facts["message_before_esc"] = settings.job_message
        facts["running_at_esc"] = jobs.active("train") is not None and settings.job_running
        _log(f"esc at {settings.job_message}")
        t_esc = time.perf_counter()
        window.event_simulate('ESC', 'PRESS')
        window.event_simulate('ESC', 'RELEASE')
        yield from _wait(lambda: jobs.active("train") is None and not settings.job_running, 15.0,
                         "the job to stop after Esc")
        t_end = time.perf_counter()
        facts["cancel_latency_s"] = round(t_end - t_esc, 3)
    else:
        yield from _wait(lambda: jobs.active("train") is None and not settings.job_running, 90.0,
                         "the job to finish")
        t_end = time.perf_counter()
    _log(f"ended: {settings.job_message}")
    yield from _sleep(0.3)  # let the panel redraw the final status
    _shot(f"{operator}_{'cancelled' if cancel_after is not None else 'done'}")
    facts.update(job_seconds=round(t_end - t_start, 3), main_thread=_main_thread_stats(t_start, t_end),
                 panel=_draws(t_start, t_end), final_draws=_draws(t_end, time.perf_counter()),
                 final_message=settings.job_message, final_progress=round(settings.job_progress, 4),
                 job_running=settings.job_running, threads_after=_job_threads(),
                 library_unchanged=_digest(lib) == before, library_exists=lib.is_file(),
                 folder=_listing(lib.parent), styles=[st.name for st in settings.styles])
    return facts


def _scenario():
    import locostyle
    from locostyle import library
    from locostyle.blender import jobs

    work = Path(tempfile.mkdtemp(prefix="locostyle_ui_"))
    RESULT["work"] = str(work)
    neutral, examples, libdir = work / "neutral", work / "proud", work / "lib"
    for folder in (neutral, examples, libdir):
        folder.mkdir()
    for f in sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[:6]:
        shutil.copy(f, neutral)
    for f in sorted(SAMPLES.glob("*_walk_proud_*.bvh")):
        shutil.copy(f, examples)
    lib = libdir / "ui.lsl"

    # the sidebar, on the LocoStyle tab: chosen through the region where Blender allows it
    # (4.2+), else by the mouse (3.x: the wheel over the tab strip cycles the tabs; 4.x
    # wants Ctrl+wheel there)
    from locostyle.blender import compat

    window, area, region = _view3d()
    area.spaces.active.show_region_ui = True
    yield from _sleep(0.3)
    window, area, region = _view3d()
    RESULT["sidebar_tab_by"] = "region" if compat.set_sidebar_tab(region, "LocoStyle") else "mouse wheel"
    region.tag_redraw()
    yield from _sleep(0.3)
    for _ in range(8):
        if DRAWS:
            break
        RESULT["sidebar_tab_by"] = "mouse wheel"
        x, y = region.x + region.width - 8, region.y + region.height - 30
        window.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
        window.event_simulate('WHEELDOWNMOUSE', 'PRESS', x=x, y=y)
        yield from _sleep(0.3)
    RESULT["sidebar_tab"] = bool(DRAWS)
    assert DRAWS, "the LocoStyle tab of the sidebar never drew the Train panel"
    # move the pointer over the viewport (where a user presses Esc)
    window.event_simulate('MOUSEMOVE', 'NOTHING', x=area.x + area.width // 3, y=area.y + area.height // 2)

    # the main thread's pace without a job: idle, then with the panel redrawn 4 times a second
    t = time.perf_counter()
    yield from _sleep(1.0)
    RESULT["idle"] = _main_thread_stats(t, time.perf_counter())
    t = time.perf_counter()
    for _ in range(4):
        area.tag_redraw()
        yield from _sleep(0.25)
    RESULT["idle_redrawing"] = _main_thread_stats(t, time.perf_counter())
    RESULT["context_window_in_timer"] = bpy.context.window is not None

    s = bpy.context.scene.locostyle
    s.data_dir, s.library_path, s.quality, s.style_filter = str(neutral), str(lib), 'TINY', "normal"
    s.new_style, s.style_examples = "proud", str(examples)
    started = lambda: s.job_progress > 0.02 and "epoch" in s.job_message  # noqa: E731

    s.epochs = LONG_EPOCHS
    RESULT["phases"]["train_cancel_new"] = yield from _run_job("train", s, 1.5, lib, started)
    # the paper's network sizes: the C core does the work with the GIL released
    s.quality, s.epochs = 'FAST', 0
    RESULT["phases"]["train_cancel_fast"] = yield from _run_job("train", s, 1.5, lib, started)
    s.quality = 'TINY'
    RESULT["phases"]["train_done"] = done = yield from _run_job("train", s, None, lib, None)
    loaded = library.Library.load(str(lib))
    done["loaded_styles"] = list(loaded.styles)
    s.epochs = LONG_EPOCHS
    RESULT["phases"]["train_cancel_existing"] = yield from _run_job("train", s, 1.0, lib, started)
    RESULT["phases"]["add_style_cancel"] = yield from _run_job(
        "add_style", s, 1.0, lib, lambda: "cvae" in s.job_message and "epoch" in s.job_message)
    s.epochs = 0
    RESULT["phases"]["add_style_done"] = added = yield from _run_job("add_style", s, None, lib, None)
    added["loaded_styles"] = list(library.Library.load(str(lib)).styles)

    # a script calling the operator where the context has no window (Blender 3.4 crashes
    # when a modal handler is added there): the work runs inline instead (no other
    # Python thread runs now, so the override is safe)
    # Generate (the core's synthesis, bpy.ops.object.mode_set, the bake) on the main thread
    # while the worker trains: both run the C core at once
    _log("generate while training")
    s.epochs, s.count, s.steps, s.style = LONG_EPOCHS, 2, 4, "proud"
    before = _digest(lib)
    assert _press("train") == {'RUNNING_MODAL'}
    yield from _wait(started, 30.0, "progress from the job")
    generated = []
    for _ in range(2):
        t = time.perf_counter()
        generated.append((sorted(bpy.ops.locostyle.generate()), round(time.perf_counter() - t, 3)))
        yield from _sleep(0.2)
    running = jobs.active("train") is not None
    window.event_simulate('ESC', 'PRESS')
    window.event_simulate('ESC', 'RELEASE')
    yield from _wait(lambda: jobs.active("train") is None and not s.job_running, 15.0, "the job to stop")
    RESULT["phases"]["generate_while_training"] = {
        "generated": generated, "running_throughout": running, "final_message": s.job_message,
        "armatures": len([o for o in bpy.data.objects if o.type == 'ARMATURE']),
        "baked": len([o for o in bpy.data.objects if o.type == 'ARMATURE' and o.animation_data
                      and o.animation_data.action]),
        "library_unchanged": _digest(lib) == before, "folder": _listing(libdir)}
    s.epochs = 0

    _log("add_style with no window in the context")
    t = time.perf_counter()
    s.new_style = "proud2"
    with bpy.context.temp_override(window=None):
        returned = bpy.ops.locostyle.add_style()
    RESULT["phases"]["no_window_context"] = {
        "returned": sorted(returned), "seconds": round(time.perf_counter() - t, 3),
        "job_running": s.job_running, "threads_after": _job_threads(), "final_message": s.job_message,
        "loaded_styles": list(library.Library.load(str(lib)).styles)}

    # opening a file while training: Blender drops the modal handler (calls cancel()),
    # which must stop the worker; the library stays as it was
    _log("open a file while training")
    s.epochs = LONG_EPOCHS
    before = _digest(lib)
    assert _press("train") == {'RUNNING_MODAL'}
    yield from _wait(started, 30.0, "progress from the job")
    t = time.perf_counter()
    bpy.ops.wm.read_homefile(use_empty=True)
    yield from _wait(lambda: not _job_threads() and jobs.active("train") is None, 15.0,
                     "the worker to stop after a file was opened")
    RESULT["phases"]["file_opened_while_training"] = {
        "stopped_after_s": round(time.perf_counter() - t, 3), "library_unchanged": _digest(lib) == before,
        "folder": _listing(libdir)}

    locostyle.unregister()
    RESULT["unregistered"] = not hasattr(bpy.types.Scene, "locostyle")


def main() -> None:
    faulthandler.enable(all_threads=True)  # a crash prints every thread's Python stack
    # a watchdog that needs neither the main loop nor the GIL: stacks, then exit
    faulthandler.dump_traceback_later(WATCHDOG + 15.0, exit=True)
    bpy.context.preferences.view.show_splash = False  # the splash would take the first Esc
    sys.path.insert(0, str(ROOT / "addon"))
    _spy_train_panel()
    import locostyle

    locostyle.register()
    scenario = _scenario()

    def tick():
        TICKS.append(time.perf_counter())
        if TICKS[-1] - T0 > WATCHDOG:
            RESULT["error"] = f"watchdog: still running after {WATCHDOG} s"
            _finish(2)
        try:
            next(scenario)
        except StopIteration:
            RESULT["ok"] = True
            _finish(0)
        except Exception:  # any failure ends the run with its traceback in the JSON
            RESULT["error"] = traceback.format_exc()
            _finish(1)
        return TICK

    # persistent: the scenario opens a file, which drops the other timers
    bpy.app.timers.register(tick, first_interval=0.5, persistent=True)


main()
