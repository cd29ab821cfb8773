"""The neural core on real capture (../shared/mocap, Bandai-Namco dataset 2; skipped where absent).

Data: the first 20 neutral walks (``walk_normal``), read with locostyle.bvh through
locostyle.dataset, turned into 66-number frames (locostyle.features), cut into 60-frame
windows with 30 frames of overlap and normalised (locostyle.normalization, Holden's scheme).
Files 1-16 train, files 17-20 are held out.  Everything runs on 1 thread with small filters
(64 instead of 256) so the whole module takes about 20-30 s.

Measured on this machine (2 cores, loaded; numbers repeat exactly for the seeds):
* ConvAE (64 filters, kernel 25, 40 epochs, ~3 s): held-out reconstruction error 1.42 cm
  mean per-joint position error (an untrained model: 11.8 cm).  Threshold 2.5 cm.
* CVAE toward the Gram of 4 elderly walks (alpha 0.5, 16 prior samples per batch, warm start
  from the neutral VAE): distance from the samples' Gram to the target falls to 0.10-0.12 of
  the neutral VAE samples' distance (14.8 -> 1.55; required: at most 0.5).  Content measure: the
  mean nearest-neighbour distance from a sample to the neutral training feature maps stays
  at most that of the real elderly clips themselves (CVAE samples 17.0, real elderly clips
  20.1, neutral VAE samples 8.2), and the decoded samples keep the skeleton's bone lengths:
  mean bone-length error 1.25 cm (neutral VAE samples 0.72 cm; required below 3 cm).
* Warm start: the CVAE initialised from the neutral VAE reaches the style loss it has after
  20 epochs (45.4) already at epoch 7 (5-7 across builds of the core); trained from scratch it
  needs 103 epochs (0.02-0.05 s per epoch here), about 15x fewer epochs; the neutral VAE it starts from is trained once per
  primitive and shared by every style.
"""
import time

import numpy as np
import pytest

from locostyle import dataset, features, nn, normalization, skeleton, windows

FILTERS, KERNEL, WINDOW = 64, 25, 60
TIME, DIM = WINDOW // 2, (WINDOW // 2) * FILTERS


def load_windows(mocap_dir, pattern, count):
    files = sorted(mocap_dir.glob(pattern))[:count]
    if len(files) < count:
        pytest.skip(f"need {count} files matching {pattern} in {mocap_dir}, found {len(files)}")
    clips = []
    for path in files:
        positions, frame_time = dataset.load_canonical(path)
        clips.append(features.positions_to_features(positions, frame_time))
    return clips


_CACHE: dict = {}


@pytest.fixture
def real(mocap_dir):
    """The data and the trained ConvAE, built once for the module."""
    if "real" not in _CACHE:
        _CACHE["real"] = build_real(mocap_dir)
    return _CACHE["real"]


def build_real(mocap_dir):
    neutral = load_windows(mocap_dir, "dataset-2_walk_normal_*.bvh", 20)
    style = load_windows(mocap_dir, "dataset-2_walk_elderly_*.bvh", 4)
    x_train = windows.windows_of_clips(neutral[:16])
    x_test = windows.windows_of_clips(neutral[16:])
    x_style = windows.windows_of_clips(style)
    norm = normalization.Normalizer.fit(x_train)
    ae = nn.ConvAE(66, FILTERS, KERNEL, WINDOW, dropout=0.1, seed=0)
    history = ae.train(norm.normalize(x_train), epochs=40, batch_size=32, learning_rate=2e-3, seed=0)
    return {"norm": norm, "ae": ae, "history": history, "x_train": x_train, "x_test": x_test,
            "x_style": x_style}


def position_error_cm(x_true, x_rec):
    """Mean per-joint distance (cm) between the body-local joint positions of two window sets."""
    d = (x_rec[..., :63] - x_true[..., :63]).reshape(*x_true.shape[:2], 21, 3)
    return 100.0 * float(np.linalg.norm(d, axis=-1).mean())


def bone_lengths(x):
    """(n, T, 20) bone lengths (m) of windows of 66-number frames."""
    p = x[..., :63].reshape(*x.shape[:2], 21, 3)
    child = np.arange(1, 21)
    return np.linalg.norm(p[..., child, :] - p[..., skeleton.CANONICAL_PARENTS[child], :], axis=-1)


def test_convae_reconstructs_held_out_walks_within_2_5_cm(real):
    norm, ae = real["norm"], real["ae"]
    x_test = real["x_test"]
    assert len(real["x_train"]) >= 100 and len(x_test) >= 20
    h = real["history"]
    assert h[-1] < 0.1 * h[0]
    untrained = nn.ConvAE(66, FILTERS, KERNEL, WINDOW, dropout=0.1, seed=0)
    err_untrained = position_error_cm(x_test, norm.denormalize(untrained.reconstruct(norm.normalize(x_test))))
    err = position_error_cm(x_test, norm.denormalize(ae.reconstruct(norm.normalize(x_test))))
    print(f"held-out reconstruction error {err:.2f} cm (untrained {err_untrained:.1f} cm)")
    assert err_untrained > 2.5  # the measure can fail
    assert err < 2.5, err


def test_cvae_moves_sample_gram_toward_style_and_stays_near_content(real):
    norm, ae = real["norm"], real["ae"]
    y_train = ae.encode(norm.normalize(real["x_train"]))
    y_style = ae.encode(norm.normalize(real["x_style"]))
    target = nn.gram_mean(y_style)
    data = y_train.reshape(len(y_train), DIM)

    t0 = time.perf_counter()
    neutral = nn.VAE(DIM, (256, 128), 16, seed=0)
    neutral.train(data, epochs=200, batch_size=16, learning_rate=1e-3, seed=0)
    t_neutral = time.perf_counter() - t0
    style = nn.StyleTarget(gram=target, alpha=0.5, prior_samples=16)

    def cvae_run(warm, epochs):
        m = nn.VAE(DIM, (256, 128), 16, seed=0)
        if warm:
            m.copy_params_from(neutral)
        t = time.perf_counter()
        h = m.train(data, epochs=epochs, batch_size=16, learning_rate=1e-3, seed=1, style=style)
        return m, h, time.perf_counter() - t

    cvae, h_warm, t_warm = cvae_run(True, 100)

    def samples(model):
        return model.sample(500, seed=7).reshape(500, TIME, FILTERS)

    def gram_dist(y):
        return float(np.linalg.norm(nn.gram_mean(y) - target))

    def nn_dist(y):
        s = y.reshape(len(y), -1).astype(np.float64)
        d2 = (s ** 2).sum(1)[:, None] + (data.astype(np.float64) ** 2).sum(1)[None] - 2 * s @ data.T
        return float(np.sqrt(np.maximum(d2, 0).min(1)).mean())

    s_neutral, s_cvae = samples(neutral), samples(cvae)
    d_neutral, d_cvae = gram_dist(s_neutral), gram_dist(s_cvae)
    nn_neutral, nn_cvae, nn_style = nn_dist(s_neutral), nn_dist(s_cvae), nn_dist(y_style)

    # decoded motions keep the skeleton's bone lengths
    bones_data = bone_lengths(real["x_train"]).mean(axis=(0, 1))
    dec = norm.denormalize(ae.decode(s_cvae[:100]))
    bone_err_cm = 100 * float(np.abs(bone_lengths(dec) - bones_data).mean())
    dec_n = norm.denormalize(ae.decode(s_neutral[:100]))
    bone_err_neutral_cm = 100 * float(np.abs(bone_lengths(dec_n) - bones_data).mean())

    print(f"Gram distance to target: neutral samples {d_neutral:.3f}, CVAE samples {d_cvae:.3f} "
          f"(ratio {d_cvae / d_neutral:.3f}); nearest-neighbour distance to neutral data: neutral samples "
          f"{nn_neutral:.2f}, CVAE samples {nn_cvae:.2f}, real style clips {nn_style:.2f}; bone-length error "
          f"{bone_err_cm:.2f} cm (neutral samples {bone_err_neutral_cm:.2f} cm); neutral VAE {t_neutral:.1f} s")
    assert d_cvae <= 0.5 * d_neutral
    assert nn_cvae <= nn_style
    assert bone_err_cm < 3.0

    # warm start vs from scratch: epochs (and seconds) to reach the style loss the warm run
    # reaches after 20 epochs
    _, h_scratch, t_scratch = cvae_run(False, 200)
    goal = float(h_warm[19, 3])
    warm_epochs = int(np.argmax(h_warm[:, 3] <= goal)) + 1
    hit = np.nonzero(h_scratch[:, 3] <= goal)[0]
    scratch_epochs = int(hit[0]) + 1 if len(hit) else None
    print(f"warm start: style loss {goal:.2f} after {warm_epochs} epochs ({t_warm * warm_epochs / 100:.2f} s, "
          f"plus the neutral VAE); from scratch: "
          f"{scratch_epochs if scratch_epochs else '> 200'} epochs ({t_scratch / 200:.3f} s per epoch)")
    assert scratch_epochs is None or scratch_epochs > warm_epochs


@pytest.mark.skipif(not nn.bf16_available(), reason="this CPU has no AVX512-BF16: precision='bf16' cannot run")
def test_bf16_precision_trains_real_vae_and_cvae_like_fp32(real):
    """Mixed precision on real feature maps: a VAE whose first layer has 1,920 x 1,024 weights
    (so it trains in bf16) and its warm-started CVAE reach the float32 run's losses and style.
    Measured here (100 + 60 epochs): neutral loss 27.2 (bf16) vs 27.8 (fp32), CVAE total 86.5 vs
    86.7, samples' Gram distance to the target 0.18 vs 0.22 of the neutral samples' (with 150 +
    100 epochs: 25.5 vs 26.0, 81.5 vs 81.2, 0.15 vs 0.13)."""
    norm, ae = real["norm"], real["ae"]
    data = ae.encode(norm.normalize(real["x_train"])).reshape(-1, DIM)
    target = nn.gram_mean(ae.encode(norm.normalize(real["x_style"])))
    style = nn.StyleTarget(gram=target, alpha=0.5, prior_samples=16)
    out = {}
    for precision in ("fp32", "bf16"):
        neutral = nn.VAE(DIM, (1024, 128), 16, seed=0)
        h_n = neutral.train(data, epochs=100, batch_size=16, learning_rate=1e-3, seed=0, precision=precision)
        cvae = nn.VAE(DIM, (1024, 128), 16, seed=0)
        cvae.copy_params_from(neutral)
        h_c = cvae.train(data, epochs=60, batch_size=16, learning_rate=1e-3, seed=1, style=style,
                         precision=precision)
        d = [float(np.linalg.norm(nn.gram_mean(m.sample(400, seed=7).reshape(400, TIME, FILTERS)) - target))
             for m in (neutral, cvae)]
        out[precision] = (float(h_n[-1, 0]), float(h_c[-1, 0]), d[1] / d[0])
    print({k: tuple(round(v, 3) for v in vals) for k, vals in out.items()})
    (n32, c32, r32), (n16, c16, r16) = out["fp32"], out["bf16"]
    assert abs(n16 - n32) <= 0.05 * n32
    assert abs(c16 - c32) <= 0.05 * c32
    assert r16 <= 0.5 and abs(r16 - r32) <= 0.1
