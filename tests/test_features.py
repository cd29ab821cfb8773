"""The 66-number frame: layout, exact round trip, invariances, real-file drift, normalisation."""
import numpy as np
import pytest

from locostyle import dataset, features as fe, normalization as nz
from locostyle import skeleton as sk


def synthetic_motion(n=120, dt=1 / 30, seed=0, heading0=0.7, turn=0.8):
    """A body of 21 joints walking along a curve while turning, limbs swinging."""
    rng = np.random.default_rng(seed)
    local = rng.normal(0, 0.15, (21, 3))
    local[:, 1] = np.abs(local[:, 1]) + 0.05
    local[sk.HIPS] = (0, 0.95, 0)
    for left, right in ((sk.UPPER_LEG_L, sk.UPPER_LEG_R), (sk.UPPER_ARM_L, sk.UPPER_ARM_R)):
        local[left] = (0.12, 0.9 if left == sk.UPPER_LEG_L else 1.4, 0.0)
        local[right] = (-0.12, local[left][1], 0.0)
    t = np.arange(n) * dt
    h = heading0 + turn * np.sin(0.9 * t)
    speed = 1.1 + 0.2 * np.sin(6 * t)
    x = np.cumsum(speed * np.sin(h)) * dt + 2.0
    z = np.cumsum(speed * np.cos(h)) * dt - 1.0
    pos = np.empty((n, 21, 3))
    for f in range(n):
        loc = local.copy()
        swing = 0.1 * np.sin(6 * t[f] + np.arange(21))        # limbs swing...
        swing[[sk.HIPS, sk.UPPER_LEG_L, sk.UPPER_LEG_R, sk.UPPER_ARM_L, sk.UPPER_ARM_R]] = 0
        loc[:, 2] += swing                                     # ...hips and shoulders face h
        loc[:, 1] += 0.02 * np.cos(6 * t[f])
        c, s = np.cos(h[f]), np.sin(h[f])
        pos[f, :, 0] = loc[:, 0] * c + loc[:, 2] * s + x[f]
        pos[f, :, 1] = loc[:, 1] + 0.3          # the floor sits at y = 0.3 - clearance
        pos[f, :, 2] = -loc[:, 0] * s + loc[:, 2] * c + z[f]
    return pos.astype(np.float32), dt


def test_layout_and_c_matches_numpy():
    pos, dt = synthetic_motion()
    feat = fe.positions_to_features(pos, dt, floor=0.3)
    ref = fe.positions_to_features_numpy(pos, dt, floor=0.3)
    assert feat.shape == (120, 66) and feat.dtype == np.float32
    assert np.abs(feat - ref).max() < 1e-5
    assert np.allclose(feat[:, [0, 2]], 0.0, atol=1e-5)        # hips at the local origin
    assert np.allclose(feat[:, 1], pos[:, 0, 1] - 0.3, atol=1e-6)  # height above the floor
    assert (feat[:, 3 * sk.UPPER_LEG_L] > 0).all()              # left is +x
    assert (feat[:, 3 * sk.UPPER_LEG_R] < 0).all()
    assert feat[:, fe.VELOCITY_Z].mean() > 0.8                   # walking forward
    assert abs(feat[:, fe.VELOCITY_X].mean()) < 0.2


def test_turning_left_is_positive():
    pos, dt = synthetic_motion(turn=0.0)
    # rotate the motion progressively to the left (counter-clockwise seen from above)
    n = len(pos)
    ang = np.linspace(0, 1.0, n)
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    cx, cz = pos[0, 0, 0], pos[0, 0, 2]
    rx, rz = pos[:, :, 0] - cx, pos[:, :, 2] - cz
    turned = pos.copy()
    turned[:, :, 0] = rx * c + rz * s + cx
    turned[:, :, 2] = -rx * s + rz * c + cz
    feat = fe.positions_to_features(turned, dt)
    total = feat[:-1, fe.TURN_VELOCITY].sum() * dt
    assert total == pytest.approx(1.0, abs=0.05)


def test_exact_round_trip_on_synthetic_motion():
    pos, dt = synthetic_motion(n=300)
    feat = fe.positions_to_features(pos, dt)
    floor = fe.estimate_floor(pos)
    root, heading = fe.root_trajectory(pos, dt)
    back = fe.features_to_positions(feat, dt, root[0], heading[0])
    ref = pos.copy()
    ref[:, :, 1] -= floor
    assert np.abs(back - ref).max() < 2e-5
    ref_np = fe.features_to_positions_numpy(feat, dt, root[0], heading[0])
    assert np.abs(back - ref_np).max() < 2e-5
    # default start: origin, facing +z
    at_origin = fe.features_to_positions(feat, dt)
    assert np.allclose(at_origin[0, 0, [0, 2]], 0.0, atol=1e-6)


def test_features_ignore_world_placement_and_floor():
    pos, dt = synthetic_motion()
    feat = fe.positions_to_features(pos, dt)
    c, s = np.cos(2.0), np.sin(2.0)
    moved = pos.copy()
    moved[:, :, 0] = pos[:, :, 0] * c + pos[:, :, 2] * s + 5.0
    moved[:, :, 2] = -pos[:, :, 0] * s + pos[:, :, 2] * c - 3.0
    moved[:, :, 1] += 0.5
    feat2 = fe.positions_to_features(moved, dt)
    assert np.abs(feat2 - feat).max() < 1e-4


def test_heading_is_smoothed():
    pos, dt = synthetic_motion(turn=0.0)
    jitter = pos.copy()
    jitter[::2, sk.UPPER_ARM_L, 2] += 0.03           # shoulders twitch every other frame
    jitter[::2, sk.UPPER_ARM_R, 2] -= 0.03
    _, h_raw = fe.root_trajectory(jitter, dt, sigma=0.0)
    _, h = fe.root_trajectory(jitter, dt)
    assert np.abs(np.diff(h_raw)).max() > 5 * np.abs(np.diff(h)).max()


def test_floor_estimate_from_the_feet():
    pos, dt = synthetic_motion()
    toe = pos[:, sk.TOES_L, 1].min()
    floor = fe.estimate_floor(pos)
    assert floor < toe
    lifted = pos.copy()
    lifted[:, :, 1] += 0.25
    assert fe.estimate_floor(lifted) == pytest.approx(floor + 0.25, abs=1e-5)


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="shape"):
        fe.positions_to_features(np.zeros((5, 20, 3)), 0.03)
    with pytest.raises(ValueError, match="frame_time"):
        fe.positions_to_features(np.zeros((5, 21, 3)), 0.0)
    with pytest.raises(ValueError, match="NaN"):
        fe.features_to_positions(np.full((3, 66), np.nan), 0.03)
    one = fe.positions_to_features(np.zeros((1, 21, 3)), 0.03, floor=0.0)
    assert one.shape == (1, 66) and (one[0, 63:] == 0).all()


@pytest.mark.parametrize("name", ["dataset-2_walk_normal_001.bvh",
                                  "dataset-2_run_active_001.bvh",
                                  "dataset-2_walk-turn-left_elderly_003.bvh"])
def test_real_files_round_trip_drift(mocap_dir, name):
    pos, ft = dataset.load_canonical(mocap_dir / name)
    feat = fe.positions_to_features(pos, ft)
    floor = fe.estimate_floor(pos)
    assert abs(floor) < 0.01                         # the capture's floor is y = 0
    root, heading = fe.root_trajectory(pos, ft)
    back = fe.features_to_positions(feat, ft, root[0], heading[0])
    ref = pos.copy()
    ref[:, :, 1] -= floor
    err = np.linalg.norm(back - ref, axis=2)
    # whole files: end-point and max error below 0.001 cm (measured ~1e-5 cm)
    assert err[-1].max() < 1e-5 and err.max() < 1e-5
    travelled = np.linalg.norm(root[-1] - root[0])
    assert travelled > 1.0


def test_normalizer_holden_scheme_and_arrays():
    pos, dt = synthetic_motion(n=200)
    feat = fe.positions_to_features(pos, dt)
    norm = nz.Normalizer.fit(feat)
    assert norm.mean.shape == (66,) and norm.std.dtype == np.float32
    assert np.allclose(norm.std[:63], norm.std[0])                # one shared std
    assert norm.std[63] != norm.std[64] != norm.std[65]
    assert np.allclose(norm.mean, feat.mean(0), atol=1e-5)
    y = norm.normalize(feat)
    assert abs(y[:, :63].std() - 1.0) < 1e-3
    assert np.allclose(norm.denormalize(y), feat, atol=1e-5)
    again = nz.Normalizer.from_arrays(norm.to_arrays())
    assert np.array_equal(again.mean, norm.mean) and np.array_equal(again.std, norm.std)
    per = nz.Normalizer.fit(feat.reshape(4, 50, 66), scheme="per_channel")
    assert np.allclose(per.std[3:63], np.maximum(feat[:, 3:63].std(0), nz.MIN_STD), rtol=1e-4)
    assert per.std[0] == pytest.approx(nz.MIN_STD)                # hips x is constant 0
    with pytest.raises(ValueError, match="missing"):
        nz.Normalizer.from_arrays({"norm_mean": norm.mean})
