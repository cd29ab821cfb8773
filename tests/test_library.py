"""The style library: train, save/load, info, add-style round trip, damaged files, cancel."""
import os
import sys
from pathlib import Path

import numpy as np
import pytest

import locostyle
from locostyle import training
from locostyle.library import Library

ROOT = Path(__file__).resolve().parent.parent


def synthetic_walks(out_dir, neutral=4, examples=1):
    """Walk BVH files made by the project's procedural generator (samples/generate.py)."""
    sys.path.insert(0, str(ROOT / "samples"))
    try:
        import generate
    finally:
        sys.path.pop(0)
    return [str(p) for p in generate.generate(Path(out_dir), neutral=neutral, examples=examples,
                                              verbose=False)]


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("walks")
    files = synthetic_walks(d)
    lib_path = str(d / "tiny.lib")
    training.train_library([str(d)], lib_path, settings=training.TrainSettings.tiny())
    return d, files, lib_path


def test_train_writes_a_complete_library(synthetic):
    d, files, lib_path = synthetic
    lib = Library.load(lib_path)
    assert lib.styles == ["neutral"]
    assert lib.actions == ["walk"]
    names = set(lib.primitives)
    assert {"walk_leftStance", "walk_rightStance"} <= names
    assert any("begin" in n for n in names) and any("end" in n for n in names)
    g = lib.graph("walk")
    assert g.stands and g.begin and g.end
    # only the 4 normal files were used (style filter)
    assert len(lib.training_files) == 4 and all("normal" in f for f in lib.training_files)
    assert lib.skeleton.offsets.shape == (21, 3)
    legs = np.linalg.norm(lib.skeleton.offsets[[14, 15]], axis=1)
    assert np.all((legs > 0.3) & (legs < 0.6))          # metres
    info = lib.info()
    assert info["primitives"]["walk_leftStance"]["instances"] >= 4
    assert 0.3 < info["primitives"]["walk_leftStance"]["duration_mean_s"] < 1.2
    for stage in ("load", "autoencoder", "segment", "vae"):
        assert stage in lib.timings


def test_save_load_round_trip_keeps_models(synthetic, tmp_path):
    _, _, lib_path = synthetic
    lib = Library.load(lib_path)
    out = tmp_path / "copy.lib"
    lib.save(out)
    again = Library.load(out)
    np.testing.assert_array_equal(again.convae_params, lib.convae_params)
    for name in lib.primitives:
        np.testing.assert_array_equal(again.primitives[name].params, lib.primitives[name].params)
    a = lib.vae("walk_leftStance").sample(3, seed=5)
    b = again.vae("walk_leftStance").sample(3, seed=5)
    np.testing.assert_array_equal(a, b)


def test_add_style_round_trip(synthetic, tmp_path):
    d, files, lib_path = synthetic
    path = tmp_path / "styled.lib"
    Library.load(lib_path).save(path)
    before = Library.load(path)
    example = [f for f in files if "_proud_" in f]
    msgs = []
    lib = training.add_style(str(path), "proud", example, alpha=1.0, epochs=2,
                             progress=lambda s, f, m: msgs.append((s, f)) and False)
    assert lib.styles == ["neutral", "proud"]
    again = Library.load(path)
    assert again.styles == ["neutral", "proud"]
    s = again.style_models["proud"]
    assert s.examples == [os.path.basename(example[0])]
    assert set(s.decoders) == set(again.primitive_names("walk"))
    assert any(v.startswith("instances") for v in s.target_source.values())
    # every primitive's CVAE keeps its per-epoch losses (2 epochs), finite, for the report
    assert set(s.history) == set(s.decoders)
    assert all(len(h) == 2 and np.all(np.isfinite(h)) for h in s.history.values())
    # the neutral models are untouched, the style's differ from them
    np.testing.assert_array_equal(again.convae_params, before.convae_params)
    for name in before.primitives:
        np.testing.assert_array_equal(again.primitives[name].params, before.primitives[name].params)
    n_dec = s.decoders["walk_leftStance"].size
    assert not np.array_equal(s.decoders["walk_leftStance"],
                              before.primitives["walk_leftStance"].params[-n_dec:])
    # only the decoder is stored: samples from the reloaded style equal the trained ones
    np.testing.assert_array_equal(again.vae("walk_leftStance", "proud").sample(4, seed=9),
                                  lib.vae("walk_leftStance", "proud").sample(4, seed=9))
    fractions = [f for _, f in msgs]
    assert fractions == sorted(fractions) and fractions[-1] == pytest.approx(1.0)
    # a second style keeps the first
    training.add_style(str(path), "old", [f for f in files if "_old_" in f], epochs=1)
    assert Library.load(path).styles == ["neutral", "old", "proud"]


def test_cancel_leaves_the_library_intact(synthetic, tmp_path):
    d, files, lib_path = synthetic
    path = tmp_path / "cancel.lib"
    Library.load(lib_path).save(path)
    original = path.read_bytes()

    def stop(stage, fraction, message):
        return stage.startswith("cvae")

    with pytest.raises(locostyle.Cancelled):
        training.add_style(str(path), "proud", [f for f in files if "_proud_" in f], epochs=2,
                           progress=stop)
    assert path.read_bytes() == original

    def interrupt(stage, fraction, message):
        if stage == "autoencoder" and fraction > 0.2:
            raise KeyboardInterrupt
    out = tmp_path / "never.lib"
    with pytest.raises(locostyle.Cancelled):
        training.train_library([str(d)], str(out), settings=training.TrainSettings.tiny(),
                               progress=interrupt)
    assert not out.exists()


def test_damaged_library_gives_a_clear_error(synthetic, tmp_path):
    _, _, lib_path = synthetic
    data = Path(lib_path).read_bytes()
    bad = tmp_path / "bad.lib"
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(locostyle.ModelError, match="bad.lib"):
        Library.load(bad)
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0xFF
    bad.write_bytes(bytes(flipped))
    with pytest.raises(locostyle.ModelError, match="bad.lib"):
        Library.load(bad)
    with pytest.raises(FileNotFoundError, match="missing.lib"):
        Library.load(tmp_path / "missing.lib")
    other = tmp_path / "other.lib"
    from locostyle import store
    store.save(other, {"x": np.zeros(3, np.float32)}, {"format": "something-else"})
    with pytest.raises(locostyle.ModelError, match="not a LocoStyle style library"):
        Library.load(other)


def test_bad_arguments(synthetic, tmp_path):
    d, files, lib_path = synthetic
    with pytest.raises(ValueError, match="style name"):
        training.add_style(lib_path, "neutral", files[:1])
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        training.add_style(lib_path, "x", [str(tmp_path / "nope.bvh")])
    with pytest.raises(ValueError, match="no BVH files"):
        training.train_library([str(d)], str(tmp_path / "x.lib"), style_filter="nosuchstyle",
                               settings=training.TrainSettings.tiny())


def test_tiny_library_from_real_files(mocap_dir, tmp_path):
    files = sorted(mocap_dir.glob("dataset-2_walk_normal_00*.bvh"))[:3]
    lib = training.train_library(files, tmp_path / "real.lib", settings=training.TrainSettings.tiny())
    again = Library.load(tmp_path / "real.lib")
    assert {"walk_leftStance", "walk_rightStance"} <= set(again.primitives)
    assert again.info()["primitives"]["walk_leftStance"]["instances"] >= 10
    assert lib.frame_time == pytest.approx(1 / 30, abs=1e-4)


def test_mirror_features_is_an_involution_and_swaps_sides():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((5, 66)).astype(np.float32)
    m = training.mirror_features(x)
    np.testing.assert_array_equal(training.mirror_features(m), x)
    pos, mpos = x[:, :63].reshape(5, 21, 3), m[:, :63].reshape(5, 21, 3)
    np.testing.assert_array_equal(mpos[:, 15, 0], -pos[:, 19, 0])   # Foot_L <- mirrored Foot_R
    np.testing.assert_array_equal(mpos[:, 0, 1], pos[:, 0, 1])       # hips height kept
    np.testing.assert_array_equal(m[:, 64], x[:, 64])                # forward speed kept
    np.testing.assert_array_equal(m[:, [63, 65]], -x[:, [63, 65]])
    assert training.mirror_name("walk_beginLeftStance") == "walk_beginRightStance"
    assert training.mirror_name("walk_rightStance") == "walk_leftStance"


def test_mirror_features_equal_features_of_the_mirrored_motion(synthetic):
    from locostyle import dataset, features
    _, files, _ = synthetic
    pos, ft = dataset.load_canonical(files[0])
    m = pos.copy()
    for a, b in training._MIRROR_PAIRS:
        m[:, a], m[:, b] = pos[:, b], pos[:, a]
    m[..., 0] *= -1
    np.testing.assert_allclose(training.mirror_features(features.positions_to_features(pos, ft)),
                               features.positions_to_features(m, ft), atol=1e-5)
