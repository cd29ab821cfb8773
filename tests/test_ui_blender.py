"""The panel's Train and Add style in a real Blender UI (a window on a virtual X server).

Headless Blender never calls invoke() nor fires timers, so the worker thread + modal
timer path is driven here in a live session: ``tests/blender_ui/ui_jobs.py`` runs
inside ``xvfb-run blender --enable-event-simulate`` (Mesa's llvmpipe gives the OpenGL
3.3 Blender 3.4 needs), presses the buttons with 'INVOKE_DEFAULT', injects a real Esc,
and writes what it saw to a JSON file; the tests below assert on it.  One Blender run
(about 20 s) serves every test of the module.
"""
import json
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
BLENDER = os.environ.get("BLENDER", shutil.which("blender") or "blender")
XVFB_RUN = shutil.which("xvfb-run")
DRIVER = HERE / "blender_ui" / "ui_jobs.py"
CANCEL_PHASES = ("train_cancel_new", "train_cancel_fast", "train_cancel_existing", "add_style_cancel")
GL_FAILURE = re.compile(r"(failed to create|unable to open|could not open).{0,40}(opengl|display|gpu)", re.I)


@pytest.fixture(scope="module")
def ui(tmp_path_factory):
    """Run the UI driver once; the JSON it wrote plus the wall time and output tail."""
    if not shutil.which(BLENDER):
        pytest.skip("blender is not installed")
    if XVFB_RUN is None:
        pytest.skip("xvfb-run is absent (Debian package xvfb, with xauth and libgl1-mesa-dri): "
                    "the UI test needs a virtual X server")
    tmp = tmp_path_factory.mktemp("ui")
    out = tmp / "ui.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"), BLENDER_USER_CONFIG=str(tmp / "config"))
    cmd = [XVFB_RUN, "-a", "-s", "-screen 0 1024x640x24", BLENDER, "--factory-startup",
           "--enable-event-simulate", "--python-use-system-env", "--python", str(DRIVER), "--", str(out)]
    t0 = time.perf_counter()
    # a session of its own: on a timeout the whole group (xvfb-run, Xvfb, Blender) is killed
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    try:
        text, _ = proc.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        text, _ = proc.communicate()
        pytest.fail(f"the UI session did not end within 240 s:\n{text[-6000:]}")
    wall = time.perf_counter() - t0
    if not out.is_file() and GL_FAILURE.search(text):
        pytest.skip(f"Blender could not open a window under Xvfb: {GL_FAILURE.search(text).group(0)}")
    assert out.is_file(), f"exit {proc.returncode}, no result file:\n{text[-6000:]}"
    result = json.loads(out.read_text())
    assert proc.returncode == 0 and result["ok"], f"exit {proc.returncode}: {result['error']}\n{text[-4000:]}"
    result["wall_s"], result["output"] = wall, text[-4000:]
    return result


def test_it_is_a_real_ui_session(ui):
    assert ui["background"] is False and ui["blender"].startswith(("3.", "4.", "5."))
    assert ui["sidebar_tab"], f"the LocoStyle sidebar tab never drew (tried: {ui.get('sidebar_tab_by')})"
    # an idle main loop runs the driver's 10 ms timer (close to 100 a second when quiet)
    assert ui["idle"]["ticks_per_s"] > 10, ui["idle"]
    assert ui["wall_s"] < 120 and ui["unregistered"]


@pytest.mark.parametrize("phase", CANCEL_PHASES)
def test_esc_cancels_a_running_job_and_blender_keeps_running(ui, phase):
    """The job runs in the worker thread while the main thread keeps turning (timer
    ticks, panel redraws with rising progress); Esc stops it and the library file is
    byte-identical (or still absent) with no temporary file left."""
    p = ui["phases"][phase]
    assert p["returned"] == ["RUNNING_MODAL"] and p["ran_in_thread"] == ["locostyle-train"], p
    assert p["second_press"] == ["CANCELLED"], "a second job started while one was running"
    # never frozen: the main thread ran timers all along (a synchronous run ticks 0-1 times)
    main = p["main_thread"]
    assert main["ticks"] >= 3 and main["max_gap_s"] < 1.5, main
    # progress shown: the Train panel redrew with the job's progress, rising
    panel = p["panel"]
    assert panel["running_draws"] >= 2 and panel["max_progress_drawn"] > 0.02, panel
    drawn = panel["progress_drawn"]
    assert drawn == sorted(drawn), drawn
    running = [m for m in panel["messages_drawn"] if m != "cancelling..."]
    assert running and all("epoch" in m and "ETA" in m for m in running), panel["messages_drawn"]
    assert not any(re.match(r"(\w+): \1", m) for m in running), "the stage is repeated in the message"
    # Esc (pressed while the job was still running) stopped it promptly; nothing changed on disk
    assert p["running_at_esc"], "the job had ended before Esc"
    assert p["cancel_latency_s"] < 3.0
    assert "cancelled" in p["final_message"] and not p["job_running"] and p["threads_after"] == []
    assert p["library_unchanged"]
    if p["library_before"]:
        assert p["library_exists"] and p["folder"] == ["ui.lsl"], p["folder"]
    else:
        assert not p["library_exists"] and p["folder"] == [], p["folder"]


def test_train_runs_to_completion_in_the_ui(ui):
    p = ui["phases"]["train_done"]
    assert p["returned"] == ["RUNNING_MODAL"] and p["ran_in_thread"] == ["locostyle-train"]
    assert p["final_message"] == "library trained" and p["final_progress"] == 1.0 and not p["job_running"]
    assert p["library_exists"] and p["folder"] == ["ui.lsl"] and p["threads_after"] == []
    assert p["loaded_styles"] == ["neutral"] and p["styles"] == ["neutral"]  # core load, panel list


def test_add_style_runs_to_completion_in_the_ui(ui):
    p = ui["phases"]["add_style_done"]
    assert p["returned"] == ["RUNNING_MODAL"] and p["ran_in_thread"] == ["locostyle-train"]
    assert p["final_message"] == "style 'proud' added" and not p["library_unchanged"]
    assert p["loaded_styles"] == ["neutral", "proud"] and p["styles"] == ["neutral", "proud"]
    assert p["folder"] == ["ui.lsl"] and p["threads_after"] == []


def test_generate_while_training_runs_beside_the_worker(ui):
    """Generate on the main thread (synthesis in C, mode_set, bake) while the worker
    trains: both use the core at once; the characters are built and baked."""
    p = ui["phases"]["generate_while_training"]
    assert p["running_throughout"] and [g[0] for g in p["generated"]] == [["FINISHED"], ["FINISHED"]]
    assert p["armatures"] == 4 and p["baked"] == 4, p
    assert "cancelled" in p["final_message"] and p["library_unchanged"] and p["folder"] == ["ui.lsl"]


def test_without_a_window_in_the_context_the_work_runs_inline(ui):
    """Adding a modal handler where the context has no window crashes Blender 3.4: the
    operator does the work synchronously there."""
    p = ui["phases"]["no_window_context"]
    assert p["returned"] == ["FINISHED"] and not p["job_running"] and p["threads_after"] == []
    assert "proud2" in p["loaded_styles"]


def test_opening_a_file_stops_the_worker(ui):
    """Blender drops the modal handler when a file is opened (operator cancel()): the
    worker stops and the library stays as it was."""
    p = ui["phases"]["file_opened_while_training"]
    assert p["stopped_after_s"] < 5.0 and p["library_unchanged"] and p["folder"] == ["ui.lsl"]
