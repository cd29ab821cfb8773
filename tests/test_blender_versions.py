"""The same bake on every Blender version: characters baked in Debian 12's Blender 3.4
(this machine) and in the Blender of each chroot of .ci/blender_chroot.sh (Debian 13:
4.3, Debian unstable: 5.x) put every joint at the same place on every frame, within
1 mm.  Every way the add-on bakes is compared (tests/blender/bake_positions.py): the
solved bake of a library crowd, a direct bake from positions, the frame-stepping bake
of a constraint rig with IK limbs, and an own (Mixamo-named) armature.

Runs where the chroots can: set LOCOSTYLE_CHROOTS to the suites (``trixie,sid``; root
and debootstrap needed; .ci/run does); elsewhere it skips and says why."""
import os
import subprocess

import numpy as np
import pytest

import blender_env as be

SCRIPT = be.ROOT / "tests" / "blender" / "bake_positions.py"
CHROOT = be.ROOT / ".ci" / "blender_chroot.sh"
SUITES = [s for s in os.environ.get("LOCOSTYLE_CHROOTS", "").replace(",", " ").split() if s]
TOLERANCE = 1e-3  # metres
CASES = {"crowd_0", "crowd_1", "crowd_2", "direct", "stepped", "own_armature"}


def _bake_args(library, out, script=SCRIPT):
    return ["-b", "--factory-startup", "--python-exit-code", "1", "--python-use-system-env", "--python",
            str(script), "--", "--library", str(library), "--out", str(out)]


@pytest.fixture(scope="module")
def host_bake(tmp_path_factory):
    """The library (trained here) and the bake of this machine's Blender, in a folder
    the chroots see as /work/out."""
    if be.blender_version() is None:
        pytest.skip("blender is not installed")
    if not SUITES:
        pytest.skip("the cross-version bake needs the Blender chroots: set LOCOSTYLE_CHROOTS=trixie,sid "
                    "(root and debootstrap; .ci/run does)")
    from locostyle import training

    folder = tmp_path_factory.mktemp("versions")
    samples = be.ROOT / "samples" / "bvh"
    settings = training.TrainSettings.tiny()
    library = folder / "tiny.lsl"
    training.train_library(sorted(samples.glob("*_walk_normal_*.bvh"))[:8], library, style_filter="normal",
                           settings=settings)
    training.add_style(library, "proud", sorted(samples.glob("*_walk_proud_*.bvh")), settings=settings)
    env = dict(os.environ, PYTHONPATH=str(be.ROOT / "addon"))
    proc = be.run_blender(_bake_args(library, folder / "host.npz"), env=env)
    assert proc.returncode == 0, proc.stdout[-5000:]
    return folder, dict(np.load(folder / "host.npz"))


def _chroot_bake(suite, folder):
    env = dict(os.environ, LOCOSTYLE_CHROOT_OUT=str(folder))
    # inside, the checkout's copy is the working directory and the folder is /work/out
    inner = "PYTHONPATH=addon blender " + " ".join(_bake_args("/work/out/tiny.lsl", f"/work/out/{suite}.npz",
                                                              SCRIPT.relative_to(be.ROOT)))
    proc = subprocess.run(["bash", str(CHROOT), suite, "run", "/bin/bash", "-c", inner], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, env=env, timeout=1800)
    if proc.returncode == 77:
        pytest.skip(f"chroot {suite}: {proc.stdout.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stdout[-5000:]
    return dict(np.load(folder / f"{suite}.npz"))


def test_host_bake_is_real_motion(host_bake):
    """The comparison is not vacuous: every case walks, and its joints spread as a body."""
    _, host = host_bake
    assert CASES <= set(host), sorted(host)
    for case in CASES:
        pos = host[case]
        assert pos.ndim == 3 and pos.shape[1] == 21 and pos.shape[0] > 40, (case, pos.shape)
        assert np.linalg.norm(pos[-1, 0, :2] - pos[0, 0, :2]) > 0.5, f"{case}: the hips did not travel"
        assert 1.2 < np.ptp(pos[0, :, 2]) < 2.2, f"{case}: not a standing body"


@pytest.mark.parametrize("suite", SUITES or ["(none)"])
def test_bake_is_the_same_on_every_version(host_bake, suite):
    folder, host = host_bake
    other = _chroot_bake(suite, folder)
    versions = f"{host['blender']} vs {other['blender']}"
    for case in sorted(CASES):
        a, b = host[case], other[case]
        assert a.shape == b.shape, f"{case}: {a.shape} frames x joints on {host['blender']}, {b.shape} on " \
                                   f"{other['blender']}"
        err = np.linalg.norm(a - b, axis=2)
        assert err.max() < TOLERANCE, (f"{case} ({versions}): joints differ by up to {err.max() * 1000:.3f} mm "
                                       f"(frame {np.unravel_index(err.argmax(), err.shape)})")
