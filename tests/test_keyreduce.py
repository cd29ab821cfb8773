"""Key reduction (locostyle.keyreduce): few Bezier keys that keep every joint of every
frame within the tolerance of the per-frame bake."""
import numpy as np
import pytest

from locostyle import keyreduce as kr


def test_curve_through_every_key_is_exact_at_the_keys():
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(size=40))
    x = np.arange(40.0)
    m = kr.slopes_of(y)
    assert np.allclose(kr.hermite_curve(x, y, m, x), y, atol=1e-9)
    # constant outside the keys
    assert kr.hermite_curve(x, y, m, np.array([-5.0]))[0] == y[0]
    assert kr.hermite_curve(x, y, m, np.array([99.0]))[0] == y[-1]


def test_handles_are_aligned_on_the_tangent_a_third_of_the_way():
    x = np.array([0.0, 6.0, 9.0])
    y = np.array([1.0, 2.0, 0.5])
    m = np.array([0.5, -0.2, 1.0])
    left, right = kr.key_handles(x, y, m)
    assert np.allclose(right[0], [2.0, 2.0]) and np.allclose(left[1], [4.0, 2.4])
    assert np.allclose(right[1], [7.0, 1.8]) and np.allclose(left[2], [8.0, -0.5])
    # the Bezier span with these handles is the Hermite cubic: check one point by de Casteljau
    p = np.array([[0.0, 1.0], right[0], left[1], [6.0, 2.0]])
    t = 0.3
    for _ in range(3):
        p = (1 - t) * p[:-1] + t * p[1:]
    assert np.allclose(kr.hermite_curve(x, y, m, np.array([p[0, 0]])), p[0, 1])


def test_reduce_channel_keeps_few_keys_within_tolerance():
    t = np.arange(300) / 30.0
    y = 0.3 * np.sin(2 * np.pi * t / 1.1) + 0.03 * np.sin(2 * np.pi * t / 0.55) + 0.1 * t
    kept = kr.reduce_channel(y, 1e-3)
    err = np.abs(kr.evaluate_kept(y, kept) - y)
    assert err.max() <= 1e-3
    assert 5 < len(kept) < 0.25 * len(y), len(kept)
    # a tighter tolerance needs more keys; a still channel needs one
    assert len(kr.reduce_channel(y, 1e-5)) > len(kept)
    assert list(kr.reduce_channel(np.full(50, 0.7), 1e-6)) == [0]


def _chain_rig(n_bones=5, length=0.2):
    rest = np.tile(np.eye(4), (n_bones, 1, 1))
    rest[:, 1, 3] = np.arange(n_bones) * length
    return kr.BoneRig(rest=rest, parents=[-1] + list(range(n_bones - 1)), lengths=np.full(n_bones, length))


def _walk_channels(rig, n_frames=300, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / 30.0
    ch = np.zeros((n_frames, 7 * rig.n_bones))
    for j in range(rig.n_bones):
        angle = 0.4 * np.sin(2 * np.pi * t / 1.1 + rng.uniform(0, 6)) + 0.05 * np.sin(2 * np.pi * t / 0.55)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        ch[:, 7 * j + 3] = np.cos(angle / 2)
        ch[:, 7 * j + 4:7 * j + 7] = np.sin(angle / 2)[:, None] * axis
        ch[:, 7 * j:7 * j + 3] = 0.002 * np.sin(2 * np.pi * t / 0.9 + j)[:, None] * rng.normal(size=3)
    ch[:, 1] += 1.3 * t   # the root walks forward
    return ch


def test_reduce_pose_keeps_every_point_within_a_millimetre():
    rig = _chain_rig()
    ch = _walk_channels(rig)
    influence = kr.bone_influence(rig.parents)
    tols = kr.channel_tolerances(rig, 1e-3)
    out = kr.reduce_pose(ch, lambda c: kr.bone_points(rig, c), influence, tols, 1e-3)
    evaluated = np.stack([kr.evaluate_kept(ch[:, c], k) for c, k in enumerate(out.kept)], axis=1)
    err = kr.point_errors(kr.bone_points(rig, ch), kr.bone_points(rig, evaluated))
    assert err.max() <= 1e-3 and out.max_error == pytest.approx(err.max())
    assert out.keys <= 0.25 * out.keys_per_frame, (out.keys, out.keys_per_frame)


def test_influence_follows_the_hierarchy():
    inf = kr.bone_influence([-1, 0, 1, 0])
    b = 4
    # head of bone 2: its own location, bones 0 and 1 fully, not its own rotation, not bone 3
    assert inf[2, 14:17].all() and not inf[2, 17:21].any()
    assert inf[2, 0:14].all() and not inf[2, 21:28].any()
    assert inf[b + 2, 14:21].all()   # its tail turns with its own rotation


def test_refine_fixes_what_another_evaluator_plays():
    """The Blender layer hands back the curves as Blender evaluates them; refine must
    add keys until those are within tolerance too (here: a player that interpolates
    linearly, which this module's Bezier model does not predict)."""
    rig = _chain_rig(3)
    ch = _walk_channels(rig, 120, seed=3)
    influence = kr.bone_influence(rig.parents)
    tols = kr.channel_tolerances(rig, 1e-3)
    points = lambda c: kr.bone_points(rig, c)  # noqa: E731
    out = kr.reduce_pose(ch, points, influence, tols, 1e-3)
    frames = np.arange(len(ch), dtype=float)

    def linear(kept):
        return np.stack([np.interp(frames, frames[k], ch[k, c]) for c, k in enumerate(kept)], axis=1)

    reference = points(ch)
    kept, rounds = out.kept, 0
    assert kr.point_errors(reference, points(linear(kept))).max() > 1e-3   # the model alone is not enough
    while True:
        kept, added = kr.refine(ch, kept, linear(kept), reference, points, influence, tols, 1e-3)
        rounds += 1
        if not added:
            break
        assert rounds < 100
    assert kr.point_errors(reference, points(linear(kept))).max() <= 1e-3
