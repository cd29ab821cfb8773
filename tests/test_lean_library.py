"""Lean library files: 16-bit weights, styles kept as their sampling decoders, old files."""
import os
from pathlib import Path

import numpy as np
import pytest

import locostyle
from locostyle import nn, pathfollow, store, synthesis
from locostyle.library import Library, MotionDecoder, composing_pays, vae_decoder_size

DATA = Path(__file__).resolve().parent / "data"
OLD = DATA / "library_store_v1.lib"


def test_a_file_of_the_previous_format_loads_and_samples_as_before(monkeypatch):
    """tests/data/library_store_v1.lib was written by the code before lean libraries
    (store format 1, library format 2, float32, whole style decoders); its samples were
    saved beside it by that code, whose styled steps had no variation transfer and whose
    straight walks were steered from the swaying hips 0.7 m ahead (set so here: the file,
    not the synthesis, is under test). Bit for bit with the numpy that
    wrote them (Debian 12's); other numpy versions round a few float32 sums differently
    (the chroots' 2.x: 1 ulp), so there the samples must agree to float32 rounding."""
    monkeypatch.setattr(synthesis, "VARIATION_TRANSFER", 0.0)
    monkeypatch.setattr(synthesis, "EXAMPLE_VARIATION", 0.0)
    # ... nor the later steering of straight walks (aim 3 m ahead, from the smoothed track)
    monkeypatch.setattr(synthesis, "STRAIGHT_LOOKAHEAD", pathfollow.LOOKAHEAD)
    monkeypatch.setattr(pathfollow, "SWAY_FREE_AIM", False)
    raw = OLD.read_bytes()
    assert int.from_bytes(raw[8:12], "little") == 1
    lib = Library.load(OLD)
    assert lib.version == 2 and lib.weights == "fp32" and lib.styles == ["neutral", "proud"]
    expected = np.load(DATA / "library_store_v1_expected.npz")
    same_numpy = np.__version__.startswith("1.24.")

    def check(actual, desired, atol):
        if same_numpy:
            np.testing.assert_array_equal(actual, desired)
        else:
            np.testing.assert_allclose(actual, desired, rtol=1e-5, atol=atol)

    for style in lib.styles:
        clips, dur = synthesis.sample_steps(lib, "walk_leftStance", style, 3, seed=7)
        check(clips, expected[style + "_clips"], 1e-6)
        check(dur, expected[style + "_dur"], 1e-7)
    g = synthesis.generate_motion(lib, style="proud", steps=4, seed=3)
    check(g.positions, expected["proud_positions"], 1e-4)


@pytest.mark.parametrize("weights,tol", [("fp32", 1e-6), ("fp16", 2e-3), ("bf16", 2e-2)])
def test_repacked_old_file_samples_within_the_weights_rounding(tmp_path, weights, tol):
    lib = Library.load(OLD)
    out = tmp_path / f"lean_{weights}.lib"
    lib.save(out, weights=weights)
    lean = Library.load(out)
    assert lean.version == 3 and lean.weights == weights
    expected = np.load(DATA / "library_store_v1_expected.npz")
    for style in lean.styles:
        clips, _ = synthesis.sample_steps(lean, "walk_leftStance", style, 3, seed=7)
        ref = expected[style + "_clips"]
        err = np.abs(clips - ref).max() / np.abs(ref).max()
        assert err < tol, (style, err)
    sizes = lean.sizes()
    dtype = {"fp32": "float32", "fp16": "float16", "bf16": "bfloat16"}[weights]
    assert sizes["dtypes"][dtype] > 0.8 * sizes["total"]   # all but posteriors, norms, skeleton
    assert sizes["file"] == os.path.getsize(out)
    assert sizes["total"] == sizes["neutral"]["total"] + sum(sizes["styles"].values())
    if weights != "fp32":   # 16-bit weights: about half the float32 file
        full = Library.load(OLD).sizes()["total"]
        assert 0.45 < sizes["total"] / full < 0.6


def test_motion_decoder_equals_vae_then_conv_decoder():
    """The composed decoder (what a lean style keeps at the paper's proportions: window x
    channels < input_dim) gives the motion of the whole decoder and the conv decoder."""
    ae = nn.ConvAE(channels=66, filters=160, kernel=5, window=60, dropout=0.1, seed=1)
    vae = nn.VAE(input_dim=30 * 160, hidden=(48, 24), latent=6, seed=2)
    cfg = vae.config
    assert composing_pays(cfg, ae.config)
    md = MotionDecoder.compose(cfg, vae.params[-vae_decoder_size(cfg):], ae)
    assert md.motion.shape == (49, 60 * 66) and md.hidden.size == 6 * 24 + 24 + 24 * 48 + 48
    z = np.random.default_rng(0).standard_normal((7, 6)).astype(np.float32)
    direct = ae.decode(vae.decode(z).reshape(7, 30, 160)).reshape(7, -1)
    lean = md.decode(z)
    assert np.abs(lean - direct).max() < 1e-4 * np.abs(direct).max()
    # a different decoder gives a different motion (the check can fail)
    other = MotionDecoder.compose(cfg, nn.VAE(30 * 160, (48, 24), 6, seed=3).params[-vae_decoder_size(cfg):], ae)
    assert np.abs(other.decode(z) - direct).max() > 1e-2 * np.abs(direct).max()


def test_damaged_lean_style_tensors_are_named(tmp_path):
    lib = Library.load(OLD)
    path = tmp_path / "lean.lib"
    lib.save(path, weights="fp16")
    tensors, meta = store.load(path, widen=False)
    tensors = {k: (store.BFloat16(store.bf16_to_float32(v)) if v.dtype == np.uint16 else v)
               for k, v in tensors.items()}
    # a style tensor with the wrong shape
    name = "cvae/proud/walk_leftStance/decoder"
    bad = dict(tensors)
    bad[name] = tensors[name][:-3]
    store.save(path, bad, meta)
    with pytest.raises(locostyle.ModelError, match=f"'{path}': style 'proud', primitive "
                                                   "'walk_leftStance': decoder of"):
        Library.load(path)
    # a lean (motion) decoder missing one of its two tensors
    bad = {k: v for k, v in tensors.items() if k != name}
    bad["cvae/proud/walk_leftStance/hidden"] = np.zeros(4 * 16 + 16 + 16 * 32 + 32, np.float32)
    store.save(path, bad, meta)
    with pytest.raises(locostyle.ModelError, match="missing tensor 'cvae/proud/walk_leftStance/motion'"):
        Library.load(path)
    # an unknown weights setting in the metadata
    store.save(path, tensors, dict(meta, weights="fp8"))
    with pytest.raises(locostyle.ModelError, match="weights 'fp8'"):
        Library.load(path)
    # a library from a newer LocoStyle
    store.save(path, tensors, dict(meta, version=4))
    with pytest.raises(locostyle.ModelError, match="library format version 4, this LocoStyle reads versions 2 to 3"):
        Library.load(path)


def test_info_shows_sizes_per_part(tmp_path, capsys):
    from locostyle import cli
    out = tmp_path / "lean.lib"
    assert cli.main(["pack", str(OLD), "--out", str(out), "--weights", "bf16"]) == 0
    assert "library format 2" in capsys.readouterr().out
    assert cli.main(["info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "weights bf16" in text and "sizes: neutral" in text and "proud" in text
    assert "bfloat16" in text
    assert cli.main(["info", str(out), "--json"]) == 0
    import json
    info = json.loads(capsys.readouterr().out)
    assert info["sizes"]["styles"]["proud"] > 0 and info["version"] == 3


def test_add_style_keeps_the_lean_decoder_and_samples_the_same_after_reload(tmp_path):
    """End to end at proportions where composing pays (filters 160: input_dim 4,800 >
    window x channels 3,960): the style is stored as motion decoders, in memory right after
    add-style as in the file, so its samples are the same bits before and after reloading."""
    import sys
    from locostyle import training
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "samples"))
    try:
        import generate
    finally:
        sys.path.pop(0)
    files = [str(p) for p in generate.generate(tmp_path / "walks", neutral=4, examples=1, verbose=False)]
    path = tmp_path / "lean.lib"
    st = training.TrainSettings.tiny(filters=160)
    training.train_library([str(tmp_path / "walks")], str(path), settings=st)
    lib = training.add_style(str(path), "proud", [f for f in files if "_proud_" in f], epochs=2)
    s = lib.style_models["proud"]
    assert s.motion and not s.decoders
    again = Library.load(path)
    assert again.weights == "fp16" and set(again.style_models["proud"].motion) == set(s.motion)
    assert again.sizes()["dtypes"]["float16"] > 0
    for prim in sorted(s.motion)[:2]:
        a, _ = synthesis.sample_steps(lib, prim, "proud", 4, seed=11)
        b, _ = synthesis.sample_steps(again, prim, "proud", 4, seed=11)
        np.testing.assert_array_equal(a, b)
        c, _ = synthesis.sample_steps(again, prim, "proud", 4, seed=11, z="prior")
        assert np.isfinite(c).all() and not np.array_equal(c, b)
    with pytest.raises(ValueError, match="keeps only its sampling decoder"):
        again.vae(sorted(s.motion)[0], "proud")
    g = synthesis.generate_motion(again, style="proud", steps=4, seed=2)
    assert np.isfinite(g.positions).all() and len(g.positions) > 30
