"""Synthesis: graph walks of N steps, paths with candidates, stitching, feet, BVH export."""
import numpy as np
import pytest

from locostyle import bvh, dataset, export, footclean, pose, stitching, synthesis, training
from locostyle import skeleton as sk
from locostyle.library import Library

from test_library import synthetic_walks


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    d = tmp_path_factory.mktemp("synwalks")
    synthetic_walks(d, neutral=4, examples=1)
    path = d / "tiny.lib"
    st = training.TrainSettings.tiny(epochs_ae=6, epochs_vae=30)
    training.train_library([str(d)], str(path), settings=st)
    training.add_style(str(path), "proud", [str(p) for p in d.glob("*_proud_*.bvh")], epochs=2)
    training.add_style(str(path), "old", [str(p) for p in d.glob("*_old_*.bvh")], epochs=2)
    return Library.load(path)


def test_steps_from_standing_to_standing(lib):
    g = synthesis.generate_motion(lib, steps=7, seed=3)
    assert g.positions.shape[1:] == (21, 3) and np.isfinite(g.positions).all()
    assert len(g.primitives) == 7
    names = [p[0] for p in g.primitives]
    assert "begin" in names[0] and "end" in names[-1]
    # spans tile the motion, sharing seam frames
    for (_, s0, n0), (_, s1, _) in zip(g.primitives[:-1], g.primitives[1:]):
        assert s1 == s0 + n0 - 1
    assert g.primitives[-1][1] + g.primitives[-1][2] == g.n_frames
    # durations restored: frames follow the sampled durations
    for (_, _, n), d in zip(g.primitives, g.durations):
        assert n == max(2, round(d / g.frame_time) + 1)
    # the character walks somewhere (forward along +Z from the origin)
    travel = g.positions[-1, 0, [0, 2]] - g.positions[0, 0, [0, 2]]
    assert np.linalg.norm(travel) > 0.5
    # same seed, same motion; other seed, other motion
    np.testing.assert_array_equal(synthesis.generate_motion(lib, steps=7, seed=3).positions, g.positions)
    assert not np.array_equal(synthesis.generate_motion(lib, steps=7, seed=4).positions[:20], g.positions[:20])


def test_style_changes_the_samples(lib):
    a = synthesis.generate_motion(lib, "neutral", steps=5, seed=1, clean=False)
    b = synthesis.generate_motion(lib, "proud", steps=5, seed=1, clean=False)
    assert b.style == "proud"
    assert not np.allclose(a.features[:30], b.features[:30])
    with pytest.raises(ValueError, match="no style 'angry'"):
        synthesis.generate_motion(lib, "angry", steps=5)


def test_path_candidates_follow_the_path_better(lib):
    path = np.array([[0.0, 0.0], [0.0, 2.0], [0.6, 4.5]])   # the synthetic walks barely turn
    one = [synthesis.generate_motion(lib, steps=1, seed=s, path=path, candidates=1).path_error
           for s in range(10)]
    many = [synthesis.generate_motion(lib, steps=1, seed=s, path=path, candidates=64).path_error
            for s in range(10)]
    # the tiny library's steps barely differ, so 64 candidates follow about as well as one
    # (on the real library walks follow a 14 m S-bend within 0.06 m: bench/RESULTS.md)
    assert np.mean(many) < np.mean(one) + 0.15
    g = synthesis.generate_motion(lib, seed=0, path=path, candidates=64)
    assert np.linalg.norm(g.positions[0, 0, [0, 2]] - path[0]) < 0.3
    end = g.positions[-1, 0, [0, 2]]
    assert np.linalg.norm(end - path[-1]) < 0.6 * np.linalg.norm(path[0] - path[-1])


@pytest.mark.parametrize("style", ["neutral", "old"])
def test_path_step_count_follows_the_sampled_stride(lib, style):
    """Along a path the number of steps comes from the stride of the style as sampled
    (here with consistent velocities, as the demo walks): the walker reaches the end of the
    path instead of stopping metres short when its steps are shorter than the training clips'."""
    path = np.array([[0.0, 0.0], [0.0, 8.0]])
    strides = synthesis.style_strides(lib, "walk", style, consistent=True)
    typical = synthesis.typical_strides(lib, "walk")
    # the sampled, stride-consistent steps are shorter than the training clips' typical ones
    assert strides["walk_leftStance"] < 0.8 * typical["walk_leftStance"]
    for seed in range(2):
        g = synthesis.generate_motion(lib, style, seed=seed, path=path, candidates=64, consistent=True)
        end = g.positions[-1, 0, [0, 2]]
        assert end[1] > 8.0 - 1.0                               # got (nearly) to the end ...
        assert np.linalg.norm(end - path[-1]) < 1.5             # ... and ends close to it
        # more steps than the typical training stride would give
        assert len(g.primitives) > synthesis.steps_for_path(lib, "walk", 8.0)


def test_parse_path():
    np.testing.assert_allclose(synthesis.parse_path("0,0 1,2.5 3,4"), [[0, 0], [1, 2.5], [3, 4]])
    with pytest.raises(ValueError, match="point 2"):
        synthesis.parse_path("0,0 1;2")
    with pytest.raises(ValueError, match="at least two"):
        synthesis.parse_path("1,1")


def test_stitch_blends_the_seam():
    a = np.zeros((10, 66), np.float32)
    b = np.ones((8, 66), np.float32)
    out, spans = stitching.stitch([a, b], blend=4)
    assert out.shape == (17, 66) and spans == [(0, 10), (9, 8)]
    # the seam frame is the mean of the two; pose and velocities change in small steps
    np.testing.assert_allclose(out[9], 0.5)
    assert np.abs(np.diff(out, axis=0)).max() <= 0.16
    # clip a before the blend, clip b after it
    np.testing.assert_allclose(out[:5], 0.0)
    np.testing.assert_allclose(out[14:], 1.0)
    # the steps are smooth: no kink at the blend's ends (second differences small)
    assert np.abs(np.diff(out[:, 0], 2)).max() <= 0.1
    # blend=0: plain concatenation, the interval after the seam takes clip b's velocities
    out0, _ = stitching.stitch([a, b], blend=0)
    np.testing.assert_allclose(out0[9, 63:], 1.0)
    np.testing.assert_allclose(out0[9, :63], 0.0)


def test_integrate_root_matches_features_to_positions(lib):
    clip = synthesis.sample_clips(lib, "walk_leftStance", "neutral", 1, 0)[0]
    d = 0.6
    n = 19
    res = training.resample(clip, n)
    res[:, 0] = 0.0   # hips exactly above the root: the hips' track is the root's
    res[:, 2] = 0.0
    pos = synthesis.features.features_to_positions(res, d / (n - 1), (1.0, 2.0), 0.5)
    _, end, _ = stitching.integrate_root(res[None], np.array([d]), (1.0, 2.0), 0.5)
    np.testing.assert_allclose(end[0], pos[-1, 0, [0, 2]], atol=2e-5)
    # with strong turning too (the midpoint rule matters there)
    res[:, 65] = 2.0
    pos = synthesis.features.features_to_positions(res, d / (n - 1), (1.0, 2.0), 0.5)
    _, end, head = stitching.integrate_root(res[None], np.array([d]), (1.0, 2.0), 0.5)
    np.testing.assert_allclose(end[0], pos[-1, 0, [0, 2]], atol=2e-5)
    assert head[0] == pytest.approx(0.5 + 2.0 * d, abs=1e-5)


def test_foot_cleanup_reduces_sliding(lib):
    g = synthesis.generate_motion(lib, steps=8, seed=2, clean=False)
    out, stats = footclean.clean_feet(g.positions, g.frame_time, primitives=g.primitives)
    assert stats["planted_fraction"] > 0.3
    assert stats["pinned_sliding_after"] < 0.5 * stats["pinned_sliding_before"]
    # bone lengths of the legs are kept (per-frame lengths)
    for side in ("L", "R"):
        hip, knee, ankle, _ = pose.LEGS[side]
        np.testing.assert_allclose(np.linalg.norm(out[:, knee] - out[:, hip], axis=1),
                                   np.linalg.norm(g.positions[:, knee] - g.positions[:, hip], axis=1),
                                   atol=1e-4)


def test_export_round_trip(lib, tmp_path):
    g = synthesis.generate_motion(lib, steps=5, seed=0)
    motion = export.positions_to_motion(g.positions, lib.skeleton, g.frame_time)
    path = tmp_path / "gen.bvh"
    bvh.write(path, motion)
    back, ft = dataset.load_canonical(path)
    assert ft == pytest.approx(g.frame_time, abs=1e-6) and back.shape == g.positions.shape
    rep = export.fit_report(g.positions, lib.skeleton)
    err = np.linalg.norm(back - g.positions, axis=-1)
    # the written file reproduces the fit (up to text precision) ...
    assert abs(err.mean() - rep["mean_m"]) < 1e-3
    # ... which follows the generated joints to within a few centimetres
    assert rep["mean_m"] < 0.05
    # and its bones are rigid with the library's lengths
    np.testing.assert_allclose(sk.bone_lengths(back).std(axis=0), 0, atol=1e-4)


def test_export_of_real_capture_is_exact(mocap_dir):
    pos, ft = dataset.load_canonical(mocap_dir / "dataset-2_walk_normal_001.bvh")
    skel = __import__("locostyle.library", fromlist=["x"]).default_skeleton(pose.rest_offsets(pos))
    rep = export.fit_report(pos, skel)
    assert rep["max_m"] < 1e-3


def test_evaluation_measures_on_known_inputs(lib):
    from locostyle import evaluate
    g = synthesis.generate_motion(lib, steps=5, seed=0)
    same = {"walk_leftStance": np.repeat(np.ones((1, 60, 63), np.float32), 3, axis=0)}
    assert evaluate.diversity_cm(same) == 0.0
    spread = {"walk_leftStance": np.stack([np.zeros((60, 63)), np.full((60, 63), 0.01)]).astype(np.float32)}
    assert evaluate.diversity_cm(spread) == pytest.approx(100 * 0.01 * np.sqrt(3), rel=1e-5)
    G = evaluate.gram_features([(g.positions, g.frame_time)], lib)
    assert evaluate.gram_distance(G, G) == 0.0
    assert evaluate.gram_distance(2 * G, G) == pytest.approx(1.0)
    motion = export.positions_to_motion(g.positions, lib.skeleton, g.frame_time)
    rigid = motion.positions()[:, :21] * 0.01
    assert evaluate.bone_length_std_cm(rigid) < 1e-3
    # generated positions are put on the skeleton's bone lengths (rigid=True, the default);
    # without that step the decoded bones breathe
    loose = synthesis.generate_motion(lib, steps=5, seed=0, rigid=False)
    assert evaluate.bone_length_std_cm(g.positions) < 1e-3
    assert evaluate.bone_length_std_cm(loose.positions) > evaluate.bone_length_std_cm(rigid)
    still = np.repeat(g.positions[:1], 30, axis=0)
    assert evaluate.foot_sliding_cm_s(still, g.frame_time) == 0.0


def test_path_walks_steer_by_default(lib):
    """The default path mode samples typical steps and steers them: the root ends near the
    path's end, and more path means more steps."""
    short = np.array([[0.0, 0.0], [0.0, 3.0], [1.0, 6.0]])
    long_ = np.array([[0.0, 0.0], [0.0, 6.0], [2.0, 12.0]])
    for seed in range(3):
        g = synthesis.generate_motion(lib, seed=seed, path=short)
        track = g.positions[:, 0, [0, 2]]
        d, _ = synthesis.Polyline(short).distance(track)
        assert d.mean() < 0.3
        assert np.linalg.norm(track[-1] - short[-1]) < 0.8
        assert g.path_error < 0.5
        g2 = synthesis.generate_motion(lib, seed=seed, path=long_)
        assert len(g2.primitives) > len(g.primitives)
    with pytest.raises(ValueError, match="path_mode"):
        synthesis.generate_motion(lib, seed=0, path=short, path_mode="teleport")


def walk_speed(g):
    """Mean speed (m/s) over the steady steps (starts and stops keep their own pace)."""
    steady = [(s, n) for name, s, n in g.primitives if "begin" not in name and "end" not in name]
    a, b = steady[0][0], steady[-1][0] + steady[-1][1] - 1
    tr = g.positions[:, 0, [0, 2]]
    return float(np.linalg.norm(tr[b] - tr[a]) / ((b - a) * g.frame_time))


def test_target_speed_is_met_within_the_style_range(lib):
    slow, natural, fast = synthesis.speed_range(lib, "neutral")
    assert 0 < slow < natural < fast
    free = np.mean([walk_speed(synthesis.generate_motion(lib, steps=10, seed=s)) for s in range(3)])
    for target in (0.88 * free, 1.12 * free):
        got = np.mean([walk_speed(synthesis.generate_motion(lib, steps=10, seed=s, speed=target))
                       for s in range(3)])
        assert abs(got - target) < 0.05 * target, (target, got, free)
    with pytest.raises(ValueError, match="speed"):
        synthesis.generate_motion(lib, steps=4, speed=-1.0)


def test_retimed_steps_keep_their_stride():
    clips = np.zeros((2, 30, 66), np.float32)
    clips[:, :, 64] = 1.0                       # 1 m/s forward
    clips[:, :, 65] = 0.2
    d = np.array([0.5, 0.6])
    fast, d2 = synthesis.retime_steps(clips, d, 1.1)
    np.testing.assert_allclose(d2, d / 1.1, rtol=2e-3)      # (speed from the chord of the turn)
    np.testing.assert_allclose(fast[:, :, 64], 1.1, rtol=2e-3)
    _, e0, h0 = stitching.integrate_root(clips, d, (0.0, 0.0), 0.0)
    _, e1, h1 = stitching.integrate_root(fast, d2, (0.0, 0.0), 0.0)
    np.testing.assert_allclose(e1, e0, atol=1e-5)     # the same stride and turn ...
    np.testing.assert_allclose(h1, h0, atol=1e-6)
    slow, d3 = synthesis.retime_steps(clips, d, 0.1)  # ... and at most TEMPO slower
    np.testing.assert_allclose(d3, d * synthesis.TEMPO, rtol=1e-6)


def test_style_changes_along_the_way(lib):
    """neutral for the first 2 m, then old: the steps after the mark are old's (their
    poses nearer old's own walk than neutral's), the change is blended (no pose jump
    bigger than the walk's own frame-to-frame changes), and a bad mark is an error."""
    g = synthesis.generate_motion(lib, "neutral", steps=12, seed=5, style_changes=[(2.0, "old")])
    assert g.step_styles[0] == "neutral" and g.step_styles[-1] == "old"
    k = g.step_styles.index("old")
    assert 1 <= k < 11 and set(g.step_styles[k:]) == {"old"}
    neutral = synthesis.generate_motion(lib, "neutral", steps=12, seed=5).features
    old = synthesis.generate_motion(lib, "old", steps=12, seed=5).features
    start = g.primitives[k + 1][1]            # a step after the cross-faded one
    tail = g.features[start:, :63].mean(0)
    assert np.linalg.norm(tail - old[:, :63].mean(0)) < np.linalg.norm(tail - neutral[:, :63].mean(0))
    jumps = np.abs(np.diff(g.features[:, :63], axis=0)).max(1)
    seam = g.primitives[k][1]
    assert jumps[seam - 3:seam + 3].max() < 3.0 * np.percentile(jumps, 95)
    with pytest.raises(ValueError, match="no style 'angry'"):
        synthesis.generate_motion(lib, steps=6, style_changes=[(1.0, "angry")])
    with pytest.raises(ValueError, match="distance"):
        synthesis.generate_motion(lib, steps=6, style_changes=[(-1.0, "old")])


def test_variation_transfer_keeps_the_style_mean_and_the_neutral_spread(lib, monkeypatch):
    monkeypatch.setattr(synthesis, "EXAMPLE_VARIATION", 0.0)
    prim = lib.primitive_names("walk")[1]
    post_s, post_n = lib.posterior(prim, "proud"), lib.posterior(prim, "neutral")
    k = post_s.shape[1] // 2
    idx = np.arange(len(post_s))
    mu_s = np.ascontiguousarray(post_s[:, :k])
    s_mean, n_mean = synthesis.mean_decodes(lib, prim, "proud")
    style_only = synthesis._decode(lib, prim, "proud", len(idx), 0, mu_s)
    neutral = synthesis._decode(lib, prim, "neutral", len(idx), 0, np.ascontiguousarray(post_n[:, :k]))
    np.testing.assert_allclose(style_only.mean(axis=0), s_mean, atol=1e-5)
    # off: exactly the style decoder; neutral steps are never touched
    monkeypatch.setattr(synthesis, "VARIATION_TRANSFER", 0.0)
    np.testing.assert_array_equal(
        synthesis.decode_latents(lib, prim, "proud", len(idx), 0, mu_s, idx, neutral_noise=0), style_only)
    monkeypatch.setattr(synthesis, "VARIATION_TRANSFER", 1.0)
    np.testing.assert_array_equal(
        synthesis.decode_latents(lib, prim, "neutral", len(idx), 0,
                                 np.ascontiguousarray(post_n[:, :k]), idx, neutral_noise=0), neutral)
    # all the way: the style's mean step with the neutral steps' variation around it
    full = synthesis.decode_latents(lib, prim, "proud", len(idx), 0, mu_s, idx, neutral_noise=0)
    np.testing.assert_allclose(full.mean(axis=0), s_mean, atol=1e-4)
    np.testing.assert_allclose(full - full.mean(axis=0), neutral - n_mean, atol=1e-4)
    # part way: the mix of the two, and a walk in the style still differs from neutral
    monkeypatch.setattr(synthesis, "VARIATION_TRANSFER", 0.7)
    part = synthesis.decode_latents(lib, prim, "proud", len(idx), 0, mu_s, idx, neutral_noise=0)
    np.testing.assert_allclose(part, 0.3 * style_only + 0.7 * full, atol=1e-4)
    lib._derived.clear()
    a = synthesis.generate_motion(lib, "neutral", steps=5, seed=1, clean=False)
    b = synthesis.generate_motion(lib, "proud", steps=5, seed=1, clean=False)
    assert not np.allclose(a.features[:30], b.features[:30])


def test_example_variation_adds_the_examples_own_steps(lib, monkeypatch, tmp_path):
    variations = lib.style_models["proud"].variations
    prim = next(p for p in lib.primitive_names("walk") if p in variations)
    var = variations[prim]
    assert var.ndim == 3 and len(var) >= 2
    np.testing.assert_allclose(var.mean(axis=0), 0.0, atol=1e-4)   # instances minus their mean
    # stored in the file and read back
    lib.save(tmp_path / "copy.lib")
    back = Library.load(tmp_path / "copy.lib")
    np.testing.assert_allclose(back.style_models["proud"].variations[prim], var,
                               rtol=1e-3, atol=1e-4)   # stored as the library's weights (fp16)
    post = lib.posterior(prim, "proud")
    k = post.shape[1] // 2
    idx = np.arange(8) % len(post)
    mu = np.ascontiguousarray(post[idx, :k])
    monkeypatch.setattr(synthesis, "VARIATION_TRANSFER", 0.0)
    plain = synthesis._decode(lib, prim, "proud", len(idx), 5, mu)
    monkeypatch.setattr(synthesis, "EXAMPLE_VARIATION", 1.0)
    added = synthesis.decode_latents(lib, prim, "proud", len(idx), 5, mu, idx) - plain
    # every step got one of the example's instance deviations, drawn from the seed
    for d in added:
        assert np.min(np.abs(var - d[None]).max(axis=(1, 2))) < 1e-4
    again = synthesis.decode_latents(lib, prim, "proud", len(idx), 5, mu, idx) - plain
    np.testing.assert_array_equal(added, again)
    # neutral steps never get it
    np.testing.assert_array_equal(
        synthesis.decode_latents(lib, prim, "neutral", len(idx), 5,
                                 np.ascontiguousarray(lib.posterior(prim)[idx, :k]), idx),
        synthesis._decode(lib, prim, "neutral", len(idx), 5,
                          np.ascontiguousarray(lib.posterior(prim)[idx, :k])))


def test_settle_comes_to_rest_on_the_same_spot():
    """The last 0.4 s played out over 0.8 s: speed falls smoothly to zero, the pose ends on
    the last frame, and the ground distance and turn covered stay the source's."""
    from locostyle import features
    ft = 1.0 / 30
    f = np.zeros((90, 66), np.float32)
    f[:, features.VELOCITY_Z] = 1.3 + 0.1 * np.sin(np.arange(90) / 5.0)
    f[:, features.TURN_VELOCITY] = 0.3
    f[:, :63] = np.arange(90, dtype=np.float32)[:, None] / 90.0
    g = stitching.settle(f, ft)
    k = int(round(stitching.SETTLE_SECONDS / ft))
    assert g.shape == (90 + k, 66)
    np.testing.assert_array_equal(g[: 90 - k], f[: 90 - k])
    np.testing.assert_allclose(g[-1, :63], f[-1, :63], atol=1e-6)
    assert g[-1, features.VELOCITY_Z] == pytest.approx(0.0, abs=1e-6)
    v = g[:, features.VELOCITY_Z]
    assert np.all(np.diff(v[90 - k:]) <= 1e-6)       # slowing down from the junction on
    assert np.abs(np.diff(v)).max() < 0.1            # no jump in speed (m/s per frame)
    for ch in (features.VELOCITY_Z, features.TURN_VELOCITY):
        assert g[:, ch].sum() == pytest.approx(f[:, ch].sum(), rel=1e-5)
    a = features.features_to_positions(f * np.float32([0] * 63 + [1, 1, 1]), ft)
    b = features.features_to_positions(g * np.float32([0] * 63 + [1, 1, 1]), ft)
    assert np.linalg.norm(a[-1, 0, [0, 2]] - b[-1, 0, [0, 2]]) < 0.05


def test_arrive_standing_ends_at_rest_with_both_feet_down(lib):
    """arrive="stand": the walk ends at rest (hips and feet still over the last 0.1 s),
    both feet flat, near where the walking ending stops; arrive="walk" ends still moving."""
    path = np.array([[0.0, 0.0], [0.0, 6.0]])
    ends = {}
    for arrive in ("walk", "stand"):
        g = synthesis.generate_motion(lib, steps=8, seed=2, path=path, arrive=arrive)
        p, ft = g.positions, g.frame_time
        hips = np.linalg.norm(np.diff(p[-4:, 0, [0, 2]], axis=0), axis=1) / ft
        feet = np.linalg.norm(np.diff(p[-4:][:, [sk.FOOT_L, sk.FOOT_R]], axis=0), axis=2) / ft
        ends[arrive] = (hips.max(), feet.max(), p[-1, 0, [0, 2]])
        if arrive == "stand":   # both heels down: each ankle near its floor height (the
            for joint in (sk.FOOT_L, sk.FOOT_R):   # trailing one 5.5 cm up without rest_feet)
                assert p[-1, joint, 1] - np.percentile(p[:, joint, 1], 5) < 0.03
    assert ends["walk"][0] > 0.05
    assert ends["stand"][0] < 0.2 * ends["walk"][0] and ends["stand"][1] < 0.02
    assert np.linalg.norm(ends["stand"][2] - ends["walk"][2]) < 0.3
    with pytest.raises(ValueError, match="arrive"):
        synthesis.generate_motion(lib, steps=4, arrive="run")


def test_rest_feet_puts_a_raised_heel_down_and_keeps_the_other_foot(lib):
    """The right heel lifted 6 cm over a walk's last 12 frames: rest_feet brings that ankle
    back down to its floor, keeps the left ankle where it stands, the ankle-toe length,
    and every frame before them (but the few the lowered body fades in over)."""
    from locostyle import footclean
    p = synthesis.generate_motion(lib, steps=6, seed=1).positions.copy()
    ra, rt = sk.FOOT_R, sk.TOES_R
    floor = float(np.percentile(p[:, ra, 1], 5))
    down = np.flatnonzero(p[:, ra, 1] - floor < 0.01)
    p = p[: down[-1] + 1]             # ending on a frame with the right foot down
    for j, f in enumerate(range(len(p) - 12, len(p))):   # the foot turned about its toe
        v = p[f, ra] - p[f, rt]
        dy = floor + 0.06 * j / 11 - p[f, rt, 1]
        k = np.sqrt(max(v @ v - dy * dy, 0.0)) / np.hypot(v[0], v[2])
        p[f, ra] = p[f, rt] + np.array([v[0] * k, dy, v[2] * k])
    bones = lib.skeleton.bone_lengths()
    out = footclean.rest_feet(p, 12, bones)
    assert p[-1, ra, 1] - floor > 0.05 and out[-1, ra, 1] - floor < 0.02
    assert np.linalg.norm(out[-1, sk.FOOT_L] - p[-1, sk.FOOT_L]) < 0.06
    foot = lambda q: np.linalg.norm(q[-1, rt] - q[-1, ra])
    assert foot(out) == pytest.approx(foot(p), abs=1e-4)
    np.testing.assert_allclose(out[:-12], p[:-12], atol=2e-3)   # the body lowers smoothly


def test_a_toe_out_of_reach_goes_as_far_as_the_foot_reaches():
    """An ankle 12 cm above where its toe should be, with an 11.8 cm foot: toe_to_height
    leaves the toe where it was (it cannot reach); toe_towards_height turns the foot down
    as far as it goes, its length and its direction on the ground kept (the last frames of
    rest_feet: the toe left where it was jumped back up, 1.1 m/s in one frame)."""
    from locostyle import footclean
    p = np.zeros((1, 21, 3), np.float32)
    p[0, sk.FOOT_R] = (0.0, 0.164, 0.0)
    p[0, sk.TOES_R] = (0.03, 0.12, 0.11)
    length = np.linalg.norm(p[0, sk.TOES_R] - p[0, sk.FOOT_R])
    q = p.copy()
    footclean.toe_to_height(q, 0, sk.FOOT_R, sk.TOES_R, 0.04)
    assert np.array_equal(q, p)
    footclean.toe_towards_height(q, 0, sk.FOOT_R, sk.TOES_R, 0.04)
    assert q[0, sk.TOES_R, 1] == pytest.approx(0.164 - 0.999 * length, abs=1e-5)
    assert np.linalg.norm(q[0, sk.TOES_R] - q[0, sk.FOOT_R]) == pytest.approx(length, abs=1e-5)
    d = q[0, sk.TOES_R, [0, 2]]
    assert d[0] * 0.11 == pytest.approx(d[1] * 0.03, abs=1e-6)      # same way on the ground
    r = p.copy()
    footclean.toe_towards_height(r, 0, sk.FOOT_R, sk.TOES_R, 0.1)  # within reach: as before
    footclean.toe_to_height(p, 0, sk.FOOT_R, sk.TOES_R, 0.1)
    assert np.array_equal(r, p)
