"""Tests of locostyle.model_file: saving and loading trained models with their
statistics and metadata, and the errors for damaged or mismatching files."""
import numpy as np
import pytest

import locostyle
from locostyle import model_file, nn, store


def trained_vae(seed=0):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(128, 12)).astype(np.float32) * 2
    v = nn.VAE(input_dim=12, hidden=(16, 8), latent=3, seed=seed)
    h = v.train(x, epochs=3, batch_size=32, learning_rate=1e-3)
    return v, h


def test_vae_round_trip_keeps_params_stats_and_metadata(tmp_path):
    v, h = trained_vae()
    mean, std = np.arange(12, dtype=np.float32), np.full(12, 0.5, np.float32)
    fp = model_file.skeleton_fingerprint(["Hips", "Spine"], [-1, 0])
    path = tmp_path / "leftStance.lsm"
    model_file.save(path, v, mean=mean, std=std, skeleton_fingerprint=fp,
                    training={"epochs": 3, "history": h, "lr": np.float32(1e-3), "bad": float("nan")})
    got = model_file.load(path, expect_kind="vae", expect_fingerprint=fp)
    assert got.kind == "vae" and got.style == "neutral" and got.skeleton_fingerprint == fp
    assert got.model.config == v.config
    np.testing.assert_array_equal(got.model.params, v.params)
    np.testing.assert_array_equal(got.model.sample(4, seed=2), v.sample(4, seed=2))
    np.testing.assert_array_equal(got.mean, mean)
    np.testing.assert_array_equal(got.std, std)
    assert got.training["epochs"] == 3 and got.training["bad"] is None
    np.testing.assert_allclose(np.array(got.training["history"]), h, rtol=1e-6)


def test_cvae_needs_style_and_keeps_it(tmp_path):
    v, _ = trained_vae(1)
    with pytest.raises(ValueError, match="style name"):
        model_file.save(tmp_path / "x.lsm", v, kind="cvae")
    with pytest.raises(ValueError, match="does not fit"):
        model_file.save(tmp_path / "x.lsm", v, kind="convae")
    model_file.save(tmp_path / "proud.lsm", v, kind="cvae", style="proud")
    got = model_file.load(tmp_path / "proud.lsm", expect_kind=("vae", "cvae"))
    assert got.kind == "cvae" and got.style == "proud" and got.mean is None
    with pytest.raises(locostyle.ModelError, match="holds a cvae model, expected vae"):
        model_file.load(tmp_path / "proud.lsm", expect_kind="vae")
    with pytest.raises(locostyle.ModelError, match="config 'latent' is 3, expected 32"):
        model_file.load(tmp_path / "proud.lsm", expect_config={"latent": 32})


def test_wrong_fingerprint_version_and_counts_are_named(tmp_path):
    v, _ = trained_vae()
    path = tmp_path / "m.lsm"
    model_file.save(path, v, skeleton_fingerprint="aaaa")
    with pytest.raises(locostyle.ModelError, match="m.lsm.*skeleton fingerprint 'aaaa', expected 'bbbb'"):
        model_file.load(path, expect_fingerprint="bbbb")
    tensors, meta = store.load(path)

    def rewrite(name, t, m):
        p = tmp_path / name
        store.save(p, t, m)
        return p

    meta2 = {"locostyle_model": dict(meta["locostyle_model"], format_version=2)}
    with pytest.raises(locostyle.ModelError, match="unsupported model format version 2"):
        model_file.load(rewrite("v2.lsm", tensors, meta2))
    short = dict(tensors, params=tensors["params"][:-1])
    with pytest.raises(locostyle.ModelError, match=r"tensor .params. has \d+ values but the metadata says \d+"):
        model_file.load(rewrite("short.lsm", short, meta))
    m3 = {"locostyle_model": dict(meta["locostyle_model"], num_params=tensors["params"].size - 1)}
    with pytest.raises(locostyle.ModelError, match="needs"):
        model_file.load(rewrite("count.lsm", short, m3))
    nanp = dict(tensors, params=np.full_like(tensors["params"], np.nan))
    with pytest.raises(locostyle.ModelError, match="NaN"):
        model_file.load(rewrite("nan.lsm", nanp, meta))
    with pytest.raises(locostyle.ModelError, match="not a model file"):
        model_file.load(rewrite("plain.lss", tensors, {"something": 1}))
    bad_kind = {"locostyle_model": dict(meta["locostyle_model"], kind="gan")}
    with pytest.raises(locostyle.ModelError, match="unknown model kind 'gan'"):
        model_file.load(rewrite("kind.lsm", tensors, bad_kind))
    bad_cfg = {"locostyle_model": dict(meta["locostyle_model"], config={"input_dim": -5, "hidden": [4], "latent": 2})}
    with pytest.raises(locostyle.ModelError, match="input_dim"):
        model_file.load(rewrite("cfg.lsm", tensors, bad_cfg))
    only_mean = dict(tensors, mean=np.zeros(3, np.float32))
    with pytest.raises(locostyle.ModelError, match="only one of"):
        model_file.load(rewrite("mean.lsm", only_mean, meta))


def test_damaged_model_files_give_model_error(tmp_path):
    v, _ = trained_vae()
    path = tmp_path / "m.lsm"
    model_file.save(path, v, mean=np.zeros(12, np.float32), std=np.ones(12, np.float32))
    data = path.read_bytes()
    for n in list(range(0, len(data), 97)) + [len(data) - 1]:
        (tmp_path / "cut.lsm").write_bytes(data[:n])
        with pytest.raises(locostyle.ModelError, match="cut.lsm"):
            model_file.load(tmp_path / "cut.lsm")
    flipped = bytearray(data)
    for i in range(0, len(data), 61):
        flipped[i] ^= 0x20
        (tmp_path / "flip.lsm").write_bytes(bytes(flipped))
        flipped[i] ^= 0x20
        with pytest.raises(locostyle.ModelError):
            model_file.load(tmp_path / "flip.lsm")


def test_bad_statistics_are_refused_on_save(tmp_path):
    v, _ = trained_vae()
    with pytest.raises(ValueError, match="std"):
        model_file.save(tmp_path / "m.lsm", v, mean=np.zeros(12), std=np.zeros(12))
    with pytest.raises(ValueError, match="both"):
        model_file.save(tmp_path / "m.lsm", v, mean=np.zeros(12))
    assert not (tmp_path / "m.lsm").exists()


def test_entries_under_a_prefix_share_one_store(tmp_path):
    a, _ = trained_vae(0)
    b, _ = trained_vae(1)
    ta, ma = model_file.to_entries(a, "vae/leftStance/neutral/")
    tb, mb = model_file.to_entries(b, "vae/leftStance/proud/", kind="cvae", style="proud")
    store.save(tmp_path / "lib.lss", {**ta, **tb}, {"models": {"a": ma, "b": mb}})
    tensors, meta = store.load(tmp_path / "lib.lss")
    got = model_file.from_entries(tensors, meta["models"]["b"], "vae/leftStance/proud/", where="lib.lss[b]")
    assert got.style == "proud"
    np.testing.assert_array_equal(got.model.params, b.params)
    with pytest.raises(locostyle.ModelError, match=r"lib.lss\[a\]: tensor 'vae/x/params' is missing"):
        model_file.from_entries(tensors, meta["models"]["a"], "vae/x/", where="lib.lss[a]")


def test_skeleton_fingerprint_is_stable_and_sensitive():
    names, parents = ["Hips", "Spine", "Head"], [-1, 0, 1]
    off = np.array([[0, 0, 0], [0, 0.1, 0], [0, 0.2, 0]])
    fp = model_file.skeleton_fingerprint(names, parents, off)
    assert fp == model_file.skeleton_fingerprint(list(names), np.array(parents), off + 1e-6)
    assert len(fp) == 16
    assert fp != model_file.skeleton_fingerprint(names, [-1, 0, 0], off)
    assert fp != model_file.skeleton_fingerprint(["Hips", "Spine", "Neck"], parents, off)
    assert fp != model_file.skeleton_fingerprint(names, parents, off * 1.01)


def test_convae_round_trip(tmp_path):
    try:
        m = nn.ConvAE(channels=4, filters=3, kernel=3, window=6, dropout=0.1, seed=2)
    except ValueError as exc:
        pytest.skip(f"native ConvAE not available yet: {exc}")
    mean = np.linspace(-1, 1, 4).astype(np.float32)
    std = np.full(4, 2.0, np.float32)
    model_file.save(tmp_path / "ae.lsm", m, mean=mean, std=std)
    got = model_file.load(tmp_path / "ae.lsm", expect_kind="convae")
    assert got.model.config == m.config
    np.testing.assert_array_equal(got.model.params, m.params)
    x = np.random.default_rng(0).normal(size=(2, 6, 4)).astype(np.float32)
    np.testing.assert_array_equal(got.model.encode(x), m.encode(x))
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        model_file.save(tmp_path / "ae2.lsm", m, mean=np.zeros(3), std=np.ones(3))
