"""60-frame windows with 30 frames of overlap, and resampling in time."""
import numpy as np
import pytest

from locostyle import features as fe, windows


def frames(n, channels=66, seed=0):
    return np.random.default_rng(seed).normal(size=(n, channels)).astype(np.float32)


def test_window_shapes_and_overlap():
    x = frames(200)
    w = windows.make_windows(x)
    assert w.shape == (5, 60, 66) and w.dtype == np.float32   # starts 0, 30, 60, 90, 120
    assert np.array_equal(w[0], x[0:60]) and np.array_equal(w[4], x[120:180])
    assert np.array_equal(w[1][:30], w[0][30:])                # 30 frames of overlap
    assert windows.make_windows(frames(60)).shape == (1, 60, 66)
    assert windows.make_windows(frames(89)).shape == (1, 60, 66)
    assert windows.make_windows(frames(90)).shape == (2, 60, 66)


def test_short_clip_and_padding():
    x = frames(40)
    assert windows.make_windows(x).shape == (0, 60, 66)
    padded = windows.make_windows(x, pad=True)
    assert padded.shape == (1, 60, 66)
    assert np.array_equal(padded[0, :40], x) and np.array_equal(padded[0, 59], x[-1])
    both = windows.windows_of_clips([frames(40), frames(120, seed=1)])
    assert both.shape == (3, 60, 66)
    with pytest.raises(ValueError):
        windows.make_windows(np.zeros((10,)))


def test_resample_linear_keeps_ends():
    t = np.linspace(0, 1, 17)
    x = np.stack([t * 3.0, t ** 2], axis=1).astype(np.float32)
    y = windows.resample(x, 60)
    assert y.shape == (60, 2)
    assert np.allclose(y[0], x[0]) and np.allclose(y[-1], x[-1])
    assert np.allclose(y[:, 0], np.linspace(0, 3, 60), atol=1e-5)     # linear is exact
    assert np.abs(y[:, 1] - np.linspace(0, 1, 60) ** 2).max() < 0.002
    assert np.allclose(windows.resample(y, 17)[:, 0], x[:, 0], atol=1e-5)
    with pytest.raises(ValueError):
        windows.resample(x, 0)


def test_resample_angles_take_the_short_arc():
    a = np.array([[3.0], [-3.0]], dtype=np.float32)    # 3 rad -> -3 rad
    plain = windows.resample(a, 3)
    arc = windows.resample(a, 3, angle_channels=[0])
    assert plain[1, 0] == pytest.approx(0.0, abs=1e-6)
    assert abs(arc[1, 0]) == pytest.approx(np.pi, abs=0.01)


def test_resampled_velocities_keep_the_trajectory():
    # a 25-frame clip moving forward at 1.3 m/s while turning at 0.4 rad/s
    n, dt = 25, 1 / 30
    feat = np.zeros((n, 66), dtype=np.float32)
    feat[:, 1::3] = 0.5
    feat[:, fe.VELOCITY_Z] = 1.3
    feat[:, fe.TURN_VELOCITY] = 0.4
    duration = (n - 1) * dt
    res = windows.resample(feat, 60)
    a = fe.features_to_positions(feat, dt)[-1, 0]
    b = fe.features_to_positions(res, windows.clip_frame_time(duration, 60))[-1, 0]
    assert np.hypot(a[0] - b[0], a[2] - b[2]) < 1e-4
    assert windows.clip_frame_time(duration, 60) == pytest.approx(duration / 59)


def test_resample_clip_keeps_the_path_exactly(mocap_dir):
    from locostyle import dataset
    pos, ft = dataset.load_canonical(mocap_dir / "dataset-2_walk-turn-left_normal_001.bvh")
    feat = fe.positions_to_features(pos, ft)
    worst_linear = worst_exact = 0.0
    for start in range(0, len(feat) - 20, 7):
        clip = feat[start:start + 17]
        dur = 16 * ft
        a = fe.features_to_positions(clip, ft)
        lin = fe.features_to_positions(windows.resample(clip, 60), dur / 59)
        ex = windows.resample_clip(clip, 60, ft)
        b = fe.features_to_positions(ex, dur / 59)
        worst_linear = max(worst_linear, np.abs(lin[-1] - a[-1]).max())
        worst_exact = max(worst_exact, np.abs(b[-1] - a[-1]).max())
        assert np.allclose(ex[:, :63], windows.resample(clip, 60)[:, :63])
    assert worst_exact < 1e-4 < worst_linear
    with pytest.raises(ValueError):
        windows.resample_clip(feat[:1], 60, ft)
