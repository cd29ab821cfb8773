"""The README's batch line, as written there, on this machine's Blender: a 12-character
crowd built, baked, saved and rendered with Workbench, EEVEE and Cycles, with LocoStyle
installed in a fresh user profile as a legacy add-on (``--addons locostyle``) and, on
Blender 4.2+, as an extension enabled in the preferences (no ``--addons`` at all).

The command is read from the README's code block (so the README cannot drift from what
works); only the library, the output paths, the engine and the size of the job change."""
import re
import shlex

import numpy as np
import pytest

import blender_env as be

ENGINES = ("WORKBENCH", "EEVEE", "CYCLES")
COUNT = 12


def readme_batch_line() -> list[str]:
    """The argv of the batch line in README.md (section 'Batch / render farm')."""
    text = (be.ROOT / "README.md").read_text()
    section = text[text.index("**Batch / render farm.**"):]
    block = re.search(r"```sh\n(.*?)```", section, flags=re.S).group(1)
    return shlex.split(block.replace("\\\n", " "))


def expected_engine(engine: str) -> str:
    """Blender's name for the engine in this version (independent of compat.py)."""
    if engine == "EEVEE":
        return "BLENDER_EEVEE_NEXT" if (4, 2) <= be.blender_version()[:2] < (5, 0) else "BLENDER_EEVEE"
    return {"WORKBENCH": "BLENDER_WORKBENCH", "CYCLES": "CYCLES"}[engine]


def job(argv: list[str], library, out_dir, engine: str) -> list[str]:
    """The README's line with this test's library, paths, engine, 12 characters of 4
    steps, one 160 x 90 frame (Cycles: 4 samples)."""
    values = {"--library": str(library), "--count": str(COUNT), "--out": str(out_dir / "crowd.blend"),
              "--render": str(out_dir / "frames"), "--engine": engine, "--frames": "5-5"}
    args = list(argv)
    for flag, value in values.items():
        assert flag in args, f"the README's batch line has no {flag}"
        args[args.index(flag) + 1] = value
    return args[1:] + ["--steps", "4", "--resolution", "160", "90", "--samples", "4"]  # without 'blender'


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    if be.blender_version() is None:
        pytest.skip("blender is not installed")
    from locostyle import training

    folder = tmp_path_factory.mktemp("batchlib")
    samples = be.ROOT / "samples" / "bvh"
    settings = training.TrainSettings.tiny()
    path = folder / "tiny.lsl"
    training.train_library(sorted(samples.glob("*_walk_normal_*.bvh"))[:8], path, style_filter="normal",
                           settings=settings)
    training.add_style(path, "proud", sorted(samples.glob("*_walk_proud_*.bvh")), settings=settings)
    return path


@pytest.fixture(scope="module")
def legacy_profile(tmp_path_factory, library):
    profile = tmp_path_factory.mktemp("legacy")
    be.install_legacy(profile)
    return profile


@pytest.fixture(scope="module")
def extension_profile(tmp_path_factory, library):
    version = be.blender_version()
    if version < (4, 2):
        pytest.skip(f"Blender {'.'.join(map(str, version))} has no extension system (4.2+); "
                    "CI runs this in the chroots of .ci/blender_chroot.sh")
    profile = tmp_path_factory.mktemp("extension")
    installed = be.install_extension(be.build_extension_zip(tmp_path_factory.mktemp("dist")), profile)
    assert installed.returncode == 0, installed.stdout[-3000:] + installed.stderr[-3000:]
    return profile


def check_render(proc, out_dir, engine):
    out = proc.stdout
    assert proc.returncode == 0, out[-5000:]
    assert f"[locostyle] {COUNT} characters" in out, out[-3000:]
    assert f"[locostyle] render engine {expected_engine(engine)}, 160 x 90" in out, out[-3000:]
    assert (out_dir / "crowd.blend").is_file()
    png = out_dir / "frames" / "frame_0005.png"
    assert png.is_file(), out[-3000:]
    pixels = be.read_png(png)[..., :3].astype(np.float64)
    assert pixels.shape[:2] == (90, 160)
    # a picture, not a blank or uniform frame: ground, sky and people differ
    assert pixels.std() > 3.0 and len(np.unique(pixels.reshape(-1, 3), axis=0)) > 20, pixels.std()


def test_readme_line_is_the_operator_entry_point():
    argv = readme_batch_line()
    assert argv[0] == "blender" and "-b" in argv and "--addons" not in argv
    expr = argv[argv.index("--python-expr") + 1]
    assert expr == "import bpy; bpy.ops.locostyle.batch()", expr  # no module name in it
    assert argv[argv.index("--python-exit-code") + 1] == "1" and "--" in argv


@pytest.mark.parametrize("engine", ENGINES)
def test_batch_line_legacy_add_on(engine, library, legacy_profile, tmp_path):
    args = job(readme_batch_line(), library, tmp_path, engine)
    args[args.index("-b") + 1:args.index("-b") + 1] = ["--addons", "locostyle"]
    check_render(be.run_blender(args, env=be.profile_env(legacy_profile)), tmp_path, engine)


@pytest.mark.parametrize("engine", ENGINES)
def test_batch_line_extension(engine, library, extension_profile, tmp_path):
    args = job(readme_batch_line(), library, tmp_path, engine)
    check_render(be.run_blender(args, env=be.profile_env(extension_profile)), tmp_path, engine)


def test_batch_line_errors_end_blender_with_status_1(library, legacy_profile, tmp_path):
    """A missing library stops the farm job: status 1, the reason printed, no .blend."""
    args = job(readme_batch_line(), tmp_path / "missing.lsl", tmp_path, "WORKBENCH")
    args[args.index("-b") + 1:args.index("-b") + 1] = ["--addons", "locostyle"]
    proc = be.run_blender(args, env=be.profile_env(legacy_profile))
    assert proc.returncode == 1 and "[locostyle] error:" in proc.stdout, proc.stdout[-3000:]
    assert not (tmp_path / "crowd.blend").exists()
