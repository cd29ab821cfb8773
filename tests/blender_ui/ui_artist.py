"""The add-on in a real Blender window, as an artist meets it.

Run by tests/test_ui_artist.py under a virtual X server::

    PYTHONPATH=addon xvfb-run -a -s "-screen 0 1600x1000x24" blender --factory-startup \
        --enable-event-simulate --python-use-system-env --python tests/blender_ui/ui_artist.py -- \
        OUT.json SHOT_DIR SMALL.lsl LARGE.lsl

In ``bpy.app.timers`` callbacks of the live session: open the LocoStyle sidebar tab at
its default width; click into the Library field, type the large library's path and
press Enter (real key events), and count the sidebar's redraws (a draw handler) and the
main thread's timer ticks while the worker reads it, against a baseline: the same edit
with a path where no library is (nothing opens); the same again with the viewport's
anti-aliasing off (see ``_judged_openings``); click the second row of the style
list and Generate; look at what the Dope Sheet and the Graph Editor list (their own
"select all channels" operator marks exactly the listed channels); take a screenshot
of every panel (each shown alone at the top of the tab, sub-panels open) cropped to
the sidebar into SHOT_DIR.  Facts go to OUT.json for the pytest side.
"""
import faulthandler
import json
import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

import bpy

ROOT = Path(__file__).resolve().parent.parent.parent
ARGS = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
OUT = Path(ARGS[0]) if ARGS else Path(tempfile.gettempdir()) / "locostyle_ui_artist.json"
SHOTS = Path(ARGS[1]) if len(ARGS) > 1 else Path(tempfile.gettempdir()) / "locostyle_ui_shots"
SMALL = ARGS[2] if len(ARGS) > 2 else ""
LARGE = ARGS[3] if len(ARGS) > 3 else ""
TICK = 0.01
WATCHDOG = 150.0
PANEL_GROUPS = {
    "library": ["VIEW3D_PT_locostyle_library"],
    "train": ["VIEW3D_PT_locostyle_train", "VIEW3D_PT_locostyle_train_library", "VIEW3D_PT_locostyle_train_style"],
    "generate": ["VIEW3D_PT_locostyle_generate", "VIEW3D_PT_locostyle_crowd", "VIEW3D_PT_locostyle_generate_bake"],
    "armature": ["VIEW3D_PT_locostyle_armature"],
    "bake_export": ["VIEW3D_PT_locostyle_bake"],
}

RESULT = {"ok": False, "error": "", "blender": bpy.app.version_string, "background": bpy.app.background}
TICKS: list = []
REDRAWS: list = []     # perf_counter() of every sidebar (UI region) redraw
VIEWPORT: list = []    # (start, seconds) of every 3D viewport (WINDOW region) draw
ADDON_MAIN: list = []  # (start, seconds) of the add-on's main-thread work: load polls, Library panel draws
DRAWN: set = set()     # panels drawn
ONLY = {"panels": None}
T0 = time.perf_counter()


def _log(message: str) -> None:
    sys.stderr.write(f"UIARTIST {time.perf_counter() - T0:7.2f} {message}\n")
    sys.stderr.flush()


def _finish(status: int) -> None:
    RESULT["runtime_s"] = round(time.perf_counter() - T0, 3)
    OUT.write_text(json.dumps(RESULT, indent=1))
    sys.stdout.flush()
    import shutil

    shutil.rmtree(bpy.app.tempdir, ignore_errors=True)
    os._exit(status)


def _prepare_panels() -> None:
    """Every panel open (a click on its header in the real UI) and shown only when
    its group is the one being photographed (a poll wrapper); draws are noted."""
    from locostyle.blender import panels

    for cls in panels.CLASSES:
        if not issubclass(cls, bpy.types.Panel):
            continue
        cls.bl_options = set(getattr(cls, "bl_options", set())) - {'DEFAULT_CLOSED'}
        name = cls.__name__
        cls.draw = _draw_for(name, cls.__dict__["draw"])

        cls.poll = _poll_for(name)


def _draw_for(name: str, original):
    """The panel's own draw, noting that it drew."""
    def draw(self, context):
        DRAWN.add(name)
        t = time.perf_counter()
        try:
            return original(self, context)
        finally:
            if name == "VIEW3D_PT_locostyle_library":
                ADDON_MAIN.append((t, time.perf_counter() - t))
    return draw


def _poll_for(name: str):
    """A panel poll (exactly two arguments, as Blender checks) that shows ``name`` only
    while its group is photographed."""
    def poll(cls, context):
        return ONLY["panels"] is None or name in ONLY["panels"]
    return classmethod(poll)


def _view3d():
    window = bpy.context.window_manager.windows[0]
    area = max((a for a in window.screen.areas if a.type == 'VIEW_3D'), key=lambda a: a.width * a.height)
    region = next(r for r in area.regions if r.type == 'UI')
    return window, area, region


def _sleep(seconds: float):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        yield


def _wait(cond, timeout: float, what: str):
    deadline = time.perf_counter() + timeout
    while not cond():
        if time.perf_counter() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        yield


def _show(group: str | None):
    ONLY["panels"] = None if group is None else set(PANEL_GROUPS[group])
    _, area, region = _view3d()
    region.tag_redraw()
    area.tag_redraw()
    yield from _sleep(0.4)


def _unit() -> float:
    """One UI unit (a button row) in pixels."""
    prefs = bpy.context.preferences.system
    return 20.0 * prefs.ui_scale * getattr(prefs, "pixel_size", 1.0)


def _click(window, x: int, y: int):
    window.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    yield from _sleep(0.05)
    window.event_simulate('LEFTMOUSE', 'PRESS', x=x, y=y)
    window.event_simulate('LEFTMOUSE', 'RELEASE', x=x, y=y)
    yield from _sleep(0.15)


_KEYS = {"/": "SLASH", ".": "PERIOD", "-": "MINUS", "_": "MINUS", " ": "SPACE", "\\": "BACK_SLASH",
         ":": "SEMI_COLON"}
_DIGITS = ["ZERO", "ONE", "TWO", "THREE", "FOUR", "FIVE", "SIX", "SEVEN", "EIGHT", "NINE"]


def _type(window, text: str) -> None:
    """Real key events, one per character (with its unicode, as a keyboard sends)."""
    for ch in text:
        if ch.isalpha():
            kind = ch.upper()
        elif ch.isdigit():
            kind = _DIGITS[int(ch)]
        else:
            kind = _KEYS[ch]
        shift = ch.isupper() or ch in "_:"
        window.event_simulate(kind, 'PRESS', unicode=ch, shift=shift)
        window.event_simulate(kind, 'RELEASE', shift=shift)


def _screenshot(name: str) -> dict:
    """The window as a PNG, cropped to the sidebar (and to the panels drawn in it)."""
    import numpy as np

    window, area, region = _view3d()
    full = SHOTS / f"_{name}_window.png"
    bpy.ops.screen.screenshot(filepath=str(full))
    img = bpy.data.images.load(str(full))
    w, h = img.size
    px = np.empty(w * h * 4, dtype=np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, 4)
    x0, y0 = region.x - window.x if hasattr(window, "x") else region.x, region.y
    crop = px[y0:y0 + region.height, x0:x0 + region.width].copy()
    # trim the empty rows below the panels (the region's own background colour)
    panels = crop[:, : int(crop.shape[1] * 0.8), :3]   # left of the tab strip
    background = panels[2, panels.shape[1] // 2]
    rows = np.flatnonzero(np.abs(panels - background).max(axis=(1, 2)) > 0.02)
    rows = rows[rows > 2]   # (the region's bottom border)
    if len(rows):
        crop = crop[max(0, rows[0] - 6):]
    out = bpy.data.images.new(f"shot_{name}", crop.shape[1], crop.shape[0], alpha=True)
    out.pixels.foreach_set(crop.ravel())
    out.filepath_raw = str(SHOTS / f"{name}.png")
    out.file_format = 'PNG'
    out.save()
    bpy.data.images.remove(img)
    bpy.data.images.remove(out)
    full.unlink()
    return {"file": f"{name}.png", "width": int(crop.shape[1]), "height": int(crop.shape[0]),
            "region_width": int(region.width)}


def _listed_channels(area_type: str) -> dict:
    """Which actions' F-Curves an editor lists: every F-Curve deselected, then the
    editor's own 'select all channels' run in it (it selects exactly what it lists)."""
    from locostyle.blender import compat

    window, _, _ = _view3d()
    area = max(window.screen.areas, key=lambda a: a.width * a.height if a.type != 'VIEW_3D' else 0)
    old_type = area.type
    area.type = area_type
    if area_type == 'DOPESHEET_EDITOR':
        area.spaces.active.mode = 'DOPESHEET'
    region = next(r for r in area.regions if r.type == 'WINDOW')
    owners = {}
    for obj in bpy.data.objects:
        action = compat.action_of(obj)
        if action is not None:
            owners.setdefault(action.name, []).append(obj.name)
            for fc in compat.fcurves(action):
                fc.select = False
    with bpy.context.temp_override(window=window, area=area, region=region):
        bpy.ops.anim.channels_select_all(action='SELECT')
    listed = {}
    for obj in bpy.data.objects:
        action = compat.action_of(obj)
        if action is not None:
            n = sum(1 for fc in compat.fcurves(action) if fc.select)
            if n:
                listed[obj.name] = n
    ads = area.spaces.active.dopesheet if hasattr(area.spaces.active, "dopesheet") else None
    filters = {"only_selected": bool(ads and ads.show_only_selected), "show_hidden": bool(ads and ads.show_hidden)}
    area.type = old_type
    return {"listed": listed, "filters": filters}


def _settle(quiet: float = 0.6, timeout: float = 15.0):
    """Wait until the 3D viewport has not drawn for ``quiet`` seconds (after a property
    edit Blender re-renders its anti-aliasing samples, one viewport frame each), so that
    every measurement starts from a quiet window."""
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        last = VIEWPORT[-1][0] + VIEWPORT[-1][1] if VIEWPORT else 0.0
        if time.perf_counter() - last >= quiet:
            return
        yield


def _pace(t0: float, t1: float) -> dict:
    """The main thread's pace in [t0, t1]: sidebar redraws, timer ticks, viewport frames
    and the add-on's own main-thread time."""
    ticks = [t for t in TICKS if t0 <= t <= t1]
    draws = [t for t in REDRAWS if t0 <= t <= t1]
    frames = [d for t, d in VIEWPORT if t0 <= t <= t1]
    bounded = [t0, *ticks, t1]       # a stall right after Enter or before the end counts too
    gaps = [b - a for a, b in zip(bounded, bounded[1:])]
    draw_gaps = [b - a for a, b in zip(draws, draws[1:])]
    span = max(t1 - t0, 1e-9)
    return {"seconds": round(t1 - t0, 3), "redraws": len(draws), "redraws_per_s": round(len(draws) / span, 1),
            "max_redraw_gap_s": round(max(draw_gaps), 3) if draw_gaps else None,
            "ticks_per_s": round(len(ticks) / span, 1), "max_tick_gap_s": round(max(gaps), 3) if gaps else None,
            "viewport_frames": len(frames), "viewport_s": round(sum(frames), 3),
            "addon_main_s": round(sum(d for t, d in ADDON_MAIN if t0 <= t <= t1), 4)}


def _type_path(path: str):
    """Click into the Library field, select what it holds, type ``path`` (real key
    events); returns the time Enter was pressed."""
    window, area, region = _view3d()
    u = _unit()
    top = region.y + region.height
    field_y = int(top - 1.2 * u - 4 - 0.5 * u - 6)   # header, margin, middle of the first row
    yield from _click(window, region.x + region.width // 2 - 10, field_y)
    window.event_simulate('A', 'PRESS', ctrl=True)    # select what the field holds
    window.event_simulate('A', 'RELEASE', ctrl=True)
    _type(window, path)
    yield from _sleep(0.1)
    yield from _settle()
    t_enter = time.perf_counter()
    window.event_simulate('RET', 'PRESS')
    window.event_simulate('RET', 'RELEASE')
    return t_enter


def _type_missing(path: str, seconds: float):
    """The baseline: the same edit of the Library field (a path where no library is, so
    nothing opens) with the sidebar tagged for redrawing 10 times a second, as the
    opening's timer does, for ``seconds`` after Enter; returns the time of Enter."""
    s = bpy.context.scene.locostyle
    t_enter = yield from _type_path(path)
    _, _, region = _view3d()
    last = 0.0
    while time.perf_counter() < t_enter + seconds:
        if time.perf_counter() - last >= 0.1:
            region.tag_redraw()
            last = time.perf_counter()
        yield
    assert s.library_path == path, f"the typed missing path did not reach the field ({s.library_path!r})"
    assert not s.library_loading and s.library_message.startswith("no library file"), s.library_message
    return t_enter


def _type_and_open(path: str):
    """Type ``path`` into the Library field and press Enter; measure the sidebar's
    redraws and the main thread's ticks until the library is open."""
    s = bpy.context.scene.locostyle
    t_enter = yield from _type_path(path)
    yield from _wait(lambda: s.library_path == path, 3.0,
                     f"the typed path to reach the Library field (it holds {s.library_path!r})")
    yield from _wait(lambda: s.library_loading or s.library_message.startswith("opened"), 5.0,
                     "the library to start opening")
    messages, progress = [], []
    while s.library_loading:
        messages.append(s.library_message)
        progress.append(round(s.library_progress, 3))
        if len(progress) == 60 and "shot_loading" not in RESULT:
            RESULT["shot_loading"] = _screenshot("library_opening")
        yield
        if time.perf_counter() - t_enter > 60:
            raise AssertionError("the library did not open within 60 s")
    t_done = time.perf_counter()
    yield from _sleep(0.2)
    return dict(_pace(t_enter, t_done), t_enter=t_enter, typed_path_set=s.library_path == path,
                messages=list(dict.fromkeys(messages))[:3], progress=progress[::10],
                size_mb=round(os.path.getsize(path) / 1e6, 1), styles=[st.name for st in s.styles],
                message=s.library_message)


def _judged_openings(missing: str):
    """The judged opening and its baseline, with Blender's default viewport anti-aliasing
    and then with it off.  Editing any add-on property in the interface (the Library
    field, with its update function or without one) makes Blender tag the data for an
    update (``rna_property_update``), and the viewport then renders its anti-aliasing
    samples again, one frame each: 8 by default, each 0.2-0.9 s with the software
    renderer under Xvfb on a busy 2-core machine.  That is Blender's cost of the edit,
    not the opening's, so each opening is compared with the same edit opening nothing
    (over the same time, the sidebar tagged as often), and with the anti-aliasing off
    (one frame)."""
    system = bpy.context.preferences.system
    aa = getattr(system, "viewport_aa", None)
    for key, mode in (("aa_default", aa), ("aa_off", 'OFF')):
        if aa is None and key == "aa_off":
            continue   # no such preference in this Blender: the pytest side reports it
        if aa is not None:
            system.viewport_aa = mode
        yield from _sleep(0.5)
        load = yield from _type_and_open(LARGE)
        t_missing = yield from _type_missing(f"{missing}_{key}.lsl", load["seconds"])
        base = _pace(t_missing, t_missing + load["seconds"])
        RESULT[key] = {"viewport_aa": mode, "load": load, "baseline": base}
        _log(f"{key}: opening {load} / baseline {base}")
        crowd_forget()
    if aa is not None:
        system.viewport_aa = aa
    RESULT["load"] = RESULT["aa_default"]["load"]
    yield from _type_and_open(LARGE)     # open again for what follows


def crowd_forget() -> None:
    """Drop the cached libraries and free the large one before the next opening."""
    import gc

    from locostyle.blender import crowd

    crowd.forget_libraries()
    gc.collect()


def _scenario():
    from locostyle.blender import compat, crowd, library_load

    SHOTS.mkdir(parents=True, exist_ok=True)
    window, area, region = _view3d()
    area.spaces.active.show_region_ui = True
    yield from _sleep(0.3)
    window, area, region = _view3d()
    RESULT["sidebar_tab_by"] = "region" if compat.set_sidebar_tab(region, "LocoStyle") else "mouse wheel"
    yield from _show("library")
    for _ in range(10):
        if "VIEW3D_PT_locostyle_library" in DRAWN:
            break
        RESULT["sidebar_tab_by"] = "mouse wheel"
        x, y = region.x + region.width - 8, region.y + region.height - 30
        window.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
        window.event_simulate('WHEELDOWNMOUSE', 'PRESS', x=x, y=y)
        yield from _sleep(0.3)
    RESULT["sidebar_tab"] = "VIEW3D_PT_locostyle_library" in DRAWN
    assert RESULT["sidebar_tab"], "the LocoStyle tab never drew the Library panel"
    window, area, region = _view3d()
    RESULT["sidebar"] = {"width": region.width, "height": region.height, "ui_unit": _unit()}
    s = bpy.context.scene.locostyle

    # ---- type the large library's path into the Library field and press Enter.  The
    # first opening is recorded; the judged ones (_judged_openings) open it again after
    # the first was dropped (as when an artist switches libraries), each against the
    # same edit opening nothing.
    RESULT["load_first"] = yield from _type_and_open(LARGE)
    s.library_path = SMALL           # what Enter does, from Python; the small one opens at once
    yield from _wait(lambda: not s.library_loading and len(s.styles) == 2, 10.0, "the small library")
    crowd_forget()                   # only the small one stays in use: the large one is freed
    yield from _judged_openings(str(Path(LARGE).with_name("not_there")))
    RESULT["styles_after_load"] = [st.name for st in s.styles]
    RESULT["library_message"] = s.library_message
    _log(f"loaded: {RESULT['load_first']} then {RESULT['load']}")

    # ---- click the second row of the style list: the style Generate uses
    yield from _show("library")
    window, area, region = _view3d()
    RESULT["shot_library"] = _screenshot("library")
    before = s.style_index
    # rows: field, Open/New, then the list (its first row after a small gap)
    u = _unit()
    top = region.y + region.height
    list_top = top - 1.2 * u - 4 - 2 * u - 12
    clicked = None
    for k in range(6):   # the second list row is within a few pixels of this estimate
        y = int(list_top - 1.5 * u - (k - 2) * 4)
        yield from _click(window, region.x + region.width // 3, y)
        if s.style_index == 1:
            clicked = y
            break
    RESULT["list_click"] = {"before": before, "after": s.style_index, "style": s.style,
                            "y_from_top": None if clicked is None else round(top - clicked, 1)}
    assert s.style_index == 1, f"clicking the list did not select its second row ({RESULT['list_click']})"
    s.count, s.steps, s.body = 2, 4, True
    s.use_key_reduction = True
    _log("generate")
    cube = bpy.data.objects.get("Cube")
    RESULT["generate"] = sorted(bpy.ops.locostyle.generate('INVOKE_DEFAULT'))
    rigs = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    roots = [o for o in bpy.data.objects if o.get("locostyle_root")]
    helpers = [o for o in bpy.data.objects if o.get("locostyle_root") or o.get("locostyle_target")]
    RESULT["after_generate"] = {
        "styles": sorted(r["locostyle_style"] for r in roots),
        "armatures": sorted(o.name for o in rigs),
        "selected": sorted(o.name for o in bpy.context.selected_objects),
        "active": bpy.context.view_layer.objects.active.name if bpy.context.view_layer.objects.active else None,
        "cube_selected": bool(cube and cube.select_get()),
        "helpers": len(helpers), "helpers_visible": sum(1 for o in helpers if o.visible_get()),
        "helpers_selected": sum(1 for o in helpers if o.select_get()),
        "bodies_visible": sum(1 for o in bpy.data.objects if o.type == 'MESH' and o.name.endswith("_body")
                              and o.visible_get()),
        "baked": sum(1 for r in rigs if compat.action_of(r) is not None),
        "keys": [int(compat.action_of(r)["locostyle_keys"]) for r in rigs if compat.action_of(r) is not None],
        "keys_per_frame": [int(compat.action_of(r)["locostyle_keys_per_frame"]) for r in rigs
                           if compat.action_of(r) is not None],
    }
    yield from _sleep(0.3)
    # the viewport as the artist sees it (no empties, no relationship lines)
    area.spaces.active.region_3d.view_distance = 6.0
    yield from _sleep(0.3)
    bpy.ops.screen.screenshot(filepath=str(SHOTS / "viewport_after_generate.png"))
    RESULT["dopesheet"] = _listed_channels('DOPESHEET_EDITOR')
    RESULT["graph"] = _listed_channels('GRAPH_EDITOR')
    # one click shows the helpers: the Dope Sheet still lists only the selection
    bpy.ops.locostyle.helpers_toggle('INVOKE_DEFAULT')
    RESULT["helpers_shown"] = {"visible": sum(1 for o in helpers if o.visible_get()),
                               "toggle_label_state": crowd.helpers_visible()}
    bpy.ops.locostyle.helpers_toggle('INVOKE_DEFAULT')
    RESULT["helpers_hidden_again"] = sum(1 for o in helpers if o.visible_get())
    assert not library_load.busy()

    # ---- every panel at the default width
    RESULT["shots"] = {}
    for group in PANEL_GROUPS:
        DRAWN.clear()
        yield from _show(group)
        RESULT["shots"][group] = dict(_screenshot(group), drawn=sorted(DRAWN))
    ONLY["panels"] = None


def _time_load_polls() -> None:
    """Note the duration of every ``library_load`` poll (the timer it registers)."""
    from locostyle.blender import library_load

    poll = library_load._poll

    def timed_poll():
        """The poll, timed."""
        t = time.perf_counter()
        try:
            return poll()
        finally:
            ADDON_MAIN.append((t, time.perf_counter() - t))

    library_load._poll = timed_poll


def main() -> None:
    faulthandler.enable(all_threads=True)
    faulthandler.dump_traceback_later(WATCHDOG + 15.0, exit=True)
    bpy.context.preferences.view.show_splash = False
    # an opaque sidebar (no region overlap): screenshots cropped to its panels read well
    bpy.context.preferences.system.use_region_overlap = False
    sys.path.insert(0, str(ROOT / "addon"))
    import locostyle

    _prepare_panels()
    locostyle.register()

    def count_redraw():
        REDRAWS.append(time.perf_counter())

    bpy.types.SpaceView3D.draw_handler_add(count_redraw, (), 'UI', 'POST_PIXEL')
    frame = {"t": 0.0}

    def viewport_start():
        """A viewport frame begins."""
        frame["t"] = time.perf_counter()

    def viewport_end():
        """A viewport frame ends."""
        VIEWPORT.append((frame["t"], time.perf_counter() - frame["t"]))

    bpy.types.SpaceView3D.draw_handler_add(viewport_start, (), 'WINDOW', 'PRE_VIEW')
    bpy.types.SpaceView3D.draw_handler_add(viewport_end, (), 'WINDOW', 'POST_PIXEL')
    _time_load_polls()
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
            try:
                _screenshot("failure")
            except Exception:  # noqa: BLE001 - the screenshot is only a debugging aid
                pass
            _finish(1)
        return TICK

    bpy.app.timers.register(tick, first_interval=0.5, persistent=True)


try:
    main()
except Exception:  # a setup failure: report it and end (no main loop to wait for)
    RESULT["error"] = traceback.format_exc()
    _finish(1)
