"""Rotation fitting, FK and leg IK (locostyle.pose, C core)."""
import numpy as np
import pytest

from locostyle import pose
from locostyle import skeleton as sk


def rest_like_positions(n=50, seed=0):
    """Positions of a plausible walking-ish body made by FK of random moderate rotations."""
    rng = np.random.default_rng(seed)
    off = pose.rest_offsets(t_pose_positions())
    values = np.zeros((n, 3 + 3 * sk.N_JOINTS), np.float32)
    values[:, 0] = rng.uniform(-2, 2, n)
    values[:, 1] = 0.95
    values[:, 2] = rng.uniform(-2, 2, n)
    values[:, 3:] = rng.uniform(-45, 45, (n, 3 * sk.N_JOINTS))
    return off, values, pose.fk(values, off)


def t_pose_positions():
    """One frame of canonical T-pose positions built from simple offsets."""
    off = np.zeros((sk.N_JOINTS, 3))
    J = sk.JOINT_INDEX
    off[J["Spine"]] = (0, 0.15, 0.01)
    off[J["Chest"]] = (0, 0.09, 0)
    off[J["Neck"]] = (0, 0.16, 0)
    off[J["Head"]] = (0, 0.07, 0)
    for s, sign in (("L", 1), ("R", -1)):
        off[J[f"Shoulder_{s}"]] = (sign * 0.05, 0.13, 0)
        off[J[f"UpperArm_{s}"]] = (sign * 0.05, 0, 0)
        off[J[f"LowerArm_{s}"]] = (sign * 0.24, 0, 0)
        off[J[f"Hand_{s}"]] = (sign * 0.22, 0, 0)
        off[J[f"UpperLeg_{s}"]] = (sign * 0.09, -0.06, 0)
        off[J[f"LowerLeg_{s}"]] = (0, -0.39, 0)
        off[J[f"Foot_{s}"]] = (0, -0.41, 0)
        off[J[f"Toes_{s}"]] = (0, -0.05, 0.11)
    return sk.rest_positions(sk.CANONICAL_PARENTS, off)[None].astype(np.float32) + [0, 0.95, 0]


def test_rest_offsets_are_a_t_pose_with_the_data_bone_lengths():
    pos = t_pose_positions()
    off = pose.rest_offsets(pos)
    np.testing.assert_allclose(sk.bone_lengths(sk.rest_positions(sk.CANONICAL_PARENTS, off)[None]),
                               sk.bone_lengths(pos), atol=1e-6)
    J = sk.JOINT_INDEX
    assert off[J["LowerArm_L"], 0] > 0.2 and off[J["LowerArm_R"], 0] < -0.2
    assert off[J["LowerLeg_L"], 1] < -0.3
    np.testing.assert_allclose(off[J["UpperLeg_L"]], off[J["UpperLeg_R"]] * [-1, 1, 1], atol=1e-6)


def test_fit_then_fk_reproduces_positions():
    off, values, pos = rest_like_positions()
    fitted = pose.fit_rotations(pos, off)
    assert fitted.shape == values.shape
    again = pose.fk(fitted, off)
    assert np.abs(again - pos).max() < 1e-4


def test_fit_is_continuous_over_frames():
    off, _, pos = rest_like_positions(1)
    # a slow full turn of the whole body about Y: angles must not jump by 360
    n = 90
    ang = np.linspace(0, 4 * np.pi, n)
    c, s = np.cos(ang), np.sin(ang)
    R = np.zeros((n, 3, 3))
    R[:, 0, 0], R[:, 0, 2], R[:, 1, 1], R[:, 2, 0], R[:, 2, 2] = c, s, 1, -s, c
    seq = np.einsum("fij,kj->fki", R, pos[0]).astype(np.float32)
    fitted = pose.fit_rotations(seq, off)
    assert np.abs(np.diff(fitted[:, 3:], axis=0)).max() < 30.0
    assert np.abs(pose.fk(fitted, off) - seq).max() < 1e-4


def test_leg_ik_pins_the_ankle_and_keeps_bone_lengths():
    off, _, pos = rest_like_positions(20, seed=3)
    hip, knee, ankle, toe = pose.LEGS["L"]
    to_hip = pos[:, hip] - pos[:, ankle]
    to_hip /= np.linalg.norm(to_hip, axis=1, keepdims=True)
    target = pos[:, ankle] + 0.06 * to_hip + np.array([0.01, 0.0, -0.01], np.float32)
    up = float(np.linalg.norm(off[knee]))
    low = float(np.linalg.norm(off[ankle]))
    out = pose.leg_ik(pos, "L", target, upper_len=up, lower_len=low)
    np.testing.assert_allclose(out[:, ankle], target, atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(out[:, knee] - out[:, hip], axis=1), up, atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(out[:, ankle] - out[:, knee], axis=1), low, atol=2e-5)
    np.testing.assert_allclose(out[:, toe] - out[:, ankle], pos[:, toe] - pos[:, ankle], atol=2e-5)
    # the other leg and the input are untouched
    np.testing.assert_array_equal(out[:, pose.LEGS["R"][2]], pos[:, pose.LEGS["R"][2]])
    assert not np.allclose(out[:, ankle], pos[:, ankle])


def test_bad_shapes_raise_clear_errors():
    off, _, pos = rest_like_positions(3)
    with pytest.raises(ValueError, match="positions must have shape"):
        pose.fit_rotations(pos[:, :5], off)
    with pytest.raises(ValueError, match="Euler order"):
        pose.fit_rotations(pos, off, order="XXY")
    with pytest.raises(ValueError, match="side"):
        pose.leg_ik(pos, "left", pos[:, 0])
