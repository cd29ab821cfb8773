"""The Flamenco job type (addon/locostyle/flamenco/locostyle.js), compiled by node
against tests/flamenco_harness.js (exactly the documented ``author``/``frameChunker``
API of Flamenco's job compiler); the blender-render commands it compiles are run as a
Worker runs them (exe, exeArgs, argsBefore, blendfile, args) and render the same frames
as one Blender rendering the baked .blend in one process."""
import json
import os
import shutil
import subprocess

import numpy as np
import pytest

from conftest import ROOT
from test_farm_slurm import assert_same_frame

NODE = shutil.which("node")
BLENDER = shutil.which("blender")
JOB_TYPE = ROOT / "addon" / "locostyle" / "flamenco" / "locostyle.js"
HARNESS = ROOT / "tests" / "flamenco_harness.js"
SAMPLES = ROOT / "samples" / "bvh"
pytestmark = pytest.mark.skipif(NODE is None, reason="node is not installed (Debian: nodejs)")


def compile_job(settings: dict, tmp_path, **variables):
    spec = tmp_path / "job.json"
    spec.write_text(json.dumps({"name": "crowd", "created": "2026-12-18T08:00:00Z", "settings": settings}))
    argv = [NODE, str(HARNESS), str(JOB_TYPE), str(spec)]
    for k, v in variables.items():
        argv += ["--var", f"{k}={v}"]
    return subprocess.run(argv, capture_output=True, text=True, timeout=60)


def base_settings(tmp_path, library="/farm/lib.lsl", blend="/farm/scene.blend"):
    return {"frames": "1-9", "chunk_size": 3, "render_output_root": str(tmp_path / "out"),
            "add_path_components": 0, "render_output_path": str(tmp_path / "out" / "{timestamp}" / "######"),
            "locostyle_batch_args": f"--library {library} --count 6 --style 'proud:1,neutral:1' --steps 4 "
                                    f"--seed 2 --engine WORKBENCH --resolution 160 90 --stage",
            "blendfile": blend, "fps": 30, "format": "PNG", "image_file_extension": ".png"}


def test_job_type_compiles_bake_chunks_preview(tmp_path):
    proc = compile_job(base_settings(tmp_path), tmp_path, blender="/opt/blender/blender", blenderArgs="-b -y")
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)
    assert out["job_type"]["name"] == "locostyle" and out["job_type"]["label"] == "LocoStyle Crowd"
    names = [t["name"] for t in out["tasks"]]
    assert names == ["locostyle-bake", "render-1-3", "render-4-6", "render-7-9", "locostyle-preview"]
    deps = {t["name"]: t["dependencies"] for t in out["tasks"]}
    assert deps["locostyle-bake"] == [] and all(deps[f"render-{c}"] == ["locostyle-bake"]
                                                for c in ("1-3", "4-6", "7-9"))
    assert deps["locostyle-preview"] == ["render-1-3", "render-4-6", "render-7-9"]
    stamp = str(tmp_path / "out" / "2026-12-18_")
    bake = out["tasks"][0]["commands"][0]
    assert bake["name"] == "blender-render" and bake["argv"][:5] == ["/opt/blender/blender", "-b", "-y",
                                                                     "--addons", "locostyle"]
    assert bake["argv"][5] == "/farm/scene.blend"
    args = bake["parameters"]["args"]
    assert args[args.index("--style") + 1] == "proud:1,neutral:1"        # shellSplit of the quotes
    assert args[args.index("--scene-file") + 1] == "/farm/scene.blend"
    assert args[args.index("--out") + 1].startswith(stamp) and args[-1].endswith("/locostyle_crowd.blend")
    render = out["tasks"][2]["commands"][0]["argv"]
    assert render[3].endswith("locostyle_crowd.blend") and render[-2:] == ["--render-frame", "4..6"]
    assert out["settings"]["render_output_path"].startswith(stamp)       # the used output is kept
    # without the bake the submitted file itself is rendered
    s = dict(base_settings(tmp_path), locostyle_bake=False, frames="1-4,10", chunk_size=2)
    out = json.loads(compile_job(s, tmp_path, blender="blender", blenderArgs="-b").stdout)
    assert [t["name"] for t in out["tasks"]] == ["render-1,2", "render-3,4", "render-10", "locostyle-preview"]
    assert out["tasks"][0]["commands"][0]["argv"][2] == "/farm/scene.blend"
    assert out["tasks"][0]["commands"][0]["argv"][-1] == "1,2"


def test_job_type_refuses_bad_jobs(tmp_path):
    s = base_settings(tmp_path)
    del s["locostyle_batch_args"]
    proc = compile_job(s, tmp_path)
    assert proc.returncode == 1 and "required setting 'locostyle_batch_args' is missing" in proc.stderr
    proc = compile_job(dict(base_settings(tmp_path), format="FFMPEG"), tmp_path)
    assert proc.returncode == 1 and 'only renders images, and not "FFMPEG"' in proc.stderr
    proc = compile_job(dict(base_settings(tmp_path), frames="1-x"), tmp_path)
    assert proc.returncode == 1 and "invalid range" in proc.stderr


@pytest.mark.skipif(BLENDER is None, reason="blender is not installed")
def test_compiled_commands_render_the_single_machine_frames(tmp_path):
    from PIL import Image

    from locostyle import training

    lib = tmp_path / "tiny.lsl"
    st = training.TrainSettings.tiny()
    training.train_library(sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[:8], lib, action="walk",
                           style_filter="normal", settings=st)
    training.add_style(lib, "proud", sorted(SAMPLES.glob("*_walk_proud_*.bvh")), settings=st)
    scene = tmp_path / "scene.blend"
    subprocess.run([BLENDER, "-b", "--factory-startup", "--python-expr",
                    "import bpy; bpy.ops.wm.read_factory_settings(use_empty=True); "
                    f"bpy.ops.wm.save_as_mainfile(filepath={str(scene)!r})"],
                   check=True, capture_output=True, timeout=120)
    # the Manager's variables for a worker that runs LocoStyle from this checkout
    proc = compile_job(base_settings(tmp_path, library=str(lib), blend=str(scene)), tmp_path,
                       blender=BLENDER, blenderArgs="-b -y --factory-startup --python-use-system-env")
    assert proc.returncode == 0, proc.stderr
    tasks = json.loads(proc.stdout)["tasks"]
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    done = set()
    for t in tasks:                          # in order: each task's dependencies ran before it
        assert set(t["dependencies"]) <= done
        for c in t["commands"]:
            r = subprocess.run(c["argv"], capture_output=True, text=True, env=env, timeout=300)
            assert r.returncode == 0, f"{t['name']}: " + (r.stdout + r.stderr)[-3000:]
        done.add(t["name"])
    out_dir = next((tmp_path / "out").iterdir())
    baked = out_dir / "locostyle_crowd.blend"
    assert baked.is_file()
    assert sorted(p.name for p in out_dir.glob("*.png")) == [f"{f:06d}.png" for f in range(1, 10)]
    movie = out_dir / "scene-1-9.mp4"
    assert movie.stat().st_size > 1000 and movie.read_bytes()[4:8] == b"ftyp"
    ref = tmp_path / "single"
    r = subprocess.run([BLENDER, "-b", "--factory-startup", str(baked), "-o", str(ref / "frame_####"),
                        "-F", "PNG", "-x", "1", "-s", "1", "-e", "9", "-a"], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout[-2000:]
    for f in range(1, 10):
        a = np.asarray(Image.open(out_dir / f"{f:06d}.png").convert("RGBA"))
        b = np.asarray(Image.open(ref / f"frame_{f:04d}.png").convert("RGBA"))
        assert_same_frame(a, b, f"frame {f}")
    assert b[..., :3].std() > 1.0
