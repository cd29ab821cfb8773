"""The command line end to end (subprocess: /usr/bin/python3 -m locostyle, PYTHONPATH=addon)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from test_library import synthetic_walks

ROOT = Path(__file__).resolve().parent.parent
PYTHON = "/usr/bin/python3" if os.path.exists("/usr/bin/python3") else sys.executable


def run(*args, check=True):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    r = subprocess.run([PYTHON, "-m", "locostyle", *map(str, args)], capture_output=True,
                       text=True, env=env, timeout=300)
    if check and r.returncode != 0:
        raise AssertionError(f"exit {r.returncode}\nstdout:\n{r.stdout}\nstderr:\n{r.stderr}")
    return r


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    synthetic_walks(d / "data", neutral=4, examples=1)
    lib = d / "tiny.lib"
    r = run("train", "--data", d / "data", "--preset", "tiny", "--epochs-ae", 3, "--epochs", 10,
            "--out", lib, "--quiet")
    assert lib.exists() and "wrote" in r.stdout and "stage timings" in r.stdout
    return d, lib


def test_every_command_has_help():
    top = run("--help")
    for cmd in ("train", "add-style", "sample", "info", "segment", "evaluate", "farm"):
        assert cmd in top.stdout
        r = run(cmd, "--help")
        assert r.stdout.startswith("usage: python3 -m locostyle " + cmd)


def test_train_add_style_info_sample_evaluate(workdir):
    d, lib = workdir
    example = next((d / "data").glob("*_proud_*.bvh"))
    r = run("add-style", lib, "--name", "proud", "--examples", example, "--alpha", 1, "--epochs", 2,
            "--quiet")
    assert "added style 'proud'" in r.stdout
    info = run("info", lib)
    assert "neutral, proud" in info.stdout and "walk_leftStance" in info.stdout
    js = json.loads(run("info", lib, "--json").stdout)
    assert js["styles"] == ["neutral", "proud"]

    out = d / "out"
    r = run("sample", lib, "--style", "proud", "--steps", 6, "--count", 2, "--seed", 4, "--out", out,
            "--positions")
    files = sorted(out.glob("*.bvh"))
    # the per-file line reports figures measured on the BVH file as written
    from locostyle import evaluate
    line = next(x for x in r.stdout.splitlines() if x.startswith(str(files[0])))
    fig = evaluate.measure_bvh(files[0])
    assert f"contact {fig['contact_frac']:.2f}, skate {fig['skate_speed_cm_s']:.1f} cm/s, " \
           f"jerk {fig['jerk_m_s3']:.0f} m/s^3; BVH fit error mean" in line, line
    assert "foot sliding" not in r.stdout
    assert [f.name for f in files] == ["proud_000.bvh", "proud_001.bvh"]
    npz = np.load(out / "proud_000.npz")
    assert npz["positions"].shape[1:] == (21, 3) and len(npz["primitives"]) == 6
    text = files[0].read_text()
    assert text.startswith("HIERARCHY") and "ROOT Hips" in text

    r = run("sample", lib, "--steps", 4, "--count", 1, "--out", d / "path", "--path", "0,0 0,2 1,3",
            "--candidates", 16)
    assert "path error" in r.stdout

    r = run("evaluate", out, "--reference", d / "data", "--json")
    res = json.loads(r.stdout)
    assert res["generated"]["motions"] == 2 and res["reference"]["motions"] == 7
    assert res["generated"]["bone_cv_max_pct"] < 0.01    # exported BVH is rigid
    assert res["gram_distance"] > 0
    # the same figures as evaluate.physical_stats of the files read back
    gen = evaluate.physical_stats([evaluate.load_clip(f) for f in files])
    for k in evaluate.PHYSICAL_KEYS:
        assert res["generated"][k] == pytest.approx(gen[k], rel=1e-9), k
    assert 0 < res["reference"]["contact_frac"] < 1 and res["reference"]["jerk_m_s3"] > 0
    r = run("evaluate", out, "--reference", d / "data", "--library", lib)
    for label in ("contact share", "skate speed (cm/s)", "contacts >10 cm/s",
                  "slowest-foot speed (cm/s)", "bone length CV max (%)", "jerk (m/s^3)",
                  "diversity (cm)", "convae space", "../shared/eval"):
        assert label in r.stdout, label
    row = next(x for x in r.stdout.splitlines() if x.startswith("skate speed"))
    assert row.split()[-2] == f"{res['generated']['skate_speed_cm_s']:.2f}"
    h = run("evaluate", "--help").stdout
    assert "2nd percentile" in h and "50 cm/s" in h and "30^3" in h


def test_segment_prints_primitives(workdir):
    d, _ = workdir
    f = next((d / "data").glob("*_normal_001.bvh"))
    r = run("segment", f)
    assert "walk_beginLeftStance" in r.stdout or "walk_beginRightStance" in r.stdout
    assert "clean" in r.stdout
    js = json.loads(run("segment", f, "--json").stdout)
    assert js["primitives"] and js["clean"] is True


def test_clear_errors_and_exit_codes(workdir, tmp_path):
    d, lib = workdir
    r = run("info", tmp_path / "missing.lib", check=False)
    assert r.returncode == 1 and "missing.lib" in r.stderr and "Traceback" not in r.stderr
    bad = tmp_path / "bad.lib"
    bad.write_bytes(lib.read_bytes()[:1000])
    r = run("sample", bad, "--out", tmp_path / "o", check=False)
    assert r.returncode == 1 and "library error" in r.stderr and "bad.lib" in r.stderr
    r = run("sample", lib, "--style", "angry", "--out", tmp_path / "o", check=False)
    assert r.returncode == 1 and "angry" in r.stderr and "neutral" in r.stderr
    r = run("sample", lib, "--steps", "zero", "--out", tmp_path / "o", check=False)
    assert r.returncode == 2 and "--steps" in r.stderr
    r = run("sample", lib, "--path", "0,0 1", "--out", tmp_path / "o", check=False)
    assert r.returncode == 1 and "path point 2" in r.stderr
    r = run("train", "--data", tmp_path / "nothing", "--out", tmp_path / "x.lib", check=False)
    assert r.returncode == 1 and "nothing" in r.stderr
    r = run("add-style", lib, "--name", "x", "--examples", tmp_path / "nope.bvh", check=False)
    assert r.returncode == 1 and "nope.bvh" in r.stderr
    broken = tmp_path / "broken.bvh"
    broken.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0\n")
    r = run("segment", broken, check=False)
    assert r.returncode == 1 and "broken.bvh" in r.stderr
    r = run("frobnicate", check=False)
    assert r.returncode == 2


def test_ctrl_c_cancels_and_keeps_the_library(workdir):
    import signal
    import time
    d, lib = workdir
    before = lib.read_bytes()
    env = dict(os.environ, PYTHONPATH=str(ROOT / "addon"))
    p = subprocess.Popen([PYTHON, "-m", "locostyle", "train", "--data", d / "data", "--preset",
                          "tiny", "--epochs-ae", "1000000", "--out", lib], env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    first = p.stderr.readline()          # training has started: a progress line
    assert "load" in first or "autoencoder" in first, first
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "cancelled" in err and "left as it was" in err
    assert lib.read_bytes() == before


def test_precision_option_is_recorded_and_checked(tmp_path):
    """--precision goes into the library's training settings (add-style reuses it unless told
    otherwise); a wrong value is refused by the parser, naming the choices."""
    from locostyle.library import Library

    synthetic_walks(tmp_path / "data", neutral=2, examples=1)
    lib = tmp_path / "p.lib"
    run("train", "--data", tmp_path / "data", "--preset", "tiny", "--epochs-ae", 1, "--epochs", 1,
        "--precision", "fp32", "--out", lib, "--quiet")
    assert Library.load(lib).settings["precision"] == "fp32"
    r = run("train", "--data", tmp_path / "data", "--preset", "tiny", "--precision", "half",
            "--out", tmp_path / "q.lib", check=False)
    assert r.returncode == 2 and "invalid choice: 'half'" in r.stderr and "fp32" in r.stderr
    assert not (tmp_path / "q.lib").exists()
