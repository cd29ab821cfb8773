"""The render farm on a real (private) Slurm cluster: a 12-character crowd planned,
baked by a bake job, rendered by a 4-task Workbench array that depends on it, checked
by the check step; one render task killed while it runs, resubmitted, the shot
complete and every frame equal to a single-process render of the same .blend; three
styles trained as an array and merged into a library that loads and samples.

The cluster (tests/slurm_cluster.py) lives in the test's temporary folder; the tests
skip with the reason where Slurm or Blender is missing or slurmctld/slurmd cannot start.
"""
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT

sys.path.insert(0, str(Path(__file__).resolve().parent))
from slurm_cluster import ClusterUnavailable, PrivateCluster  # noqa: E402

BLENDER = shutil.which("blender")
SAMPLES = ROOT / "samples" / "bvh"
pytestmark = pytest.mark.skipif(BLENDER is None, reason="blender is not installed")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A private one-node Slurm cluster for this module; SLURM_CONF set while it runs."""
    folder = tmp_path_factory.mktemp("slurm")
    try:
        c = PrivateCluster(folder).start()
    except ClusterUnavailable as exc:
        pytest.skip(f"no private Slurm cluster here: {exc}")
    old = os.environ.get("SLURM_CONF")
    os.environ["SLURM_CONF"] = str(c.conf)
    yield c
    if old is None:
        os.environ.pop("SLURM_CONF", None)
    else:
        os.environ["SLURM_CONF"] = old
    c.stop()


@pytest.fixture(scope="module")
def tiny_library(tmp_path_factory):
    """A tiny library (about a second) trained from the bundled samples, with 'proud'."""
    from locostyle import training

    path = tmp_path_factory.mktemp("lib") / "tiny.lsl"
    st = training.TrainSettings.tiny()
    training.train_library(sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[:8], path, action="walk",
                           style_filter="normal", settings=st)
    training.add_style(path, "proud", sorted(SAMPLES.glob("*_walk_proud_*.bvh")), settings=st)
    return path


def farm_cli(*args, check=True):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    proc = subprocess.run([sys.executable, "-m", "locostyle", "farm", *map(str, args)],
                          capture_output=True, text=True, env=env, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc


def read_png(path):
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGBA"))


def assert_same_frame(a, b, what):
    """The same frame from two renders of the same .blend. Workbench on Mesa's software
    rasteriser (threaded) is not bit-exact from run to run: CI once saw 2 pixels of
    14,400 one level apart in a frame no farm task had touched twice. Allowed: at most
    one level, in at most 0.1 % of the pixels."""
    assert a.shape == b.shape == (90, 160, 4), (what, a.shape, b.shape)
    diff = np.abs(a.astype(int) - b.astype(int))
    changed = int(diff.any(axis=-1).sum())
    assert diff.max() <= 1 and changed <= a.shape[0] * a.shape[1] // 1000, \
        f"{what} differs: {changed} pixels, by up to {diff.max()} levels"


def test_shot_bake_render_array_kill_resubmit_check(cluster, tiny_library, tmp_path):
    from locostyle import farm, farm_slurm

    work = tmp_path / "shot"
    farm_cli("plan", work, "--library", tiny_library, "--count", 12, "--style", "proud:1,neutral:1",
             "--steps", 4, "--seed", 3, "--frames", "1-16", "--chunks", 4, "--engine", "WORKBENCH",
             "--resolution", 160, 90)
    plan = farm.load_plan(str(work))
    assert plan["shot"]["chunks"] == [[1, 4], [5, 8], [9, 12], [13, 16]]
    out = farm_cli("slurm", work).stdout
    assert "submitted bake" in out and "submitted render" in out and "submitted check" in out
    state = farm_slurm.load_state(plan)
    bake, render, check = (s["job_id"] for s in state["submissions"])
    # the render array waits for the bake, the check for the renders
    deps = subprocess.run(["scontrol", "show", "job", "-o", render], capture_output=True, text=True).stdout
    assert f"afterok:{bake}" in deps

    # chunk 1 fails: held while the bake runs (so it cannot have finished first, as a kill
    # while it rendered sometimes came too late on a loaded machine), then cancelled once
    # the other chunks are done (a chunk killed mid-frame leaves a file without its end
    # marker: test_farm.py checks that the frame check refuses those)
    subprocess.run(["scontrol", "hold", f"{render}_1"], check=True, capture_output=True)
    deadline = time.monotonic() + 240
    while True:
        tasks_now = farm_slurm.job_tasks(render)
        if all(tasks_now.get(k, {}).get("state") == "COMPLETED" for k in (0, 2, 3)):
            break
        assert tasks_now.get(1, {}).get("state") in (None, "PENDING"), tasks_now
        assert time.monotonic() < deadline, f"the other chunks never finished: {tasks_now}"
        time.sleep(0.5)
    subprocess.run(["scancel", f"{render}_1"], check=True)
    st = farm_slurm.wait(plan, timeout=240, poll=0.5)
    assert st["state"] == "failed", st
    tasks = st["stages"]["render"]["tasks"]
    assert tasks[1]["state"] == "CANCELLED" and not tasks[1]["done"]
    assert [t["done"] for t in tasks] == [True, False, True, True]
    assert st["stages"]["check"]["tasks"][0]["blocked"]        # DependencyNeverSatisfied
    assert st["frames"]["whole"] < 16

    # resubmit: only chunk 1 is rendered again, then a new check
    out = farm_cli("resubmit", work).stdout
    assert "resubmitted render" in out and "tasks 1\n" in out + "\n" and "resubmitted check" in out
    assert "resubmitted bake" not in out
    st = farm_slurm.wait(plan, timeout=240, poll=0.5)
    assert st["state"] == "done", st
    assert st["frames"] == {"whole": 16, "total": 16}
    status_text = farm_cli("status", work).stdout
    assert "state: done" in status_text and "frames: 16/16 whole" in status_text
    report = farm.read_summary(plan)
    assert report["characters"] == 12
    assert (work / "preview.mp4").stat().st_size > 1000
    assert (work / "preview.mp4").read_bytes()[4:8] == b"ftyp"

    # the same frames as one Blender rendering the same .blend in one process
    ref = tmp_path / "single"
    proc = subprocess.run([BLENDER, "-b", "--factory-startup", str(work / "shot.blend"), "-o",
                           str(ref / "frame_####"), "-F", "PNG", "-x", "1", "-s", "1", "-e", "16", "-a"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    for f in range(1, 17):
        a = read_png(work / "frames" / f"frame_{f:04d}.png")
        b = read_png(ref / f"frame_{f:04d}.png")
        assert_same_frame(a, b, f"frame {f}")
    assert read_png(ref / "frame_0008.png")[..., :3].std() > 1.0       # not a blank frame

    # nothing left to do: a second resubmit submits nothing
    assert "nothing to resubmit" in farm_cli("resubmit", work).stdout


def test_style_training_array_merges_into_a_library_that_samples(cluster, tiny_library, tmp_path):
    from locostyle import farm, farm_slurm, synthesis
    from locostyle.library import Library

    lib = tmp_path / "styles.lsl"
    shutil.copyfile(tiny_library, lib)
    before = Library.load(lib).styles
    examples = {"old": sorted(SAMPLES.glob("*_walk_old_*.bvh")),
                "tired": sorted(SAMPLES.glob("*_walk_tired_*.bvh")),
                "proud2": sorted(SAMPLES.glob("*_walk_proud_*.bvh"))[:1]}
    work = tmp_path / "train"
    farm_cli("plan", work, "--library", lib,
             *[a for name, files in examples.items() for a in ("--train", f"{name}=" + ",".join(map(str, files)))])
    plan = farm.load_plan(str(work))
    out = farm_cli("slurm", work).stdout
    assert "submitted train" in out and "tasks 0,1,2" in out and "submitted merge" in out
    st = farm_slurm.wait(plan, timeout=240, poll=0.5)
    assert st["state"] == "done", st
    assert [t["state"] for t in st["stages"]["train"]["tasks"]] == ["COMPLETED"] * 3
    merged = Library.load(lib)
    assert set(merged.styles) == set(before) | set(examples) and merged.styles[0] == "neutral"
    for name in examples:
        assert merged.style_models[name].examples == [p.name for p in examples[name]]
        g = synthesis.generate_motion(merged, style=name, steps=4, seed=1)
        assert g.positions.shape[1:] == (21, 3) and np.isfinite(g.positions).all() and g.n_frames > 30
    # no temp files left beside the library or in the task folder
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    assert all(".part" not in p.name for p in (work / "styles").iterdir())
