"""Tests of the neural core through locostyle.nn (shapes, errors, cancelling,
determinism, training, the VAE's fit of a toy Gaussian, the CVAE's style pull).
Tiny models on synthetic data: seconds in total."""
import sys
import threading

import numpy as np
import pytest

import locostyle
from locostyle import nn


def require_convae():
    """Skip while the native ConvAE is still a stub."""
    try:
        nn.ConvAE(channels=2, filters=2, kernel=3, window=4)
    except ValueError as exc:
        if "not implemented" in str(exc):
            pytest.skip(f"native ConvAE not implemented yet ({exc})")
        raise


def toy_windows(n=64, window=8, channels=3, seed=0):
    """Smooth sinusoid windows with random phases and amplitudes."""
    rng = np.random.default_rng(seed)
    t = np.arange(window)[None, :, None]
    freq = np.array([0.3, 0.5, 0.8])[:channels][None, None, :]
    phase = rng.uniform(0, 2 * np.pi, (n, 1, channels))
    amp = rng.uniform(0.5, 1.5, (n, 1, channels))
    return (amp * np.sin(freq * t + phase)).astype(np.float32)


def toy_gaussian(n=2000, d=8, k=2, seed=0):
    """Samples of a rank-k Gaussian in d dimensions (std ~3-10) plus a little noise."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(d, k)) * 3
    m = rng.normal(size=d) * 2
    return (rng.normal(size=(n, k)) @ a.T + m + 0.1 * rng.normal(size=(n, d))).astype(np.float32)


# ---- VAE ------------------------------------------------------------------------------------


def test_vae_shapes_config_and_params_view():
    v = nn.VAE(input_dim=12, hidden=(16, 8), latent=3, seed=2)
    assert v.config == {"input_dim": 12, "hidden": [16, 8], "latent": 3}
    # encoder 12-16-8 + mu, logvar (8->3 each), decoder 3-8-16 + 16->12
    expected = (12 * 16 + 16) + (16 * 8 + 8) + 2 * (8 * 3 + 3) + (3 * 8 + 8) + (8 * 16 + 16) + (16 * 12 + 12)
    assert v.num_params == expected
    p = v.params
    assert p.dtype == np.float32 and p.shape == (expected,) and p.flags.writeable
    x = np.random.default_rng(0).normal(size=(5, 12)).astype(np.float32)
    mu, logvar = v.encode(x)
    assert mu.shape == (5, 3) and logvar.shape == (5, 3)
    assert v.decode(mu).shape == (5, 12)
    assert v.sample(7, seed=1).shape == (7, 12)
    assert v.reconstruct(x).shape == (5, 12)
    assert v.sample(0).shape == (0, 12)
    mu_out, lv_out = np.empty((5, 3), np.float32), np.empty((5, 3), np.float32)
    got = v.encode(x, out=(mu_out, lv_out))
    assert got[0] is mu_out and got[1] is lv_out
    np.testing.assert_array_equal(mu_out, mu)
    np.testing.assert_array_equal(lv_out, logvar)
    out = np.zeros((4, 12), np.float32)
    assert v.sample(4, seed=3, out=out) is out and np.any(out != 0)
    # writing through the view changes the model: zero every parameter -> outputs are zero
    before = v.sample(3, seed=1)
    p[:] = 0
    assert np.any(before != 0)
    np.testing.assert_array_equal(v.sample(3, seed=1), 0)
    # the view keeps the model alive
    del v
    p[:] = 1.0
    assert float(p.sum()) == expected


def test_vae_rejects_bad_shapes_and_values():
    v = nn.VAE(input_dim=6, hidden=(8,), latent=2)
    with pytest.raises(ValueError, match=r"shape \(n, 6\)"):
        v.encode(np.zeros((3, 5), np.float32))
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        v.decode(np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match="NaN"):
        v.train(np.full((4, 6), np.nan, np.float32), epochs=1)
    with pytest.raises(ValueError, match="out must have shape"):
        v.sample(3, out=np.zeros((2, 6), np.float32))
    with pytest.raises(ValueError, match="float32"):
        v.sample(3, out=np.zeros((3, 6), np.float64))
    with pytest.raises(ValueError, match="batch_size"):
        v.train(np.zeros((4, 6), np.float32), epochs=1, batch_size=0)
    with pytest.raises(ValueError, match="hidden"):
        nn.VAE(input_dim=6, hidden=(), latent=2)
    with pytest.raises(ValueError, match="does not match input_dim"):
        v.train(np.zeros((4, 6), np.float32), epochs=1, style=np.eye(4, dtype=np.float32))
    with pytest.raises(ValueError, match="sizes differ"):
        v.copy_params_from(nn.VAE(input_dim=6, hidden=(4,), latent=2))
    with pytest.raises(ValueError):
        nn.VAE(input_dim=0)


def test_vae_training_lowers_loss_and_is_deterministic():
    x = toy_gaussian(n=512, d=8)
    runs = []
    for _ in range(2):
        v = nn.VAE(input_dim=8, hidden=(32, 16), latent=2, seed=4)
        h = v.train(x, epochs=20, batch_size=32, learning_rate=2e-3, seed=9)
        runs.append((h, v.params.copy(), v.sample(10, seed=3)))
    h = runs[0][0]
    assert h.shape == (20, 4) and np.all(np.isfinite(h))
    assert h[-1, 0] < 0.5 * h[0, 0]  # total loss at least halves
    np.testing.assert_allclose(h[:, 0], h[:, 1] + h[:, 2], rtol=1e-4)  # total = rec + KL, style 0
    np.testing.assert_array_equal(h[:, 3], 0)
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    np.testing.assert_array_equal(runs[0][2], runs[1][2])
    v3 = nn.VAE(input_dim=8, hidden=(32, 16), latent=2, seed=4)
    v3.train(x, epochs=2, batch_size=32, learning_rate=2e-3, seed=10)
    assert not np.array_equal(v3.params, runs[0][1])


def test_vae_samples_reproduce_a_toy_gaussian():
    """Tolerance (measured 0.004 and 0.018 on this toy; stated with margin): the sample mean
    is within 0.05 of the data's largest standard deviation per coordinate, and the sample
    covariance is within 15% of the data covariance (relative Frobenius norm)."""
    x = toy_gaussian()
    cov = np.cov(x.T)
    scale = np.sqrt(np.diag(cov)).max()

    def errors(model):
        s = model.sample(20000, seed=5).astype(np.float64)
        return (np.abs(s.mean(0) - x.mean(0)).max() / scale,
                np.linalg.norm(np.cov(s.T) - cov) / np.linalg.norm(cov))

    v = nn.VAE(input_dim=8, hidden=(64, 32), latent=2, seed=0)
    untrained = errors(v)
    assert untrained[0] > 0.05 or untrained[1] > 0.15  # the measure can fail
    v.train(x, epochs=100, batch_size=64, learning_rate=2e-3, seed=1)
    mean_err, cov_err = errors(v)
    assert mean_err < 0.05, mean_err
    assert cov_err < 0.15, cov_err


def test_vae_cancel_keeps_weights_and_history():
    x = toy_gaussian(n=256, d=8)
    v = nn.VAE(input_dim=8, hidden=(16,), latent=2, seed=0)
    init = v.params.copy()
    seen = []

    def progress(epoch, step, steps_per_epoch, losses):
        seen.append((epoch, step, steps_per_epoch, len(losses)))
        return epoch == 2 and step == 3

    with pytest.raises(locostyle.Cancelled) as info:
        v.train(x, epochs=10, batch_size=32, learning_rate=1e-3, progress=progress)
    assert seen[0] == (0, 0, 8, 3)  # VAE losses: total, reconstruction, KL
    assert seen[-1][:2] == (2, 3)
    assert (0, 8, 8, 3) in seen  # the end-of-epoch call
    assert info.value.history.shape == (2, 4)  # two epochs completed
    assert not np.array_equal(v.params, init) and np.all(np.isfinite(v.params))
    kept = v.params.copy()
    v.sample(2)  # the model is still usable, weights unchanged by sampling
    np.testing.assert_array_equal(v.params, kept)


def test_progress_exception_propagates():
    v = nn.VAE(input_dim=8, hidden=(16,), latent=2)

    def boom(*args):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        v.train(toy_gaussian(n=64, d=8), epochs=3, progress=boom)


def test_training_releases_the_gil():
    """While one thread trains, another thread keeps running Python code."""
    x = toy_gaussian(n=2048, d=64, k=4)
    v = nn.VAE(input_dim=64, hidden=(256, 128), latent=4)
    state = {"in_train": False, "done": False}

    def worker():
        state["in_train"] = True
        v.train(x, epochs=4, batch_size=32, learning_rate=1e-3)
        state["in_train"] = False
        state["done"] = True

    old = sys.getswitchinterval()
    sys.setswitchinterval(0.5)  # without a GIL release the main thread would not run during training
    try:
        t = threading.Thread(target=worker)
        count = 0
        t.start()
        while not state["done"]:
            if state["in_train"]:
                count += 1
        t.join()
    finally:
        sys.setswitchinterval(old)
    assert count > 1000, count


def test_cvae_pulls_the_gram_toward_the_target():
    """A tiny CVAE on 'feature maps' of 6 time steps x 4 channels: the style loss moves the
    Gram of its samples toward a target that the neutral data does not have."""
    rng = np.random.default_rng(1)
    time_steps, ch = 6, 4
    base = rng.normal(size=(512, time_steps, 1)) * np.array([1.0, 0.5, 0.2, 0.1])
    data = (base + 0.05 * rng.normal(size=(512, time_steps, ch))).astype(np.float32)
    target = np.diag([0.3, 0.3, 0.6, 0.6]).astype(np.float32)
    neutral = nn.VAE(input_dim=time_steps * ch, hidden=(32, 16), latent=2, seed=0)
    neutral.train(data.reshape(512, -1), epochs=30, batch_size=32, learning_rate=2e-3)
    cvae = nn.VAE(input_dim=time_steps * ch, hidden=(32, 16), latent=2, seed=0)
    cvae.copy_params_from(neutral)
    np.testing.assert_array_equal(cvae.params, neutral.params)
    h = cvae.train(data.reshape(512, -1), epochs=30, batch_size=32, learning_rate=2e-3,
                   style=nn.StyleTarget(gram=target, alpha=20.0))
    assert np.all(h[:, 3] > 0) and h[-1, 3] < h[0, 3]

    def dist(model):
        s = model.sample(500, seed=7).reshape(500, time_steps, ch)
        return np.linalg.norm(nn.gram_mean(s) - target)

    assert dist(cvae) < 0.5 * dist(neutral), (dist(cvae), dist(neutral))


# ---- gram_mean ------------------------------------------------------------------------------


def test_gram_mean_matches_numpy():
    y = np.random.default_rng(3).normal(size=(5, 7, 4)).astype(np.float32)
    ref = np.mean([m.T @ m / 7 for m in y.astype(np.float64)], axis=0)
    np.testing.assert_allclose(nn.gram_mean(y), ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(nn.gram_mean(y[0]), y[0].T.astype(np.float64) @ y[0] / 7, rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        nn.gram_mean(np.zeros(3))


# ---- ConvAE ---------------------------------------------------------------------------------


def test_convae_shapes_config_and_errors():
    require_convae()
    m = nn.ConvAE(channels=3, filters=5, kernel=3, window=8, dropout=0.0, seed=1)
    assert m.config == {"channels": 3, "filters": 5, "kernel": 3, "window": 8, "dropout": 0.0}
    assert m.num_params == 5 * 3 * 3 + 5 + 3 * 3 * 5 + 3
    x = toy_windows(n=4, window=8, channels=3)
    y = m.encode(x)
    assert y.shape == (4, 4, 5) and np.all(y >= 0)  # ReLU then max pooling
    assert m.decode(y).shape == (4, 8, 3)
    assert m.reconstruct(x).shape == (4, 8, 3)
    assert m.encode(x[0]).shape == (1, 4, 5)
    out = np.empty((4, 4, 5), np.float32)
    assert m.encode(x, out=out) is out
    with pytest.raises(ValueError, match=r"shape \(n, 8, 3\)"):
        m.encode(np.zeros((2, 7, 3), np.float32))
    with pytest.raises(ValueError, match="kernel must be odd"):
        nn.ConvAE(kernel=4)
    with pytest.raises(ValueError, match="window must be even"):
        nn.ConvAE(window=7)
    with pytest.raises(ValueError, match="style"):
        m.train(x, epochs=1, style=np.eye(5))
    m.params[:] = 0
    np.testing.assert_array_equal(m.reconstruct(x), 0)


def test_convae_training_lowers_loss_deterministically_and_cancels():
    require_convae()
    x = toy_windows(n=128, window=8, channels=3)
    results = []
    for _ in range(2):
        m = nn.ConvAE(channels=3, filters=8, kernel=5, window=8, dropout=0.0, seed=3)
        h = m.train(x, epochs=30, batch_size=16, learning_rate=3e-3, seed=5)
        results.append((h, m.params.copy()))
    h = results[0][0]
    assert h.shape == (30,) and h[-1] < 0.3 * h[0]
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    err = np.mean((m.reconstruct(x) - x) ** 2)
    assert err < 0.3 * np.mean(x ** 2)

    m = nn.ConvAE(channels=3, filters=8, kernel=5, window=8, seed=3)
    calls = []
    with pytest.raises(locostyle.Cancelled):
        m.train(x, epochs=5, batch_size=16, progress=lambda e, s, n, l: calls.append((e, s, n, len(l))) or s == 4)
    assert calls[-1] == (0, 4, 8, 1)


def test_two_threads_repeat_exactly_and_match_one_thread_closely():
    x = toy_gaussian(n=256, d=64, k=4)
    params = []
    for threads in (2, 2, 1):
        v = nn.VAE(input_dim=64, hidden=(128, 64), latent=4, seed=1)
        v.train(x, epochs=3, batch_size=64, learning_rate=1e-3, seed=2, threads=threads)
        params.append(v.params.copy())
    np.testing.assert_array_equal(params[0], params[1])
    np.testing.assert_allclose(params[0], params[2], atol=1e-3)
    with pytest.raises(ValueError, match="threads"):
        nn.VAE(input_dim=4, hidden=(4,), latent=2).sample(2, threads=0)


def test_sample_and_decode_motion_match_the_two_step_path():
    require_convae()
    ae = nn.ConvAE(channels=3, filters=4, kernel=3, window=8, seed=1)
    v = nn.VAE(input_dim=16, hidden=(8,), latent=2, seed=2)
    for n in (3, 600):  # small n: two stages; large n: the composed path
        x = nn.sample_motion(v, ae, n, seed=5)
        ref = ae.decode(v.sample(n, seed=5).reshape(n, 4, 4))
        assert x.shape == (n, 8, 3)
        np.testing.assert_allclose(x, ref, rtol=1e-4, atol=1e-5)
    z = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    np.testing.assert_allclose(nn.decode_motion(v, ae, z), ae.decode(v.decode(z).reshape(5, 4, 4)),
                               rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="input_dim"):
        nn.sample_motion(nn.VAE(input_dim=15, hidden=(8,), latent=2), ae, 2)


def test_vae_precision_modes_train_alike():
    """precision='fp32' and 'bf16' (where the CPU has it) train a VAE with wide
    layers (2048 x 512) to nearly the same losses; 'auto' equals 'bf16' there
    and 'fp32' elsewhere; a wrong name is refused with the accepted ones."""
    rng = np.random.default_rng(5)
    basis = rng.standard_normal((4, 2048)).astype(np.float32)
    x = (rng.standard_normal((96, 4)).astype(np.float32) @ basis) * 0.1
    hist = {}
    for precision in (["fp32", "auto", "bf16"] if nn.bf16_available() else ["fp32", "auto"]):
        v = nn.VAE(2048, (512, 64), 8, seed=1)
        hist[precision] = v.train(x, epochs=6, batch_size=32, learning_rate=1e-3, seed=2, precision=precision)
    first, last = hist["fp32"][0, 1], hist["fp32"][-1, 1]
    assert last < 0.5 * first  # it learns
    if nn.bf16_available():
        np.testing.assert_array_equal(hist["auto"], hist["bf16"])
        assert not np.array_equal(hist["bf16"], hist["fp32"])  # a different arithmetic really ran
        assert abs(hist["bf16"][-1, 1] - last) <= 0.05 * last
    else:
        np.testing.assert_array_equal(hist["auto"], hist["fp32"])
    with pytest.raises(ValueError, match="precision must be one of auto, fp32, bf16"):
        nn.VAE(12, (4,), 2).train(np.zeros((4, 12), np.float32), epochs=1, precision="half")
    if not nn.bf16_available():
        with pytest.raises(ValueError, match="AVX512-BF16"):
            nn.VAE(2048, (512,), 2).train(x, epochs=1, precision="bf16")


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_vae_stored_gradient_path_equals_fused_path(precision):
    """With grad_clip > 0 the whole gradient is stored, checked and then applied (and, in bf16,
    the weight copies refreshed after it); with a clip no gradient reaches, that path trains
    bit for bit like the fused per-block update."""
    if precision == "bf16" and not nn.bf16_available():
        pytest.skip("this CPU has no AVX512-BF16")
    rng = np.random.default_rng(8)
    x = (rng.standard_normal((40, 2048)).astype(np.float32)) * 0.2
    runs = []
    for clip in (0.0, 1e30):
        v = nn.VAE(2048, (512, 32), 4, seed=3)
        h = v.train(x, epochs=3, batch_size=16, learning_rate=1e-3, seed=1, grad_clip=clip, precision=precision)
        runs.append((h, v.sample(4, seed=2)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
