"""The farm's core without a cluster: chunking, plans and their errors, the sbatch
scripts, the submission chain and resubmission against stand-in sbatch/scontrol
commands, the frame check, and the style merge (atomic, refuses partial results)."""
import json
import os
import shutil
import stat
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import pytest

from conftest import ROOT
from locostyle import farm, farm_frames, farm_slurm, farm_train

SAMPLES = ROOT / "samples" / "bvh"


def cli(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    return subprocess.run([sys.executable, "-m", "locostyle", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=120)


def write_png(path: Path, width: int, height: int) -> None:
    """A valid 8-bit RGB PNG (grey), written by hand."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    raw = b"".join(b"\x00" + b"\x80" * (3 * width) for _ in range(height))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(farm_frames.PNG_SIGNATURE + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def test_chunk_frames():
    assert farm.chunk_frames(1, 10, chunks=4) == [(1, 3), (4, 6), (7, 8), (9, 10)]
    assert farm.chunk_frames(1, 10, chunk_size=4) == [(1, 4), (5, 8), (9, 10)]
    assert farm.chunk_frames(5, 6, chunks=4) == [(5, 5), (6, 6)]          # no empty chunk
    assert farm.chunk_frames(1, 120, chunks=4)[-1] == (91, 120)
    frames = [f for a, b in farm.chunk_frames(3, 77, chunks=7) for f in range(a, b + 1)]
    assert frames == list(range(3, 78))
    with pytest.raises(farm.FarmError, match="exactly one"):
        farm.chunk_frames(1, 10, chunks=2, chunk_size=3)
    with pytest.raises(farm.FarmError, match="chunk_size must be >= 1"):
        farm.chunk_frames(1, 10, chunk_size=0)
    with pytest.raises(farm.FarmError, match="expects A-B"):
        farm.parse_frames("1..x")
    with pytest.raises(farm.FarmError, match="end frame 3 is before the start frame 9"):
        farm.parse_frames("9-3")


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    from locostyle import training

    path = tmp_path_factory.mktemp("lib") / "base.lsl"
    training.train_library(sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[:8], path,
                           settings=training.TrainSettings.tiny())
    return path


def shot_plan(tmp_path, library, **kw):
    return farm.make_plan(tmp_path / "work", library, shot_args=["--count", "3", "--seed", "1"],
                          frames=(1, 10), chunks=kw.pop("chunks", 4), resolution=(32, 18), **kw)


def test_plan_errors_name_the_file_and_field(tmp_path, library):
    with pytest.raises(farm.FarmError, match="style library '.*missing.lsl' does not exist"):
        farm.make_plan(tmp_path, tmp_path / "missing.lsl", shot_args=[])
    with pytest.raises(farm.FarmError, match="must not contain --out"):
        farm.make_plan(tmp_path, library, shot_args=["--out", "x.blend"], frames=(1, 2))
    with pytest.raises(farm.FarmError, match="a shot .* or styles to train"):
        farm.make_plan(tmp_path, library)
    with pytest.raises(farm.FarmError, match="example file '.*nope.bvh' does not exist"):
        farm.parse_train(f"old={tmp_path / 'nope.bvh'}")
    with pytest.raises(farm.FarmError, match="NAME=FILE"):
        farm.parse_train("old")
    (tmp_path / "plan.json").write_text("{not json")
    with pytest.raises(farm.FarmError, match="plan.json' is not a farm plan \\(not JSON"):
        farm.load_plan(str(tmp_path))
    (tmp_path / "plan.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(farm.FarmError, match="field 'format' is not 'locostyle-farm-plan'"):
        farm.load_plan(str(tmp_path))
    plan = shot_plan(tmp_path, library)
    del plan["python"]
    farm.write_json(str(tmp_path / "plan.json"), plan)
    with pytest.raises(farm.FarmError, match="field 'python' is missing"):
        farm.load_plan(str(tmp_path))
    # the command line: exit 1 and the message, or argparse's 2
    r = cli("farm", "plan", tmp_path / "w", "--library", library, "--count", 3)
    assert r.returncode == 1 and "give --frames A-B" in r.stderr
    r = cli("farm", "status", tmp_path / "nowhere")
    assert r.returncode == 1 and "nowhere' does not exist: expected a farm folder" in r.stderr
    r = cli("farm", "plan", tmp_path / "w", "--library", library, "--count", 3, "--frames", "5-2")
    assert r.returncode == 2 and "end frame 2 is before the start frame 5" in r.stderr
    r = cli("farm", "plan", tmp_path / "w", "--library", library, "--count", 3, "--frames", "1-9",
            "--chunk-size", 4)
    assert r.returncode == 0 and "3 render tasks 1-4, 5-8, 9-9" in r.stdout
    assert farm.load_plan(str(tmp_path / "w"))["shot"]["chunks"] == [[1, 4], [5, 8], [9, 9]]


def test_sbatch_scripts(tmp_path, library):
    plan = shot_plan(tmp_path, library)
    paths = farm_slurm.write_scripts(plan, cpus_per_task=2)
    assert sorted(paths) == ["bake", "check", "render"]
    render = Path(paths["render"]).read_text()
    assert "#SBATCH --cpus-per-task=2" in render and 'case "$SLURM_ARRAY_TASK_ID" in' in render
    for k, (a, b) in enumerate(plan["shot"]["chunks"]):
        assert f"  {k}) " in render and f"-t 2 -s {a} -e {b} -a && " in render
        assert f"farm verify {plan['work_dir']} --chunk {k} ;;" in render
    bake = Path(paths["bake"]).read_text()
    assert "bpy.ops.locostyle.batch()" in bake and "--stage --out" in bake and "--summary" in bake
    assert "export PYTHONPATH" not in bake and "-b --addons locostyle --python-exit-code 1" in bake
    # from a checkout: PYTHONPATH to it and the add-on registered by the expression
    plan = shot_plan(tmp_path, library, addon_path=str(ROOT / "addon"))
    bake = Path(farm_slurm.write_scripts(plan)["bake"]).read_text()
    assert f"export PYTHONPATH={ROOT / 'addon'}" in bake and "locostyle.register()" in bake
    assert os.stat(paths["check"]).st_mode & stat.S_IXUSR


@pytest.fixture
def fake_slurm(tmp_path, monkeypatch):
    """Stand-in sbatch (prints job ids 101, 102 ...; logs its arguments) and scontrol (knows
    no job): the submission logic without a cluster."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "sbatch.log"
    (bin_dir / "sbatch").write_text(f"""#!/bin/sh
n=$(($(cat {tmp_path}/n 2>/dev/null || echo 100) + 1)); echo $n > {tmp_path}/n
echo "$@" >> {log}; echo "$n"
""")
    (bin_dir / "scontrol").write_text("#!/bin/sh\necho 'slurm_load_jobs error: Invalid job id specified' >&2; exit 1\n")
    (bin_dir / "scancel").write_text("#!/bin/sh\nexit 0\n")
    for p in bin_dir.iterdir():
        p.chmod(0o755)
    monkeypatch.setenv("PATH", f"{bin_dir}{os.pathsep}{os.environ['PATH']}")
    return log


def test_submission_chain_and_resubmission_of_failed_chunks(tmp_path, library, fake_slurm):
    plan = shot_plan(tmp_path, library)
    farm.save_plan(plan)
    made = farm_slurm.submit(plan, partition="gpu", sbatch_options="--time=1:00:00")
    assert [(m["stage"], m["job_id"], m["indices"]) for m in made] == [
        ("bake", "101", [0]), ("render", "102", [0, 1, 2, 3]), ("check", "103", [0])]
    lines = fake_slurm.read_text().splitlines()
    assert lines[0].startswith("--parsable --partition=gpu --time=1:00:00 ") and lines[0].endswith("bake.sbatch")
    assert "--array=0,1,2,3 --dependency=afterok:101 " in lines[1]
    assert "--dependency=afterok:102 " in lines[2]
    st = farm_slurm.status(plan)
    assert st["state"] == "failed" and st["frames"] == {"whole": 0, "total": 10}   # Slurm knows none
    # the bake and chunks 0, 2, 3 finished; chunk 1 lost a frame and another is truncated
    Path(plan["shot"]["blend"]).write_bytes(b"BLENDER")
    farm.write_json(plan["shot"]["summary"], {"frame_start": 1, "frame_end": 10, "fps": 30})
    for f in range(1, 11):
        write_png(Path(farm.frame_path(plan, f)), 32, 18)
    os.unlink(farm.frame_path(plan, 5))
    data = Path(farm.frame_path(plan, 6)).read_bytes()
    Path(farm.frame_path(plan, 6)).write_bytes(data[:-12])
    assert farm_frames.verify(plan)["problems"] == {5: "missing", 6: "truncated (no IEND chunk at the end)"}
    assert farm_frames.incomplete_chunks(plan) == [1]
    made = farm_slurm.resubmit(plan)
    assert [(m["stage"], m["indices"]) for m in made] == [("render", [1]), ("check", [0])]
    last = fake_slurm.read_text().splitlines()
    assert "--partition=gpu --time=1:00:00 --array=1 " in last[3] and "--dependency" not in last[3]
    assert f"--dependency=afterok:{made[0]['job_id']}" in last[4]
    # cancel removes the truncated frame, keeps the whole ones
    farm_slurm.cancel(plan)
    assert not os.path.exists(farm.frame_path(plan, 6)) and os.path.exists(farm.frame_path(plan, 7))
    assert farm_slurm.status(plan)["state"] == "cancelled"


def test_png_problems(tmp_path):
    p = tmp_path / "f.png"
    write_png(p, 16, 9)
    assert farm_frames.png_problem(str(p), (16, 9)) is None
    assert farm_frames.png_problem(str(p), (32, 18)) == "16 x 9 pixels, expected 32 x 18"
    assert farm_frames.png_problem(str(tmp_path / "none.png")) == "missing"
    (tmp_path / "e.png").write_bytes(b"")
    assert farm_frames.png_problem(str(tmp_path / "e.png")) == "empty"
    (tmp_path / "t.png").write_bytes(p.read_bytes()[:-5])
    assert farm_frames.png_problem(str(tmp_path / "t.png")).startswith("truncated")
    (tmp_path / "j.png").write_bytes(b"\xff\xd8\xff" + b"0" * 64)
    assert farm_frames.png_problem(str(tmp_path / "j.png")) == "not a PNG file"


def test_merge_is_all_or_nothing(tmp_path, library):
    from locostyle.library import Library

    lib = tmp_path / "lib.lsl"
    shutil.copyfile(library, lib)
    plan = farm.make_plan(tmp_path / "w", lib, train=[
        farm.parse_train("old=" + ",".join(map(str, sorted(SAMPLES.glob("*_walk_old_*.bvh"))))),
        farm.parse_train("tired=" + str(sorted(SAMPLES.glob("*_walk_tired_*.bvh"))[0]))])
    assert farm.stages(plan) == ["train", "merge"]
    original = lib.read_bytes()
    assert farm_train.train_task(plan, 0).endswith("old.lsl")
    with pytest.raises(farm.FarmError, match="no result yet for style\\(s\\) tired"):
        farm_train.merge(plan)
    assert lib.read_bytes() == original and not farm_train.merged(plan)
    farm_train.train_task(plan, 1)
    # a result trained from another library is refused, the library untouched
    other = tmp_path / "other.lsl"
    from locostyle import training
    training.train_library(sorted(SAMPLES.glob("*_walk_normal_*.bvh"))[8:16], other,
                           settings=training.TrainSettings.tiny(seed=5))
    good = Path(plan["training"]["tasks"][1]["result"])
    keep = good.read_bytes()
    shutil.copyfile(other, good)
    with pytest.raises(farm.FarmError, match="does not hold style 'tired'|trained from another library"):
        farm_train.merge(plan)
    assert lib.read_bytes() == original
    good.write_bytes(keep)
    merged = farm_train.merge(plan)
    assert merged.styles == ["neutral", "old", "tired"] and Library.load(lib).styles == merged.styles
    assert farm_train.merged(plan)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
