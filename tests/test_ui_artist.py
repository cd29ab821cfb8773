"""The add-on in a real Blender window as an artist meets it (Xvfb, the default sidebar
width): typing a library path and Enter opens it in the background, the style list is
the style Generate uses, Generate leaves a tidy scene whose Dope Sheet and Graph Editor
list only the new rigs, and a screenshot of every panel is kept as a test artifact.

``tests/blender_ui/ui_artist.py`` drives the session (one Blender run, about a minute);
the screenshots go to ``$LOCOSTYLE_ARTIFACTS/ui`` when that is set, else to pytest's
temporary folder (the path is printed).
"""
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BLENDER = os.environ.get("BLENDER", shutil.which("blender") or "blender")
XVFB_RUN = shutil.which("xvfb-run")
DRIVER = HERE / "blender_ui" / "ui_artist.py"
GL_FAILURE = re.compile(r"(failed to create|unable to open|could not open).{0,40}(opengl|display|gpu)", re.I)
PANEL_GROUPS = ("library", "train", "generate", "armature", "bake_export")


def _libraries(folder: Path) -> tuple[Path, Path]:
    """A tiny library with styles neutral and proud, and a 320 MB one (the same models
    plus a large tensor, so that reading it takes a second or more)."""
    sys.path.insert(0, str(ROOT / "addon"))
    from locostyle import store, training

    samples = ROOT / "samples" / "bvh"
    small = folder / "small.lsl"
    settings = training.TrainSettings.tiny()
    training.train_library(sorted(samples.glob("*_walk_normal_*.bvh"))[:8], small, action="walk",
                           style_filter="normal", settings=settings)
    training.add_style(small, "proud", sorted(samples.glob("*_walk_proud_*.bvh")), settings=settings)
    tensors, meta = store.load(small)
    tensors["padding/large"] = np.ones(80_000_000, np.float32)
    large = folder / "large.lsl"
    store.save(large, tensors, meta)
    return small, large


@pytest.fixture(scope="module")
def ui(tmp_path_factory):
    if not shutil.which(BLENDER):
        pytest.skip("blender is not installed")
    if XVFB_RUN is None:
        pytest.skip("xvfb-run is absent (Debian package xvfb, with xauth and libgl1-mesa-dri)")
    tmp = tmp_path_factory.mktemp("ui_artist")
    small, large = _libraries(tmp)
    artifacts = Path(os.environ["LOCOSTYLE_ARTIFACTS"]) / "ui" if os.environ.get("LOCOSTYLE_ARTIFACTS") \
        else tmp / "screenshots"
    artifacts.mkdir(parents=True, exist_ok=True)
    out = tmp / "ui.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"), BLENDER_USER_CONFIG=str(tmp / "config"))
    cmd = [XVFB_RUN, "-a", "-s", "-screen 0 1600x1000x24", BLENDER, "--factory-startup",
           "--enable-event-simulate", "--python-use-system-env", "--python", str(DRIVER), "--", str(out),
           str(artifacts), str(small), str(large)]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        text, _ = proc.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        text, _ = proc.communicate()
        pytest.fail(f"the UI session did not end within 240 s:\n{text[-6000:]}")
    if not out.is_file() and GL_FAILURE.search(text):
        pytest.skip(f"Blender could not open a window under Xvfb: {GL_FAILURE.search(text).group(0)}")
    assert out.is_file(), f"exit {proc.returncode}, no result file:\n{text[-6000:]}"
    result = json.loads(out.read_text())
    assert proc.returncode == 0 and result["ok"], f"exit {proc.returncode}: {result['error']}\n{text[-4000:]}"
    result.update(wall_s=time.perf_counter() - t0, artifacts=str(artifacts), large=str(large))
    print(f"\nUI screenshots in {artifacts}")
    return result


def test_a_real_window_with_the_sidebar_at_its_default_width(ui):
    assert ui["background"] is False and ui["sidebar_tab"]
    assert 150 < ui["sidebar"]["width"] < 400, ui["sidebar"]   # not widened by the test


def test_typing_a_path_and_enter_opens_the_library_in_the_background(ui):
    for key in ("load_first", "load"):
        load = ui[key]
        assert load["typed_path_set"], load
        assert load["styles"] == ["neutral", "proud"] and load["message"].startswith("opened"), load
        # the panel showed the opening with its size while the worker read the file
        assert any(re.match(r"opening large\.lsl \(\d+ MB\)", m) for m in load["messages"]), \
            load["messages"]
        assert load["redraws"] >= 2, load
    assert ui["styles_after_load"] == ["neutral", "proud"]


def _pace_line(p: dict) -> str:
    return (f"{p['seconds']} s, {p['redraws_per_s']} redraws/s, {p['ticks_per_s']} ticks/s, longest tick gap "
            f"{p['max_tick_gap_s']} s, {p['viewport_frames']} viewport frames ({p['viewport_s']} s), "
            f"add-on main thread {p['addon_main_s']} s")


def test_the_interface_keeps_redrawing_while_a_large_library_opens(ui):
    """The file is read in a worker thread (the C reader releases the GIL) and a timer
    redraws only the sidebar, 10 times a second.  What slows the window is Blender's own
    answer to the edit: editing any add-on field tags the data, and the viewport
    renders its anti-aliasing samples again (8 by default, 0.2-0.9 s each with the
    software renderer on this machine), whether a library opens or not.  So each
    opening (with the viewport's default anti-aliasing, and with it off: one frame) is
    judged against the same edit opening nothing, the sidebar tagged as often (the
    baseline): the add-on's own main-thread work (polls, Library panel draws) is a small
    part of the opening; no stall is longer than twice the baseline's (a frame drawn
    with one core instead of two) plus a quarter second, or half a second; and with the anti-aliasing off the sidebar redraws at least 5 times a
    second (or at the baseline's pace where even that is slower).  With the default
    anti-aliasing the viewport's frames decide the rate, opening or not (their cost
    doubles when the machine is busier): it is printed."""
    lines = []
    for key in ("aa_default", "aa_off"):
        load, base = ui[key]["load"], ui[key]["baseline"]
        lines.append(f"viewport_aa {ui[key]['viewport_aa']}: opening {load['size_mb']} MB: {_pace_line(load)}"
                     f"\n    baseline (the same edit, nothing opens): {_pace_line(base)}")
    print("\n" + "\n".join(lines))
    for key in ("aa_default", "aa_off"):
        load, base = ui[key]["load"], ui[key]["baseline"]
        assert load["addon_main_s"] <= 0.1 * load["seconds"] + 0.02, (key, load)
        # the worker takes one of the two cores the software renderer draws each frame with
        assert load["max_tick_gap_s"] <= max(2.0 * base["max_tick_gap_s"] + 0.25, 0.5), (key, load, base)
    load, base = ui["aa_off"]["load"], ui["aa_off"]["baseline"]
    assert load["redraws_per_s"] >= min(5.0, 0.8 * base["redraws_per_s"]), (load, base)


def test_selecting_a_list_row_is_the_style_generate_uses(ui):
    click = ui["list_click"]
    assert click["before"] == 0 and click["after"] == 1 and click["style"] == "proud", click
    assert ui["generate"] == ["FINISHED"]
    assert ui["after_generate"]["styles"] == ["proud", "proud"]


def test_after_generate_the_rigs_are_the_selection_and_helpers_are_hidden(ui):
    g = ui["after_generate"]
    assert g["selected"] == g["armatures"] and len(g["armatures"]) == 2 and g["active"] == g["armatures"][0]
    assert not g["cube_selected"]
    assert g["helpers"] == 2 * 26 and g["helpers_visible"] == 0 and g["helpers_selected"] == 0
    assert g["bodies_visible"] == 2 and g["baked"] == 2
    # key reduction is the panel's default: far fewer keys than a per-frame bake
    assert all(k <= 0.4 * n for k, n in zip(g["keys"], g["keys_per_frame"])), g
    assert ui["helpers_shown"]["visible"] == g["helpers"] and ui["helpers_hidden_again"] == 0


def test_dope_sheet_and_graph_editor_list_only_the_new_rigs(ui):
    armatures = ui["after_generate"]["armatures"]
    for editor in ("dopesheet", "graph"):
        listed = ui[editor]["listed"]
        assert sorted(listed) == armatures, (editor, listed)
        assert all(n == 147 for n in listed.values()), listed   # 21 bones x (location + quaternion)


def test_every_panel_photographed_at_the_default_width(ui):
    shots = ui["shots"]
    assert sorted(shots) == sorted(PANEL_GROUPS)
    for group, shot in shots.items():
        path = Path(ui["artifacts"]) / shot["file"]
        assert path.is_file() and path.stat().st_size > 2000, path
        assert shot["width"] == ui["sidebar"]["width"] and shot["height"] > 100, shot
        assert shot["drawn"], group
    assert "VIEW3D_PT_locostyle_train_style" in shots["train"]["drawn"]
    assert {"VIEW3D_PT_locostyle_crowd", "VIEW3D_PT_locostyle_generate_bake"} <= set(shots["generate"]["drawn"])
