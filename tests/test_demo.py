"""The README's main job, reduced: ``bash demo.sh --quick --out DIR`` (tiny training,
6 characters, a small render), then its outputs are checked: the .blend (opened in a
headless Blender) holds the armatures with baked actions in the three styles, the
preview image is not blank, the report PNG exists; a second run reuses the library;
Ctrl-C leaves no half-written file.
"""
import json
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT

BLENDER = shutil.which("blender")
STYLES = ("old", "proud", "tired")
COUNT = 6                           # characters in the --quick demo

pytestmark = pytest.mark.skipif(BLENDER is None, reason="blender is not installed")



def _default_sigint():
    """In the child, SIGINT back to its default: a test run started in the background (a
    shell without job control, nohup) hands its children SIGINT ignored, and a shell
    cannot undo that; a user's Ctrl-C in a terminal is what these tests stand for."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)

def run_demo(out: Path, *extra, timeout=900):
    return subprocess.run(["bash", str(ROOT / "demo.sh"), "--quick", "--out", str(out), *extra],
                          cwd=ROOT, capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory):
    pytest.importorskip("matplotlib", reason="python3-matplotlib is needed for the report")
    out = tmp_path_factory.mktemp("demo")
    res = run_demo(out)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    return out, res.stdout


def test_demo_writes_every_output(demo_out):
    out, stdout = demo_out
    for name in ("demo_library.lsl", "report.png", "demo.blend", "preview.png", "crowd_report.png",
                 "crowd_report.json"):
        assert (out / name).is_file() and (out / name).stat().st_size > 1000, name
        assert str(out / name) in stdout or name in stdout       # printed where it is
    assert not list(out.rglob(".partial_*"))


def test_blend_holds_baked_armatures_in_the_styles(demo_out, tmp_path):
    out, _ = demo_out
    script = tmp_path / "inspect.py"
    script.write_text(f"import sys; sys.path.insert(0, {str(ROOT / 'addon')!r})\n" + r'''
import bpy, json
from locostyle.blender import compat
scene = bpy.context.scene
rows = []
for obj in bpy.data.objects:
    if obj.type != 'ARMATURE':
        continue
    act = obj.animation_data.action if obj.animation_data else None
    frames = [kp.co[0] for fc in compat.fcurves(act) for kp in fc.keyframe_points] if act else []
    ls_constraints = sum(1 for pb in obj.pose.bones for c in pb.constraints if c.name.startswith("LS "))
    hips = obj.pose.bones["Hips"]
    scene.frame_set(scene.frame_start)
    a = obj.matrix_world @ hips.head
    z0 = (obj.matrix_world @ obj.pose.bones["Head"].head).z
    scene.frame_set(scene.frame_end)
    b = obj.matrix_world @ hips.head
    rows.append({"name": obj.name, "style": obj.get("locostyle_style"),
                 "action": act.name if act else None,
                 "fcurves": len(compat.fcurves(act)),
                 "first": min(frames) if frames else None, "last": max(frames) if frames else None,
                 "ls_constraints": ls_constraints, "moved": (b - a).length, "head_z": z0,
                 "bones": len(obj.pose.bones)})
print("INSPECT" + json.dumps({"armatures": rows, "start": scene.frame_start,
                              "end": scene.frame_end, "camera": scene.camera is not None,
                              "engine": scene.render.engine}))
''')
    res = subprocess.run([BLENDER, "-b", "--factory-startup", str(out / "demo.blend"),
                          "--python-exit-code", "1", "--python", str(script)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    line = next(l for l in res.stdout.splitlines() if l.startswith("INSPECT"))
    info = json.loads(line[len("INSPECT"):])
    rigs = info["armatures"]
    assert len(rigs) == COUNT
    styles = sorted(r["style"] for r in rigs)
    assert styles == sorted(STYLES * (COUNT // len(STYLES)))
    assert info["camera"] and info["engine"] == "BLENDER_WORKBENCH"
    assert info["end"] - info["start"] > 100
    for r in rigs:
        assert r["bones"] == 21
        assert r["action"], r
        assert r["fcurves"] >= 21 * 4                 # rotation keys for every bone at least
        assert r["first"] == info["start"] and r["last"] > info["start"] + 100, r
        assert r["ls_constraints"] == 0, r             # baked: the action alone drives it
        assert r["moved"] > 2.0, r                     # it walked along its path
        assert 1.3 < r["head_z"] < 1.9, r              # upright, standing on the ground


def test_preview_is_a_render_of_the_crowd(demo_out):
    import matplotlib.image as mpimg

    out, _ = demo_out
    img = mpimg.imread(out / "preview.png")[..., :3].astype(np.float64)
    assert img.shape[0] >= 200 and img.shape[1] >= 400
    lum = img.mean(axis=2)
    assert lum.std() > 0.03                            # not a blank frame
    background = np.median(img.reshape(-1, 3), axis=0)
    differs = np.abs(img - background).max(axis=2) > 0.1
    assert 0.003 < differs.mean() < 0.9                # something stands out of the ground
    sat = img.max(axis=2) - img.min(axis=2)
    assert (sat > 0.25).mean() > 0.001                 # the characters' style colours show
    assert len(np.unique((img * 31).astype(np.uint8).reshape(-1, 3), axis=0)) > 50


def test_report_png_has_the_curves(demo_out):
    import matplotlib.image as mpimg

    out, _ = demo_out
    data = (out / "report.png").read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    img = mpimg.imread(out / "report.png")
    assert img.shape[0] > 500 and img.shape[1] > 800
    assert img[..., :3].std() > 0.05


def test_the_crowd_is_planned_together_and_reported(demo_out):
    """The demo's crowd is planned together (agents.walk_crowd): the report, measured on
    the baked armatures, finds no two characters' hips closer than 0.45 m."""
    import json

    out, stdout = demo_out
    rep = json.loads((out / "crowd_report.json").read_text())
    assert rep["agents"] == 6 and len(rep["per_agent"]) == 6
    assert rep["closest_m"] >= 0.45 and rep["frames_closer_than_0.45_m"] == 0, rep["closest_m"]
    assert all(r["stop_from_goal_m"] < 1.0 for r in rep["per_agent"])
    assert "planned and walked 6 characters together" in stdout or (out / "logs").is_dir()


def test_second_run_reuses_the_library(demo_out):
    out, _ = demo_out
    lib = out / "demo_library.lsl"
    before = lib.stat().st_mtime_ns
    res = run_demo(out, "--count", "3")
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    assert "library: reusing" in res.stdout
    assert lib.stat().st_mtime_ns == before
    assert not list(out.rglob(".partial_*"))


def test_ctrl_c_leaves_no_half_written_file(tmp_path):
    pytest.importorskip("matplotlib", reason="python3-matplotlib is needed for the report")
    out = tmp_path / "interrupted"
    proc = subprocess.Popen(["bash", str(ROOT / "demo.sh"), "--quick", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True, preexec_fn=_default_sigint)
    seen = []
    for line in proc.stdout:                           # interrupt once training has begun
        seen.append(line)
        if "library: training" in line:
            break
    os.killpg(proc.pid, signal.SIGINT)                 # what Ctrl-C in a terminal sends
    rest, _ = proc.communicate(timeout=120)
    text = "".join(seen) + rest
    assert proc.returncode == 130, text[-3000:]
    assert "interrupted" in text
    assert not list(out.rglob(".partial_*")), list(out.rglob("*"))
    # whatever exists is complete: a library there must load
    if (out / "demo_library.lsl").exists():
        from locostyle.library import Library
        assert "old" in Library.load(str(out / "demo_library.lsl")).styles
